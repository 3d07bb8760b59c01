"""Command-line ``-p`` overrides that rcl drops without a word (generic rclpy plumbing).

rcl silently keeps a parameter file's value when a ``-p name:=value`` on the same command
line has another type (``-p queue_depth:=abc`` left the file's 10000).
:func:`check_overrides_applied` compares each override with what the node holds and says
which one was lost. Nothing here
knows of any robot: any node may import it (``swingup_core.ros_params`` has the same check
for the swingup nodes and can import it from here).
"""

from __future__ import annotations

from typing import Any


class OverrideError(ValueError):
    """A ``-p`` value did not reach the node; the message names the parameter and why."""


def command_line_overrides(argv: list[str]) -> list[tuple[str, str]]:
    """``(name, value)`` of every ``-p``/``--param name:=value`` inside ``--ros-args``."""
    found, inside, i = [], False, 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in ("-p", "--param") and i + 1 < len(argv):
            name, sep, value = argv[i + 1].partition(":=")
            if sep:
                found.append((name, value))
            i += 1
        i += 1
    return found


def check_overrides_applied(node: Any, argv: list[str]) -> None:
    """:class:`OverrideError` if a command-line ``-p`` value of ``node`` did not reach it."""
    import yaml

    for name, text in command_line_overrides(argv):
        target, _, param = name.rpartition(":")
        if target and target.lstrip("/") != node.get_name():
            continue  # meant for another node
        if not node.has_parameter(param):
            continue  # unknown names are each node's own business
        try:
            wanted = yaml.safe_load(text)
        except yaml.YAMLError:
            continue  # rcl refuses what it cannot parse, with its own message
        have = node.get_parameter(param).value
        have = list(have) if isinstance(have, (list, tuple)) or hasattr(have, "tolist") else have
        if wanted == have or text == str(have):
            continue
        raise OverrideError(
            f"parameter {param}: the command line gives {text!r} but the node holds "
            f"{have!r} (a value of another type than the parameter file's is dropped); "
            f"give a value of type {type(have).__name__}")
