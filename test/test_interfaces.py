"""swingup_interfaces: the generated types import, and each kind crosses DDS between processes."""

from __future__ import annotations

import math
import sys
import time

import pytest
import rclpy
from conftest import ROOT
from rclpy.action import ActionClient
from rclpy.node import Node

from swingup_interfaces.action import ExecuteRegrasp
from swingup_interfaces.action import Regrasp as RegraspAction
from swingup_interfaces.msg import (
    ControllerPhase,
    GripperCommand,
    IdentifiedBar,
    ObjectState,
    SimStatus,
)
from swingup_interfaces.srv import Regrasp, ResetSim

PEER = [sys.executable, str(ROOT / "test" / "peers" / "interface_peer.py")]


def test_the_built_package_holds_exactly_the_listed_interfaces() -> None:
    """What imports is what CMakeLists.txt generates: a build from before an interface
    was deleted (srv/ArmController, issue 16) keeps its generated module importable until
    swingup_interfaces is built from clean (rm -rf build/ install/swingup_interfaces)."""
    import importlib
    import re

    listed = re.findall(r'"(msg|srv|action)/(\w+)\.\1"',
                        (ROOT / "src" / "swingup_interfaces" / "CMakeLists.txt").read_text())
    for kind in ("msg", "srv", "action"):
        module = importlib.import_module(f"swingup_interfaces.{kind}")
        built = {name for name in dir(module) if name[0].isupper() and "_" not in name}
        assert built == {name for k, name in listed if k == kind}, kind


def test_generated_types_have_the_contract_fields() -> None:
    state = ObjectState()
    for field in ("header", "step", "theta", "theta_dot", "phi", "phi_dot", "psi", "energy",
                  "energy_goal", "contact", "friction_torque", "normal_force", "pivot_position",
                  "pivot_velocity", "pivot_acceleration", "linear_slip"):
        assert hasattr(state, field), field
    assert {ObjectState.STICK, ObjectState.SLIP, ObjectState.CLAMPED} == {0, 1, 2}
    phases = [GripperCommand.IDLE, GripperCommand.IMPACT, GripperCommand.SWING,
              GripperCommand.CATCH, GripperCommand.BRAKE, GripperCommand.DONE,
              GripperCommand.ABORTED, GripperCommand.PROBE]
    assert phases == list(range(8))
    # The controller's phases are these constants (algorithm.Phase), PROBE included.
    from swingup_controller.algorithm import Phase
    assert [int(p) for p in Phase] == list(range(8))
    bar = IdentifiedBar()
    for field in ("valid", "mass", "mass_sigma", "inertia", "inertia_sigma", "com_offset",
                  "com_offset_sigma", "nu", "nu_sigma", "probe_time_s", "probe_travel_m",
                  "theta_after_probe"):
        assert hasattr(bar, field), field
    for interface in (Regrasp.Response(), ExecuteRegrasp.Result(), RegraspAction.Result()):
        assert isinstance(interface.identified, IdentifiedBar)
    request = Regrasp.Request(pitch=math.nan)
    assert math.isnan(request.pitch)
    for field in ("success", "message", "theta_final", "theta_dot_final", "catch_time",
                  "pitch_used", "bag_path", "outcome", "recorded"):
        assert hasattr(Regrasp.Response(), field), field
        assert hasattr(RegraspAction.Result(), field), field
    assert hasattr(ResetSim.Request(), "theta_initial") and hasattr(ResetSim.Request(), "pitch")
    assert hasattr(ResetSim.Response(), "first_publish_time")
    assert hasattr(RegraspAction.Feedback(), "energy_error")


def test_the_protocol_types_have_the_contract_fields() -> None:
    """The BRIEF's contract: the controller's action, its phase, the simulator's status."""
    goal = ExecuteRegrasp.Goal()
    for field in ("episode", "theta_goal", "pitch", "gain", "impact", "tolerance", "timeout"):
        assert hasattr(goal, field), field
    for field in ("outcome", "final_phase", "final_step", "catch_time", "energy_error_final",
                  "peak_pivot_acceleration", "theta_final", "theta_dot_final",
                  "linear_slip_count"):
        assert hasattr(ExecuteRegrasp.Result(), field), field
    assert isinstance(ExecuteRegrasp.Feedback().phase, ControllerPhase)
    for field in ("stamp", "episode", "phase", "outcome"):
        assert hasattr(ControllerPhase(), field), field
    states = [SimStatus.IDLE, SimStatus.RUNNING, SimStatus.AT_REST, SimStatus.HELD]
    assert states == list(range(4))
    faults = [SimStatus.FAULT_NONE, SimStatus.FAULT_WORKSPACE, SimStatus.FAULT_PROTECTIVE_STOP,
              SimStatus.FAULT_WATCHDOG]
    assert faults == list(range(4))
    for field in ("stamp", "episode", "state", "step", "fault", "joint", "value", "limit",
                  "text"):
        assert hasattr(SimStatus(), field), field


@pytest.fixture
def node():
    rclpy.init()
    node = Node("interface_test_client")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def spin_until(node: Node, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        rclpy.spin_once(node, timeout_sec=0.05)
    return bool(predicate())


@pytest.mark.ros
def test_custom_message_crosses_processes(node: Node, nodes) -> None:
    nodes(PEER, "peer")
    received: list[GripperCommand] = []
    node.create_subscription(GripperCommand, "/test/echo", received.append, 10)
    pub = node.create_publisher(ObjectState, "/test/state", 10)
    assert spin_until(node, lambda: pub.get_subscription_count() > 0, 30), "peer never appeared"
    assert spin_until(node, lambda: node.count_publishers("/test/echo") > 0, 30)
    for step in range(5):
        pub.publish(ObjectState(step=step, episode=3, theta=0.25 * step, normal_force=1.5))
        assert spin_until(node, lambda s=step: any(m.step == s for m in received), 10)
    by_step = {m.step: m for m in received}
    assert sorted(by_step) == list(range(5))
    assert by_step[4].pivot_acceleration == pytest.approx(2.0)
    assert by_step[4].episode == 3 and by_step[4].phase == GripperCommand.SWING


@pytest.mark.ros
def test_custom_service_call(node: Node, nodes) -> None:
    nodes(PEER, "peer")
    client = node.create_client(ResetSim, "/test/reset")
    assert client.wait_for_service(timeout_sec=30)
    future = client.call_async(ResetSim.Request(theta_initial=1.25, pitch=2.0))
    assert spin_until(node, future.done, 10)
    assert future.result().success and future.result().episode == 7
    assert "1.250" in future.result().message


@pytest.mark.ros
def test_action_round_trip_with_feedback_and_cancel(node: Node, nodes) -> None:
    nodes(PEER, "peer")
    client = ActionClient(node, RegraspAction, "/test/regrasp")
    assert client.wait_for_server(timeout_sec=30)

    feedback: list[float] = []
    send = client.send_goal_async(
        RegraspAction.Goal(theta_goal=-1.9), feedback_callback=lambda f: feedback.append(
            f.feedback.theta))
    assert spin_until(node, send.done, 10) and send.result().accepted
    goal = send.result()
    assert spin_until(node, lambda: len(feedback) >= 3, 10), "no feedback arrived"
    cancel = goal.cancel_goal_async()
    assert spin_until(node, cancel.done, 10)
    assert len(cancel.result().goals_canceling) == 1
    result = goal.get_result_async()
    assert spin_until(node, result.done, 10)
    assert not result.result().result.success
    assert result.result().result.message == "cancelled"
    # feedback is monotone in the peer: what arrived arrived in order
    assert feedback == sorted(feedback)


def test_the_outcome_codes_mirror_the_message():
    """swingup_controller.outcome is the Python mirror of msg/RegraspOutcome: same names,
    same numbers, so a code means the same on the wire and in the library."""
    from swingup_controller.outcome import Outcome, Reason
    from swingup_interfaces.msg import RegraspOutcome

    constants = {k: v for k, v in vars(RegraspOutcome).items()
                 if k.isupper() and isinstance(v, int)}
    expected = {m.name: m.value for m in Outcome} | {m.name: m.value for m in Reason}
    assert constants == expected
