"""scripts/bench's planning section (issue 12: planning a request stays under 1 s).

Pure library (no ROS): ``--only plan`` plans the paper's case 1 with automatic pitch and at
130 deg, and reports the median and max per request in its JSON and its table.
"""

from __future__ import annotations

import json

import pytest

from swingup_studies import bench


def test_bench_reports_the_planning_time_per_request(capsys, monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    code = bench.main(["--only", "plan", "--rounds", "2", "--json"])
    out = capsys.readouterr().out
    figures = json.loads(out.strip().splitlines()[-1])
    assert code == 1  # the other sections' goals were not measured (--only)
    assert figures["errors"] == {} and figures["plan_rounds"] == 2
    for key in ("auto_pitch", "pitch130"):
        median, worst = figures[f"plan_{key}_median_ms"], figures[f"plan_{key}_max_ms"]
        assert 0.0 < median <= worst
        assert figures[f"plan_{key}_refused"] is None
        goal = figures["goals"][f"plan_{key}_max_ms"]
        assert goal["goal"] == "< 1000" and goal["value"] == worst
        assert goal["pass"] is (worst < 1000.0)
    assert figures["plan_pitch130_pitch_deg"] == pytest.approx(130.0)
    assert -180.0 < figures["plan_auto_pitch_pitch_deg"] <= 180.0
    # The table a person reads, and the progress lines of the interleaved rounds.
    assert "plan a request, automatic pitch, median ms" in out
    assert "plan a request, pitch 130 deg, median ms" in out
    assert "bench: plan round 2/2: auto_pitch" in out and "pitch130" in out
    # Lines of the table (labels, values) for the four figures.
    table = [line for line in out.splitlines() if "median ms" in line or "max ms" in line]
    assert len(table) == 4


def test_the_planning_rounds_alternate_their_order(monkeypatch):
    """Interleaved as bench's other sections: automatic then fixed, fixed then automatic."""
    from swingup_studies import headless

    seen = []
    real = headless._plan_cached.__wrapped__

    def spy(theta_o, theta_d, pitch, *rest):
        seen.append("auto" if pitch is None else "fixed")
        return real(theta_o, theta_d, pitch, *rest)

    monkeypatch.setattr(headless._plan_cached, "__wrapped__", spy)
    monkeypatch.setattr(bench, "progress", lambda _text: None)
    figures = bench.bench_plan(3)
    assert seen == ["auto", "fixed"] * 2 + ["fixed", "auto"] + ["auto", "fixed"]
    assert set(figures) >= {"plan_auto_pitch_median_ms", "plan_pitch130_max_ms"}
