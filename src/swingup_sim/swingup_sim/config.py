"""Load the simulator's parameters from the ROS parameter files in ``config/`` (no rclpy).

The same files configure the ``simulator`` node (``--params-file config/bar.yaml
--params-file config/sim.yaml``) and headless use (tests, sweeps): ``bar.yaml`` holds the
bar's ``BarParams`` under the ``/**`` wildcard as ``bar.<field>`` (so the controller node
reads the very same values), ``sim.yaml`` holds ``SimConfig`` for the node ``simulator`` as
``sim.<field>``, next to the node's own settings (``lockstep`` etc., read by the node only).
Unknown ``bar.*`` / ``sim.*`` keys are refused, so a typo in a file is not silently ignored.
"""

from __future__ import annotations

import os
from pathlib import Path

from swingup_core.bar import BarParams
from swingup_core.params import ConfigError, build, load_files
from swingup_sim.simulator import SimConfig

NODE_NAME = "simulator"
BAR_PREFIX = "bar."
SIM_PREFIX = "sim."
#: Set to a directory to read ``bar.yaml`` and ``sim.yaml`` from there instead.
CONFIG_ENV = "SWINGUP_CONFIG_DIR"


def config_dir() -> Path:
    """The ``config/`` directory: $SWINGUP_CONFIG_DIR, the source tree, or the install's share.

    In the source tree (and a ``--symlink-install`` workspace) this module sits at
    ``src/swingup_sim/swingup_sim/``; in a plain install at
    ``<prefix>/lib/python3.X/site-packages/swingup_sim/`` with the files installed to
    ``<prefix>/share/swingup_sim/config``.
    """
    if os.environ.get(CONFIG_ENV):
        return Path(os.environ[CONFIG_ENV])
    here = Path(__file__).resolve()
    candidates = (here.parents[3] / "config", here.parents[4] / "share" / "swingup_sim" / "config")
    for candidate in candidates:
        if (candidate / "sim.yaml").is_file():
            return candidate
    tried = ", ".join(map(str, candidates))
    raise ConfigError(f"no config directory with sim.yaml found (tried {tried})")


def default_files() -> list[Path]:
    """``bar.yaml`` then ``sim.yaml`` from :func:`config_dir`."""
    root = config_dir()
    return [root / "bar.yaml", root / "sim.yaml"]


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
