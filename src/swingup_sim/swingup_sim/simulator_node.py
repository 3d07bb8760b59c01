"""The ``simulator`` node: the arm + bar simulation (:mod:`swingup_sim.simulator`) on ROS.

Parameters: ``bar.*`` (:class:`~swingup_core.bar.BarParams`, ``config/bar.yaml``),
``sim.*`` (:class:`~swingup_sim.simulator.SimConfig`) and the node's own
:class:`NodeConfig` (both in ``config/sim.yaml``). They are read at start-up; a bad value
makes the node print one line naming it and exit with status 2. Run-time changes are
refused (a new model needs a restart). ``config/sim.yaml`` is a ``/**`` section so that a
plain ``-p lockstep:=false`` on the command line overrides it (in Jazzy ``-p`` is a ``/**``
override, which would lose against node-named entries).

Interfaces (reliable QoS, keep-last 10):

- publishes ``/swingup/object_state`` (ObjectState), ``/clock`` (sim time), ``/joint_states``
  (the 3 arm joints and ``bar_joint``, the true state even when imperfections make the
  published ObjectState a measured one; velocity = the true joint velocities, effort = the
  arm torques applied, after saturation, and the jaws' friction torque),
  ``/swingup/markers`` (arm links, gripper, bar; every ``marker_decimation`` steps) and
  ``/swingup/sim/ignored_commands`` (std_msgs/UInt64, transient-local: how many commands
  were ignored so far) and ``/swingup/sim/status`` (SimStatus, transient-local depth 1, on
  change only, never per step): IDLE after a reset until the episode moves, RUNNING while
  it steps, AT_REST once its arm is at rest with the bar held under an idle command (DONE,
  ABORTED, IDLE: the stepping has ended), HELD with the fault when a fault stopped it (the
  workspace edge at once; the watchdog and the protective stop once the safe stop has
  braked the arm to rest). AT_REST and HELD carry the episode's peak joint speed and
  effort ratios against the URDF limits and the limiting joint. Every HELD (a fault) also
  goes out on ``/swingup/sim/fault`` (SimStatus, transient-local depth 1: a late
  subscriber gets the last fault);
- subscribes ``/swingup/command`` (GripperCommand);
- serves ``/swingup/sim/reset`` (ResetSim): a new episode. Its ``first_publish_time`` is
  the system clock (``time.time_ns()``) just before the episode's first message (its IDLE
  status, then its first /clock and state): an episode bag starts there.

Recording (``record_in_process``, on by default, issue 14): the node hosts the bag recorder
(:class:`mcap_recorder.in_process.InProcessRecorder`: node ``bag_recorder``, its services,
status and parameters) on a thread of this process. The four 1 kHz topics (``/clock``, the
state, the joint states, the command) are serialised at publish (the command: its CDR bytes
as received) and handed to its writer, so recording them adds no DDS reader, i.e. no
delivery on the lockstep's critical path; it records every other topic over DDS into the
same bag. Then start no separate ``bag_recorder`` (the names would clash: the node table's
``recorder_dds`` profile turns this off for one, ``swingup_bringup.nodes``); ``-p`` values
naming a recorder parameter (``bag_root``, ``chunk_size``, ...) reach it from this node's
command line. Stopping the node (SIGINT, SIGTERM) finalises the open bag.

Lockstep (default): after publishing the state of step k the node advances one control
period only when a command with ``step == k`` and the current ``episode`` arrives, so the
simulation is deterministic whatever the machine's load. An idle command (IDLE, DONE or
ABORTED) while arm and bar are at rest does not advance it: an idle graph costs no CPU.
Other commands are ignored, counted and logged at debug level. While it waits, it
re-publishes the current state every ``republish_period`` wall seconds (on a timer of
that period, whenever nothing was published since its last tick), so a controller that
joins late can start. With ``lockstep: false`` it free-runs on a wall timer at
``real_time_factor`` with the latest command of the episode.

Safe state: if no valid command arrives for ``command_timeout`` wall seconds while a
regrasp is in motion (the last command's phase is IMPACT, SWING, CATCH or BRAKE, or the
arm or bar is not at rest), the node puts the simulator in its safe state
(:meth:`~swingup_sim.simulator.Simulator.safe_stop`: bar clamped at ``max_normal_force``,
pivot braked to rest) and steps it itself in real time, publishing every state, until the
arm is at rest; then it keeps re-publishing. Commands are ignored until the next reset.
Its status is HELD (FAULT_WATCHDOG) once the arm is at rest. Time the simulator itself did
not run (a watchdog tick more than a period late: the process was descheduled or stopped) is
not counted as the controller's silence: after such a stall the controller's answer can still
be queued behind the tick, and in lockstep the physics did not advance meanwhile.

Protective stop (``sim.limits: urdf``, the default): when a joint passes its URDF velocity
limit the simulator clamps the bar and brakes the arm itself (``Simulator.fault``); the node
logs it, steps the braking in real time as for the watchdog (commands are ignored until the
next reset) and publishes HELD (FAULT_PROTECTIVE_STOP: the joint, its speed, the limit and
the reason naming them) once the arm is at rest. If the pivot reaches the edge
of the arm's workspace the simulator refuses to continue; the node logs it, publishes HELD
(FAULT_WORKSPACE, the pivot's x and the limit it passed) and keeps re-publishing the last
state until a reset.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, fields

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt64
from visualization_msgs.msg import Marker, MarkerArray

from swingup_core import arm as arm_model
from swingup_core import ros_params
from swingup_core.bar import BarParams
from swingup_core.params import ConfigError, doc, require_positive, shipped
from swingup_interfaces.msg import GripperCommand, ObjectState, SimStatus
from swingup_interfaces.srv import ResetSim
from swingup_sim.imperfections import Imperfections, ImperfectPlant
from swingup_sim.simulator import SimConfig, SimState, Simulator, WorkspaceError

NODE_NAME = "simulator"
STATE_TOPIC = "/swingup/object_state"
COMMAND_TOPIC = "/swingup/command"
RESET_SERVICE = "/swingup/sim/reset"
MARKER_TOPIC = "/swingup/markers"
JOINT_TOPIC = "/joint_states"
CLOCK_TOPIC = "/clock"
IGNORED_TOPIC = "/swingup/sim/ignored_commands"
STATUS_TOPIC = "/swingup/sim/status"
FAULT_TOPIC = "/swingup/sim/fault"
FRAME = "world"
#: The 1 kHz topics the in-process recorder takes from this node, not over DDS.
FED_TOPICS = (CLOCK_TOPIC, STATE_TOPIC, JOINT_TOPIC, COMMAND_TOPIC)
#: Phases of a regrasp in motion (GripperCommand): the watchdog guards these, and lockstep
#: steps them from rest (PROBE: the bar identified before the impact starts at rest).
ACTIVE_PHASES = frozenset(
    (GripperCommand.PROBE, GripperCommand.IMPACT, GripperCommand.SWING, GripperCommand.CATCH,
     GripperCommand.BRAKE)
)
_RUNNING = SimStatus.RUNNING
#: Most steps a wall-timer tick may take to catch up with real time.
MAX_CATCH_UP = 20


@dataclass(frozen=True)
@shipped("sim.yaml")
class NodeConfig:
    """The node's own settings (``config/sim.yaml``, no prefix)."""

    lockstep: bool = doc(
        "advance only on the command answering the last state (false: free-run)")
    real_time_factor: float = doc(
        "free-running mode: sim seconds per wall second, dimensionless")
    command_timeout: float = doc(
        "wall time without a valid command, while in motion, before the safe stop, s")
    republish_period: float = doc(
        "wall period of re-publishing the state while waiting for a command, s")
    marker_decimation: int = doc("publish the markers every this many steps (33: 30 Hz), steps")
    record_in_process: bool = doc(
        "host the bag recorder (node bag_recorder) in this process: the 1 kHz topics reach "
        "its writer without a DDS reader (false: a separate bag_recorder, if any, over DDS)")
    initial_theta: float = doc(
        "first episode's bar angle relative to the gripper, rad")
    initial_pitch: float = doc("first episode's gripper pitch, rad")
    initial_theta_goal: float = doc(
        "first episode's goal angle, rad (NaN: none)")

    def __post_init__(self) -> None:
        require_positive(self, "real_time_factor", "command_timeout", "republish_period")
        if self.marker_decimation < 1:
            raise ValueError(f"marker_decimation must be >= 1, got {self.marker_decimation}")


def _stamp(t: float) -> TimeMsg:
    sec, nanosec = divmod(round(t * 1e9), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


def _time_ns(ns: int) -> TimeMsg:
    sec, nanosec = divmod(ns, 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


class SimulatorNode(Node):
    """The simulator on the graph (see the module doc)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.bar = ros_params.declare(self, BarParams, "bar.")
        self.cfg = ros_params.declare(self, SimConfig, "sim.")
        self.node_cfg = ros_params.declare(self, NodeConfig)
        self._declared = {
            prefix + f.name
            for prefix, cls in (("bar.", BarParams), ("sim.", SimConfig), ("", NodeConfig))
            for f in fields(cls)
        }
        self.add_on_set_parameters_callback(self._refuse_changes)
        # Episode numbers must not repeat when the simulator restarts (the controller and the
        # supervisor tell episodes apart by them): start from a number derived from the
        # clock, 10 per second, far ahead of any previous run's count.
        first = int(time.time() * 10.0) % 2**31
        self.sim = Simulator(self.bar, self.cfg, first_episode=first)
        self.sim = self._imperfect(self.sim)  # imperfections.*: all off by default
        self._measured = isinstance(self.sim, ImperfectPlant)  # /joint_states: the true one
        ros_params.guard(self, {"bar.": BarParams, "sim.": SimConfig, "": NodeConfig,
                                "imperfections.": Imperfections})  # a bad value: why
        n = self.node_cfg
        try:
            state = self.sim.reset(n.initial_theta, n.initial_pitch, n.initial_theta_goal)
        except ValueError as exc:
            raise ConfigError(f"initial episode: {exc}") from None
        self.ignored_commands = 0
        self._phase = GripperCommand.IDLE
        self._latest = (0.0, self.cfg.max_normal_force)
        self._t_offset = self._last_t = 0.0  # s: sim time = offset + the episode's own t
        self._last_valid = time.monotonic()
        self._published = False  # a state went out since the last re-publish tick
        self._faulted = False
        self._stop_seen = False  # the episode's safe stop has been seen (one log, one timer)
        self._status = SimStatus.IDLE
        self._watchdog = (math.nan, n.command_timeout)  # (waited, limit) of the safe stop, s
        self._last_tick = time.monotonic()  # the watchdog's previous tick (wall, s)
        self._tick = n.command_timeout / 5.0  # the watchdog's period (wall, s)
        self._run_timer = None
        self._draw_data = self.sim.arm.model.createData()
        self._bag = None  # the in-process recorder (record_in_process), else None
        self._make_interfaces()
        self._make_messages()
        if n.record_in_process:
            self._bag = self._host_recorder()
        self._set_status(SimStatus.IDLE)
        self._publish(state, markers=True)
        # Two timers: a re-publish tick that compared wall times with its own period skipped
        # every tick that ran a little early, so the gaps alternated 0.1 and 0.2 s.
        self.create_timer(self._tick, self._on_watchdog)
        self.create_timer(n.republish_period, self._on_republish)
        if not n.lockstep:
            self._start_running(n.real_time_factor)
        mode = "lockstep" if n.lockstep else f"free-running x{n.real_time_factor:g}"
        self.get_logger().info(
            f"simulator ready ({mode}, {self.cfg.substeps} substeps of "
            f"{self.cfg.physics_dt * 1e3:g} ms per {self.cfg.control_dt * 1e3:g} ms step); "
            f"episode {state.episode} at pivot x = {state.pivot_position:.3f} m"
        )

    # ------------------------------------------------------------------ set-up

    def _imperfect(self, sim: Simulator):
        """The ``imperfections.*`` group (:mod:`swingup_sim.imperfections`, all off by
        default, ``config/imperfections.yaml``): when one is on, the node publishes the
        measured state (noisy, late bar) and the commands pass through the gripper's delay
        and lag and the arm's acceleration limit (:class:`ImperfectPlant`). The model
        mismatch fields belong to the controller (give it other ``bar.*``): refused here."""
        imp = ros_params.declare(self, Imperfections, "imperfections.")
        self._declared |= {f"imperfections.{f.name}" for f in fields(Imperfections)}
        if imp.model_active:
            raise ConfigError("imperfections: the model mismatch (mass_error, inertia_error, "
                              "com_offset_error, nu_error) is the controller's: give the "
                              "controller node other bar.* values instead")
        self.imperfections = imp
        if not imp.plant_active:
            return sim
        try:
            return ImperfectPlant(sim, imp)
        except ValueError as exc:
            raise ConfigError(f"imperfections: {exc}") from None

    def _make_interfaces(self) -> None:
        qos = QoSProfile(
            depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
        )
        latched = QoSProfile(
            depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        # No QoS event handlers on the publishers: rclpy's default ones (which only log an
        # incompatible QoS or type, as the subscriber's own handler also does) are two
        # waitables each that the executor re-adds to its wait set at every wake-up, i.e.
        # on every step (about 10 % of the node's CPU per step, docs/performance.md).
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        pub = self.create_publisher
        self._pub_state = pub(ObjectState, STATE_TOPIC, qos, event_callbacks=quiet)
        self._pub_clock = pub(Clock, CLOCK_TOPIC, qos, event_callbacks=quiet)
        self._pub_joints = pub(JointState, JOINT_TOPIC, qos, event_callbacks=quiet)
        self._pub_markers = pub(MarkerArray, MARKER_TOPIC, qos, event_callbacks=quiet)
        self._pub_ignored = pub(UInt64, IGNORED_TOPIC, latched, event_callbacks=quiet)
        self._pub_status = pub(SimStatus, STATUS_TOPIC, latched, event_callbacks=quiet)
        self._pub_fault = pub(SimStatus, FAULT_TOPIC, latched, event_callbacks=quiet)
        # A deep command queue: stale or foreign commands arriving in a burst while this
        # process is descheduled must not push the one real answer out of a keep-last 10.
        commands = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_LAST)
        if self.node_cfg.record_in_process:  # the CDR bytes go to the bag as received
            self.create_subscription(GripperCommand, COMMAND_TOPIC, self._on_command_data,
                                     commands, raw=True)
        else:
            self.create_subscription(GripperCommand, COMMAND_TOPIC, self._on_command, commands)
        self.create_service(ResetSim, RESET_SERVICE, self._on_reset)
        self._pub_ignored.publish(UInt64(data=0))

    def _make_messages(self) -> None:
        """Message objects reused every step (publish serialises them synchronously)."""
        self._state_msg = ObjectState()
        self._state_msg.header.frame_id = FRAME
        self._clock_msg = Clock()
        self._joint_msg = JointState()
        self._joint_msg.header.frame_id = FRAME
        self._joint_msg.name = list(self.sim.arm.joint_names)
        colours = {"arm": (0.6, 0.6, 0.65), "gripper": (0.2, 0.4, 0.9), "bar": (0.95, 0.55, 0.1)}
        specs = [("arm", Marker.LINE_STRIP, (0.03, 0.0, 0.0)),
                 ("gripper", Marker.CUBE, (0.03, 0.06, 0.05)),
                 ("bar", Marker.LINE_STRIP, (0.015, 0.0, 0.0)),
                 ("bar", Marker.SPHERE, (0.025, 0.025, 0.025))]
        self._markers = MarkerArray()
        for i, (ns, kind, scale) in enumerate(specs):
            m = Marker(ns=ns, id=i, type=kind, action=Marker.ADD)
            m.header.frame_id = FRAME
            m.scale.x, m.scale.y, m.scale.z = scale
            m.color.r, m.color.g, m.color.b = colours[ns]
            m.color.a = 1.0
            m.pose.orientation.w = 1.0
            self._markers.markers.append(m)

    def _host_recorder(self):
        """The bag recorder on a thread of this process (:mod:`mcap_recorder.in_process`):
        the four 1 kHz topics this node publishes or receives are handed to its writer
        here, so recording them adds no DDS reader (no delivery) to the lockstep's
        critical path; it records every other topic over DDS as the stand-alone one does."""
        from mcap_recorder.in_process import InProcessRecorder
        from mcap_recorder.writer import BagError

        try:
            return InProcessRecorder(self, FED_TOPICS, argv=sys.argv)
        except BagError as exc:
            raise ConfigError(f"record_in_process: {exc}") from None

    def destroy_node(self) -> None:
        """Finalise the in-process recorder's bag first (its node shares this context)."""
        if self._bag is not None:
            bag, self._bag = self._bag, None
            bag.close()
        super().destroy_node()

    def _refuse_changes(self, params: list) -> SetParametersResult:
        names = sorted(p.name for p in params if p.name in self._declared)
        if names:
            return SetParametersResult(
                successful=False,
                reason=f"{', '.join(names)}: read at start-up; restart the simulator to change",
            )
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ callbacks

    def _on_command_data(self, data: bytes) -> None:
        """A command as CDR (record_in_process): to the bag as received, then handled."""
        self._bag.feed(COMMAND_TOPIC, data)
        self._on_command(deserialize_message(data, GripperCommand))

    def _on_command(self, msg: GripperCommand) -> None:
        state = self.sim.state
        stale = msg.episode != state.episode or (
            self.node_cfg.lockstep and msg.step != state.step
        )
        finite = math.isfinite(msg.pivot_acceleration) and math.isfinite(msg.normal_force)
        if stale or not finite:
            self._ignore(msg, state, "non-finite inputs" if not stale else "stale")
            return
        self._last_valid = time.monotonic()
        self._phase = msg.phase
        if self.sim.safe_stopping or self._faulted:
            return  # the safe state (or a workspace fault) ignores commands until a reset
        if self.node_cfg.lockstep:
            # Nothing to simulate while no regrasp runs and all is at rest: hold the step
            # (the re-published state keeps the controller answering) instead of spinning
            # both nodes at full speed through idle sim time.
            if msg.phase in ACTIVE_PHASES or not self.sim.at_rest:
                self._advance(msg.pivot_acceleration, msg.normal_force)
            elif self._status == SimStatus.RUNNING:
                self._set_status(SimStatus.AT_REST)
        else:
            self._latest = (msg.pivot_acceleration, msg.normal_force)

    def _ignore(self, msg: GripperCommand, state: SimState, why: str) -> None:
        self.ignored_commands += 1
        self.get_logger().debug(
            f"ignored {why} command (episode {msg.episode}, step {msg.step}) at episode "
            f"{state.episode}, step {state.step}; {self.ignored_commands} ignored so far"
        )
        self._pub_ignored.publish(UInt64(data=self.ignored_commands))

    def _on_reset(self, request: ResetSim.Request, response: ResetSim.Response):
        try:
            # x = 0 is the robot's own axis, never a pivot: 0 (the field's default) = default.
            pivot_x = request.pivot_x if request.pivot_x != 0.0 else math.nan
            state = self.sim.reset(request.theta_initial, request.pitch, request.theta_goal,
                                   pivot_x, request.pivot_z)  # pivot_z: NaN = default
        except ValueError as exc:
            response.success, response.message = False, str(exc)
            response.episode = self.sim.state.episode
            response.pivot_position = self.sim.state.pivot_position
            return response
        self._faulted = False
        self._stop_seen = False
        # Sim time goes on across episodes (each restarts the simulator's own t at 0), so
        # /clock never jumps back for the nodes and bags that run on it.
        self._t_offset = self._last_t + self.cfg.control_dt
        self._phase = GripperCommand.IDLE
        self._latest = (0.0, self.cfg.max_normal_force)
        self._last_valid = time.monotonic()
        if self.node_cfg.lockstep:
            self._stop_running()
        else:
            self._start_running(self.node_cfg.real_time_factor)
        response.first_publish_time = _time_ns(time.time_ns())  # before any of the episode's
        self._set_status(SimStatus.IDLE)
        self._publish(state, markers=True)
        response.success, response.episode = True, state.episode
        response.pivot_position = state.pivot_position
        response.message = (
            f"episode {state.episode}: theta {math.degrees(state.theta):.1f} deg, pitch "
            f"{math.degrees(state.psi):.1f} deg, pivot x {state.pivot_position:.3f} m"
        )
        self.get_logger().info(response.message)
        return response

    def _on_watchdog(self) -> None:
        """The safe stop when no valid command came for ``command_timeout`` while moving."""
        n = self.node_cfg
        now = time.monotonic()
        stalled = now - self._last_tick - self._tick  # how late this tick is: our own stall
        self._last_tick = now
        if stalled > self._tick:
            # This process did not run (descheduled, paging, a debugger): a command that came
            # meanwhile may still wait in the executor's queue behind this tick, so the silence
            # is not the controller's. Discount it; the next tick judges.
            self._last_valid = min(now, self._last_valid + stalled)
            return
        waited = now - self._last_valid
        if (not self.sim.safe_stopping and not self._faulted and waited > n.command_timeout
                and self._in_motion()):
            self.get_logger().warning(
                f"no valid command for {waited:.2f} s while in motion (step "
                f"{self.sim.state.step}): safe stop, bar clamped, arm braking"
            )
            self._watchdog = (waited, n.command_timeout)
            self.sim.safe_stop()
            self._start_running(1.0)

    def _on_republish(self) -> None:
        """Re-publish the waiting state, unless a state went out since the last tick."""
        if self._published:
            self._published = False
        else:
            self._send(self._pub_state, STATE_TOPIC, self._state_msg)

    def _in_motion(self) -> bool:
        return self._phase in ACTIVE_PHASES or not self.sim.at_rest

    # ------------------------------------------------------------------ stepping

    def _start_running(self, rate: float) -> None:
        """Step on a wall timer at ``rate`` x real time (free-run mode, or the safe stop)."""
        self._run_t0, self._run_steps, self._run_rate = time.monotonic(), 0, rate
        if self._run_timer is None:
            self._run_timer = self.create_timer(self.cfg.control_dt / rate, self._on_run)

    def _stop_running(self) -> None:
        if self._run_timer is not None:
            self.destroy_timer(self._run_timer)
            self._run_timer = None

    def _on_run(self) -> None:
        elapsed = time.monotonic() - self._run_t0
        due = int(elapsed * self._run_rate / self.cfg.control_dt) - self._run_steps
        if due > MAX_CATCH_UP:  # fell behind (load): drop the backlog rather than burst
            self._run_t0 += (due - MAX_CATCH_UP) * self.cfg.control_dt / self._run_rate
            due = MAX_CATCH_UP
        for _ in range(due):
            if self._faulted or not self._advance(*self._latest):
                return
            self._run_steps += 1
        if self.sim.safe_stopping:
            if self.sim.at_rest and self._status != SimStatus.HELD:
                self._held_after_safe_stop()
            if self.node_cfg.lockstep and self.sim.at_rest:
                self._stop_running()
        elif self._status == SimStatus.RUNNING and not self._in_motion():
            self._set_status(SimStatus.AT_REST)  # free-running: the episode came to rest

    def _advance(self, pivot_acceleration: float, normal_force: float) -> bool:
        try:
            state = self.sim.step(pivot_acceleration, normal_force)
        except WorkspaceError as exc:
            self._faulted = True
            self.get_logger().error(f"{exc}; holding the last state until a reset")
            self._held_at_workspace_edge(str(exc))
            return False
        if state.safe_stop and not self._stop_seen:
            self._stop_seen = True
            self._on_protective_stop()
        if self._status != _RUNNING:  # an int: no message-class lookup per step
            self._maybe_running()
        self._publish(state, markers=state.step % self.node_cfg.marker_decimation == 0)
        return True

    # ------------------------------------------------------------------ status

    def _set_status(self, status: int, fault: int = SimStatus.FAULT_NONE, joint: str = "",
                    value: float = math.nan, limit: float = math.nan, text: str = "") -> None:
        """Publish a change of the episode's status (never per step); a fault also on
        FAULT_TOPIC."""
        self._status = status
        state = self.sim.state
        stamp = _stamp(self._t_offset + state.t)
        speed, effort, limiting = math.nan, math.nan, ""
        if status in (SimStatus.AT_REST, SimStatus.HELD):
            stats = self.sim.stats
            speed, effort, limiting = (stats.peak_speed_ratio, stats.peak_effort_ratio,
                                       stats.limiting_joint)
        msg = SimStatus(
            stamp=stamp, episode=state.episode, state=status, step=state.step, fault=fault,
            joint=joint, value=value, limit=limit, text=text, peak_joint_speed_ratio=speed,
            peak_joint_effort_ratio=effort, limiting_joint=limiting)
        self._pub_status.publish(msg)
        if fault != SimStatus.FAULT_NONE:
            self._pub_fault.publish(msg)

    def _maybe_running(self) -> None:
        """The episode moves (its first step, or again after AT_REST in free-run)."""
        if self._status != SimStatus.HELD and self._in_motion():
            self._set_status(SimStatus.RUNNING)

    def _held_at_workspace_edge(self, text: str) -> None:
        fault = self.sim.fault
        if fault is not None and fault.kind == "protective_stop":
            # A protective stop whose braking reached the edge: the stop is the cause.
            self._set_status(SimStatus.HELD, SimStatus.FAULT_PROTECTIVE_STOP, fault.joint,
                             fault.value, fault.limit, f"{fault.text}; then {text}")
            return
        x = self.sim.state.pivot_position
        limit = fault.limit if fault is not None else math.nan
        self._set_status(SimStatus.HELD, SimStatus.FAULT_WORKSPACE, value=x, limit=limit,
                         text=text)

    def _on_protective_stop(self) -> None:
        """A joint passed its velocity limit (the simulator is braking): step on to rest."""
        fault = self.sim.fault
        if fault is None or fault.kind != "protective_stop":
            return
        self.get_logger().error(fault.text)
        if self._run_timer is None:  # lockstep: brake in real time; commands are ignored
            self._start_running(1.0)

    def _held_after_safe_stop(self) -> None:
        fault = self.sim.fault
        self.get_logger().info(f"safe stop complete at step {self.sim.state.step}")
        if fault is not None and fault.kind == "protective_stop":
            self._set_status(SimStatus.HELD, SimStatus.FAULT_PROTECTIVE_STOP, fault.joint,
                             fault.value, fault.limit, fault.text.replace(
                                 "arm braking", "arm braked to rest"))
            return
        waited, timeout = self._watchdog
        self._set_status(
            SimStatus.HELD, SimStatus.FAULT_WATCHDOG, value=waited, limit=timeout,
            text=f"no valid command for {waited:.2f} s (limit {timeout:g} s) while in motion: "
                 "safe stop, bar clamped, arm braked to rest")

    # ------------------------------------------------------------------ publishing

    def _publish(self, state: SimState, markers: bool) -> None:
        self._last_t = self._t_offset + state.t
        stamp = _stamp(self._last_t)
        self._clock_msg.clock = stamp
        send = self._send
        send(self._pub_clock, CLOCK_TOPIC, self._clock_msg)  # first: sim time before the data
        # The state next: in lockstep the controller works on it (on the other core) while
        # the joint states and the markers go out. (Holding those two back until the
        # command arrived measured 9-14 % slower with the recorder in two of three A/B
        # runs: their deliveries then sit on the step's critical path.)
        self._fill_state(state, stamp)
        send(self._pub_state, STATE_TOPIC, self._state_msg)
        joints = self._joint_msg
        joints.header.stamp = stamp
        true = self.sim.true_state if self._measured else state
        joints.position = list(true.joint_positions)
        joints.velocity = list(true.joint_velocities)
        joints.effort = list(true.joint_efforts)
        send(self._pub_joints, JOINT_TOPIC, joints)
        if markers:
            self._publish_markers(state, stamp)
        self._published = True

    def _send(self, publisher, topic: str, msg) -> None:
        """Publish a fed topic's message, and hand it to the in-process recorder if any.

        Recording, the message is serialised once (``serialize_message``) and the same CDR
        bytes are published (rclpy's raw publish) and handed over: converting a message for
        DDS is most of what a publish costs here (py-spy), so it is not done twice."""
        bag = self._bag
        if bag is None:
            publisher.publish(msg)
            return
        data = serialize_message(msg)
        publisher.publish(data)
        bag.feed(topic, data)

    def _fill_state(self, s: SimState, stamp: TimeMsg) -> None:
        m = self._state_msg
        m.header.stamp = stamp
        m.step, m.episode = s.step, s.episode
        m.theta, m.theta_dot, m.phi, m.phi_dot, m.psi = (
            s.theta, s.theta_dot, s.phi, s.phi_dot, s.psi)
        m.theta_goal, m.energy, m.energy_goal = s.theta_goal, s.energy, s.energy_goal
        m.contact = int(s.contact)
        m.friction_torque, m.holding_torque = s.friction_torque, s.holding_torque
        m.normal_force, m.normal_force_command = s.normal_force, s.normal_force_command
        m.pivot_position, m.pivot_velocity = s.pivot_position, s.pivot_velocity
        m.pivot_acceleration, m.pivot_reaction = s.pivot_acceleration, s.pivot_reaction
        m.linear_slip, m.linear_slip_count = s.linear_slip, s.linear_slip_count
        m.safe_stop = s.safe_stop

    def _publish_markers(self, state: SimState, stamp: TimeMsg) -> None:
        shoulder, elbow, wrist, pivot, com = arm_model.link_points(
            self.sim.arm, self._draw_data, np.asarray(state.joint_positions))
        arm, gripper, bar, mass = self._markers.markers
        arm.points = [Point(x=p[0], y=p[1], z=p[2]) for p in (shoulder, elbow, wrist, pivot)]
        gripper.pose.position = Point(x=pivot[0], y=pivot[1], z=pivot[2])
        half = 0.5 * state.psi  # the gripper's pitch: a rotation about world +y
        gripper.pose.orientation.y, gripper.pose.orientation.w = math.sin(half), math.cos(half)
        tip = pivot + 2.0 * (com - pivot)  # draw the bar pinched at one end, COM mid-way
        bar.points = [Point(x=p[0], y=p[1], z=p[2]) for p in (pivot, tip)]
        mass.pose.position = Point(x=com[0], y=com[1], z=com[2])
        for m in self._markers.markers:
            m.header.stamp = stamp
        self._pub_markers.publish(self._markers)


def main(args: list[str] | None = None) -> int:
    """Entry point ``simulator``: exits 2 with one line on stderr for a bad parameter."""
    return ros_params.run_node("simulator", SimulatorNode, spin=ros_params.spin_events,
                               args=args)


if __name__ == "__main__":
    sys.exit(main())
