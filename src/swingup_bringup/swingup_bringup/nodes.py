"""How each node of the graph starts: the one table the launch file and ``scripts/`` read.

Pure Python (no launch, no rclpy): ``launch/swingup.launch.py`` turns it into launch_ros
``Node`` actions (parameter files from each owner's ``share/<pkg>/config``), and
``scripts/lib/graph.py`` into command lines (parameter files from the checkout's
``config/``). Both apply the same profiles, so ``ros2 launch ... friction:=false``,
``scripts/demo --friction off`` and the tests' frictionless graph mean the same thing, and
``ros2 launch ... ideal_arm:=true`` and ``scripts/demo --ideal-arm`` too, and
``ideal_gripper:=true`` and ``scripts/demo --ideal-gripper``, and ``recorder:=dds`` and
``scripts/demo --recorder dds``, and ``true_bar:=FILE`` and
``scripts/demo --true-bar FILE`` (:func:`true_bar_files`).

Recording (issue 14): by default the simulator hosts the bag recorder
(``record_in_process``, config/sim.yaml), so the graph has no ``bag_recorder`` process and
its 1 kHz topics reach the bag without a DDS reader. :func:`graph_nodes` is the list a
graph starts for each way of recording (:data:`RECORDERS`), :func:`recorder_profiles` the
profiles that go with it: ``dds`` keeps the stand-alone recorder, a DDS reader of every
topic, for comparison; ``off`` records nothing.

A node started with no parameter file at all runs on the same values (every parameter is
declared with its default from the shipped file, ``swingup_core.params.shipped``); the files
are passed so that an edited copy, or the checkout's ``config/`` over an older install, wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swingup_core.bar import BarParams
from swingup_core.params import ConfigError, build, config_dir, load_files

#: Parameter file -> the package that owns and installs it (``share/<pkg>/config``).
CONFIG_OWNER: dict[str, str] = {
    "bar.yaml": "swingup_core",
    "sim.yaml": "swingup_sim",
    "imperfections.yaml": "swingup_sim",
    "controller.yaml": "swingup_controller",
    "identification.yaml": "swingup_controller",
    "supervisor.yaml": "swingup_supervisor",
    "recorder.yaml": "mcap_recorder",
}


@dataclass(frozen=True)
class NodeSpec:
    """One node: ``ros2 run <package> <executable>`` with ``files`` in this order."""

    package: str
    executable: str
    files: tuple[str, ...]


#: node name -> how it starts; the launch file starts them in this order.
NODES: dict[str, NodeSpec] = {
    "simulator": NodeSpec("swingup_sim", "simulator",
                          ("bar.yaml", "sim.yaml", "imperfections.yaml")),
    "controller": NodeSpec("swingup_controller", "controller",
                           ("bar.yaml", "controller.yaml", "identification.yaml")),
    "bag_recorder": NodeSpec("mcap_recorder", "bag_recorder", ("recorder.yaml",)),
    "supervisor": NodeSpec("swingup_supervisor", "supervisor", ("supervisor.yaml",)),
}

#: profile -> node -> parameter overrides, applied after the files.
PROFILES: dict[str, dict[str, dict[str, Any]]] = {
    # The paper's eq. (15) assumption on both sides: the simulator drags nothing on a
    # slipping bar, and the controller runs the bare law (18), since the friction
    # compensation and the bleed need friction to act on (with the compensated law the
    # README's first case aborts at the edge of the arm's reach). No identification either:
    # the probe fits nu > 0 (BarParams), and a bar without friction has none to find.
    "friction_off": {
        "simulator": {"sim.friction_enabled": False},
        "controller": {"controller.law": "paper", "controller.identify": False},
    },
    # The paper's ideal arm (Section III-A) on both sides: the simulator enforces none of
    # the UR5's URDF limits (no torque saturation, no protective stop) and the controller
    # runs today's law and planner, which do not keep within them (the paper's case
    # catches at ~0.33 s, with 3.1x the elbow's speed limit).
    "ideal_arm": {
        "simulator": {"sim.limits": "none"},
        "controller": {"controller.arm_limits": "none"},
    },
    # The paper's gripper (its force changes at once) on both sides: the simulator's
    # gripper is an ideal force source, and the controller plans for none (no lag, no
    # delay: line 9's eq. 11 force and line 11's clamp at the goal, as printed).
    "ideal_gripper": {
        "simulator": {"sim.gripper": "ideal"},
        "controller": {"controller.gripper_tau_s": 0.0, "controller.gripper_delay_s": 0.0},
    },
    # Free-running (issue 14): the simulator steps in real time and holds the last command
    # (a robot driver); the controller answers the newest state, behind the EKF that
    # predicts over its measured latency and through skipped steps. A gap of up to 25
    # periods is late, not lost (a 38 ms stall at 500 Hz was seen on a loaded 2-core VM);
    # the grip keeps 20 % more margin, since the gripper's command also acts late (1.0
    # slipped the bar in one of four seeded runs, test/test_ctrl_free_running.py).
    "free_running": {
        "simulator": {"lockstep": False},
        "controller": {"controller.free_running": True, "controller.estimator": "ekf",
                       "controller.lost_state_periods": 25.0, "controller.grip_margin": 1.2},
    },
    # The stand-alone bag_recorder records (a process of its own, a DDS reader of every
    # topic): the simulator must not host one too (the two nodes' names would clash).
    "recorder_dds": {"simulator": {"record_in_process": False}},
    # Nothing records: the simulator hosts no recorder (no serialising for one per step).
    "recorder_off": {"simulator": {"record_in_process": False}},
}

#: How the graph records -> the profiles that say so (the launch file's ``recorder``,
#: ``scripts/demo --recorder``). The first is the default: the simulator hosts the recorder.
RECORDERS: dict[str, tuple[str, ...]] = {
    "in_process": (),
    "dds": ("recorder_dds",),
    "off": ("recorder_off",),
}
#: The node that only the ``dds`` way of recording starts.
DDS_RECORDER = "bag_recorder"


#: Each node's parameter for the control period (one lockstep step, s). The two must agree
#: (a controller on another period than the simulator's states sees them as lost), so they
#: are set together: :func:`rate_overrides`. Their defaults stay in the owners' files.
CONTROL_PERIOD: dict[str, str] = {"simulator": "sim.control_dt",
                                  "controller": "controller.control_period_s"}


def rate_overrides(node: str, control_dt: float | str | None) -> dict[str, Any]:
    """``node``'s override for one control period of ``control_dt`` s for the whole graph
    (the launch file's ``control_dt``, ``scripts/demo --control-dt``): 0.002 is a UR5
    e-Series' 500 Hz, 0.008 a CB3's 125 Hz. ``None`` or ``""``: the shipped files' period."""
    if control_dt is None or str(control_dt).strip() == "":
        return {}
    value = float(control_dt)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt!r}")
    name = CONTROL_PERIOD.get(node)
    return {name: value} if name else {}


def overrides(node: str, profiles: tuple[str, ...] | list[str] = ()) -> dict[str, Any]:
    """The parameter overrides of ``node`` under ``profiles`` (later profiles win)."""
    unknown = [p for p in profiles if p not in PROFILES]
    if unknown:
        raise ValueError(f"unknown profile(s) {', '.join(unknown)}; known: "
                         f"{', '.join(PROFILES)}")
    merged: dict[str, Any] = {}
    for profile in profiles:
        merged.update(PROFILES[profile].get(node, {}))
    return merged


def friction_profiles(friction: bool | str) -> tuple[str, ...]:
    """The profiles of the launch file's ``friction`` argument (``true``/``false``) and of
    ``scripts/demo --friction on|off``."""
    text = str(friction).strip().lower()
    if text in ("true", "on", "1"):
        return ()
    if text in ("false", "off", "0"):
        return ("friction_off",)
    raise ValueError(f"friction must be true or false, got {friction!r}")


def _switch(name: str, value: bool | str) -> tuple[str, ...]:
    """The profile ``name`` if the launch argument (``true``/``false``) or flag is on."""
    text = str(value).strip().lower()
    if text in ("false", "off", "0", ""):
        return ()
    if text in ("true", "on", "1"):
        return (name,)
    raise ValueError(f"{name} must be true or false, got {value!r}")


def arm_profiles(ideal_arm: bool | str) -> tuple[str, ...]:
    """The profiles of the launch file's ``ideal_arm`` argument (``true``/``false``) and of
    ``scripts/demo --ideal-arm``: ``ideal_arm`` or none (the UR5 with its URDF limits)."""
    return _switch("ideal_arm", ideal_arm)


def gripper_profiles(ideal_gripper: bool | str) -> tuple[str, ...]:
    """The profiles of the launch file's ``ideal_gripper`` argument and of ``scripts/demo
    --ideal-gripper``: ``ideal_gripper`` or none (the gripper as an actuator)."""
    return _switch("ideal_gripper", ideal_gripper)


def _recorder(recorder: str) -> str:
    text = str(recorder).strip().lower() or next(iter(RECORDERS))
    if text not in RECORDERS:
        raise ValueError(f"recorder must be one of {', '.join(RECORDERS)}, got {recorder!r}")
    return text


def recorder_profiles(recorder: str) -> tuple[str, ...]:
    """The profiles of the launch file's ``recorder`` argument and of ``scripts/demo
    --recorder`` (:data:`RECORDERS`; empty: the default, ``in_process``)."""
    return RECORDERS[_recorder(recorder)]


def graph_nodes(recorder: str = "in_process") -> list[str]:
    """The :data:`NODES` a graph recording as ``recorder`` starts, in the table's order:
    the stand-alone ``bag_recorder`` with ``dds`` only (else the simulator hosts the
    recorder, or nothing records)."""
    dds = _recorder(recorder) == "dds"
    return [name for name in NODES if name != DDS_RECORDER or dds]


def free_running_profiles(free_running: bool | str) -> tuple[str, ...]:
    """The profiles of the launch file's ``free_running`` argument and of ``scripts/demo
    --free-running``: ``free_running`` or none (lockstep)."""
    return _switch("free_running", free_running)


#: The node that plays the world: the only one a true-bar file reaches (the controller and
#: the supervisor keep bar.yaml, the bar as the user believes it).
TRUE_BAR_NODE = "simulator"


def check_true_bar(path: str | Path) -> Path:
    """The absolute path of a true-bar file, checked: a ROS parameter file (bar.yaml's
    layout) of ``bar.*`` keys only, each a BarParams field, floats with a decimal point (a
    double parameter refuses an integer literal), and with bar.yaml's values for the rest a
    valid bar (m, I, l, nu, gamma, mu, g > 0, gamma >= nu). Raises ConfigError (a
    ValueError) saying what is wrong, so a bad file stops the command before any node
    starts instead of crashing the simulator."""
    file = Path(path).expanduser().resolve()
    given = load_files([file], TRUE_BAR_NODE)
    if not given:
        raise ConfigError(f"true bar {file}: no parameters (expected bar.mass, ... under "
                          "/**: ros__parameters:, as config/bar.yaml)")
    other = sorted(k for k in given if not k.startswith("bar."))
    if other:
        raise ConfigError(f"true bar {file}: only bar.* parameters belong in it, got "
                          f"{', '.join(other)}")
    integers = sorted(k for k, v in given.items() if isinstance(v, int)
                      and not isinstance(v, bool))
    if integers:
        raise ConfigError(f"true bar {file}: {', '.join(integers)} must be written with a "
                          "decimal point (ROS refuses an integer for a double parameter)")
    shipped = config_dir("swingup_core", "bar.yaml") / "bar.yaml"
    try:
        build(BarParams, load_files([shipped, file], TRUE_BAR_NODE), "bar.", strict=True)
    except ConfigError as exc:
        raise ConfigError(f"true bar {file}: {exc}") from None
    return file


def true_bar_files(node: str, path: str | Path | None) -> list[str]:
    """The parameter files ``node`` gets after its own for ``scripts/demo --true-bar FILE``
    and the launch file's ``true_bar:=FILE`` (empty or None: none): the checked FILE for the
    simulator, whose bar it overrides (later files win), nothing for the other nodes."""
    if path is None or str(path).strip() == "":
        return []
    file = check_true_bar(str(path).strip())
    return [str(file)] if node == TRUE_BAR_NODE else []


def ros_value(value: Any) -> str:
    """``value`` as the right-hand side of a ``-p name:=value`` (YAML: true, not True)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def param_args(node: str, profiles: tuple[str, ...] | list[str] = ()) -> list[str]:
    """``["name:=value", ...]`` of ``node``'s profile overrides, for ``-p``."""
    return [f"{name}:={ros_value(value)}" for name, value in overrides(node, profiles).items()]
