"""The graph at a UR5 CB3's 125 Hz (issue 14), recorded inside the simulator's process.

One ``control_dt`` (``nodes.rate_overrides``) sets the simulator's and the controller's
period; the supervisor plans with the controller's. The paper's first case must succeed as
it does headless at that rate (``test_ctrl_rates``), and its episode bag, written by the
recorder the simulator hosts (``record_in_process``), must tick at 125 Hz.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from bag_checks import assert_finalised
from graph_helpers import regrasp, start_graph
from test_bag_recorder import rosbags_messages

from swingup_studies.headless import at_rate, run_regrasp

pytestmark = pytest.mark.ros

D = math.radians
PERIOD = 0.008  # s: 125 Hz


def test_the_paper_case_at_125_hz_on_the_graph(client_node, tmp_path) -> None:
    graph = start_graph(tmp_path / "logs", record=True, bag_dir=tmp_path / "bags",
                        control_dt=PERIOD,  # recording in the simulator: the default
                        # compared with the headless regrasp planned with bar.yaml below
                        ctrl_params=("controller.identify:=false",))
    try:
        result = regrasp(client_node, 80.0, -110.0, 130.0)
    finally:
        graph.stop()
    assert result["success"], result["message"]
    sim_cfg, ctrl_cfg = at_rate(PERIOD)
    headless = run_regrasp(D(80), D(-110), D(130), sim_cfg=sim_cfg, ctrl_cfg=ctrl_cfg)
    assert result["catch_time_s"] == pytest.approx(headless["catch_time_s"], abs=PERIOD)
    assert abs(result["theta_final_deg"] + 110.0) <= 0.5
    assert result["recorded"], result
    bag = Path(result["bag"])
    assert_finalised(bag)
    ticks = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in rosbags_messages(bag)["/clock"]]
    assert {b - a for a, b in itertools.pairwise(ticks)} == {round(PERIOD * 1e9)}
