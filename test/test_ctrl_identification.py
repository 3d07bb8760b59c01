"""Identifying the bar on the robot (issue 13): the probe and its estimators.

Known answers first (synthetic data: exact recovery without noise, unbiased within the
reported sigma with it), then the probe on the headless simulator with the robustness
study's sensor noise, on the paper's bar and on a bar 20 % off bar.yaml: l, I and m within
5 %, nu within 20 %, each with its sigma (issue 13's Done-when line). The simulator's joint
efforts must carry the bar's load, or the arm could not weigh it.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from swingup_controller import identification as ident
from swingup_core import arm as arm_model
from swingup_core.bar import BarParams
from swingup_sim.imperfections import Imperfections, ImperfectPlant
from swingup_sim.simulator import Simulator

NOMINAL = BarParams()
#: Issue 13's "off by 20 %": m x1.2, I x1.5, l x0.9, nu x2 (gamma kept >= nu).
OFF = dataclasses.replace(NOMINAL, mass=NOMINAL.mass * 1.2,
                          inertia_com=NOMINAL.inertia_com * 1.5,
                          com_offset=NOMINAL.com_offset * 0.9, nu=NOMINAL.nu * 2.0,
                          gamma=NOMINAL.gamma * 2.0)
#: The robustness study's sensor noise at the largest levels the plain controller holds
#: (docs/beyond_the_paper.md): 0.5 deg on theta, 0.2 rad/s on theta_dot.
NOISE = Imperfections(theta_noise_std=math.radians(0.5), theta_dot_noise_std=0.2, seed=7)
THETA0, PITCH = math.radians(80.0), math.radians(130.0)  # the paper's first case
BOUNDS = {"mass": 0.05, "inertia": 0.05, "com_offset": 0.05, "nu": 0.20}
TRUE_FIELD = {"mass": "mass", "inertia": "inertia_com", "com_offset": "com_offset",
              "nu": "nu"}
DT = 1e-3
CFG = ident.ProbeConfig()


# ----------------------------------------------------------- the simulator's efforts


def test_the_simulators_efforts_carry_the_bars_load() -> None:
    """Two bars differing only in mass under the same clamped motion: the arm's efforts
    differ by the wrench that moves the extra mass, dm (a (z_c - z_j) - g (x_c - x_j)) about
    each joint j (the pivot translates, the COM c at l along the bar), from the geometry."""
    heavy = dataclasses.replace(NOMINAL, mass=2.0 * NOMINAL.mass)
    light_sim, heavy_sim = Simulator(NOMINAL), Simulator(heavy)
    for sim in (light_sim, heavy_sim):
        sim.reset(THETA0, PITCH)
    a = 3.0
    for _ in range(50):
        light, loaded = light_sim.step(a, 100.0), heavy_sim.step(a, 100.0)
    assert light.joint_positions == pytest.approx(loaded.joint_positions, abs=1e-9)
    model = light_sim.arm.model
    data = model.createData()
    pin.forwardKinematics(model, data, np.array(light.joint_positions))
    joints = [data.oMi[model.getJointId(n)].translation for n in arm_model.ARM_JOINTS]
    phi = light.phi
    com = (light.pivot_position + NOMINAL.com_offset * math.sin(phi),
           light.pivot_height + NOMINAL.com_offset * math.cos(phi))
    dm, g = heavy.mass - NOMINAL.mass, NOMINAL.gravity
    expected = [dm * (a * (com[1] - j[2]) - g * (com[0] - j[0])) for j in joints]
    got = np.subtract(loaded.joint_efforts[:3], light.joint_efforts[:3])
    assert got == pytest.approx(expected, rel=1e-4, abs=1e-6)
    assert min(abs(x) for x in expected) > 0.05  # every joint carries a load worth weighing


# ------------------------------------------------------------------ synthetic data


def _clamped_samples(bar: BarParams, theta: float, n: int = 400
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """q, v, qdd (held per period, so backward differences of v are exact; the pitch still,
    as in the probe), tau by RNEA of the arm holding ``bar`` clamped at ``theta``: the
    regression's exact data."""
    arm = arm_model.build_arm(bar)
    model, data = arm.model, arm.model.createData()
    rng = np.random.default_rng(3)
    q = np.zeros((n, 3))
    v = np.zeros((n, 3))
    qdd = np.zeros((n, 3))
    q[0] = arm_model.inverse_kinematics(arm, arm_model.default_pivot(arm.geometry, PITCH),
                                        PITCH)
    freq = rng.uniform(1.0, 4.0, 2)
    for k in range(1, n):
        qdd[k, :2] = 3.0 * np.sin(2.0 * math.pi * freq[:2] * k * DT)
        qdd[k, 2] = -qdd[k, 0] - qdd[k, 1]  # pitch still: the clamped bar only translates
        v[k] = v[k - 1] + qdd[k] * DT
        q[k] = q[k - 1] + v[k - 1] * DT + 0.5 * qdd[k] * DT * DT
    tau = np.array([pin.rnea(model, data, np.append(qk, theta), np.append(vk, 0.0),
                             np.append(ak, 0.0))[:3] for qk, vk, ak in zip(q, v, qdd, strict=True)])
    return q, v, qdd, tau


def test_the_clamped_fit_recovers_a_known_bar_exactly() -> None:
    q, v, qdd, tau = _clamped_samples(OFF, THETA0)
    arm = arm_model.build_arm(NOMINAL)  # the estimator's model has the nominal bar: ignored
    fit = ident.least_squares(*ident.clamped_regression(arm, q, v, qdd, tau))
    ml = OFF.mass * OFF.com_offset
    expected = [OFF.mass, ml * math.sin(THETA0), ml * math.cos(THETA0)]
    assert fit.x == pytest.approx(expected, rel=1e-9)
    assert fit.rms < 1e-9


def test_the_clamped_fit_is_unbiased_within_its_sigma() -> None:
    """Effort noise of 0.05 N m: over 40 draws the errors / reported sigma have mean ~0 and
    spread ~1 (a wrong covariance or a biased estimator fails one of the two)."""
    q, v, qdd, tau = _clamped_samples(OFF, THETA0)
    arm = arm_model.build_arm(NOMINAL)
    a, y = ident.clamped_regression(arm, q, v, qdd, tau)
    exact = ident.least_squares(a, y).x
    rng = np.random.default_rng(11)
    z = []
    for _ in range(40):
        fit = ident.least_squares(a, y + rng.normal(0.0, 0.05, y.size))
        z.append((fit.x - exact) / np.sqrt(np.diag(fit.cov)))
    z = np.array(z)
    assert np.abs(z.mean(axis=0)).max() < 0.5  # 3 sigma of a 40-draw mean
    assert z.std(axis=0) == pytest.approx(np.ones(3), abs=0.3)


def _swing_data(bar: BarParams, noise: float, seed: int, force: float = 0.6,
                half_swings: int = 4, phi_release: float = PITCH + THETA0
                ) -> ident.ProbeData:
    """The loosened swing by scipy's integrator with an event at each turning point
    (independent of the estimator's own model): eq. (3) + eq. (5), pivot still, sampled at
    1 ms; a clamped second before it for the release angle."""
    g, ip, ml = bar.gravity, bar.pivot_inertia, bar.mass * bar.com_offset
    drag = 2.0 * bar.nu * force
    segments, t0, y0 = [], 0.0, [phi_release, 0.0]
    for _ in range(half_swings):
        drive0 = ml * g * math.sin(y0[0])
        direction = math.copysign(1.0, drive0) if y0[1] == 0.0 else math.copysign(1.0, y0[1])

        def rhs(_t: float, y: list[float], s: float = direction) -> list[float]:
            return [y[1], (ml * g * math.sin(y[0]) - s * drag) / ip]

        def turn(_t: float, y: list[float]) -> float:
            return y[1]
        turn.terminal, turn.direction = True, -direction
        sol = solve_ivp(rhs, (t0, t0 + 2.0), y0, events=turn, dense_output=True,
                        rtol=1e-12, atol=1e-12, first_step=1e-6)
        t_end = float(sol.t_events[0][0])
        segments.append((t0, t_end, sol.sol))
        t0, y0 = t_end, [float(sol.y_events[0][0][0]), 0.0]
    n_clamped = 200  # the release at the last clamped sample: its next period is loose
    t = np.arange(n_clamped + int(t0 / DT)) * DT  # the last sample at or before t0
    since = t - (n_clamped - 1) * DT
    phi = np.full(t.size, phi_release)
    for lo, hi, f in segments:
        idx = (since > lo) & (since <= hi + 1e-12)
        phi[idx] = f(np.minimum(since[idx], hi))[0]
    rng = np.random.default_rng(seed)
    theta = phi - PITCH + rng.normal(0.0, noise, t.size)
    part = np.zeros(t.size, dtype=int)
    part[:n_clamped] = 1
    part[n_clamped:] = 2
    zeros = np.zeros((t.size, 3))
    return ident.ProbeData(dt=DT, t=t, q=zeros, v=zeros, tau=zeros, theta=theta,
                           psi=np.full(t.size, PITCH), a=np.zeros(t.size),
                           f_n=np.where(part == 2, force, 100.0), clamped=part == 1,
                           swing=part == 2, travel=0.0)


def _betas(bar: BarParams) -> np.ndarray:
    return np.array([bar.mass * bar.com_offset, bar.nu]) / bar.pivot_inertia


def test_the_swing_fits_recover_a_known_bar_exactly() -> None:
    data = _swing_data(OFF, 0.0, 0)
    # The windows start at the breakaway, the bar already moving (0.1 deg off its clamp),
    # not at its release from rest: 2.6e-3 here. This fit only starts the output-error one.
    assert ident.fit_swing_windows(data, CFG, OFF).x == pytest.approx(_betas(OFF), rel=4e-3)
    fit = ident.fit_swing(data, CFG, OFF, substeps=20)
    assert fit.x == pytest.approx(_betas(OFF), rel=2e-4)
    assert fit.rms < 1e-4


def test_the_swing_fit_is_unbiased_within_its_sigma() -> None:
    """0.5 deg of theta noise, 10 draws: every error within 3.5 sigma, and the errors'
    mean within 3 sigma of a 10-draw mean (a biased or overconfident fit fails)."""
    truth = _betas(NOMINAL)
    clean = _swing_data(NOMINAL, 0.0, 0)
    rng = np.random.default_rng(5)
    z = []
    for _ in range(10):
        noisy = dataclasses.replace(
            clean, theta=clean.theta + rng.normal(0.0, math.radians(0.5), clean.t.size))
        fit = ident.fit_swing(noisy, CFG, NOMINAL)
        z.append((fit.x - truth) / np.sqrt(np.diag(fit.cov)))
    z = np.array(z)
    assert np.abs(z).max() < 3.5
    assert np.abs(z.mean(axis=0)).max() < 3.0 / math.sqrt(len(z))


def test_a_swing_that_starts_held_by_a_lagging_grip_is_still_fitted() -> None:
    """A lagging gripper's force can settle (within 5 %) while the jaws still hold the bar
    (seen headless: I x1.5, -120 -> 20 deg behind a 20 ms gripper, the bar near upright):
    the output-error fit then starts at rest, its start rate has no effect (the model's
    friction holds the bar) and (J^T J)^-1 of the four parameters was singular ("Singular
    matrix", the probe failed). The held samples are made exact here: 30 of them at a force
    2 % above the one that holds the bar, then the swing from rest at 2 % below."""
    release = math.radians(-17.0)  # near upright, where the real one was held
    drive = NOMINAL.mgl * abs(math.sin(release))
    force = drive / (2.0 * NOMINAL.nu) / 1.02
    free = _swing_data(NOMINAL, 0.0, 0, force=force, half_swings=2, phi_release=release)
    n, held = int(np.argmax(free.swing)), 30

    def insert(values: np.ndarray, value: object) -> np.ndarray:
        return np.concatenate([values[:n], np.full(held, value, dtype=values.dtype),
                               values[n:]])

    data = dataclasses.replace(
        free, t=np.arange(free.t.size + held) * DT, q=np.zeros((free.t.size + held, 3)),
        v=np.zeros((free.t.size + held, 3)), tau=np.zeros((free.t.size + held, 3)),
        theta=insert(free.theta, free.theta[n - 1]), psi=insert(free.psi, PITCH),
        a=insert(free.a, 0.0), f_n=insert(free.f_n, 1.04 * force),
        clamped=insert(free.clamped, False), swing=insert(free.swing, True))
    fit = ident.fit_swing(data, CFG, NOMINAL, substeps=20)
    assert fit.x == pytest.approx(_betas(NOMINAL), rel=2e-3)
    assert np.all(np.isfinite(np.sqrt(np.diag(fit.cov))))


def test_identify_combines_the_parts_into_the_bar() -> None:
    """Exact clamped data and an exact swing of the same bar: the four fields and I_p come
    back, and bar_params is what the controller plans with (gamma at bar.yaml's ratio)."""
    swing = _swing_data(OFF, 0.0, 0)
    q, v, _, tau = _clamped_samples(OFF, THETA0, n=200)
    data = dataclasses.replace(swing, q=np.vstack([q, np.zeros((swing.t.size - 200, 3))]),
                               v=np.vstack([v, np.zeros((swing.t.size - 200, 3))]),
                               tau=np.vstack([tau, np.zeros((swing.t.size - 200, 3))]))
    found = ident.identify(arm_model.build_arm(NOMINAL), data, CFG, NOMINAL)
    for name, field in TRUE_FIELD.items():
        assert getattr(found, name).value == pytest.approx(getattr(OFF, field), rel=5e-3), name
    assert found.pivot_inertia.value == pytest.approx(OFF.pivot_inertia, rel=1e-3)
    assert found.clamp_angle.value == pytest.approx(THETA0, abs=1e-9)
    planned = found.bar_params(NOMINAL)
    assert planned.mass == found.mass.value and planned.nu == found.nu.value
    assert planned.gamma / planned.nu == pytest.approx(NOMINAL.gamma / NOMINAL.nu)
    assert set(found.as_dict()) == {"mass", "mass_sigma", "inertia", "inertia_sigma",
                                    "com_offset", "com_offset_sigma", "nu", "nu_sigma"}


@pytest.mark.parametrize("nu_scale", [0.5, 2.0])
def test_the_swing_fit_recovers_a_bar_with_half_or_twice_bar_yamls_nu(nu_scale) -> None:
    """Issue 13's nu x0.5 and nu x2 bars (gamma moving with nu), bar.yaml's nu as the
    nominal: the output-error fit's known answer does not depend on the nominal nu."""
    true = dataclasses.replace(NOMINAL, nu=NOMINAL.nu * nu_scale,
                               gamma=NOMINAL.gamma * nu_scale)
    data = _swing_data(true, 0.0, 0)
    fit = ident.fit_swing(data, CFG, NOMINAL, substeps=20)
    assert fit.x == pytest.approx(_betas(true), rel=1e-3)


def test_the_sensitivity_pass_is_the_trajectory_and_its_jacobian() -> None:
    """swing_sensitivity (the fit's one pass) gives swing_trajectory's phi to the bit and
    its Jacobian as central differences of swing_trajectory do, through turning points
    and a varying force (the loosened grip follows the swing)."""
    data = _swing_data(OFF, 0.0, 0)
    data = dataclasses.replace(data, f_n=data.f_n * (1.0 + 0.3 * np.sin(data.t * 7.0)))
    span = (int(np.argmax(data.swing)) + 5, data.t.size - 1)
    p = np.array([*(_betas(OFF) * [1.01, 0.97]), PITCH + THETA0 - 0.01, 0.3])
    phi, jac = ident.swing_sensitivity(data, span, (p[0], p[1]), (p[2], p[3]),
                                       OFF.gravity, 5)
    ref = ident.swing_trajectory(data, span, (p[0], p[1]), (p[2], p[3]), OFF.gravity, 5)
    np.testing.assert_array_equal(phi, ref)
    for k in range(4):
        dp = np.zeros(4)
        dp[k] = 1e-6 * max(abs(p[k]), 1e-3)
        up = ident.swing_trajectory(data, span, (p[0] + dp[0], p[1] + dp[1]),
                                    (p[2] + dp[2], p[3] + dp[3]), OFF.gravity, 5)
        down = ident.swing_trajectory(data, span, (p[0] - dp[0], p[1] - dp[1]),
                                      (p[2] - dp[2], p[3] - dp[3]), OFF.gravity, 5)
        numeric = (up - down) / (2.0 * dp[k])
        assert np.abs(jac[:, k] - numeric).max() < 1e-4 * np.abs(numeric).max() + 1e-9, k


def test_a_fit_that_is_not_a_bar_is_refused_with_its_reason() -> None:
    """The swing of a bar with l = 5 cm, the clamped efforts of one with l = 8 cm: I =
    I_p - (m l)^2 / m comes out negative, and identify refuses it (never used), naming it."""
    short = dataclasses.replace(OFF, com_offset=0.05)
    swing = _swing_data(short, 0.0, 0)
    q, v, _, tau = _clamped_samples(OFF, THETA0, n=200)
    pad = np.zeros((swing.t.size - 200, 3))
    data = dataclasses.replace(swing, q=np.vstack([q, pad]), v=np.vstack([v, pad]),
                               tau=np.vstack([tau, pad]))
    with pytest.raises(ValueError, match=r"not a physical bar \(I = -"):
        ident.identify(arm_model.build_arm(NOMINAL), data, CFG, NOMINAL)
    for bad in ([1.0, 1.0, 1.0, 0.0, 1.0], [1.0, 1.0, math.nan, 1.0, 1.0]):
        with pytest.raises(ValueError, match="not used"):
            ident.physical(np.array(bad))
    ident.physical(np.array([1.0, 1e-6, 0.1, 1e-3, 0.02, -1.0]))  # the clamp angle's sign free


# --------------------------------------------------------------- the probe's rules


def test_the_probe_refuses_what_it_cannot_do() -> None:
    with pytest.raises(ValueError, match="half_swings must be even"):
        dataclasses.replace(CFG, half_swings=3)
    with pytest.raises(ValueError, match="slip_margin"):
        dataclasses.replace(CFG, slip_margin=0.0)


def test_a_bar_that_would_not_swing_gets_a_kick_that_leaves_the_pivot_at_rest() -> None:
    assert not ident.needs_kick(CFG, NOMINAL, THETA0 + PITCH)
    assert ident.needs_kick(CFG, NOMINAL, math.pi + 0.05)  # nearly hanging
    # Near upright the jaws hold it at first: the grip's ramp, not a kick, releases it.
    assert not ident.needs_kick(CFG, NOMINAL, 0.1)
    pulse = ident.kick(CFG, DT, 0.1)
    assert pulse.sum() == pytest.approx(0.0, abs=1e-12)  # the pivot ends at rest
    # Leaning to +phi near upright, gravity turns it to +phi: the first pulse must too,
    # torque -m a l cos phi > 0, so a < 0.
    assert pulse[0] < 0.0 and ident.kick(CFG, DT, -0.1)[0] > 0.0
    time_s, travel = ident.budget(CFG, NOMINAL, DT, math.pi + 0.05)
    plain_time, plain_travel = ident.budget(CFG, NOMINAL, DT, THETA0 + PITCH)
    ramps = (ident.ramp_time(CFG, NOMINAL, math.pi + 0.05)
             - ident.ramp_time(CFG, NOMINAL, THETA0 + PITCH))
    assert time_s - plain_time == pytest.approx(2 * CFG.kick_s + ramps)
    assert travel - plain_travel == pytest.approx(CFG.kick_acceleration * CFG.kick_s**2)


def test_the_excitation_returns_the_pivot_to_rest_at_its_start() -> None:
    acc = ident.excitation(CFG, DT)
    v = np.cumsum(acc) * DT
    x = np.cumsum(v) * DT - 0.5 * acc.cumsum() * DT * DT  # exact for held accelerations
    assert v[-1] == pytest.approx(0.0, abs=1e-12)
    assert x[-1] == pytest.approx(0.0, abs=1e-9)
    assert x.max() == pytest.approx(CFG.travel, rel=1e-3)


# --------------------------------------------------------- the probe on the simulator


@pytest.fixture(scope="module", params=["paper", "off_20pc"])
def probed(request: pytest.FixtureRequest) -> tuple[BarParams, ident.Identified, Simulator]:
    true = NOMINAL if request.param == "paper" else OFF
    sim = Simulator(true)
    plant = ImperfectPlant(sim, NOISE)
    plant.reset(THETA0, PITCH)
    data = ident.run_probe(plant, CFG, NOMINAL)
    return true, ident.identify(sim.arm, data, CFG, NOMINAL), sim


def test_the_probe_identifies_the_bar_within_issue_13s_bounds(probed) -> None:
    true, found, _ = probed
    for name, bound in BOUNDS.items():
        est, value = getattr(found, name), getattr(true, TRUE_FIELD[name])
        assert abs(est.relative_error(value)) < bound, (name, est, value)
        # The reported uncertainty is within the bound too, and not a fake zero.
        assert 0.0 < est.sigma < bound * value, (name, est)
        assert abs(est.value - value) < 4.0 * est.sigma + 1e-3 * value, (name, est, value)


def test_the_probe_keeps_its_budget_and_the_arm_its_limits(probed) -> None:
    true, found, sim = probed
    planned_time, planned_travel = ident.budget(CFG, NOMINAL, DT, THETA0 + PITCH)
    assert found.probe_travel_m == pytest.approx(planned_travel, rel=0.01)
    assert found.probe_time_s < 1.1 * planned_time
    stats = sim.stats
    assert sim.fault is None and stats.linear_slip_events == 0
    assert stats.peak_speed_ratio < 0.9 and stats.peak_effort_ratio < 0.9
    end = sim.state
    assert abs(end.pivot_velocity) < 1e-6 and end.contact.name == "CLAMPED"
    # At rest on the starting side of hanging, short of the start by the jaws' losses:
    # about 4 nu f_N / (m g l) a half-swing (a small-angle pendulum's; a bit more here),
    # f_N at most the grip's bound at the bottom at the frictionless swing's speed.
    bottom = math.sqrt(2.0 * NOMINAL.mgl * (1.0 - math.cos(THETA0 + PITCH - math.pi))
                       / NOMINAL.pivot_inertia)
    force = ident.swing_bound(CFG, NOMINAL, math.pi, bottom)
    loss = 4.0 * true.nu * force / true.mgl
    short = THETA0 - end.theta
    assert 0.0 < short < 1.2 * CFG.half_swings * loss
    assert end.phi < math.pi < THETA0 + PITCH


def test_a_headless_regrasp_planned_with_the_identified_bar_succeeds() -> None:
    """The 20 % bar, the paper's first case, 0.1 deg and 0.1 rad/s of noise (levels of the
    robustness study) and the EKF: probed first, the regrasp is planned with what the probe
    found, from where the probe left the bar (measured), and succeeds. Planned with
    bar.yaml it fails on linear slip, from 80 deg and from there (measured by hand without
    noise, README). At 0.5 deg the regrasp fails even with the bar known exactly, from 80
    deg (no catch), so that level tests the controller's noise tolerance, not this."""
    from swingup_studies.headless import IDENTIFIED_FIELDS, run_regrasp

    quieter = dataclasses.replace(NOISE, theta_noise_std=math.radians(0.1),
                                  theta_dot_noise_std=0.1)
    row = run_regrasp(THETA0, math.radians(-110.0), PITCH, bar=OFF, imperfections=quieter,
                      estimator=True, identify_bar=True)
    assert row["outcome"] == "success", row["reason"]
    assert set(IDENTIFIED_FIELDS) <= set(row)
    assert row["identified_mass"] == pytest.approx(OFF.mass, rel=0.05)
    assert row["identified_nu"] == pytest.approx(OFF.nu, rel=0.2)
    assert row["start_after_probe_deg"] < math.degrees(THETA0)


def test_a_kicked_probe_identifies_a_bar_that_hangs_still() -> None:
    """2 deg from hanging the loosened grip alone would not swing the bar: the kick does,
    the pivot ends at rest, and the bar is still identified (no noise: the short swing of a
    kicked bar gives I a large sigma, 5.9 % at 0.5 deg of noise)."""
    sim = Simulator(NOMINAL)
    start = sim.reset(0.0, math.radians(178.0))
    assert ident.needs_kick(CFG, NOMINAL, start.phi)
    data = ident.run_probe(sim, CFG, NOMINAL)
    found = ident.identify(sim.arm, data, CFG, NOMINAL)
    for name, bound in BOUNDS.items():
        est = getattr(found, name)
        assert abs(est.relative_error(getattr(NOMINAL, TRUE_FIELD[name]))) < bound, name
    assert abs(sim.state.pivot_velocity) < 1e-6 and sim.stats.linear_slip_events == 0
    _, travel = ident.budget(CFG, NOMINAL, DT, start.phi)
    assert found.probe_travel_m <= travel


#: The 20 ms / 5 ms gripper of issue 13's Done-when line 2.
SLOW = {"gripper_tau_s": 0.02, "gripper_delay_s": 0.005}


@pytest.mark.parametrize(("nu_scale", "theta0", "pitch"), [
    (2.0, -120.0, 105.0),  # near upright: bar.yaml's loosened force held this bar for good
    (0.5, -80.0, 130.0),   # the paper's second case: the clamped excitation slipped (I < 0)
])
def test_the_grip_ramps_down_until_the_true_bar_breaks_away(nu_scale, theta0, pitch) -> None:
    """A bar with half or twice bar.yaml's nu (and gamma) behind the slow gripper: the
    probe finds the force at which it breaks away (below what bar.yaml's gamma says holds
    it, for nu x2), never lets the force under eq. (11)'s bound (no linear slip), keeps
    the clamped bar still through the excitation and identifies the bar within issue 13's
    bounds. Before the ramp, both failed (headless, docs/beyond_the_paper.md)."""
    from swingup_sim.simulator import SimConfig

    true = dataclasses.replace(NOMINAL, nu=NOMINAL.nu * nu_scale,
                               gamma=NOMINAL.gamma * nu_scale)
    sim = Simulator(true, SimConfig(**SLOW))
    start = sim.reset(math.radians(theta0), math.radians(pitch))
    data = ident.run_probe(sim, CFG, NOMINAL)
    held = true.mgl * abs(math.sin(start.phi)) / (2.0 * true.gamma)  # static bound, N
    at = ident.breakaway(data, CFG)
    assert data.f_n[at] < held and data.f_n[data.swing].min() >= 0.99 * ident.swing_bound(
        CFG, NOMINAL, math.pi, 0.0)
    assert np.ptp(data.theta[data.clamped]) < math.radians(0.05)  # no slip while clamped
    assert sim.stats.linear_slip_events == 0
    found = ident.identify(sim.arm, data, CFG, NOMINAL)
    for name, bound in BOUNDS.items():
        est = getattr(found, name)
        assert abs(est.relative_error(getattr(true, TRUE_FIELD[name]))) < bound, (name, est)


#: What a cell measures, per ProbeRun's doc: the controller node builds its samples from
#: ObjectState and /joint_states with these fields only.
SAMPLE_FIELDS = ("t", "joint_positions", "joint_velocities", "joint_efforts", "theta",
                 "theta_dot", "psi", "phi", "pivot_position", "pivot_acceleration",
                 "normal_force")


def test_the_probe_stepper_and_run_probe_give_the_same_estimates() -> None:
    """The controller's PROBE phase steps a ProbeRun one sample at a time from the measured
    fields only (no plant object); run_probe drives the simulator. Same bar, same start,
    no noise: the same commands, the same log and the same estimates, to the bit."""
    headless = Simulator(OFF)
    headless.reset(THETA0, PITCH)
    reference = ident.run_probe(headless, CFG, NOMINAL)
    sim = Simulator(OFF)
    state = sim.reset(THETA0, PITCH)
    probe = ident.ProbeRun(CFG, NOMINAL, DT)
    steps = 0
    while (command := probe.step(SimpleNamespace(
            **{k: getattr(state, k) for k in SAMPLE_FIELDS}))) is not None:
        state = sim.step(*command)
        steps += 1
    assert probe.done and probe.step(state) is None  # over: no more commands
    data = probe.data
    assert steps == len(data.t) - 1 == len(reference.t) - 1
    for name in ("t", "q", "v", "tau", "theta", "a", "f_n", "clamped", "swing"):
        np.testing.assert_array_equal(getattr(data, name), getattr(reference, name), name)
    found = ident.identify(sim.arm, data, CFG, NOMINAL)
    assert found == ident.identify(headless.arm, reference, CFG, NOMINAL)
    assert abs(found.mass.relative_error(OFF.mass)) < BOUNDS["mass"]


# ------------------------------------------- the probe as Algorithm 1's PROBE phase


def _regrasp(true: BarParams, identify: bool, observer=None):
    """The paper's first case planned with bar.yaml (as the supervisor does), run in one
    episode on the simulator with ``true``: PROBE first when ``identify``."""
    from swingup_controller.algorithm import RegraspGoal
    from swingup_controller.config import ControllerConfig
    from swingup_controller.estimator import make_controller
    from swingup_controller.rollout import run
    from swingup_sim.simulator import SimConfig
    from swingup_studies.headless import plan_regrasp

    cfg, sim_cfg = ControllerConfig(), SimConfig()
    plan = plan_regrasp(THETA0, math.radians(-110.0), PITCH, NOMINAL, cfg, sim_cfg)
    sim = Simulator(true, sim_cfg)
    sim.reset(plan.theta_initial, plan.pitch, plan.theta_goal, plan.pivot_x)
    controller = make_controller(NOMINAL, cfg)
    goal = RegraspGoal(sim.state.episode, plan.theta_goal, plan.pitch, identify=identify,
                       **plan.goal_fields())
    result = run(controller, sim, goal, 10.0, observer=observer)
    return result, controller, sim, plan


def test_the_probe_phase_identifies_the_bar_and_the_regrasp_succeeds_from_there() -> None:
    """Algorithm 1 with PROBE (the graph's flow, one episode): the 20 % bar is identified
    as run_probe + identify find it from the same start (one code path), the regrasp then
    starts from where the probe left the bar, with the identified bar, and succeeds; the
    probe's commands are PROBE, its travel within its budget and the arm's window."""
    from swingup_controller.algorithm import Phase

    phases: list[Phase] = []
    result, controller, sim, plan = _regrasp(OFF, True, lambda _s, c: phases.append(c.phase))
    assert result.phase == Phase.DONE, result.text
    assert abs(math.degrees(sim.state.theta) + 110.0) < 0.5 and sim.stats.linear_slip_events == 0
    rec = controller.record
    found = rec.identified
    for name, bound in BOUNDS.items():
        est = getattr(found, name)
        assert abs(est.relative_error(getattr(OFF, TRUE_FIELD[name]))) < bound, (name, est)
        assert 0.0 < est.sigma < bound * est.value
    reference = Simulator(OFF)
    reference.reset(plan.theta_initial, plan.pitch, plan.theta_goal, plan.pivot_x)
    data = ident.run_probe(reference, CFG, NOMINAL)
    assert found == ident.identify(reference.arm, data, CFG, NOMINAL)
    assert rec.theta_after_probe == data.final_theta < THETA0
    probing = phases.index(Phase.IMPACT)
    held = round(CFG.fit_hold_s / DT)  # clamped at rest while the fit runs
    assert set(phases[:probing]) == {Phase.PROBE} and probing == len(data.t) + held
    _, travel = ident.budget(CFG, NOMINAL, DT, THETA0 + PITCH)
    assert found.probe_travel_m <= travel
    assert controller.bar_file == found.bar_params(NOMINAL)
    assert math.isfinite(rec.catch_time) and rec.catch_time < 3.0


def test_without_identify_the_probe_code_never_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """identify false (the goal's default; controller.identify false on the node): the
    regrasp plans with bar.yaml exactly as before the probe existed: nothing of the
    probe is built (ProbeRun and identify would raise), and the commands are those of a
    controller that never saw a probe config."""
    commands: list[tuple[float, float, int]] = []
    _regrasp(NOMINAL, False, lambda _s, c: commands.append(
        (c.pivot_acceleration, c.normal_force, int(c.phase))))

    def refuse(*_a, **_k):
        raise AssertionError("the probe ran without identify")

    monkeypatch.setattr(ident, "ProbeRun", refuse)
    monkeypatch.setattr(ident, "identify", refuse)
    again: list[tuple[float, float, int]] = []
    result, controller, _, _ = _regrasp(NOMINAL, False, lambda _s, c: again.append(
        (c.pivot_acceleration, c.normal_force, int(c.phase))))
    assert again == commands and result.phase.name == "DONE"
    assert controller.record.identified is None and controller.bar_file is NOMINAL
    assert 7 not in {p for *_, p in commands}  # no PROBE command
