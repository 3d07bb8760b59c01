"""``bag_recorder``: record every topic of the graph into rosbag2-compatible MCAP bags.

Run: ``python -m mcap_recorder.recorder_node --ros-args -p use_sim_time:=true``
(or ``-p bag_path:=bags/episode_001``). The bag format and its crash safety are described in
:mod:`mcap_recorder.writer`.

What it does
    Every ``discovery_period`` s (steady clock, so it also runs while sim time is paused) it
    lists the graph's topics and subscribes, with ``raw=True``, to each new one that has a
    publisher and passes the filters. The subscription's QoS is adapted to the offers as
    rosbag2 does (reliable / transient-local only if every publisher offers it); the offered
    profiles and the publisher's type hash (``RIHS01_...``) go into the bag. Callbacks only
    stamp the message and append it to a queue; a writer thread owns the MCAP file, so a slow
    disk or chunk compression never runs on the executor thread.

Parameters (all read-only after start-up except ``bag_path``)
    ``bag_path`` (string, ``""``): bag directory; ``""`` = ``<bag_root>/rosbag2_<date-time>``.
    ``bag_root`` (string, ``bags``); ``record_on_start`` (bool, true): open a bag at start-up.
    ``topics`` (string[], unset = all); ``topics_exclude`` (string[]); ``exclude_regex``
    (string, full match); ``include_hidden_topics`` (bool, false).
    ``discovery_period`` (s, 0.5); ``queue_depth`` (subscription depth, 500); ``max_queue``
    (messages waiting for the writer before new ones are dropped, 200000); ``chunk_size``
    (bytes, 786432 as rosbag2); ``compression`` (``zstd``, ``lz4``, ``none``);
    ``max_chunk_interval`` (s, 1.0: a chunk is put on disk at least this often, which bounds
    what a SIGKILL loses; 0 = only when full); ``executor`` (``events`` or ``single``);
    ``nice`` (int, 0: niceness added at start-up, for a machine where the recorder must yield
    to other work; it does not help the lockstep graph, which measured slightly slower with
    5 than with 0 in four interleaved A/B runs); ``batch_period``
    (s, 0.01: the executor takes the waiting messages once per period instead of waking for
    each one, which costs the recording graph far less CPU per step; 0 = wake per message).

Timestamps
    ``log_time`` is the receive time on the node's time base: sim time under
    ``use_sim_time:=true`` (read at start-up), system time otherwise. Sim time is the latest
    ``/clock`` message this node's own raw ``/clock`` subscription received (reliable and deep,
    so it sees every tick in order; rclpy's TimeSource keeps only the newest tick and can skip
    some under load). Messages that arrive under sim time before the first ``/clock`` tick are
    held back and written, in arrival order, stamped with that first tick's time, never with
    0 (unlike rosbag2, which stamps them 0); only if the bag is closed before any tick came
    are they written stamped 0, as there is no sim time to give them. ``/clock`` is
    subscribed to for this even if the filters keep it out of the bag. ``publish_time`` is the
    DDS source timestamp (the publisher's system clock, also under sim time, as rosbag2 records
    it) with ``executor:=single``; rclpy's EventsExecutor (the default, far cheaper per message)
    passes no message info, and ``publish_time`` is then ``log_time``.

Episodes (the interface for the supervisor)
    - **Start / split**: set the parameter ``bag_path`` (string) through the node's standard
      parameter service ``/bag_recorder/set_parameters`` (``rcl_interfaces/srv/SetParameters``).
      The recorder finalises the bag being written, if any, and starts a new one at that path
      (an empty string picks ``<bag_root>/rosbag2_YYYY_MM_DD-HH_MM_SS``). The service answers
      ``successful=True`` only once the old bag is complete on disk and the new one open; it
      answers ``successful=False`` with a reason if the path exists and is not an empty
      directory or cannot be created (the current bag then goes on untouched).
      :func:`split_request` builds the request.
    - **Stop**: ``/bag_recorder/stop`` (``std_srvs/srv/Trigger``) finalises the current bag;
      ``success=False`` if none was open. ``message`` is JSON:
      ``{"bag_path", "message_count", "topics": {name: count}, "duration_ns", "starting_time_ns"}``.
    - **Status**: ``/bag_recorder/status`` (``std_srvs/srv/Trigger``), ``success`` = recording,
      ``message`` = JSON with ``recording``, ``bag_path``, ``message_count``, ``topics``,
      ``committed_message_count`` (what is on disk in complete chunks), ``pending_before_clock``,
      ``dropped`` (writer queue full), ``lost`` (per topic, samples DDS reports lost before
      the recorder took them), ``skipped_topics``, ``error``.
    The per-topic counts of a finished bag are in its ``metadata.yaml``.

Shutdown
    SIGINT, SIGTERM and SIGHUP stop spinning and finalise the open bag (summary, indexes,
    ``metadata.yaml``); a second signal during finalisation is ignored, so Ctrl-C never leaves
    a half-written file. After SIGKILL see :mod:`~mcap_recorder.writer` (``bag recover``).
"""

from __future__ import annotations

import importlib
import json
import os
import re
import signal
import struct
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from std_srvs.srv import Trigger

from .ros_args import OverrideError, check_overrides_applied
from .writer import (
    ROSBAG2_CHUNK_SIZE,
    BagError,
    BagStats,
    Rosbag2McapWriter,
    TopicInfo,
    message_definition,
    qos_profile,
    type_hash_from_share,
)

NODE_NAME = "bag_recorder"
CLOCK_TOPIC = "/clock"

# --------------------------------------------------------------------------- helpers


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """An offered rclpy QoS profile in rosbag2's v9 metadata form."""
    return qos_profile(
        history=qos.history.name.lower(),
        depth=qos.depth,
        reliability=qos.reliability.name.lower(),
        durability=qos.durability.name.lower(),
        deadline_ns=qos.deadline.nanoseconds,
        lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=qos.liveliness.name.lower(),
        liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def adapted_qos(offers: list[QoSProfile], depth: int) -> QoSProfile:
    """The subscription QoS rosbag2 requests: compatible with every offering publisher."""
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def import_message_class(type_name: str) -> type:
    """``'pkg/msg/Type'`` -> the generated Python class (needed for the type support)."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def clock_ns(data: bytes) -> int:
    """Time in ns of a serialised ``rosgraph_msgs/msg/Clock`` (CDR: header, sec, nanosec)."""
    order = "<" if data[1] == 1 else ">"  # encapsulation kind: 0x0001 CDR_LE, 0x0000 CDR_BE
    sec, nanosec = struct.unpack_from(f"{order}iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def is_hidden(topic: str) -> bool:
    """A topic with a name token starting with ``_`` (ROS convention for internal topics)."""
    return any(token.startswith("_") for token in topic.split("/"))


def default_bag_name(root: Path) -> Path:
    """``<root>/rosbag2_YYYY_MM_DD-HH_MM_SS`` (rosbag2's default), unique within ``root``."""
    base = root / time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
    candidate, index = base, 1
    while candidate.exists():
        candidate = base.with_name(f"{base.name}_{index}")
        index += 1
    return candidate


def split_request(bag_path: str | os.PathLike[str]) -> SetParameters.Request:
    """Request for ``/bag_recorder/set_parameters`` that starts a new bag at ``bag_path``."""
    request = SetParameters.Request()
    request.parameters = [Parameter("bag_path", value=str(bag_path)).to_parameter_msg()]
    return request


# --------------------------------------------------------------------------- writer thread


@dataclass
class _Command:
    """A request to the writer thread; ``done`` is set once it has been carried out."""

    kind: str  # "open", "close", "topic"
    path: Path | None = None
    topics: list[tuple[TopicInfo, str]] = field(default_factory=list)
    done: threading.Event = field(default_factory=threading.Event)
    error: str | None = None
    result: dict[str, Any] | None = None


class BagWriterThread(threading.Thread):
    """Owns the :class:`Rosbag2McapWriter`; drains a queue filled by the callbacks.

    Queue items are ``(topic, log_time, publish_time, data, sequence)`` tuples or
    :class:`_Command`; one queue keeps messages and episode boundaries in order.
    """

    def __init__(self, writer_options: dict[str, Any], logger: Any) -> None:
        super().__init__(name="bag_writer", daemon=True)
        self.queue: deque[Any] = deque()
        self.wake = threading.Event()
        self._options = writer_options
        self._logger = logger
        self._writer: Rosbag2McapWriter | None = None
        self._stopping = False
        self.committed_count = 0
        self.error: str | None = None
        self.final_summary: dict[str, Any] | None = None

    def request(self, command: _Command, timeout: float = 60.0) -> _Command:
        """Queue a command behind all queued messages and wait until it is done."""
        self.queue.append(command)
        self.wake.set()
        deadline = time.monotonic() + timeout
        while not command.done.wait(0.1):
            if not self.is_alive() or time.monotonic() > deadline:
                command.error = "the bag writer thread is not answering"
                break
        return command

    def post(self, command: _Command) -> None:
        """Queue a command without waiting for it."""
        self.queue.append(command)
        self.wake.set()

    def stop(self) -> None:
        self._stopping = True
        self.wake.set()

    def run(self) -> None:
        while True:
            busy = self._drain()
            if self._writer is not None and not self._writer.closed:
                self._guarded(self._writer.maybe_flush)
                self.committed_count = self._writer.committed_stats.message_count
            if self._stopping and not self.queue:
                break
            if not busy:
                self.wake.wait(0.02)
                self.wake.clear()
        self._finish()

    def _drain(self) -> bool:
        queue, busy = self.queue, False
        while queue:
            item = queue.popleft()
            busy = True
            if type(item) is tuple:
                self._write(item)
            else:
                self._execute(item)
        return busy

    def _write(self, item: tuple[str, int, int, bytes, int]) -> None:
        writer = self._writer
        if writer is None or writer.closed or self.error is not None:
            return
        topic, log_time, publish_time, data, sequence = item
        if not writer.has_topic(topic):
            return  # its schema could not be added (logged then): the other topics go on
        if not self._guarded(writer.write, topic, data, log_time, publish_time, sequence):
            self._logger.error(f"bag writing failed, recording stopped: {self.error}")

    def _guarded(self, func: Any, *args: Any) -> bool:
        """Run a writer call; a failure (disk full, ...) is kept in ``error``, not raised.

        Any exception is caught: this thread must outlive a bad message, or nothing would
        finalise the bag.
        """
        try:
            func(*args)
        except Exception as err:
            self.error = f"{type(err).__name__}: {err}"
            return False
        return True

    def _execute(self, command: _Command) -> None:
        try:
            if command.kind == "topic":
                self._add_topics(command.topics)
            elif command.kind == "close":
                command.result = self._close()
            elif command.kind == "open":
                command.result = self._open(command.path, command.topics)
        except Exception as err:  # reported to the caller; the thread goes on
            command.error = f"{type(err).__name__}: {err}"
        finally:
            command.done.set()

    def _open(
        self, path: Path | None, topics: list[tuple[TopicInfo, str]]
    ) -> dict[str, Any] | None:
        """Start the new bag, then close the old one: if the new one fails, the old goes on."""
        assert path is not None
        new = Rosbag2McapWriter(path, **self._options)
        try:
            closed = self._close()
        finally:
            self._writer = new
            self.error = None
            self.committed_count = 0
        self._add_topics(topics)
        return closed

    def _add_topics(self, topics: list[tuple[TopicInfo, str]]) -> None:
        if self._writer is None or self._writer.closed:
            return
        for info, definition in topics:
            try:
                self._writer.add_topic(info, definition)
            except Exception as err:  # one bad topic must not stop the others
                self._logger.error(f"cannot record {info.name}: {type(err).__name__}: {err}")

    def _close(self) -> dict[str, Any] | None:
        writer, self._writer = self._writer, None
        if writer is None or writer.closed:
            return None
        writer.close()
        return _summary(writer.path, writer.stats)

    def _finish(self) -> None:
        try:
            self.final_summary = self._close()
        except Exception as err:  # logged: shutdown must go on
            self._logger.error(f"could not finalise the bag: {type(err).__name__}: {err}")


def _summary(path: Path, stats: BagStats) -> dict[str, Any]:
    return {
        "bag_path": str(path),
        "message_count": stats.message_count,
        "topics": dict(stats.counts),
        "duration_ns": stats.duration_ns,
        "starting_time_ns": stats.first_ns,
    }


# --------------------------------------------------------------------------- node


class BagRecorder(Node):
    """The recorder node; see the module docstring for parameters and services."""

    def __init__(self, argv: list[str] | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._declare_parameters()
        try:
            check_overrides_applied(self, argv if argv is not None else sys.argv)
        except OverrideError as err:
            raise BagError(str(err)) from None
        self._check_numbers()
        self._read_filters()
        self._lower_priority(int(self._param("nice")))
        self._with_info = self._param("executor") != "events"
        self._writer = BagWriterThread(self._writer_options(), self.get_logger())
        self._writer.start()
        self._subs: dict[str, Any] = {}
        self._topic_infos: dict[str, tuple[TopicInfo, str]] = {}
        self._definitions: dict[str, str] = {}
        self._skipped: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._pre_clock: list[tuple[str, int, bytes, int]] = []
        self._recording = False
        self._bag_path: Path | None = None
        self._dropped = 0
        self._lost: dict[str, int] = {}
        # Sim time as this node last received it on /clock (ns); 0 until the first tick.
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._sim_now = 0
        self._drop_time_source_subscription()
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.create_service(Trigger, "~/status", self._on_status)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self._param("discovery_period"), self.discover, clock=steady)
        if self._param("record_on_start"):
            error = self.start_bag(self._param("bag_path"))
            if error:
                self.shutdown()
                raise BagError(error)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.discover()

    def _drop_time_source_subscription(self) -> None:
        """Leave /clock to this node's own raw subscription (see the module doc).

        Under ``use_sim_time`` rclpy's TimeSource subscribes to /clock as well, a second
        reader of a 1 kHz topic in this process that nothing here reads (the node clock is
        never used: timers run on the steady clock, log times come from ``_on_clock``). Each
        reader costs the simulator a delivery per tick on the lockstep's critical path, so
        it is removed; the node's ROS clock then stays at its last value. This reaches into
        rclpy's ``Node._time_source`` (no public API for it): if that attribute is missing
        in some rclpy, the subscription simply stays.
        """
        source = getattr(self, "_time_source", None)
        if self._sim_time and source is not None and hasattr(source, "detach_node"):
            source.detach_node()

    # -- parameters

    def _declare_parameters(self) -> None:
        fixed = ParameterDescriptor(read_only=True)
        self.declare_parameter(
            "bag_path", "", ParameterDescriptor(description="bag directory; set it to split")
        )
        for name, default in (
            ("bag_root", "bags"),
            ("record_on_start", True),
            ("exclude_regex", ""),
            ("include_hidden_topics", False),
            ("discovery_period", 0.5),
            ("queue_depth", 500),
            ("max_queue", 200_000),
            ("chunk_size", ROSBAG2_CHUNK_SIZE),
            ("compression", "zstd"),
            ("max_chunk_interval", 1.0),
            ("executor", "events"),
            ("batch_period", 0.01),
            ("nice", 0),
        ):
            self.declare_parameter(name, default, fixed)
        for name in ("topics", "topics_exclude"):
            self.declare_parameter(name, Parameter.Type.STRING_ARRAY, fixed)

    def _check_numbers(self) -> None:
        """Refuse numeric parameters that would break the node later, with one line."""
        limits = {  # name: (lowest, highest), inclusive
            "discovery_period": (1e-3, 3600.0), "batch_period": (0.0, 1.0),
            "queue_depth": (1, 1_000_000), "max_queue": (1, 100_000_000),
            "chunk_size": (1, 2**31), "max_chunk_interval": (0.0, 3600.0), "nice": (0, 19),
        }
        for name, (low, high) in limits.items():
            value = self._param(name)
            if not low <= value <= high:
                raise BagError(f"parameter {name} = {value} is outside [{low}, {high}]")
        executor = self._param("executor")
        if executor not in ("events", "single"):
            raise BagError(f"parameter executor = {executor!r}: use 'events' or 'single'")

    def _lower_priority(self, increment: int) -> None:
        """Be nicer to the CPU than the lockstep nodes: the recorder is not on their path.

        Its subscription queues and writer queue absorb the delay when it is scheduled later.
        """
        if increment <= 0:
            return
        # Linux keeps the nice value per thread: DDS has started its threads already.
        tasks = Path("/proc/self/task")
        threads = [int(t) for t in os.listdir(tasks)] if tasks.is_dir() else [0]
        for tid in threads:
            try:
                current = os.getpriority(os.PRIO_PROCESS, tid)
                os.setpriority(os.PRIO_PROCESS, tid, min(current + increment, 19))
            except OSError as err:
                self.get_logger().warning(f"cannot lower the priority of thread {tid}: {err}")

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _string_list(self, name: str) -> list[str]:
        """A string-array parameter declared without default: unset reads as empty."""
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:
            return []
        return [str(v) for v in value] if value else []

    def _read_filters(self) -> None:
        """The topic filters are read-only: read them once, not on every discovery round."""
        self._include = set(self._string_list("topics"))
        self._exclude = set(self._string_list("topics_exclude"))
        regex = str(self._param("exclude_regex"))
        try:
            self._exclude_re = re.compile(regex) if regex else None
        except re.error as err:
            raise BagError(f"exclude_regex {regex!r} is not a regular expression: {err}") from None
        self._hidden = bool(self._param("include_hidden_topics"))

    def _writer_options(self) -> dict[str, Any]:
        interval = float(self._param("max_chunk_interval"))
        return {
            "chunk_size": int(self._param("chunk_size")),
            "compression": str(self._param("compression")),
            "max_chunk_interval": interval if interval > 0 else None,
        }

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == "bag_path":
                error = self.start_bag(param.value or "")
                if error:
                    return SetParametersResult(successful=False, reason=error)
        return SetParametersResult(successful=True)

    # -- episodes

    def start_bag(self, path: str) -> str | None:
        """Finalise the current bag (if any) and start one at ``path``; the error or None."""
        target = Path(path) if path else default_bag_name(Path(self._param("bag_root")))
        command = self._writer.request(_Command("open", target, list(self._topic_infos.values())))
        if command.result is not None:
            self.get_logger().info(f"bag finalised: {command.result['bag_path']}")
        if command.error:  # the bag being recorded, if any, goes on
            return f"cannot start bag {target}: {command.error}"
        self._recording, self._bag_path = True, target
        # Cleared in place: the callbacks hold a reference to this dict.
        self._counts.clear()
        self._counts.update({name: 0 for name in self._topic_infos})
        self.get_logger().info(f"recording to {target}")
        return None

    def stop_bag(self) -> dict[str, Any] | None:
        """Finalise the current bag; its summary, or None if nothing was being recorded."""
        was_recording = self._recording
        self._flush_pre_clock(self._sim_now, final=True)
        self._set_stopped()
        command = self._writer.request(_Command("close"))
        if command.error:
            self.get_logger().error(f"finalising the bag failed: {command.error}")
        if command.result is not None:
            self.get_logger().info(f"bag finalised: {command.result['bag_path']}")
        return command.result if was_recording else None

    def _set_stopped(self) -> None:
        self._recording = False
        self._pre_clock.clear()

    def shutdown(self) -> None:
        """Finalise and stop the writer thread (call once, before destroying the node)."""
        self._flush_pre_clock(self._sim_now, final=True)
        self._recording = False
        self._writer.stop()
        self._writer.join()
        if self._writer.final_summary is not None:
            self.get_logger().info(f"bag finalised: {self._writer.final_summary['bag_path']}")

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        summary = self.stop_bag()
        response.success = summary is not None
        response.message = json.dumps(summary) if summary else "no bag was being recorded"
        return response

    def _on_status(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        response.success = self._recording
        response.message = json.dumps(self.status())
        return response

    def status(self) -> dict[str, Any]:
        return {
            "recording": self._recording,
            "bag_path": str(self._bag_path) if self._bag_path else "",
            "message_count": sum(self._counts.values()),
            "topics": dict(self._counts),
            "committed_message_count": self._writer.committed_count,
            "pending_before_clock": len(self._pre_clock),
            "dropped": self._dropped,
            "lost": dict(self._lost),
            "skipped_topics": dict(self._skipped),
            "subscribed": sorted(self._subs),
            "error": self._writer.error,
        }

    # -- discovery

    def discover(self) -> None:
        """Subscribe to every new topic that has a publisher and passes the filters."""
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or name in self._skipped:
                continue
            record = self._wanted(name)
            timing = self._sim_time and name == CLOCK_TOPIC
            if not (record or timing):
                continue
            if len(types) != 1:
                self._skip(name, f"several types {types}")
                continue
            offers = self.get_publishers_info_by_topic(name)
            if offers:
                self._subscribe(name, types[0], offers, record)

    def _wanted(self, name: str) -> bool:
        if self._include:
            return name in self._include
        if name in self._exclude:
            return False
        if self._exclude_re is not None and self._exclude_re.fullmatch(name):
            return False
        return self._hidden or not is_hidden(name)

    def _skip(self, name: str, reason: str) -> None:
        self._skipped[name] = reason
        self.get_logger().warning(f"not recording {name}: {reason}")

    def _subscribe(self, name: str, type_name: str, offers: list[Any], record: bool) -> None:
        try:
            msg_class = import_message_class(type_name)
            definition = self._definition(type_name)
        except (ImportError, AttributeError, ValueError, BagError) as err:
            self._skip(name, str(err))
            return
        type_hash = str(offers[0].topic_type_hash)
        info = TopicInfo(
            name=name,
            type=type_name,
            offered_qos_profiles=tuple(qos_to_dict(o.qos_profile) for o in offers),
            type_description_hash=type_hash if type_hash.startswith("RIHS") else
            type_hash_from_share(type_name),
        )
        qos = adapted_qos([o.qos_profile for o in offers], int(self._param("queue_depth")))
        events = SubscriptionEventCallbacks(message_lost=self._make_lost_callback(name))
        self._subs[name] = self.create_subscription(
            msg_class, name, self._make_callback(name, record), qos, raw=True,
            event_callbacks=events,
        )
        if not record:
            return  # /clock only for stamping, excluded from the bag by the filters
        self._topic_infos[name] = (info, definition)
        self._counts.setdefault(name, 0)
        self._writer.post(_Command("topic", topics=[(info, definition)]))
        self.get_logger().debug(f"subscribed to {name} [{type_name}]")

    def _definition(self, type_name: str) -> str:
        if type_name not in self._definitions:
            self._definitions[type_name] = message_definition(type_name)
        return self._definitions[type_name]

    # -- messages (hot path: keep it short, the writer thread does the rest)

    def _make_callback(self, topic: str, record_it: bool = True) -> Any:
        """The subscription callback: stamp, queue, count. Nothing else runs per message.

        With the ``single`` executor rclpy passes the message info as a second argument and
        ``publish_time`` is its DDS source timestamp; rclpy's EventsExecutor (``events``, the
        default, several times cheaper per message) does not, and ``publish_time`` is then
        ``log_time``. Under sim time this node's own ``/clock`` subscription sets the time.
        """
        queue = self._writer.queue
        max_queue = int(self._param("max_queue"))
        counts = self._counts
        sim_time = self._sim_time
        clock_topic = sim_time and topic == CLOCK_TOPIC
        wall_ns = time.time_ns

        def record(data: bytes, publish_time: int, sequence: int) -> None:
            if clock_topic:
                self._on_clock(data)
                if not record_it:
                    return
            if len(queue) >= max_queue or len(self._pre_clock) >= max_queue:
                self._dropped += 1  # the writer cannot keep up (or no /clock ever came)
                return
            log_time = self._sim_now if sim_time else wall_ns()
            if log_time == 0:
                self._pre_clock.append((topic, publish_time, data, sequence))
                return
            queue.append((topic, log_time, publish_time or log_time, data, sequence))
            counts[topic] = counts.get(topic, 0) + 1

        def on_message_with_info(data: bytes, info: dict[str, Any]) -> None:
            if self._recording:
                record(
                    data,
                    info.get("source_timestamp") or 0,
                    info.get("publication_sequence_number") or 0,
                )

        def on_message(data: bytes) -> None:
            if self._recording:
                record(data, 0, 0)

        return on_message_with_info if self._with_info else on_message

    def _make_lost_callback(self, topic: str) -> Any:
        """DDS says samples never reached this subscription (history overrun, best effort)."""

        def on_lost(info: Any) -> None:
            lost = int(getattr(info, "total_count_change", 1))
            self._lost[topic] = self._lost.get(topic, 0) + lost
            self.get_logger().warning(
                f"{lost} message(s) on {topic} lost before the recorder took them "
                f"({self._lost[topic]} in all)",
                throttle_duration_sec=5.0,
            )

        return on_lost

    def _on_clock(self, data: bytes) -> None:
        """A /clock message: the new sim time; the first one releases the held-back messages.

        The node's own clock (rclpy's TimeSource) is not used for stamping: its /clock
        subscription keeps only the newest tick (depth 1, best effort), so it can skip ticks
        under load, while this subscription sees every tick in order.
        """
        try:
            self._sim_now = clock_ns(data)
        except (struct.error, IndexError):
            return
        if self._pre_clock and self._sim_now:
            self._flush_pre_clock(self._sim_now)

    def _flush_pre_clock(self, log_time: int, final: bool = False) -> None:
        """Queue the held-back messages stamped ``log_time`` (0 only if ``final``)."""
        if not self._pre_clock or (log_time == 0 and not final):
            return
        held, self._pre_clock = self._pre_clock, []
        for topic, publish_time, data, sequence in held:
            self._writer.queue.append((topic, log_time, publish_time or log_time, data, sequence))
            self._counts[topic] = self._counts.get(topic, 0) + 1


# --------------------------------------------------------------------------- main


def _install_signal_handlers(stop: threading.Event) -> None:
    """SIGINT/SIGTERM/SIGHUP end the spin loop; repeats are ignored while finalising."""

    def handler(signum: int, frame: Any) -> None:
        if stop.is_set():
            print(f"{NODE_NAME}: finalising the bag, please wait", file=sys.stderr)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)


def _make_executor(kind: str) -> Any:
    """``events``: rclpy's EventsExecutor (fast, no message info); else SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def main(args: list[str] | None = None) -> int:
    """Entry point; returns the process exit code.

    Spins in the main thread, 0.1 s per call, so that the signal handlers (Python runs them
    in the main thread, between two calls) are seen within 0.1 s; then finalises. One call
    handles many events: far cheaper per message than ``spin_once``.
    """
    stop = threading.Event()
    _install_signal_handlers(stop)
    # rclpy's own handlers would shut the context down under our feet; we finalise first.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = BagRecorder(argv=args if args is not None else sys.argv)
    except (BagError, ParameterException) as err:  # a bad value or a wrongly typed one
        print(f"{NODE_NAME}: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = _make_executor(str(node.get_parameter("executor").value))
    executor.add_node(node)
    idle = Future()  # never done: each call below spins inside the executor, then returns
    batch = float(node.get_parameter("batch_period").value)
    try:
        while not stop.is_set():
            if batch > 0.0:
                # Messages wait in the DDS reader queues (queue_depth deep) and are taken in
                # one go: one wake-up of this process per period instead of one per message.
                stop.wait(batch)
                executor.spin_until_future_complete(idle, timeout_sec=0.0)
            else:
                executor.spin_until_future_complete(idle, timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        node.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
