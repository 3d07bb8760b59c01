"""One bag per regrasp: the supervisor's side of the ``bag_recorder`` episode interface.

The recorder starts a bag at a path when its ``bag_path`` parameter is set (through its
standard ``/bag_recorder/set_parameters`` service) and finalises it on
``/bag_recorder/stop``; see :mod:`swingup_controller.bag.recorder_node`. Recording is
best-effort for the regrasp: without a recorder the regrasp still runs and the response's
``bag_path`` is empty, and the log says why.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from swingup_controller import service_call
from swingup_controller.bag.recorder_node import split_request

RECORDER = "/bag_recorder"
WAIT_S = 5.0


class EpisodeBags:
    def __init__(self, node: Node, bag_dir: str, enabled: bool, first_path: str = "") -> None:
        self.node = node
        self.bag_dir = Path(bag_dir)
        self.enabled = enabled
        self._next_path = first_path
        self._open = False
        group = ReentrantCallbackGroup()
        self._set = node.create_client(SetParameters, f"{RECORDER}/set_parameters",
                                       callback_group=group)
        self._stop = node.create_client(Trigger, f"{RECORDER}/stop", callback_group=group)

    def start(self, episode: int, plan: Any) -> str:
        """Start the episode's bag; returns its path, or "" when not recording."""
        if not self.enabled:
            return ""
        path = self._path(episode, plan)
        response = self._call(self._set, split_request(str(path)))
        if response is None:
            self.node.get_logger().warn(f"not recording episode {episode}: no bag_recorder")
            return ""
        result = response.results[0] if response.results else None
        if result is None or not result.successful:
            why = result.reason if result is not None else "no answer"
            self.node.get_logger().warn(f"not recording episode {episode}: {why}")
            return ""
        self._open = True
        return str(path)

    def stop(self) -> None:
        """Finalise the episode's bag (idempotent)."""
        if self._open:
            self._open = False
            if self._call(self._stop, Trigger.Request()) is None:
                self.node.get_logger().warn("the bag_recorder did not confirm the stop")

    def _path(self, episode: int, plan: Any) -> Path:
        if self._next_path:
            path, self._next_path = Path(self._next_path), ""
            return path.resolve()
        stamp = time.strftime("%Y%m%d-%H%M%S")
        name = (f"regrasp_{stamp}_ep{episode:04d}_{_deg(plan.theta_initial)}_to_"
                f"{_deg(plan.theta_goal)}")
        return (self.bag_dir / name).resolve()

    def _call(self, client, request):
        # A split finalises the previous bag first, which may take a moment.
        response = service_call.call(client, request, "bag_recorder", WAIT_S, 60.0)
        return None if isinstance(response, str) else response


def _deg(angle: float) -> str:
    value = round(math.degrees(angle))
    return f"m{-value}" if value < 0 else f"{value}"
