"""The node graph as processes: what a launch file would do, for a machine without launch.

One table says how each node starts (the installed executable, as ``ros2 run`` finds it,
plus its parameter files); ``scripts/<node>`` runs one entry, ``scripts/demo`` and the
integration tests start several. Stopping is SIGINT first (nodes finalise what they
write, e.g. the recorder's bag), then SIGTERM, then SIGKILL, per process group, so no
child is left behind.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config"


def _params(*names: str) -> list[str]:
    args: list[str] = []
    for name in names:
        args += ["--params-file", str(CONFIG / name)]
    return args


#: node -> (package, executable, parameter files)
NODES: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "simulator": ("swingup_sim", "simulator", ("bar.yaml", "sim.yaml", "imperfections.yaml")),
    "controller": ("swingup_controller", "controller", ("bar.yaml", "controller.yaml")),
    "supervisor": ("swingup_supervisor", "supervisor",
                   ("bar.yaml", "sim.yaml", "controller.yaml", "supervisor.yaml")),
    "bag_recorder": ("mcap_recorder", "bag_recorder", ("recorder.yaml",)),
}


def command(node: str, extra: list[str] | None = None, params: list[str] | None = None
            ) -> list[str]:
    """The command line of ``node``: its executable, its parameter files, ``-p`` overrides."""
    package, executable, files = NODES[node]
    exe = ROOT / "install" / package / "lib" / package / executable
    if not exe.exists():
        raise FileNotFoundError(f"{exe} is missing: run scripts/setup")
    ros_args = ["--ros-args", *_params(*[f for f in files if (CONFIG / f).exists()])]
    for override in params or []:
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

    def start(self, node: str, params: list[str] | None = None, name: str | None = None
              ) -> Process:
        name = name or node
        log = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log = self.log_dir / f"{name}.log"
        out = open(log, "w") if log else subprocess.DEVNULL  # noqa: SIM115
        proc = subprocess.Popen(command(node, params=params), cwd=ROOT, env=self.env,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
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
    """``scripts/<node>``: replace this process with the node (as ``ros2 run`` would)."""
    package, executable, files = NODES[node]
    exe = ROOT / "install" / package / "lib" / package / executable
    if not exe.exists():
        print(f"{node}: {exe} is missing: run scripts/setup", file=sys.stderr)
        return 1
    args = [str(exe), *argv]
    # Parameter files go first so that the user's own --ros-args overrides win.
    files = _params(*[f for f in files if (CONFIG / f).exists()])
    if "--ros-args" in args:
        i = args.index("--ros-args")
        args[i + 1:i + 1] = files
    else:
        args += ["--ros-args", *files]
    os.execv(args[0], args)
    return 0  # not reached


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "run" and sys.argv[2] in NODES:
        sys.exit(run_one(sys.argv[2], sys.argv[3:]))
    print(f"usage: graph.py run {{{','.join(NODES)}}} [node args]", file=sys.stderr)
    sys.exit(2)
