"""The robustness script's issue 13 studies, without running a regrasp: what each level
imposes on the simulator, the controller and the true bar, and how they are summarised."""

from __future__ import annotations

import math

import pytest

from swingup_core.bar import BarParams
from swingup_studies import robustness as rb


def test_the_gripper_studies_tell_the_controller_or_not() -> None:
    told = rb.STUDIES["gripper_tau"].settings(20.0, 1)
    assert told.sim == told.ctrl == {"gripper_tau_s": pytest.approx(0.02)}
    assert not told.imp and told.true_bar is None
    delay = rb.STUDIES["gripper_delay"].settings(5.0, 1)
    assert delay.sim == delay.ctrl == {"gripper_delay_s": pytest.approx(0.005)}
    untold = rb.STUDIES["force_delay"].settings(8.0, 1)
    assert untold.sim == {"gripper_delay_s": pytest.approx(0.008)} and untold.ctrl == {}
    assert rb.STUDIES["force_lag"].settings(20.0, 1).ctrl == {}
    for key in ("gripper_tau", "gripper_delay"):  # the issue's 20 ms / 5 ms at least
        assert max(rb.STUDIES[key].levels) >= {"gripper_tau": 20.0, "gripper_delay": 5.0}[key]


def test_the_true_bars_are_issue_13s_and_valid() -> None:
    names = [name for name, _ in rb.TRUE_BARS]
    assert names == ["nominal", "m x1.2", "I x1.5", "l x0.9", "l x1.1", "nu x0.5", "nu x2",
                     "combined"]
    nominal = BarParams()
    combined = nominal.scaled(**rb.TRUE_BARS[-1][1])
    assert combined.mass / nominal.mass == pytest.approx(1.1)
    assert combined.inertia_com / nominal.inertia_com == pytest.approx(1.3)
    assert combined.com_offset / nominal.com_offset == pytest.approx(1.05)
    assert combined.nu / nominal.nu == pytest.approx(1.5)
    for _, fractions in rb.TRUE_BARS:  # gamma stays bar.yaml's 1.2 nu: every bar is valid
        bar = nominal.scaled(**fractions)
        assert bar.gamma / bar.nu == pytest.approx(nominal.gamma / nominal.nu)


def test_the_slow_gripper_bar_study_imposes_the_bar_and_the_gripper() -> None:
    study = rb.STUDIES["true_bar_g20"]
    imposed = study.settings(1.0, 1)
    assert imposed.true_bar == {"mass": 0.2}
    assert imposed.sim == imposed.ctrl == {"gripper_tau_s": 0.02, "gripper_delay_s": 0.005}
    assert rb.STUDIES["true_bar"].settings(0.0, 1).sim == {}
    assert study.variants == ("bar.yaml", "identified") and study.tick(6.0) == "nu x2"


def test_a_true_bar_study_runs_its_own_nominal_level_both_ways() -> None:
    study = rb.STUDIES["true_bar"]
    tasks = rb.tasks_for([study], lambda s: s.levels, 2)
    mine = [t for t in tasks if t[0] == "true_bar"]
    assert len(mine) == len(rb.TRUE_BARS) * 2 * 2  # every bar, 2 pairs, from bar.yaml / identified
    assert {(t[1], t[4]) for t in mine if t[1] == 0.0} == {(0.0, False), (0.0, True)}
    rows = [{"study": "true_bar", "level": t[1], "estimator": study.variants[int(t[4])],
             "outcome": "success" if t[4] or t[1] == 0.0 else "failed",
             "peak_joint_speed_ratio": math.nan} for t in mine]
    summary = rb.summarise(rows, [study], lambda s: s.levels)
    shares = {(s["level_index"], s["estimator"]): s["success_share"] for s in summary}
    assert shares[(0, "bar.yaml")] == 1.0 and shares[(1, "bar.yaml")] == 0.0
    assert all(shares[(i, "identified")] == 1.0 for i in range(len(rb.TRUE_BARS)))
    limits = {t["estimator"]: t for t in rb.thresholds(summary, [study])}
    assert limits["bar.yaml"]["summary"].startswith("below 90 % at m x1.2 (0/2)")
    assert limits["identified"]["summary"].startswith(">= 90 % at every level")
