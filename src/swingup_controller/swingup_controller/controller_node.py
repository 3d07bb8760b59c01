"""The ``controller`` node: Algorithm 1 in lockstep with the simulator, or free-running.

- subscribes ``/swingup/object_state`` (ObjectState) and answers *every* state on
  ``/swingup/command`` (GripperCommand) with its step and episode copied: the simulator
  advances only when the command for its current step arrives. A re-published state (same
  episode and step) gets the same command again, without advancing the state machine
  (``RegraspController.update`` caches it);
- serves the action ``/swingup/controller/execute`` (swingup_interfaces/action/
  ExecuteRegrasp): the goal arms one regrasp, the feedback is the phase on each change, the
  result is the regrasp's Record with a typed :class:`~swingup_controller.outcome.Verdict`.
  Cancelling the goal aborts the regrasp (the bar is clamped and the arm braked at once:
  the next command is ABORTED's hold). A refused goal (busy, a bad field) is accepted and
  ends at once with outcome REFUSED and the reason, so the client always gets a code;
- publishes ``/swingup/controller/phase`` (ControllerPhase, reliable, transient local,
  depth 1) on each phase change: a late subscriber gets the current phase only;
- with ``controller.identify`` (issue 13, default false for now) each regrasp starts with the probe
  (PROBE, ``identification.ProbeRun``): it also subscribes ``/joint_states`` (the arm's
  efforts carry the bar's load) and answers a state only once the joint sample of the same
  stamp is in (the simulator publishes it right after the state). The probe's fit (about
  0.2 s of CPU) runs in a worker process (``defer_fit``; spawned at the node's start with
  the UR5's model loaded, ~1.5 s of CPU a regrasp would otherwise pay) while the states
  are answered clamped at rest for ``identification.fit_hold_s`` (the simulator's watchdog
  wants commands: waiting without any, 0.5 s was a safe stop), and the executor keeps
  answering parameters, pings and the action; only a fit slower than those held steps
  starts the regrasp later in sim time than headless. The identified bar, with its
  1-sigma, is in the action result (``identified``, msg/IdentifiedBar).

Parameters: ``swingup_controller.config.ControllerConfig`` (config/controller.yaml), the
probe's ``identification.*`` (config/identification.yaml) and the bar, ``bar.*``
(config/bar.yaml), declared with their descriptions. A bad value ends
the node with a one-line error and a non-zero exit. Parameters changed at run time are
validated, and take effect at the next goal. The 1 kHz topics: reliable, depth 10. The
state callback is the 1 kHz loop: no logging in it except on a phase change; the node spins
on rclpy's EventsExecutor (:func:`swingup_core.ros_params.spin_events`), several times
cheaper per message than ``rclpy.spin``. The action server works there: a goal is armed in
its accepted callback and executed (its result returned) when the regrasp ends, so no
coroutine waits in the executor (see ``_on_accepted``).

Free-running (``controller.free_running``, issue 14; the node table's ``free_running``
profile, with the simulator's ``lockstep: false``): the simulator steps in real time and
holds the last command, so this node answers the *newest* state only (a keep-last-1
subscription: states that queued behind a slow answer are dropped, and an older or repeated
one is not answered), and measures each answer's latency (from the steps the plant moved on
meanwhile, plus the answer's own time, :mod:`swingup_controller.latency`). With the EKF
(``controller.estimator: ekf``) the estimate is predicted over that latency (whole periods) and
through the steps skipped; at the end of each regrasp the node logs its latency p50/p99,
the deadline misses (answers that acted a period late or more) and the states skipped.
"""

from __future__ import annotations

import concurrent.futures
import functools
import math
import multiprocessing
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from swingup_controller.algorithm import Phase, Record, RegraspGoal, fit_probe, warm_fit
from swingup_controller.config import ControllerConfig
from swingup_controller.estimator import make_controller
from swingup_controller.identification import ArmSample, Identified, ProbeConfig
from swingup_controller.latency import AnswerLatency
from swingup_controller.outcome import Reason, Verdict
from swingup_core import ros_params
from swingup_core.bar import BarParams
from swingup_core.params import ConfigError
from swingup_core.ros_params import declare, guard, read
from swingup_interfaces.action import ExecuteRegrasp
from swingup_interfaces.msg import (
    ControllerPhase,
    GripperCommand,
    IdentifiedBar,
    ObjectState,
    RegraspOutcome,
)

EXECUTE_ACTION = "/swingup/controller/execute"
PHASE_TOPIC = "/swingup/controller/phase"
JOINT_TOPIC = "/joint_states"
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=10)
#: The phase topic: a late subscriber gets the current phase, not a history (issue 15.9).
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                     depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Parameters every node has, besides the declared groups.
_BUILTIN = ("use_sim_time",)
_ENDED = (Phase.DONE, Phase.ABORTED)

try:  # the pure library's typed plant state, once swingup_core has it
    from swingup_core.plant import PlantState
except ImportError:  # before: Algorithm 1 reads the same fields of any object
    PlantState = None

#: Algorithm 1's abort reasons (``Record.reason`` as words) -> codes, by the words
#: algorithm.py starts them with: only while its Record carries no code of its own (then
#: ``Record.reason`` is a Reason and ``Record.text`` the words). A reason not listed here,
#: such as the pitch mismatch, is OTHER (test_ctrl_node checks the map on the aborts).
_ABORT_CODES: tuple[tuple[str, Reason], ...] = (
    ("cancelled", Reason.CANCELED),
    ("lost state", Reason.LOST_STATE),
    ("linear slip", Reason.LINEAR_SLIP),
    ("timeout: no catch", Reason.NO_CATCH),
    ("timeout: not at rest", Reason.NOT_SETTLED),
    ("the clamp lost the bar", Reason.CLAMP_LOST),
    ("the bar slipped during the brake", Reason.CLAMP_LOST),
)


def verdict(record: Record) -> Verdict:
    """The typed outcome of an ended regrasp (DONE: success, ABORTED: failed, with a code)."""
    if record.phase == Phase.DONE:
        return Verdict.success(
            f"regrasped to {record.theta_final:.4f} rad, caught at {record.catch_time:.3f} s")
    text = _words(record) or f"ended in phase {record.phase.name}"
    code = record.reason
    if isinstance(code, Reason):  # algorithm.py's own code
        code = code if code != Reason.NONE else Reason.OTHER
        return (Verdict.failed if code.is_failure else Verdict.refused)(code, text)
    for prefix, code in _ABORT_CODES:
        if text.startswith(prefix):
            return Verdict.failed(code, text)
    return Verdict.failed(Reason.OTHER, text)


def _words(record: Record) -> str:
    """Why, in words: ``Record.text`` once the reason is a code, else ``Record.reason``."""
    return record.reason if isinstance(record.reason, str) else getattr(record, "text", "")


def refusal(message: str) -> Verdict:
    """A goal ``RegraspController.arm`` refused: busy, or a field out of range."""
    code = Reason.BUSY if message.startswith("busy") else Reason.BAD_REQUEST
    return Verdict.refused(code, message)


def outcome_msg(v: Verdict) -> RegraspOutcome:
    return RegraspOutcome(outcome=int(v.outcome), reason=int(v.reason), text=v.text)


def _plant_state(msg: ObjectState) -> Any:
    """The ObjectState fields Algorithm 1 reads, and ``t`` (s) from the header stamp."""
    stamp = msg.header.stamp
    return PlantState(
        episode=msg.episode, step=msg.step, t=stamp.sec + 1e-9 * stamp.nanosec,
        theta=msg.theta, theta_dot=msg.theta_dot, phi=msg.phi, phi_dot=msg.phi_dot,
        psi=msg.psi, pivot_velocity=msg.pivot_velocity, contact=msg.contact,
        linear_slip=msg.linear_slip)


class _State:
    """The ObjectState fields the controller reads, plus ``t`` (s) from the header stamp
    (while swingup_core has no PlantState)."""

    __slots__ = ("contact", "episode", "linear_slip", "phi", "phi_dot", "pivot_velocity",
                 "psi", "step", "t", "theta", "theta_dot")

    def __init__(self, msg: ObjectState) -> None:
        stamp = msg.header.stamp
        self.t = stamp.sec + 1e-9 * stamp.nanosec
        self.step = msg.step
        self.episode = msg.episode
        self.theta = msg.theta
        self.theta_dot = msg.theta_dot
        self.phi = msg.phi
        self.phi_dot = msg.phi_dot
        self.psi = msg.psi
        self.contact = msg.contact
        self.pivot_velocity = msg.pivot_velocity
        self.linear_slip = msg.linear_slip


if PlantState is None:
    _plant_state = _State


def _arm_sample(state: ObjectState, joints: JointState) -> ArmSample:
    """What the probe reads besides Algorithm 1's state: the joints (the arm's first, as the
    simulator publishes them), the pivot and the jaws' actual force, at the state's time."""
    stamp = state.header.stamp
    return ArmSample(stamp.sec + 1e-9 * stamp.nanosec, tuple(joints.position),
                     tuple(joints.velocity), tuple(joints.effort), state.pivot_position,
                     state.pivot_acceleration, state.normal_force)


def identified_msg(found: Identified | None, theta_after: float = math.nan) -> IdentifiedBar:
    """msg/IdentifiedBar of the probe's result (``valid`` false and NaNs without one)."""
    if found is None:
        nan = math.nan
        return IdentifiedBar(valid=False, mass=nan, mass_sigma=nan, inertia=nan,
                             inertia_sigma=nan, com_offset=nan, com_offset_sigma=nan, nu=nan,
                             nu_sigma=nan, probe_time_s=nan, probe_travel_m=nan,
                             theta_after_probe=nan)
    return IdentifiedBar(valid=True, **found.as_dict(), probe_time_s=found.probe_time_s,
                         probe_travel_m=found.probe_travel_m, theta_after_probe=theta_after)


@dataclass
class _Run:
    """The regrasp under way: its goal, the goal handles following it, its end."""

    goal: RegraspGoal
    handles: list = field(default_factory=list)


@functools.cache
def _fit_pool() -> concurrent.futures.ProcessPoolExecutor:
    """One worker process for the probe's fits (spawned: a fork of a process with DDS
    threads may inherit their locks held). It ignores SIGINT: a launch's or a terminal's
    Ctrl-C reaches the whole process group, and the idle worker printed a KeyboardInterrupt
    traceback into the controller's log (test_graph_stop); the node shuts it down."""
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=1, mp_context=multiprocessing.get_context("spawn"),
        initializer=functools.partial(signal.signal, signal.SIGINT, signal.SIG_IGN))


class ControllerNode(Node):
    """Algorithm 1 over ROS: one GripperCommand per ObjectState, regrasps as an action."""

    def __init__(self) -> None:
        super().__init__("controller")
        self.bar = declare(self, BarParams, "bar.")
        self.cfg = declare(self, ControllerConfig, "controller.")
        self.probe_cfg = declare(self, ProbeConfig, "identification.")
        self._refuse_unknown()
        guard(self, {"bar.": BarParams, "controller.": ControllerConfig,
                     "identification.": ProbeConfig})
        # the EKF if estimator: ekf
        self.controller = make_controller(self.bar, self.cfg, self.probe_cfg)
        self.controller.defer_fit = True  # the fit in a worker process (_start_fit)
        if self.cfg.identify:  # its spawn, imports and the UR5's model now, not in a regrasp
            _fit_pool().submit(warm_fit)
        self._joints: JointState | None = None  # the latest joint sample (PROBE pairs it)
        self._pending: ObjectState | None = None  # a state waiting for its joints or the fit
        self._fit: concurrent.futures.Future | None = None
        self._phase = self.controller.phase
        self._last_msg: ObjectState | None = None
        self._run: _Run | None = None
        # No QoS event handlers on the publishers (as in the simulator node): rclpy's default
        # ones only log what the subscriber's own handler logs too, and each is a waitable
        # the executor handles at every wake-up, i.e. every step; the action server is one.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pub = self.create_publisher(GripperCommand, "/swingup/command", QOS,
                                          event_callbacks=quiet)
        self._out = GripperCommand()
        self._pub_phase = self.create_publisher(ControllerPhase, PHASE_TOPIC, LATCHED,
                                                event_callbacks=quiet)
        self._latency = AnswerLatency(self.cfg.control_period_s)
        if self.cfg.free_running:  # the newest state only: a queue would only add latency
            newest = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST, depth=1)
            self.create_subscription(ObjectState, "/swingup/object_state",
                                     self._on_state_free, newest)
        else:
            self.create_subscription(ObjectState, "/swingup/object_state", self._on_state, QOS)
        self.create_subscription(JointState, JOINT_TOPIC, self._on_joints, QOS)
        self._server = ActionServer(
            self, ExecuteRegrasp, EXECUTE_ACTION, execute_callback=_unexpected,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            handle_accepted_callback=self._on_accepted, cancel_callback=self._on_cancel)
        self._publish_phase(None)  # IDLE: a subscriber learns the phase before any regrasp
        self.get_logger().info(
            f"controller ready: law {self.cfg.law}, Gamma {self.cfg.gain}, "
            f"delta {self.cfg.impact} m/s^2, epsilon {self.cfg.tolerance} rad")

    def _refuse_unknown(self) -> None:
        """A parameter given for this node that it does not have is a typo: refuse it."""
        known = set(self._parameters)
        unknown = sorted(
            name for name in self._parameter_overrides
            if name not in known and name not in _BUILTIN and not name.startswith("qos_")
        )
        if unknown:
            raise ConfigError(f"unknown parameter(s) {', '.join(unknown)}")

    # -- the 1 kHz loop ------------------------------------------------------------------

    def _on_state(self, msg: ObjectState) -> None:
        self._last_msg = msg
        if self.controller.wants_arm_sample and not self._probe_ready(msg):
            self._pending = msg  # answered by _on_joints or _on_fit_poll
            return
        self._pending = None
        cmd = self.controller.update(_plant_state(msg))
        if self.controller.identifying and self._fit is None:
            self._start_fit()
        out = self._out  # reused: publish serialises it before returning
        out.header = msg.header
        out.step = msg.step
        out.episode = msg.episode
        out.pivot_acceleration = cmd.pivot_acceleration
        out.normal_force = cmd.normal_force
        out.phase = int(cmd.phase)
        if cmd.phase != self._phase:  # the event (and the result) before the command
            self._on_phase_change(msg)
        self._pub.publish(out)

    def _on_state_free(self, msg: ObjectState) -> None:
        """Free-running: answer the newest state, predicted over the measured latency."""
        received = time.time_ns()
        last = self._last_msg
        if last is not None and last.episode == msg.episode and msg.step <= last.step:
            return  # older than (or the same as) the state answered last: the plant moved on
        self.controller.lead_steps = self._latency.lead_steps
        self._on_state(msg)
        sent = time.time_ns()
        # Latency from the steps: the plant moved gap periods on while the last answer was
        # made (this state is the newest out), so the last answer took about gap - 1
        # periods beyond its own; this one's own time is added. Not from the clocks: the
        # sim stamp falls behind the wall clock whenever the simulator drops a backlog, and
        # rclpy's EventsExecutor fails on a callback taking the MessageInfo (DDS stamps:
        # "SystemError: null argument to internal routine").
        same = last is not None and last.episode == msg.episode
        gap = msg.step - last.step if same else 1
        if self.controller.active:
            # The first answer of a regrasp: its gap is the arming's time, not an answer's.
            waited = (gap - 1) * self.cfg.control_period_s if self._latency.samples else 0.0
            self._latency.observe(int(msg.step), waited + (sent - received) * 1e-9)

    def _probe_ready(self, msg: ObjectState) -> bool:
        """PROBE: the joint sample of this state's stamp is in (handed to the controller)."""
        joints = self._joints
        if joints is None or joints.header.stamp != msg.header.stamp:
            return False
        self.controller.observe_arm(_arm_sample(msg, joints))
        return True

    def _start_fit(self) -> None:
        """The probe's fit in a worker process (the controller answers clamped meanwhile).

        Not a thread: the fit's Python and Pinocchio calls held the GIL for seconds and
        starved this node's lockstep answers (the simulator's watchdog safe-stopped the
        regrasp, 0.54 s without a command, test_graph_identify under load)."""
        self.get_logger().info("probe ended: identifying the bar")
        job = self.controller.fit_job()
        if job is None:
            return
        controller = self.controller

        def done(future: concurrent.futures.Future) -> None:
            try:
                controller.set_found(future.result())
            except Exception as exc:  # the worker died: end the probe, do not hang in PROBE
                controller.set_found((None, f"probe: {type(exc).__name__}: {exc}"))

        self._fit = _fit_pool().submit(fit_probe, *job)
        self._fit.add_done_callback(done)

    def _on_joints(self, msg: JointState) -> None:
        self._joints = msg
        pending = self._pending
        if pending is not None and pending.header.stamp == msg.header.stamp:
            self._on_state(pending)

    def _on_phase_change(self, msg: ObjectState | None) -> None:
        self._phase = self.controller.phase
        event = self._publish_phase(msg)
        self._log_phase(msg)
        run = self._run
        if run is None:
            return
        feedback = ExecuteRegrasp.Feedback(phase=event)
        for handle in run.handles:
            handle.publish_feedback(feedback)
        if self._phase in _ENDED:
            self._run = None
            if self.cfg.free_running:
                self.get_logger().info(f"free-running: {self._latency.summary().describe()}")
            result = self._result(event)
            for handle in run.handles:
                handle.execute(functools.partial(_finish, result))

    def _publish_phase(self, msg: ObjectState | None) -> ControllerPhase:
        goal = self.controller.goal
        event = ControllerPhase(phase=int(self._phase))
        if msg is not None:
            event.stamp = msg.header.stamp
        if goal is not None and self._phase != Phase.IDLE:
            event.episode = goal.episode
        if self._phase in _ENDED:
            event.outcome = outcome_msg(verdict(self.controller.record))
        self._pub_phase.publish(event)
        return event

    def _result(self, event: ControllerPhase) -> ExecuteRegrasp.Result:
        """The Record of the regrasp that just ended, and the state it ended on."""
        rec, last = self.controller.record, self._last_msg
        mine = last is not None and last.episode == event.episode
        return ExecuteRegrasp.Result(
            outcome=event.outcome, final_phase=event.phase,
            final_step=last.step if mine else 0,
            catch_time=rec.catch_time,
            # Algorithm 1's own figure, from the state it caught on: the same every run of a
            # case and the same as the headless studies' (issue 15.8), NaN if no catch.
            energy_error_final=rec.energy_error_at_catch,
            peak_pivot_acceleration=rec.peak_pivot_acceleration,
            theta_final=last.theta if mine else math.nan,
            theta_dot_final=last.theta_dot if mine else math.nan,
            linear_slip_count=last.linear_slip_count if mine else 0,
            identified=identified_msg(rec.identified, rec.theta_after_probe))

    def _log_phase(self, msg: ObjectState | None) -> None:
        rec = self.controller.record
        where = "" if msg is None else f"episode {msg.episode} step {msg.step}: "
        text = f"{where}{self._phase.name}"
        if self._phase == Phase.ABORTED:
            text += f" ({_words(rec)})"
        elif self._phase == Phase.DONE:
            text += (f" (catch at {rec.catch_time:.3f} s, theta {rec.theta_final:.4f} rad, "
                     f"peak |a| {rec.peak_pivot_acceleration:.1f} m/s^2)")
        self.get_logger().info(text)

    # -- the action ----------------------------------------------------------------------
    # A goal is armed when accepted and executed only when its regrasp has ended: its
    # execute callback then just returns the result. An ``async`` callback awaiting the end
    # would do the same, but the EventsExecutor re-runs a pending coroutine at every turn
    # of its loop: 24 % of a core while a goal waits (measured), beside the 1 kHz loop.

    def _on_accepted(self, handle: Any) -> None:
        """Arm the regrasp; a refused goal ends at once with outcome REFUSED and why."""
        ok, message = self._arm(handle)
        if not ok:
            result = ExecuteRegrasp.Result(
                outcome=outcome_msg(refusal(message)), final_phase=int(Phase.ABORTED),
                catch_time=math.nan, energy_error_final=math.nan, theta_final=math.nan,
                theta_dot_final=math.nan, identified=identified_msg(None))
            handle.execute(functools.partial(_finish, result))

    def _arm(self, handle: Any) -> tuple[bool, str]:
        request = handle.request
        if not self.controller.active:
            # Parameters changed since the last regrasp take effect now.
            self.bar = read(self, BarParams, "bar.")
            self.cfg = read(self, ControllerConfig, "controller.")
            self.probe_cfg = read(self, ProbeConfig, "identification.")
            self.controller = make_controller(self.bar, self.cfg, self.probe_cfg)
            self.controller.defer_fit = True  # the fit in a worker process (_start_fit)
            self._fit = None
        goal = RegraspGoal(
            episode=request.episode, theta_goal=request.theta_goal, pitch=request.pitch,
            gain=request.gain, impact=request.impact, tolerance=request.tolerance,
            timeout=request.timeout, pivot_x=request.pivot_x, pivot_z=request.pivot_height,
            gripper_length=request.gripper_length, travel_min=request.travel_min,
            travel_max=request.travel_max, identify=self.cfg.identify)
        ok, message = self.controller.arm(goal)
        self.get_logger().info(f"goal: {message}")
        if not ok:
            return False, message
        if self._run is not None and self._run.goal == goal:
            self._run.handles.append(handle)  # the same goal again (a client's retry)
            return True, message
        self._run = _Run(goal, [handle])
        if self._latency.period != self.cfg.control_period_s:
            self._latency = AnswerLatency(self.cfg.control_period_s)
        self._latency.reset()  # the lead (its running mean) carries over between regrasps
        self._on_phase_change(self._last_msg)
        last = self._last_msg
        if last is not None and last.episode == request.episode and not self.cfg.free_running:
            # The simulator holds this state (idle); answer it now with the impact rather
            # than when it is next re-published. Free-running it did not wait: arming took
            # wall time (the limiter's envelope), so the newest state starts the impact.
            self._on_state(last)
        return True, message

    def _on_cancel(self, handle: Any) -> CancelResponse:
        run = self._run
        if run is None or handle not in run.handles or not self.controller.cancel(
                "by the client"):
            return CancelResponse.REJECT
        self.get_logger().info("cancel: regrasp aborted, clamping and braking")
        self._on_phase_change(self._last_msg)  # ends the run: the goal returns its result
        return CancelResponse.ACCEPT


def _unexpected(handle: Any) -> ExecuteRegrasp.Result:
    """Never called: every goal is executed with :func:`_finish` and its result."""
    handle.abort()
    return ExecuteRegrasp.Result(outcome=outcome_msg(Verdict.failed(
        Reason.INTERNAL_ERROR, "controller_node: a goal executed without its result")))


def _finish(result: ExecuteRegrasp.Result, handle: Any) -> ExecuteRegrasp.Result:
    """The execute callback of an ended regrasp: its terminal state, its result."""
    if handle.is_cancel_requested:
        handle.canceled()
    elif result.final_phase == Phase.DONE:
        handle.succeed()
    else:
        handle.abort()
    return result


def main(args: list[str] | None = None) -> int:
    """Entry point ``controller``: exits 2 with one line on stderr for a bad parameter."""
    return ros_params.run_node("controller", ControllerNode, spin=ros_params.spin_events,
                               args=args)


if __name__ == "__main__":
    sys.exit(main())
