"""The ``supervisor`` node: one regrasp at a time, as a service and as an action.

``/swingup/regrasp`` (srv/Regrasp and action/Regrasp, same name, different kinds) takes a
request, validates it and chooses or checks the pitch (``request.plan``), starts an
episode bag, resets the simulator (``/swingup/sim/reset``), arms the controller
(``/swingup/controller/arm``) and watches ``/swingup/command`` until the controller says
DONE or ABORTED, then answers with what ``/swingup/object_state`` shows. A second request
while one runs is refused at once, never queued.

Times: the regrasp's own limits are sim time (``timeout``: the controller aborts; the
supervisor enforces timeout + settle time as well, so a controller that never decides is
caught). A wall-clock guard catches a graph that stopped advancing altogether (simulator
or controller gone): no new state or command for ``stall_wall_s``.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from swingup_controller.config import ControllerConfig
from swingup_controller.request import RegraspPlan, RequestError, plan
from swingup_core import arm as arm_model
from swingup_core import ros_params
from swingup_core.bar import BarParams
from swingup_core.params import doc, require_positive, shipped
from swingup_interfaces.action import Regrasp as RegraspAction
from swingup_interfaces.msg import GripperCommand, ObjectState
from swingup_interfaces.srv import ArmController, Regrasp, ResetSim
from swingup_sim.simulator import SimConfig
from swingup_supervisor import service_call
from swingup_supervisor.episode_bags import EpisodeBags

#: Requests a service may hold before it drops any (many clients at the same moment).
REQUEST_QUEUE = 1000

PHASE_NAMES = {
    GripperCommand.IDLE: "IDLE", GripperCommand.IMPACT: "IMPACT",
    GripperCommand.SWING: "SWING", GripperCommand.CATCH: "CATCH",
    GripperCommand.BRAKE: "BRAKE", GripperCommand.DONE: "DONE",
    GripperCommand.ABORTED: "ABORTED",
}


@dataclass(frozen=True)
@shipped("supervisor.yaml")
class SupervisorConfig:
    """The supervisor's own parameters (wall-clock guards and episode recording)."""

    record_episodes: bool = doc("record each regrasp as its own bag via bag_recorder")
    bag_dir: str = doc("directory for episode bags (relative to the working dir)")
    first_bag_path: str = doc("exact bag directory of the first episode (scripts/demo --bag); "
                              "later episodes are named under bag_dir")
    service_wait_wall_s: float = doc("wall time to wait for a service to answer, s")
    stall_wall_s: float = doc("wall time without a new state or command before the "
                              "regrasp is aborted as stalled, s")
    settle_margin_s: float = doc("sim time beyond timeout + settle before the supervisor "
                                 "aborts on its own, s")
    bag_tail_wall_s: float = doc("wall time without a new simulator step after the regrasp "
                                 "ends before its bag is closed, s")
    bag_tail_max_wall_s: float = doc("longest wait for that quiet before the bag is closed "
                                     "anyway, s")
    feedback_every: int = doc("action feedback every this many control steps, 1")

    def __post_init__(self) -> None:
        require_positive(self, "service_wait_wall_s", "stall_wall_s", "settle_margin_s",
                         "bag_tail_wall_s", "bag_tail_max_wall_s")
        if self.feedback_every < 1:
            raise ValueError(f"feedback_every must be >= 1, got {self.feedback_every}")


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Episode:
    """What the supervisor has seen of one regrasp, updated from the subscriptions.

    Only the first command for each step counts, and only for a step the simulator has
    reached (or the next one): a duplicate, a stale or a far-future command (a second
    publisher on /swingup/command) does not move the supervisor's view, as it does not move
    the simulator. Catch time and peak acceleration are the controller's own figures (its
    DONE/ABORTED event), with the supervisor's observation as the fallback.
    """

    def __init__(self, episode: int) -> None:
        self.episode = episode
        self.phase = GripperCommand.IDLE
        self.t_impact = math.nan
        self.t_catch = math.nan
        self.catch_time = math.nan  # s, the controller's own figure (its DONE event)
        self.energy_error_catch = math.nan
        self.peak_accel = 0.0
        self.last_state: ObjectState | None = None
        self.last_wall = time.monotonic()  # when the graph last advanced (a new step)
        self.finished = threading.Event()
        self.steps = 0
        self.armed = False  # set once the controller accepted this episode's goal
        self.reason = ""  # the controller's reason, from /swingup/controller/phase
        self.fault = ""  # the simulator's reason it stopped, from /swingup/sim/fault
        self.last_command_t = math.inf  # sim stamp of the latest command's state
        self._last_cmd_step = -1
        self._ran = False  # an active phase was seen

    def on_command(self, msg: GripperCommand, state: ObjectState | None) -> None:
        reached = state.step + 1 if state is not None else msg.step
        if msg.step <= self._last_cmd_step or msg.step > reached:
            return
        if msg.phase in (GripperCommand.DONE, GripperCommand.ABORTED) and not (
                self.armed or self._ran):
            return  # the controller's verdict on the previous episode, before arming
        self._last_cmd_step = msg.step
        if msg.phase not in (GripperCommand.IDLE, GripperCommand.DONE,
                             GripperCommand.ABORTED):
            self._ran = True
        t = _stamp(msg)
        self.last_command_t = t if math.isinf(self.last_command_t) else max(
            self.last_command_t, t)
        if msg.phase == GripperCommand.IMPACT and math.isnan(self.t_impact):
            self.t_impact = t
        if msg.phase == GripperCommand.CATCH and math.isnan(self.t_catch):
            self.t_catch = t
            if state is not None:
                self.energy_error_catch = state.energy - state.energy_goal
        self.phase = msg.phase
        if msg.phase in (GripperCommand.DONE, GripperCommand.ABORTED):
            self.finished.set()

    def on_state(self, msg: ObjectState) -> None:
        if self.last_state is None or msg.step != self.last_state.step:
            self.last_wall = time.monotonic()  # re-published states do not count
            self.steps += 1
            if self._ran:
                self.peak_accel = max(self.peak_accel, abs(msg.pivot_acceleration))
        self.last_state = msg

    def on_event(self, event: dict) -> None:
        self.reason = event.get("reason") or self.reason
        if event.get("phase") == "DONE" and event.get("catch_time") is not None:
            self.catch_time = float(event["catch_time"])
        if event.get("phase") in ("DONE", "ABORTED") and event.get("peak_pivot_acceleration"):
            # The controller saw every step; under load this node may drop states.
            self.peak_accel = float(event["peak_pivot_acceleration"])

    def caught_after(self) -> float:
        """Catch time, s: the controller's figure, else from the command stamps."""
        if math.isfinite(self.catch_time):
            return self.catch_time
        return self.t_catch - self.t_impact


class Supervisor(Node):
    def __init__(self) -> None:
        super().__init__("supervisor")
        self.cfg = ros_params.declare(self, SupervisorConfig)
        self.bar = ros_params.declare(self, BarParams, "bar.")
        self.ctrl = ros_params.declare(self, ControllerConfig, "controller.")
        # The arm's kinematic model (as a real cell would have its robot's): where the
        # pivot can travel at a pitch, so that the swing is placed to fit (request.plan).
        self.sim_cfg = ros_params.declare(self, SimConfig, "sim.")
        ros_params.guard(self, {"": SupervisorConfig, "bar.": BarParams,
                                "controller.": ControllerConfig, "sim.": SimConfig})
        self.geometry = arm_model.build_arm(self.bar, self.sim_cfg.gripper_length).geometry
        self._busy = threading.Lock()
        self._regrasps = 0  # regrasps run by this supervisor (names the episode bags)
        self._episode: Episode | None = None
        self._cancel = threading.Event()
        self._cancel_reason = ""
        self.bags = EpisodeBags(self, self.cfg.bag_dir, self.cfg.record_episodes,
                                self.cfg.first_bag_path)
        self._wire()
        self.get_logger().info("supervisor ready: /swingup/regrasp (service and action)")

    def _wire(self) -> None:
        # The 1 kHz topics go to a node of their own on the EventsExecutor (see _spin): on
        # this node's MultiThreadedExecutor they cost 0.4-1.2 ms of CPU per step, more than
        # the simulator, which starved the rest of the graph on 2 cores (docs/performance.md).
        self.monitor = Node("supervisor_monitor", context=self.context)
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        sub = self.monitor.create_subscription
        sub(ObjectState, "/swingup/object_state", self._on_state, qos)
        sub(GripperCommand, "/swingup/command", self._on_command, qos)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        sub(String, "/swingup/controller/phase", self._on_phase, latched)
        sub(String, "/swingup/sim/fault", self._on_fault, latched)
        requests = ReentrantCallbackGroup()
        self.clients_group = ReentrantCallbackGroup()
        self.reset_client = self.create_client(ResetSim, "/swingup/sim/reset",
                                               callback_group=self.clients_group)
        self.arm_client = self.create_client(ArmController, "/swingup/controller/arm",
                                             callback_group=self.clients_group)
        self.cancel_client = self.create_client(Trigger, "/swingup/controller/cancel",
                                                callback_group=self.clients_group)
        # A deep request queue: the default (keep-last 10) silently drops requests beyond
        # the tenth when many clients ask at once, and those clients never get an answer.
        crowd = QoSProfile(depth=REQUEST_QUEUE, reliability=ReliabilityPolicy.RELIABLE)
        self.create_service(Regrasp, "/swingup/regrasp", self._on_service,
                            qos_profile=crowd, callback_group=requests)
        self.action = ActionServer(
            self, RegraspAction, "/swingup/regrasp", self._on_action,
            goal_callback=self._on_goal, cancel_callback=lambda _h: CancelResponse.ACCEPT,
            goal_service_qos_profile=crowd, callback_group=requests)
        self._last_state: ObjectState | None = None

    # ---- subscriptions -------------------------------------------------------------
    def _on_state(self, msg: ObjectState) -> None:
        self._last_state = msg
        episode = self._episode
        if episode is not None and msg.episode == episode.episode:
            episode.on_state(msg)

    def _event_of_this_episode(self, msg: String) -> tuple[Episode, dict] | None:
        """A JSON event (phase, fault) and the running episode, if it is about that one."""
        episode = self._episode
        try:
            event = json.loads(msg.data)
        except ValueError:
            return None
        if episode is None or not isinstance(event, dict) or \
                event.get("episode") != episode.episode:
            return None
        return episode, event

    def _on_phase(self, msg: String) -> None:
        """The controller's phase changes: the reason an episode aborted."""
        found = self._event_of_this_episode(msg)
        if found is not None:
            found[0].on_event(found[1])

    def _on_fault(self, msg: String) -> None:
        """The simulator could not go on (the pivot at the workspace edge): abort at once
        with its reason rather than waiting ``stall_wall_s`` for a state that never comes."""
        found = self._event_of_this_episode(msg)
        if found is not None:
            found[0].fault = str(found[1].get("reason") or "unknown fault")

    def _on_command(self, msg: GripperCommand) -> None:
        episode = self._episode
        if episode is not None and msg.episode == episode.episode:
            episode.on_command(msg, episode.last_state)

    # ---- requests ------------------------------------------------------------------
    def _on_service(self, request: Regrasp.Request, response: Regrasp.Response):
        result = self._regrasp(request, feedback=None)
        return _fill(response, result)

    def _on_goal(self, _goal) -> GoalResponse:
        # Busy goals are accepted and then answered with success=false and the reason, so
        # an action client learns *why*, as a service caller does.
        return GoalResponse.ACCEPT

    def _on_action(self, handle) -> RegraspAction.Result:
        def feedback(fb: RegraspAction.Feedback) -> bool:
            handle.publish_feedback(fb)
            return handle.is_cancel_requested

        result = self._regrasp(handle.request, feedback=feedback)
        if handle.is_cancel_requested:
            handle.canceled()
        elif result["success"]:
            handle.succeed()
        else:
            handle.abort()
        return _fill(RegraspAction.Result(), result)

    def _regrasp(self, request: Any, feedback) -> dict[str, Any]:
        if not self._busy.acquire(blocking=False):
            running = self._episode
            what = f" (episode {running.episode})" if running else ""
            return _refusal("busy: another regrasp is running" + what + "; try again when "
                            "it has finished")
        try:
            try:
                regrasp = plan(request.theta_initial, request.theta_goal, request.pitch,
                               request.gain, request.impact, request.tolerance,
                               request.timeout, self.bar, self.ctrl, self._travel)
            except RequestError as exc:
                return _refusal(str(exc))
            return self._run(regrasp, feedback)
        except Exception as exc:  # a bug must not kill the node that serves everyone
            self.get_logger().error(f"regrasp failed unexpectedly: {exc!r}")
            return _refusal(f"internal error: {exc!r}", phase="ABORTED")
        finally:
            self._episode = None
            self._busy.release()

    def _travel(self, psi: float) -> tuple[float, float]:
        """The pivot's horizontal range at pitch ``psi`` on the simulator's start line."""
        _, z = arm_model.default_pivot(self.geometry, psi)
        return arm_model.travel_limits(self.geometry, z, psi, self.sim_cfg.singularity_margin)

    # ---- one regrasp ---------------------------------------------------------------
    def _run(self, regrasp: RegraspPlan, feedback) -> dict[str, Any]:
        log = self.get_logger()
        log.info(f"regrasp {math.degrees(regrasp.theta_initial):.1f} -> "
                 f"{math.degrees(regrasp.theta_goal):.1f} deg at pitch "
                 f"{math.degrees(regrasp.pitch):.1f} deg ({regrasp.pitch_reason})")
        # The bag opens before the reset, so that it holds the episode's first state.
        self._regrasps += 1
        bag_path = self.bags.start(self._regrasps, regrasp)
        episode: Episode | None = None
        try:
            reset = self._call(self.reset_client, ResetSim.Request(
                theta_initial=regrasp.theta_initial, pitch=regrasp.pitch,
                theta_goal=regrasp.theta_goal, pivot_x=regrasp.pivot_x),
                "simulator reset (/swingup/sim/reset)")
            if isinstance(reset, str):
                return _refusal(reset, phase="ABORTED", pitch=regrasp.pitch, bag=bag_path)
            if not reset.success:
                return _refusal(f"the simulator refused the reset: {reset.message}",
                                pitch=regrasp.pitch, bag=bag_path)
            episode = Episode(reset.episode)
            self._episode = episode
            armed = self._call(self.arm_client, ArmController.Request(
                episode=reset.episode, theta_goal=regrasp.theta_goal, pitch=regrasp.pitch,
                gain=regrasp.gain, impact=regrasp.impact, tolerance=regrasp.tolerance,
                timeout=regrasp.timeout), "controller arming (/swingup/controller/arm)")
            if isinstance(armed, str) or not armed.success:
                why = armed if isinstance(armed, str) else armed.message
                return _refusal(f"the controller was not armed: {why}", phase="ABORTED",
                                pitch=regrasp.pitch, bag=bag_path)
            episode.armed = True
            why = self._wait(episode, regrasp, feedback)
        finally:
            if episode is not None and self.bags.recording:
                self._let_settle(episode)
            self.bags.stop()
        return self._result(episode, regrasp, why, bag_path)

    def _let_settle(self, episode: Episode) -> None:
        """Wait until the simulator holds (no new step for ``bag_tail_wall_s``), at most
        ``bag_tail_max_wall_s``, so that the bag ends on a whole step: stopped at once, it
        could end between a step's /clock tick and its state (the simulator still settles
        the arm after DONE, and a safe stop runs on by itself)."""
        quiet, deadline = self.cfg.bag_tail_wall_s, time.monotonic() + self.cfg.bag_tail_max_wall_s
        while time.monotonic() < deadline:
            idle = time.monotonic() - episode.last_wall
            if idle >= quiet:
                return
            time.sleep(quiet - idle)

    def _call(self, client, request, what: str):
        # Reset and arm are idempotent (same request, same outcome), so a lost answer is
        # asked for again rather than failing the regrasp.
        wait = self.cfg.service_wait_wall_s
        return service_call.call(client, request, what, wait, wait, attempts=4)

    def _wait(self, episode: Episode, regrasp: RegraspPlan, feedback) -> str:
        """Block until DONE/ABORTED; returns "" or the supervisor's own abort reason."""
        limit = regrasp.timeout + self.ctrl.settle_timeout_s + self.cfg.settle_margin_s
        t0: float | None = None
        last_fb = -1
        while not episode.finished.wait(0.02):
            if episode.fault:
                return self._abort(f"the simulator stopped: {episode.fault}")
            state = episode.last_state
            if state is not None:
                t0 = _stamp(state) if t0 is None else t0
                if _stamp(state) - t0 > limit:
                    return self._abort(f"no DONE within {limit:.2f} s of sim time")
                # The simulator is the judge of lost commands: it advances only on valid
                # ones (lockstep) and enters its safe state when they stop (its watchdog),
                # so the supervisor need not count every command under load.
                if episode.armed and state.safe_stop:
                    gap = _stamp(state) - episode.last_command_t
                    return self._abort(self._lost_controller(episode, state, gap))
            if time.monotonic() - episode.last_wall > self.cfg.stall_wall_s:
                return self._abort(self._stall_reason(episode))
            if feedback is not None and state is not None and \
                    episode.steps - last_fb >= self.cfg.feedback_every:
                last_fb = episode.steps
                if feedback(_feedback(episode, state, t0)):
                    return self._abort("cancelled by the client")
        return ""

    def _lost_controller(self, episode: Episode, state: ObjectState, gap: float) -> str:
        return (f"the controller stopped answering: no command for {max(gap, 0.0) * 1e3:.0f} "
                f"ms of sim time (last in phase "
                f"{PHASE_NAMES.get(episode.phase, episode.phase)}); the simulator went to "
                f"its safe state (bar clamped, arm braking)")

    def _stall_reason(self, episode: Episode) -> str:
        last = episode.last_state
        what = "no state from the simulator" if last is None else \
            f"no new state from the simulator (last: step {last.step})"
        return (f"{what} for {self.cfg.stall_wall_s:g} s of wall time, in phase "
                f"{PHASE_NAMES.get(episode.phase, episode.phase)}: the simulator stopped or "
                f"the graph is stuck")

    def _abort(self, reason: str) -> str:
        self.get_logger().warn(f"aborting the regrasp: {reason}")
        # Short waits: when the controller is the one that died there is nobody to cancel.
        service_call.call(self.cancel_client, Trigger.Request(), "controller cancel", 0.5, 1.0)
        return reason

    def _result(self, episode: Episode, regrasp: RegraspPlan, why: str,
                bag: str) -> dict[str, Any]:
        state = episode.last_state
        done = episode.phase == GripperCommand.DONE and not why
        theta = state.theta if state is not None else math.nan
        theta_dot = state.theta_dot if state is not None else math.nan
        if done:
            # The controller's DONE event carries its catch time; it may trail the command.
            deadline = time.monotonic() + 0.5
            while not math.isfinite(episode.catch_time) and time.monotonic() < deadline:
                time.sleep(0.01)
            message = (f"regrasped to {math.degrees(theta):.2f} deg (goal "
                       f"{math.degrees(regrasp.theta_goal):.2f} deg), caught at "
                       f"{episode.caught_after():.3f} s")
        else:
            if not why:
                time.sleep(0.1)  # the phase event may trail the command by a moment
            message = why or "the controller aborted the regrasp: " + (
                episode.reason or f"phase {PHASE_NAMES.get(episode.phase, episode.phase)}")
        return {
            "success": done, "message": message, "theta_final": theta,
            "theta_dot_final": theta_dot, "catch_time": episode.caught_after(),
            "pitch_used": regrasp.pitch, "bag_path": bag,
            "final_phase": "DONE" if done else "ABORTED",
            "energy_error_final": episode.energy_error_catch,
            "peak_pivot_acceleration": episode.peak_accel,
            "linear_slip_count": state.linear_slip_count if state is not None else 0,
        }


def _feedback(episode: Episode, state: ObjectState, t0: float | None):
    return RegraspAction.Feedback(
        phase=episode.phase, sim_time=_stamp(state) - (t0 or _stamp(state)),
        theta=state.theta, theta_dot=state.theta_dot,
        energy_error=state.energy - state.energy_goal)


def _refusal(message: str, phase: str = "REJECTED", pitch: float = math.nan,
             bag: str = "") -> dict[str, Any]:
    return {"success": False, "message": message, "theta_final": math.nan,
            "theta_dot_final": math.nan, "catch_time": math.nan, "pitch_used": pitch,
            "bag_path": bag, "final_phase": phase, "energy_error_final": math.nan,
            "peak_pivot_acceleration": 0.0, "linear_slip_count": 0}


def _fill(msg: Any, result: dict[str, Any]) -> Any:
    for key, value in result.items():
        setattr(msg, key, value)
    return msg


def main(args: list[str] | None = None) -> int:
    """Entry point ``supervisor``: exits 2 with one line on stderr for a bad parameter."""
    return ros_params.run_node("supervisor", Supervisor, spin=_spin, args=args)


def _spin(node: Supervisor) -> None:
    """Several threads for the requests (a regrasp blocks one while refusals go on) and one
    EventsExecutor thread for the monitor node's 1 kHz topics."""
    stop = threading.Event()
    topics = threading.Thread(target=ros_params.spin_events, args=(node.monitor, stop),
                              name="supervisor_topics", daemon=True)
    topics.start()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    finally:
        node.bags.stop()  # finalise an episode bag left open by Ctrl-C
        stop.set()
        topics.join(timeout=2.0)
        executor.shutdown()
        node.monitor.destroy_node()


if __name__ == "__main__":
    sys.exit(main())
