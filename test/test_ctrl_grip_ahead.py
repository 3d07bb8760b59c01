"""The grip planned ahead of the gripper's lag and delay (swingup_controller.grip_ahead,
issue 13).

- the controller's model of its gripper is the simulator's actuator, exactly, at every
  control period (no rate limit);
- on a recorded regrasp (the paper's first case on the paper's gripper: its pivot
  accelerations and bar states), the force the grip-ahead commands keeps the *actual*
  force of a gripper with tau = 20 ms and d = 5 ms above the eq. (11) bound at every
  period, where today's command (this step's eq. 11 force) falls below it;
- the eq. (11) bound used is the paper's: checked against eqs. (9)-(11) written out here,
  with the bar's angular acceleration (a grip force that drops that term fails);
- the paper's two cases succeed headless with the default gripper and the UR5's limits,
  and with tau = 20 ms, d = 5 ms: final error <= 0.5 deg, no linear slip.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math

import pytest

from swingup_controller import grip
from swingup_controller.algorithm import RegraspController, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.grip_ahead import (
    ForceModel,
    bleed_command,
    look_ahead,
    required_command,
)
from swingup_controller.rollout import run
from swingup_core.bar import BarParams, angular_acceleration
from swingup_core.friction import kinetic_torque
from swingup_sim.gripper import Gripper
from swingup_sim.simulator import SimConfig
from swingup_studies import headless

BAR = BarParams()
DT, SUB = 1e-3, 10  # control period, physics substeps per period
PAPER = ((80.0, -110.0), (-80.0, 110.0))
PITCH = math.radians(130.0)


def _eq11(phi: float, phi_dot: float, a: float, force: float) -> float:
    """Eqs. (9)-(11) written out: the pivot carries m (a_COM - g), a_COM of the COM at l
    from the pivot with the bar's angular acceleration from eq. (3) (friction of
    ``force`` on the slipping bar); per-jaw f_N = ||F|| / mu (the paper's sizing)."""
    m, l, g, mu = BAR.mass, BAR.com_offset, BAR.gravity, BAR.mu
    tau = -2.0 * BAR.nu * force * math.copysign(1.0, phi_dot)
    phi_ddot = (m * l * (g * math.sin(phi) - a * math.cos(phi)) + tau) / (
        BAR.inertia_com + m * l * l)
    ax = a + l * (phi_ddot * math.cos(phi) - phi_dot ** 2 * math.sin(phi))
    az = -l * (phi_ddot * math.sin(phi) + phi_dot ** 2 * math.cos(phi)) + g
    return m * math.hypot(ax, az) / mu


def test_the_controllers_eq11_is_the_papers_with_the_angular_acceleration() -> None:
    for phi, phi_dot, a, force in ((2.0, -3.0, 12.0, 4.0), (-0.4, 8.0, -35.0, 9.0),
                                   (3.0, 0.5, 5.0, 1.0), (1.2, -15.0, 40.0, 20.0)):
        want = _eq11(phi, phi_dot, a, force)
        got = grip.swing_force(BAR, phi, phi_dot, a, True, 1.0, force, 1e9, iterations=1)
        assert got == pytest.approx(want, rel=1e-9)
        # and the term matters: without phi_ddot the bound is off by more than 5 %
        tau = kinetic_torque(BAR.nu, force, phi_dot)
        assert abs(angular_acceleration(BAR, phi, a, tau)) > 1.0


@pytest.mark.parametrize(("tau", "delay"), [(0.01, 0.004), (0.02, 0.005), (0.0, 0.003)])
def test_the_force_model_is_the_actuator_at_every_period(tau: float, delay: float) -> None:
    model = ForceModel(tau, delay, DT, 100.0)
    actuator = Gripper("lag", tau, round(delay / (DT / SUB)), 0.0, 0.0, 100.0, DT / SUB)
    for k in range(200):
        u = 100.0 * (0.5 + 0.5 * math.sin(0.07 * k)) ** 3
        predicted_at_delay = model.at_effect()
        model.commit(u)
        for _ in range(SUB):
            y = actuator.step(u)
        assert model.now == pytest.approx(y, rel=1e-9, abs=1e-9)
        del predicted_at_delay
    # at_effect is the actual force d later, with the commands already sent
    future = ForceModel(tau, delay, DT, 10.0)
    for u in (50.0, 60.0, 70.0):
        future.commit(u)
    expected = future.at_effect()
    for _ in range(future.delay_steps):
        future.commit(0.0)
    assert future.now == pytest.approx(expected, rel=1e-12)


@functools.cache
def _recorded() -> list[tuple[float, float, float, float]]:
    """(phi, phi_dot, a, eq. 11 bound) of every control step of the paper's first case on
    the paper's gripper and the UR5 with its limits, impact to catch."""
    sim_cfg = SimConfig(gripper="ideal")
    ctrl = dataclasses.replace(ControllerConfig(), gripper_tau_s=0.0, gripper_delay_s=0.0)
    plan = headless.plan_regrasp(math.radians(80.0), math.radians(-110.0), PITCH, BAR, ctrl,
                                 sim_cfg)
    sim = headless._simulator(BAR, sim_cfg)
    sim.reset(plan.theta_initial, plan.pitch, plan.theta_goal, plan.pivot_x)
    controller = headless.make_controller(BAR, ctrl)
    goal = RegraspGoal(sim.state.episode, plan.theta_goal, plan.pitch, **plan.goal_fields())
    rows: list[tuple[float, float, float, float]] = []

    def watch(state, cmd) -> None:
        if cmd.phase.name in ("IMPACT", "SWING"):
            f = cmd.normal_force
            rows.append((state.phi, state.phi_dot, cmd.pivot_acceleration,
                         _eq11(state.phi, state.phi_dot, cmd.pivot_acceleration, f)))

    result = run(controller, sim, goal, 5.0, observer=watch)
    assert result.phase.name == "DONE"
    return rows


def _actual_over(commands: list[float], tau: float, delay: float, start: float) -> list[float]:
    """The actuator's force at the end of each period under ``commands`` (rate limited as
    the shipped gripper)."""
    actuator = Gripper("lag", tau, round(delay / (DT / SUB)), SimConfig().gripper_rate_limit,
                       0.0, 100.0, DT / SUB)
    actuator.reset(start)
    out = []
    for u in commands:
        for _ in range(SUB):
            y = actuator.step(u)
        out.append(y)
    return out


def test_on_a_recorded_profile_the_actual_force_stays_above_eq11() -> None:
    """The command for period k is chosen from the bounds to come (known here: recorded);
    the actual force at the end of every period of a 20 ms / 5 ms gripper is then above
    that period's bound, from the first period a command can reach on."""
    tau, delay = 0.02, 0.005
    bounds = [row[3] for row in _recorded()]
    start = bounds[0]
    model = ForceModel(tau, delay, DT, start)
    d, window = model.delay_steps, model.delay_steps + 60
    commands = []
    for k in range(len(bounds)):
        ahead = bounds[k + d - 1:k + window] or bounds[-1:]
        ahead = ahead + [ahead[-1]] * (window - d + 1 - len(ahead))  # held after the catch
        u = min(required_command(model, ahead, DT), 100.0)
        model.commit(u)
        commands.append(u)
    actual = _actual_over(commands, tau, delay, start)
    ratios = [y / b for y, b in zip(actual[d:], bounds[d:], strict=False)]
    assert min(ratios) >= 1.0 - 1e-6, min(ratios)
    # today's command, this step's eq. (11) force, falls short through the same gripper
    late = _actual_over(bounds, tau, delay, start)
    assert min(y / b for y, b in zip(late[d:], bounds[d:], strict=False)) < 0.9


def test_the_required_command_is_the_lag_inverted_at_each_sample() -> None:
    """u = y_d + (B_j - y_d) / (1 - exp(-s_j / tau)) at s_j = j step - lead, the largest
    over the samples after t + d, written out here; the model keeps the inverse per
    (samples, step, lead), so leads asked in turn must each get their own."""
    model = ForceModel(0.01, 0.004, DT, 20.0)
    for u in (30.0, 10.0, 40.0):
        model.commit(u)
    y_d, step = model.at_effect(), 3 * DT
    bounds = [25.0 + 15.0 * math.sin(0.9 * j) for j in range(14)]

    def written_out(lead: float) -> float:
        return max([0.0] + [y_d + (b - y_d) / (1.0 - math.exp(-(j * step - lead) / 0.01))
                            for j, b in enumerate(bounds) if j * step - lead > 1e-12])

    for _ in range(2):  # the second pass reads the kept inverses
        for lead in (0.0, DT, 2 * DT, 3 * DT, 7 * DT):
            assert required_command(model, bounds, step, lead) == pytest.approx(
                written_out(lead), rel=1e-12)
    # the first sample reached is the one just after t + d: a lead of a whole stride skips j=1
    assert len(model.lag_gains(len(bounds), step, step)) == len(bounds) - 2


def test_the_look_aheads_bound_is_eq11_of_each_sample() -> None:
    """Each sample's bound of ``look_ahead`` is ``grip.swing_force`` (one substitution from
    the rollout's force) at that sample's state and acceleration, exactly, and the rollout
    follows eq. (3) under that force's friction."""
    force, step = 12.0, 3 * DT
    rows = look_ahead(BAR, 2.4, -3.0, 0.5, 0.2, lambda t, phi, w, x, v: 20.0 * math.cos(phi),
                      force, step, 12, True, 1.1, 100.0)
    for (phi, w, a, bound), (phi1, w1, _, _) in itertools.pairwise(rows):
        assert bound == grip.swing_force(BAR, phi, w, a, True, 1.1, force, 100.0, iterations=1)
        phi_ddot = angular_acceleration(BAR, phi, a, kinetic_torque(BAR.nu, force, w))
        assert w1 == pytest.approx(w + phi_ddot * step, rel=1e-12)
        assert phi1 == pytest.approx(phi + w1 * step, rel=1e-12)


def test_the_bleed_counts_the_force_already_on_its_way() -> None:
    """The terminal bleed through the lag: nothing more while the pending force already
    dissipates the excess, and the paper's f = excess / (2 nu dist) with no lag."""
    instant = ForceModel(0.0, 0.0, DT, 0.0)
    excess, dist, speed = 0.004, 0.2, 3.0
    assert bleed_command(instant, excess, dist, speed, BAR.nu, 1e9) == pytest.approx(
        excess / (2.0 * BAR.nu * dist), rel=0.02)
    lagging = ForceModel(0.02, 0.005, DT, 0.0)
    first = bleed_command(lagging, excess, dist, speed, BAR.nu, 1e9)
    assert first > excess / (2.0 * BAR.nu * dist)  # late: it must press harder
    for _ in range(5):
        lagging.commit(100.0)  # a strong force already on its way
    assert bleed_command(lagging, excess, dist, speed, BAR.nu, 1e9) < first
    assert bleed_command(lagging, -1.0, dist, speed, BAR.nu, 1e9) == 0.0


def _gripper_cfgs(tau: float | None, delay: float | None) -> tuple[SimConfig, ControllerConfig]:
    sim, ctrl = SimConfig(), ControllerConfig()
    if tau is not None:
        sim = dataclasses.replace(sim, gripper_tau_s=tau, gripper_delay_s=delay)
        ctrl = dataclasses.replace(ctrl, gripper_tau_s=tau, gripper_delay_s=delay)
    return sim, ctrl


@pytest.mark.parametrize(("tau", "delay"), [(None, None), (0.02, 0.005)],
                         ids=["default-gripper", "tau20ms-d5ms"])
@pytest.mark.parametrize(("theta_o", "theta_d"), PAPER)
def test_the_paper_cases_succeed_through_the_gripper(theta_o: float, theta_d: float,
                                                     tau: float | None,
                                                     delay: float | None) -> None:
    sim, ctrl = _gripper_cfgs(tau, delay)
    assert sim.gripper == "lag" and sim.limits == "urdf" and ctrl.arm_limits == "urdf"
    row = headless.run_regrasp(math.radians(theta_o), math.radians(theta_d), PITCH,
                               sim_cfg=sim, ctrl_cfg=ctrl)
    assert row["outcome"] == "success", row["reason"]
    assert abs(row["final_error_deg"]) <= 0.5
    assert row["linear_slip_steps"] == 0 and row["min_grip_ratio"] > 1.0


def test_the_catch_ahead_answers_as_a_fresh_controller_whatever_it_tried_before() -> None:
    """Line 11 ahead of the gripper: the rolled-forward state enters the ellipse within
    d + tau of now. The controller skips the segments of this rollout it found outside by
    more than the goal has moved since; its answers must be a fresh controller's, for a
    reach that grows step by step and for a goal that changes or jitters (phi_d follows
    the measured pitch)."""
    cfg = ControllerConfig()
    rows = [(2.0 + 0.01 * k, 0.1, 0.0, 0.0) for k in range(14)]  # 0.01 rad a sample

    def controller() -> RegraspController:
        ctl = RegraspController(BAR, cfg)
        ctl._ahead, ctl._ahead_t = rows, 0.0
        return ctl

    kept = controller()
    seen = []
    for phi_d in (2.155, 2.015, 2.055, 2.095):
        for k in range(6):
            t = k * cfg.control_period_s
            got = kept._catch_ahead(t, phi_d)
            assert got == controller()._catch_ahead(t, phi_d), (phi_d, t)
            seen.append(got)
    # 2.055 rad lies on the sixth segment: reached once d + tau + t spans six samples
    assert seen[12:18] == [False, False, True, True, True, True]
    assert seen[6:12] == [True] * 6 and not any(seen[:6]) and not any(seen[18:])
    # the goal jitters with the measured pitch (~1e-15 rad): the same answers
    for phi_d in (2.055 + 1e-15, 2.055 - 2e-15, 2.0551, 2.015 + 1e-15):
        for k in range(6):
            t = k * cfg.control_period_s
            assert kept._catch_ahead(t, phi_d) == controller()._catch_ahead(t, phi_d)
