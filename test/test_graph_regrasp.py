"""Algorithm 1 over the ROS graph: the real nodes as processes, requests over DDS (issue 4)."""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from conftest import ROOT, private_domain, ros_env
from graph_helpers import regrasp, set_parameter, start_graph

from swingup_interfaces.msg import GripperCommand

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def friction_graph(tmp_path_factory):
    graph = start_graph(tmp_path_factory.mktemp("graph_friction"))
    yield graph
    graph.stop()


def assert_regrasped(result: dict, goal_deg: float) -> None:
    assert result["success"], result["message"]
    assert result["final_phase"] == "DONE"
    assert abs(result["theta_final_deg"] - goal_deg) <= 0.5, result
    assert abs(result["theta_dot_final"]) <= 0.05, result


def test_paper_case_one_with_friction(client_node, friction_graph) -> None:
    result = regrasp(client_node, 80.0, -110.0, 130.0)
    assert_regrasped(result, -110.0)
    assert result["pitch_deg"] == pytest.approx(130.0)
    assert result["linear_slip_count"] == 0


def test_paper_case_two_swing_down_with_friction(client_node, friction_graph) -> None:
    result = regrasp(client_node, -80.0, 110.0, 130.0)
    assert_regrasped(result, 110.0)


@pytest.mark.parametrize("theta_from, theta_to, pitch, expect, code", [
    (math.nan, -110.0, 130.0, "theta_initial must be a finite angle", "BAD_REQUEST"),
    (80.0, 400.0, 130.0, "outside [-180, 180] deg", "BAD_REQUEST"),
    (80.0, -110.0, 1000.0, "pitch", "BAD_REQUEST"),
    # phi_o = 10 deg, phi_d = 180: a swing-down that stays on one side, (26) fails. (Pitch
    # -50 deg, refused for travel by the unlimited law, now fits: the limit-aware law pumps
    # within the arm's speed and travel.)
    (80.0, -110.0, -70.0, "cannot regrasp", "SAME_SIDE"),
    (80.0, 80.0, None, "nothing to regrasp", "NOTHING_TO_REGRASP"),
])
def test_bad_requests_are_refused_with_a_reason(client_node, friction_graph, theta_from,
                                                theta_to, pitch, expect, code) -> None:
    result = regrasp(client_node, theta_from, theta_to, pitch)
    assert not result["success"]
    assert expect in result["message"], result["message"]
    assert result["final_phase"] == "REJECTED"
    assert result["outcome"] == "REFUSED" and result["reason"] in code.split(), result


def test_negative_timeout_is_refused(client_node, friction_graph) -> None:
    result = regrasp(client_node, 80.0, -110.0, 130.0, timeout=-1.0)
    assert not result["success"] and "timeout" in result["message"]
    assert result["reason"] == "BAD_REQUEST"


def test_a_param_set_on_the_controller_changes_the_next_regrasp(client_node,
                                                                friction_graph) -> None:
    """Issue 15 item 3: ``ros2 param set /controller controller.gain 60.0`` takes effect
    on the next supervised regrasp (the supervisor plans with, and sends, the controller's
    live value), and a bad value is refused by the node that owns it."""
    at_80 = regrasp(client_node, 80.0, -110.0, 130.0)
    assert at_80["success"], at_80
    assert not set_parameter(client_node, "/controller", "controller.gain", -5.0)[0]
    assert not set_parameter(client_node, "/supervisor", "controller.gain", 60.0)[0]
    ok, why = set_parameter(client_node, "/controller", "controller.gain", 60.0)
    assert ok, why
    try:
        at_60 = regrasp(client_node, 80.0, -110.0, 130.0)
    finally:
        set_parameter(client_node, "/controller", "controller.gain", 80.0)
    assert at_60["success"], at_60
    assert at_60["catch_time_s"] != at_80["catch_time_s"]


def test_second_request_while_busy_is_refused_and_graph_keeps_serving(
        client_node, friction_graph) -> None:
    # The first client is another process (scripts/regrasp, as a user would run it).
    first = subprocess.Popen(
        [str(ROOT / "scripts" / "regrasp"), "--from", "80", "--to", "-110", "--pitch", "130",
         "--json"], cwd=ROOT, env=ros_env(), stdout=subprocess.PIPE, text=True)
    # Wait until the first regrasp is under way (the controller commands a swing) ...
    running: list = []
    sub = client_node.create_subscription(
        GripperCommand, "/swingup/command",
        lambda m: running.append(m) if m.phase == GripperCommand.SWING else None, 50)
    deadline = time.monotonic() + 60
    while not running and time.monotonic() < deadline and first.poll() is None:
        rclpy.spin_once(client_node, timeout_sec=0.05)
    client_node.destroy_subscription(sub)
    assert running, "the first regrasp never started swinging"
    # ... then a second request must be refused at once.
    refused = regrasp(client_node, -80.0, 110.0, 130.0)
    assert not refused["success"] and "busy" in refused["message"], refused
    assert refused["reason"] == "BUSY"
    out, _ = first.communicate(timeout=120)
    assert refused["final_phase"] == "REJECTED"
    assert first.returncode == 0, out
    assert json.loads(out.strip().splitlines()[-1])["success"]
    # ... and afterwards the graph serves the next one normally.
    assert_regrasped(regrasp(client_node, -80.0, 110.0, 130.0), 110.0)


def test_demo_runs_the_paper_case_from_the_readme(tmp_path: Path) -> None:
    bag = tmp_path / "demo_bag"
    # Its own domain: the demo's graph must not meet this module's running graph.
    proc = subprocess.run([str(ROOT / "scripts" / "demo"), "--json", "--bag", str(bag)],
                          cwd=ROOT, env=ros_env(ROS_DOMAIN_ID=private_domain()),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["success"] and abs(result["theta_final_deg"] + 110.0) <= 0.5
    for key in ("message", "theta_dot_final", "catch_time_s", "pitch_deg", "bag"):
        assert key in result
    assert Path(result["bag"]) == bag.resolve()
    assert (bag / "metadata.yaml").is_file()

