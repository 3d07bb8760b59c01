"""The controller node as its own process over DDS: lockstep answers, the ExecuteRegrasp
action (typed outcome, cancel), the latched phase, bad config.

Starts the installed executable when the workspace has it, else the same ``main`` through
``python -m`` (the library is on PYTHONPATH). Waits are guards with generous wall-clock
limits, never measurements.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
msgs = pytest.importorskip("swingup_interfaces.msg")
actions = pytest.importorskip("swingup_interfaces.action")
from action_msgs.msg import GoalStatus  # noqa: E402
from conftest import ros_env  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from swingup_controller.algorithm import Phase, RegraspController, RegraspGoal  # noqa: E402
from swingup_controller.config import ControllerConfig  # noqa: E402
from swingup_controller.outcome import Outcome, Reason  # noqa: E402
from swingup_core.bar import BarParams  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]
EXE = ROOT / "install" / "swingup_controller" / "lib" / "swingup_controller" / "controller"
#: identify off: the peer here is Algorithm 1's side of the lockstep (no /joint_states, so
#: no probe); the probe over the graph is test_graph_identify's.
PARAMS = ["--params-file", str(ROOT / "config" / "bar.yaml"),
          "--params-file", str(ROOT / "config" / "controller.yaml"),
          "-p", "controller.identify:=false"]
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: A late joiner asks for a history of 10: the writer's depth 1 must leave it one message.
LATE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
Execute = actions.ExecuteRegrasp
PAPER = {"theta_goal": math.radians(-110.0), "pitch": math.radians(130.0), "gain": 80.0,
         "impact": 5.0, "tolerance": 0.005, "timeout": 3.0}


def _command(*ros_args: str) -> list[str]:
    head = [str(EXE)] if EXE.exists() else [sys.executable, "-m",
                                            "swingup_controller.controller_node"]
    return [*head, "--ros-args", *PARAMS, *ros_args]


def _env() -> dict[str, str]:
    env = ros_env()
    paths = [str(ROOT / "src" / "swingup_sim"), str(ROOT / "src" / "swingup_controller")]
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")])
    return env


class Peer(Node):
    """The simulator's and the supervisor's side: states, commands, the action."""

    def __init__(self) -> None:
        super().__init__("ctrl_test_peer")
        self.commands: list = []
        self.feedback: list[int] = []
        self.pub = self.create_publisher(msgs.ObjectState, "/swingup/object_state", QOS)
        self.create_subscription(msgs.GripperCommand, "/swingup/command",
                                 self.commands.append, QOS)
        self.execute = ActionClient(self, Execute, "/swingup/controller/execute")

    def state(self, step: int, episode: int = 1, t: float | None = None) -> msgs.ObjectState:
        t = step * 0.001 if t is None else t
        msg = msgs.ObjectState(step=step, episode=episode, theta=math.radians(80.0),
                               phi=math.radians(-150.0), psi=math.radians(130.0),
                               theta_goal=math.radians(-110.0))
        _set_stamp(msg, t)
        return msg

    def exchange(self, msg: msgs.ObjectState, timeout: float = 10.0):
        """Publish one state (again every 0.2 s, as the simulator does) until answered."""
        n = len(self.commands)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.pub.publish(msg)
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                rclpy.spin_once(self, timeout_sec=0.02)
                for cmd in self.commands[n:]:
                    if cmd.step == msg.step and cmd.episode == msg.episode:
                        return cmd
        raise AssertionError(f"no command for step {msg.step} within {timeout} s")

    def wait(self, future, timeout: float = 30.0):
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.02)
        assert future.done(), "no answer"
        return future.result()

    def until(self, predicate, timeout: float = 10.0) -> bool:
        """Spin until ``predicate`` holds (the feedback topic may trail the result)."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.02)
        return bool(predicate())

    def send(self, episode: int = 1, **fields: float):
        """Send a goal; its handle once accepted (every goal is: refusals are results)."""
        assert self.execute.wait_for_server(timeout_sec=30.0), "no execute action"
        goal = Execute.Goal(episode=episode, **{**PAPER, **fields})
        handle = self.wait(self.execute.send_goal_async(
            goal, feedback_callback=lambda f: self.feedback.append(f.feedback.phase.phase)))
        assert handle.accepted
        return handle

    def result(self, handle):
        return self.wait(handle.get_result_async())


def _set_stamp(msg, t: float) -> None:
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = round((t - int(t)) * 1e9)


@pytest.fixture
def peer():
    rclpy.init()
    node = Peer()
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def test_answers_every_state_runs_algorithm_1_and_a_cancel_aborts(nodes, peer):
    # The paper's gripper: the kick of eq. (20) at the first step. Through the default one
    # a goal without the arm's line (the ideal arm) first waits for the jaws to let go
    # (RegraspController._impact_step; test_ctrl_state_machine).
    proc = nodes(_command("-p", "controller.gripper_tau_s:=0.0",
                          "-p", "controller.gripper_delay_s:=0.0"), "controller", env=_env())
    first = peer.exchange(peer.state(0), timeout=30.0)
    assert first.phase == msgs.GripperCommand.IDLE and first.normal_force > 0.0
    again = peer.exchange(peer.state(0))
    assert again.normal_force == first.normal_force  # a re-published state: same answer
    handle = peer.send()
    impact = peer.exchange(peer.state(1))
    assert impact.phase == msgs.GripperCommand.IMPACT
    assert impact.pivot_acceleration == pytest.approx(-5.0)  # eq. (20) with our g
    assert peer.exchange(peer.state(2)).phase == msgs.GripperCommand.IMPACT
    busy = peer.result(peer.send(theta_goal=0.5, pitch=0.0))
    assert busy.status == GoalStatus.STATUS_ABORTED
    assert (busy.result.outcome.outcome, busy.result.outcome.reason) == (
        Outcome.REFUSED, Reason.BUSY)
    assert "busy" in busy.result.outcome.text
    cancel = peer.wait(handle.cancel_goal_async())
    assert len(cancel.goals_canceling) == 1
    done = peer.result(handle)
    assert done.status == GoalStatus.STATUS_CANCELED
    res = done.result
    assert (res.outcome.outcome, res.outcome.reason) == (Outcome.FAILED, Reason.CANCELED)
    assert res.final_phase == msgs.GripperCommand.ABORTED and res.final_step == 2
    aborted = peer.exchange(peer.state(3))  # the cancel clamps and brakes at once
    assert aborted.phase == msgs.GripperCommand.ABORTED and aborted.normal_force > 10.0
    assert peer.until(lambda: peer.feedback[-1:] == [msgs.GripperCommand.ABORTED])
    assert peer.feedback[0] == msgs.GripperCommand.IMPACT
    assert proc.alive()


def test_lost_state_aborts_with_its_code(nodes, peer):
    nodes(_command(), "controller", env=_env())
    peer.exchange(peer.state(0), timeout=30.0)
    handle = peer.send()
    assert peer.exchange(peer.state(1)).phase == msgs.GripperCommand.IMPACT
    assert peer.exchange(peer.state(5)).phase == msgs.GripperCommand.ABORTED
    done = peer.result(handle)
    assert done.status == GoalStatus.STATUS_ABORTED
    res = done.result
    assert (res.outcome.outcome, res.outcome.reason) == (Outcome.FAILED, Reason.LOST_STATE)
    assert "lost state" in res.outcome.text and res.final_step == 5
    assert math.isnan(res.energy_error_final) and math.isnan(res.catch_time)


def test_a_refused_goal_ends_at_once_with_its_code(nodes, peer):
    nodes(_command(), "controller", env=_env())
    done = peer.result(peer.send(pitch=math.nan))
    assert done.status == GoalStatus.STATUS_ABORTED
    outcome = done.result.outcome
    assert (outcome.outcome, outcome.reason) == (Outcome.REFUSED, Reason.BAD_REQUEST)
    assert "finite" in outcome.text


def test_a_late_phase_subscriber_learns_the_current_phase(nodes, peer):
    """Issue 15 item 9: transient local with depth 1, so the current phase, not IMPACT."""
    nodes(_command(), "controller", env=_env())
    peer.exchange(peer.state(0), timeout=30.0)
    handle = peer.send()
    assert peer.exchange(peer.state(1)).phase == msgs.GripperCommand.IMPACT
    peer.wait(handle.cancel_goal_async())
    assert peer.result(handle).status == GoalStatus.STATUS_CANCELED
    late: list = []
    peer.create_subscription(msgs.ControllerPhase, "/swingup/controller/phase",
                             late.append, LATE)
    deadline = time.monotonic() + 30.0
    while not late and time.monotonic() < deadline:
        rclpy.spin_once(peer, timeout_sec=0.05)
    for _ in range(20):  # anything else stored would arrive with the first one
        rclpy.spin_once(peer, timeout_sec=0.02)
    assert [m.phase for m in late] == [msgs.GripperCommand.ABORTED]
    assert late[0].episode == 1 and late[0].outcome.reason == Reason.CANCELED


def _fill(msg, s, t: float) -> None:
    """An ObjectState from the simulator library's state (what the simulator node sends)."""
    _set_stamp(msg, t)
    for name in ("step", "episode", "theta", "theta_dot", "phi", "phi_dot", "psi",
                 "theta_goal", "energy", "energy_goal", "friction_torque", "holding_torque",
                 "normal_force", "pivot_position", "pivot_velocity", "pivot_acceleration",
                 "pivot_reaction", "linear_slip", "linear_slip_count", "safe_stop"):
        setattr(msg, name, getattr(s, name))
    msg.contact = int(s.contact)


def _shipped_config() -> ControllerConfig:
    """The node's configuration: config/controller.yaml (the dataclass's defaults once they
    are read from it, which makes ``load`` unnecessary)."""
    try:
        from swingup_controller.config import load
    except ImportError:
        return ControllerConfig()
    return load([ROOT / "config" / "controller.yaml"])


def test_a_regrasp_over_the_action_reports_algorithm_1s_own_figures(nodes, peer):
    """The paper's first case, the simulator library stepped here in lockstep with the node:
    the result is a success whose catch time and E - E_d at the catch are the library's,
    bit for bit (issue 15 item 8: the same every run, never NaN on success)."""
    from swingup_sim.simulator import SimConfig, Simulator
    from swingup_studies.headless import plan_regrasp

    # The ideal arm (limits none): this is about the node reproducing the library bit for
    # bit, on a run that needs 3.1x the elbow's speed limit on today's law.
    bar, sim_cfg, cfg = BarParams(), SimConfig(limits="none"), _shipped_config()
    theta_o = math.radians(80.0)
    plan = plan_regrasp(theta_o, PAPER["theta_goal"], PAPER["pitch"], bar, cfg, sim_cfg)
    sim = Simulator(bar, sim_cfg, first_episode=40)
    expected = RegraspController(bar, cfg)
    s = sim.reset(theta_o, plan.pitch, plan.theta_goal, plan.pivot_x)
    line = plan.goal_fields()  # the arm's line: both run the law within the arm's limits
    assert expected.arm(RegraspGoal(s.episode, plan.theta_goal, plan.pitch, **line))[0]
    assert expected.limiter is not None

    nodes(_command(), "controller", env=_env())
    peer.exchange(peer.state(0, episode=s.episode - 1), timeout=30.0)
    handle = peer.send(episode=s.episode, theta_goal=plan.theta_goal, pitch=plan.pitch,
                       pivot_x=line["pivot_x"], pivot_height=line["pivot_z"],
                       gripper_length=line["gripper_length"], travel_min=line["travel_min"],
                       travel_max=line["travel_max"])
    msg = msgs.ObjectState()
    for _ in range(5000):
        _fill(msg, s, s.t)
        cmd = peer.exchange(msg)
        mine = expected.update(s)
        assert (cmd.phase, cmd.pivot_acceleration) == (mine.phase, mine.pivot_acceleration)
        if cmd.phase in (msgs.GripperCommand.DONE, msgs.GripperCommand.ABORTED):
            break
        s = sim.step(cmd.pivot_acceleration, cmd.normal_force)
    done = peer.result(handle)
    assert done.status == GoalStatus.STATUS_SUCCEEDED
    res, rec = done.result, expected.record
    assert (res.outcome.outcome, res.outcome.reason) == (Outcome.SUCCESS, Reason.NONE)
    assert res.final_phase == msgs.GripperCommand.DONE and res.final_step == s.step
    assert math.isfinite(res.energy_error_final)
    assert res.energy_error_final == rec.energy_error_at_catch
    assert res.catch_time == pytest.approx(rec.catch_time, abs=1e-9)  # stamps: whole ns
    assert res.peak_pivot_acceleration == rec.peak_pivot_acceleration
    assert (res.theta_final, res.theta_dot_final) == (rec.theta_final, rec.theta_dot_final)
    assert peer.until(lambda: len(peer.feedback) >= 5)
    assert peer.feedback == [msgs.GripperCommand.IMPACT, msgs.GripperCommand.SWING,
                             msgs.GripperCommand.CATCH, msgs.GripperCommand.BRAKE,
                             msgs.GripperCommand.DONE]


def test_every_abort_of_algorithm_1_maps_to_its_code():
    """The node's map from Algorithm 1's abort reasons to RegraspOutcome codes, on the abort
    paths a sequence of states reaches (a reworded reason would fall to OTHER and fail)."""
    from swingup_controller.controller_node import verdict

    cfg = ControllerConfig()
    pitch, goal = math.radians(130.0), math.radians(-110.0)

    class S:
        def __init__(self, step: int, t: float, psi: float = pitch, slip: bool = False,
                     episode: int = 1) -> None:
            self.step, self.t, self.episode, self.psi = step, t, episode, psi
            self.theta, self.theta_dot = math.radians(80.0), 0.0
            self.phi, self.phi_dot = self.theta + psi, 0.0
            self.contact, self.pivot_velocity, self.linear_slip = 0, 0.0, slip

    def run(states, cancel: bool = False):
        c = RegraspController(BarParams(), cfg)
        assert c.arm(RegraspGoal(1, goal, pitch, timeout=0.01))[0]
        for state in states:
            c.update(state)
        if cancel:
            c.cancel("by the client")
        assert c.phase == Phase.ABORTED, c.record.reason
        v = verdict(c.record)
        return v.outcome, v.reason

    dt = cfg.control_period_s
    assert run([S(0, 0.0), S(3, 3 * dt)]) == (Outcome.FAILED, Reason.LOST_STATE)
    assert run([S(0, 0.0), S(1, dt, slip=True)]) == (Outcome.FAILED, Reason.LINEAR_SLIP)
    assert run([S(k, k * dt) for k in range(20)]) == (Outcome.FAILED, Reason.NO_CATCH)
    assert run([S(0, 0.0)], cancel=True) == (Outcome.FAILED, Reason.CANCELED)
    assert run([S(0, 0.0, psi=0.5)]) == (Outcome.FAILED, Reason.OTHER)  # pitch mismatch


@pytest.mark.parametrize(
    "override, words",
    [("controller:\n      gain: -1.0", "gain must be"),
     ("controller:\n      gian: 80.0", "unknown parameter"),
     ("controller:\n      law: bare", "law must be one of"),
     ("bar:\n      mass: 0.0", "mass must be")],
)
def test_bad_parameter_exits_with_one_line(override, words, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"/**:\n  ros__parameters:\n    {override}\n")
    done = subprocess.run(_command("--params-file", str(bad)), env=_env(), cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert lines and words in lines[-1], done.stderr
    assert lines[-1].startswith("controller: ")
