"""The headless worker (swingup_studies.headless) and scripts/sweep, scripts/robustness.

Pure library (no ROS): the scripts run the library in worker processes. Their quick modes
are run as a user would, and must write their CSV and PNG; an interrupted sweep keeps what
it has done.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import multiprocessing
import os
import signal
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from swingup_controller.config import ControllerConfig
from swingup_controller.outcome import Reason
from swingup_core.arm import ARM_JOINTS
from swingup_core.bar import BarParams
from swingup_sim.config import SimConfig
from swingup_sim.simulator import Simulator
from swingup_studies import headless, sweep
from swingup_studies.headless import FIELDS, KINDS, LABELS, OUTCOMES, run_regrasp

ROOT = Path(__file__).resolve().parents[1]

D = math.radians
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_the_sweeps_worker_on_a_mini_grid():
    """A success, a rejection (nothing to regrasp) and a failure (a late gripper) as rows.

    The failure: the default (lagging) gripper under a controller that plans for the
    paper's instant one (issue 13; the grip planned ahead now rides out the 20 ms force
    delay this test used to add, and ends short of the goal instead of slipping)."""
    paper_gripper = dataclasses.replace(ControllerConfig(), gripper_tau_s=0.0,
                                        gripper_delay_s=0.0)
    rows = [sweep.run_pair((80.0, -110.0, "none")), sweep.run_pair((40.0, 40.0, "none")),
            run_regrasp(D(80), D(-110), ctrl_cfg=paper_gripper)]
    assert [r["outcome"] for r in rows] == ["success", "rejected", "failed"]
    for row in rows:
        assert set(row) == set(FIELDS)
        assert row["outcome"] in OUTCOMES and row["kind"] in KINDS[row["outcome"]]
        assert row["reason"]
        assert row["kind"] == LABELS[Reason[row["reason_code"]]]  # the kind is the code's
    assert [r["reason_code"] for r in rows] == ["NONE", "NOTHING_TO_REGRASP", "LINEAR_SLIP"]
    ok, rejected, failed = rows
    assert (ok["theta_initial_deg"], ok["theta_goal_deg"]) == pytest.approx((80.0, -110.0))
    assert 0.1 < ok["catch_time_s"] < 1.0 and abs(ok["final_error_deg"]) < 0.5
    assert 0.0 < ok["peak_pivot_acceleration_m_s2"] <= 40.0
    assert math.isfinite(ok["pitch_deg"]) and math.isfinite(ok["pivot_x_m"])
    assert rejected["kind"] == "nothing to regrasp" and math.isnan(rejected["catch_time_s"])
    assert failed["kind"] == "linear slip"
    # The limit figures: every run the simulator ran has them, a refusal none.
    for row in (ok, failed):
        assert row["peak_joint_speed_ratio"] > 0 and row["peak_joint_effort_ratio"] > 0
        assert row["limiting_joint"] in ARM_JOINTS
    assert math.isnan(rejected["peak_joint_speed_ratio"]) and rejected["limiting_joint"] == ""


def test_a_rows_limit_figures_are_the_simulators_stats():
    row = run_regrasp(D(-80), D(110), D(130))
    stats = headless._simulator(BarParams(), SimConfig()).stats  # the run just done
    assert row["peak_joint_speed_ratio"] == stats.peak_speed_ratio
    assert row["peak_joint_speed_ratio"] == max(stats.peak_velocity / stats.velocity_limit)
    assert row["peak_joint_effort_ratio"] == max(stats.peak_torque / stats.effort_limit)
    assert row["limiting_joint"] == stats.limiting_joint
    assert list(FIELDS).index("peak_joint_speed_ratio") + 1 == list(FIELDS).index(
        "peak_joint_effort_ratio")  # the limit columns side by side
    assert "peak_torque_ratio" not in FIELDS  # it is peak_joint_effort_ratio


def test_a_protective_stop_ends_the_run_with_its_code_and_the_limit_figures(monkeypatch):
    """A simulator fault (Simulator.fault: the protective stop of a joint past its velocity
    limit) ends the run as the supervisor ends a regrasp on HELD: failed, PROTECTIVE_STOP,
    the fault's sentence, and the figures of the run up to the stop."""
    text = "protective stop: elbow_joint at 3.20 rad/s, limit 3.15 rad/s"

    class Stopping(Simulator):
        @property
        def fault(self):
            if self.state.step < 50:
                return None
            return SimpleNamespace(kind="protective_stop", joint="elbow_joint", value=3.2,
                                   limit=3.15, text=text)

    monkeypatch.setattr(headless, "_simulator", lambda bar, cfg: Stopping(bar, cfg))
    row = run_regrasp(D(80), D(-110), D(130))
    assert (row["outcome"], row["reason_code"], row["kind"]) == (
        "failed", "PROTECTIVE_STOP", "protective stop")
    assert row["reason"] == text
    assert row["sim_time_s"] == pytest.approx(0.050)  # stopped at the fault
    assert row["peak_joint_speed_ratio"] > 0 and row["limiting_joint"] in ARM_JOINTS


def test_a_fixed_pitch_that_does_not_fit_is_rejected_with_the_reason():
    row = run_regrasp(D(80), D(-110), D(110))  # the goal upright: eq. (24) fails
    assert row["outcome"] == "rejected" and row["kind"] == "goal near upright (24)"
    assert row["reason_code"] == "GOAL_NEAR_UPRIGHT"
    assert "pitch 110.0 deg" in row["reason"] and "(24)" in row["reason"]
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
    # The outcome map in the PNG: its cells' colours cover areas in the ratio of the rows.
    image = _pixels(tmp_path / "sweep.png")
    green, grey = (_area(image, sweep.COLOURS[k]) for k in ("done", "nothing to regrasp"))
    successes = sum(r["kind"] == "done" for r in rows)
    assert grey > 0 and green / grey == pytest.approx(successes / 4, rel=0.1)
    assert "16 pairs" in done.stderr and "sweep [" in done.stderr
    # The limit figures: numbers for every run, none for a refusal, and the row's own.
    assert list(rows[0]) == list(FIELDS)
    for row in rows:
        ran = row["outcome"] != "rejected"
        for key in ("peak_joint_speed_ratio", "peak_joint_effort_ratio"):
            assert (float(row[key]) > 0) if ran else row[key] == ""
        assert (row["limiting_joint"] in ARM_JOINTS) if ran else row["limiting_joint"] == ""
    case = next(r for r in rows if r["outcome"] == "success")
    again = sweep.run_pair((float(case["theta_initial_deg"]), float(case["theta_goal_deg"]),
                            "none"))
    assert float(case["peak_joint_speed_ratio"]) == pytest.approx(
        again["peak_joint_speed_ratio"], rel=1e-5)  # 6 significant digits
    assert case["limiting_joint"] == again["limiting_joint"]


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
        ("latency", 1, "ekf"): 1.0,  # the limit-aware law (issue 12) holds it
        ("mass", 0, "none"): 1.0,
        ("mass", 0, "ekf"): 1.0,
        ("mass", 1, "none"): 0.0,
        ("mass", 1, "ekf"): 0.0,
        ("torque_limit", 0, "none"): 1.0,
        ("torque_limit", 0, "ekf"): 1.0,
        # through the default gripper (issue 13) one of the two runs of this level holds
        ("torque_limit", 1, "none"): 0.5,
        ("torque_limit", 1, "ekf"): 0.5,
    }
    limits = _rows(tmp_path / "robustness_thresholds.csv")
    assert len(limits) == 6 and all(r["summary"] for r in limits)
    _check_limit_figures(runs, summary, limits)
    assert (tmp_path / "robustness.png").read_bytes()[:8] == PNG_MAGIC
    assert "falls below 90%" in done.stderr


def _check_limit_figures(runs: list[dict], summary: list[dict], limits: list[dict]) -> None:
    """The robustness CSVs' limit figures: each summary row's mean and max of its runs' peak
    joint speed and effort ratios (from robustness.csv), the most frequent limiting joint,
    and per threshold row the largest ratio of the levels that hold."""
    from swingup_studies.robustness import RATIO_FIELDS, SUMMARY_FIELDS, THRESHOLD_FIELDS

    assert list(summary[0]) == list(SUMMARY_FIELDS) and set(RATIO_FIELDS) <= set(summary[0])
    assert list(limits[0]) == list(THRESHOLD_FIELDS)
    assert {"peak_joint_speed_ratio", "peak_joint_effort_ratio", "limiting_joint"} <= set(runs[0])
    for row in summary:
        level = float(row["level"])
        mine = [r for r in runs if r["estimator"] == row["estimator"] and (
            (r["study"], float(r["level"])) == (row["study"], level) if row["level_index"] != "0"
            else r["study"] == "baseline") and r["peak_joint_speed_ratio"]]
        assert mine, row
        for name in ("speed", "effort"):
            values = [float(r[f"peak_joint_{name}_ratio"]) for r in mine]
            assert float(row[f"max_peak_joint_{name}_ratio"]) == pytest.approx(max(values),
                                                                                rel=1e-5)
            assert float(row[f"mean_peak_joint_{name}_ratio"]) == pytest.approx(
                sum(values) / len(values), rel=1e-5)
        joints = [r["limiting_joint"] for r in mine]
        assert joints.count(row["limiting_joint"]) == max(map(joints.count, set(joints)))
    for t in limits:
        held = [s for s in summary if (s["study"], s["estimator"]) == (t["study"], t["estimator"])
                and (not t["first_below"] or float(s["level_index"]) < next(
                    float(x["level_index"]) for x in summary
                    if (x["study"], x["estimator"]) == (t["study"], t["estimator"])
                    and x["level"] == t["first_below"]))]
        if held:
            assert float(t["max_peak_joint_speed_ratio"]) == pytest.approx(
                max(float(s["max_peak_joint_speed_ratio"]) for s in held), rel=1e-5)
        else:
            assert t["max_peak_joint_speed_ratio"] == ""


def _interrupt(script: str, *args: str) -> str:
    """Run ``script``, SIGINT it once some runs are done (seen on its progress line), wait
    for it to exit 130; its stderr after the signal."""
    proc = subprocess.Popen([str(ROOT / "scripts" / script), *args], cwd=ROOT,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if line.startswith(f"{script} [") and " 0/" not in line:
            proc.send_signal(signal.SIGINT)
            break
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, "".join(seen) + rest
    return rest


def test_ctrl_c_stops_the_robustness_study_and_keeps_what_is_done(tmp_path):
    rest = _interrupt("robustness", "--studies", "latency", "--jobs", "2", "--out",
                      str(tmp_path))
    assert "interrupted" in rest
    assert 0 < len(_rows(tmp_path / "robustness.csv")) < 16 + 9 * 2 * 8
    assert _rows(tmp_path / "robustness_summary.csv")
    assert (tmp_path / "robustness.png").read_bytes()[:8] == PNG_MAGIC


def test_ctrl_c_stops_the_sweep_and_keeps_what_is_done(tmp_path):
    """SIGINT once some pairs are done (seen on the progress line): exit 130, a partial CSV
    and a PNG of it."""
    rest = _interrupt("sweep", "--step", "30", "--jobs", "2", "--out", str(tmp_path))
    rows = _rows(tmp_path / "sweep.csv")
    assert 0 < len(rows) < 144
    assert "interrupted" in rest
    assert (tmp_path / "sweep.png").read_bytes()[:8] == PNG_MAGIC
    if any(r["kind"] == "done" for r in rows):  # the successes so far are on the map
        assert _area(_pixels(tmp_path / "sweep.png"), sweep.COLOURS["done"]) > 0


def _pixels(path: Path) -> np.ndarray:
    """The PNG decoded (matplotlib.image) as 8-bit RGB."""
    import matplotlib.image

    return np.round(matplotlib.image.imread(path)[..., :3] * 255).astype(int)


def _area(image: np.ndarray, colour: str) -> int:
    """Pixels of exactly ``colour`` ('#rrggbb')."""
    rgb = [int(colour[k:k + 2], 16) for k in (1, 3, 5)]
    return int(np.all(image == rgb, axis=-1).sum())


def test_the_sweeps_figure_shows_each_pair_by_its_reason_code():
    """The figure's data, not its file size: the outcome panel's cell of each pair holds
    its code's kind (the rest "not run"), the legend counts them, the catch-time and
    acceleration panels hold the successes' values only, and the speed panel every run's
    peak joint speed ratio (a failure's too; a refusal's cell is hatched), on a scale whose
    break is the velocity limit, marked on its colour bar."""
    angles = [-90.0, 0.0, 90.0, 180.0]
    nan = math.nan
    rows = [
        {"theta_initial_deg": 90.0, "theta_goal_deg": -90.0, "outcome": "success",
         "reason_code": "NONE", "catch_time_s": 0.25, "peak_pivot_acceleration_m_s2": 31.0,
         "peak_joint_speed_ratio": 0.8},
        {"theta_initial_deg": 0.0, "theta_goal_deg": 0.0, "outcome": "rejected",
         "reason_code": "NOTHING_TO_REGRASP", "catch_time_s": nan,
         "peak_pivot_acceleration_m_s2": nan, "peak_joint_speed_ratio": nan},
        {"theta_initial_deg": -90.0, "theta_goal_deg": 180.0, "outcome": "failed",
         "reason_code": "PROTECTIVE_STOP", "catch_time_s": 0.3,
         "peak_pivot_acceleration_m_s2": 20.0, "peak_joint_speed_ratio": 2.34},
    ]
    fig = sweep.figure(rows, angles, "test")
    panels = {ax.get_title().split(" (")[0]: ax for ax in fig.axes if ax.get_title()}
    assert list(panels) == ["outcome", "peak joint speed ratio", "catch time",
                            "peak commanded |a|"]
    outcome, speed = panels["outcome"], panels["peak joint speed ratio"]
    order = [k for o in ("success", "rejected", "failed") for k in KINDS[o]] + ["not run"]
    kinds = np.asarray(outcome.collections[0].get_array()).reshape(4, 4)  # [initial, goal]
    expected = np.full((4, 4), order.index("not run"))
    expected[2, 0], expected[1, 1] = order.index("done"), order.index("nothing to regrasp")
    expected[0, 3] = order.index("protective stop")
    assert (kinds == expected).all()
    legend = [t.get_text() for t in outcome.get_legend().get_texts()]
    assert legend == ["success (1)", "rejected: nothing to regrasp (1)",
                      "failed: protective stop (1)", "not run (13)"]
    for name, value in (("catch time", 0.25), ("peak commanded |a|", 31.0)):
        data = panels[name].collections[0].get_array().reshape(4, 4)
        assert data.count() == 1 and data[2, 0] == pytest.approx(value)
    mesh = speed.collections[0]
    ratios = mesh.get_array().reshape(4, 4)
    assert ratios.count() == 2  # the two runs; the refusal and the pairs not run are blank
    assert ratios[2, 0] == pytest.approx(0.8) and ratios[0, 3] == pytest.approx(2.34)
    assert speed.patch.get_hatch() == "///"  # what shows through the blank cells
    assert speed.get_title() == "peak joint speed ratio (max 2.34, 1 of 2 runs past the limit)"
    assert mesh.norm.vcenter == 1.0 and mesh.norm.vmin == 0.0 and mesh.norm.vmax == 2.4
    below, above = mesh.cmap(mesh.norm(0.999)), mesh.cmap(mesh.norm(1.001))
    assert np.abs(np.subtract(below, above)).max() > 0.3  # the limit is a break in colour
    bar = mesh.colorbar
    assert 1.0 in bar.get_ticks()
    limit_lines = [line for line in bar.ax.get_lines() if list(line.get_xdata()) == [1.0, 1.0]]
    assert limit_lines and any(t.get_text() == "velocity limit" for t in bar.ax.texts)
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_the_speed_panel_scale_reaches_at_least_past_the_limit():
    """With every run within the limits (the limited arm's sweep) the scale still shows
    the limit and what lies past it."""
    rows = [{"theta_initial_deg": 0.0, "theta_goal_deg": 90.0, "outcome": "success",
             "reason_code": "NONE", "catch_time_s": 0.5, "peak_pivot_acceleration_m_s2": 9.0,
             "peak_joint_speed_ratio": 0.62}]
    fig = sweep.figure(rows, [-90.0, 0.0, 90.0, 180.0], "test")
    speed = next(ax for ax in fig.axes if ax.get_title().startswith("peak joint speed"))
    assert speed.collections[0].norm.vmax == sweep.SPEED_RATIO_MIN_TOP
    assert speed.get_title() == "peak joint speed ratio (max 0.62, 0 of 1 runs past the limit)"
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_every_reason_code_has_a_label_and_a_colour():
    """One label per code (the legend branches on codes; a new code is labelled here)."""
    assert set(LABELS) == set(Reason)
    assert len(set(LABELS.values())) == len(LABELS)
    assert all(label in sweep.COLOURS for label in LABELS.values())


def _echo_slowly(task: dict) -> dict:
    time.sleep(0.01)
    return task


class _CtrlCAtFirstResult(sweep.Progress):
    """Sends this process SIGINT on the first result and records whether a
    KeyboardInterrupt came out of it (it must not: see sweep.parallel_map)."""

    raised = False

    def update(self, outcome: str) -> None:
        super().update(outcome)
        if self.done == 1:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0)  # the Python-level handler runs here, in the main thread
            except KeyboardInterrupt:
                self.raised = True
                raise


def test_ctrl_c_in_the_parallel_map_raises_nothing_and_stops_the_workers():
    """A Ctrl-C during the map must not raise KeyboardInterrupt in the main thread, which
    could land in concurrent.futures' lock loop and deadlock the pool's manager thread at
    exit (issue 18); the map returns what is done, and no worker is left running."""
    tasks = [{"outcome": "success", "k": k} for k in range(2000)]
    before = signal.getsignal(signal.SIGINT)
    progress = _CtrlCAtFirstResult(len(tasks), "test", stream=io.StringIO())
    results, interrupted = sweep.parallel_map(_echo_slowly, tasks, 2, progress)
    assert not progress.raised
    assert interrupted
    done = [r for r in results if r is not None]
    assert 0 < len(done) < len(tasks) and all(r == tasks[r["k"]] for r in done)
    assert multiprocessing.active_children() == []
    assert signal.getsignal(signal.SIGINT) is before  # restored


def _ideal_arm(sim: SimConfig, ctrl: ControllerConfig) -> tuple[SimConfig, ControllerConfig]:
    """The paper's ideal arm (issue 12's ``--ideal-arm``): ``sim.limits`` and
    ``controller.arm_limits`` none."""
    return (dataclasses.replace(sim, limits="none"),
            dataclasses.replace(ctrl, arm_limits="none"))


def test_headless_plans_with_the_simulators_friction():
    """friction_enabled=False with the paper's law (the friction_off profile) on the ideal
    arm: the plan's rollout swings without friction as the simulator will, so the paper's
    case 1 runs and catches near the paper's 0.33 s (it was refused for travel when planned
    with friction)."""
    sim, ctrl = _ideal_arm(dataclasses.replace(SimConfig(), friction_enabled=False),
                           dataclasses.replace(ControllerConfig(), law="paper"))
    row = run_regrasp(math.radians(80), math.radians(-110), math.radians(130),
                      sim_cfg=sim, ctrl_cfg=ctrl)
    assert row["outcome"] == "success", row["reason"]
    assert row["catch_time_s"] == pytest.approx(0.33, rel=0.10)


def test_a_code_wins_over_the_sentence():
    """The kind follows the code a refusal or a record carries, never its words: a record
    whose sentence names another failure, or none with no code, is not read."""
    from types import SimpleNamespace

    from swingup_controller.request import RequestError
    from swingup_studies.headless import failure_code, refusal_code

    assert failure_code(SimpleNamespace(reason=Reason.CLAMP_LOST,
                                        text="timeout: no catch within 3 s")) == Reason.CLAMP_LOST
    assert failure_code(SimpleNamespace(text="linear slip at t = 0.2 s")) == Reason.OTHER
    refused = RequestError("pitch 110.0 deg cannot regrasp: (26) fails", Reason.TRAVEL)
    assert refusal_code(refused) == Reason.TRAVEL


def test_the_default_out_dir_is_under_swingup_root_else_the_current_dir(monkeypatch):
    monkeypatch.setenv("SWINGUP_ROOT", "/some/checkout")
    assert sweep.default_out("sweep") == Path("/some/checkout/out/sweep")
    monkeypatch.delenv("SWINGUP_ROOT")
    assert sweep.default_out("robustness") == Path("out/robustness")
