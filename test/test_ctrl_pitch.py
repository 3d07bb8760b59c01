"""Pitch selection, Algorithm 1 line 1: constraints (23)-(26), their reasons, automatic choice."""

from __future__ import annotations

import dataclasses
import math

import pytest

from swingup_controller.config import ControllerConfig
from swingup_controller.outcome import Reason
from swingup_controller.pitch import _ranked, assess, candidates, check_pitch, select_pitch
from swingup_core.bar import BarParams, wrap

BAR = BarParams()
CFG = ControllerConfig()
D = math.radians


def test_paper_pitches_pass_the_constraints():
    ok, reason, code = check_pitch(D(80), D(-110), D(130), BAR, CFG, rollout_check=False)
    assert ok and "swing-up (23)-(24)" in reason and code == Reason.NONE
    ok, reason, code = check_pitch(D(-80), D(110), D(130), BAR, CFG, rollout_check=False)
    assert ok and "swing-down (25)-(26)" in reason


def test_no_energy_gap_fails_23_and_25():
    # phi_o = -phi_d: equal potential energy
    ok, reason, code = check_pitch(D(-40), D(40), D(180), BAR, CFG, rollout_check=False)
    assert not ok and "neither (23) nor (25)" in reason and code == Reason.ENERGY_GAP


def test_small_energy_gap_is_refused():
    ok, reason, code = check_pitch(D(60), D(62), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "least energy gap" in reason and code == Reason.ENERGY_GAP


def test_goal_near_upright_fails_24():
    ok, reason, code = check_pitch(D(150), D(5), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "(24) fails" in reason and "lambda" in reason
    assert code == Reason.GOAL_NEAR_UPRIGHT
    ok, reason, code = check_pitch(D(-150), D(15), D(0), BAR, CFG, rollout_check=False)
    assert ok, reason


def test_swing_down_on_one_side_fails_26():
    ok, reason, code = check_pitch(D(30), D(120), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "(26) fails" in reason and code == Reason.SAME_SIDE


def test_goal_in_the_stick_band_is_refused():
    ok, reason, code = check_pitch(D(-60), D(179), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "stick short of the goal" in reason and code == Reason.WOULD_STICK


@pytest.mark.parametrize("gripper", [{}, {"gripper_tau_s": 0.0, "gripper_delay_s": 0.0}],
                         ids=["default gripper", "paper's gripper"])
def test_reach_is_checked_in_the_model(gripper):
    """The paper's case needs ~0.7 m of pivot travel, more than the UR5 has either way;
    through the default gripper too (0.714 m; 0.777 m while the kick was timed from the
    lagging jaws' breakaway, which no start fitted: ``RegraspController._impact_step``)."""
    cfg = dataclasses.replace(CFG, **gripper)
    ok, reason, code = check_pitch(D(80), D(-110), D(130), BAR, cfg)
    assert not ok and "exceeds the reach" in reason and code == Reason.TRAVEL
    wide = dataclasses.replace(cfg, reach_limit_m=2.0)
    ok, reason, code = check_pitch(D(80), D(-110), D(130), BAR, wide)
    assert ok and "model: catch at" in reason
    # started at the +x end of the UR5's range (0.74 m of travel toward -x): it fits
    ok, reason, code = check_pitch(D(80), D(-110), D(130), BAR, cfg, reach=(-0.735, 0.005))
    assert ok, reason
    ok, reason, code = check_pitch(D(80), D(-110), D(130), BAR, cfg, reach=(-0.005, 0.735))
    assert not ok and "exceeds the reach" in reason


def test_impact_that_cannot_break_free_is_refused():
    # 150 -> 15 deg on the same side: the bar must rise against gravity from rest
    ok, reason, code = check_pitch(D(150), D(15), D(0), BAR, CFG, rollout_check=False)
    assert not ok and "cannot break the bar free" in reason and code == Reason.NO_BREAKAWAY


def test_non_finite_input():
    ok, reason, code = check_pitch(math.nan, D(10), D(0), BAR, CFG)
    assert not ok and "finite" in reason and code == Reason.BAD_REQUEST
    psi, reason, code = select_pitch(D(10), math.inf, BAR, CFG)
    assert psi is None and "finite" in reason and code == Reason.BAD_REQUEST


def test_candidates_cover_the_half_open_circle():
    grid = candidates(D(5))
    assert len(grid) == 72 and max(grid) == pytest.approx(math.pi)
    assert min(grid) > -math.pi and any(abs(p) < 1e-12 for p in grid)


@pytest.mark.parametrize("theta_o, theta_d", [(80, -110), (-80, 110), (0, 90), (30, -30)])
def test_selected_pitch_satisfies_every_check(theta_o, theta_d):
    psi, reason, code = select_pitch(D(theta_o), D(theta_d), BAR, CFG)
    assert psi is not None, reason
    assert -math.pi < psi <= math.pi
    ok, why, _ = check_pitch(D(theta_o), D(theta_d), psi, BAR, CFG)
    assert ok, why
    assert "smallest margin" in reason and code == Reason.NONE


def test_selection_is_invariant_to_wrapping():
    a = select_pitch(D(80), D(-110), BAR, CFG)[0]
    b = select_pitch(D(80) + 2 * math.pi, D(-110) - 2 * math.pi, BAR, CFG)[0]
    assert a is not None and wrap(a - b) == pytest.approx(0.0, abs=1e-9)


def test_no_pitch_has_a_reason():
    psi, reason, code = select_pitch(D(40), D(40), BAR, CFG)
    assert psi is None and "nothing to regrasp" in reason and code == Reason.NOTHING_TO_REGRASP
    psi, reason, code = select_pitch(D(40), D(41), BAR, CFG)
    assert psi is None and "no pitch" in reason and "energy gap" in reason
    assert code == Reason.NO_PITCH
    tiny = dataclasses.replace(CFG, reach_limit_m=0.01)
    psi, reason, code = select_pitch(D(80), D(-110), BAR, tiny)
    assert psi is None and "fail in the model" in reason and code == Reason.TRAVEL


def test_a_rollout_that_does_not_finish_is_refused_with_its_code():
    """A swing-up whose model run times out: ROLLOUT_FAILS (the words also say "(24)",
    from the passed checks, which a search of the sentence took for the refusal)."""
    short = dataclasses.replace(CFG, timeout_s=0.05, reach_limit_m=2.0)
    ok, reason, code = check_pitch(D(80), D(-110), D(130), BAR, short)
    assert not ok and "does not finish" in reason and "(24)" in reason
    assert code == Reason.ROLLOUT_FAILS


def test_assessment_margin_ranks():
    """A goal further from the upright and a larger gap give a larger smallest margin, and
    the candidates are tried best margin first (the maximin criterion of the module doc)."""
    far = assess(D(0), D(100), D(0), BAR, CFG)  # goal 100 deg from the upright
    near = assess(D(0), D(100), D(-60), BAR, CFG)  # goal 40 deg from it, a smaller gap
    assert far.ok and near.ok
    assert math.isfinite(far.margin) and math.isfinite(near.margin)
    assert far.margin > near.margin
    ranked = _ranked(D(0), D(100), BAR, CFG)
    margins = [verdict.margin for verdict, _ in ranked]
    assert len(margins) > 10 and margins == sorted(margins, reverse=True)
    assert margins[0] == max(assess(D(0), D(100), psi, BAR, CFG).margin
                             for psi in candidates(CFG.pitch_step_rad))


def test_the_rollout_swings_as_the_simulator_does_without_friction():
    """The paper's law (18) on a frictionless bar (eq. 15) catches near the paper's 0.33 s
    with about 0.62 m of pivot travel; the same law on the frictional model never settles
    and swings metres, so a planner that always rolled out with friction refused the
    paper's case under the simulator's friction_off profile (reach: the arm's 0.745 m)."""
    paper = dataclasses.replace(CFG, law="paper")
    reach = (-0.745, 0.745)
    ok, why, code = check_pitch(D(80), D(-110), D(130), BAR, paper, reach=reach,
                                friction=False)
    assert ok and code == Reason.NONE, why
    ok, why, code = check_pitch(D(80), D(-110), D(130), BAR, paper, reach=reach,
                                friction=True)
    assert not ok and code == Reason.TRAVEL, why
