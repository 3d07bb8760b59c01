"""``bag_recorder``: record every topic of the graph into rosbag2-compatible MCAP bags.

Run: ``python -m mcap_recorder.recorder_node`` (``ros2 run mcap_recorder bag_recorder``). It
idles until asked for a bag on ``~/start``. The bag format and its crash safety are described
in :mod:`mcap_recorder.writer`. Nothing here knows of any robot.

What it does
    Every ``discovery_period`` s (steady clock, so it also runs while sim time is paused) it
    lists the graph's topics and subscribes, with ``raw=True``, to each new one that has a
    publisher and passes the filters. The subscription's QoS is adapted to the offers as
    rosbag2 does (reliable / transient-local only if every publisher offers it); the offered
    profiles and the publisher's type hash (``RIHS01_...``) go into the bag. Callbacks only
    stamp the message and append it to a queue; a writer thread owns the MCAP file, so a slow
    disk or chunk compression never runs on the executor thread.

Parameters (read-only; their defaults are the shipped ``config/recorder.yaml``, installed as
``share/mcap_recorder/config/recorder.yaml``, so a node started without parameter files
behaves as one started with it)
    ``record_on_start`` (open ``<bag_root>/rosbag2_<date-time>`` at start-up, as
    ``ros2 bag record`` would; the shipped file says false: idle until ``~/start``);
    ``bag_root``; ``topics`` (string[], unset = all); ``topics_exclude`` (string[]);
    ``exclude_regex`` (full match); ``include_hidden_topics``; ``discovery_period`` (s);
    ``queue_depth`` (subscription depth); ``max_queue`` (messages waiting for the writer
    before new ones are dropped); ``chunk_size`` (bytes, rosbag2's 786432); ``compression``
    (``zstd``, ``lz4``, ``none``) and ``chunk_crc``: zstd with CRCs is this package's choice,
    ``none`` without CRC is rosbag2's default; ``max_chunk_interval`` (s: a chunk is put on
    disk at least this often, which bounds what a SIGKILL loses; 0 = only when full);
    ``executor`` (``events`` or ``single``); ``nice``; ``batch_period`` (s: the executor
    takes the waiting messages once per period instead of waking for each one; 0 = 1 ms);
    ``idle_buffer`` (s: what an idle recorder keeps of what it received, for a start whose
    floor lies in the past); ``liveliness_lease`` (s, of the status publisher).

Timestamps
    ``log_time`` is the receive time on the node's time base: sim time under
    ``use_sim_time`` (read at start-up), system time otherwise. Sim time is the latest
    ``/clock`` message this node's own raw ``/clock`` subscription received (reliable and deep,
    so it sees every tick in order; rclpy's TimeSource keeps only the newest tick and can skip
    some under load). Messages that arrive under sim time before the first ``/clock`` tick are
    held back and written, in arrival order, stamped with that first tick's time, never with
    0 (unlike rosbag2, which stamps them 0); only if the bag is closed before any tick came
    are they written stamped 0. ``/clock`` is subscribed to for this even if the filters keep
    it out of the bag. ``publish_time`` is the DDS source timestamp from the message info (the
    publisher's system clock, also under sim time, as rosbag2's recorder writes it).

Services and status (``mcap_recorder_interfaces``)
    - ``~/start`` (``StartBag``: path, start_time): finalise the bag being written, if any,
      and start one at ``path`` (``""`` = ``<bag_root>/rosbag2_<date-time>``); refused, with
      the reason, if the path exists and is not an empty directory. ``start_time`` (system
      clock) is a publish-time floor: messages published before it are never written, and
      those published since it that the idle recorder received in the last ``idle_buffer``
      s go in first, so a bag started just after an event still holds its first messages
      (0 = no floor, from now on). Asking again for the bag being written answers success.
    - ``~/stop`` (``StopBag``): take what waits in the subscriptions, finalise, answer with
      the path and message count; ``success`` false if no bag was being written.
    - ``~/status`` (``RecorderStatus``, reliable, transient local, depth 1, liveliness
      automatic with ``liveliness_lease``): published on every change (ready, start, stop,
      each chunk put on disk with the count that now survives a kill, an error, shut down),
      never per message. A client learns from its liveliness that the process died.

Shutdown
    SIGINT, SIGTERM and SIGHUP stop spinning and finalise the open bag (summary, indexes,
    ``metadata.yaml``); a second signal during finalisation is ignored, so Ctrl-C never leaves
    a half-written file. After SIGKILL see :mod:`~mcap_recorder.writer` (``bag recover``).
"""

from __future__ import annotations

import importlib
import os
import re
import signal
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from mcap_recorder_interfaces.msg import RecorderStatus
from mcap_recorder_interfaces.srv import StartBag, StopBag

from .ros_args import OverrideError, check_overrides_applied
from .writer import (
    BagError,
    BagStats,
    MessageDefinition,
    Rosbag2McapWriter,
    TopicInfo,
    full_definition,
    qos_profile,
    search_prefixes,
    type_hash_from_share,
)

NODE_NAME = "bag_recorder"
CLOCK_TOPIC = "/clock"
DEFAULTS_FILE = "recorder.yaml"
#: Parameters the shipped file must give (the one home of their defaults).
REQUIRED = ("use_sim_time", "record_on_start", "bag_root", "exclude_regex",
            "include_hidden_topics", "discovery_period", "queue_depth", "max_queue",
            "chunk_size", "compression", "chunk_crc", "max_chunk_interval", "executor",
            "batch_period", "nice", "idle_buffer", "liveliness_lease")
#: A message on its way to the bag: (topic, log_time, publish_time, CDR data, sequence).
_Item = tuple[str, int, int, bytes, int]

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


def shipped_defaults() -> dict[str, Any]:
    """The parameter values of the shipped ``recorder.yaml``: the one home of the defaults.

    Looked for as ``share/mcap_recorder/config/recorder.yaml`` on the install prefixes (where
    the package installs it), else in the source tree's ``config/``. A node started without
    parameter files so behaves as one started with the shipped file.
    """
    candidates = [prefix / "share" / "mcap_recorder" / "config" / DEFAULTS_FILE
                  for prefix in search_prefixes()]
    candidates.append(Path(__file__).resolve().parents[3] / "config" / DEFAULTS_FILE)
    for path in candidates:
        if path.is_file():
            try:
                tree = yaml.safe_load(path.read_text("utf-8"))
                return dict(tree["/**"]["ros__parameters"])
            except (yaml.YAMLError, KeyError, TypeError) as err:
                raise BagError(f"{path} is not a parameter file of the recorder: {err}") from None
    raise BagError(f"no {DEFAULTS_FILE} (share/mcap_recorder/config) on the install prefixes")


def time_msg_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` in ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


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

    def __init__(self, writer_options: dict[str, Any], logger: Any,
                 on_commit: Any = None) -> None:
        super().__init__(name="bag_writer", daemon=True)
        self._on_commit = on_commit  # called (this thread) with the count after each chunk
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
                committed = self._writer.committed_stats.message_count
                if committed != self.committed_count:
                    self.committed_count = committed
                    if self._on_commit is not None:
                        self._on_commit(committed)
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

    def __init__(self, argv: list[str] | None = None, fed_topics: Iterable[str] = (),
                 **kwargs: Any) -> None:
        """``fed_topics``: topics the process hosting this node hands over through
        :meth:`feed` (see :mod:`~mcap_recorder.in_process`) instead of a DDS reader."""
        super().__init__(NODE_NAME, **kwargs)
        self._defaults = shipped_defaults()
        self._declare_parameters()
        try:
            check_overrides_applied(self, argv if argv is not None else sys.argv)
        except OverrideError as err:
            raise BagError(str(err)) from None
        self._check_numbers()
        self._read_filters()
        self._fed_topics = frozenset(fed_topics)
        # (received wall ns, topic, CDR data, publish wall ns, sequence) from the host thread.
        self._fed: deque[tuple[int, str, bytes, int, int]] = deque()
        self._fed_tried: set[str] = set()  # fed topics looked up since the last discovery
        if self._fed_topics:  # hosted: a nice value would slow the host's threads too
            if int(self._param("nice")) > 0:
                self.get_logger().warning("nice is ignored in another node's process")
        else:
            self._lower_priority(int(self._param("nice")))
        self._subs: dict[str, Any] = {}
        self._callbacks: dict[str, Any] = {}
        self._topic_infos: dict[str, tuple[TopicInfo, MessageDefinition]] = {}
        self._definitions: dict[str, MessageDefinition] = {}
        self._skipped: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        # Messages received under sim time before the first /clock tick: (item, receive mono ns).
        self._pre_clock: deque[tuple[_Item, int]] = deque()
        # What an idle recorder received in the last idle_buffer s (receive mono ns last).
        self._ring: deque[tuple[_Item, int]] = deque()
        self._idle_ns = int(float(self._param("idle_buffer")) * 1e9)
        self._poll_limit = int(self._param("queue_depth"))
        self._recording = False
        self._floor_ns = 0
        self._bag_path: Path | None = None
        self._dropped = 0
        self._before_floor = 0
        self._lost: dict[str, int] = {}
        self._last_error: str | None = None
        # Sim time as this node last received it on /clock (ns); 0 until the first tick.
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._sim_now = 0
        self._drop_time_source_subscription()
        self._status_pub = self.create_publisher(RecorderStatus, "~/status", self._status_qos())
        self._writer = BagWriterThread(self._writer_options(), self.get_logger(),
                                       on_commit=self._on_commit)
        self._writer.start()
        self.create_service(StartBag, "~/start", self._on_start)
        self.create_service(StopBag, "~/stop", self._on_stop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self._param("discovery_period"), self._on_discovery_timer, clock=steady)
        if self._param("record_on_start"):
            error = self.start_bag("", 0)
            if error:
                self.shutdown()
                raise BagError(error)
        else:
            self._publish_status("ready")
        self.discover()

    def _status_qos(self) -> QoSProfile:
        """Latched for late joiners; its liveliness lease tells a client at once that this
        process is gone (a SIGKILL leaves no goodbye), while DDS keeps asserting it for us
        however busy this node's thread is."""
        return QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
            liveliness=LivelinessPolicy.AUTOMATIC,
            liveliness_lease_duration=Duration(seconds=float(self._param("liveliness_lease"))),
        )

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
        """Declare every parameter with the shipped file's value as its default."""
        fixed = ParameterDescriptor(read_only=True)
        for name, value in self._defaults.items():
            if name == "use_sim_time":
                continue
            self.declare_parameter(name, value, fixed)
        for name in ("topics", "topics_exclude"):
            if not self.has_parameter(name):
                self.declare_parameter(name, Parameter.Type.STRING_ARRAY, fixed)
        missing = sorted(set(REQUIRED) - set(self._defaults))
        if missing:
            raise BagError(f"{DEFAULTS_FILE} lacks {', '.join(missing)}")
        # use_sim_time is rclpy's own: declared already, from the command line/file if given
        # there, else False; the shipped file's value then wins over rclpy's False.
        overrides = getattr(self, "_parameter_overrides", {})
        if "use_sim_time" in self._defaults and "use_sim_time" not in overrides:
            self.set_parameters([Parameter("use_sim_time",
                                           value=bool(self._defaults["use_sim_time"]))])

    def _check_numbers(self) -> None:
        """Refuse numeric parameters that would break the node later, with one line."""
        limits = {  # name: (lowest, highest), inclusive
            "discovery_period": (1e-3, 3600.0), "batch_period": (0.0, 1.0),
            "queue_depth": (1, 1_000_000), "max_queue": (1, 100_000_000),
            "chunk_size": (1, 2**31), "max_chunk_interval": (0.0, 3600.0), "nice": (0, 19),
            "idle_buffer": (0.0, 600.0), "liveliness_lease": (0.05, 3600.0),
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
            "chunk_crc": bool(self._param("chunk_crc")),
            "max_chunk_interval": interval if interval > 0 else None,
        }

    # -- status

    def _publish_status(self, text: str = "", count: int | None = None) -> None:
        msg = RecorderStatus()
        msg.state = RecorderStatus.RECORDING if self._recording else RecorderStatus.IDLE
        msg.path = str(self._bag_path) if self._recording and self._bag_path else ""
        msg.message_count = sum(self._counts.values()) if count is None else int(count)
        msg.text = text
        self._status_pub.publish(msg)

    def _on_commit(self, committed: int) -> None:
        """A chunk reached the disk (writer thread): say how much survives a kill now."""
        if self._recording:
            self._publish_status("", committed)

    def _on_discovery_timer(self) -> None:
        error = self._writer.error
        if error and error != self._last_error:
            self._last_error = error
            self._publish_status(f"bag writing failed, recording stopped: {error}")
        self.discover()

    # -- episodes

    def start_bag(self, path: str, floor_ns: int) -> str | None:
        """Start a bag at ``path`` (finalising the current one); the error or None.

        ``floor_ns`` (system clock, 0 = none) is the publish-time floor: what the idle ring
        buffer holds from it on goes into the new bag first, and nothing published before it
        is written. Asking again for the bag being written is answered as done (idempotent:
        a client may re-send a request whose answer was lost).
        """
        target = (Path(path) if path else default_bag_name(Path(self._param("bag_root"))))
        target = target.expanduser().absolute()
        if self._recording and target == self._bag_path:
            return None
        if self._recording:
            self._drain()  # what reached this process before the split is the old bag's
        command = self._writer.request(_Command("open", target, list(self._topic_infos.values())))
        if command.result is not None:
            self.get_logger().info(f"bag finalised: {command.result['bag_path']}")
        if command.error:  # the bag being recorded, if any, goes on
            return f"cannot start bag {target}: {command.error}"
        self._recording, self._bag_path, self._floor_ns = True, target, max(int(floor_ns), 0)
        self._before_floor = 0
        # Cleared in place: the callbacks hold a reference to this dict.
        self._counts.clear()
        self._counts.update({name: 0 for name in self._topic_infos})
        self._take_ring()
        self.get_logger().info(f"recording to {target}")
        self._publish_status(f"recording to {target}")
        return None

    def _take_ring(self) -> None:
        """Into the new bag: what the idle recorder kept, published since the floor."""
        ring, self._ring = self._ring, deque()
        floor = self._floor_ns
        if floor == 0:  # no floor: from now on
            self._pre_clock.clear()
            return
        for item, _ in ring:
            self._enqueue(item)
        self._pre_clock = deque(e for e in self._pre_clock if e[0][2] >= floor)

    def stop_bag(self) -> dict[str, Any] | None:
        """Finalise the current bag; its summary, or None if nothing was being recorded.

        What waits in the subscriptions' queues is taken first, so the bag holds every
        message that reached this process before the stop.
        """
        was_recording = self._recording
        if was_recording:
            self._drain()
        self._flush_pre_clock(self._sim_now, final=True)
        self._set_stopped()
        command = self._writer.request(_Command("close"))
        if command.error:
            self.get_logger().error(f"finalising the bag failed: {command.error}")
        if command.result is not None:
            self.get_logger().info(f"bag finalised: {command.result['bag_path']}")
            self._publish_status(
                f"finalised {command.result['bag_path']}: "
                f"{command.result['message_count']} messages",
                command.result["message_count"])
        return command.result if was_recording else None

    def _drain(self) -> None:
        """Take every message waiting in the DDS reader queues."""
        self.poll()

    @property
    def subscriptions(self) -> Any:
        """The subscriptions an executor may take from: not the recorded ones (see poll)."""
        polled = set(map(id, self._subs.values())) if hasattr(self, "_subs") else set()
        return (sub for sub in super().subscriptions if id(sub) not in polled)

    def poll(self) -> int:
        """Take what waits in every recorded topic's reader queue, in order of reception.

        The recorded subscriptions are kept from the executor (see ``subscriptions``) and
        taken here, once per ``batch_period``, because the message info (the DDS source
        timestamp, rosbag2's publish_time) comes only with a take: rclpy's EventsExecutor
        fails on two-argument raw callbacks (SystemError), and taking in batches costs far
        less per message than an executor callback anyway. The batch is handled in the order
        DDS received it (its reception timestamp), across topics, so each message gets the
        sim time of the last /clock tick that arrived before it. At most ``queue_depth``
        messages per topic per call, so a busy topic cannot hold the loop.
        """
        batch: list[tuple[int, int, str, bytes, dict[str, Any]]] = []
        self._take_fed(batch)
        for name, sub in list(self._subs.items()):
            for _ in range(self._poll_limit):
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    break
                data, info = taken
                batch.append((info.get("received_timestamp") or 0, len(batch), name, data, info))
        batch.sort()
        callbacks = self._callbacks
        for _, _, name, data, info in batch:
            callbacks[name](data, info)
        return len(batch)

    def feed(self, topic: str, data: bytes, publish_time: int, sequence: int = 0) -> None:
        """A message of a fed topic, as the hosting process published or received it.

        Thread-safe (a deque append): the host calls it from its own thread, and
        :meth:`poll` takes it with the DDS readers' messages, in order of reception.
        ``publish_time`` (wall ns) stands for the DDS source timestamp. A topic not
        discovered yet is not recorded, as a topic without a DDS reader yet would not be.
        """
        self._fed.append((time.time_ns(), topic, data, publish_time, sequence))

    def _take_fed(self, batch: list[tuple[int, int, str, bytes, dict[str, Any]]]) -> None:
        """Into ``batch``: what the host fed since the last poll (see :meth:`feed`).

        A fed topic the periodic discovery has not reached yet is looked up at once: the
        host has its message, so the graph knows its publisher, and none is lost between
        the host's first message and the next discovery round.
        """
        fed, known, tried = self._fed, self._callbacks, self._fed_tried
        while fed:
            received, topic, data, publish_time, sequence = fed.popleft()
            if topic not in known and topic not in self._skipped and topic not in tried:
                tried.add(topic)  # once per discovery round: a filtered-out topic stays out
                types = dict(self.get_topic_names_and_types()).get(topic)
                if types:
                    self._consider(topic, types)
            if topic in known:
                batch.append((received, len(batch), topic, data, {
                    "source_timestamp": publish_time,
                    "publication_sequence_number": sequence}))

    def _take_fed_only(self) -> None:
        """What the host fed, handled as :meth:`poll` would (no DDS take)."""
        batch: list[tuple[int, int, str, bytes, dict[str, Any]]] = []
        self._take_fed(batch)
        for _, _, name, data, info in sorted(batch):
            self._callbacks[name](data, info)

    def _set_stopped(self) -> None:
        self._recording = False
        self._floor_ns = 0
        self._pre_clock.clear()
        self._ring.clear()

    def shutdown(self) -> None:
        """Finalise and stop the writer thread (call once, before destroying the node).

        With the context already shut down (a host process ending) the DDS queues can no
        longer be taken and no status goes out, but the bag is finalised all the same.
        """
        alive = self.context.ok()
        if self._recording and alive:
            self._drain()
        elif self._recording:
            self._take_fed_only()
        self._flush_pre_clock(self._sim_now, final=True)
        self._recording = False
        self._writer.stop()
        self._writer.join()
        summary = self._writer.final_summary
        if summary is not None:
            self.get_logger().info(f"bag finalised: {summary['bag_path']}")
        if not alive:
            return
        self._publish_status("shut down" + (f": finalised {summary['bag_path']}, "
                                            f"{summary['message_count']} messages"
                                            if summary else ""))

    def _on_start(self, request: StartBag.Request, response: StartBag.Response) -> Any:
        error = self.start_bag(request.path, time_msg_ns(request.start_time))
        response.success = error is None
        response.message = error or ""
        response.path = str(self._bag_path) if error is None and self._bag_path else ""
        return response

    def _on_stop(self, request: StopBag.Request, response: StopBag.Response) -> Any:
        summary = self.stop_bag()
        response.success = summary is not None
        response.message = "" if summary else "no bag was being written"
        response.path = summary["bag_path"] if summary else ""
        response.message_count = summary["message_count"] if summary else 0
        return response

    # -- discovery

    def discover(self) -> None:
        """Subscribe to every new topic that has a publisher and passes the filters."""
        self._fed_tried.clear()
        for name, types in self.get_topic_names_and_types():
            if name not in self._callbacks and name not in self._skipped:
                self._consider(name, types)

    def _consider(self, name: str, types: list[str]) -> None:
        """Subscribe to (or, if fed, register) a topic not seen yet, if it is wanted."""
        record = self._wanted(name)
        timing = self._sim_time and name == CLOCK_TOPIC
        if not (record or timing):
            return
        if len(types) != 1:
            self._skip(name, f"several types {types}")
            return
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
        callback = self._make_callback(name, record)
        self._callbacks[name] = callback
        if name not in self._fed_topics:  # a fed topic comes through feed(): no DDS reader
            self._subs[name] = self.create_subscription(
                msg_class, name, callback, qos, raw=True, event_callbacks=events,
            )
        if not record:
            return  # /clock only for stamping, excluded from the bag by the filters
        self._topic_infos[name] = (info, definition)
        self._counts.setdefault(name, 0)
        self._writer.post(_Command("topic", topics=[(info, definition)]))
        self.get_logger().debug(f"subscribed to {name} [{type_name}]")

    def _definition(self, type_name: str) -> MessageDefinition:
        if type_name not in self._definitions:
            self._definitions[type_name] = full_definition(type_name)
        return self._definitions[type_name]

    # -- messages (hot path: keep it short, the writer thread does the rest)

    def _make_callback(self, topic: str, record_it: bool = True) -> Any:
        """What :meth:`poll` does with each message: stamp, then queue (recording) or keep.

        ``publish_time`` is the take's DDS source timestamp (the publisher's system clock,
        also under sim time, as rosbag2 records it); the start floor compares with it.
        """
        queue = self._writer.queue
        max_queue = int(self._param("max_queue"))
        sim_time = self._sim_time
        clock_topic = sim_time and topic == CLOCK_TOPIC
        wall_ns, mono_ns = time.time_ns, time.monotonic_ns

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            if clock_topic:
                self._on_clock(data)
                if not record_it:
                    return
            received = wall_ns()
            publish_time = info.get("source_timestamp") or received
            item = (topic, self._sim_now if sim_time else received, publish_time, data,
                    info.get("publication_sequence_number") or 0)
            if sim_time and self._sim_now == 0:
                self._hold(self._pre_clock, item, mono_ns(), max_queue)
            elif not self._recording:
                self._hold(self._ring, item, mono_ns(), max_queue)
            elif len(queue) >= max_queue:
                self._dropped += 1  # the writer cannot keep up
            else:
                self._enqueue(item)

        return on_message

    def _enqueue(self, item: _Item) -> None:
        """Into the bag being written, unless published before its floor."""
        if item[2] < self._floor_ns:
            self._before_floor += 1  # e.g. the previous episode's last state, late
            return
        self._writer.queue.append(item)
        self._counts[item[0]] = self._counts.get(item[0], 0) + 1

    def _hold(self, held: deque[tuple[_Item, int]], item: _Item, now: int, cap: int) -> None:
        """Keep ``item`` while idle (or before the first tick): the last idle_buffer s only."""
        if not self._recording and self._idle_ns == 0:
            return
        held.append((item, now))
        while held and (len(held) > cap or (not self._recording and
                                            now - held[0][1] > self._idle_ns)):
            held.popleft()
            if self._recording:
                self._dropped += 1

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
        """The held-back messages, stamped ``log_time`` (0 only if ``final``): into the bag
        when recording, else into the idle ring."""
        if not self._pre_clock or (log_time == 0 and not final):
            return
        held, self._pre_clock = self._pre_clock, deque()
        for (topic, _, publish_time, data, sequence), received in held:
            item = (topic, log_time, publish_time, data, sequence)
            if self._recording:
                self._enqueue(item)
            else:
                self._ring.append((item, received))


# --------------------------------------------------------------------------- main


class SignalFlag:
    """The main loop's stop flag, which a signal handler may set.

    Not a :class:`threading.Event`: its ``set()`` takes the lock its ``wait()`` holds while
    waking up, and Python runs a handler in the main thread wherever it is, so a signal
    landing inside the loop's ``stop.wait(batch_period)`` deadlocked the recorder in
    ``Event.set`` (caught by py-spy in ``test_signal_finalises_the_bag``, 1 run in ~35 on a
    loaded machine). Here ``set()`` is one assignment and ``wait()`` a sleep, which a signal
    does not cut short (PEP 475): the loop sees the flag within a ``batch_period``.
    """

    def __init__(self) -> None:
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def wait(self, timeout: float) -> bool:
        if not self._set:
            time.sleep(timeout)
        return self._set


def _install_signal_handlers(stop: SignalFlag) -> None:
    """SIGINT/SIGTERM/SIGHUP end the spin loop; repeats are ignored while finalising."""

    def handler(signum: int, frame: Any) -> None:
        if stop.is_set():
            print(f"{NODE_NAME}: finalising the bag, please wait", file=sys.stderr)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)


def _make_executor(kind: str, context: Any = None) -> Any:
    """``events``: rclpy's EventsExecutor (fast, no message info); else SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_recorder(node: BagRecorder, stop: threading.Event | SignalFlag) -> None:
    """Run ``node`` until ``stop`` is set or its context shuts down (it is not finalised).

    Spins once per ``batch_period`` (services, timers), then takes the recorded messages
    (:meth:`BagRecorder.poll`): one wake-up per period instead of one per message, the
    messages waiting meanwhile in the DDS reader queues (``queue_depth`` deep) and in the
    fed queue. Used by :func:`main` in the main thread and by
    :class:`~mcap_recorder.in_process.InProcessRecorder` in a thread of its host.
    """
    executor = _make_executor(str(node.get_parameter("executor").value), node.context)
    executor.add_node(node)
    idle = Future()  # never done: each call below spins inside the executor, then returns
    batch = float(node.get_parameter("batch_period").value)
    try:
        while not stop.is_set() and node.context.ok():
            stop.wait(batch if batch > 0.0 else 0.001)
            executor.spin_until_future_complete(idle, timeout_sec=0.0)
            node.poll()
    except ExternalShutdownException:
        pass


def main(args: list[str] | None = None) -> int:
    """Entry point; returns the process exit code.

    Spins in the main thread (:func:`spin_recorder`); the signal handlers (Python runs them
    in the main thread, between two calls) are so seen within a ``batch_period``; then
    finalises.
    """
    stop = SignalFlag()
    _install_signal_handlers(stop)
    # rclpy's own handlers would shut the context down under our feet; we finalise first.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = BagRecorder(argv=args if args is not None else sys.argv)
    except (BagError, ParameterException) as err:  # a bad value or a wrongly typed one
        print(f"{NODE_NAME}: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        spin_recorder(node, stop)
    finally:
        node.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
