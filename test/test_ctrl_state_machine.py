"""Algorithm 1 as a state machine: transitions, holds, duplicates and every abort reason."""

from __future__ import annotations

import dataclasses
import math

import pytest

from swingup_controller.algorithm import RELEASE_DRAG, Phase, RegraspController, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.outcome import Reason
from swingup_controller.pitch import model_plant
from swingup_controller.rollout import ModelPlant, ModelState, run
from swingup_core.bar import BarParams, drive_torque

BAR = BarParams()
CFG = ControllerConfig()
D = math.radians
THETA_O, THETA_D, PSI = D(80), D(-110), D(130)
DT = CFG.control_period_s


def _armed(cfg: ControllerConfig = CFG, **goal) -> tuple[RegraspController, ModelPlant]:
    plant = ModelPlant(BAR, friction=True)
    plant.reset(THETA_O, PSI, THETA_D)
    ctl = RegraspController(BAR, cfg)
    values = {"episode": plant.state.episode, "theta_goal": THETA_D, "pitch": PSI, **goal}
    ok, message = ctl.arm(RegraspGoal(**values))
    assert ok, message
    return ctl, plant


def _drive(ctl: RegraspController, plant: ModelPlant, steps: int) -> list[Phase]:
    phases = []
    for _ in range(steps):
        cmd = ctl.update(plant.state.plant_state())
        phases.append(cmd.phase)
        plant.step(cmd.pivot_acceleration, cmd.normal_force)
    return phases


def test_idle_holds_and_brakes():
    ctl = RegraspController(BAR, CFG)
    state = ModelState(phi=D(20), psi=PSI, theta=D(-110), pivot_velocity=0.5).plant_state()
    cmd = ctl.update(state)
    assert cmd.phase == Phase.IDLE
    assert cmd.pivot_acceleration < 0.0  # braking the moving pivot
    for a in (0.0, cmd.pivot_acceleration):  # clamp of line 11 through the brake
        assert cmd.normal_force * BAR.gamma > abs(drive_torque(BAR, D(20), a))
    still = ctl.update(state._replace(step=1, pivot_velocity=0.0))
    assert still.pivot_acceleration == 0.0 and still.normal_force > 0.0


def test_full_sequence_in_order():
    ctl, plant = _armed()
    result = run(ctl, plant, None, 5.0)
    assert result.phase == Phase.DONE
    seen: list[Phase] = []
    ctl2, plant2 = _armed()
    run(ctl2, plant2, None, 5.0, observer=lambda s, c: seen.append(c.phase))
    order = [p for i, p in enumerate(seen) if i == 0 or seen[i - 1] != p]
    assert order == [Phase.IMPACT, Phase.SWING, Phase.CATCH, Phase.BRAKE, Phase.DONE]
    rec = ctl2.record
    assert rec.catch_time > 0.0 and rec.peak_pivot_acceleration > CFG.impact
    assert abs(rec.theta_final - THETA_D) < D(0.5)


def test_impact_lasts_delta_t():
    """Line 5 on the paper's gripper: Delta t from the first step."""
    ctl, plant = _armed(dataclasses.replace(CFG, gripper_tau_s=0.0, gripper_delay_s=0.0))
    phases = _drive(ctl, plant, 40)
    n_impact = phases.count(Phase.IMPACT)
    assert n_impact == round(CFG.impact_duration_s / CFG.control_period_s)
    assert phases[n_impact] == Phase.SWING


def test_impact_lasts_delta_t_after_the_lagging_jaws_let_go():
    """Through the gripper's delay and lag the jaws open late from the reset's clamp: the
    pivot waits at rest (a kick on a held bar only spends travel), and Delta t counts from
    the step the modelled force has fallen to where the jaws' drag 2 nu f_N is
    RELEASE_DRAG of the impact's drive torque: after the delay, tau ln(f_max / f_free)."""
    ctl, _ = _armed()
    assert ctl.gripper.active
    plant = model_plant(BAR, CFG, friction=True)  # the jaws as the controller models them
    plant.reset(THETA_O, PSI, THETA_D)
    phi_o = plant.state.phi
    commands = []
    for _ in range(80):
        cmd = ctl.update(plant.state.plant_state())
        commands.append(cmd)
        plant.step(cmd.pivot_acceleration, cmd.normal_force)
    impact = [c for c in commands if c.phase == Phase.IMPACT]
    assert commands[len(impact)].phase == Phase.SWING
    assert all(c.phase == Phase.IMPACT for c in commands[:len(impact)])
    waited = [c for c in impact if c.pivot_acceleration == 0.0]
    assert impact[:len(waited)] == waited  # the wait, then the kick
    kicks = {c.pivot_acceleration for c in impact[len(waited):]}
    assert kicks == {ctl._impact_accel}
    assert len(impact) - len(waited) == round(CFG.impact_duration_s / CFG.control_period_s)
    free = RELEASE_DRAG * abs(drive_torque(BAR, phi_o, ctl._impact_accel)) / (
        2.0 * BAR.nu)
    model = ctl.gripper
    release = min(c.normal_force for c in waited)  # the command the jaws open toward
    expected = model.delay_steps + math.log(
        (CFG.max_normal_force - release) / (free - release)) * model.tau / DT
    assert len(waited) == pytest.approx(expected, abs=1.0)


@pytest.mark.parametrize("paper_gripper", [True, False], ids=["paper's gripper", "default"])
def test_waits_for_its_episode(paper_gripper):
    """Then kicks at once on the paper's gripper; through the lagging one (on the ideal
    arm) the pivot first waits for the jaws to let go, with the release force commanded."""
    cfg = dataclasses.replace(CFG, gripper_tau_s=0.0, gripper_delay_s=0.0) if paper_gripper \
        else CFG
    plant = ModelPlant(BAR)
    plant.reset(THETA_O, PSI, THETA_D)
    ctl = RegraspController(BAR, cfg)
    assert ctl.arm(RegraspGoal(plant.state.episode + 1, THETA_D, PSI))[0]
    cmd = ctl.update(plant.state.plant_state())  # still the old episode: held
    assert cmd.phase == Phase.IMPACT and cmd.pivot_acceleration == 0.0
    held = cmd.normal_force
    plant.reset(THETA_O, PSI, THETA_D)
    cmd = ctl.update(plant.state.plant_state())
    assert cmd.phase == Phase.IMPACT
    assert abs(cmd.pivot_acceleration) == (cfg.impact if paper_gripper else 0.0)
    assert cmd.normal_force < 0.1 * held  # the release commanded at once either way


def test_duplicate_step_same_command_no_advance():
    ctl, plant = _armed()
    _drive(ctl, plant, 25)
    first = ctl.update(plant.state.plant_state())
    steps = ctl.record.steps
    again = ctl.update(plant.state.plant_state())
    assert again == first and ctl.record.steps == steps


def test_arm_refused_while_busy_and_for_bad_goals():
    ctl, plant = _armed()
    _drive(ctl, plant, 5)
    ok, message = ctl.arm(RegraspGoal(plant.state.episode, THETA_D + 0.1, PSI))
    assert not ok and "busy" in message
    # The same arming again (its answer was lost) is accepted as what it already is.
    assert ctl.arm(ctl.goal)[0] and ctl.active
    fresh = RegraspController(BAR, CFG)
    assert not fresh.arm(RegraspGoal(1, math.nan, PSI))[0]
    ok, message = fresh.arm(RegraspGoal(1, THETA_D, PSI, gain=-3.0))
    assert not ok and "gain" in message
    assert fresh.arm(RegraspGoal(1, THETA_D, PSI, gain=math.nan))[0]  # NaN = default


def test_abort_on_timeout():
    ctl, plant = _armed(timeout=0.05)
    phases = _drive(ctl, plant, 80)
    assert phases[-1] == Phase.ABORTED and ctl.record.reason == Reason.NO_CATCH
    assert "timeout" in ctl.record.text
    assert phases.index(Phase.ABORTED) == 51  # 0.05 s of sim time, whatever the wall clock


def test_abort_on_settle_timeout():
    cfg = dataclasses.replace(CFG, settle_timeout_s=0.002, rest_velocity=1e-9)
    ctl, plant = _armed(cfg)
    run(ctl, plant, None, 5.0)
    assert ctl.phase == Phase.ABORTED and ctl.record.reason == Reason.NOT_SETTLED
    assert "not at rest" in ctl.record.text


def test_cancel():
    ctl, plant = _armed()
    _drive(ctl, plant, 30)
    assert ctl.cancel("operator")
    cmd = ctl.update(plant.state.plant_state())
    assert cmd.phase == Phase.ABORTED and ctl.record.reason == Reason.CANCELED
    assert "cancelled: operator" in ctl.record.text
    assert cmd.normal_force > 10.0  # clamped
    assert not ctl.cancel("again")
    assert not RegraspController(BAR, CFG).cancel("idle")


def test_abort_on_linear_slip():
    ctl, plant = _armed()
    _drive(ctl, plant, 30)
    cmd = ctl.update(plant.state.plant_state()._replace(linear_slip=True))
    assert cmd.phase == Phase.ABORTED and ctl.record.reason == Reason.LINEAR_SLIP
    assert "linear slip" in ctl.record.text


@pytest.mark.parametrize(
    "change, words",
    [
        ({"step": 2}, "step"),  # a step skipped
        ({"step": -2}, "step"),  # an older state (-1 is the answered one: a duplicate)
        ({"t": 0.01}, "since the previous state"),  # stale by sim time
        ({"episode": 1}, "episode changed"),  # the simulator was reset under us
    ],
)
def test_abort_on_lost_state(change, words):
    ctl, plant = _armed()
    _drive(ctl, plant, 30)
    state = plant.state
    values = {k: (getattr(state, k) + v if k != "episode" else state.episode + v)
              for k, v in change.items()}
    cmd = ctl.update(state.plant_state()._replace(**values))
    assert cmd.phase == Phase.ABORTED and ctl.record.reason == Reason.LOST_STATE
    assert "lost state" in ctl.record.text and words in ctl.record.text


def test_abort_on_pitch_mismatch():
    plant = ModelPlant(BAR)
    plant.reset(THETA_O, PSI + 0.1, THETA_D)
    ctl = RegraspController(BAR, CFG)
    ctl.arm(RegraspGoal(plant.state.episode, THETA_D, PSI))
    assert ctl.update(plant.state.plant_state()).phase == Phase.ABORTED
    assert ctl.record.reason == Reason.OTHER and "pitch" in ctl.record.text


def test_abort_when_the_clamp_loses_the_bar():
    ctl, plant = _armed()
    cmd = ctl.update(plant.state.plant_state())
    for _ in range(round(CFG.timeout_s / CFG.control_period_s)):  # bounded: fail, not spin
        if cmd.phase == Phase.CATCH:
            break
        plant.step(cmd.pivot_acceleration, cmd.normal_force)
        cmd = ctl.update(plant.state.plant_state())
    assert cmd.phase == Phase.CATCH, f"no catch within the timeout: {cmd.phase.name}"
    away = dataclasses.replace(plant.state, step=plant.state.step + 1, t=plant.state.t + 0.001,
                               theta=THETA_D + D(5), theta_dot=3.0, contact=1)
    assert ctl.update(away.plant_state()).phase == Phase.ABORTED
    assert ctl.record.reason == Reason.CLAMP_LOST and "lost the bar" in ctl.record.text


def test_after_done_holds():
    ctl, plant = _armed()
    run(ctl, plant, None, 5.0)
    assert ctl.phase == Phase.DONE
    plant.step(0.0, 50.0)
    cmd = ctl.update(plant.state.plant_state())
    assert cmd.phase == Phase.DONE and abs(cmd.pivot_acceleration) < 1e-9
    assert 0.0 < cmd.normal_force < CFG.max_normal_force  # gravity only, with line 11's margin
