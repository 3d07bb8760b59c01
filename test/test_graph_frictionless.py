"""Friction off (the paper's eq. 15 assumption) over the ROS graph: the paper's timing.

On the paper's ideal arm too (the ideal_arm profile): its 0.33 s catch needs 3.1x the UR5
elbow's speed limit, which the simulator enforces by default (issue 12). And on the paper's
gripper (the ideal_gripper profile), the paper's timing being the paper's: through the
default gripper's lag the ideal-arm law's first case needs more than the arm's 0.745 m of
travel and the planner refuses it (issue 13, measured headless with friction on)."""

from __future__ import annotations

import pytest
from graph_helpers import regrasp, start_graph

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def frictionless_graph(tmp_path_factory):
    graph = start_graph(tmp_path_factory.mktemp("graph_frictionless"), friction=False,
                        ideal_arm=True, ideal_gripper=True)
    yield graph
    graph.stop()


def test_paper_case_one_without_friction_catches_near_paper_time(
        client_node, frictionless_graph) -> None:
    result = regrasp(client_node, 80.0, -110.0, 130.0)
    assert result["success"], result["message"]
    assert result["catch_time_s"] == pytest.approx(0.33, rel=0.10)


def test_paper_case_two_without_friction(client_node, frictionless_graph) -> None:
    result = regrasp(client_node, -80.0, 110.0, 130.0)
    assert result["success"], result["message"]


