"""Load the simulator's parameters from the ROS parameter files in ``config/`` (no rclpy).

The same files configure the ``simulator`` node (``--params-file config/bar.yaml
--params-file config/sim.yaml``) and headless use (tests, sweeps): ``bar.yaml`` holds the
bar's ``BarParams`` under the ``/**`` wildcard as ``bar.<field>`` (so the controller node
reads the very same values), ``sim.yaml`` holds ``SimConfig`` for the node ``simulator`` as
``sim.<field>``, next to the node's own settings (``lockstep`` etc., read by the node only).
Unknown ``bar.*`` / ``sim.*`` keys are refused, so a typo in a file is not silently ignored.
"""

from __future__ import annotations

from pathlib import Path

from swingup_core.bar import BarParams
from swingup_core.params import CONFIG_ENV, ConfigError, build, load_files
from swingup_core.params import config_dir as package_config_dir
from swingup_sim.simulator import SimConfig

NODE_NAME = "simulator"
BAR_PREFIX = "bar."
SIM_PREFIX = "sim."
__all__ = ["CONFIG_ENV", "ConfigError", "config_dir", "default_files", "load_config"]


def config_dir() -> Path:
    """The directory of ``sim.yaml``: $SWINGUP_CONFIG_DIR, the source tree's ``config/``, or
    the install's ``share/swingup_sim/config`` (:func:`swingup_core.params.config_dir`)."""
    return package_config_dir("swingup_sim", "sim.yaml")


def default_files() -> list[Path]:
    """The shipped ``bar.yaml`` (swingup_core's) then ``sim.yaml`` (swingup_sim's)."""
    return [package_config_dir("swingup_core", "bar.yaml") / "bar.yaml",
            config_dir() / "sim.yaml"]


def load_config(
    paths: list[str | Path] | None = None, node_name: str = NODE_NAME
) -> tuple[BarParams, SimConfig]:
    """``(BarParams, SimConfig)`` from parameter files (later files override earlier ones).

    Raises :class:`~swingup_core.params.ConfigError` naming the file, key and reason.
    """
    values = load_files(list(paths) if paths is not None else default_files(), node_name)
    bar = build(BarParams, values, BAR_PREFIX, strict=True)
    sim = build(SimConfig, values, SIM_PREFIX, strict=True)
    return bar, sim
