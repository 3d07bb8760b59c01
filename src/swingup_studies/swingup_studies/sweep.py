"""Success map of the regrasp over (theta_initial, theta_goal), headless, in parallel.

Every ordered pair of a grid of angles in (-180, 180] deg (default every 10 deg, ``--step 5``
for a finer map) is planned and run as the supervisor would (automatic pitch, or one fixed
``--pitch``, and the pivot placement of ``swingup_controller.request.plan`` with the arm's
travel), friction on, on the simulator library (no ROS):
``swingup_studies.headless.run_regrasp``, one process per core (``--jobs``). Writes
``sweep.csv`` (one row per pair, with the run's peak joint speed and effort ratios against
the URDF limits and the limiting joint) and ``sweep.png`` (four heat maps: the outcome and
why, the peak joint speed ratio, the catch time, the peak commanded pivot acceleration) to
``--out`` (default
``out/sweep``). Ctrl-C stops it cleanly: the pairs done so far are
written (the map shows the rest as "not run") and the exit status is 130.

Where the pairs run: a LocalCluster of ``--jobs`` Dask workers on this machine by default,
``--scheduler ADDRESS`` a running Dask cluster, ``--jobs 1`` this process
(``swingup_studies.cluster``, shared with ``robustness.py``, as is the progress line).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import math
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

# Where the tasks run (Dask distributed), and the progress line; re-exported for
# robustness.py and the tests.
from swingup_studies.cluster import (
    Progress,
    add_arguments,
    check_arguments,
    default_jobs,
    describe,
    parallel_map,  # noqa: F401  (re-exported: sweep.parallel_map)
    run_map,
)

#: The paper's two cases (Section V): (theta_initial, theta_goal), deg.
PAPER_CASES = ((80, -110), (-80, 110))
#: --quick: a 4 x 4 grid (for tests).
QUICK_STEP = 90.0

# Colours of the outcome map, by kind (headless.LABELS of the reason codes); "not run": an
# interrupted sweep. The kinds a headless run never gives (busy, lost nodes, ...) have one.
COLOURS = {
    "done": "#2ca02c",
    "bad request": "#000000",
    "busy": "#000000",
    "nothing to regrasp": "#f0f0f0",
    "no pitch": "#b0b0b0",
    "travel": "#9ecae1",
    "energy gap (23)/(25)": "#cfcfcf",
    "goal near upright (24)": "#6baed6",
    "same side (26)": "#3182bd",
    "no breakaway": "#8c8c8c",
    "would stick": "#5a5a5a",
    "model rollout fails": "#08519c",
    "pitch refused": "#393939",
    "unavailable": "#000000",
    "arm limit": "#17becf",  # the limit-aware planner's refusal (Reason.ARM_LIMIT, issue 12)
    "no catch (timeout)": "#d62728",
    "not settled (timeout)": "#ff9896",
    "linear slip": "#ff7f0e",
    "clamp lost": "#9467bd",
    "workspace": "#8c564b",
    "inaccurate": "#e377c2",
    "lost state": "#bcbd22",
    "protective stop": "#000000",
    "controller lost": "#000000",
    "simulator lost": "#000000",
    "cancelled": "#000000",
    "internal error": "#000000",
    "other": "#000000",
    "not run": "#ffffff",
}


# ---------------------------------------------------------------------- outputs


def default_out(study: str) -> Path:
    """``out/<study>`` under ``$SWINGUP_ROOT`` (set by ``scripts/_env.sh``: the checkout, so
    ``scripts/sweep`` writes where it always did), else under the current directory (an
    installed package has no checkout to find from its own path)."""
    return Path(os.environ.get("SWINGUP_ROOT") or ".") / "out" / study


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """While the outputs are written, a (second) Ctrl-C is ignored: they take a moment, and
    a half-written CSV or PNG would lose what the interrupted run kept."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


# ---------------------------------------------------------------------- CSV


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return value


def write_csv(path: Path, rows: Iterable[dict], fields: Sequence[str]) -> None:
    """Rows as CSV (NaN as an empty cell, floats to 6 significant digits)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(fields), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row.get(k, "")) for k in fields})


# ---------------------------------------------------------------------- the sweep


def grid(step: float) -> list[float]:
    """Angles (deg) in (-180, 180] every ``step`` deg."""
    n = round(360.0 / step)
    if n < 1 or abs(n * step - 360.0) > 1e-9:
        raise SystemExit(f"sweep: --step must divide 360 deg, got {step:g}")
    return [-180.0 + step * (k + 1) for k in range(n)]


def run_pair(task: tuple) -> dict:
    """Worker: one ``(theta_initial, theta_goal, estimator[, pitch])``, angles in deg
    (pitch None or absent: automatic), headless (see module doc)."""
    from swingup_studies.headless import run_regrasp

    theta_i, theta_g, estimator, *rest = task
    pitch = rest[0] if rest else None
    return run_regrasp(math.radians(theta_i), math.radians(theta_g),
                       None if pitch is None else math.radians(pitch), estimator=estimator)


def plot(rows: list[dict], angles: list[float], path: Path, title: str) -> None:
    """:func:`figure` as a PNG."""
    import matplotlib.pyplot as plt

    fig = figure(rows, angles, title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


#: The speed panel's colour scale: the limit (ratio 1.0) is where it turns from the
#: sequential colours of "within" to the reds of "past it"; the scale ends at least here.
SPEED_RATIO_MIN_TOP = 1.5


def speed_ratio_colours(top: float):
    """(colormap, norm) of the speed-ratio panel: viridis over 0..1, reds over 1..``top``,
    so the velocity limit is a visible break in the colours."""
    import matplotlib
    import numpy as np
    from matplotlib.colors import ListedColormap, TwoSlopeNorm

    below = matplotlib.colormaps["viridis"](np.linspace(0.0, 1.0, 128))
    above = matplotlib.colormaps["Reds"](np.linspace(0.45, 1.0, 128))
    cmap = ListedColormap(np.vstack([below, above]), name="speed_ratio")
    return cmap, TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=top)


def figure(rows: list[dict], angles: list[float], title: str):
    """Four heat maps over (theta_goal, theta_initial), in two rows: the outcome and why (by
    reason code, the cells of ``angles`` without a row "not run"), the peak joint speed ratio
    (every run the simulator ran, whatever its outcome: peak |joint velocity| / URDF
    velocityLimit, the largest of the arm joints; refused and not run: hatched), the catch
    time and the peak commanded |a| (successes only). Returns the matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from swingup_controller.outcome import Reason
    from swingup_studies.headless import KINDS, LABELS

    n = len(angles)
    index = {round(a, 6): k for k, a in enumerate(angles)}
    order = [kind for outcome in ("success", "rejected", "failed") for kind in KINDS[outcome]]
    order.append("not run")
    kinds = np.full((n, n), order.index("not run"))
    catch = np.full((n, n), np.nan)
    accel = np.full((n, n), np.nan)
    speed = np.full((n, n), np.nan)
    for row in rows:
        i = index[round(row["theta_initial_deg"], 6)]
        j = index[round(row["theta_goal_deg"], 6)]
        kinds[i, j] = order.index(LABELS[Reason[row["reason_code"]]])  # by code, not words
        speed[i, j] = row.get("peak_joint_speed_ratio", np.nan)  # NaN: not simulated
        if row["outcome"] == "success":
            catch[i, j] = row["catch_time_s"]
            accel[i, j] = row["peak_pivot_acceleration_m_s2"]
    step = angles[1] - angles[0] if n > 1 else 360.0
    edges = np.append(np.array(angles) - step / 2, angles[-1] + step / 2)
    fig, grid_axes = plt.subplots(2, 2, figsize=(13.6, 15.2), constrained_layout=True)
    outcome_ax, speed_ax, catch_ax, accel_ax = axes = grid_axes.ravel()
    cmap = ListedColormap([COLOURS[k] for k in order])
    outcome_ax.pcolormesh(edges, edges, kinds, cmap=cmap, vmin=-0.5, vmax=len(order) - 0.5)
    present = Counter(order[k] for k in kinds.ravel())
    handles = [Patch(facecolor=COLOURS[k], edgecolor="0.4", label=f"{_legend(k)} ({present[k]})")
               for k in order if present[k]]
    outcome_ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2,
                      fontsize=8.5, frameon=False)
    outcome_ax.set_title("outcome (and why)")
    for ax, data, label, cm in ((catch_ax, catch, "catch time (s)", "viridis"),
                                (accel_ax, accel, "peak commanded |a| (m/s$^2$)", "plasma")):
        ax.set_facecolor("0.88")
        mesh = ax.pcolormesh(edges, edges, np.ma.masked_invalid(data), cmap=cm)
        fig.colorbar(mesh, ax=ax, orientation="horizontal", pad=0.02, aspect=40,
                     label=f"{label}, successes only (grey: not a success)")
        ax.set_title(label)
    _speed_panel(fig, speed_ax, edges, speed)
    ticks = list(range(-180, 181, 45 if n >= 8 else 90))
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xticks(ticks)
        ax.set_yticks(ticks)
        ax.set_xlim(edges[0], edges[-1])  # after the ticks, which would widen the view
        ax.set_ylim(edges[0], edges[-1])
        ax.set_xlabel(r"$\theta_{goal}$ (deg)")
        ax.set_ylabel(r"$\theta_{initial}$ (deg)")
        for k, (ti, tg) in enumerate(PAPER_CASES):
            ax.plot(tg, ti, marker="*", markersize=13, markerfacecolor="white",
                    markeredgecolor="black", linestyle="none",
                    label="paper's cases" if k == 0 else None)
    catch_ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    fig.suptitle(title, fontsize=12)
    return fig


def _speed_panel(fig, ax, edges, speed) -> None:
    """The peak joint speed ratio per pair; the colour bar marks the limit (1.0)."""
    import numpy as np

    finite = speed[np.isfinite(speed)]
    top = max(SPEED_RATIO_MIN_TOP, math.ceil(10 * float(finite.max())) / 10 if finite.size
              else 0.0)
    cmap, norm = speed_ratio_colours(top)
    ax.set_facecolor("0.88")
    ax.patch.set_hatch("///")
    ax.patch.set_edgecolor("0.65")
    mesh = ax.pcolormesh(edges, edges, np.ma.masked_invalid(speed), cmap=cmap, norm=norm)
    past = int((finite > 1.0).sum())
    bar = fig.colorbar(mesh, ax=ax, orientation="horizontal", pad=0.02, aspect=40,
                       label="peak |joint velocity| / URDF velocityLimit, largest of the arm "
                       "joints (hatched: refused or not run)")
    bar.ax.axvline(1.0, color="black", linewidth=2.5)
    bar.set_ticks(sorted({0.0, 0.5, 0.9, 1.0, *np.arange(1.5, top + 1e-9, 0.5)}))
    bar.ax.text(1.0, 1.15, "velocity limit", transform=bar.ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=8.5, fontweight="bold")
    worst = f"max {finite.max():.2f}, " if finite.size else ""
    ax.set_title(f"peak joint speed ratio ({worst}{past} of {finite.size} runs past the limit)")


def _legend(kind: str) -> str:
    groups = {"done": "success"}
    from swingup_studies.headless import KINDS

    for outcome in ("rejected", "failed"):
        for k in KINDS[outcome]:
            groups[k] = f"{outcome}: {k}"
    return groups.get(kind, kind)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sweep", description=__doc__.split("\n\n")[0])
    parser.add_argument("--step", type=float, default=10.0,
                        help="grid spacing, deg (must divide 360; default 10)")
    add_arguments(parser, default_jobs())
    parser.add_argument("--out", type=Path, default=default_out("sweep"),
                        help="output directory (default out/sweep under $SWINGUP_ROOT, else "
                        "under the current directory)")
    parser.add_argument("--estimator", choices=("none", "ekf"), default="none",
                        help="run Algorithm 1 behind the EKF (default none)")
    parser.add_argument("--pitch", type=float, default=None,
                        help="one fixed gripper pitch for every pair, deg (default: chosen "
                        "per pair, Algorithm 1 line 1)")
    parser.add_argument("--quick", action="store_true",
                        help=f"a {QUICK_STEP:g} deg grid (16 pairs), for tests")
    args = parser.parse_args(argv)
    check_arguments(parser, args)
    step = QUICK_STEP if args.quick else args.step
    angles = grid(step)
    tasks = [(a, b, args.estimator, args.pitch) for a in angles for b in angles]
    progress = Progress(len(tasks), "sweep")
    pitch = "automatic pitch" if args.pitch is None else f"pitch {args.pitch:g} deg"
    print(f"sweep: {len(tasks)} pairs ({len(angles)} x {len(angles)} every {step:g} deg), "
          f"friction on, {pitch}, estimator {args.estimator}, {describe(args)}",
          file=sys.stderr)
    results, interrupted = run_map(run_pair, tasks, args, progress)
    with sigint_deferred():  # the outputs are written whole
        progress.close()
        elapsed = time.monotonic() - progress.start
        rows = [r for r in results if r is not None]
        rows.sort(key=lambda r: (r["theta_initial_deg"], r["theta_goal_deg"]))
        from swingup_studies.headless import FIELDS

        csv_path, png_path = args.out / "sweep.csv", args.out / "sweep.png"
        write_csv(csv_path, rows, FIELDS)
        counts = Counter(r["outcome"] for r in rows)
        kinds = Counter(r["kind"] for r in rows if r["outcome"] != "success")
        status = f"interrupted: {len(rows)} of {len(tasks)} pairs" if interrupted else (
            f"{len(rows)} pairs")
        title = (f"Swing-up regrasp success map: every {step:g} deg, {pitch}, friction on, "
                 f"estimator {args.estimator}\n({status}: {counts['success']} success, "
                 f"{counts['rejected']} rejected, {counts['failed']} failed)")
        plot(rows, angles, png_path, title)
        print(f"sweep: {status} in {elapsed:.1f} s: {counts['success']} success, "
              f"{counts['rejected']} rejected, {counts['failed']} failed", file=sys.stderr)
        for kind, count in kinds.most_common():
            print(f"  {count:5d} {_legend(kind)}", file=sys.stderr)
        print(f"sweep: wrote {csv_path} and {png_path}", file=sys.stderr)
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
