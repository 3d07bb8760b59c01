"""Robustness of the regrasp: success rate against the level of each imperfection.

For each imperfection of ``swingup_sim.imperfections`` (and the simulator's joint torque
limit), a sweep of its level from none to clearly too much, over a fixed set of regrasps
(the paper's two cases at the paper's pitch of 130 deg, and six more with automatic pitch),
each run headless (``swingup_studies.headless.run_regrasp``, friction on) without and
with the EKF (``swingup_controller.estimator``). The EKF is told the sensors' specification
(noise stds, latency: ``headless.calibrated``), not the model mismatch nor the actuation
imperfections. Model mismatch levels are ratios k >= 1 of the controller's value to the
true one, run both ways (k and 1/k), so each of their levels has twice the runs. Noise runs
use three seeds per regrasp, the same at every level (common random numbers). A regrasp the
planner rejects counts as not successful.

Issue 13's studies. The gripper (``gripper_tau``, ``gripper_delay``): the simulator's
actuator (``sim.gripper_tau_s``, ``sim.gripper_delay_s``) from its default (10 ms, 4 ms)
up, the controller told the same figures (``controller.gripper_tau_s``, ``_delay_s``), as a
user sets them for the gripper in the cell. ``force_delay`` and ``force_lag`` are redefined
on that gripper: the simulator's delay or time constant from the default up while the
controller keeps its default model, i.e. a gripper slower than the controller was told (the
old meaning, an extra delay or lag on an instant gripper, is what the default gripper now
is, and the controller is told it). The unknown bar (``true_bar``; ``true_bar_g20`` the
same behind a 20 ms / 5 ms gripper, issue 13's Done-when line 2): the simulator gets a true
bar that differs from the controller's bar file (``headless.run_regrasp(true_bar=...)``,
the mechanism of ``scripts/demo --true-bar``), one level per bar of :data:`TRUE_BARS`
(nominal first), each with the controller planning from ``config/bar.yaml`` and, for
comparison, from what the probe of ``swingup_controller.identification`` identified; these
studies compare that choice (the ``estimator`` column holds ``bar.yaml`` or ``identified``)
and run without the EKF.

Writes to ``--out`` (default ``out/robustness``): ``robustness.csv`` (one row per run),
``robustness_summary.csv`` (success share per imperfection, level and estimator, with the
mean and max of the runs' peak joint speed and effort ratios against the URDF limits and the
limiting joint), ``robustness_thresholds.csv`` (where the share falls below 90 %, and the
largest ratios up to there) and ``robustness.png``
(small multiples: one panel per imperfection, share of successful regrasps against the
level, without and with the EKF). Parallel (``--jobs`` Dask workers on this machine, all
cores by default, or ``--scheduler ADDRESS``: ``swingup_studies.cluster``), with a
progress line; Ctrl-C keeps what is done (exit status 130). ``--quick``: the two paper
cases and only the strongest level of each imperfection (for tests).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

from swingup_studies.cluster import (
    Progress,
    add_arguments,
    check_arguments,
    default_jobs,
    describe,
    run_map,
)
from swingup_studies.sweep import default_out, sigint_deferred, write_csv

#: Share of successful regrasps reported as the threshold.
THRESHOLD = 0.9
#: The fixed regrasps: (theta_initial, theta_goal, pitch or None = automatic), deg.
PAIRS = (
    (80.0, -110.0, 130.0),  # the paper's swing-up (Section V)
    (-80.0, 110.0, 130.0),  # the paper's swing-down
    (0.0, 90.0, None),
    (30.0, -30.0, None),
    (170.0, -170.0, None),
    (-45.0, 135.0, None),
    (60.0, -150.0, None),
    (-120.0, 20.0, None),
)
QUICK_PAIRS = 2
#: Seeds per regrasp and level of the noise studies.
NOISE_REPEATS = 3
#: The true bars of the unknown-bar studies (issue 13's levels): a name and the fractions of
#: ``BarParams.scaled`` off the shipped bar. gamma (static, not in the paper: 1.2 nu in
#: bar.yaml) moves with nu, so it stays 1.2 nu and above it.
TRUE_BARS: tuple[tuple[str, dict[str, float]], ...] = (
    ("nominal", {}),
    ("m x1.2", {"mass": 0.2}),
    ("I x1.5", {"inertia_com": 0.5}),
    ("l x0.9", {"com_offset": -0.1}),
    ("l x1.1", {"com_offset": 0.1}),
    ("nu x0.5", {"nu": -0.5, "gamma": -0.5}),
    ("nu x2", {"nu": 1.0, "gamma": 1.0}),
    ("combined", {"mass": 0.1, "inertia_com": 0.3, "com_offset": 0.05, "nu": 0.5,
                  "gamma": 0.5}),
)
#: The gripper of ``true_bar_g20`` (Done-when line 2 of issue 13): time constant, delay, s.
SLOW_GRIPPER = (0.02, 0.005)
#: What the comparison of a study is: the estimator (most) or the bar the controller plans
#: with (the unknown-bar studies), as the ``estimator`` column's values, in plot order.
ESTIMATORS = ("none", "ekf")
BAR_SOURCES = ("bar.yaml", "identified")


@dataclass(frozen=True)
class Imposed:
    """What one level imposes: Imperfections, SimConfig and ControllerConfig keyword
    arguments, and the true bar's ``BarParams.scaled`` fractions (None: the controller's)."""

    imp: dict
    sim: dict
    ctrl: dict
    true_bar: dict | None = None


@dataclass(frozen=True)
class Study:
    """One imperfection: its levels (the first is none) and how a level is imposed."""

    key: str
    label: str
    unit: str
    levels: tuple[float, ...]
    # Imperfections field; "torque_limit_scale" (SimConfig); "gripper_tau_s" or
    # "gripper_delay_s" (the simulator's gripper, the controller told it too unless
    # ``told`` is False); "true_bar" (the level indexes TRUE_BARS)
    field: str
    scale: float = 1.0  # field value = level x scale (e.g. ms -> s)
    ratio: bool = False  # a mismatch ratio k: run with fractions k - 1 and 1/k - 1
    repeats: int = 1  # noise: runs per regrasp and level, each with its own seed
    told: bool = True  # gripper: the controller's model is the simulator's gripper
    gripper: tuple[float, float] | None = None  # true bar: (tau, delay) s, else the default

    @property
    def variants(self) -> tuple[str, ...]:
        """The comparison of each level: without and with the EKF, or for the unknown bar
        the controller planning from bar.yaml and from the identified bar."""
        return BAR_SOURCES if self.field == "true_bar" else ESTIMATORS

    @property
    def own_baseline(self) -> bool:
        """Level 0 is run by the study itself (the identified nominal bar is not the
        shared baseline's), not taken from the baseline runs."""
        return self.field == "true_bar"

    def settings(self, level: float, sign: int) -> Imposed:
        """What ``level`` imposes (``sign`` for ratios)."""
        if self.field == "true_bar":
            sim, ctrl = {}, {}
            if self.gripper is not None:
                tau, delay = self.gripper
                sim = {"gripper_tau_s": tau, "gripper_delay_s": delay}
                ctrl = dict(sim)
            return Imposed({}, sim, ctrl, TRUE_BARS[int(level)][1])
        if self.ratio:
            value = level - 1.0 if sign > 0 else 1.0 / level - 1.0
        else:
            value = level * self.scale
        if self.field == "torque_limit_scale":
            return Imposed({}, {"torque_limit_scale": value}, {})
        if self.field in ("gripper_tau_s", "gripper_delay_s"):
            return Imposed({}, {self.field: value}, {self.field: value} if self.told else {})
        return Imposed({self.field: value}, {}, {})

    def tick(self, level: float) -> str:
        """The level as the figure's tick and the table's text."""
        if self.field == "true_bar":
            return TRUE_BARS[int(level)][0]
        if math.isinf(level) or (level == 1.0 and self.ratio) or (level == 0.0):
            return "none"
        return f"{level:g}"

    @property
    def signs(self) -> tuple[int, ...]:
        return (1, -1) if self.ratio else (1,)


STUDIES = {s.key: s for s in (
    Study("mass", "mass m mismatch", "controller/true, both ways",
          (1.0, 1.05, 1.1, 1.2, 1.3, 1.5, 1.75, 2.0, 3.0), "mass_error", ratio=True),
    Study("inertia", "inertia I mismatch", "controller/true, both ways",
          (1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0), "inertia_error", ratio=True),
    Study("com_offset", "COM offset l mismatch", "controller/true, both ways",
          (1.0, 1.02, 1.05, 1.1, 1.15, 1.2, 1.3, 1.5, 2.0), "com_offset_error", ratio=True),
    Study("nu", "friction nu mismatch", "controller/true, both ways",
          (1.0, 1.2, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0), "nu_error", ratio=True),
    Study("theta_noise", "noise on theta", "std, deg",
          (0.0, 0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 5.0), "theta_noise_std",
          scale=math.pi / 180.0, repeats=NOISE_REPEATS),
    Study("theta_dot_noise", "noise on theta_dot", "std, rad/s",
          (0.0, 0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 1.0, 3.0, 10.0), "theta_dot_noise_std",
          repeats=NOISE_REPEATS),
    Study("latency", "sensing latency", "ms",
          (0.0, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 30.0, 50.0), "latency_s", scale=1e-3),
    # The gripper (issue 13): the simulator's actuator from its default (sim.yaml: 10 ms,
    # 4 ms) up, the controller told the same (gripper_*) or not (force_*: it keeps the
    # default model while the gripper is slower).
    Study("gripper_tau", "gripper time constant (controller told)", "ms (10 = sim.yaml's)",
          (10.0, 15.0, 20.0, 30.0, 50.0), "gripper_tau_s", scale=1e-3),
    Study("gripper_delay", "gripper delay (controller told)", "ms (4 = sim.yaml's)",
          (4.0, 5.0, 8.0, 12.0, 20.0), "gripper_delay_s", scale=1e-3),
    Study("force_lag", "gripper time constant, controller not told", "ms (told 10)",
          (10.0, 12.0, 15.0, 20.0, 30.0), "gripper_tau_s", scale=1e-3, told=False),
    Study("force_delay", "gripper delay, controller not told", "ms (told 4)",
          (4.0, 5.0, 6.0, 8.0, 12.0), "gripper_delay_s", scale=1e-3, told=False),
    Study("accel_limit", "pivot acceleration limit", "m/s^2 (inf = none)",
          (math.inf, 40.0, 35.0, 30.0, 25.0, 20.0, 15.0, 10.0, 5.0), "accel_limit"),
    # The first level is the baseline, the simulator's default: with the limits on
    # (issue 12, sim.limits: urdf) the UR5's own effortLimit, x 1.
    Study("torque_limit", "joint torque limit", "x URDF effortLimit (1 = the UR5's)",
          (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3), "torque_limit_scale"),
    # The unknown bar (issue 13): a true bar off the controller's bar.yaml, planned from
    # bar.yaml or from the probe's identified bar; level i is TRUE_BARS[i].
    Study("true_bar", "true bar off bar.yaml", "true bar (default gripper)",
          tuple(float(i) for i in range(len(TRUE_BARS))), "true_bar"),
    Study("true_bar_g20", "true bar, 20 ms / 5 ms gripper", "true bar (gripper 20 ms, 5 ms)",
          tuple(float(i) for i in range(len(TRUE_BARS))), "true_bar", gripper=SLOW_GRIPPER),
)}


def _impose(study: Study, level: float, sign: int) -> Imposed:
    """As Study.settings, with inf (no limit) as the fields' 0 = off."""
    if math.isinf(level):
        return Imposed({}, {}, {})
    return study.settings(level, sign)


# ---------------------------------------------------------------------- runs


def run_task(task: tuple[str, float, int, int, bool, int]) -> dict:
    """Worker: one regrasp of PAIRS[pair] with one study's level imposed (``rep``: which of
    the study's repeats, i.e. which noise seed). ``second`` picks the study's second
    variant: the EKF, or for the unknown bar the identified bar."""
    from swingup_controller.config import ControllerConfig
    from swingup_core.bar import BarParams
    from swingup_sim.imperfections import Imperfections
    from swingup_sim.simulator import SimConfig
    from swingup_studies.headless import calibrated, run_regrasp

    key, level, sign, pair, second, rep = task
    study = STUDIES.get(key)  # None: the baseline
    imposed = Imposed({}, {}, {}) if study is None else _impose(study, level, sign)
    variants = ESTIMATORS if study is None else study.variants
    identify = variants == BAR_SOURCES and second
    estimator = variants == ESTIMATORS and second
    imp = Imperfections(seed=pair + 1 + 100 * rep, **imposed.imp)
    cfg = ControllerConfig(**imposed.ctrl)
    cfg = calibrated(cfg, imp) if estimator else cfg
    true_bar = None if imposed.true_bar is None else BarParams().scaled(**imposed.true_bar)
    theta_i, theta_g, pitch = PAIRS[pair]
    row = run_regrasp(math.radians(theta_i), math.radians(theta_g),
                      None if pitch is None else math.radians(pitch),
                      sim_cfg=SimConfig(**imposed.sim), ctrl_cfg=cfg, imperfections=imp,
                      estimator=estimator, identify_bar=identify, true_bar=true_bar)
    row.update(study=key, level=level, sign=sign, pair=pair, rep=rep,
               estimator=variants[int(bool(second))])
    return row


def tasks_for(studies: list[Study], levels_of, pairs: int) -> list[tuple]:
    """The baseline (no imperfection) once, then every study's other levels (all of them
    for a study with its own baseline)."""
    tasks = [("baseline", 0.0, 1, p, est, 0) for est in (False, True) for p in range(pairs)]
    for study in studies:
        levels = levels_of(study)
        for level in levels if study.own_baseline else levels[1:]:
            for sign in study.signs:
                for est in (False, True):
                    tasks += [(study.key, level, sign, p, est, rep) for p in range(pairs)
                              for rep in range(study.repeats)]
    return tasks


# ---------------------------------------------------------------------- summary


#: The limit figures of a summary row: mean and max over the runs the simulator ran.
RATIO_FIELDS = ("mean_peak_joint_speed_ratio", "max_peak_joint_speed_ratio",
                "mean_peak_joint_effort_ratio", "max_peak_joint_effort_ratio", "limiting_joint")
SUMMARY_FIELDS = ("study", "level_index", "level", "unit", "estimator", "runs", "success",
                  "rejected", "failed", "success_share", *RATIO_FIELDS)
THRESHOLD_FIELDS = ("study", "unit", "estimator", "holds_up_to", "first_below",
                    "max_peak_joint_speed_ratio", "max_peak_joint_effort_ratio", "summary")


def limit_summary(rows: list[dict]) -> dict:
    """The limit figures of ``rows`` (:data:`RATIO_FIELDS`): the mean and the max of the
    runs' peak joint speed and effort ratios (runs the planner refused have none), and the
    limiting joint of most of them (of the worst run on a tie); NaN/"" without a run."""
    ran = [r for r in rows if math.isfinite(r.get("peak_joint_speed_ratio", math.nan))]
    out: dict = dict.fromkeys(RATIO_FIELDS, math.nan)
    out["limiting_joint"] = ""
    if not ran:
        return out
    for name in ("speed", "effort"):
        values = [r[f"peak_joint_{name}_ratio"] for r in ran]
        out[f"mean_peak_joint_{name}_ratio"] = sum(values) / len(values)
        out[f"max_peak_joint_{name}_ratio"] = max(values)
    worst = max(ran, key=lambda r: max(r["peak_joint_speed_ratio"],
                                       r["peak_joint_effort_ratio"]))
    joints = Counter(r["limiting_joint"] for r in ran)
    top = max(joints.values())
    out["limiting_joint"] = (worst["limiting_joint"] if joints[worst["limiting_joint"]] == top
                             else joints.most_common(1)[0][0])
    return out


def summarise(rows: list[dict], studies: list[Study], levels_of) -> list[dict]:
    """Per study, level and estimator: runs, successes, rejections, failures, share, and
    the limit figures (:func:`limit_summary`)."""
    groups: dict[tuple, Counter] = defaultdict(Counter)
    members: dict[tuple, list[dict]] = defaultdict(list)
    for row in rows:
        key = (row["study"], row["level"], row["estimator"])
        groups[key][row["outcome"]] += 1
        members[key].append(row)
    summary = []
    for study in studies:
        for index, level in enumerate(levels_of(study)):
            for est in study.variants:
                shared = index == 0 and not study.own_baseline
                key = ("baseline", 0.0, est) if shared else (study.key, level, est)
                c = groups.get(key)
                if not c:
                    continue
                runs = sum(c.values())
                summary.append({
                    "study": study.key, "level_index": index, "level": level,
                    "unit": study.unit, "estimator": est, "runs": runs,
                    "success": c["success"], "rejected": c["rejected"], "failed": c["failed"],
                    "success_share": c["success"] / runs,
                    **limit_summary(members[key]),
                })
    return summary


def thresholds(summary: list[dict], studies: list[Study]) -> list[dict]:
    """Per study and estimator: the last level at >= 90 % before the first below it, and the
    largest peak joint speed and effort ratios of the runs up to that level."""
    out = []
    for study in studies:
        for est in study.variants:
            points = sorted((s for s in summary if s["study"] == study.key
                             and s["estimator"] == est), key=lambda s: s["level_index"])
            if not points:
                continue
            below = next((p for p in points if p["success_share"] < THRESHOLD), None)
            if below is None:
                holds, text = points[-1]["level"], (
                    f">= 90 % at every level tested (up to {study.tick(points[-1]['level'])})")
                first_below = math.nan
            else:
                before = [p for p in points if p["level_index"] < below["level_index"]]
                holds = before[-1]["level"] if before else math.nan
                first_below = below["level"]
                text = (f"below 90 % at {study.tick(first_below)} ({below['success']}/"
                        f"{below['runs']})" + (f", >= 90 % up to {study.tick(holds)}"
                                               if before
                                               else ", already without the imperfection"))
            held = [p for p in points if below is None
                    or p["level_index"] < below["level_index"]]
            out.append({"study": study.key, "unit": study.unit, "estimator": est,
                        "holds_up_to": holds, "first_below": first_below,
                        "max_peak_joint_speed_ratio": _max(held, "max_peak_joint_speed_ratio"),
                        "max_peak_joint_effort_ratio": _max(
                            held, "max_peak_joint_effort_ratio"),
                        "summary": text})
    return out


def _max(points: list[dict], key: str) -> float:
    values = [p[key] for p in points if math.isfinite(p.get(key, math.nan))]
    return max(values) if values else math.nan


# ---------------------------------------------------------------------- plot


def plot(summary: list[dict], limits: list[dict], studies: list[Study], path: Path,
         title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 4
    rows_ = math.ceil((len(studies) + 1) / cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(4.3 * cols, 3.3 * rows_),
                             constrained_layout=True, squeeze=False)
    flat = axes.ravel()
    styles = {"none": ("tab:blue", "o", "-", "no estimator"),
              "ekf": ("tab:orange", "s", "--", "EKF"),
              "bar.yaml": ("tab:red", "v", "-", "planned from bar.yaml"),
              "identified": ("tab:green", "^", "--", "identified bar")}
    for ax, study in zip(flat, studies, strict=False):
        points = [s for s in summary if s["study"] == study.key]
        levels = sorted({(s["level_index"], s["level"]) for s in points})
        for est in study.variants:
            colour, marker, line, label = styles[est]
            mine = sorted((s for s in points if s["estimator"] == est),
                          key=lambda s: s["level_index"])
            ax.plot([s["level_index"] for s in mine], [s["success_share"] for s in mine],
                    color=colour, marker=marker, linestyle=line, label=label, markersize=4.5)
        ax.axhline(THRESHOLD, color="0.5", linestyle=":", linewidth=1)
        ax.set_xticks([i for i, _ in levels])
        ax.set_xticklabels([study.tick(lv) for _, lv in levels], rotation=45, fontsize=7.5)
        ax.set_ylim(-0.04, 1.04)
        ax.set_title(study.label, fontsize=10)
        ax.set_xlabel(study.unit, fontsize=8)
        ax.set_ylabel("share successful", fontsize=8)
        ax.grid(alpha=0.3)
    flat[0].legend(fontsize=8, loc="lower left")
    for ax, study in zip(flat, studies, strict=False):
        if study.variants != ESTIMATORS:  # its own comparison: its own legend
            ax.legend(fontsize=7, loc="lower left")
    text_ax = flat[len(studies)]
    text_ax.axis("off")
    lines = [f"last level with >= {THRESHOLD:.0%} success",
             "(no estimator | EKF; true bar: bar.yaml | identified)", ""]
    by = {(t["study"], t["estimator"]): t for t in limits}
    for study in studies:
        a, b = (by.get((study.key, v)) for v in study.variants)
        lines.append(f"{study.key:<16} {_limit(a):>8} | {_limit(b):<8}")
    text_ax.text(0.0, 1.0, "\n".join(lines), family="monospace", fontsize=8, va="top")
    for ax in flat[len(studies) + 1:]:
        ax.axis("off")
    fig.suptitle(title, fontsize=11)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _limit(t: dict | None) -> str:
    if t is None:
        return "-"
    study = STUDIES[t["study"]]
    if math.isnan(t["first_below"]):
        return f">{study.tick(t['holds_up_to'])}"
    if math.isnan(t["holds_up_to"]):
        return "<none"
    return study.tick(t["holds_up_to"])


# ---------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="robustness", description=__doc__.split("\n\n")[0])
    add_arguments(parser, default_jobs())
    parser.add_argument("--out", type=Path, default=default_out("robustness"),
                        help="output directory (default out/robustness under $SWINGUP_ROOT, "
                        "else under the current directory)")
    parser.add_argument("--studies", default="",
                        help=f"comma-separated subset of: {', '.join(STUDIES)}")
    parser.add_argument("--quick", action="store_true",
                        help="the two paper cases, only no and the strongest level (tests)")
    args = parser.parse_args(argv)
    check_arguments(parser, args)
    keys = [k.strip() for k in args.studies.split(",") if k.strip()] or list(STUDIES)
    unknown = [k for k in keys if k not in STUDIES]
    if unknown:
        parser.error(f"unknown studies {', '.join(unknown)}; choose from {', '.join(STUDIES)}")
    studies = [STUDIES[k] for k in keys]
    pairs = QUICK_PAIRS if args.quick else len(PAIRS)

    def levels_of(study: Study) -> tuple[float, ...]:
        return (study.levels[0], study.levels[-1]) if args.quick else study.levels

    tasks = tasks_for(studies, levels_of, pairs)
    print(f"robustness: {len(tasks)} regrasps ({len(studies)} imperfections, {pairs} pairs, "
          f"without and with the EKF), {describe(args)}", file=sys.stderr)
    progress = Progress(len(tasks), "robustness")
    results, interrupted = run_map(run_task, tasks, args, progress)
    with sigint_deferred():  # the outputs are written whole
        progress.close()
        elapsed = time.monotonic() - progress.start
        rows = [r for r in results if r is not None]
        from swingup_studies.headless import FIELDS, IDENTIFIED_FIELDS

        out = args.out
        probed = IDENTIFIED_FIELDS if any(s.own_baseline for s in studies) else ()
        write_csv(out / "robustness.csv", rows,
                  ("study", "level", "sign", "pair", "rep", *FIELDS, *probed))
        summary = summarise(rows, studies, levels_of)
        write_csv(out / "robustness_summary.csv", summary, SUMMARY_FIELDS)
        limits = thresholds(summary, studies)
        write_csv(out / "robustness_thresholds.csv", limits, THRESHOLD_FIELDS)
        status = (f"interrupted: {len(rows)} of {len(tasks)} runs" if interrupted
                  else f"{len(rows)} runs")
        counts = Counter(r["outcome"] for r in rows)
        plot(summary, limits, studies, out / "robustness.png",
             f"Regrasp robustness: share of {pairs} regrasps that succeed vs each imperfection's "
             f"level (mismatch: x2, both ways; noise: x{NOISE_REPEATS} seeds); friction on "
             f"({status})")
        print(f"robustness: {status} in {elapsed:.1f} s ({counts['success']} success, "
              f"{counts['rejected']} rejected, {counts['failed']} failed)", file=sys.stderr)
        print(f"where the share of successful regrasps falls below {THRESHOLD:.0%}:",
              file=sys.stderr)
        for t in limits:
            print(f"  {t['study']:<16} {t['estimator']:<4} {t['summary']}  [{t['unit']}]",
                  file=sys.stderr)
        print(f"robustness: wrote {out}/robustness.csv, robustness_summary.csv, "
              f"robustness_thresholds.csv and robustness.png", file=sys.stderr)
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
