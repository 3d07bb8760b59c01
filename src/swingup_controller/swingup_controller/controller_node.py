"""The ``controller`` node: Algorithm 1 in lockstep with the simulator.

- subscribes ``/swingup/object_state`` (ObjectState) and answers *every* state on
  ``/swingup/command`` (GripperCommand) with its step and episode copied: the simulator
  advances only when the command for its current step arrives. A re-published state (same
  episode and step) gets the same command again, without advancing the state machine
  (``RegraspController.update`` caches it);
- serves ``/swingup/controller/arm`` (swingup_interfaces/srv/ArmController) and
  ``/swingup/controller/cancel`` (std_srvs/srv/Trigger).

Parameters: ``swingup_controller.config.ControllerConfig`` (config/controller.yaml) and
the bar, ``bar.*`` (config/bar.yaml), declared with their descriptions. A bad value ends
the node with a one-line error and a non-zero exit. Parameters changed at run time are
validated, and take effect at the next arm. All QoS: reliable, depth 10. The state callback
is the 1 kHz loop: no logging in it except on a phase change; the node spins on rclpy's
EventsExecutor (:func:`swingup_core.ros_params.spin_events`), several times cheaper per
message than ``rclpy.spin``.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from swingup_controller.algorithm import Phase, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.estimator import make_controller
from swingup_core import ros_params
from swingup_core.bar import BarParams
from swingup_core.params import ConfigError
from swingup_core.ros_params import declare, guard, read
from swingup_interfaces.msg import GripperCommand, ObjectState
from swingup_interfaces.srv import ArmController

QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=10)
#: Parameters every node has, besides the declared groups.
_BUILTIN = ("use_sim_time",)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


class _State:
    """The ObjectState fields the controller reads, plus ``t`` (s) from the header stamp."""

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


class ControllerNode(Node):
    """Algorithm 1 over ROS: one GripperCommand per ObjectState."""

    def __init__(self) -> None:
        super().__init__("controller")
        self.bar = declare(self, BarParams, "bar.")
        self.cfg = declare(self, ControllerConfig, "controller.")
        self._refuse_unknown()
        guard(self, {"bar.": BarParams, "controller.": ControllerConfig})
        self.controller = make_controller(self.bar, self.cfg)  # the EKF if estimator: ekf
        self._phase = self.controller.phase
        self._last_msg: ObjectState | None = None
        self._pub = self.create_publisher(GripperCommand, "/swingup/command", QOS)
        self._out = GripperCommand()
        # Phase changes with their reason (why a regrasp aborted), for the supervisor and
        # the bag; transient-local so a late subscriber still gets the last one.
        self._pub_phase = self.create_publisher(String, "/swingup/controller/phase", QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_subscription(ObjectState, "/swingup/object_state", self._on_state, QOS)
        self.create_service(ArmController, "/swingup/controller/arm", self._on_arm,
                            qos_profile=QOS)
        self.create_service(Trigger, "/swingup/controller/cancel", self._on_cancel,
                            qos_profile=QOS)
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
        cmd = self.controller.update(_State(msg))
        out = self._out  # reused: publish serialises it before returning
        out.header = msg.header
        out.step = msg.step
        out.episode = msg.episode
        out.pivot_acceleration = cmd.pivot_acceleration
        out.normal_force = cmd.normal_force
        out.phase = int(cmd.phase)
        if cmd.phase != self._phase:  # the event (with its reason) before the command
            self._phase = cmd.phase
            self._log_phase(msg)
        self._pub.publish(out)

    def _log_phase(self, msg: ObjectState) -> None:
        rec = self.controller.record
        self._pub_phase.publish(String(data=json.dumps({
            "episode": msg.episode, "step": msg.step, "phase": self._phase.name,
            "reason": rec.text, "catch_time": _finite(rec.catch_time),
            "peak_pivot_acceleration": rec.peak_pivot_acceleration})))
        text = f"episode {msg.episode} step {msg.step}: {self._phase.name}"
        if self._phase == Phase.ABORTED:
            text += f" ({rec.text})"
        elif self._phase == Phase.DONE:
            text += (f" (catch at {rec.catch_time:.3f} s, theta {rec.theta_final:.4f} rad, "
                     f"peak |a| {rec.peak_pivot_acceleration:.1f} m/s^2)")
        self.get_logger().info(text)

    # -- services ------------------------------------------------------------------------

    def _on_arm(self, request: Any, response: Any) -> Any:
        if not self.controller.active:
            # Parameters changed since the last regrasp take effect now.
            self.bar = read(self, BarParams, "bar.")
            self.cfg = read(self, ControllerConfig, "controller.")
            self.controller = make_controller(self.bar, self.cfg)
        goal = RegraspGoal(
            episode=request.episode, theta_goal=request.theta_goal, pitch=request.pitch,
            gain=request.gain, impact=request.impact, tolerance=request.tolerance,
            timeout=request.timeout)
        response.success, response.message = self.controller.arm(goal)
        self.get_logger().info(f"arm: {response.message}")
        last = self._last_msg
        if response.success and last is not None and last.episode == request.episode:
            # The simulator holds this state (idle); answer it now with the impact rather
            # than when it is next re-published.
            self._on_state(last)
        return response

    def _on_cancel(self, request: Any, response: Any) -> Any:
        response.success = self.controller.cancel("cancel service")
        response.message = ("regrasp cancelled: clamping and braking" if response.success
                            else f"nothing to cancel (phase {self.controller.phase.name})")
        self.get_logger().info(f"cancel: {response.message}")
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point ``controller``: exits 2 with one line on stderr for a bad parameter."""
    return ros_params.run_node("controller", ControllerNode, spin=ros_params.spin_events,
                               args=args)


if __name__ == "__main__":
    sys.exit(main())
