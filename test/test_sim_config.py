"""Simulator configuration: the YAML files, validation with clear messages (library side).

The node side (a bad value makes the node exit non-zero with one line) is in
test_sim_node.py.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from swingup_core.bar import BarParams
from swingup_core.params import ConfigError
from swingup_sim.config import default_files, load_config
from swingup_sim.simulator import SimConfig

ROOT = Path(__file__).resolve().parents[1]


def test_the_default_files_are_the_shipped_ones() -> None:
    assert [p.resolve() for p in default_files()] == [ROOT / "config" / "bar.yaml",
                                                      ROOT / "config" / "sim.yaml"]


def test_every_setting_is_documented_with_a_unit() -> None:
    for cls in (SimConfig, BarParams):
        for f in dataclasses.fields(cls):
            text = f.metadata.get("doc", "")
            assert text, f"{cls.__name__}.{f.name} has no description"
            assert "," in text or f.type == "bool", f"{f.name}: no unit in {text!r}"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"physics_dt": 0.0}, "physics_dt must be a finite number > 0, got 0.0"),
        ({"control_dt": -1e-3}, "control_dt must be a finite number > 0"),
        ({"control_dt": 1.5e-4}, "must be a whole multiple of physics_dt"),
        ({"max_normal_force": 0.0}, "max_normal_force must be a finite number > 0"),
        ({"karnopp_epsilon": -1.0}, "karnopp_epsilon must be a finite number >= 0"),
    ],
)
def test_bad_simulator_settings_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SimConfig(**kwargs)


def test_negative_mass_is_refused() -> None:
    with pytest.raises(ValueError, match=r"mass must be a finite number > 0, got -0\.1"):
        BarParams(mass=-0.1)


def _write(tmp: Path, bar: str, sim: str) -> list[Path]:
    (tmp / "bar.yaml").write_text(f"/**:\n  ros__parameters:\n    bar:\n{bar}")
    (tmp / "sim.yaml").write_text(f"/**:\n  ros__parameters:\n    sim:\n{sim}")
    return [tmp / "bar.yaml", tmp / "sim.yaml"]


@pytest.mark.parametrize(
    ("bar", "sim", "message"),
    [
        ("      mass: -0.171\n", "      physics_dt: 1.0e-4\n",
         r"bar: mass must be a finite number > 0, got -0.171"),
        ("      mass: 0.171\n", "      physics_dt: 0.0\n",
         r"sim: physics_dt must be a finite number > 0, got 0.0"),
        ("      mass: 0.171\n", "      phyiscs_dt: 1.0e-4\n",
         r"unknown parameter\(s\) sim.phyiscs_dt"),
        ("      mass: heavy\n", "      physics_dt: 1.0e-4\n", r"bar.mass must be a number"),
    ],
)
def test_bad_files_are_refused_with_the_key_and_reason(
    tmp_path: Path, bar: str, sim: str, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        load_config(_write(tmp_path, bar, sim))


def test_a_later_file_overrides(tmp_path: Path) -> None:
    files = _write(tmp_path, "      mass: 0.2\n", "      friction_enabled: false\n")
    override = tmp_path / "override.yaml"
    override.write_text("simulator:\n  ros__parameters:\n    sim:\n      physics_dt: 5.0e-5\n")
    bar, sim = load_config([*files, override])
    assert bar.mass == 0.2 and not sim.friction_enabled and sim.physics_dt == 5e-5
    assert sim.substeps == 20
