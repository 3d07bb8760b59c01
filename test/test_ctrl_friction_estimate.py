"""The jaws' nu measured from the swing's energy balance (swingup_controller.friction_estimate)
and the controller that plans with it (RegraspController, ``friction_learning``).

The data come from the simulator library (Pinocchio, the Karnopp friction of eqs. 4-8), not
from the estimate's own model, so a wrong balance (a sign, the pivot work, the force of the
wrong period) shows as a wrong ratio.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from swingup_controller.config import ControllerConfig
from swingup_controller.friction_estimate import FrictionEstimate
from swingup_core.bar import BarParams
from swingup_sim.imperfections import Imperfections
from swingup_sim.simulator import SimConfig, Simulator
from swingup_studies.headless import calibrated, run_regrasp

TRUE = BarParams()
PERIOD = ControllerConfig().control_period_s
D = math.radians


def _swing(model: BarParams, true: BarParams = TRUE, force: float = 1.5,
           seconds: float = 0.8) -> list[float]:
    """A bar kicked by the pivot, then swinging under a constant force while the pivot
    moves to and fro; the ratios the estimate reports at its turning points."""
    sim = Simulator(true, SimConfig(limits="none"))
    s = sim.reset(D(30.0), 0.0)
    est = FrictionEstimate(model, 0.002)
    est.observe(s.phi, s.phi_dot, s.pivot_velocity, 0.0, PERIOD)
    ratios, f_prev = [], 0.0
    for k in range(round(seconds / PERIOD)):
        t = k * PERIOD
        a = 6.0 if t < 0.03 else 1.5 * math.sin(2.0 * math.pi * 3.0 * t)
        f = 0.0 if t < 0.03 else force
        s = sim.step(a, f)
        if est.observe(s.phi, s.phi_dot, s.pivot_velocity, f, PERIOD):
            ratios.append(est.ratio)
        f_prev = f
    assert f_prev == force
    return ratios


def test_the_balance_measures_the_plants_nu():
    ratios = _swing(TRUE)
    assert ratios  # the bar turned back
    assert ratios[-1] == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("true_over_model", [0.5, 2.0, 3.0])
def test_a_wrong_nu_in_the_model_is_measured_as_the_ratio(true_over_model):
    model = dataclasses.replace(TRUE, nu=TRUE.nu / true_over_model,
                                gamma=max(TRUE.gamma, TRUE.nu / true_over_model))
    assert _swing(model)[-1] == pytest.approx(true_over_model, rel=0.01)


def test_the_inertia_drops_out_at_the_turning_points():
    model = dataclasses.replace(TRUE, inertia_com=3.0 * TRUE.inertia_com)
    assert _swing(model)[-1] == pytest.approx(1.0, abs=0.01)


def test_a_wrong_m_l_is_absorbed_as_the_nu_the_model_needs():
    # m x1.3 in the model: the energies and the pivot work scale by 1.3, so does nu; the
    # compensation 2 nu f / (m l cos phi) is then the plant's own.
    model = dataclasses.replace(TRUE, mass=1.3 * TRUE.mass)
    assert _swing(model)[-1] == pytest.approx(1.3, rel=0.01)


def test_no_ratio_before_the_predicted_friction_work_is_enough():
    est = FrictionEstimate(TRUE, 1.0)  # 1 J: far more than the swing's friction takes
    sim = Simulator(TRUE, SimConfig(limits="none"))
    s = sim.reset(D(30.0), 0.0)
    for _ in range(500):
        s = sim.step(0.0, 1.0)
        assert not est.observe(s.phi, s.phi_dot, s.pivot_velocity, 1.0, PERIOD)
    assert est.ratio is None


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_min_work_is_validated(bad):
    with pytest.raises(ValueError, match="min_work"):
        FrictionEstimate(TRUE, bad)


# -- the controller --------------------------------------------------------------------------


def _run(pair: tuple[float, float], nu_error: float, learn: bool,
         ideal_gripper: bool = False) -> dict:
    imp = Imperfections(seed=4, nu_error=nu_error)
    cfg = dataclasses.replace(calibrated(ControllerConfig(), imp), friction_learning=learn)
    sim_cfg = None
    if ideal_gripper:  # the paper's instant force, planned for as such
        cfg = dataclasses.replace(cfg, gripper_tau_s=0.0, gripper_delay_s=0.0)
        sim_cfg = SimConfig(gripper="ideal")
    return run_regrasp(D(pair[0]), D(pair[1]), None, ctrl_cfg=cfg, sim_cfg=sim_cfg,
                       imperfections=imp, estimator=True)


def test_a_bar_file_with_half_the_friction_still_reaches_the_goal():
    # The controller believes nu is half the plant's: without the measurement the law pumps
    # to a fixed point short of E_d and the bar turns back before the goal until the timeout.
    without = _run((30.0, -30.0), -0.5, learn=False)
    assert without["reason_code"] == "NO_CATCH"
    learned = _run((30.0, -30.0), -0.5, learn=True)
    assert learned["outcome"] == "success", learned["reason"]
    assert learned["nu_ratio_measured"] == pytest.approx(2.0, rel=0.05)


def test_a_bar_file_with_twice_the_friction_stops_at_the_goal():
    # The controller believes nu is twice the plant's: its bleed is half what the excess
    # needs, and on the paper's gripper the bar stops 1.85 deg past the goal. (On the
    # default gripper this pair is caught on its first pass, before any turning point, and
    # so is every other pair of the 30 deg grid but one, which turns over the top.)
    without = _run((-120.0, 20.0), 1.0, learn=False, ideal_gripper=True)
    assert without["reason_code"] == "INACCURATE"
    learned = _run((-120.0, 20.0), 1.0, learn=True, ideal_gripper=True)
    assert learned["outcome"] == "success", learned["reason"]
    assert abs(learned["final_error_deg"]) <= 0.5
    assert learned["nu_ratio_measured"] == pytest.approx(0.5, rel=0.05)


def test_within_the_band_the_regrasp_is_the_bar_files_exactly():
    on = run_regrasp(D(80.0), D(-110.0), D(130.0))
    off = run_regrasp(D(80.0), D(-110.0), D(130.0),
                      ctrl_cfg=dataclasses.replace(ControllerConfig(), friction_learning=False))
    assert on["outcome"] == "success"
    assert on["nu_ratio_measured"] == pytest.approx(1.0, abs=0.01)
    for key in ("catch_time_s", "final_error_deg", "peak_pivot_acceleration_m_s2",
                "sim_time_s"):
        assert on[key] == off[key], key
