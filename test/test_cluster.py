"""The studies on Dask distributed (swingup_studies.cluster, issue 17).

The same CSV wherever the tasks ran (this process, the process pool, a LocalCluster of 1
or 2 workers, a cluster of `dask scheduler` / `dask worker` processes); a worker killed
mid-study has its tasks rerun on the other and every pair is there exactly once; bad input
(an unreachable scheduler, a worker with another version of the project, a task that
raises) ends the study with one line and a non-zero exit. Every Dask process of these
tests listens on loopback only, and is stopped by the test that started it.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swingup_studies import cluster, sweep

ROOT = Path(__file__).resolve().parents[1]
DASK = str(Path(sys.executable).with_name("dask"))


def _run(script: str, *args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / "scripts" / script), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, check=False)


def _sweep(out: Path, *args: str) -> bytes:
    """A sweep's CSV (bytes) after a run that must succeed."""
    done = _run("sweep", "--out", str(out), *args)
    assert done.returncode == 0, done.stderr
    return (out / "sweep.csv").read_bytes()


@pytest.fixture(scope="module")
def quick_reference(tmp_path_factory) -> bytes:
    """The quick sweep's CSV, run in this process (--jobs 1: no Dask)."""
    return _sweep(tmp_path_factory.mktemp("reference"), "--quick", "--jobs", "1")


EXECUTORS = {
    "pool of 2 processes": ("--executor", "processes", "--jobs", "2"),
    "LocalCluster, 1 worker": ("--executor", "dask", "--jobs", "1"),
    "LocalCluster, 2 workers": ("--jobs", "2"),
}


def test_the_quick_sweep_is_byte_identical_wherever_it_ran(tmp_path, quick_reference):
    rows = list(csv.DictReader(io.StringIO(quick_reference.decode())))
    assert len(rows) == 16
    for name, args in EXECUTORS.items():
        assert _sweep(tmp_path / name.replace(" ", "_"), "--quick", *args) == \
            quick_reference, name


@pytest.mark.slow
def test_the_30_deg_sweep_is_byte_identical_on_the_pool_and_1_or_2_dask_workers(tmp_path):
    csvs = {name: _sweep(tmp_path / name.replace(" ", "_"), "--step", "30", *args)
            for name, args in EXECUTORS.items()}
    assert len(set(csvs.values())) == 1, list(csvs)
    assert csvs["pool of 2 processes"].count(b"\n") == 1 + 144


# ---------------------------------------------------------------------- a real cluster


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, worker_envs: list[dict]):
    """`dask scheduler` and one `dask worker` (no nanny: a killed worker stays dead, one
    thread) per environment, all on loopback, each in its own session; yields
    ``(address, worker processes)``."""
    info = tmp_path / "scheduler.json"
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    procs: list[subprocess.Popen] = []

    def start(name: str, argv: list[str], env: dict) -> subprocess.Popen:
        log = (logs / f"{name}.log").open("w")
        proc = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        procs.append(proc)
        return proc

    try:
        start("scheduler", [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                            "--no-dashboard", "--scheduler-file", str(info)], dict(os.environ))
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert time.monotonic() < deadline, (logs / "scheduler.log").read_text()
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        workers = [start(f"worker{k}", [DASK, "worker", address, "--host", "127.0.0.1",
                                        "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                        "--name", f"w{k}"], env)
                   for k, env in enumerate(worker_envs)]
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(len(worker_envs), timeout=120)
        yield address, workers
    finally:
        for proc in reversed(procs):
            _stop(proc)


def test_a_killed_worker_has_its_tasks_rerun_and_every_pair_is_there_once(tmp_path,
                                                                          quick_reference):
    """Two workers; once one of them is running a task, SIGKILL it: the other finishes the
    study, the CSV is the reference's (16 pairs, each once); the surviving worker never
    imported rclpy (the headless path is ROS-free)."""
    from distributed import Client

    with dask_cluster(tmp_path, [dict(os.environ), dict(os.environ)]) as (address, workers):
        proc = subprocess.Popen([str(ROOT / "scripts" / "sweep"), "--quick", "--scheduler",
                                 address, "--out", str(tmp_path / "out")], cwd=ROOT,
                                stderr=subprocess.PIPE, text=True)
        try:
            with Client(address, timeout=30) as client:
                victim = next(a for a, w in client.scheduler_info()["workers"].items()
                              if w["name"] == "w0")
                deadline = time.monotonic() + 300
                while not client.processing().get(victim):  # a task in flight on it
                    assert time.monotonic() < deadline and proc.poll() is None
                    time.sleep(0.05)
                os.kill(workers[0].pid, signal.SIGKILL)
                workers[0].wait(10)
                stderr = proc.communicate(timeout=600)[1]
                assert proc.returncode == 0, stderr
                modules = client.run(lambda: sorted(m for m in sys.modules
                                                    if m.split(".")[0] == "rclpy"))
                assert list(modules.values()) == [[]]  # the one left, ROS-free
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    rows = list(csv.DictReader((tmp_path / "out" / "sweep.csv").open()))
    pairs = [(r["theta_initial_deg"], r["theta_goal_deg"]) for r in rows]
    assert len(pairs) == 16 and len(set(pairs)) == 16
    assert (tmp_path / "out" / "sweep.csv").read_bytes() == quick_reference


def _one_line_failure(done: subprocess.CompletedProcess, script: str) -> str:
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith(f"{script}: ")]
    return lines[-1]


def test_an_unreachable_scheduler_is_one_line_and_exit_1():
    t0 = time.monotonic()
    done = _run("sweep", "--quick", "--scheduler", f"tcp://127.0.0.1:{_free_port()}",
                timeout=120)
    line = _one_line_failure(done, "sweep")
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:" in line
    assert time.monotonic() - t0 < cluster.CONNECT_TIMEOUT_S + 30


def test_a_worker_with_another_project_version_is_refused_with_both_named(tmp_path):
    """The worker imports a copy of the pure packages with one line changed (on its
    PYTHONPATH first, the shipped parameter files through $SWINGUP_CONFIG_DIR)."""
    copy = tmp_path / "other"
    for package in cluster.PACKAGES:
        shutil.copytree(ROOT / "src" / package / package, copy / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    with (copy / "swingup_core" / "bar.py").open("a") as handle:
        handle.write("# another version of the project\n")
    env = dict(os.environ, SWINGUP_CONFIG_DIR=str(ROOT / "config"),
               PYTHONPATH=os.pathsep.join([str(copy), os.environ.get("PYTHONPATH", "")]))
    with dask_cluster(tmp_path, [env]) as (address, _workers):
        done = _run("robustness", "--quick", "--studies", "latency", "--scheduler", address,
                    "--out", str(tmp_path / "out"), timeout=300)
    line = _one_line_failure(done, "robustness")
    mine = cluster.project_version()
    assert f"this client runs {mine}" in line
    theirs = line.split(" runs ")[1].split(", this client")[0]
    assert theirs.startswith("swingup ") and theirs != mine
    assert not (tmp_path / "out" / "robustness.csv").exists()


@pytest.mark.parametrize("where", ["inprocess", "processes", "dask"])
def test_a_task_that_raises_stops_the_map_with_one_line(where):
    """A malformed task (an angle that is not a number) raises in the worker: the map
    stops with StudyError (a SystemExit: one line on stderr, exit status 1)."""
    tasks = [(80.0, -110.0, "none"), ("eighty", -110.0, "none"), (40.0, 40.0, "none")]
    progress = sweep.Progress(len(tasks), "sweep", stream=io.StringIO())
    with pytest.raises(cluster.StudyError) as caught:
        if where == "dask":
            cluster.dask_map(sweep.run_pair, tasks, progress, jobs=2)
        else:
            cluster.parallel_map(sweep.run_pair, tasks, 1 if where == "inprocess" else 2,
                                 progress)
    text = str(caught.value)
    assert caught.value.code == text and "\n" not in text
    assert text.startswith("sweep: task ('eighty', -110.0, 'none') failed: TypeError")


def test_a_local_cluster_listens_on_loopback_only():
    """The scheduler, its HTTP routes and every worker of the default LocalCluster bind
    127.0.0.1 (no dashboard on all interfaces)."""
    import psutil

    client, local = cluster.local_cluster(2)
    try:
        pids = [os.getpid(), *client.run(os.getpid).values()]
        bound = [c.laddr for pid in pids
                 for c in psutil.Process(pid).net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN]
        assert len(bound) >= 3  # the scheduler, the workers
        assert {a.ip for a in bound} == {"127.0.0.1"}, bound
    finally:
        client.close()
        local.close()


def test_ctrl_c_at_a_terminal_stops_the_local_cluster_quietly(tmp_path):
    """Ctrl-C at a terminal signals the whole process group, the LocalCluster's workers
    too: they leave it to the sweep, which keeps what is done (exit 130, partial CSV and
    PNG), with no worker's traceback and no process left behind."""
    proc = subprocess.Popen([str(ROOT / "scripts" / "sweep"), "--step", "30", "--jobs", "2",
                             "--out", str(tmp_path)], cwd=ROOT, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if line.startswith("sweep [") and " 0/" not in line:
            os.killpg(proc.pid, signal.SIGINT)
            break
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, "".join(seen) + rest
    assert "Traceback" not in rest and "KeyboardInterrupt" not in rest, rest
    assert 0 < len(list(csv.DictReader((tmp_path / "sweep.csv").open()))) < 144
    assert (tmp_path / "sweep.png").is_file()
    deadline = time.monotonic() + 15  # (multiprocessing's resource tracker exits last)
    while (left := subprocess.run(["pgrep", "-a", "-s", str(proc.pid)], capture_output=True,
                                  text=True).stdout) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert left == "", left
