"""Faults over the real graph (issue 6): nodes killed mid-swing, foreign commands, a crowd.

Each test starts its own graph (simulator, controller, supervisor, bag recorder) in this
run's domain and stops it at the end, so one test's kill cannot leak into the next.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from bag_checks import assert_finalised, bag_metadata
from conftest import ROOT, private_domain, ros_env
from graph import Graph
from graph_helpers import regrasp, start_graph
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String, UInt64

from swingup_interfaces.msg import GripperCommand, ObjectState
from swingup_interfaces.srv import Regrasp
from swingup_supervisor.regrasp_client import as_dict, build_request

pytestmark = pytest.mark.ros


@pytest.fixture
def graph(tmp_path: Path):
    graph = Graph(log_dir=tmp_path / "logs", env=ros_env())
    bags = tmp_path / "bags"
    try:
        graph.start("simulator")
        graph.start("controller")
        graph.start("bag_recorder", params=[f"bag_root:={bags}"])
        graph.start("supervisor", params=[f"bag_dir:={bags}"])
    except BaseException:
        graph.stop()
        raise
    yield graph
    graph.stop()


def process(graph: Graph, name: str):
    return next(p for p in graph.processes if p.name == name)


class Watch:
    """The test's view of the graph: the controller's phase events (a few per regrasp) and,
    on request, the states. A node of its own per test, so that no subscription of an
    earlier test competes for the test process's time."""

    def __init__(self, states: bool = False) -> None:
        self.node = rclpy.create_node("fault_watch")
        self.phases: list[dict] = []
        self.states: list[ObjectState] = []
        self.ignored = 0
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(
            String, "/swingup/controller/phase",
            lambda m: self.phases.append(json.loads(m.data)), latched)
        self.node.create_subscription(UInt64, "/swingup/sim/ignored_commands",
                                      lambda m: setattr(self, "ignored", m.data), latched)
        if states:
            self.watch_states()

    def watch_states(self) -> None:
        self.node.create_subscription(ObjectState, "/swingup/object_state",
                                      self.states.append, 10)

    def phase_seen(self, phase: str) -> bool:
        return any(p["phase"] == phase for p in self.phases)

    def close(self) -> None:
        self.node.destroy_node()


@pytest.fixture
def watch():
    w = Watch()
    yield w
    w.close()


def spin_both(nodes: list, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        for node in nodes:
            rclpy.spin_once(node, timeout_sec=0.01)
    return bool(predicate())


def request_async(node, theta_from: float, theta_to: float, pitch: float | None):
    client = node.create_client(Regrasp, "/swingup/regrasp")
    assert client.wait_for_service(timeout_sec=30)
    return client.call_async(build_request(theta_from, theta_to, pitch))


def finalised(bag: str) -> dict:
    """The bag's metadata, once bag_checks.assert_finalised says it was really finalised."""
    assert_finalised(Path(bag))
    return bag_metadata(Path(bag))


def kill_mid_swing(client_node, graph: Graph, watch: Watch, victim: str,
                   case: tuple[float, float, float]) -> tuple[dict, int]:
    """Request ``case`` and SIGKILL ``victim`` when the controller reports SWING; returns
    the regrasp's result and how many kills it took. On a loaded machine the test can see
    the SWING event only after the regrasp has finished; then the kill came too late to
    test anything, the victim is restarted and the scenario repeated (at most 3 times)."""
    both = [client_node, watch.node]
    for attempt in range(1, 4):
        seen = len(watch.phases)
        future = request_async(client_node, *case)
        assert spin_both(both, lambda s=seen: any(
            p["phase"] == "SWING" for p in watch.phases[s:]), 60)
        process(graph, victim if attempt == 1 else f"{victim}_{attempt - 1}"
                ).proc.send_signal(signal.SIGKILL)
        assert spin_both(both, future.done, 60), "the supervisor never answered"
        result = as_dict(future.result())
        if not result["success"]:
            return result, attempt
        graph.start(victim, name=f"{victim}_{attempt}")  # too late: again
        time.sleep(2.0)
    pytest.fail("the kill never landed mid-swing in 3 attempts")


@pytest.mark.kills
def test_controller_killed_mid_swing(client_node, graph, watch) -> None:
    result, kills = kill_mid_swing(client_node, graph, watch, "controller",
                                   (80.0, -110.0, 130.0))
    watch.watch_states()
    both = [client_node, watch.node]
    assert "controller stopped answering" in result["message"], result["message"]
    # The supervisor noticed within 50 ms of sim time (plus one step of reporting slack).
    gap_ms = float(result["message"].split("no command for ")[1].split(" ms")[0])
    assert gap_ms <= 51.0
    # The simulator reached its safe state: bar clamped, arm at rest.
    assert spin_both(both, lambda: watch.states and abs(
        watch.states[-1].pivot_velocity) < 1e-3 and watch.states[-1].contact != 1, 30)
    assert watch.states[-1].safe_stop
    assert watch.states[-1].normal_force > 0.0
    # The episode's bag was finalised.
    info = finalised(result["bag"])
    assert info["message_count"] > 0
    # A restarted controller serves the next regrasp.
    graph.start("controller", name=f"controller_{kills}")
    again = regrasp(client_node, 80.0, -110.0, 130.0)
    assert again["success"], again["message"]


@pytest.mark.kills
def test_simulator_killed_mid_swing(client_node, graph, watch) -> None:
    result, kills = kill_mid_swing(client_node, graph, watch, "simulator",
                                   (-80.0, 110.0, 130.0))
    assert "simulator" in result["message"], result["message"]
    assert finalised(result["bag"])["message_count"] > 0
    graph.start("simulator", name=f"simulator_{kills}")
    again = regrasp(client_node, -80.0, 110.0, 130.0)
    assert again["success"], again["message"]


def test_foreign_commands_never_move_the_simulation(client_node, graph) -> None:
    watch = Watch(states=True)
    clean = regrasp(client_node, 80.0, -110.0, 130.0)
    assert clean["success"], clean["message"]
    # A second publisher on /swingup/command: steps already answered (duplicates), steps far
    # ahead, other episodes. (One that answers the *current* step of the current episode is
    # indistinguishable at the message level: access control, SROS2, is the remedy there.)
    intruder = client_node.create_publisher(GripperCommand, "/swingup/command", 10)
    stop = threading.Event()
    sent = [0]

    executor = SingleThreadedExecutor()  # its own executor: the main thread spins the other
    executor.add_node(watch.node)

    def pester() -> None:
        k = 0
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.0)
            last = watch.states[-1] if watch.states else None
            step = last.step if last is not None else 0
            episode = last.episode if last is not None else 0
            for bad in ((step + 1000, episode), (step - 1, episode), (step, episode + 5)):
                intruder.publish(GripperCommand(step=max(bad[0], 0), episode=bad[1],
                                                pivot_acceleration=90.0 * (-1) ** k,
                                                normal_force=0.0, phase=GripperCommand.SWING))
                sent[0] += 1
            k += 1
            time.sleep(0.005)  # ~600 foreign commands a second

    thread = threading.Thread(target=pester, daemon=True)
    thread.start()
    try:
        noisy = regrasp(client_node, 80.0, -110.0, 130.0)
    finally:
        stop.set()
        thread.join(5)
    deadline = time.monotonic() + 5
    while watch.ignored == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    watch.close()
    assert noisy["success"], noisy["message"]
    # Lockstep and a deterministic plant: the same request gives the same run, bit for bit.
    for key in ("theta_final_deg", "theta_dot_final", "peak_pivot_acceleration"):
        assert noisy[key] == clean[key], key
    assert noisy["catch_time_s"] == pytest.approx(clean["catch_time_s"], abs=1e-9)
    assert sent[0] > 100 and watch.ignored > 0


def test_twenty_clients_at_once_one_is_accepted(tmp_path: Path) -> None:
    # The crowd is a process of its own, in a domain of its own: no earlier test's
    # clients, and no ghost of a node some other test killed.
    env = ros_env(ROS_DOMAIN_ID=private_domain())
    graph = start_graph(tmp_path, env=env)
    try:
        done = subprocess.run([sys.executable, str(ROOT / "test" / "peers" / "crowd.py"), "20"],
                              cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    finally:
        graph.stop()
    results = json.loads(done.stdout.strip().splitlines()[-1])
    assert None not in results, f"{results.count(None)} of 20 got no answer: deadlock?"
    accepted = [r for r in results if r["final_phase"] != "REJECTED"]
    refused = [r for r in results if r["final_phase"] == "REJECTED"]
    assert len(accepted) == 1 and accepted[0]["success"], accepted
    assert len(refused) == 19
    assert all("busy" in r["message"] for r in refused)
    assert math.isfinite(accepted[0]["catch_time_s"])


def test_a_workspace_fault_aborts_at_once_with_its_reason(client_node, tmp_path: Path) -> None:
    """The simulator refuses a step at the edge of the arm's workspace (here its gripper is
    0.2 m long where the supervisor placed the swing for 0.1 m): the supervisor answers with
    the simulator's reason as soon as it is published, not after ``stall_wall_s`` (5 s) of
    silence."""
    graph = Graph(log_dir=tmp_path / "logs", env=ros_env())
    try:
        graph.start("simulator", params=["sim.gripper_length:=0.2"])
        graph.start("controller")
        graph.start("supervisor", params=["record_episodes:=false"])
        t0 = time.monotonic()
        result = regrasp(client_node, 80.0, -110.0, 130.0)
        waited = time.monotonic() - t0
        assert all(p.alive() for p in graph.processes), "a node died"
    finally:
        graph.stop()
    assert not result["success"] and result["final_phase"] == "ABORTED", result
    assert "the simulator stopped" in result["message"], result["message"]
    assert "singular reach" in result["message"], result["message"]
    assert waited < 5.0, f"answered after {waited:.1f} s: the stall guard, not the fault"
