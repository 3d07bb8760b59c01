"""A peer process for the interface tests: echoes ObjectState, serves ResetSim and Regrasp.

Run as ``python test/peers/interface_peer.py``; the test process is the other side.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from swingup_interfaces.action import Regrasp
from swingup_interfaces.msg import GripperCommand, ObjectState
from swingup_interfaces.srv import ResetSim


class Peer(Node):
    def __init__(self) -> None:
        super().__init__("interface_peer")
        group = ReentrantCallbackGroup()
        self.pub = self.create_publisher(GripperCommand, "/test/echo", 10)
        self.create_subscription(ObjectState, "/test/state", self.on_state, 10)
        self.create_service(ResetSim, "/test/reset", self.on_reset)
        ActionServer(
            self, Regrasp, "/test/regrasp", self.execute,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            callback_group=group,
        )

    def on_state(self, msg: ObjectState) -> None:
        # Answer with the fields a controller would copy, so the test checks both types.
        self.pub.publish(GripperCommand(
            header=msg.header, step=msg.step, episode=msg.episode,
            pivot_acceleration=msg.theta * 2.0, normal_force=msg.normal_force,
            phase=GripperCommand.SWING,
        ))

    def on_reset(self, request: ResetSim.Request, response: ResetSim.Response):
        response.success = request.theta_initial == request.theta_initial  # not NaN
        response.message = f"reset to {request.theta_initial:.3f} rad"
        response.episode = 7
        return response

    def execute(self, handle):
        for k in range(200):
            if handle.is_cancel_requested:
                handle.canceled()
                return Regrasp.Result(success=False, message="cancelled", final_phase="ABORTED")
            handle.publish_feedback(Regrasp.Feedback(phase=GripperCommand.SWING, theta=k * 0.01))
            time.sleep(0.02)
        handle.succeed()
        return Regrasp.Result(success=True, message="done", theta_final=handle.request.theta_goal)


def main() -> None:
    rclpy.init()
    node = Peer()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
