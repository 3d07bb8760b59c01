"""The node graph as processes: what the launch file does, for a machine without launch.

How each node starts (package, executable, parameter files, profiles such as
``friction_off``) is the one table ``swingup_bringup.nodes``, which the launch file reads
too; here the files come from the checkout's ``config/``. ``scripts/<node>`` runs one entry
(``graph.py run <node>``), ``scripts/demo`` and the integration tests start several.
Stopping is SIGINT first (nodes finalise what they write, e.g. the recorder's bag), then
SIGTERM, then SIGKILL, per process group, so no child is left behind; and every node gets
SIGTERM from the kernel if the process that started it dies first (:func:`die_with_parent`),
so a killed test run or demo leaves no node running.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config"
try:
    from swingup_bringup.nodes import NODES, PROFILES, graph_nodes, param_args, recorder_profiles
except ImportError:  # the workspace is not sourced: the table's source is enough
    sys.path.insert(0, str(ROOT / "src" / "swingup_bringup"))
    from swingup_bringup.nodes import NODES, PROFILES, graph_nodes, param_args, recorder_profiles

__all__ = ["NODES", "PROFILES", "Graph", "Process", "command", "die_with_parent",
           "graph_nodes", "parent_death_signal", "recorder_profiles", "run_one",
           "stop_process"]

#: prctl option: the signal the kernel sends this process when its parent dies.
_PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL(None, use_errno=True)  # loaded before any fork: a preexec_fn must not


def die_with_parent(sig: int = signal.SIGTERM) -> Callable[[], None]:
    """A ``preexec_fn`` for Popen: the child gets ``sig`` when the process that started it
    dies, however it dies (SIGKILL included), so a node never outlives its test run, demo
    or script. SIGTERM, not SIGKILL: the nodes stop cleanly on it (a bag is finalised).

    Linux's PR_SET_PDEATHSIG fires when the *thread* that forked exits: start nodes from a
    thread that lives as long as they should (the main thread, as everywhere here). The
    setting survives the exec of the node. If the parent died before prctl took effect the
    child is already an orphan: it signals itself.
    """
    return functools.partial(parent_death_signal, sig, os.getpid())


def parent_death_signal(sig: int, parent: int) -> None:
    """Ask the kernel for ``sig`` when this process's parent (pid ``parent``) dies."""
    _LIBC.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    if os.getppid() != parent:
        os.kill(os.getpid(), sig)


def _files(node: str) -> list[str]:
    args: list[str] = []
    for name in NODES[node].files:
        if (CONFIG / name).exists():
            args += ["--params-file", str(CONFIG / name)]
    return args


def _executable(node: str) -> Path:
    spec = NODES[node]
    return ROOT / "install" / spec.package / "lib" / spec.package / spec.executable


def command(node: str, extra: list[str] | None = None, params: list[str] | None = None,
            profiles: tuple[str, ...] | list[str] = (),
            files: list[str] | None = None) -> list[str]:
    """The command line of ``node``: its executable, its parameter files and ``files``
    after them (e.g. ``nodes.true_bar_files``), then the ``profiles``' overrides and
    ``params`` (``name:=value``) as ``-p``, later ones winning."""
    exe = _executable(node)
    if not exe.exists():
        raise FileNotFoundError(f"{exe} is missing: run scripts/setup")
    ros_args = ["--ros-args", *_files(node)]
    for file in files or []:
        ros_args += ["--params-file", file]
    for override in [*param_args(node, profiles), *(params or [])]:
        ros_args += ["-p", override]
    return [str(exe), *(extra or []), *ros_args]


@dataclass
class Process:
    name: str
    proc: subprocess.Popen
    log_path: Path | None = None

    def alive(self) -> bool:
        return self.proc.poll() is None


@dataclass
class Graph:
    """Node processes started together and stopped together."""

    log_dir: Path | None = None
    env: dict[str, str] = field(default_factory=lambda: dict(os.environ))
    processes: list[Process] = field(default_factory=list)

    def start(self, node: str, params: list[str] | None = None, name: str | None = None,
              profiles: tuple[str, ...] | list[str] = (),
              files: list[str] | None = None) -> Process:
        """Start ``node`` (a :data:`NODES` entry) with ``profiles``, ``-p params`` and the
        extra parameter ``files`` after its own."""
        name = name or node
        log = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log = self.log_dir / f"{name}.log"
        out = open(log, "w") if log else subprocess.DEVNULL  # noqa: SIM115
        proc = subprocess.Popen(command(node, params=params, profiles=profiles, files=files),
                                cwd=ROOT,
                                env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=die_with_parent())
        process = Process(name, proc, log)
        self.processes.append(process)
        return process

    def stop(self, grace: float = 10.0) -> dict[str, int]:
        """Stop every process (last started first); returns each one's exit code."""
        codes: dict[str, int] = {}
        for process in reversed(self.processes):
            codes[process.name] = stop_process(process.proc, grace)
        self.processes.clear()
        return codes

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()


def stop_process(proc: subprocess.Popen, grace: float = 10.0) -> int:
    """SIGINT, then SIGTERM, then SIGKILL to the process group, each after ``grace`` s."""
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        if proc.poll() is not None:
            break
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(wait)
    # The leader may be gone while a child of its group lives on: sweep the group.
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    return proc.wait()


def run_one(node: str, argv: list[str]) -> int:
    """``scripts/<node>``: replace this process with the node (as ``ros2 run`` would), with
    its parameter files first so that the user's own ``-p``/``--params-file`` win.

    Arguments before a ``--ros-args`` go to the node as they are; with no ``--ros-args``
    every argument is a ROS argument (``scripts/controller -p controller.law:=paper``).
    """
    exe = _executable(node)
    if not exe.exists():
        print(f"{node}: {exe} is missing: run scripts/setup", file=sys.stderr)
        return 1
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        args = [str(exe), *argv[:i + 1], *_files(node), *argv[i + 1:]]
    else:
        args = [str(exe), "--ros-args", *_files(node), *argv]
    parent_death_signal(signal.SIGTERM, os.getppid())  # the node ends with the script's caller
    os.execv(args[0], args)
    return 0  # not reached


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "run" and sys.argv[2] in NODES:
        sys.exit(run_one(sys.argv[2], sys.argv[3:]))
    print(f"usage: graph.py run {{{','.join(NODES)}}} [node args]", file=sys.stderr)
    sys.exit(2)
