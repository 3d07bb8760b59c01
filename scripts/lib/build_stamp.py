"""Fingerprint of everything that makes the colcon workspace what it is.

The Python packages are installed with ``--symlink-install`` (develop mode), so editing a
module needs no rebuild; what does need one is a change to a package manifest, setup.py,
setup.cfg, CMakeLists.txt, an interface definition, a resource marker, the set of
config files (their contents are symlinked), or the Python environment. scripts/setup
compares this fingerprint with the one stored after the last successful build.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

BUILD_FILES = {"package.xml", "setup.py", "setup.cfg", "CMakeLists.txt"}


def relevant(root: Path) -> list[Path]:
    files = []
    for path in sorted((root / "src").rglob("*")):
        if not path.is_file() or "__pycache__" in path.parts:
            continue
        interface = path.suffix in {".msg", ".srv", ".action"}
        data = "resource" in path.parts or "launch" in path.parts
        if path.name in BUILD_FILES or interface or data:
            files.append(path)
    files.append(root / "requirements.txt")
    return files


def config_names(root: Path) -> list[str]:
    """Config files are symlinked into install/, so only their set matters, not contents."""
    return sorted(p.name for p in (root / "config").glob("*.yaml"))


def main() -> int:
    root = Path(sys.argv[1])
    digest = hashlib.sha256()
    for path in relevant(root):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    digest.update("\n".join(config_names(root)).encode())
    print(digest.hexdigest())
    return 0


if __name__ == "__main__":
    sys.exit(main())
