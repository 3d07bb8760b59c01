"""The ``simulator`` node as a process: topics, lockstep, determinism, reset, safe stop,
its status (SimStatus) and the idle re-publish.

Done-when: the node runs and publishes its topics; two lockstep runs fed the same command
sequence give identical /swingup/object_state streams, also with the other core busy (a CPU
burner process); a bad parameter makes it exit non-zero with a one-line message. Wall time
only bounds the waits here; nothing is asserted about it.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from conftest import ROOT, ros_env, wait_for
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt64
from visualization_msgs.msg import MarkerArray

from swingup_core.arm import ARM_JOINTS
from swingup_interfaces.msg import GripperCommand, ObjectState, SimStatus
from swingup_interfaces.srv import ResetSim

pytestmark = pytest.mark.ros

PARAMS = ["--params-file", "config/bar.yaml", "--params-file", "config/sim.yaml"]
NODE = [sys.executable, "-m", "swingup_sim.simulator_node", "--ros-args", *PARAMS]
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _env() -> dict[str, str]:
    path = os.pathsep.join([str(ROOT / "src" / "swingup_sim"), os.environ.get("PYTHONPATH", "")])
    return ros_env(PYTHONPATH=path)


@pytest.fixture
def client() -> Iterator[Node]:
    rclpy.init()
    node = Node("sim_test_client")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def spin_until(node: Node, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin ``node`` until ``predicate`` holds; ``timeout`` (wall s) is only a guard."""
    return wait_for(lambda: rclpy.spin_once(node, timeout_sec=0.01) or predicate(), timeout,
                    step=0.0)


def profile(k: int) -> tuple[float, float]:
    """A deterministic command sequence: a swing with a grip that slips, then clamps.

    10 m/s^2 (0.64 m/s at most): within the UR5's URDF limits (the default sim.limits urdf);
    at 15 the elbow passed its speed limit and the protective stop ended the run."""
    a = 10.0 * math.sin(2.0 * math.pi * k / 200.0)
    return a, (0.5 if k < 250 else 60.0)


def canonical(msg: ObjectState) -> tuple:
    """Every field of the message, floats bit-exact (``float.hex``, NaN included).

    Not the CDR bytes: the serialiser leaves its alignment padding uninitialised. The
    episode number is left out: it is derived from the wall clock at start-up, so that it
    never repeats across simulator restarts.
    """
    values: list = [("stamp", (msg.header.stamp.sec, msg.header.stamp.nanosec)),
                    ("frame_id", msg.header.frame_id)]
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if name not in ("header", "episode"):
            values.append((name, value.hex() if isinstance(value, float) else value))
    return tuple(values)


class LockstepDriver:
    """Answers every ObjectState of ``episode`` with the command for its step."""

    def __init__(self, node: Node, steps: int, command=profile,
                 phase: int = GripperCommand.SWING) -> None:
        self.steps, self.command, self.phase = steps, command, phase
        self.by_step: dict[int, tuple] = {}
        self.duplicates_differ = 0
        self.last: ObjectState | None = None
        self.episode: int | None = None
        self.answer = True
        self.pub = node.create_publisher(GripperCommand, "/swingup/command", QOS)
        node.create_subscription(ObjectState, "/swingup/object_state", self._on_state, QOS)

    def _on_state(self, msg: ObjectState) -> None:
        self.last = msg
        if self.episode is None:
            self.episode = msg.episode
        if msg.episode != self.episode:
            return
        raw = canonical(msg)
        if self.by_step.setdefault(msg.step, raw) != raw:
            self.duplicates_differ += 1  # a re-published state must be the same state
        if self.answer and msg.step < self.steps:
            a, f = self.command(msg.step)
            self.pub.publish(GripperCommand(step=msg.step, episode=msg.episode,
                                            pivot_acceleration=a, normal_force=f,
                                            phase=self.phase))

    def done(self) -> bool:
        return self.steps in self.by_step


def _run_lockstep(client: Node, nodes, name: str, steps: int) -> dict[int, tuple]:
    sim = nodes(NODE, name, env=_env())
    driver = LockstepDriver(client, steps)
    assert spin_until(client, lambda: driver.last is not None, 60), f"{name}: no state"
    publishers = client.count_publishers("/swingup/object_state")
    assert publishers == 1, f"{publishers} simulators in this ROS domain (a leftover process?)"
    assert spin_until(client, driver.done, 120), f"{name}: reached {len(driver.by_step)} steps"
    assert driver.duplicates_differ == 0
    assert sim.alive()
    sim.stop()
    return driver.by_step


def test_two_lockstep_runs_are_identical_even_under_load(client: Node, nodes) -> None:
    steps = 400
    first = _run_lockstep(client, nodes, "sim_a", steps)
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        second = _run_lockstep(client, nodes, "sim_b", steps)
    finally:
        burner.kill()
        burner.wait()
    assert sorted(first) == list(range(steps + 1))
    assert first == second  # bit for bit, header stamps (sim time) included
    assert dict(first[steps])["stamp"] == (0, 400_000_000)
    contacts = {dict(values)["contact"] for values in first.values()}
    assert {ObjectState.SLIP, ObjectState.CLAMPED} <= contacts  # the run exercised both


def test_publishes_clock_joints_markers_and_ignores_stale_commands(client: Node,
                                                                   nodes) -> None:
    got: dict[str, list] = {"clock": [], "joints": [], "markers": [], "ignored": []}
    client.create_subscription(Clock, "/clock", got["clock"].append, QOS)
    client.create_subscription(JointState, "/joint_states", got["joints"].append, QOS)
    client.create_subscription(MarkerArray, "/swingup/markers", got["markers"].append, QOS)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.create_subscription(UInt64, "/swingup/sim/ignored_commands",
                               lambda m: got["ignored"].append(m.data), latched)
    # Step 20's markers come from a lockstep step: the start-up publish (step 0) goes out
    # before this client is matched (volatile: lost or not, as discovery goes), and with
    # the default decimation (33) the next markers came only from the watchdog's safe stop,
    # stepping past 20 on its own. No watchdog here: only this test's answers step.
    nodes([*NODE, "-p", "simulator:marker_decimation:=20",
           "-p", "simulator:command_timeout:=600.0"], "sim", env=_env())
    driver = LockstepDriver(client, 20)
    assert spin_until(client, driver.done, 60)
    assert spin_until(client, lambda: got["markers"] and got["joints"] and got["clock"]
                      and got["clock"][-1].clock.nanosec >= 20_000_000, 10)
    joints = got["joints"][-1]
    assert list(joints.name) == ["shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                 "bar_joint"]
    assert len(joints.position) == len(joints.velocity) == len(joints.effort) == 4
    assert got["clock"][-1].clock.nanosec == 20_000_000  # sim time of step 20
    assert [m.ns for m in got["markers"][-1].markers] == ["arm", "gripper", "bar", "bar"]
    assert len(got["markers"][-1].markers[0].points) == 4
    # Lockstep: with no answer the state does not advance; wrong commands are ignored.
    driver.answer = False
    state = driver.last
    for step, episode in ((state.step + 1, state.episode), (state.step, state.episode + 7)):
        driver.pub.publish(GripperCommand(step=step, episode=episode, normal_force=1.0))
    assert spin_until(client, lambda: got["ignored"] and got["ignored"][-1] >= 2, 10)
    spin_until(client, lambda: False, 0.3)  # re-published states arrive meanwhile
    assert driver.last.step == state.step and max(driver.by_step) == 20


def test_reset_service_starts_a_new_episode(client: Node, nodes) -> None:
    nodes(NODE, "sim", env=_env())
    driver = LockstepDriver(client, 5)
    assert spin_until(client, driver.done, 60)
    reset = client.create_client(ResetSim, "/swingup/sim/reset")
    assert reset.wait_for_service(timeout_sec=30)

    def call(**fields: float) -> ResetSim.Response:
        future = reset.call_async(ResetSim.Request(**fields))
        assert spin_until(client, future.done, 30)
        return future.result()

    bad = call(theta_initial=math.inf, pitch=1.0, theta_goal=0.0)
    assert not bad.success and "finite" in bad.message
    ok = call(theta_initial=0.5, pitch=2.0, theta_goal=math.nan, pivot_z=math.nan)
    assert ok.success and ok.episode == driver.episode + 1
    assert spin_until(client, lambda: driver.last.episode == ok.episode, 10)
    assert driver.last.step == 0 and driver.last.theta == pytest.approx(0.5)
    assert driver.last.pivot_position == pytest.approx(ok.pivot_position)
    assert math.isnan(driver.last.energy_goal)
    # pivot_z moves the start line (NaN: the default height); out of reach is refused.
    high = call(theta_initial=0.5, pitch=2.0, theta_goal=math.nan, pivot_x=0.5, pivot_z=0.2)
    assert high.success and high.pivot_position == pytest.approx(0.5)
    far = call(theta_initial=0.5, pitch=2.0, theta_goal=math.nan, pivot_z=5.0)
    assert not far.success and "out of reach" in far.message


def test_safe_stop_when_the_commands_stop_mid_swing(client: Node, nodes) -> None:
    # Node-prefixed: a plain -p loses against sim.yaml's node-specific entries.
    statuses = _statuses(client)
    # The ideal arm (sim.limits none): 1 m/s would bring the elbow close to its URDF speed
    # limit, and this test is about the watchdog, not the protective stop.
    nodes([*NODE, "-p", "simulator:command_timeout:=0.3", "-p", "sim.limits:=none"], "sim",
          env=_env())
    _until_idle(client, statuses)
    driver = LockstepDriver(client, 100, command=lambda k: (10.0, 0.5))
    assert spin_until(client, driver.done, 60)
    moving = driver.last
    assert moving.pivot_velocity > 0.9
    # The controller falls silent: the simulator clamps and brakes on its own.
    assert spin_until(client, lambda: abs(driver.last.pivot_velocity) < 1e-6
                      and driver.last.step > moving.step + 100, 60)
    # the clamp goes through the gripper: its actual force approaches the commanded 100 N
    assert driver.last.normal_force == pytest.approx(100.0, rel=1e-3)
    assert driver.last.normal_force_command == 100.0
    assert driver.last.contact in (ObjectState.STICK, ObjectState.CLAMPED)
    assert driver.last.theta_dot == 0.0
    # ... and says so once the arm is at rest: HELD by the watchdog, never AT_REST.
    assert spin_until(client, lambda: statuses and statuses[-1].state == SimStatus.HELD, 30)
    held = statuses[-1]
    assert held.fault == SimStatus.FAULT_WATCHDOG and held.limit == pytest.approx(0.3)
    assert held.value > 0.3 and held.episode == moving.episode
    assert [m.state for m in statuses] == [SimStatus.IDLE, SimStatus.RUNNING, SimStatus.HELD]


def test_protective_stop_held_with_the_joint_its_speed_and_the_limit(client: Node,
                                                                    nodes) -> None:
    """The default sim.limits urdf: pushed on at 20 m/s^2, the elbow passes its 3.15 rad/s;
    the simulator clamps the bar and brakes on its own (commands ignored), then says HELD
    (FAULT_PROTECTIVE_STOP) with the joint, its speed and the limit, on the status topic and
    on the latched /swingup/sim/fault. /joint_states carries the true velocities and the
    saturated efforts."""
    statuses = _statuses(client)
    faults: list[SimStatus] = []
    joints: list[JointState] = []
    client.create_subscription(SimStatus, "/swingup/sim/fault", faults.append, LATCHED)
    client.create_subscription(JointState, "/joint_states", joints.append, QOS)
    nodes([*NODE, "-p", "simulator:command_timeout:=600.0"], "sim", env=_env())
    _until_idle(client, statuses)
    driver = LockstepDriver(client, 5000, command=lambda k: (20.0, 0.5))
    assert spin_until(client, lambda: statuses and statuses[-1].state == SimStatus.HELD, 120)
    assert spin_until(client, lambda: bool(faults), 10)
    held = statuses[-1]
    assert [m.state for m in statuses] == [SimStatus.IDLE, SimStatus.RUNNING, SimStatus.HELD]
    assert held.fault == SimStatus.FAULT_PROTECTIVE_STOP
    assert held.joint == "elbow_joint" and held.limit == 3.15 and held.value > 3.15
    for words in ("protective stop", "elbow_joint", f"{held.value:.3f} rad/s",
                  "velocity limit 3.150 rad/s"):
        assert words in held.text, (words, held.text)
    assert held.limiting_joint == "elbow_joint"
    assert 1.0 < held.peak_joint_speed_ratio < 1.01 and held.peak_joint_effort_ratio <= 1.0
    (fault,) = faults
    assert (fault.episode, fault.step, fault.text) == (held.episode, held.step, held.text)
    # Braked to rest and clamped, whatever the driver commanded (0.5 N, pushing on).
    spin_until(client, lambda: False, 0.3)
    assert driver.last.safe_stop and driver.last.normal_force == pytest.approx(100.0, rel=1e-3)
    assert driver.last.normal_force_command == 100.0  # whatever the driver commanded
    assert abs(driver.last.pivot_velocity) < 1e-6
    assert max(abs(j.velocity[1]) for j in joints) > 3.0
    assert max(abs(v) for v in joints[-1].velocity[:3]) < 1e-6
    assert all(abs(j.effort[k]) <= lim * (1 + 1e-12) for j in joints
               for k, lim in enumerate((150.0, 150.0, 28.0)))


def _statuses(client: Node) -> list[SimStatus]:
    statuses: list[SimStatus] = []
    client.create_subscription(SimStatus, "/swingup/sim/status", statuses.append, LATCHED)
    return statuses


def _until_idle(client: Node, statuses: list[SimStatus]) -> None:
    """Wait for the new simulator's IDLE status before anything steps it: the status is
    latched (depth 1), so a subscription matched only after RUNNING would never see IDLE."""
    assert spin_until(client, lambda: statuses and statuses[-1].state == SimStatus.IDLE, 60)


def test_status_idle_running_at_rest_and_the_reset_first_publish_time(client: Node,
                                                                      nodes) -> None:
    """SimStatus on change only: IDLE until the episode moves, RUNNING from its first step,
    AT_REST when an idle command finds the arm at rest; a reset is IDLE again, and its
    response's first_publish_time precedes every message of the new episode."""
    statuses = _statuses(client)
    first_seen: dict[int, int] = {}  # episode -> DDS source stamp (ns) of its first state

    def on_state(msg: ObjectState, info) -> None:
        first_seen.setdefault(msg.episode, info["source_timestamp"])

    client.create_subscription(ObjectState, "/swingup/object_state", on_state, QOS)
    # No watchdog in this test: the DONE below comes from the test, however late.
    nodes([*NODE, "-p", "simulator:command_timeout:=600.0"], "sim", env=_env())
    _until_idle(client, statuses)
    driver = LockstepDriver(client, 5, command=lambda k: (0.0, 100.0))
    assert spin_until(client, driver.done, 60)
    # The status is another topic: it may arrive after the states (a DDS resend).
    assert spin_until(client, lambda: len(statuses) >= 2, 10)
    assert [m.state for m in statuses] == [SimStatus.IDLE, SimStatus.RUNNING]
    assert statuses[1].step == 1 and statuses[1].episode == driver.episode
    last = driver.last
    driver.pub.publish(GripperCommand(step=last.step, episode=last.episode, normal_force=100.0,
                                      phase=GripperCommand.DONE))
    assert spin_until(client, lambda: len(statuses) == 3, 10)
    at_rest = statuses[2]
    assert (at_rest.state, at_rest.step, at_rest.fault) == (SimStatus.AT_REST, 5,
                                                            SimStatus.FAULT_NONE)
    # The episode against the URDF limits: the arm held still against gravity.
    assert at_rest.peak_joint_speed_ratio < 1e-3 < at_rest.peak_joint_effort_ratio < 1.0
    assert at_rest.limiting_joint in ARM_JOINTS
    assert math.isnan(statuses[1].peak_joint_speed_ratio) and statuses[1].limiting_joint == ""
    reset = client.create_client(ResetSim, "/swingup/sim/reset")
    assert reset.wait_for_service(timeout_sec=30)
    before = time.time_ns()
    future = reset.call_async(ResetSim.Request(theta_initial=0.5, pitch=2.0,
                                               theta_goal=math.nan, pivot_z=math.nan))
    assert spin_until(client, future.done, 30)
    ok = future.result()
    assert ok.success
    first = ok.first_publish_time.sec * 1_000_000_000 + ok.first_publish_time.nanosec
    assert first >= before
    assert spin_until(client, lambda: ok.episode in first_seen and len(statuses) == 4, 10)
    assert first <= first_seen[ok.episode]
    assert (statuses[3].state, statuses[3].episode) == (SimStatus.IDLE, ok.episode)


def test_held_with_the_fault_at_the_workspace_edge(client: Node, nodes) -> None:
    statuses = _statuses(client)
    # No watchdog: a slow answer from this process must not end the run before the edge.
    # The ideal arm (sim.limits none): on the UR5's limits the elbow would pass its speed
    # limit (a protective stop, test_protective_stop_...) long before the edge.
    nodes([*NODE, "-p", "simulator:command_timeout:=600.0", "-p", "sim.limits:=none"], "sim",
          env=_env())
    _until_idle(client, statuses)
    driver = LockstepDriver(client, 5000, command=lambda k: (10.0, 100.0))
    assert spin_until(client, lambda: statuses and statuses[-1].state == SimStatus.HELD, 120)
    held = statuses[-1]
    assert [m.state for m in statuses] == [SimStatus.IDLE, SimStatus.RUNNING, SimStatus.HELD]
    assert held.fault == SimStatus.FAULT_WORKSPACE and "singular reach" in held.text
    # The step that reached the edge is not published: the last state stays the one before.
    assert spin_until(client, lambda: driver.last.step + 1 == held.step, 10)
    assert math.isfinite(held.limit) and abs(held.value - held.limit) < 0.01
    assert abs(held.value) > abs(held.limit) > abs(driver.last.pivot_position)


def test_the_idle_re_publish_runs_at_its_period() -> None:
    """Issue 15 item 7: with nothing else sent, every tick of the re-publish timer (its
    period: republish_period) re-publishes the state. The old tick compared the wall time
    since the last publish with that period, so a tick a little early skipped (the gaps
    alternated 0.1 and 0.2 s). Here the node's timers are fired by hand, back to back."""
    from swingup_sim.simulator_node import SimulatorNode

    # Not hosting the recorder (the default): the state is then published as a message,
    # not as the CDR bytes the hosted recorder shares, and the count below reads its step.
    rclpy.init(args=["--ros-args", "--params-file", str(ROOT / "config" / "bar.yaml"),
                     "--params-file", str(ROOT / "config" / "sim.yaml"),
                     "-p", "record_in_process:=false"])
    try:
        node = SimulatorNode()
        period_ns = round(node.node_cfg.republish_period * 1e9)
        timers = list(node.timers)
        assert period_ns in [t.timer_period_ns for t in timers]
        sent: list[int] = []
        real = node._pub_state.publish
        node._pub_state.publish = lambda msg: (sent.append(msg.step), real(msg))
        for timer in timers:  # the start-up state went out just now: this round may skip
            timer.callback()
        sent.clear()
        for _ in range(5):
            for timer in timers:
                timer.callback()
        assert sent == [0] * 5
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_free_running_mode_steps_without_commands(client: Node, nodes) -> None:
    nodes([*NODE, "-p", "simulator:lockstep:=false"], "sim", env=_env())
    driver = LockstepDriver(client, 0)
    assert spin_until(client, lambda: driver.last is not None and driver.last.step > 50, 60)


@pytest.mark.parametrize(
    ("override", "message"),
    [("bar.mass:=-0.171", "bar: mass must be a finite number > 0, got -0.171"),
     ("simulator:sim.physics_dt:=0.0", "sim: physics_dt must be a finite number > 0, got 0.0"),
     ("simulator:sim.control_dt:=0.00015", "control_dt (0.00015) must be a whole multiple")],
)
def test_bad_parameter_exits_non_zero_with_one_line(override: str, message: str) -> None:
    result = subprocess.run([*NODE, "-p", override], cwd=ROOT, env=_env(), capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("simulator: configuration error:") and message in lines[0]


def test_the_node_settings_refuse_bad_values() -> None:
    from swingup_sim.simulator_node import NodeConfig

    with pytest.raises(ValueError, match="command_timeout must be a finite number > 0"):
        NodeConfig(command_timeout=0.0)


def test_launcher_script_runs_the_installed_node() -> None:
    installed = ROOT / "install" / "swingup_sim" / "lib" / "swingup_sim" / "simulator"
    if not installed.exists() or not (ROOT / "scripts" / "_env.sh").exists():
        pytest.skip("swingup_sim is not built into install/ yet (scripts/setup)")
    result = subprocess.run([str(ROOT / "scripts" / "simulator"), "-p", "bar.mass:=-1.0"],
                            cwd="/", env=ros_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "bar: mass must be a finite number > 0" in result.stderr
