"""Shared test set-up: a private ROS domain per test run, loopback discovery, node processes.

Every test run takes a ROS_DOMAIN_ID of its own (held by a lock file, so two runs on this
machine never share one) and keeps DDS discovery on loopback. It is set here, at import,
before any test calls ``rclpy.init``; node processes started by tests inherit it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# Tests never assert on wall-clock time: Hypothesis' default 200 ms deadline per example
# (and its too_slow health check) failed test_ctrl_units under load (433 ms seen).
settings.register_profile("swingup", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("swingup")

ROOT = Path(__file__).resolve().parents[1]
#: The line NodeProcess.stop writes before a hung node's stack dump (the teardown shows it).
HUNG = "--- did not stop in time; stacks (py-spy dump --native) ---"
sys.path.insert(0, str(ROOT / "scripts" / "lib"))  # graph.py: how the nodes are started
from graph import die_with_parent  # noqa: E402  (scripts/lib, just put on the path)

_private_count = 0


def _claim_domain(salt: int = 0) -> int:
    """Lock the first free domain in 10..99 (Fast DDS allows up to 232); held until this
    process exits."""
    import domains  # scripts/lib

    return domains.claim(10, 90, 10 + (os.getpid() + salt) % 90)


if "SWINGUP_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["SWINGUP_TEST_DOMAIN_ID"]
else:
    os.environ["ROS_DOMAIN_ID"] = str(_claim_domain())
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ["PYTHONUNBUFFERED"] = "1"


@pytest.fixture(autouse=True)
def _sigint_handler_left_as_found(request: pytest.FixtureRequest) -> Iterator[None]:
    """Every test leaves this process's SIGINT handler as it found it. A test (or the code
    it calls in-process) that leaks one changes how later tests' Ctrl-C checks behave: a
    fresh run once found SIGINT ignored at the start of the parallel map's Ctrl-C test.
    This names the test that left it."""
    before = signal.getsignal(signal.SIGINT)
    yield
    after = signal.getsignal(signal.SIGINT)
    if after is not before:
        signal.signal(signal.SIGINT, before)
        pytest.fail(f"{request.node.nodeid} left the SIGINT handler as {after!r} "
                    f"(it was {before!r})")


def private_domain() -> str:
    """Another domain of this run's own, for a graph that must not see the shared one."""
    global _private_count
    _private_count += 1
    return str(_claim_domain(salt=_private_count))


def graph_census(node, service: str = "", topic: str = "") -> str:
    """What ``node`` sees of the graph, for a failure message: the nodes, the servers of
    ``service`` and the publishers of ``topic`` (a killed node's linger until its lease
    ends, and a lingering server answers nothing)."""
    names = sorted(n for n, _ in node.get_node_names_and_namespaces())
    seen = [f"nodes {names}"]
    if service:
        seen.append(f"{node.count_services(service)} server(s) of {service}")
    if topic:
        seen.append(f"{node.count_publishers(topic)} publisher(s) of {topic}")
    return "; ".join(seen)


def ros_env(**extra: str) -> dict[str, str]:
    """The environment for a node process: this run's domain, loopback discovery."""
    env = dict(os.environ)
    env.update(extra)
    return env


class NodeProcess:
    """A node started as its own process, stopped with SIGINT then SIGKILL on teardown;
    SIGTERM from the kernel if the test run dies first (killed from outside: no teardown)."""

    def __init__(self, args: list[str], name: str, log_dir: Path, env: dict | None = None):
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            args,
            cwd=ROOT,
            env=env or ros_env(),
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=die_with_parent(),
        )

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def _dump_stacks(self) -> None:
        """Every thread's Python and native stack, into the log (py-spy, in requirements)."""
        spy = Path(sys.executable).with_name("py-spy")
        if not spy.exists():
            return
        self._log.write(HUNG + "\n")
        self._log.flush()
        with contextlib.suppress(OSError, subprocess.TimeoutExpired):
            subprocess.run([str(spy), "dump", "--native", "--pid", str(self.proc.pid)],
                           stdout=self._log, stderr=subprocess.STDOUT, timeout=30)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self._dump_stacks()  # a hang is a race to find: say where it was
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def nodes(tmp_path: Path) -> Iterator[callable]:
    """Start node processes; all are stopped (and their logs shown on failure) at teardown."""
    started: list[NodeProcess] = []

    def start(args: list[str], name: str, env: dict | None = None) -> NodeProcess:
        node = NodeProcess(args, name, tmp_path, env)
        started.append(node)
        return node

    yield start
    for node in reversed(started):
        node.stop()
        lines = node.log_path.read_text().splitlines()
        hung = lines.index(HUNG) if HUNG in lines else len(lines)
        sys.stderr.write(f"--- {node.name} log (last 30 lines, and any stack dump) ---\n")
        sys.stderr.write("\n".join(lines[max(0, hung - 30):]) + "\n")


def wait_for(predicate, timeout: float, step: float = 0.02) -> bool:
    """Poll ``predicate`` until true or ``timeout`` wall seconds pass (a guard, not a measure)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


@pytest.fixture(scope="module")
def client_node():
    """An rclpy node in the test process, for calling the graph's services."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node("test_client")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def pytest_collection_modifyitems(config, items) -> None:
    """Tests that SIGKILL a node run last: a killed node's DDS participant lingers in
    discovery until its lease expires, and its ghost endpoints (a service server that
    never answers) would disturb the graphs of the tests after it.

    Tests marked ``slow`` are deselected unless SWINGUP_SLOW=1. No test is retried: a test
    that needs a rerun has a race to find. SWINGUP_RERUNS=N retries the ``ros`` tests up to
    N times (after a pause), only to diagnose a race (the summary names retried tests).
    """
    if os.environ.get("SWINGUP_SLOW") != "1":
        slow = [item for item in items if item.get_closest_marker("slow") is not None]
        if slow:
            config.hook.pytest_deselected(items=slow)
            items[:] = [item for item in items if item.get_closest_marker("slow") is None]
    items.sort(key=lambda item: item.get_closest_marker("kills") is not None)
    reruns = int(os.environ.get("SWINGUP_RERUNS", "0"))
    for item in items:
        if reruns > 0 and item.get_closest_marker("ros") is not None:
            item.add_marker(pytest.mark.flaky(reruns=reruns, reruns_delay=3))
