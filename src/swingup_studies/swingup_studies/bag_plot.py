"""``scripts/bag plot BAG [-o out.png]``: the paper's Figs. 5-8 of one regrasp, from its bag.

Four panels on one page, the controller's phases shaded: the bar's angles theta and phi
(Fig. 5), its energy and the goal energy (Fig. 6), the pivot acceleration commanded and
realised (Fig. 7) and the normal force per jaw (Fig. 8), read from
``swingup_interfaces/msg/ObjectState`` and ``GripperCommand``. The bag is read through the
generic bag package (:mod:`mcap_recorder.cli`), with decoders from the bag's own schemas; the
figure is this project's, so it lives here and not in the bag package, which knows nothing
of the robot. A missing or unreadable bag gives one ``bag: error: ...`` line and status 2.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Message

from mcap_recorder.cli import BagView, guarded, open_bag, warn_unfinalised
from mcap_recorder.writer import BagError

STATE_TOPIC = "/swingup/object_state"
COMMAND_TOPIC = "/swingup/command"
#: GripperCommand phases, used if the bag's schema text has no constants to read them from.
DEFAULT_PHASES = {0: "IDLE", 1: "IMPACT", 2: "SWING", 3: "CATCH", 4: "BRAKE", 5: "DONE",
                  6: "ABORTED", 7: "PROBE"}
PHASE_COLORS = {"IDLE": "#bbbbbb", "IMPACT": "#d62728", "SWING": "#1f77b4", "CATCH": "#2ca02c",
                "BRAKE": "#ff7f0e", "DONE": "#9467bd", "ABORTED": "#000000",
                "PROBE": "#8c564b"}
STATE_FIELDS = ("theta", "phi", "theta_goal", "psi", "energy", "energy_goal",
                "pivot_acceleration", "normal_force")
COMMAND_FIELDS = ("pivot_acceleration", "normal_force", "phase")


@dataclass
class Series:
    """Columns of one topic for plotting (time in seconds from the start of the plot)."""

    t: list[float] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)

    def add(self, t: float, **values: float) -> None:
        self.t.append(t)
        for key, value in values.items():
            self.values.setdefault(key, []).append(value)


def _stamp_seconds(message: Message, decoded: Any) -> float:
    """Header stamp (sim time of the state) if set, else the receive time."""
    stamp = getattr(getattr(decoded, "header", None), "stamp", None)
    if stamp is not None and (stamp.sec or stamp.nanosec):
        return stamp.sec + stamp.nanosec * 1e-9
    return message.log_time * 1e-9


def read_plot_series(view: BagView, state_topic: str, command_topic: str) -> tuple[Series, Series]:
    """ObjectState and GripperCommand columns the plot needs (NaN for a field a bag lacks)."""
    state, command = Series(), Series()
    for topic, message, msg in view.decoded([state_topic, command_topic]):
        fields = STATE_FIELDS if topic == state_topic else COMMAND_FIELDS
        series = state if topic == state_topic else command
        series.add(_stamp_seconds(message, msg),
                   **{name: float(getattr(msg, name, math.nan)) for name in fields})
    return state, command


def phase_names(view: BagView, command_topic: str) -> dict[int, str]:
    """``uint8 NAME=value`` constants of the command type, read from the bag's schema."""
    channel = view.topic(command_topic)
    schema = view.schema_of(channel) if channel else None
    if schema is None:
        return dict(DEFAULT_PHASES)
    own_text = schema.data.decode("utf-8").split("=" * 80)[0]
    found = {int(v): n for n, v in re.findall(r"^\s*uint8\s+([A-Z][A-Z0-9_]*)\s*=\s*(\d+)",
                                               own_text, flags=re.MULTILINE)}
    return found or dict(DEFAULT_PHASES)


def phase_spans(t: Sequence[float], phases: Sequence[float]) -> list[tuple[float, float, int]]:
    """Contiguous runs of one phase as ``(start, end, phase)``; a run ends at the next one."""
    spans: list[tuple[float, float, int]] = []
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or phases[i] != phases[start]:
            end = t[i] if i < len(t) else t[-1]
            spans.append((t[start], end, int(phases[start])))
            start = i
    return spans


def plot_bag(view: BagView, out: Path, state_topic: str = STATE_TOPIC,
             command_topic: str = COMMAND_TOPIC) -> Path:
    """Write the 4-panel figure (Figs. 5-8 of the paper) to ``out``."""
    state, command = read_plot_series(view, state_topic, command_topic)
    if not state.t and not command.t:
        raise BagError(f"{view.path} has no messages on {state_topic} or {command_topic}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t0 = min(s.t[0] for s in (state, command) if s.t)
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(10, 11), constrained_layout=True)
    ts = np.asarray(state.t) - t0
    tc = np.asarray(command.t) - t0
    sv, cv = state.values, command.values
    if state.t:
        axes[0].plot(ts, np.degrees(np.unwrap(sv["theta"])), label=r"$\theta$ (bar in gripper)")
        axes[0].plot(ts, np.degrees(np.unwrap(sv["phi"])), label=r"$\phi$ (bar absolute)")
        if np.isfinite(sv["theta_goal"]).any():
            axes[0].plot(ts, np.degrees(sv["theta_goal"]), ":", color="k",
                         label=r"$\theta$ goal")
        axes[1].plot(ts, sv["energy"], label="$E$")
        axes[1].plot(ts, sv["energy_goal"], "--", label="$E_d$ (goal)")
        axes[2].plot(ts, sv["pivot_acceleration"], label="realised")
        axes[3].plot(ts, sv["normal_force"], label="actual (through the gripper)")
    if command.t:
        axes[2].step(tc, cv["pivot_acceleration"], where="post", label="commanded", alpha=0.8)
        axes[3].step(tc, cv["normal_force"], where="post", label="commanded", alpha=0.8)
    labels = ["angle [deg]", "energy [J]", "pivot accel. [m/s$^2$]", "normal force [N]"]
    titles = ["Bar angles (Fig. 5)", "Energy and goal energy (Fig. 6)",
              "Pivot acceleration (Fig. 7)", "Normal force per jaw (Fig. 8)"]
    for ax, label, title in zip(axes, labels, titles, strict=True):
        ax.set_ylabel(label)
        ax.set_title(title, loc="left", fontsize=10)
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper right", fontsize=8)
        else:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", color="gray")
    axes[-1].set_xlabel("time [s] (sim time from the first message)")
    handles = _shade_phases(axes, tc, cv.get("phase", []), phase_names(view, command_topic))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles),
                   title="controller phase", fontsize=8)
    fig.suptitle(f"{view.path.name}", fontsize=11)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _shade_phases(axes: Any, t: Any, phases: Sequence[float], names: dict[int, str]) -> list[Any]:
    from matplotlib.patches import Patch

    if len(t) == 0:
        return []
    seen: dict[str, str] = {}
    for start, end, phase in phase_spans(list(t), list(phases)):
        name = names.get(phase, f"phase {phase}")
        color = PHASE_COLORS.get(name, f"C{phase % 10}")
        seen.setdefault(name, color)
        for ax in axes:
            ax.axvspan(start, end, color=color, alpha=0.12, linewidth=0)
    return [Patch(facecolor=c, alpha=0.35, label=n) for n, c in seen.items()]


def _default_plot_path(view: BagView) -> Path:
    base = view.path if view.path.is_dir() else view.mcap_path.with_suffix("")
    return base.parent / f"{base.name}.png"


def _plot(args: argparse.Namespace) -> int:
    view = open_bag(args.bag)
    warn_unfinalised(view)
    out = Path(args.output) if args.output else _default_plot_path(view)
    print(f"wrote {plot_bag(view, out, args.state_topic, args.command_topic)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bag plot", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag")
    parser.add_argument("-o", "--output", help="PNG file (default: <bag>.png beside the bag)")
    parser.add_argument("--state-topic", default=STATE_TOPIC)
    parser.add_argument("--command-topic", default=COMMAND_TOPIC)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return guarded(lambda: _plot(args), args.bag)


if __name__ == "__main__":
    sys.exit(main())
