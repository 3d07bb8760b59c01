"""Parameter sets as frozen dataclasses whose defaults live in the YAML of ``config/``.

Pure Python (no rclpy): the same files configure the nodes (``--params-file``) and the
headless library (tests, sweeps, notebooks). One home per value: a dataclass decorated with
:func:`shipped` holds each field's type, description (with its SI unit, in
``metadata["doc"]``) and validation, and takes the field's default from the shipped
parameter file at run time (:func:`config_dir`), so changing a default is one edit of that
file. Nodes declare one ROS parameter per field with that default and description (see
``swingup_core.ros_params``), so a node started with no parameter file runs on the shipped
values, and values are validated by the dataclass itself, so a node and a notebook refuse
the same bad values with the same message.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import sys
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


#: Set to a directory to read every shipped parameter file from there instead.
CONFIG_ENV = "SWINGUP_CONFIG_DIR"
#: Annotation (a string under ``from __future__ import annotations``) -> the value's type.
_KINDS = {"float": float, "int": int, "bool": bool, "str": str}


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message says which and why."""


def doc(text: str, **kwargs: Any) -> Any:
    """A dataclass field with its description (unit included); the default comes from
    :func:`shipped` (or ``default=`` for a class that has no parameter file)."""
    return dataclasses.field(metadata={"doc": text}, **kwargs)


def config_dir(package: str, file: str) -> Path:
    """The directory that holds ``package``'s shipped parameter file ``file``.

    $SWINGUP_CONFIG_DIR if set; else the source tree's ``config/`` (the package imported
    from ``src/<pkg>/<pkg>/``, as in a ``--symlink-install`` workspace); else the install's
    ``<prefix>/share/<pkg>/config`` (imported from
    ``<prefix>/lib/python3.X/site-packages/<pkg>/``), where the package's setup.py puts it.
    """
    if os.environ.get(CONFIG_ENV):
        return Path(os.environ[CONFIG_ENV])
    module = sys.modules.get(package)
    if module is None or getattr(module, "__file__", None) is None:
        raise ConfigError(f"package {package} is not imported: cannot find its config/")
    here = Path(module.__file__).resolve().parent
    candidates = (here.parents[2] / "config", here.parents[3] / "share" / package / "config")
    for candidate in candidates:
        if (candidate / file).is_file():
            return candidate
    tried = ", ".join(map(str, candidates))
    raise ConfigError(f"no {file} of {package} found (tried {tried})")


_cache: dict[Path, tuple[tuple[int, int], dict[str, Any]]] = {}


def shipped_values(package: str, file: str) -> dict[str, Any]:
    """The flat ``/**`` parameters of ``package``'s shipped ``file``, re-read when it changes."""
    path = config_dir(package, file) / file
    try:
        stat = path.stat()
    except OSError:
        raise ConfigError(f"parameter file {path} does not exist") from None
    key = (stat.st_mtime_ns, stat.st_size)
    cached = _cache.get(path)
    if cached is None or cached[0] != key:
        cached = _cache[path] = (key, load_yaml(path, None))
    return cached[1]


def shipped(file: str, prefix: str = "",
            borrowed: dict[str, tuple[str, str, str]] | None = None) -> Any:
    """Class decorator (under ``@dataclass``): each field without a default takes it from
    ``prefix + field`` of the package's shipped parameter ``file``, read when an instance
    is made (so ``Cls()`` is the shipped configuration, and an edited file is seen).

    ``borrowed`` maps a field to ``(package, file, key)`` of *another* package's shipped
    file: a parameter of this class whose default is, by definition, the same number as
    that one (e.g. the controller's model of the simulator's gripper), written once there.

    The value is converted and checked as a node's would be (a wrong type, or a key missing
    from the file, is a :class:`ConfigError` naming the file and key).
    """
    borrowed = borrowed or {}

    def decorate(cls: type[T]) -> type[T]:
        package = cls.__module__.split(".")[0]
        for name in inspect.get_annotations(cls):
            f = cls.__dict__.get(name)
            if not isinstance(f, dataclasses.Field):
                continue
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                home = borrowed.get(name, (package, file, prefix + name))
                f.default_factory = _ShippedDefault(*home, f)
                f.metadata = MappingProxyType({**f.metadata, "shipped": home,
                                               "borrowed": name in borrowed})
        return cls

    return decorate


class _ShippedDefault:
    """The default factory of one field: its value in the shipped file."""

    def __init__(self, package: str, file: str, key: str, f: dataclasses.Field) -> None:
        self.package, self.file, self.key, self.field = package, file, key, f

    def __call__(self) -> Any:
        values = shipped_values(self.package, self.file)
        if self.key not in values:
            raise ConfigError(f"{self.file} of {self.package} has no {self.key} "
                              "(every parameter's default lives there)")
        try:
            return _convert(self.key, values[self.key], self.field)
        except ConfigError as exc:
            raise ConfigError(f"{self.file} of {self.package}: {exc}") from None


def load_yaml(path: str | Path, node_name: str | None) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` in a ROS parameter file, merged with ``/**``
    (``None``: the ``/**`` section only).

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
    names = ("/**",) if node_name is None else ("/**", node_name, f"/{node_name}")
    for key in names:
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


def kind_of(f: dataclasses.Field) -> type | None:
    """The value type of a parameter field (from its annotation, else its default)."""
    if isinstance(f.type, type):
        return f.type
    if f.type in _KINDS:
        return _KINDS[f.type]
    return type(f.default) if f.default not in (dataclasses.MISSING, None) else None


def _convert(key: str, value: Any, f: dataclasses.Field) -> Any:
    kind = kind_of(f)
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
