"""The bar identified on the robot over the ROS graph (issue 13), and ``--true-bar``.

The simulator runs a bar 20 % off the controller's bar.yaml (m x1.2, I x1.5, l x0.9,
nu x2: the "unknown bar", given as ``scripts/demo --true-bar`` gives it, a parameter file
after the simulator's bar.yaml). The controller (``controller.identify:=true``)
probes it in the regrasp's own episode from ObjectState and /joint_states, plans with what
it found from where the probe left the bar, and the paper's first case succeeds; the
supervisor's response carries the identified bar within issue 13's bounds of the true one,
each with a finite sigma.
"""

from __future__ import annotations

import math

import pytest
from graph_helpers import regrasp, start_graph

pytestmark = pytest.mark.ros

#: The true bar: bar.yaml's (m 0.171 kg, I 7.7e-5 kg m^2, l 0.08 m, nu 0.0015 m, gamma
#: 0.0018 m) x1.2, x1.5, x0.9, x2 (gamma with nu).
TRUE = {"mass": 0.2052, "inertia": 1.155e-4, "com_offset": 0.072, "nu": 0.003}
TRUE_BAR = """/**:
  ros__parameters:
    bar:
      mass: 0.2052
      inertia_com: 1.155e-4
      com_offset: 0.072
      nu: 0.003
      gamma: 0.0036
"""
BOUNDS = {"mass": 0.05, "inertia": 0.05, "com_offset": 0.05, "nu": 0.20}


def test_a_bar_20_percent_off_is_identified_and_regrasped_over_the_graph(
        client_node, tmp_path) -> None:
    bar = tmp_path / "true_bar.yaml"
    bar.write_text(TRUE_BAR)
    graph = start_graph(tmp_path / "logs", true_bar=bar,
                        ctrl_params=("controller.identify:=true",))
    try:
        result = regrasp(client_node, 80.0, -110.0, 130.0)
    finally:
        graph.stop()
    assert result["success"], result["message"]
    assert abs(result["theta_final_deg"] + 110.0) <= 0.5
    assert result["linear_slip_count"] == 0
    found = result["identified"]
    assert found is not None, result
    for name, bound in BOUNDS.items():
        value, sigma = found[name], found[f"{name}_sigma"]
        assert abs(value / TRUE[name] - 1.0) < bound, (name, value, TRUE[name])
        assert sigma is not None and 0.0 < sigma < bound * TRUE[name], (name, sigma)
    # The probe moved the bar (the jaws' losses): the regrasp started short of 80 deg.
    assert found["theta_after_probe_deg"] < 80.0
    assert 0.0 < found["probe_travel_m"] <= 0.07 and 0.5 < found["probe_time_s"] < 4.0
    assert math.isfinite(result["catch_time_s"])
