"""Faults over the real graph (issue 6): nodes killed mid-swing, foreign commands, a crowd.

Each test starts its own graph (simulator, controller, supervisor, bag recorder) in this
run's domain and stops it at the end, so one test's kill cannot leak into the next. The
recorder here is the stand-alone one over DDS (the node table's ``recorder_dds`` profile):
these tests kill it, or kill the simulator and expect the episode bag to survive, which the
recorder the simulator hosts by default cannot (it shares the simulator's fate).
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
from conftest import ROOT, graph_census, private_domain, ros_env
from graph import Graph
from graph_helpers import answer_census, regrasp, start_graph
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from std_msgs.msg import UInt64

from swingup_bringup.nodes import param_args, recorder_profiles
from swingup_interfaces.msg import ControllerPhase, GripperCommand, ObjectState, SimStatus
from swingup_interfaces.srv import Regrasp
from swingup_supervisor.regrasp_client import as_dict, build_request

pytestmark = pytest.mark.ros

DDS = recorder_profiles("dds")  # the simulator hosts no recorder: a bag_recorder process does


@pytest.fixture
def graph(tmp_path: Path):
    graph = Graph(log_dir=tmp_path / "logs", env=ros_env())
    bags = tmp_path / "bags"
    try:
        graph.start("simulator", profiles=DDS)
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
        self.phases: list[ControllerPhase] = []
        self.states: list[ObjectState] = []
        self.ignored = 0
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(ControllerPhase, "/swingup/controller/phase",
                                      self.phases.append, latched)
        self.node.create_subscription(UInt64, "/swingup/sim/ignored_commands",
                                      lambda m: setattr(self, "ignored", m.data), latched)
        if states:
            self.watch_states()

    def watch_states(self) -> None:
        self.node.create_subscription(ObjectState, "/swingup/object_state",
                                      self.states.append, 10)

    def episode(self) -> int:
        """The latest episode the controller reported on (0 before any)."""
        return max((p.episode for p in self.phases), default=0)

    def current(self) -> ControllerPhase | None:
        return self.phases[-1] if self.phases else None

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
                   case: tuple[float, float, float]) -> dict:
    """Request ``case`` and SIGKILL ``victim`` mid-swing; the regrasp's result.

    Once: the graph is frozen when the controller reports SWING (SIGSTOP to the simulator:
    in lockstep nothing advances without it), the test checks that the controller's
    current phase is still SWING, then kills. So the kill lands mid-swing whenever the test
    sees the swing at all, however late; no retry."""
    both = [client_node, watch.node]
    before = watch.episode()
    future = request_async(client_node, *case)
    assert spin_both(both, lambda: any(p.episode > before and p.phase == GripperCommand.SWING
                                       for p in watch.phases), 60), "no swing"
    simulator = process(graph, "simulator").proc
    simulator.send_signal(signal.SIGSTOP)
    try:
        spin_both(both, lambda: False, 0.5)  # phase changes already in flight arrive
        now = watch.current()
        assert now.phase == GripperCommand.SWING, f"the swing ended (phase {now.phase}) " \
            "before the test saw it"
        process(graph, victim).proc.send_signal(signal.SIGKILL)
    finally:
        if victim != "simulator":
            simulator.send_signal(signal.SIGCONT)
    assert spin_both(both, future.done, 60), "the supervisor never answered"
    return as_dict(future.result())


@pytest.mark.kills
def test_controller_killed_mid_swing(client_node, graph, watch) -> None:
    result = kill_mid_swing(client_node, graph, watch, "controller", (80.0, -110.0, 130.0))
    watch.watch_states()
    both = [client_node, watch.node]
    # The simulator's watchdog (SimStatus HELD, FAULT_WATCHDOG) told the supervisor.
    assert result["reason"] == "CONTROLLER_LOST", result
    assert "controller stopped answering" in result["message"], result["message"]
    # The simulator reached its safe state: bar clamped, arm at rest.
    assert spin_both(both, lambda: watch.states and abs(
        watch.states[-1].pivot_velocity) < 1e-3 and watch.states[-1].contact != 1, 30)
    assert watch.states[-1].safe_stop
    assert watch.states[-1].normal_force > 0.0
    # The episode's bag was finalised.
    assert result["recorded"], result
    assert finalised(result["bag"])["message_count"] > 0
    # A restarted controller serves the next regrasp.
    graph.start("controller", name="controller_1")
    again = regrasp(client_node, 80.0, -110.0, 130.0)
    assert again["success"], again["message"]


@pytest.mark.kills
def test_simulator_killed_mid_swing(client_node, graph, watch) -> None:
    result = kill_mid_swing(client_node, graph, watch, "simulator", (-80.0, 110.0, 130.0))
    assert result["reason"] == "SIMULATOR_LOST", result
    assert "simulator" in result["message"], result["message"]
    assert result["recorded"], result
    assert finalised(result["bag"])["message_count"] > 0
    graph.start("simulator", name="simulator_1", profiles=DDS)
    again = regrasp(client_node, -80.0, 110.0, 130.0)
    assert again["success"], again["message"]


def test_a_stalled_simulator_does_not_blame_the_controller(client_node, graph, watch) -> None:
    """The simulator itself frozen 1.5 s mid-swing (SIGSTOP, as a loaded machine or a
    debugger can): in lockstep nothing moved meanwhile, and the controller's answer is
    waiting in the simulator's queue, so the regrasp must go on and succeed. Before the fix
    the watchdog's late tick could run before that queued command and safe-stop the arm as
    "the controller stopped answering" (a fresh run under load lost a regrasp so, 0.56 s)."""
    both = [client_node, watch.node]
    before = watch.episode()
    future = request_async(client_node, 80.0, -110.0, 130.0)
    swinging = spin_both(both, lambda: any(p.episode > before and p.phase == GripperCommand.SWING
                                           for p in watch.phases), 60)
    assert swinging, f"no swing: {as_dict(future.result()) if future.done() else 'no answer'}"
    simulator = process(graph, "simulator").proc
    simulator.send_signal(signal.SIGSTOP)
    try:
        spin_both(both, lambda: False, 1.5)  # 3x the 0.5 s command_timeout
    finally:
        simulator.send_signal(signal.SIGCONT)
    assert spin_both(both, future.done, 120), "the supervisor never answered"
    result = as_dict(future.result())
    assert result["success"], result
    assert abs(result["theta_final_deg"] + 110.0) <= 0.5, result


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
            if last is None:  # nothing seen yet: any key could be the current one
                time.sleep(0.005)
                continue
            step, episode = last.step, last.episode
            # Never the current key: at step 0, "step - 1" clamped to 0 *was* the current
            # step of the new episode, a valid command (the failure seen in a fresh run).
            bad_keys = [(step + 1000, episode), (step, episode + 5)]
            if step >= 1:
                bad_keys.append((step - 1, episode))
            for bad in bad_keys:
                intruder.publish(GripperCommand(step=bad[0], episode=bad[1],
                                                pivot_acceleration=90.0 * (-1) ** k,
                                                normal_force=0.0, phase=GripperCommand.SWING))
                sent[0] += 1
            k += 1
            # ~150 foreign commands a second. Faster floods are a denial of service that only
            # access control prevents: on a loaded machine (a fresh run with a CPU burner) a
            # valid command queued behind up to 1000 foreign ones (the simulator's command
            # reader is FIFO, depth 1000) for 2 s, and the watchdog rightly stopped the arm.
            time.sleep(0.02)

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
    assert sent[0] > 30 and watch.ignored > 0


def test_twenty_clients_at_once_one_is_accepted(tmp_path: Path) -> None:
    # The crowd is a process of its own, in a domain of its own: no earlier test's
    # clients, and no ghost of a node some other test killed.
    env = ros_env(ROS_DOMAIN_ID=private_domain())
    graph = start_graph(tmp_path, env=env)
    log = next(p for p in graph.processes if p.name == "supervisor").log_path
    try:
        done = subprocess.run([sys.executable, str(ROOT / "test" / "peers" / "crowd.py"), "20"],
                              cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    finally:
        graph.stop()
    results = json.loads(done.stdout.strip().splitlines()[-1])
    assert None not in results, (f"{results.count(None)} of 20 got no answer: deadlock? "
                                 f"{answer_census(log)}")
    accepted = [r for r in results if r["final_phase"] != "REJECTED"]
    refused = [r for r in results if r["final_phase"] == "REJECTED"]
    assert len(accepted) == 1 and accepted[0]["success"], accepted
    assert len(refused) == 19
    assert all(r["reason"] == "BUSY" and "busy" in r["message"] for r in refused)
    assert math.isfinite(accepted[0]["catch_time_s"])


@pytest.mark.kills
def test_recorder_killed_mid_swing(client_node, graph, watch, tmp_path: Path) -> None:
    """Issue 15 item 2: the recorder SIGKILLed mid-episode. The recorder is not in the
    control loop, so the regrasp finishes, and its answer says the episode was not
    recorded; the supervisor keeps serving, and a restarted recorder records the next
    regrasp. (Before: the supervisor waited 60 s, then died with an RCLError.) The graph is
    not frozen here (that would trip the simulator's watchdog): the kill lands on SWING,
    hundreds of lockstep steps before the episode's end, when its bag is stopped."""
    both = [client_node, watch.node]
    before = watch.episode()
    future = request_async(client_node, 80.0, -110.0, 130.0)
    assert spin_both(both, lambda: any(p.episode > before and p.phase == GripperCommand.SWING
                                       for p in watch.phases), 60), "no swing"
    process(graph, "bag_recorder").proc.send_signal(signal.SIGKILL)
    assert spin_both(both, future.done, 60), \
        f"the supervisor never answered: {graph_census(client_node, topic='/bag_recorder/status')}"
    result = as_dict(future.result())
    assert result["success"], result
    assert result["recorded"] is False, result
    assert "not recorded" in result["message"], result["message"]
    assert process(graph, "supervisor").alive()
    graph.start("bag_recorder", name="bag_recorder_1", params=[f"bag_root:={tmp_path / 'bags'}"])
    again = regrasp(client_node, -80.0, 110.0, 130.0)
    assert again["success"] and again["recorded"], again
    assert finalised(again["bag"])["message_count"] > 0


def test_protective_stop_ends_the_regrasp_with_its_reason(client_node, tmp_path: Path) -> None:
    """Issue 12: the simulator enforces the UR5's URDF limits (the default). The paper's
    case 1 on the controller's unlimited law (the controller half of the node table's
    ``ideal_arm`` profile, ``controller.arm_limits: none``: on a branch whose controller has
    no such parameter, today's law, the same) drives the elbow past its 3.15 rad/s
    within the swing: the simulator clamps the bar, brakes the arm within its torque limits
    and holds it; the regrasp ends as PROTECTIVE_STOP with the joint, its speed and the
    limit in its words, /swingup/sim/fault says the same, and the episode bag has it."""
    bags = tmp_path / "bags"
    faults: list[SimStatus] = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client_node.create_subscription(SimStatus, "/swingup/sim/fault", faults.append, latched)
    graph = Graph(log_dir=tmp_path / "logs", env=ros_env())
    try:
        graph.start("simulator", profiles=DDS)
        graph.start("controller", params=param_args("controller", ("ideal_arm",)))
        graph.start("bag_recorder", params=[f"bag_root:={bags}"])
        graph.start("supervisor", params=[f"bag_dir:={bags}"])
        result = regrasp(client_node, 80.0, -110.0, 130.0)
        spin_both([client_node], lambda: bool(faults), 10)
    finally:
        graph.stop()
    assert result["reason"] == "PROTECTIVE_STOP" and result["outcome"] == "FAILED", result
    for words in ("protective stop", "elbow_joint", "rad/s", "velocity limit 3.150 rad/s"):
        assert words in result["message"], (words, result["message"])
    assert result["limiting_joint"] == "elbow_joint", result
    assert 1.0 < result["peak_joint_speed_ratio"] < 1.01, result  # stopped as it passed
    assert result["peak_joint_effort_ratio"] <= 1.0 + 1e-9, result  # saturated, never beyond
    # The latched fault topic: the same HELD status.
    assert len(faults) == 1, faults
    fault = faults[0]
    assert fault.state == SimStatus.HELD and fault.fault == SimStatus.FAULT_PROTECTIVE_STOP
    assert fault.joint == "elbow_joint" and fault.value > fault.limit == 3.15, fault
    assert fault.text in result["message"]
    assert fault.limiting_joint == "elbow_joint"
    # The episode's bag holds the fault and the true joint states, braked within the limits.
    assert result["recorded"], result
    bag = Path(result["bag"])
    assert_finalised(bag)
    msgs: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for connection, _t, raw in reader.messages():
            msgs.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    (recorded_fault,) = msgs["/swingup/sim/fault"]
    assert recorded_fault.joint == "elbow_joint"
    assert recorded_fault.episode == fault.episode
    joints = msgs["/joint_states"]
    assert list(joints[-1].name[:3]) == ["shoulder_lift_joint", "elbow_joint", "wrist_1_joint"]
    limits = (150.0, 150.0, 28.0)  # the UR5 URDF's effort limits
    assert max(abs(e) / lim for j in joints
               for e, lim in zip(j.effort[:3], limits, strict=True)) <= 1.0 + 1e-9
    assert max(abs(j.velocity[1]) for j in joints) > 3.0  # the true velocities, at the stop
    assert max(abs(v) for v in joints[-1].velocity[:3]) < 1e-3  # braked to rest
    states = msgs["/swingup/object_state"]
    # The safe state commands the max at once; the jaws reach it through their lag.
    assert states[-1].safe_stop and states[-1].normal_force_command == 100.0
    assert states[-1].normal_force == pytest.approx(100.0, abs=1e-6)
