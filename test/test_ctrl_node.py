"""The controller node as its own process over DDS: lockstep answers, arm, cancel, bad config.

Starts the installed executable when the workspace has it, else the same ``main`` through
``python -m`` (the library is on PYTHONPATH). Waits are guards with generous wall-clock
limits, never measurements.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
msgs = pytest.importorskip("swingup_interfaces.msg")
srvs = pytest.importorskip("swingup_interfaces.srv")
from conftest import ros_env  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]
EXE = ROOT / "install" / "swingup_controller" / "lib" / "swingup_controller" / "controller"
PARAMS = ["--params-file", str(ROOT / "config" / "bar.yaml"),
          "--params-file", str(ROOT / "config" / "controller.yaml")]
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def _command(*ros_args: str) -> list[str]:
    head = [str(EXE)] if EXE.exists() else [sys.executable, "-m",
                                            "swingup_controller.controller_node"]
    return [*head, "--ros-args", *PARAMS, *ros_args]


def _env() -> dict[str, str]:
    env = ros_env()
    paths = [str(ROOT / "src" / "swingup_sim"), str(ROOT / "src" / "swingup_controller")]
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")])
    return env


class Peer(Node):
    """The simulator's side: publishes states, collects commands, calls the services."""

    def __init__(self) -> None:
        super().__init__("ctrl_test_peer")
        self.commands: list = []
        self.pub = self.create_publisher(msgs.ObjectState, "/swingup/object_state", QOS)
        self.create_subscription(msgs.GripperCommand, "/swingup/command",
                                 self.commands.append, QOS)
        self.arm = self.create_client(srvs.ArmController, "/swingup/controller/arm")
        self.cancel = self.create_client(Trigger, "/swingup/controller/cancel")

    def state(self, step: int, episode: int = 1, t: float | None = None) -> msgs.ObjectState:
        t = step * 0.001 if t is None else t
        msg = msgs.ObjectState(step=step, episode=episode, theta=math.radians(80.0),
                               phi=math.radians(-150.0), psi=math.radians(130.0),
                               theta_goal=math.radians(-110.0))
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = round((t - int(t)) * 1e9)
        return msg

    def exchange(self, msg: msgs.ObjectState, timeout: float = 10.0):
        """Publish one state (again every 0.2 s, as the simulator does) until answered."""
        n = len(self.commands)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.pub.publish(msg)
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                rclpy.spin_once(self, timeout_sec=0.02)
                for cmd in self.commands[n:]:
                    if cmd.step == msg.step and cmd.episode == msg.episode:
                        return cmd
        raise AssertionError(f"no command for step {msg.step} within {timeout} s")

    def call(self, client, request, timeout: float = 10.0):
        assert client.wait_for_service(timeout_sec=timeout), client.srv_name
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self, future, timeout_sec=timeout)
        assert future.done(), f"{client.srv_name} did not answer"
        return future.result()


@pytest.fixture
def peer():
    rclpy.init()
    node = Peer()
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def test_answers_every_state_and_runs_algorithm_1(nodes, peer):
    proc = nodes(_command(), "controller", env=_env())
    first = peer.exchange(peer.state(0), timeout=30.0)
    assert first.phase == msgs.GripperCommand.IDLE and first.normal_force > 0.0
    again = peer.exchange(peer.state(0))
    assert again.normal_force == first.normal_force  # a re-published state: same answer
    reply = peer.call(peer.arm, srvs.ArmController.Request(
        episode=1, theta_goal=math.radians(-110.0), pitch=math.radians(130.0), gain=80.0,
        impact=5.0, tolerance=0.005, timeout=3.0))
    assert reply.success, reply.message
    impact = peer.exchange(peer.state(1))
    assert impact.phase == msgs.GripperCommand.IMPACT
    assert impact.pivot_acceleration == pytest.approx(-5.0)  # eq. (20) with our g
    assert peer.exchange(peer.state(2)).phase == msgs.GripperCommand.IMPACT
    busy = peer.call(peer.arm, srvs.ArmController.Request(
        episode=1, theta_goal=0.5, pitch=0.0, gain=80.0, impact=5.0, tolerance=0.005,
        timeout=3.0))
    assert not busy.success and "busy" in busy.message
    cancelled = peer.call(peer.cancel, Trigger.Request())
    assert cancelled.success
    aborted = peer.exchange(peer.state(3))
    assert aborted.phase == msgs.GripperCommand.ABORTED and aborted.normal_force > 10.0
    assert not peer.call(peer.cancel, Trigger.Request()).success
    assert proc.alive()


def test_lost_state_aborts(nodes, peer):
    nodes(_command(), "controller", env=_env())
    peer.exchange(peer.state(0), timeout=30.0)
    assert peer.call(peer.arm, srvs.ArmController.Request(
        episode=1, theta_goal=math.radians(-110.0), pitch=math.radians(130.0), gain=80.0,
        impact=5.0, tolerance=0.005, timeout=3.0)).success
    assert peer.exchange(peer.state(1)).phase == msgs.GripperCommand.IMPACT
    assert peer.exchange(peer.state(5)).phase == msgs.GripperCommand.ABORTED


@pytest.mark.parametrize(
    "override, words",
    [("controller:\n      gain: -1.0", "gain must be"),
     ("controller:\n      gian: 80.0", "unknown parameter"),
     ("controller:\n      law: bare", "law must be one of"),
     ("bar:\n      mass: 0.0", "mass must be")],
)
def test_bad_parameter_exits_with_one_line(override, words, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"/**:\n  ros__parameters:\n    {override}\n")
    done = subprocess.run(_command("--params-file", str(bad)), env=_env(), cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert lines and words in lines[-1], done.stderr
    assert lines[-1].startswith("controller: ")
