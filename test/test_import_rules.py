"""The packages' import rules (issue 16), read from the source tree with ``ast``.

Every ``import`` of every ``.py`` under ``src/`` counts, also those inside functions (a
lazy import is still a dependency), and a module's imports are followed through the tree's
own modules: a pure module that imports a module that imports rclpy is not pure.

- the generic bag package ``mcap_recorder`` imports no swingup module;
- the simulator ``swingup_sim`` imports no controller, supervisor or studies module;
- the controller ``swingup_controller`` imports no supervisor or studies module;
- the pure modules (the model, the simulator's library, Algorithm 1 and the planner, the
  headless studies) import no rclpy.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every Python module of the source tree's packages."""
    modules: dict[str, Path] = {}
    for path in SRC.rglob("*.py"):
        parts = path.relative_to(SRC).with_suffix("").parts
        # src/<ament package>/<python package>/...: the module name starts at the second.
        if len(parts) < 3 or "launch" in parts or "test" in parts:
            continue
        name = ".".join(parts[1:])
        modules[name.removesuffix(".__init__")] = path
    return modules


MODULES = _module_files()


def _imports_of(name: str) -> set[str]:
    """Modules ``name``'s source imports (absolute names; ``from a import b`` gives ``a.b``
    when that is a module of the tree, else ``a``)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                full = f"{base}.{alias.name}"
                found.add(full if full in MODULES else base)
    return found


@functools.cache
def _closure(name: str) -> dict[str, tuple[str, ...]]:
    """Every module ``name`` reaches, with the chain of imports that gets there."""
    chains: dict[str, tuple[str, ...]] = {}
    todo = [(name, (name,))]
    while todo:
        current, chain = todo.pop()
        for imported in sorted(_imports_of(current)):
            if imported in chains or imported == name:
                continue
            chains[imported] = (*chain, imported)
            if imported in MODULES:
                todo.append((imported, chains[imported]))
    return chains


def _violations(modules: list[str], forbidden: tuple[str, ...]) -> list[str]:
    """``a -> b -> c`` for each module that reaches a forbidden top-level package."""
    out = []
    for name in modules:
        for target, chain in _closure(name).items():
            if target.split(".")[0] in forbidden:
                out.append(" -> ".join(chain))
                break
    return out


def _package(top: str) -> list[str]:
    return sorted(m for m in MODULES if m.split(".")[0] == top)


SWINGUP = tuple(sorted({m.split(".")[0] for m in MODULES if m.startswith("swingup_")}))
PURE = sorted(
    [f"swingup_core.{m}" for m in ("bar", "friction", "arm", "params")]
    + [f"swingup_sim.{m}" for m in ("simulator", "imperfections", "config")]
    + [m for m in _package("swingup_controller")
       if not m.endswith(("_node", ".ros_params")) and m != "swingup_controller"]
    + [f"swingup_studies.{m}" for m in ("headless", "sweep", "robustness")]
)


def test_the_tree_is_read():
    """The walk finds the packages and the modules the rules name (a renamed module must not
    make a rule pass by checking nothing)."""
    assert {"mcap_recorder", "swingup_core", "swingup_sim", "swingup_controller",
            "swingup_supervisor", "swingup_studies"} <= {m.split(".")[0] for m in MODULES}
    assert all(m in MODULES for m in PURE), sorted(set(PURE) - set(MODULES))
    assert "rclpy" in _closure("swingup_sim.simulator_node")  # the walk sees imports at all
    assert "swingup_controller.algorithm" in _closure("swingup_studies.headless")


def test_the_bag_package_imports_no_swingup_module():
    assert _violations(_package("mcap_recorder"), SWINGUP) == []


def test_the_simulator_imports_no_controller_supervisor_or_studies_module():
    forbidden = ("swingup_controller", "swingup_supervisor", "swingup_studies")
    assert _violations(_package("swingup_sim"), forbidden) == []


def test_the_controller_imports_no_supervisor_or_studies_module():
    forbidden = ("swingup_supervisor", "swingup_studies")
    assert _violations(_package("swingup_controller"), forbidden) == []


def test_the_pure_modules_import_no_rclpy():
    assert _violations(PURE, ("rclpy",)) == []
