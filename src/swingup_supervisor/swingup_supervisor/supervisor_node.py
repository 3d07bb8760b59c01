"""The ``supervisor`` node: one regrasp at a time, as a service and as an action.

``/swingup/regrasp`` (srv/Regrasp and action/Regrasp, same name, different kinds) takes a
request and, per regrasp, in this order:

1. reads the controller's live parameters (``bar.*``, ``controller.*``) from
   ``/controller/get_parameters`` and the simulator's (``sim.*``) from
   ``/simulator/get_parameters``: the supervisor holds none of them, so a
   ``ros2 param set /controller controller.gain 60.0`` changes the next regrasp;
2. validates the request and chooses or checks the pitch with those values
   (``request.plan``);
3. resets the simulator (``/swingup/sim/reset``; its ``first_publish_time``);
4. starts the episode bag at that time (``episode_bags.start``);
5. sends the controller's ``ExecuteRegrasp`` goal (``/swingup/controller/execute``); its
   feedback (the phase) is this action's feedback, a cancel of this action cancels it;
6. waits for the goal's result and for the episode's ``SimStatus`` AT_REST or HELD
   (``/swingup/sim/status``, latched, published on change);
7. stops the bag (``episode_bags.stop``) and answers with the controller's record and the
   episode's figures against the arm's URDF limits (the status's peak joint speed and
   effort ratios and the limiting joint).

A fault of the simulator (HELD: a protective stop with the joint, its speed and the limit;
the workspace edge; the watchdog) ends the regrasp with its reason (PROTECTIVE_STOP,
WORKSPACE, CONTROLLER_LOST) and the simulator's words, whatever the controller reports.

It subscribes to no per-step topic: the controller's action and the simulator's status say
all it needs. A second request while one runs is refused at once (BUSY), never queued.

Wall-clock guards catch a node that is gone (``stall_wall_s``): the simulator and the
controller are asked for a parameter every ``stall_wall_s / 5``; no answer from either for
``stall_wall_s`` ends the regrasp as SIMULATOR_LOST or CONTROLLER_LOST. A controller killed
mid-swing is seen sooner, by the simulator's watchdog (SimStatus HELD, FAULT_WATCHDOG).
"""

from __future__ import annotations

import functools
import math
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rcl_interfaces.srv import GetParameters
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from swingup_controller.config import ControllerConfig
from swingup_controller.controller_node import identified_msg
from swingup_controller.limits import ArmSpec
from swingup_controller.outcome import Outcome, Reason, Verdict
from swingup_controller.request import RegraspPlan, RequestError, plan
from swingup_core import arm as arm_model
from swingup_core import ros_params
from swingup_core.bar import BarParams
from swingup_core.params import ConfigError, build, doc, require_positive, shipped
from swingup_interfaces.action import ExecuteRegrasp
from swingup_interfaces.action import Regrasp as RegraspAction
from swingup_interfaces.msg import ControllerPhase, GripperCommand, RegraspOutcome, SimStatus
from swingup_interfaces.srv import Regrasp, ResetSim
from swingup_sim.simulator import SimConfig
from swingup_supervisor import service_call
from swingup_supervisor.episode_bags import EpisodeBags
from swingup_supervisor.service_call import CallError

#: Requests a service may hold before it drops any (many clients at the same moment).
REQUEST_QUEUE = 1000
CONTROLLER, SIMULATOR = "/controller", "/simulator"
SERVICE = "/swingup/regrasp"
#: The DDS topics of SERVICE's requests and replies (rmw_fastrtps' naming).
REQUEST_TOPIC, REPLY_TOPIC = "rq/swingup/regraspRequest", "rr/swingup/regraspReply"
EXECUTE_ACTION = "/swingup/controller/execute"
STATUS_TOPIC = "/swingup/sim/status"
RESET_SERVICE = "/swingup/sim/reset"
#: The simulator's fault -> the reason of the regrasp it ends.
FAULT_REASONS = {SimStatus.FAULT_WORKSPACE: Reason.WORKSPACE,
                 SimStatus.FAULT_PROTECTIVE_STOP: Reason.PROTECTIVE_STOP,
                 SimStatus.FAULT_WATCHDOG: Reason.CONTROLLER_LOST}
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
@shipped("supervisor.yaml")
class SupervisorConfig:
    """The supervisor's own parameters (wall-clock guards and episode recording)."""

    record_episodes: bool = doc("record each regrasp as its own bag via bag_recorder")
    bag_dir: str = doc("directory for episode bags (relative to the working dir)")
    first_bag_path: str = doc("exact bag directory of the first episode (scripts/demo --bag); "
                              "later episodes are named under bag_dir")
    service_wait_wall_s: float = doc("wall time to wait for a service or the controller's "
                                     "action to answer, s")
    stall_wall_s: float = doc("wall time without an answer from the simulator or the "
                              "controller before the regrasp is aborted as lost, s")

    def __post_init__(self) -> None:
        require_positive(self, "service_wait_wall_s", "stall_wall_s")


@dataclass(frozen=True)
class LiveConfig:
    """What the supervisor plans with, read from the nodes that own it before each regrasp."""

    bar: BarParams
    ctrl: ControllerConfig
    sim: SimConfig


@functools.lru_cache(maxsize=4)
def _geometry(bar: BarParams, gripper_length: float) -> arm_model.PlanarGeometry:
    """The arm's kinematic model (as a real cell has its robot's), per bar and gripper."""
    return arm_model.build_arm(bar, gripper_length).geometry


@dataclass
class Record:
    """The answer to one request (srv/Regrasp's response fields)."""

    verdict: Verdict
    pitch_used: float = math.nan
    final_phase: str = "REJECTED"  # DONE, ABORTED, or REJECTED when refused
    theta_final: float = math.nan
    theta_dot_final: float = math.nan
    catch_time: float = math.nan
    energy_error_final: float = math.nan  # the controller's figure, never recomputed here
    peak_pivot_acceleration: float = 0.0
    linear_slip_count: int = 0
    bag_path: str = ""
    recorded: bool = False
    message: str = ""
    # The episode's arm against its URDF limits (the simulator's AT_REST/HELD status).
    peak_joint_speed_ratio: float = math.nan
    peak_joint_effort_ratio: float = math.nan
    limiting_joint: str = ""
    # The controller's identified bar (msg/IdentifiedBar; None: no probe ran)
    identified: Any = None

    def fill(self, msg: Any) -> Any:
        """Set ``msg``'s (a Regrasp response or action result) fields from this record."""
        for name in ("pitch_used", "final_phase", "theta_final", "theta_dot_final",
                     "catch_time", "energy_error_final", "peak_pivot_acceleration",
                     "linear_slip_count", "bag_path", "recorded", "peak_joint_speed_ratio",
                     "peak_joint_effort_ratio", "limiting_joint"):
            setattr(msg, name, getattr(self, name))
        msg.identified = self.identified if self.identified is not None else identified_msg(None)
        msg.success = self.verdict.outcome == Outcome.SUCCESS
        msg.message = self.message or self.verdict.text
        msg.outcome = RegraspOutcome(outcome=int(self.verdict.outcome),
                                     reason=int(self.verdict.reason), text=self.verdict.text)
        return msg


def refused(reason: Reason, text: str, **kw: Any) -> Record:
    return Record(Verdict.refused(reason, text), **kw)


@dataclass
class Episode:
    """What the supervisor knows of the running regrasp, set by callbacks on the executor's
    threads and read by the regrasp's own; ``changed`` wakes that thread."""

    number: int
    status: SimStatus | None = None  # the latest SimStatus of this episode
    phase: int = GripperCommand.IDLE
    impact_stamp: float = math.nan  # sim time the controller entered IMPACT
    changed: threading.Event = field(default_factory=threading.Event)

    def on_status(self, msg: SimStatus) -> None:
        if msg.episode == self.number:
            self.status = msg
            self.changed.set()

    @property
    def ended(self) -> bool:
        """The simulator says the episode is over (arm at rest, or held by a fault)."""
        return self.status is not None and self.status.state in (SimStatus.AT_REST,
                                                                 SimStatus.HELD)

    @property
    def fault(self) -> SimStatus | None:
        held = self.status is not None and self.status.state == SimStatus.HELD
        return self.status if held and self.status.fault != SimStatus.FAULT_NONE else None

    def on_phase(self, phase: ControllerPhase) -> RegraspAction.Feedback:
        stamp = phase.stamp.sec + 1e-9 * phase.stamp.nanosec
        if phase.phase == GripperCommand.IMPACT and math.isnan(self.impact_stamp):
            self.impact_stamp = stamp
        self.phase = phase.phase
        self.changed.set()
        since = stamp - self.impact_stamp if math.isfinite(self.impact_stamp) else 0.0
        # Per-step figures (theta, energy) are the simulator's topics, which the
        # supervisor no longer follows: NaN, as the message allows.
        return RegraspAction.Feedback(phase=phase.phase, sim_time=since, theta=math.nan,
                                      theta_dot=math.nan, energy_error=math.nan)


class Caller:
    """The one who asked: action feedback and cancel, or nothing for a service call."""

    def feedback(self, _fb: RegraspAction.Feedback) -> None:
        pass

    def cancelled(self) -> bool:
        return False


class ActionCaller(Caller):
    def __init__(self, handle: Any) -> None:
        self.handle = handle

    def feedback(self, fb: RegraspAction.Feedback) -> None:
        self.handle.publish_feedback(fb)

    def cancelled(self) -> bool:
        return self.handle.is_cancel_requested


class Liveness:
    """Asks a node for a parameter now and then; ``lost`` once it has not answered for
    ``stall_s`` of wall time (a killed node's DDS endpoints linger, its answers do not)."""

    def __init__(self, client: Any, stall_s: float) -> None:
        self.client = client
        self.stall_s = stall_s
        self.period = stall_s / 5.0
        self.answered = time.monotonic()
        self._asked = -math.inf
        self._future = None

    def poll(self) -> None:
        if self._future is not None and self._future.done():
            if self._future.exception() is None:
                self.answered = time.monotonic()
            self._future = None
        now = time.monotonic()
        if self._future is None and now - self._asked >= self.period:
            self._asked = now
            self._future = self.client.call_async(GetParameters.Request(names=["use_sim_time"]))

    @property
    def lost(self) -> bool:
        return time.monotonic() - self.answered > self.stall_s


class GoalSafeActionClient(ActionClient):
    """rclpy 7.1's ActionClient, without its lost-goal-response race.

    ``send_goal_async`` sends the request and only then registers the goal's future; on a
    multi-threaded executor the response can be taken in between, on another thread, and
    is then dropped ("Ignoring unexpected goal response"): the controller has accepted and
    runs the goal, but the supervisor never learns it (seen in test_fuzz under load). Here
    a goal response is processed only once a send in flight has registered its future.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._sending = threading.Lock()

    def send_goal_async(self, *args: Any, **kwargs: Any):
        with self._sending:
            return super().send_goal_async(*args, **kwargs)

    async def execute(self, taken_data):
        if taken_data.get("goal") is not None:
            with self._sending:
                pass  # the send that this answers has registered its future
        return await super().execute(taken_data)


class Supervisor(Node):
    def __init__(self) -> None:
        super().__init__("supervisor")
        self.cfg = ros_params.declare(self, SupervisorConfig)
        ros_params.guard(self, {"": SupervisorConfig})  # refused at run time as at start
        self._busy = threading.Lock()
        self._regrasps = 0  # regrasps run by this supervisor (names the episode bags)
        self._episode: Episode | None = None
        self._status: SimStatus | None = None  # the latest, of any episode
        self._status_lock = threading.Lock()
        self._next_bag = self.cfg.first_bag_path
        self._bags = None
        self._wire()
        self.get_logger().info("supervisor ready: /swingup/regrasp (service and action)")

    def _wire(self) -> None:
        # Requests get a group of their own, the clients' answers and the status another:
        # a regrasp blocks one request thread while its futures complete on the others.
        requests = ReentrantCallbackGroup()
        answers = ReentrantCallbackGroup()
        client = functools.partial(self.create_client, callback_group=answers)
        self.reset_client = client(ResetSim, RESET_SERVICE)
        self.params = {node: client(GetParameters, f"{node}/get_parameters")
                       for node in (CONTROLLER, SIMULATOR)}
        self.pings = {node: client(GetParameters, f"{node}/get_parameters")
                      for node in (CONTROLLER, SIMULATOR)}
        self.execute = GoalSafeActionClient(self, ExecuteRegrasp, EXECUTE_ACTION,
                                    callback_group=answers)
        self.create_subscription(SimStatus, STATUS_TOPIC, self._on_status, LATCHED,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        # A deep request queue: the default (keep-last 10) silently drops requests beyond
        # the tenth when many clients ask at once, and those clients never get an answer.
        crowd = QoSProfile(depth=REQUEST_QUEUE, reliability=ReliabilityPolicy.RELIABLE)
        service = self.create_service(Regrasp, SERVICE, self._on_service, qos_profile=crowd,
                                      callback_group=requests)
        send = service.send_response
        service.send_response = lambda response, header: self._reply(send, response, header)
        self.action = ActionServer(
            self, RegraspAction, "/swingup/regrasp", self._on_action,
            goal_callback=lambda _g: GoalResponse.ACCEPT,
            cancel_callback=lambda _h: CancelResponse.ACCEPT,
            goal_service_qos_profile=crowd, callback_group=requests)

    def _recorder(self):
        """The recorder's client (episode_bags), made on the first recorded regrasp (a
        failure there is that regrasp's "not recorded" reason, not the node's end)."""
        if self._bags is None:
            self._bags = EpisodeBags(self)
        return self._bags

    def _on_status(self, msg: SimStatus) -> None:
        with self._status_lock:
            self._status = msg
            episode = self._episode
            if episode is not None:
                episode.on_status(msg)

    def _follow_episode(self, number: int) -> Episode:
        """The episode's view, with its status if the simulator published it before the
        reset's answer reached this node (latched, so it is the latest)."""
        episode = Episode(number)
        with self._status_lock:
            self._episode = episode
            if self._status is not None:
                episode.on_status(self._status)
        return episode

    def _reply(self, send: Any, response: Regrasp.Response, header: Any) -> None:
        """Send a response once every client that asked can hear it.

        Fast DDS drops a response, without a word to either side, when the server has not
        yet matched the asking client's reply reader within 100 ms (rmw_fastrtps'
        "client will not receive response"): a client's ``wait_for_service`` sees only the
        request path. A crowd of new clients, or one new client on a loaded machine, then
        waits forever for a refusal sent in the first milliseconds. Each client has one
        request writer and one reply reader, so the response waits (at most
        ``service_wait_wall_s``) until this node knows as many reply readers as request
        writers. rclpy does not give the request's reply-reader GUID, or this would wait
        for that reader only."""
        deadline = time.monotonic() + self.cfg.service_wait_wall_s
        while not self._reply_paths_complete() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not self._reply_paths_complete():
            writers, readers = self._reply_paths()
            self.get_logger().warn(
                f"answering a /swingup/regrasp request after {self.cfg.service_wait_wall_s} s "
                f"with {readers} reply reader(s) known for {writers} request writer(s): a "
                "client not yet discovered may not receive it")
        send(response, header)

    def _reply_paths(self) -> tuple[int, int]:
        """(request writers, reply readers) of the regrasp service known to this node."""
        writers = self.get_publishers_info_by_topic(REQUEST_TOPIC, no_mangle=True)
        readers = self.get_subscriptions_info_by_topic(REPLY_TOPIC, no_mangle=True)
        return len(writers), len(readers)

    def _reply_paths_complete(self) -> bool:
        writers, readers = self._reply_paths()
        return readers >= writers

    # ---- requests ------------------------------------------------------------------
    def _on_service(self, request: Regrasp.Request, response: Regrasp.Response):
        return self._regrasp(request, Caller()).fill(response)

    def _on_action(self, handle) -> RegraspAction.Result:
        # Busy goals are accepted and then answered with the BUSY code and the reason, so
        # an action client learns *why*, as a service caller does.
        record = self._regrasp(handle.request, ActionCaller(handle))
        if record.verdict.reason == Reason.CANCELED and handle.is_cancel_requested:
            handle.canceled()
        elif record.verdict.outcome == Outcome.SUCCESS:
            handle.succeed()
        else:
            handle.abort()
        return record.fill(RegraspAction.Result())

    def _regrasp(self, request: Any, caller: Caller) -> Record:
        if not self._busy.acquire(blocking=False):
            running = self._episode
            what = f" (episode {running.number})" if running else ""
            # Logged, so that a client that got no answer can be told from a lost request.
            self.get_logger().info(f"refusing a regrasp request: busy{what}")
            return refused(Reason.BUSY, "busy: another regrasp is running" + what +
                           "; try again when it has finished")
        try:
            self.cfg = ros_params.read(self, SupervisorConfig)  # guarded when set
            try:
                live = self._live_config()
                regrasp = plan(request.theta_initial, request.theta_goal, request.pitch,
                               request.gain, request.impact, request.tolerance,
                               request.timeout, live.bar, live.ctrl,
                               functools.partial(_travel, live),
                               friction=live.sim.friction_enabled,
                               arm=ArmSpec(live.sim.gripper_length,
                                           live.sim.singularity_margin, live.bar.gravity))
            except RequestError as exc:
                return refused(exc.reason, str(exc))
            return self._run(regrasp, caller)
        except Exception as exc:  # a bug must not kill the node that serves everyone
            where = traceback.extract_tb(exc.__traceback__)[-1]
            self.get_logger().error(f"regrasp failed unexpectedly: {exc!r} at "
                                    f"{where.filename}:{where.lineno}")
            return Record(Verdict.failed(Reason.INTERNAL_ERROR, f"internal error: {exc!r}"),
                          final_phase="ABORTED")
        finally:
            self._episode = None
            self._busy.release()

    def _live_config(self) -> LiveConfig:
        """The controller's bar and tuning and the simulator's arm, as they are now."""
        ctrl = self._read_parameters(CONTROLLER, {"bar.": BarParams,
                                                  "controller.": ControllerConfig})
        sim = self._read_parameters(SIMULATOR, {"sim.": SimConfig})
        try:
            return LiveConfig(build(BarParams, ctrl, "bar."),
                              build(ControllerConfig, ctrl, "controller."),
                              build(SimConfig, sim, "sim."))
        except ConfigError as exc:  # the owners validate: only a schema mismatch lands here
            raise RequestError(f"the nodes' parameters do not fit: {exc}",
                               Reason.UNAVAILABLE) from None

    def _read_parameters(self, node: str, groups: dict[str, type]) -> dict[str, Any]:
        """``{name: value}`` of every field of ``groups`` on ``node`` (GetParameters)."""
        names = [prefix + f for prefix, cls in groups.items()
                 for f in cls.__dataclass_fields__]
        wait = self.cfg.service_wait_wall_s
        try:
            response = service_call.call(self.params[node], GetParameters.Request(names=names),
                                         f"{node} parameters", wait, wait, attempts=2)
        except CallError as exc:
            raise RequestError(str(exc), Reason.UNAVAILABLE) from None
        if len(response.values) != len(names):
            raise RequestError(f"{node} answered {len(response.values)} of {len(names)} "
                               "parameters", Reason.UNAVAILABLE)
        values = {name: parameter_value_to_python(value)
                  for name, value in zip(names, response.values, strict=True)}
        missing = [name for name, value in values.items() if value is None]
        if missing:
            raise RequestError(f"{node} does not declare {', '.join(missing)}",
                               Reason.UNAVAILABLE)
        return values

    # ---- one regrasp ---------------------------------------------------------------
    def _run(self, regrasp: RegraspPlan, caller: Caller) -> Record:
        self.get_logger().info(
            f"regrasp {math.degrees(regrasp.theta_initial):.1f} -> "
            f"{math.degrees(regrasp.theta_goal):.1f} deg at pitch "
            f"{math.degrees(regrasp.pitch):.1f} deg ({regrasp.pitch_reason})")
        wait = self.cfg.service_wait_wall_s
        if self.cfg.record_episodes:
            # What is published before the recorder subscribes is never received: a
            # recorder that has just (re)started must see the topics before the reset.
            self._recorder().wait_ready()
        try:
            reset = service_call.call(self.reset_client, ResetSim.Request(
                theta_initial=regrasp.theta_initial, pitch=regrasp.pitch,
                theta_goal=regrasp.theta_goal, pivot_x=regrasp.pivot_x,
                # The height the plan's envelope was built for (the controller limits the
                # arm along that line): the simulator must run the pivot there too.
                pivot_z=regrasp.pivot_height),
                f"the simulator reset ({RESET_SERVICE})", wait, wait, attempts=4)
        except CallError as exc:
            return refused(Reason.UNAVAILABLE, str(exc), pitch_used=regrasp.pitch)
        if not reset.success:
            return refused(Reason.BAD_REQUEST, f"the simulator refused the reset: "
                           f"{reset.message}", pitch_used=regrasp.pitch)
        episode = self._follow_episode(reset.episode)
        self._regrasps += 1
        start_ns = reset.first_publish_time.sec * 10**9 + reset.first_publish_time.nanosec
        bag, not_recorded = self._start_bag(regrasp, start_ns)
        try:
            record = self._execute(regrasp, episode, caller)
        finally:
            recorded, why = self._stop_bag(bag)
        if episode.ended:
            status = episode.status
            record.peak_joint_speed_ratio = status.peak_joint_speed_ratio
            record.peak_joint_effort_ratio = status.peak_joint_effort_ratio
            record.limiting_joint = status.limiting_joint
        record.pitch_used = regrasp.pitch
        record.bag_path, record.recorded = (recorded or bag), bool(recorded)
        why = why or not_recorded
        if why:
            record.message = f"{record.message or record.verdict.text} (not recorded: {why})"
        return record

    # ---- the episode's bag ---------------------------------------------------------
    def _start_bag(self, regrasp: RegraspPlan, start_ns: int) -> tuple[str, str]:
        """(path, "") of the started bag, ("", why) when not recording."""
        if not self.cfg.record_episodes:
            return "", ""
        path = self._bag_path(regrasp)
        try:
            return self._recorder().start(str(path), start_ns), ""
        except Exception as exc:  # episode_bags raises with a one-line reason
            self.get_logger().warn(f"not recording regrasp {self._regrasps}: {exc}")
            return "", str(exc)

    def _stop_bag(self, bag: str) -> tuple[str, str]:
        """(path of the complete bag or "", why it is not complete or "")."""
        if not bag:
            return "", ""
        lost = self._recorder().lost()
        result = self._recorder().stop()
        lost = lost or self._recorder().lost()
        if lost or not result.complete:
            return "", lost or result.text or "the bag is incomplete"
        return result.path, ""

    def _bag_path(self, regrasp: RegraspPlan) -> Path:
        if self._next_bag:
            path, self._next_bag = Path(self._next_bag), ""
            return path.resolve()
        stamp = time.strftime("%Y%m%d-%H%M%S")
        name = (f"regrasp_{stamp}_{self._regrasps:04d}_{_deg(regrasp.theta_initial)}_to_"
                f"{_deg(regrasp.theta_goal)}")
        return (Path(self.cfg.bag_dir) / name).resolve()

    # ---- the controller's goal -----------------------------------------------------
    def _execute(self, regrasp: RegraspPlan, episode: Episode, caller: Caller) -> Record:
        """Send the goal, follow it to its result and the episode's end; the record."""
        goal = ExecuteRegrasp.Goal(
            episode=episode.number, theta_goal=regrasp.theta_goal, pitch=regrasp.pitch,
            gain=regrasp.gain, impact=regrasp.impact, tolerance=regrasp.tolerance,
            timeout=regrasp.timeout, pivot_x=regrasp.pivot_x, pivot_height=regrasp.pivot_height,
            gripper_length=regrasp.gripper_length, travel_min=regrasp.travel_min,
            travel_max=regrasp.travel_max)
        wait = self.cfg.service_wait_wall_s
        if not self.execute.wait_for_server(timeout_sec=wait):
            return refused(Reason.UNAVAILABLE, f"the controller's {EXECUTE_ACTION} is not "
                           "available: is the controller running?", final_phase="ABORTED")
        sent = self.execute.send_goal_async(
            goal, feedback_callback=lambda fb: caller.feedback(episode.on_phase(fb.feedback.phase)))
        if not service_call.wait(sent, wait):
            return refused(Reason.UNAVAILABLE, f"the controller did not answer the goal "
                           f"within {wait:g} s", final_phase="ABORTED")
        handle = sent.result()
        if not handle.accepted:
            return refused(Reason.UNAVAILABLE, "the controller refused the goal",
                           final_phase="ABORTED")
        return self._follow(handle, episode, caller)

    def _follow(self, handle: Any, episode: Episode, caller: Caller) -> Record:
        """Wait for the goal's result and the simulator's end of the episode."""
        result = handle.get_result_async()
        result.add_done_callback(lambda _f: episode.changed.set())
        alive = {node: Liveness(client, self.cfg.stall_wall_s)
                 for node, client in self.pings.items()}
        own: Verdict | None = None  # the supervisor's own reason to end the regrasp
        # Once the result is in (or the supervisor ends the regrasp), the rest comes within
        # ``service_wait_wall_s`` or not at all: a guard, so that the caller gets an answer.
        deadline = math.inf
        while not (result.done() and (episode.ended or own is not None)):
            if time.monotonic() > deadline:
                self.get_logger().warn(
                    "the simulator did not report the episode's end" if result.done() else
                    "the controller did not answer the cancel")
                break
            episode.changed.wait(alive[CONTROLLER].period)
            episode.changed.clear()
            for node in alive.values():
                node.poll()
            if own is None:
                own = self._why_stop(episode, caller, alive)
                if own is not None:
                    self.get_logger().warn(f"ending the regrasp: {own.text}")
                    handle.cancel_goal_async()  # the controller clamps the bar and brakes
            if own is not None and own.reason == Reason.CONTROLLER_LOST and not result.done():
                break  # nobody is left to answer the cancel
            if (result.done() or own is not None) and math.isinf(deadline):
                deadline = time.monotonic() + self.cfg.service_wait_wall_s
        held = _fault_verdict(episode.fault) if episode.fault is not None else None
        return _record(result.result().result if result.done() else None, own, held)

    def _why_stop(self, episode: Episode, caller: Caller,
                  alive: dict[str, Liveness]) -> Verdict | None:
        """The supervisor's reason to end the regrasp now, if any."""
        if episode.fault is not None:
            return _fault_verdict(episode.fault)
        if caller.cancelled():
            return Verdict.failed(Reason.CANCELED, "cancelled by the client")
        for node, reason in ((SIMULATOR, Reason.SIMULATOR_LOST),
                             (CONTROLLER, Reason.CONTROLLER_LOST)):
            if alive[node].lost:
                return Verdict.failed(reason, f"{node} has not answered for "
                                      f"{self.cfg.stall_wall_s:g} s of wall time: is it running?")
        return None


def _fault_verdict(fault: SimStatus) -> Verdict:
    """The regrasp's end when the simulator holds the arm: its reason, in its words."""
    reason = FAULT_REASONS.get(fault.fault, Reason.OTHER)
    who = "the controller stopped answering" if reason == Reason.CONTROLLER_LOST \
        else "the simulator stopped"
    return Verdict.failed(reason, f"{who}: {fault.text}")


def _record(result: ExecuteRegrasp.Result | None, own: Verdict | None,
            held: Verdict | None = None) -> Record:
    """The answer from the controller's result (its figures, its energy error: the
    supervisor computes none) and the supervisor's own reason, which wins when it has one
    and the controller did not succeed. ``held``: the simulator's fault, when it held the
    arm; it always wins (a regrasp that ended in a protective stop, at the workspace edge
    or in the watchdog's safe stop is no success, whatever the controller saw)."""
    own = held or own
    if result is None:
        return Record(own or Verdict.failed(Reason.CONTROLLER_LOST, "no result"),
                      final_phase="ABORTED")
    verdict = Verdict(Outcome(result.outcome.outcome), Reason(result.outcome.reason),
                      result.outcome.text)
    if held is not None:
        verdict = held
    elif own is not None and verdict.outcome != Outcome.SUCCESS:
        verdict = own if own.reason != Reason.CANCELED or verdict.reason != Reason.CANCELED \
            else verdict
    done = result.final_phase == GripperCommand.DONE
    return Record(
        verdict, final_phase="DONE" if done else "ABORTED", theta_final=result.theta_final,
        theta_dot_final=result.theta_dot_final, catch_time=result.catch_time,
        energy_error_final=result.energy_error_final,
        peak_pivot_acceleration=result.peak_pivot_acceleration,
        linear_slip_count=result.linear_slip_count, identified=result.identified,
        message=_success_text(result) if verdict.outcome == Outcome.SUCCESS else "")


def _success_text(result: ExecuteRegrasp.Result) -> str:
    return (f"regrasped to {math.degrees(result.theta_final):.2f} deg, caught at "
            f"{result.catch_time:.3f} s")


def _travel(live: LiveConfig, psi: float) -> tuple[float, float]:
    """The pivot's horizontal range at pitch ``psi`` on the simulator's start line."""
    geometry = _geometry(live.bar, live.sim.gripper_length)
    _, z = arm_model.default_pivot(geometry, psi)
    return arm_model.travel_limits(geometry, z, psi, live.sim.singularity_margin)


def _deg(angle: float) -> str:
    value = round(math.degrees(angle))
    return f"m{-value}" if value < 0 else f"{value}"


def main(args: list[str] | None = None) -> int:
    """Entry point ``supervisor``: exits 2 with one line on stderr for a bad parameter."""
    return ros_params.run_node("supervisor", Supervisor, spin=_spin, args=args)


def _spin(node: Supervisor) -> None:
    """Several threads: a regrasp blocks one while refusals and its futures go on.

    ``MultiThreadedExecutor.spin`` re-raises, on its own thread, the first exception of any
    callback (rclpy collects each task's result there), which stops the node that serves
    every client: the answers of all waiting requests are then lost. So an exception of one
    callback is logged and the spin goes on."""
    executor = MultiThreadedExecutor(num_threads=6)
    executor.add_node(node)
    try:
        while node.context.ok():
            try:
                executor.spin_once(timeout_sec=0.5)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as exc:
                node.get_logger().error(f"a callback failed: {exc!r}")
    finally:
        if node._bags is not None:
            try:
                node._bags.stop()  # finalise an episode bag left open by Ctrl-C
            except Exception as exc:  # the context may be gone; the recorder finalises too
                print(f"supervisor: the episode bag was not stopped: {exc}", file=sys.stderr)
        executor.shutdown()


if __name__ == "__main__":
    sys.exit(main())


