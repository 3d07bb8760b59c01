"""One bag per regrasp: the supervisor's side of the ``bag_recorder`` episode interface.

The recorder starts a bag at a path when its ``bag_path`` parameter is set (through its
standard ``/bag_recorder/set_parameters`` service) and finalises it on
``/bag_recorder/stop``; see :mod:`mcap_recorder.recorder_node`. Recording is
best-effort for the regrasp: without a recorder the regrasp still runs and the response's
``bag_path`` is empty, and the log says why.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from mcap_recorder.recorder_node import split_request
from swingup_supervisor import service_call

RECORDER = "/bag_recorder"
WAIT_S = 5.0
READY_WAIT_S = 10.0
#: What an episode bag must hold from its first message on.
CORE_TOPICS = {"/clock", "/swingup/object_state", "/swingup/command", "/joint_states"}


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
        self._status = node.create_client(Trigger, f"{RECORDER}/status", callback_group=group)
        self._ready = False

    def start(self, number: int, plan: Any) -> str:
        """Start the bag of regrasp ``number``; returns its path, or "" when not recording."""
        if not self.enabled:
            return ""
        self._await_subscriptions()
        path = self._path(number, plan)
        response = self._call(self._set, split_request(str(path)))
        if response is None:
            self.node.get_logger().warn(f"not recording regrasp {number}: no bag_recorder")
            return ""
        result = response.results[0] if response.results else None
        if result is None or not result.successful:
            why = result.reason if result is not None else "no answer"
            self.node.get_logger().warn(f"not recording regrasp {number}: {why}")
            return ""
        self._open = True
        return str(path)

    def _await_subscriptions(self) -> None:
        """Once: wait until the recorder subscribes to the episode's topics (it discovers
        them periodically), so that the first bag does not miss the first states."""
        if self._ready:
            return
        deadline = time.monotonic() + READY_WAIT_S
        while time.monotonic() < deadline:
            status = self._call(self._status, Trigger.Request())
            subscribed = set(json.loads(status.message).get("subscribed", [])) if status else set()
            if subscribed >= CORE_TOPICS:
                time.sleep(0.5)  # and let DDS match the new readers to the publishers
                self._ready = True
                return
            time.sleep(0.1)
        self.node.get_logger().warn("the bag_recorder has not subscribed to "
                                    f"{sorted(CORE_TOPICS)} yet; recording anyway")
        self._ready = True

    @property
    def recording(self) -> bool:
        """An episode bag is open."""
        return self._open

    def stop(self) -> None:
        """Finalise the episode's bag (idempotent)."""
        if self._open:
            self._open = False
            if self._call(self._stop, Trigger.Request()) is None:
                self.node.get_logger().warn("the bag_recorder did not confirm the stop")

    def _path(self, number: int, plan: Any) -> Path:
        if self._next_path:
            path, self._next_path = Path(self._next_path), ""
            return path.resolve()
        stamp = time.strftime("%Y%m%d-%H%M%S")
        name = (f"regrasp_{stamp}_{number:04d}_{_deg(plan.theta_initial)}_to_"
                f"{_deg(plan.theta_goal)}")
        return (self.bag_dir / name).resolve()

    def _call(self, client, request):
        # A split finalises the previous bag first, which may take a moment.
        response = service_call.call(client, request, "bag_recorder", WAIT_S, 60.0)
        return None if isinstance(response, str) else response


def _deg(angle: float) -> str:
    value = round(math.degrees(angle))
    return f"m{-value}" if value < 0 else f"{value}"
