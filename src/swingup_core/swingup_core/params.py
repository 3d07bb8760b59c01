"""Parameter sets as frozen dataclasses, loadable from the ROS parameter YAML in ``config/``.

Pure Python (no rclpy): the same files configure the nodes (``--params-file``) and the
headless library (tests, sweeps, notebooks). Each dataclass field carries its description
(with its SI unit) in ``metadata["doc"]``; nodes declare one ROS parameter per field with
that description (see ``swingup_core.ros_params``), and values are validated by the
dataclass itself, so a node and a notebook refuse the same bad values with the same message.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message says which and why."""


def doc(text: str, **kwargs: Any) -> Any:
    """A dataclass field default with its description (unit included)."""
    return dataclasses.field(metadata={"doc": text}, **kwargs)


def load_yaml(path: str | Path, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` in a ROS parameter file, merged with ``/**``.

    Dotted sub-keys are flattened (``bar: {mass: 1}`` -> ``bar.mass``), as ROS does.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"parameter file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"parameter file {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"parameter file {path} must map node names to ros__parameters")
    merged: dict[str, Any] = {}
    for key in ("/**", node_name, f"/{node_name}"):
        section = data.get(key)
        if section is None:
            continue
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise ConfigError(f"{path}: section {key!r} has no ros__parameters mapping")
        merged.update(_flatten(params))
    return merged


def load_files(paths: list[str | Path], node_name: str) -> dict[str, Any]:
    """Several parameter files in order, later ones overriding earlier ones."""
    merged: dict[str, Any] = {}
    for path in paths:
        merged.update(load_yaml(path, node_name))
    return merged


def _flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def build(cls: type[T], values: dict[str, Any], prefix: str = "", strict: bool = False) -> T:
    """Construct ``cls`` from ``values[prefix + field]``, converting and checking types.

    Missing keys keep the dataclass default. With ``strict``, keys under ``prefix`` that are
    not fields are refused (a typo in a YAML file should not be silently ignored).
    """
    kwargs: dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(cls)}
    for f in dataclasses.fields(cls):
        key = prefix + f.name
        if key in values:
            kwargs[f.name] = _convert(key, values[key], f)
    if strict:
        unknown = sorted(
            k for k in values if k.startswith(prefix) and k[len(prefix):] not in names
        )
        if unknown:
            raise ConfigError(f"unknown parameter(s) {', '.join(unknown)}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix.rstrip('.') or cls.__name__}: {exc}") from None


def _convert(key: str, value: Any, f: dataclasses.Field) -> Any:
    default = f.default if f.default is not dataclasses.MISSING else None
    kind = type(default) if default is not None else None
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"parameter {key} must be true or false, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"parameter {key} must be a number, got {value!r}")
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"parameter {key} must be an integer, got {value!r}")
        return value
    if kind is str and not isinstance(value, str):
        raise ConfigError(f"parameter {key} must be a string, got {value!r}")
    return value


def as_dict(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Flat ``{prefix + field: value}`` of a parameter dataclass."""
    return {prefix + f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def require_positive(obj: Any, *names: str) -> None:
    """Refuse non-finite or non-positive values with the field's name and description."""
    for name in names:
        value = getattr(obj, name)
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def require_non_negative(obj: Any, *names: str) -> None:
    """Refuse non-finite or negative values."""
    for name in names:
        value = getattr(obj, name)
        if not math.isfinite(value) or value < 0.0:
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
