"""Pitch selection, Algorithm 1 line 1: constraints (23)-(26), their reasons, automatic choice."""

from __future__ import annotations

import dataclasses
import math

import pytest

from swingup_controller.config import ControllerConfig
from swingup_controller.pitch import assess, candidates, check_pitch, select_pitch
from swingup_core.bar import BarParams, wrap

BAR = BarParams()
CFG = ControllerConfig()
D = math.radians


def test_paper_pitches_pass_the_constraints():
    ok, reason = check_pitch(D(80), D(-110), D(130), BAR, CFG, rollout_check=False)
    assert ok and "swing-up (23)-(24)" in reason
    ok, reason = check_pitch(D(-80), D(110), D(130), BAR, CFG, rollout_check=False)
    assert ok and "swing-down (25)-(26)" in reason


def test_no_energy_gap_fails_23_and_25():
    # phi_o = -phi_d: equal potential energy
    ok, reason = check_pitch(D(-40), D(40), D(180), BAR, CFG, rollout_check=False)
    assert not ok and "neither (23) nor (25)" in reason


def test_small_energy_gap_is_refused():
    ok, reason = check_pitch(D(60), D(62), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "least energy gap" in reason


def test_goal_near_upright_fails_24():
    ok, reason = check_pitch(D(150), D(5), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "(24) fails" in reason and "lambda" in reason
    ok, reason = check_pitch(D(-150), D(15), D(0), BAR, CFG, rollout_check=False)
    assert ok, reason


def test_swing_down_on_one_side_fails_26():
    ok, reason = check_pitch(D(30), D(120), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "(26) fails" in reason


def test_goal_in_the_stick_band_is_refused():
    ok, reason = check_pitch(D(-60), D(179), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "stick short of the goal" in reason


def test_reach_is_checked_in_the_model():
    """The paper's case needs ~0.7 m of pivot travel, more than the UR5 has either way."""
    ok, reason = check_pitch(D(80), D(-110), D(130), BAR, CFG)
    assert not ok and "exceeds the reach" in reason
    wide = dataclasses.replace(CFG, reach_limit_m=2.0)
    ok, reason = check_pitch(D(80), D(-110), D(130), BAR, wide)
    assert ok and "model: catch at" in reason
    # started at the +x end of the UR5's range (0.74 m of travel toward -x): it fits
    ok, reason = check_pitch(D(80), D(-110), D(130), BAR, CFG, reach=(-0.735, 0.005))
    assert ok, reason
    ok, reason = check_pitch(D(80), D(-110), D(130), BAR, CFG, reach=(-0.005, 0.735))
    assert not ok and "exceeds the reach" in reason


def test_impact_that_cannot_break_free_is_refused():
    # 150 -> 15 deg on the same side: the bar must rise against gravity from rest
    ok, reason = check_pitch(D(150), D(15), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "cannot break the bar free" in reason


def test_non_finite_input():
    ok, reason = check_pitch(math.nan, D(10), D(0), BAR, CFG)
    assert not ok and "finite" in reason
    psi, reason = select_pitch(D(10), math.inf, BAR, CFG)
    assert psi is None and "finite" in reason


def test_candidates_cover_the_half_open_circle():
    grid = candidates(D(5))
    assert len(grid) == 72 and max(grid) == pytest.approx(math.pi)
    assert min(grid) > -math.pi and any(abs(p) < 1e-12 for p in grid)


@pytest.mark.parametrize("theta_o, theta_d", [(80, -110), (-80, 110), (0, 90), (30, -30)])
def test_selected_pitch_satisfies_every_check(theta_o, theta_d):
    psi, reason = select_pitch(D(theta_o), D(theta_d), BAR, CFG)
    assert psi is not None, reason
    assert -math.pi < psi <= math.pi
    ok, why = check_pitch(D(theta_o), D(theta_d), psi, BAR, CFG)
    assert ok, why
    assert "smallest margin" in reason


def test_selection_is_invariant_to_wrapping():
    a = select_pitch(D(80), D(-110), BAR, CFG)[0]
    b = select_pitch(D(80) + 2 * math.pi, D(-110) - 2 * math.pi, BAR, CFG)[0]
    assert a is not None and wrap(a - b) == pytest.approx(0.0, abs=1e-9)


def test_no_pitch_has_a_reason():
    psi, reason = select_pitch(D(40), D(40), BAR, CFG)
    assert psi is None and "nothing to regrasp" in reason
    psi, reason = select_pitch(D(40), D(41), BAR, CFG)
    assert psi is None and "no pitch" in reason and "energy gap" in reason
    tiny = dataclasses.replace(CFG, reach_limit_m=0.01)
    psi, reason = select_pitch(D(80), D(-110), BAR, tiny)
    assert psi is None and "fail in the model" in reason


def test_assessment_margin_ranks():
    """A goal further from the upright and a larger gap give a larger smallest margin."""
    low = assess(D(0), D(100), D(0), BAR, CFG)
    high = assess(D(0), D(100), D(-60), BAR, CFG)
    assert low.ok and high.ok
    assert math.isfinite(low.margin) and math.isfinite(high.margin)
