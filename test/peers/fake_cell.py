"""Stand-ins for the controller and the simulator, as the supervisor sees them.

Two nodes named ``controller`` and ``simulator`` with the real parameters (the same
dataclasses, declared and guarded the same way), the simulator's ``/swingup/sim/reset`` and
latched ``/swingup/sim/status``, and the controller's ``/swingup/controller/execute`` action
(ExecuteRegrasp), which walks through the phases on a short wall-clock script instead of
running Algorithm 1. They let the supervisor be tested on its own protocol, with figures
the test chose, without the 1 kHz loop. No per-step topic at all: a supervisor that still
listened to one would wait for nothing.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from swingup_controller.config import ControllerConfig
from swingup_controller.outcome import Outcome, Reason
from swingup_core.bar import BarParams
from swingup_core.ros_params import declare, guard
from swingup_interfaces.action import ExecuteRegrasp
from swingup_interfaces.msg import ControllerPhase, GripperCommand, RegraspOutcome, SimStatus
from swingup_interfaces.srv import ResetSim
from swingup_sim.simulator import SimConfig

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PHASES = (GripperCommand.IMPACT, GripperCommand.SWING, GripperCommand.CATCH,
          GripperCommand.BRAKE, GripperCommand.DONE)


@dataclass
class Script:
    """What the fake does with the next goal."""

    phase_wall_s: float = 0.05  # wall time in each phase
    swing_wall_s: float = 0.05  # wall time in SWING (long: time to cancel or fault)
    fault: int = SimStatus.FAULT_NONE  # published as HELD once SWING is reached
    answer_cancel: bool = True  # False: a controller that ignores cancels


@dataclass
class Seen:
    resets: list = field(default_factory=list)
    goals: list = field(default_factory=list)
    cancels: int = 0


def catch_time(gain: float) -> float:
    """The fake's 'physics': the catch time falls with Gamma (the paper's 0.33 s at 80)."""
    return 0.33 * 80.0 / gain


class FakeCell:
    def __init__(self) -> None:
        self.script = Script()
        self.seen = Seen()
        self.episode = 0
        self.controller = rclpy.create_node("controller")
        self.simulator = rclpy.create_node("simulator")
        declare(self.controller, BarParams, "bar.")
        declare(self.controller, ControllerConfig, "controller.")
        guard(self.controller, {"bar.": BarParams, "controller.": ControllerConfig})
        declare(self.simulator, BarParams, "bar.")
        declare(self.simulator, SimConfig, "sim.")
        guard(self.simulator, {"bar.": BarParams, "sim.": SimConfig})
        group = ReentrantCallbackGroup()
        self.status_pub = self.simulator.create_publisher(SimStatus, "/swingup/sim/status",
                                                          LATCHED)
        self.simulator.create_service(ResetSim, "/swingup/sim/reset", self._on_reset,
                                      callback_group=group)
        self.action = ActionServer(
            self.controller, ExecuteRegrasp, "/swingup/controller/execute", self._execute,
            goal_callback=lambda _g: GoalResponse.ACCEPT, cancel_callback=self._on_cancel,
            callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=4)
        self.executor.add_node(self.controller)
        self.executor.add_node(self.simulator)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(5)
        self.action.destroy()
        self.controller.destroy_node()
        self.simulator.destroy_node()

    def silence_simulator(self) -> None:
        """The simulator stops answering (as if killed): nothing of it spins any more."""
        self.executor.remove_node(self.simulator)

    # ---- simulator -----------------------------------------------------------------
    def status(self, state: int, fault: int = SimStatus.FAULT_NONE, text: str = "") -> None:
        self.status_pub.publish(SimStatus(
            stamp=self.simulator.get_clock().now().to_msg(), episode=self.episode, state=state,
            fault=fault, value=math.nan, limit=math.nan, text=text))

    def _on_reset(self, request: ResetSim.Request, response: ResetSim.Response):
        self.seen.resets.append(request)
        self.episode += 1
        response.first_publish_time = self.simulator.get_clock().now().to_msg()
        self.status(SimStatus.IDLE)
        response.success, response.episode = True, self.episode
        response.pivot_position = 0.0 if math.isnan(request.pivot_x) else request.pivot_x
        return response

    # ---- controller ----------------------------------------------------------------
    def _on_cancel(self, _handle) -> CancelResponse:
        self.seen.cancels += 1
        return CancelResponse.ACCEPT if self.script.answer_cancel else CancelResponse.REJECT

    def _execute(self, handle) -> ExecuteRegrasp.Result:
        goal, script = handle.request, self.script
        self.seen.goals.append(goal)
        self.status(SimStatus.RUNNING)
        for phase in PHASES:
            self._feedback(handle, goal, phase)
            if phase == GripperCommand.DONE:
                break
            hold = script.swing_wall_s if phase == GripperCommand.SWING else script.phase_wall_s
            if phase == GripperCommand.SWING and script.fault != SimStatus.FAULT_NONE:
                self.status(SimStatus.HELD, script.fault, "the fake's fault")
            end = time.monotonic() + hold
            while time.monotonic() < end:
                if handle.is_cancel_requested:
                    return self._aborted(handle, goal, Reason.CANCELED, "cancelled")
                time.sleep(0.01)
        self.status(SimStatus.AT_REST)
        handle.succeed()
        return ExecuteRegrasp.Result(
            outcome=RegraspOutcome(outcome=int(Outcome.SUCCESS), reason=int(Reason.NONE),
                                   text="fake: DONE"),
            final_phase=GripperCommand.DONE, final_step=400, catch_time=catch_time(goal.gain),
            energy_error_final=1e-4 * goal.gain, peak_pivot_acceleration=goal.impact,
            theta_final=goal.theta_goal, theta_dot_final=0.0, linear_slip_count=0)

    def _feedback(self, handle, goal, phase: int) -> None:
        handle.publish_feedback(ExecuteRegrasp.Feedback(phase=ControllerPhase(
            stamp=self.controller.get_clock().now().to_msg(), episode=goal.episode,
            phase=phase)))

    def _aborted(self, handle, goal, reason: Reason, text: str) -> ExecuteRegrasp.Result:
        self._feedback(handle, goal, GripperCommand.ABORTED)
        if self.script.fault == SimStatus.FAULT_NONE:
            self.status(SimStatus.AT_REST)
        handle.canceled()
        return ExecuteRegrasp.Result(
            outcome=RegraspOutcome(outcome=int(Outcome.FAILED), reason=int(reason), text=text),
            final_phase=GripperCommand.ABORTED, catch_time=math.nan,
            energy_error_final=math.nan, theta_final=goal.theta_goal + 1.0)
