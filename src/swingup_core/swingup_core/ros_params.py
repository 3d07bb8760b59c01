"""Declare a parameter dataclass as ROS parameters and read it back, validated.

The only rclpy-facing part of the parameter plumbing (the pure part is ``params``). Every
field becomes one ROS parameter ``<prefix><field>`` whose description is the field's doc
(unit included); the dataclass's own validation decides what is acceptable, both at
declaration and when someone sets a parameter at run time.
"""

from __future__ import annotations

import dataclasses
import signal
import threading
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node

from mcap_recorder import ros_args
from swingup_core.params import ConfigError, build

T = TypeVar("T")


def declare(node: Node, cls: type[T], prefix: str = "") -> T:
    """Declare ``cls``'s fields on ``node`` and return the validated instance.

    Raises :class:`ConfigError` with a message naming the parameter when a value has the
    wrong type or is out of range; the node's ``main`` turns that into a clean exit.
    """
    defaults = cls()
    for f in dataclasses.fields(cls):
        descriptor = ParameterDescriptor(description=f.metadata.get("doc", ""))
        try:
            node.declare_parameter(prefix + f.name, getattr(defaults, f.name), descriptor)
        except Exception as exc:  # rclpy raises several types for a mistyped override
            raise ConfigError(f"parameter {prefix}{f.name}: {exc}") from None
    return read(node, cls, prefix)


def read(node: Node, cls: type[T], prefix: str = "") -> T:
    """The current values of ``cls``'s parameters on ``node``, validated."""
    values = {
        prefix + f.name: node.get_parameter(prefix + f.name).value for f in dataclasses.fields(cls)
    }
    return build(cls, values, prefix)


def guard(node: Node, groups: dict[str, type]) -> None:
    """Refuse run-time parameter changes that would make a group invalid.

    ``groups`` maps a prefix to its dataclass (``""`` for a node's own unprefixed group).
    A change is checked against the whole group (a value is only valid together with its
    siblings, e.g. gamma >= nu), with the dataclass's validation, so a bad value is refused
    with the same one-line reason as in a parameter file.
    """

    def check(params: list[Any]) -> SetParametersResult:
        for prefix, cls in groups.items():
            names = [prefix + f.name for f in dataclasses.fields(cls)]
            changed = {p.name: p.value for p in params if p.name in names}
            if not changed:
                continue
            # (while a group is being declared, its later fields are not there yet)
            current = {n: node.get_parameter(n).value for n in names if node.has_parameter(n)}
            try:
                build(cls, {**current, **changed}, prefix)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def parameter_values(names: list[str], values: list[Any]) -> dict[str, Any]:
    """``{name: value}`` of a GetParameters response (``rcl_interfaces/msg/ParameterValue``
    in the order of ``names``); a parameter the node does not have (NOT_SET) is left out."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_value_to_python

    return {name: parameter_value_to_python(value)
            for name, value in zip(names, values, strict=True)
            if value.type != ParameterType.PARAMETER_NOT_SET}


def fetch(node: Node, target: str, groups: dict[str, type], timeout_s: float = 5.0
          ) -> dict[str, Any]:
    """The live parameters of another node, built into its validated dataclasses.

    ``groups`` maps a prefix to a dataclass, e.g. ``{"controller.": ControllerConfig,
    "bar.": BarParams}``; returns ``{prefix: instance}``. Asks ``/<target>/get_parameters``,
    so a ``ros2 param set`` on ``target`` is what the next call sees (only the node that
    owns a parameter resolves it). ``node`` must be spun by an executor on another thread
    (the call waits on the response's future). Raises :class:`ConfigError` with one line
    if the node does not answer, lacks a parameter, or holds an invalid set.
    """
    from rcl_interfaces.srv import GetParameters

    names = [prefix + f.name for prefix, cls in groups.items() for f in dataclasses.fields(cls)]
    service = f"/{target.lstrip('/')}/get_parameters"
    client = node.create_client(GetParameters, service)
    try:
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise ConfigError(f"{service} did not appear within {timeout_s:g} s")
        done = threading.Event()
        future = client.call_async(GetParameters.Request(names=names))
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s) or future.result() is None:
            raise ConfigError(f"{service} did not answer within {timeout_s:g} s")
        values = parameter_values(names, list(future.result().values))
    finally:
        node.destroy_client(client)
    missing = [n for n in names if n not in values]
    if missing:
        raise ConfigError(f"node {target} has no parameter(s) {', '.join(missing)}")
    return {prefix: build(cls, values, prefix) for prefix, cls in groups.items()}


def init_or_exit(node_name: str, args: list[str] | None = None) -> None:
    """``rclpy.init``, turning a bad command line (a missing or unparsable params file, a
    malformed ``-p``) into one line on stderr and exit status 2 instead of a traceback."""
    import sys

    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    try:
        rclpy.init(args=args if args is not None else sys.argv)
    except RCLError as exc:
        reason = str(exc).split(", at ")[0].removeprefix("failed to initialize rcl: ")
        print(f"{node_name}: bad command line or parameter file: {reason}", file=sys.stderr)
        raise SystemExit(2) from None


def check_overrides_applied(node: Node, argv: list[str]) -> None:
    """:class:`ConfigError` if a command-line ``-p`` value did not reach the node.

    rcl drops, without a word, a ``-p`` value whose type differs from the value a parameter
    file gave the same name (``-p controller.gain:=abc`` left Gamma at the file's 80). The
    check is the generic one of ``mcap_recorder.ros_args``; here it speaks ConfigError.
    """
    try:
        ros_args.check_overrides_applied(node, argv)
    except ros_args.OverrideError as exc:
        raise ConfigError(str(exc)) from None


def run_node(name: str, make_node, spin=None, args: list[str] | None = None) -> int:
    """The whole life of a node process: init, construct, spin, shut down; exit status.

    A bad parameter (:class:`ConfigError` from construction) is one line on stderr and
    status 2; Ctrl-C and an external shutdown end the spin quietly. ``spin`` defaults to
    ``rclpy.spin``; a node with its own executor passes its own (it may clean up in it).
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    init_or_exit(name, args)
    node = None
    try:
        node = make_node()
        check_overrides_applied(node, args if args is not None else sys.argv)
    except ConfigError as exc:
        print(f"{name}: configuration error: {exc}", file=sys.stderr, flush=True)
        if node is not None:
            # Its threads end first (the simulator's hosted recorder spins on one): a
            # thread still in rclpy's wait when the interpreter finalises aborted the
            # process ("terminate called without an active exception", status -6).
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    try:
        (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def spin_events(node: Node, stop: threading.Event | None = None) -> None:
    """Spin ``node`` on rclpy's EventsExecutor until shutdown, SIGINT, SIGTERM or ``stop``.

    The nodes' 1 kHz loops cost mostly the executor's time: the SingleThreadedExecutor
    rebuilds its wait set in Python on every wake-up (all of the node's services, parameter
    services and QoS event handlers), two to three times the CPU per message of the
    EventsExecutor (``scripts/bench``, docs/performance.md). ``spin_once`` with a timeout,
    not ``spin``: the latter busy-waits in this rclpy (a core at 80 % while idle).

    From the main thread, SIGINT and SIGTERM end the loop between two callbacks: rclpy's
    own handlers raise KeyboardInterrupt wherever the interpreter is, mostly inside a
    callback at 1 kHz, which the EventsExecutor reports as a FATAL error with a traceback.
    From another thread (no signal handlers there) only shutdown or ``stop`` ends it.
    """
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    stop = stop or threading.Event()
    # A flag, not stop.set(): Event.set() takes a lock, and a handler that interrupts the
    # main thread while it holds that lock deadlocks (seen in the bag recorder's loop).
    signalled: list[int] = []
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, _frame: signalled.append(signum))
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not signalled and not stop.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass  # the context was shut down (Ctrl-C in the main thread): the loop's normal end
    finally:
        executor.shutdown()
