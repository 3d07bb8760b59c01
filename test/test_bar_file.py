"""The bar file loader (``swingup_core.bar.load_bar_file``): a true bar in bar.yaml's format."""

from __future__ import annotations

from pathlib import Path

import pytest

from swingup_core.bar import BarParams, load_bar_file
from swingup_core.params import ConfigError, config_dir


def _write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "true_bar.yaml"
    path.write_text("/**:\n  ros__parameters:\n    bar:\n" + body)
    return path


def test_the_shipped_file_is_the_shipped_bar() -> None:
    shipped = config_dir("swingup_core", "bar.yaml") / "bar.yaml"
    assert load_bar_file(shipped) == BarParams()


def test_a_file_that_differs_gives_its_values_and_keeps_the_rest(tmp_path: Path) -> None:
    bar = load_bar_file(_write(tmp_path, "      mass: 0.2052\n      nu: 0.003\n"
                                         "      gamma: 0.0036\n"))
    assert (bar.mass, bar.nu, bar.gamma) == (0.2052, 0.003, 0.0036)
    assert bar.com_offset == BarParams().com_offset  # not in the file: bar.yaml's


@pytest.mark.parametrize("body, words", [
    ("      mas: 0.2\n", "bar.mas"),
    ("      mass: heavy\n", "bar.mass"),
    ("      mass: -0.2\n", "mass"),
    ("      nu: 0.01\n", "gamma"),  # gamma stays 0.0018 < nu
])
def test_a_bad_file_is_refused_naming_file_and_key(tmp_path: Path, body: str,
                                                   words: str) -> None:
    path = _write(tmp_path, body)
    with pytest.raises(ConfigError, match=words) as info:
        load_bar_file(path)
    assert str(path) in str(info.value)
