"""The headless worker (swingup_studies.headless) and scripts/sweep, scripts/robustness.

Pure library (no ROS): the scripts run the library in worker processes. Their quick modes
are run as a user would, and must write their CSV and PNG; an interrupted sweep keeps what
it has done.
"""

from __future__ import annotations

import csv
import math
import signal
import subprocess
from pathlib import Path

import pytest

from swingup_sim.imperfections import Imperfections
from swingup_studies import sweep
from swingup_studies.headless import FIELDS, KINDS, OUTCOMES, run_regrasp

ROOT = Path(__file__).resolve().parents[1]

D = math.radians
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_the_sweeps_worker_on_a_mini_grid():
    """A success, a rejection (nothing to regrasp) and a failure (a late gripper) as rows."""
    rows = [sweep.run_pair((80.0, -110.0, "none")), sweep.run_pair((40.0, 40.0, "none")),
            run_regrasp(D(80), D(-110), imperfections=Imperfections(force_delay_s=0.02))]
    assert [r["outcome"] for r in rows] == ["success", "rejected", "failed"]
    for row in rows:
        assert set(row) == set(FIELDS)
        assert row["outcome"] in OUTCOMES and row["kind"] in KINDS[row["outcome"]]
        assert row["reason"]
    ok, rejected, failed = rows
    assert (ok["theta_initial_deg"], ok["theta_goal_deg"]) == pytest.approx((80.0, -110.0))
    assert 0.1 < ok["catch_time_s"] < 1.0 and abs(ok["final_error_deg"]) < 0.5
    assert 0.0 < ok["peak_pivot_acceleration_m_s2"] <= 40.0
    assert math.isfinite(ok["pitch_deg"]) and math.isfinite(ok["pivot_x_m"])
    assert rejected["kind"] == "nothing to regrasp" and math.isnan(rejected["catch_time_s"])
    assert failed["kind"] == "linear slip"


def test_a_fixed_pitch_that_does_not_fit_is_rejected_with_the_reason():
    row = run_regrasp(D(80), D(-110), D(110))  # the goal upright: eq. (24) fails
    assert row["outcome"] == "rejected" and row["kind"] == "goal near upright (24)"
    assert "pitch 110.0 deg cannot regrasp" in row["reason"] and "(24)" in row["reason"]
    assert row["pitch_deg"] == pytest.approx(110.0)


def _run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / "scripts" / script), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, check=False)


def _rows(path: Path) -> list[dict]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


def test_a_quick_sweep_writes_its_csv_and_png(tmp_path):
    done = _run("sweep", "--quick", "--jobs", "2", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    rows = _rows(tmp_path / "sweep.csv")
    assert len(rows) == 16
    assert {r["outcome"] for r in rows} <= set(OUTCOMES)
    assert sum(r["outcome"] == "success" for r in rows) == 12  # every pair off the diagonal
    assert sum(r["kind"] == "nothing to regrasp" for r in rows) == 4  # the diagonal
    assert (tmp_path / "sweep.png").read_bytes()[:8] == PNG_MAGIC
    assert "16 pairs" in done.stderr and "sweep [" in done.stderr


def test_a_quick_robustness_run_writes_its_csvs_and_png(tmp_path):
    done = _run("robustness", "--quick", "--jobs", "2", "--out", str(tmp_path),
                "--studies", "latency,mass,torque_limit")
    assert done.returncode == 0, done.stderr
    runs = _rows(tmp_path / "robustness.csv")
    assert len(runs) == 4 + 4 + 8 + 4  # baseline, latency, mass (both ways), torque
    summary = _rows(tmp_path / "robustness_summary.csv")
    assert {(r["study"], r["estimator"]) for r in summary} == {
        (s, e) for s in ("latency", "mass", "torque_limit") for e in ("none", "ekf")}
    for row in summary:
        assert float(row["success_share"]) == int(row["success"]) / int(row["runs"])
    shares = {(r["study"], int(r["level_index"]), r["estimator"]): float(r["success_share"])
              for r in summary}
    assert shares == {  # seeded and deterministic: the figures themselves
        ("latency", 0, "none"): 1.0,
        ("latency", 0, "ekf"): 1.0,
        ("latency", 1, "none"): 0.0,
        ("latency", 1, "ekf"): 0.5,
        ("mass", 0, "none"): 1.0,
        ("mass", 0, "ekf"): 1.0,
        ("mass", 1, "none"): 0.0,
        ("mass", 1, "ekf"): 0.0,
        ("torque_limit", 0, "none"): 1.0,
        ("torque_limit", 0, "ekf"): 1.0,
        ("torque_limit", 1, "none"): 0.0,
        ("torque_limit", 1, "ekf"): 0.0,
    }
    limits = _rows(tmp_path / "robustness_thresholds.csv")
    assert len(limits) == 6 and all(r["summary"] for r in limits)
    assert (tmp_path / "robustness.png").read_bytes()[:8] == PNG_MAGIC
    assert "falls below 90%" in done.stderr


def test_ctrl_c_stops_the_sweep_and_keeps_what_is_done(tmp_path):
    """SIGINT once some pairs are done (seen on the progress line): exit 130, a partial CSV
    and a PNG of it."""
    proc = subprocess.Popen([str(ROOT / "scripts" / "sweep"), "--step", "30", "--jobs", "2",
                             "--out", str(tmp_path)], cwd=ROOT, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if line.startswith("sweep [") and " 0/" not in line:
            proc.send_signal(signal.SIGINT)
            break
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, "".join(seen) + rest
    rows = _rows(tmp_path / "sweep.csv")
    assert 0 < len(rows) < 144
    assert "interrupted" in rest
    assert (tmp_path / "sweep.png").read_bytes()[:8] == PNG_MAGIC
