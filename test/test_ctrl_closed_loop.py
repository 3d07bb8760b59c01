"""Closed loop against the simulator library (UR5 + bar, Pinocchio): the paper's two cases.

The paper's cases need about 0.6-0.7 m of horizontal pivot travel (the swing-up runs the
pivot toward -x, the swing-down toward +x), more than the 0.37 m either way the UR5 has from
the simulator's default pivot; each run here starts the pivot near the end of the arm's
horizontal range opposite to the motion (SimConfig auto_pivot false), which leaves 0.74 m.
The numbers measured are printed (pytest -s shows them).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import statistics

import pytest

from swingup_controller.algorithm import Phase, RegraspController, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.grip import swing_force
from swingup_controller.impact import goal_direction, impact_acceleration, paper_direction
from swingup_controller.outcome import Reason
from swingup_controller.rollout import ModelPlant, run
from swingup_core import arm as arm_model
from swingup_core.bar import BarParams, energy, goal_energy, wrap
from swingup_sim.simulator import SimConfig, Simulator

BAR = BarParams()
# The paper's gripper (its force changes at once) on both sides, as its ideal arm below:
# these are the paper's cases under the paper's assumptions (the gripper as an actuator,
# the default, is test_ctrl_grip_ahead's).
CFG = dataclasses.replace(ControllerConfig(), gripper_tau_s=0.0, gripper_delay_s=0.0)
PAPER = dataclasses.replace(CFG, law="paper")
D = math.radians
PSI = D(130)
CASE_1 = (D(80), D(-110), +1)  # swing-up; the pivot runs toward -x: start at the +x end
CASE_2 = (D(-80), D(110), -1)  # swing-down; toward +x: start at the -x end
PAPER_CATCH_S = 0.33


def _sim(friction: bool, start_end: int) -> Simulator:
    probe = Simulator(BAR, SimConfig())
    geo = probe.arm.geometry
    _, z = arm_model.default_pivot(geo, PSI)
    lo, hi = arm_model.travel_limits(geo, z, PSI, probe.cfg.singularity_margin)
    x = hi - 0.005 if start_end > 0 else lo + 0.005
    # The paper's ideal arm (limits none): these are the paper's cases on the paper's law,
    # which needs 3.1x the UR5 elbow's speed limit (the default limits urdf would stop it).
    return Simulator(BAR, SimConfig(friction_enabled=friction, auto_pivot=False, pivot_x=x,
                                    pivot_z=z, limits="none", gripper="ideal"))


def _run(case, friction: bool, cfg: ControllerConfig, observer=None):
    theta_o, theta_d, end = case
    sim = _sim(friction, end)
    sim.reset(theta_o, PSI, theta_d)
    ctl = RegraspController(BAR, cfg)
    result = run(ctl, sim, RegraspGoal(sim.state.episode, theta_d, PSI), 4.0, observer)
    return result, sim, ctl


def _report(name, result, sim):
    print(f"\n{name}: {result.phase.name} ({result.text}), catch {result.catch_time:.3f} s, "
          f"theta_final {math.degrees(sim.state.theta):.3f} deg, theta_dot "
          f"{sim.state.theta_dot:.4f} rad/s, peak |a| {result.peak_pivot_acceleration:.1f} "
          f"m/s^2, pivot {result.pivot_excursion[0]:+.3f}..{result.pivot_excursion[1]:+.3f} m, "
          f"linear slip steps {sim.state.linear_slip_count}")


def test_friction_off_case_1_catches_at_the_papers_time():
    """Bare law eq. (18), frictionless pivot: the catch (eq. 22) within 10 % of 0.33 s.

    A frictionless joint cannot be clamped, so after the catch the bar swings on and the
    controller aborts ("the clamp lost the bar"): success here is reaching the ellipse.
    """
    result, sim, _ = _run(CASE_1, False, PAPER)
    _report("friction off, case 1", result, sim)
    assert math.isfinite(result.catch_time)
    assert abs(result.catch_time - PAPER_CATCH_S) <= 0.1 * PAPER_CATCH_S


def test_friction_off_case_2_catches():
    result, sim, ctl = _run(CASE_2, False, PAPER)
    _report("friction off, case 2", result, sim)
    assert math.isfinite(result.catch_time) and result.catch_time < 1.0
    assert abs(ctl.record.energy_error_at_catch) < 1e-3


@pytest.mark.parametrize("case", [CASE_1, CASE_2], ids=["case1", "case2"])
def test_friction_off_model_plant_done(case):
    """On the ideal-pivot model with a frictionless swing but a working clamp: DONE."""
    theta_o, theta_d, _ = case
    plant = ModelPlant(BAR, friction=False)
    plant.reset(theta_o, PSI, theta_d)
    result = run(RegraspController(BAR, PAPER), plant, RegraspGoal(1, theta_d, PSI), 4.0)
    assert result.phase == Phase.DONE
    assert abs(wrap(result.theta_final - theta_d)) <= D(0.5)


@pytest.mark.parametrize("case", [CASE_1, CASE_2], ids=["case1", "case2"])
def test_friction_on_both_cases_succeed(case):
    """Friction on (eq. 7), default compensated law: DONE within 0.5 deg and 0.05 rad/s."""
    result, sim, _ = _run(case, True, CFG)
    _report(f"friction on, {'case 1' if case is CASE_1 else 'case 2'}", result, sim)
    assert result.phase == Phase.DONE, result.text
    assert abs(wrap(sim.state.theta - case[1])) <= D(0.5)
    assert abs(sim.state.theta_dot) <= 0.05
    assert sim.state.linear_slip_count == 0
    assert abs(result.catch_time - PAPER_CATCH_S) <= 0.1 * PAPER_CATCH_S or case is CASE_2


@pytest.mark.parametrize("case", [CASE_1, CASE_2], ids=["case1", "case2"])
def test_bare_law_stalls_with_friction(case):
    """The paper's bare law with friction on settles below E_d and never catches.

    On the ideal-pivot model (the simulator's arm would run out of workspace first).
    """
    theta_o, theta_d, _ = case
    plant = ModelPlant(BAR, friction=True)
    plant.reset(theta_o, PSI, theta_d)
    e_d = goal_energy(BAR, wrap(theta_d + PSI))
    deficits = []

    def watch(state, cmd):
        if cmd.phase == Phase.SWING and state.t > 1.0:
            deficits.append(energy(BAR, state.phi, state.phi_dot) - e_d)

    bare = run(RegraspController(BAR, PAPER), plant, RegraspGoal(1, theta_d, PSI), 3.5, watch)
    print(f"\nbare law, friction on: {bare.phase.name} ({bare.text}); E - E_d after 1 s "
          f"{min(deficits):.2e}..{max(deficits):.2e} J")
    assert bare.phase == Phase.ABORTED and bare.reason == Reason.NO_CATCH
    assert max(deficits) < 0.0  # short of the goal's energy all along


@pytest.mark.parametrize("case", [CASE_1, CASE_2], ids=["case1", "case2"])
def test_lyapunov_never_rises_during_swing(case):
    """Eq. (19) with the bare law and friction off: V = (E - E_d)^2 / 2 does not rise.

    In discrete time (a held for 1 ms while phi_dot cos phi changes) V may rise by round-off
    and second-order terms; the tolerance is 1e-5 of V at the start of the swing.
    """
    theta_d = case[1]
    e_d = goal_energy(BAR, wrap(theta_d + PSI))
    values = []

    def watch(state, cmd):
        if cmd.phase == Phase.SWING:
            values.append(0.5 * (state.energy - e_d) ** 2)

    _run(case, False, PAPER, watch)
    assert len(values) > 100
    rises = [b - a for a, b in itertools.pairwise(values)]
    print(f"\nLyapunov: {len(values)} swing steps, V0 {values[0]:.3e} J^2, largest rise "
          f"{max(rises):.2e} J^2 ({max(rises) / values[0]:.1e} of V0), final {values[-1]:.1e}")
    assert max(rises) <= 1e-5 * values[0]
    assert values[-1] < 1e-4 * values[0]


@pytest.mark.parametrize("case", [CASE_1, CASE_2], ids=["case1", "case2"])
def test_impact_moves_the_bar_toward_the_goal(case):
    """In the simulator, the kick of eq. (20) with our g adds phi_dot in the goal direction;
    in case 1 the paper's printed sign leaves the bar stuck in the jaws."""
    theta_o, theta_d, end = case
    phi_o, phi_d = wrap(theta_o + PSI), wrap(theta_d + PSI)

    def kick(a: float) -> float:
        sim = _sim(True, end)
        sim.reset(theta_o, PSI, theta_d)
        for _ in range(round(CFG.impact_duration_s / CFG.control_period_s)):
            s = sim.state
            sim.step(a, swing_force(BAR, s.phi, s.phi_dot, a, True, 1.0, 0.0, 100.0))
        return sim.state.phi_dot

    ours = impact_acceleration(CFG.impact, phi_o, phi_d)
    s = goal_direction(phi_o, phi_d)
    assert (kick(ours) - kick(0.0)) * s > 0.0
    assert kick(ours) * s > 0.0
    if case is CASE_1:
        assert paper_direction(phi_o) * CFG.impact == -ours
        assert abs(kick(-ours)) < 1e-9  # the paper's sign: the bar does not break free


@pytest.mark.parametrize(("margin", "slips"), [(1.02, False), (0.98, True)])
def test_the_swing_grip_holds_at_the_slip_bound(margin, slips):
    """Eq. (11) in closed loop at its bound (case 1, friction on, the simulator as referee).

    The simulator's jaws carry 2 mu f_N (two jaws), the controller sizes f_N with mu: with
    the plant's mu halved, ``grip_margin`` is the margin against linear slip itself. The
    loop runs at the simulator's substep (10 kHz), so the force is sized at the state where
    the reaction is checked (the in-period excursion at 1 ms is up to 20 %): 2 % above the
    bound holds the bar through impact and swing to DONE, at the bound for most of the swing,
    2 % below loses it at once. The
    paper's cases at the default margins peak at 0.61 of the capacity, too far from the
    bound to notice a term of eq. (9) missing (issue 18).
    """
    theta_o, theta_d, end = CASE_1
    dt = 1e-4
    probe = _sim(True, end).cfg
    plant_bar = dataclasses.replace(BAR, mu=BAR.mu / 2.0)
    sim = Simulator(plant_bar, dataclasses.replace(probe, control_dt=dt))
    sim.reset(theta_o, PSI, theta_d)
    cfg = dataclasses.replace(CFG, grip_margin=margin, control_period_s=dt)
    use = []

    def watch(state, cmd):
        if state.step and cmd.phase in (Phase.IMPACT, Phase.SWING):
            use.append(state.pivot_reaction / (2.0 * plant_bar.mu * state.normal_force))

    result = run(RegraspController(BAR, cfg), sim, RegraspGoal(sim.state.episode, theta_d, PSI),
                 4.0, watch)
    print(f"\ngrip margin {margin}: {result.phase.name} ({result.text}), largest use of the "
          f"linear capacity {max(use, default=math.nan):.4f}")
    if slips:
        assert result.phase == Phase.ABORTED and result.reason == Reason.LINEAR_SLIP
        assert sim.state.linear_slip_count > 0
    else:
        assert result.phase == Phase.DONE, result.text
        assert sim.state.linear_slip_count == 0
        assert 0.97 < max(use) <= 1.0  # it did run at the bound ...
        # ... most of the swing (outside the terminal bleed, which presses harder): a grip
        # sized too high (e.g. eq. 9 without its phi_ddot term, which nearly cancels the
        # tangential pull of the pivot and of gravity) runs far below it and fails here.
        assert statistics.median(use) * margin == pytest.approx(1.0, abs=0.01)
