"""The supervisor on its own protocol (issues 15, 16, 18): the real supervisor process
against stand-ins of the controller and the simulator (``peers/fake_cell.py``).

What is checked: it subscribes to no per-step topic; it plans with the controller's live
parameters; its refusals and results carry the typed outcome; the controller's figures are
copied, not recomputed; its Regrasp action relays feedback and cancels; a simulator fault,
a silent simulator and a crowd are each answered with their code.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from action_msgs.msg import GoalStatus
from conftest import ROOT, ros_env, wait_for
from graph import Graph
from graph_helpers import answer_census, regrasp, set_parameter
from peers.fake_cell import FakeCell, Script, catch_time
from rclpy.action import ActionClient

from swingup_controller.config import ControllerConfig
from swingup_controller.outcome import Reason
from swingup_interfaces.action import Regrasp as RegraspAction
from swingup_interfaces.msg import GripperCommand, SimStatus
from swingup_interfaces.srv import Regrasp
from swingup_supervisor.regrasp_client import as_dict, build_request

pytestmark = pytest.mark.ros

#: The 1 kHz topics: the supervisor must follow none of them (issue 16).
PER_STEP = {"/swingup/object_state", "/swingup/command", "/clock", "/joint_states"}
#: What it may follow: the simulator's status and the controller's action.
ALLOWED = {"/swingup/sim/status", "/swingup/controller/execute/_action/feedback",
           "/swingup/controller/execute/_action/status"}
STALL_S = 2.0


@pytest.fixture(scope="module")
def cell(client_node):
    cell = FakeCell()
    yield cell
    cell.close()


@pytest.fixture(scope="module")
def supervisor(tmp_path_factory, cell):
    graph = Graph(log_dir=tmp_path_factory.mktemp("supervisor"), env=ros_env())
    graph.start("supervisor", params=["record_episodes:=false", f"stall_wall_s:={STALL_S}"])
    yield graph
    graph.stop()


@pytest.fixture(autouse=True)
def fresh_script(cell):
    cell.script = Script()
    yield


def spin_until(node, predicate, timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    return bool(predicate())


def supervisor_subscriptions(node) -> dict[str, set[str]]:
    """Topics each node of the supervisor's process subscribes to (``ros2 node info``)."""
    found = {}
    for name, namespace in node.get_node_names_and_namespaces():
        if name.startswith("supervisor"):
            found[name] = {t for t, _ in node.get_subscriber_names_and_types_by_node(
                name, namespace)}
    return found


def test_the_supervisor_follows_no_per_step_topic(client_node, supervisor) -> None:
    assert spin_until(client_node, lambda: "/swingup/sim/status" in
                      supervisor_subscriptions(client_node).get("supervisor", set()))
    time.sleep(1.0)  # and any helper node it would start beside it
    found = supervisor_subscriptions(client_node)
    assert list(found) == ["supervisor"], found  # no second node (the old monitor)
    assert not found["supervisor"] & PER_STEP, found
    assert found["supervisor"] <= ALLOWED, found


def test_a_regrasp_copies_the_controllers_record(client_node, cell, supervisor) -> None:
    result = regrasp(client_node, 80.0, -110.0, 130.0)
    assert result["success"] and result["outcome"] == "SUCCESS", result
    assert result["reason"] == "NONE" and result["final_phase"] == "DONE"
    goal, reset = cell.seen.goals[-1], cell.seen.resets[-1]
    assert goal.episode == cell.episode  # the goal names the episode the reset started
    assert reset.pitch == pytest.approx(math.radians(130.0))
    assert goal.theta_goal == pytest.approx(math.radians(-110.0))
    gain = ControllerConfig().gain
    assert goal.gain == gain
    # The figures are the controller's, bit for bit: the supervisor computes none.
    assert result["catch_time_s"] == catch_time(gain)
    assert result["energy_error_final_J"] == 1e-4 * gain
    assert result["recorded"] is False and result["bag"] is None


def test_a_param_set_on_the_controller_changes_the_next_regrasp(client_node, cell,
                                                                supervisor) -> None:
    """Issue 15 item 3: ``ros2 param set /controller controller.gain 60.0``."""
    at_80 = regrasp(client_node, 80.0, -110.0, 130.0)
    ok, why = set_parameter(client_node, "/controller", "controller.gain", 60.0)
    assert ok, why
    try:
        at_60 = regrasp(client_node, 80.0, -110.0, 130.0)
    finally:
        set_parameter(client_node, "/controller", "controller.gain", ControllerConfig().gain)
    assert cell.seen.goals[-1].gain == 60.0
    assert at_60["success"] and at_60["catch_time_s"] == catch_time(60.0)
    assert at_60["catch_time_s"] != at_80["catch_time_s"]


def test_a_param_set_on_the_simulator_moves_the_plan(client_node, cell, supervisor) -> None:
    """The arm's reach comes from the simulator's sim.* (here its gripper length)."""
    regrasp(client_node, 80.0, -110.0, 130.0)
    before = cell.seen.resets[-1].pivot_x
    ok, why = set_parameter(client_node, "/simulator", "sim.gripper_length", 0.15)
    assert ok, why
    try:
        regrasp(client_node, 80.0, -110.0, 130.0)
    finally:
        set_parameter(client_node, "/simulator", "sim.gripper_length", 0.1)
    assert cell.seen.resets[-1].pivot_x != before


@pytest.mark.parametrize("name, value", [("stall_wall_s", -5.0),
                                         ("service_wait_wall_s", math.inf),
                                         ("controller.gain", -5.0)])
def test_the_supervisor_refuses_a_bad_value_at_run_time(client_node, supervisor, name,
                                                        value) -> None:
    ok, why = set_parameter(client_node, "/supervisor", name, value)
    assert not ok and why, (name, why)


@pytest.mark.parametrize("case, reasons", [
    ((math.nan, -110.0, 130.0), {Reason.BAD_REQUEST}),
    ((80.0, 400.0, 130.0), {Reason.BAD_REQUEST}),
    ((80.0, 80.0, None), {Reason.NOTHING_TO_REGRASP}),
    # An analytic check of the planner: (26) fails at pitch -70 deg. (Pitch -50 deg, once
    # refused for travel, fits since the limit-aware law of issue 12; the rollout-stage
    # refusal ARM_LIMIT is tested in the library, test_arm_limits.)
    ((80.0, -110.0, -70.0), {Reason.SAME_SIDE}),
])
def test_refusals_carry_their_code(client_node, cell, supervisor, case, reasons) -> None:
    goals = len(cell.seen.goals)
    result = regrasp(client_node, *case)
    assert result["outcome"] == "REFUSED", result
    assert result["reason"] in {r.name for r in reasons}, result
    assert result["final_phase"] == "REJECTED" and result["message"]
    assert len(cell.seen.goals) == goals  # nothing was sent to the controller


def test_the_action_relays_feedback_and_a_cancel(client_node, cell, supervisor) -> None:
    """Issue 18 item 6: feedback arrives, and a cancel aborts the regrasp with CANCELED."""
    cell.script = Script(swing_wall_s=120.0)  # swings until cancelled
    client = ActionClient(client_node, RegraspAction, "/swingup/regrasp")
    phases: list[int] = []
    try:
        assert client.wait_for_server(timeout_sec=30)
        sent = client.send_goal_async(
            RegraspAction.Goal(theta_initial=math.radians(80.0),
                               theta_goal=math.radians(-110.0), pitch=math.radians(130.0)),
            feedback_callback=lambda fb: phases.append(fb.feedback.phase))
        assert spin_until(client_node, sent.done)
        handle = sent.result()
        assert handle.accepted
        assert spin_until(client_node, lambda: GripperCommand.SWING in phases)
        cancels = cell.seen.cancels
        cancel = handle.cancel_goal_async()
        done = handle.get_result_async()
        assert spin_until(client_node, lambda: cancel.done() and done.done())
    finally:
        client.destroy()
    answer = done.result()
    assert answer.status == GoalStatus.STATUS_CANCELED
    assert answer.result.outcome.reason == Reason.CANCELED, answer.result
    assert not answer.result.success and answer.result.final_phase == "ABORTED"
    assert cell.seen.cancels == cancels + 1  # passed on to the controller's goal
    assert phases[:2] == [GripperCommand.IMPACT, GripperCommand.SWING]


@pytest.mark.parametrize("fault, reason, words", [
    (SimStatus.FAULT_WORKSPACE, Reason.WORKSPACE, "the simulator stopped"),
    (SimStatus.FAULT_PROTECTIVE_STOP, Reason.PROTECTIVE_STOP, "the simulator stopped"),
    (SimStatus.FAULT_WATCHDOG, Reason.CONTROLLER_LOST, "the controller stopped answering"),
])
def test_a_simulator_fault_ends_the_regrasp_with_its_code(client_node, cell, supervisor,
                                                          fault, reason, words) -> None:
    """The fault is read from SimStatus and the controller's goal is cancelled at once
    (the fake would otherwise swing for two minutes, then succeed)."""
    cell.script = Script(swing_wall_s=120.0, fault=fault)
    cancels = cell.seen.cancels
    result = regrasp(client_node, 80.0, -110.0, 130.0)
    assert result["outcome"] == "FAILED" and result["reason"] == reason.name, result
    assert result["final_phase"] == "ABORTED"
    assert words in result["message"] and "the fake's fault" in result["message"]
    # The cancel travels beside the answer, to another node: it may arrive a moment later.
    assert wait_for(lambda: cell.seen.cancels == cancels + 1, 30), cell.seen.cancels


def test_a_silent_simulator_ends_the_regrasp_as_lost(client_node, cell, supervisor) -> None:
    cell.script = Script(swing_wall_s=120.0)
    goals = len(cell.seen.goals)
    client = client_node.create_client(Regrasp, "/swingup/regrasp")
    assert client.wait_for_service(timeout_sec=30)
    answer = client.call_async(build_request(80.0, -110.0, 130.0))
    assert spin_until(client_node, lambda: len(cell.seen.goals) > goals)
    cell.silence_simulator()
    try:
        assert spin_until(client_node, answer.done, 120)
    finally:
        cell.executor.add_node(cell.simulator)
    result = as_dict(answer.result())
    assert result["reason"] == "SIMULATOR_LOST", result
    assert "/simulator has not answered" in result["message"]


def test_twenty_clients_at_once_one_is_accepted_and_nineteen_are_busy(
        cell, supervisor) -> None:
    cell.script = Script(swing_wall_s=2.0)
    done = subprocess.run([sys.executable, str(Path(ROOT) / "test" / "peers" / "crowd.py"),
                           "20"], cwd=ROOT, env=ros_env(), capture_output=True, text=True,
                          timeout=300)
    results = json.loads(done.stdout.strip().splitlines()[-1])
    assert None not in results, (f"{results.count(None)} of 20 got no answer; "
                                 f"{answer_census(supervisor)}")
    reasons = sorted(r["reason"] for r in results)
    assert reasons == ["BUSY"] * 19 + ["NONE"], reasons
