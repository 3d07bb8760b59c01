"""The arm + bar dynamics of simulator.py against the paper's bar model (eqs. 3, 12).

Done-when: with friction off and the pivot still, eq. (12)'s energy is conserved within
1e-6 relative over 2 s and the small-oscillation period is within 0.1 % of
2 pi sqrt((I + m l^2) / (m g l)); for a prescribed pivot acceleration phi(t) of the full
model matches an independent integration of eq. (3) within 0.05 deg over 0.5 s; the arm
realises a 100 m/s^2 acceleration profile with RMS error < 1 % of the peak and pitch drift
< 0.01 deg. The reference integrations are written here, not taken from bar.py.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from swingup_core.bar import BarParams
from swingup_core.friction import Contact
from swingup_sim.simulator import SimConfig, Simulator, WorkspaceError

BAR = BarParams()
M, L, G = BAR.mass, BAR.com_offset, BAR.gravity
I_P = BAR.inertia_com + M * L**2
PITCH = math.radians(130.0)


@functools.cache
def _sim(friction: bool = True, physical: bool = True) -> Simulator:
    """The ideal arm (``limits: none``): these tests check the model against eq. (3) and
    the arm's tracking of 25-100 m/s^2 profiles, which the UR5's own limits (the default,
    test_sim_limits.py) would saturate or stop. And the paper's instant gripper (``gripper:
    ideal``): the forces here are the model's inputs (the actuator is test_sim_gripper's)."""
    return Simulator(BAR, SimConfig(friction_enabled=friction, physical_reaction=physical,
                                    limits="none", gripper="ideal"))


def _energy(phi: float, phi_dot: float) -> float:
    """Eq. (12), written out again."""
    return 0.5 * I_P * phi_dot**2 + M * G * L * (math.cos(phi) + 1.0)


@pytest.mark.parametrize(("theta_deg", "friction"), [(80.0, False), (-40.0, False),
                                                     (-40.0, True)])
def test_energy_is_conserved_with_friction_off_and_the_pivot_still(
    theta_deg: float, friction: bool
) -> None:
    # friction=True with f_N = 0 is the same frictionless joint through the friction code.
    sim = _sim(friction=friction)
    state = sim.reset(math.radians(theta_deg), PITCH)
    e0 = _energy(state.phi, state.phi_dot)
    drift, x0 = 0.0, state.pivot_position
    for _ in range(2000):  # 2 s
        state = sim.step(0.0, 0.0)
        drift = max(drift, abs(_energy(state.phi, state.phi_dot) - e0) / e0)
        assert state.energy == pytest.approx(_energy(state.phi, state.phi_dot), rel=1e-12)
    print(f"theta0={theta_deg} deg: max relative energy drift over 2 s {drift:.2e}")
    assert drift < 1e-6
    assert abs(state.phi_dot) > 1.0  # it did swing
    assert state.pivot_position == pytest.approx(x0, abs=1e-9)


def test_small_oscillation_period() -> None:
    sim = _sim(friction=False)
    amplitude = math.radians(2.0)
    sim.reset(math.pi + amplitude - PITCH, PITCH)  # 2 deg from hanging
    times, deviation = [0.0], [amplitude]
    for _ in range(3000):  # 3 s, five periods
        state = sim.step(0.0, 0.0)
        times.append(state.t)
        deviation.append(state.joint_positions[3] + state.psi - math.pi)
    dev = np.array(deviation)
    up = np.nonzero((dev[:-1] < 0.0) & (dev[1:] >= 0.0))[0]
    crossings = [times[i] + (times[i + 1] - times[i]) * -dev[i] / (dev[i + 1] - dev[i])
                 for i in up]
    period = float(np.mean(np.diff(crossings)))
    expected = 2.0 * math.pi * math.sqrt(I_P / (M * G * L))
    error = abs(period - expected) / expected
    print(f"small-oscillation period {period:.6f} s, expected {expected:.6f} s, error {error:.2e}")
    assert len(crossings) >= 4
    # 1e-3: 13x the measured 7.6e-5, and below what a 1 % error in l (4.3e-3) or g (5e-3)
    # makes of the period.
    assert error < 1e-3


def _eq3_reference(phi0: float, accel: list[float], dt: float, kinetic: float) -> np.ndarray:
    """phi at the control steps from eq. (3), (I + m l^2) phi'' = mgl sin phi - mal cos phi
    - kinetic sgn(phi'), with the pivot acceleration held over each control period."""
    y = np.array([phi0, 0.0])
    out = [phi0]
    for k, a in enumerate(accel):
        def rhs(_t: float, s: np.ndarray, a: float = a) -> list[float]:
            drag = -kinetic * math.copysign(1.0, s[1]) if s[1] != 0.0 else 0.0
            return [s[1], (M * G * L * math.sin(s[0]) - M * a * L * math.cos(s[0]) + drag) / I_P]

        sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), y, rtol=1e-11, atol=1e-13)
        y = sol.y[:, -1]
        out.append(y[0])
    return np.array(out)


@pytest.mark.parametrize(("normal_force", "friction"), [(0.0, False), (3.0, True)])
def test_phi_matches_an_independent_integration_of_eq3(normal_force: float,
                                                       friction: bool) -> None:
    sim = _sim(friction=friction)
    dt = sim.cfg.control_dt
    steps = 500  # 0.5 s
    accel = [30.0 * math.cos(2.0 * math.pi * k * dt / 0.2) for k in range(steps)]
    state = sim.reset(math.radians(80.0), PITCH)
    phis = [state.joint_positions[3] + state.psi]
    for a in accel:
        state = sim.step(a, normal_force)
        phis.append(state.joint_positions[3] + state.psi)
        if friction:  # the reference has no stick phase: the bar must keep slipping
            assert state.contact == Contact.SLIP
    kinetic = 2.0 * BAR.nu * normal_force if friction else 0.0
    reference = _eq3_reference(phis[0], accel, dt, kinetic)
    error = math.degrees(float(np.max(np.abs(np.array(phis) - reference))))
    swing = math.degrees(float(np.ptp(reference)))
    print(f"f_N={normal_force}: max |phi - phi_eq3| {error:.2e} deg over a {swing:.0f} deg swing")
    assert swing > 20.0
    assert error < 0.05


def test_arm_tracks_a_100_m_s2_profile_without_pitch_drift() -> None:
    sim = _sim()
    state = sim.reset(math.radians(80.0), PITCH)
    z0 = state.pivot_height
    commanded, realised, pitch_err, height_err = [], [], [], []
    for k in range(300):  # three periods of a 100 m/s^2 cosine
        a = 100.0 * math.cos(2.0 * math.pi * k * sim.cfg.control_dt / 0.1)
        state = sim.step(a, 100.0)
        commanded.append(a)
        realised.append(state.pivot_acceleration)
        pitch_err.append(abs(state.psi - PITCH))
        height_err.append(abs(state.pivot_height - z0))
    rms = float(np.sqrt(np.mean((np.array(commanded) - np.array(realised)) ** 2)))
    drift = math.degrees(max(pitch_err))
    print(f"tracking RMS {rms:.2e} m/s^2 (peak 100), pitch drift {drift:.2e} deg, "
          f"height drift {max(height_err):.2e} m; ratios {sim.stats.torque_ratio}")
    assert rms < 0.01 * 100.0
    assert drift < 0.01
    assert max(height_err) < 1e-4


def test_drive_torque_is_the_bar_row_of_the_full_model() -> None:
    """The simulator's own substep: its drive torque tau_t (module doc) at random states and
    commands against the bar row of RNEA on the full Pinocchio model, at the arm
    accelerations the substep itself computed (so a sign slip in the hot path fails here)."""
    sim = _sim()
    sim.reset(math.radians(80.0), PITCH)
    model, data = sim.arm.model, sim.arm.model.createData()
    rng = np.random.default_rng(3)
    home = sim._q.copy()  # a reachable arm pose (the reset's): random states around it
    for _ in range(50):
        q = np.append(home[:3] + rng.uniform(-0.3, 0.3, 3), rng.uniform(-3.0, 3.0))
        v = rng.uniform(-3.0, 3.0, 4)
        sim._q, sim._v = q.copy(), v.copy()
        sim._substep(float(rng.uniform(-50.0, 50.0)), float(rng.uniform(0.0, 5.0)))
        qdd = sim._qdd.copy()
        qdd[3] = 0.0  # the torque that holds the bar still relative to the jaws: -tau_t
        tau = pin.rnea(model, data, q, v, qdd)
        assert -tau[3] == pytest.approx(sim._tau_t, rel=1e-9, abs=1e-12)
        # ... and the formula of the module doc at the realised pivot motion.
        pin.forwardKinematics(model, data, q, v, sim._qdd)
        acc = pin.getFrameClassicalAcceleration(model, data, sim.arm.pivot_frame,
                                                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        rot = pin.updateFramePlacement(model, data, sim.arm.pivot_frame).rotation
        phi = math.atan2(rot[0, 2], rot[2, 2]) + q[3]
        ax, az, psi_dd = acc.linear[0], acc.linear[2], acc.angular[1]
        tau_t = M * L * (math.sin(phi) * (G + az) - math.cos(phi) * ax) - I_P * psi_dd
        assert sim._tau_t == pytest.approx(tau_t, rel=1e-9, abs=1e-12)


def test_linear_slip_physical_and_paper_reaction() -> None:
    # Hanging at rest (no torque to hold) the grip carries the weight m g (physical); the
    # paper's m a_COM is zero.
    for physical, slips in ((True, True), (False, False)):
        sim = _sim(physical=physical)
        sim.reset(math.pi - PITCH, PITCH)
        force = 0.99 * M * G / (2.0 * BAR.mu)  # just below the weight, two jaws
        for _ in range(5):
            state = sim.step(0.0, force)
        assert state.linear_slip is slips
        assert state.linear_slip_count == (5 if slips else 0)
        assert state.pivot_reaction == pytest.approx(M * G if physical else 0.0, abs=1e-9)
        assert sim.stats.linear_slip_events == (1 if slips else 0)
    sim = _sim()
    sim.reset(math.pi - PITCH, PITCH)
    assert not sim.step(0.0, 1.01 * M * G / (2.0 * BAR.mu)).linear_slip


def test_safe_stop_clamps_and_brakes_to_rest() -> None:
    sim = _sim()
    sim.reset(math.radians(80.0), PITCH)
    for _ in range(100):
        state = sim.step(20.0, 0.3)  # a 0.1 s push, the bar slipping
    assert state.pivot_velocity > 1.5
    sim.safe_stop()
    vx = [state.pivot_velocity]
    for _ in range(1000):
        state = sim.step(50.0, 0.0)  # commands are ignored now
        vx.append(state.pivot_velocity)
    decel = -np.diff(vx) / sim.cfg.control_dt
    assert state.safe_stop and state.normal_force == sim.cfg.max_normal_force
    assert sim.at_rest and state.contact in (Contact.STICK, Contact.CLAMPED)
    assert np.max(decel) <= sim.cfg.brake_deceleration * 1.001
    assert state.theta_dot == 0.0


def test_safe_stop_brakes_harder_rather_than_leave_the_workspace() -> None:
    sim = _sim()
    sim.reset(math.radians(80.0), PITCH)
    x_max = sim.travel_limits[1]
    for _ in range(160):
        state = sim.step(25.0, 100.0)  # 4 m/s, 0.32 m out: 10 m/s^2 would need 0.8 m
    assert state.pivot_velocity > 3.9 and x_max - state.pivot_position < 0.8
    sim.safe_stop()
    for _ in range(500):
        state = sim.step(0.0, 0.0)  # no WorkspaceError: it stops at the margin at most
    assert sim.at_rest and state.pivot_position <= x_max + 1e-6


def test_unreachable_reset_and_workspace_exit_are_refused() -> None:
    far = Simulator(BAR, SimConfig(auto_pivot=False, pivot_x=1.5, pivot_z=0.0))
    with pytest.raises(ValueError, match="out of reach"):
        far.reset(0.0, PITCH)
    sim = _sim()
    sim.reset(math.radians(80.0), PITCH)
    x_min, x_max = sim.travel_limits
    assert x_max - x_min > 0.6
    with pytest.raises(WorkspaceError, match="singular"):
        for _ in range(2000):
            sim.step(20.0, 100.0)
    assert sim.state.pivot_position > x_max - 0.05
    with pytest.raises(WorkspaceError):
        sim.step(0.0, 0.0)
    sim.reset(math.radians(80.0), PITCH)  # a reset recovers
    sim.step(0.0, 0.0)


def test_inputs_are_checked_and_clipped() -> None:
    sim = _sim()
    sim.reset(0.0, PITCH)
    with pytest.raises(ValueError, match="finite"):
        sim.step(math.nan, 1.0)
    assert sim.step(0.0, -5.0).normal_force == 0.0
    assert sim.step(0.0, 1e6).normal_force == sim.cfg.max_normal_force
    with pytest.raises(ValueError, match="finite"):
        sim.reset(math.inf, PITCH)


class _AbaRecorder:
    """Stands in for ``pinocchio`` inside simulator.py: at each forward-dynamics call it
    records ABA's accelerations, the commanded ones of that substep (``Simulator._qdd``, the
    RNEA input) and whether a torque was at its limit."""

    def __init__(self, real, sim: Simulator) -> None:
        self._real, self._sim = real, sim
        self.calls: list[tuple[np.ndarray, np.ndarray, bool]] = []

    def __getattr__(self, name: str):
        return getattr(self._real, name)

    def aba(self, model, data, q, v, tau):
        qdd = self._real.aba(model, data, q, v, tau)
        limit = np.asarray(self._sim._tmax)
        saturated = bool(np.any(np.abs(tau[:3]) >= limit))
        self.calls.append((qdd.copy(), self._sim._qdd.copy(), saturated))
        return qdd


def _saturating_run(sim: Simulator) -> list[tuple]:
    """The UR5 with its limits and the lag gripper (the defaults): 0.1 s of a 100 m/s^2,
    20 Hz shake of the pivot, which saturates the shoulder and the elbow on part of it
    (short of the velocity limits), then 0.1 s still, twice, under grips that let the bar
    slip and clamp it again; the published state of every step."""
    sim.reset(math.radians(80.0), PITCH)
    states = []
    for k in range(400):  # 0.4 s
        a = 100.0 * math.cos(2.0 * math.pi * k / 50.0) if (k // 100) % 2 == 0 else 0.0
        f_n = (100.0, 0.3, 2.0, 100.0)[(k // 50) % 4]
        state = sim.step(a, f_n)
        assert sim.fault is None
        states.append((state.theta, state.theta_dot, state.pivot_position,
                       state.pivot_velocity, *state.joint_positions, *state.joint_velocities,
                       *state.joint_efforts, state.friction_torque, state.contact))
    return states


def test_skipping_aba_where_nothing_saturates_is_exact(monkeypatch) -> None:
    """The computed-torque plant: where no torque saturates, ABA of RNEA's torques returns
    the commanded accelerations (module doc, "Forward dynamics"), so the simulator skips it
    there. Both paths on the same run: with ``always_aba`` every substep's ABA agrees with
    the commanded accelerations to 1e-9 (relative) wherever nothing saturated, and the
    default simulator (ABA only where a torque saturated) publishes the same states."""
    from swingup_sim import simulator

    checked = Simulator(BAR, SimConfig(), always_aba=True)
    spy = _AbaRecorder(simulator.pin, checked)
    monkeypatch.setattr(simulator, "pin", spy)
    reference = _saturating_run(checked)
    monkeypatch.undo()
    free = [(aba, qdd) for aba, qdd, saturated in spy.calls if not saturated]
    assert len(spy.calls) == 400 * checked.cfg.substeps
    assert 0 < len(free) < len(spy.calls)  # both kinds of substep occur in this run
    worst = max(float(np.max(np.abs(aba - qdd) / np.maximum(1.0, np.abs(qdd))))
                for aba, qdd in free)
    print(f"{len(spy.calls) - len(free)} saturated substeps of {len(spy.calls)}; "
          f"ABA vs commanded accelerations elsewhere: {worst:.1e} (relative)")
    assert worst < 1e-9
    skipping = _saturating_run(Simulator(BAR, SimConfig()))
    contacts = {row[-1] for row in reference}
    assert {Contact.SLIP, Contact.CLAMPED} <= contacts  # slip and grip both exercised
    for ref, new in zip(reference, skipping, strict=True):
        assert new[-1] == ref[-1]
        np.testing.assert_allclose(new[:-1], ref[:-1], rtol=1e-9, atol=1e-9)
