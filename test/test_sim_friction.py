"""The semi-active pivot (friction.py and the simulator's use of it): eqs. (4)-(8).

Done-when: tau * theta_dot <= 0 at every step (hypothesis); with the normal force at or
above |tau_t| / (2 gamma) the bar stays stuck at rest under gravity, below it slips.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swingup_core.bar import BarParams, drive_torque
from swingup_core.friction import Contact, joint_friction, stop_at_zero, stop_reversal
from swingup_sim import simulator
from swingup_sim.simulator import SimConfig, Simulator

BAR = BarParams()
EPS = 1e-3

finite = functools.partial(st.floats, allow_nan=False, allow_infinity=False)


@given(
    theta_dot=st.one_of(finite(-20.0, 20.0), finite(-2 * EPS, 2 * EPS), st.just(0.0)),
    tau_t=finite(-2.0, 2.0),
    normal_force=st.one_of(finite(0.0, 200.0), st.just(0.0)),
    dt=finite(1e-6, 1e-2),
)
def test_friction_is_dissipative_at_both_ends_of_a_step(
    theta_dot: float, tau_t: float, normal_force: float, dt: float
) -> None:
    tau, contact, start = joint_friction(theta_dot, tau_t, normal_force, BAR.nu, BAR.gamma, EPS)
    assert tau * start <= 0.0
    end = start + (tau_t + tau) / BAR.pivot_inertia * dt if contact == Contact.SLIP else 0.0
    assert stop_reversal(end, tau) * tau <= 0.0  # the simple form
    if tau * end > 0.0:  # the simulator's form: stop at the crossing, then hold or break away
        end, tau_end, _ = stop_at_zero(
            start, tau_t, tau, normal_force, BAR.nu, BAR.gamma, BAR.pivot_inertia, dt
        )
        assert tau_end * end <= 0.0
        assert abs(end) <= abs(tau_t) / BAR.pivot_inertia * dt  # no more than the drive gives
    else:
        assert tau * end <= 0.0
    # The hold, both ways: held exactly when in the band and within the static capacity.
    holdable = abs(tau_t) <= 2.0 * BAR.gamma * normal_force * (1.0 + 1e-12)
    assert (contact != Contact.SLIP) == (abs(theta_dot) <= EPS and holdable)
    if contact == Contact.SLIP:
        assert abs(tau) == pytest.approx(2.0 * BAR.nu * normal_force)
        assert start == theta_dot  # slipping keeps its velocity
    else:
        assert tau == -tau_t and start == 0.0
        assert abs(tau_t) <= 2.0 * BAR.gamma * normal_force * (1.0 + 1e-12)
        clamp_level = normal_force * BAR.gamma * (1.0 + 1e-12)
        assert (contact == Contact.CLAMPED) == (clamp_level >= abs(tau_t))


def test_band_breakaway_opposes_the_actual_velocity_not_the_drive() -> None:
    # In the band, moving against a drive the jaws cannot hold: eq. (7) would give
    # -gamma f_N sgn(tau_t) > 0 here, along the motion; the model opposes theta_dot instead.
    tau, contact, start = joint_friction(-0.5 * EPS, -1.0, 1.0, BAR.nu, BAR.gamma, EPS)
    assert contact == Contact.SLIP and tau > 0.0 and start == -0.5 * EPS
    assert tau == pytest.approx(2.0 * BAR.nu * 1.0)
    # From exact rest the breakaway direction is the drive's.
    tau, contact, _ = joint_friction(0.0, -1.0, 1.0, BAR.nu, BAR.gamma, EPS)
    assert contact == Contact.SLIP and tau > 0.0


def test_a_turning_point_resolved_inside_the_step() -> None:
    # Slipping at +0.002 rad/s against gravity (tau_t < 0) the bar stops after t0 and the
    # drive, beyond the jaws' capacity, carries it back for the rest of the step.
    inertia, dt, force = BAR.pivot_inertia, 1e-4, 1.0
    tau_t, tau = -0.1, -2.0 * BAR.nu * force
    t0 = 0.002 / ((-tau_t - tau) / inertia)
    end, tau_end, contact = stop_at_zero(0.002, tau_t, tau, force, BAR.nu, BAR.gamma,
                                         inertia, dt)
    assert contact == Contact.SLIP and tau_end == pytest.approx(2.0 * BAR.nu * force)
    assert end == pytest.approx((tau_t + tau_end) / inertia * (dt - t0))
    # A drive the jaws can hold: the bar stays at zero, held.
    end, tau_end, contact = stop_at_zero(0.002, -0.003, tau, force, BAR.nu, BAR.gamma,
                                         inertia, dt)
    assert (end, tau_end) == (0.0, 0.003) and contact == Contact.STICK  # 3e-3 > gamma f_N


def test_reversal_stops_at_zero() -> None:
    assert stop_reversal(-0.1, -0.2) == 0.0  # friction -0.2 would have pushed it through zero
    assert stop_reversal(0.1, -0.2) == 0.1
    assert stop_reversal(0.1, 0.0) == 0.1  # no friction, nothing to stop


class _CheckedSimulator(Simulator):
    """A simulator that checks eq. (8) after every physics substep, not only every step."""

    substep_products: list[float]

    def _substep(self, a_cmd: float, fn: float) -> None:
        super()._substep(a_cmd, fn)
        self.substep_products.append(self._tau_f * float(self._v[3]))


class _AbaSpy:
    """Stands in for ``pinocchio`` inside simulator.py and records, at every forward-dynamics
    call, tau[3] * v[3]: the bar joint's friction torque that ABA integrates times the
    relative velocity it acts on, i.e. what drives the step (the reported torque is the one
    after stop_at_zero, which may have replaced it)."""

    def __init__(self, real: Any) -> None:
        self._real = real
        self.products: list[float] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)

    def aba(self, model: Any, data: Any, q: Any, v: Any, tau: Any) -> Any:
        self.products.append(float(tau[3]) * float(v[3]))
        return self._real.aba(model, data, q, v, tau)


@functools.cache
def _checked_sim(always_aba: bool = False) -> _CheckedSimulator:
    """``always_aba``: ABA in every substep, so that :class:`_AbaSpy` sees each substep's
    forward dynamics (by default the simulator skips it where nothing saturates, with the
    same result, test_sim_dynamics.py)."""
    sim = _CheckedSimulator(BAR, SimConfig(gripper="ideal"), always_aba=always_aba)
    sim.substep_products = []
    return sim


@settings(max_examples=60)
@given(
    theta0=finite(-math.pi, math.pi),
    pitch=finite(-math.pi, math.pi),
    commands=st.lists(
        st.tuples(finite(-60.0, 60.0), st.one_of(finite(0.0, 60.0), st.just(0.0))),
        min_size=1,
        max_size=40,
    ),
)
def test_simulated_friction_never_drives_the_bar(theta0, pitch, commands) -> None:
    sim = _checked_sim(always_aba=True)
    sim.substep_products.clear()
    sim.reset(theta0, pitch)
    spy = _AbaSpy(simulator.pin)
    simulator.pin = spy
    try:
        for a, f_n in commands:
            state = sim.step(a, f_n)
            assert state.friction_torque * state.theta_dot <= 0.0
            if state.contact != Contact.SLIP:
                assert state.theta_dot == 0.0
                capacity = 2.0 * BAR.gamma * state.normal_force * (1 + 1e-12)
                assert abs(state.friction_torque) <= capacity
            else:
                kinetic = 2.0 * BAR.nu * state.normal_force
                assert abs(state.friction_torque) == pytest.approx(kinetic)
    finally:
        simulator.pin = spy._real
    assert max(sim.substep_products) <= 0.0
    assert len(spy.products) == len(commands) * sim.cfg.substeps
    assert max(spy.products) <= 0.0  # the torque that drove each substep was dissipative


@settings(max_examples=40)
@given(
    theta0=finite(-math.pi, math.pi),
    pitch=finite(-math.pi, math.pi),
    forces=st.lists(st.one_of(finite(0.0, 3.0), st.just(0.0)), min_size=1, max_size=30),
)
def test_the_bars_energy_never_rises_on_a_still_pivot(theta0, pitch, forces) -> None:
    """Friction on, the pivot still (a = 0): eq. (12)'s energy, written out here, never
    rises from one step to the next by more than the integrator's ripple, whatever the
    jaws press. Each force is held for 10 steps; starting from rest the bar slips where
    gravity beats the grip, swings, and is caught or not.

    The ripple: Stoermer-Verlet conserves a modified energy, off the true one by
    O((omega_0 h)^2) of the energy swing (at most 2 m g l), omega_0^2 = m g l / I_p the
    small-swing frequency and h the physics substep. (omega_0 h)^2 / 4 of 2 m g l is
    2.9e-7 of it at 0.1 ms; a free swing was seen rising 1.01e-7 (a fixed 1e-7 bound
    failed on some Hypothesis draws). Friction that fed energy in would add far more:
    2 nu f_N per radian slipped."""
    sim = _checked_sim()
    state = sim.reset(theta0, pitch)
    i_p = BAR.inertia_com + BAR.mass * BAR.com_offset**2
    mgl = BAR.mass * BAR.gravity * BAR.com_offset
    ripple = 0.25 * (mgl / i_p) * sim.cfg.physics_dt**2 * 2.0 * mgl

    def energy(s) -> float:
        return 0.5 * i_p * s.phi_dot**2 + mgl * (math.cos(s.phi) + 1.0)

    lowest = energy(state)
    for f_n in forces:
        for _ in range(10):
            state = sim.step(0.0, f_n)
            e = energy(state)
            assert e <= lowest + ripple, (e - lowest, ripple, state.step)
            lowest = min(lowest, e)


HOLD_CASES = [(80.0, 130.0), (-80.0, 130.0), (30.0, -100.0), (-150.0, 20.0)]


@pytest.mark.parametrize(("theta_deg", "pitch_deg"), HOLD_CASES)
def test_holding_force_threshold_under_gravity(theta_deg: float, pitch_deg: float) -> None:
    theta, pitch = math.radians(theta_deg), math.radians(pitch_deg)
    sim = Simulator(BAR, SimConfig(gripper="ideal"))  # the force is the model's input
    tau_t = drive_torque(BAR, theta + pitch, 0.0)
    threshold = abs(tau_t) / (2.0 * BAR.gamma)
    for force in (threshold, 1.01 * threshold, 2.0 * threshold):
        sim.reset(theta, pitch)
        for _ in range(500):  # 0.5 s
            state = sim.step(0.0, force)
            assert state.contact in (Contact.STICK, Contact.CLAMPED)
        assert state.theta == pytest.approx(theta, abs=1e-12)
        assert state.theta_dot == 0.0
        assert state.holding_torque == pytest.approx(abs(tau_t), rel=1e-6)
        assert (state.contact == Contact.CLAMPED) == (force >= 2.0 * threshold)
    sim.reset(theta, pitch)
    state = sim.step(0.0, 0.99 * threshold)
    assert state.contact == Contact.SLIP
    for _ in range(100):
        state = sim.step(0.0, 0.99 * threshold)
    # It falls the way gravity pulls it (tau_t's sign), dragged by kinetic friction.
    assert math.copysign(1.0, state.theta - theta) == math.copysign(1.0, tau_t)
    assert abs(state.theta - theta) > 1e-3


def test_friction_off_removes_only_the_drag() -> None:
    """friction_enabled=False: a slipping bar feels no torque, but the clamp still holds."""
    sim = Simulator(BAR, SimConfig(friction_enabled=False, gripper="ideal"))
    sim.reset(math.radians(80.0), math.radians(130.0))
    state = sim.step(0.0, 0.5)  # far below the hold force: it slips, and freely
    assert state.contact == Contact.SLIP and state.friction_torque == 0.0
    assert state.theta_dot != 0.0
    for _ in range(20):
        state = sim.step(0.0, 0.5)
    assert state.friction_torque == 0.0
    for _ in range(1000):  # the maximum force catches it at its turning point (eq. 4)
        state = sim.step(0.0, 100.0)
        assert state.friction_torque * state.theta_dot <= 0.0
        if state.contact != Contact.SLIP:
            break
    assert state.contact != Contact.SLIP and state.theta_dot == 0.0
    for _ in range(50):
        state = sim.step(0.0, 100.0)
    assert state.contact != Contact.SLIP and state.theta_dot == 0.0
