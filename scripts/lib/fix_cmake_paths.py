"""Rewrite the build machine's include paths in the ROS wheels' CMake export files.

The ros-jazzy-* wheels were built on a manylinux image; their installed
``<venv>/share/*/cmake/*.cmake`` files name that image's Python and numpy include
directories, and CMake's generate step refuses non-existent include paths. This points
them at this interpreter's real directories. Idempotent: a second run changes nothing
(see ../shared/notes/ros2-jazzy-from-pip.md, quirk 2).
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

# Any /opt/python/cpXY-cpXY prefix of a manylinux build image.
PY_INCLUDE = re.compile(r"/opt/python/cp\d+-cp\d+/include/python3\.\d+")
NP_INCLUDE = re.compile(
    r"/opt/python/cp\d+-cp\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include"
)


def main() -> int:
    prefix = Path(sys.prefix)
    py_inc = sysconfig.get_paths()["include"]
    np_inc = numpy.get_include()
    changed = 0
    for path in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = path.read_text()
        new = NP_INCLUDE.sub(np_inc, PY_INCLUDE.sub(py_inc, text))
        if new != text:
            path.write_text(new)
            changed += 1
    if changed:
        print(f"setup: rewrote build-machine include paths in {changed} CMake file(s)")
    else:
        print("setup: CMake include paths already point at this interpreter")
    return 0


if __name__ == "__main__":
    sys.exit(main())
