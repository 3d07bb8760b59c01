"""The bag package is generic: it imports no module of the robot's packages (issue 16)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from conftest import ROOT

BAG_PACKAGE = ROOT / "src" / "mcap_recorder" / "mcap_recorder"


def imported_modules(path: Path) -> set[str]:
    """Every module an ``import`` or ``from ... import`` of ``path`` names (absolute only)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text("utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
    return found


def test_no_source_file_of_the_bag_package_imports_swingup() -> None:
    offenders = {path.name: sorted(m for m in imported_modules(path) if m.startswith("swingup"))
                 for path in sorted(BAG_PACKAGE.glob("*.py"))}
    assert {name: mods for name, mods in offenders.items() if mods} == {}


def test_loading_the_bag_package_loads_nothing_of_swingup() -> None:
    code = ("import sys, mcap_recorder.writer, mcap_recorder.cli, mcap_recorder.recorder_node; "
            "print(sorted(m for m in sys.modules if m.startswith('swingup')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
