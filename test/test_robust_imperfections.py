"""The plant's imperfections (swingup_sim.imperfections) and the simulator's torque limit.

Pure library, no ROS. Each piece is checked on its own (a lag is a lag, a delay shifts by
exactly its length, the noise has its spread) and through ImperfectPlant on a recording
stand-in for the simulator (what reaches the plant), then on the real simulator.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from swingup_core.bar import BarParams, energy
from swingup_core.friction import Contact
from swingup_sim.imperfections import (
    Delay,
    FirstOrderLag,
    Imperfections,
    ImperfectPlant,
    SensorNoise,
    episode_rng,
    whole_steps,
)
from swingup_sim.simulator import SimConfig, SimState, Simulator
from swingup_studies import headless

BAR = BarParams()
DT = 1e-3
D = math.radians


# -- the pieces ----------------------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.5e-3, 2e-3, 10e-3])
def test_a_lag_is_a_lag(tau):
    """Unit step from rest: y(k dt) = 1 - exp(-k dt / tau) at every sample time."""
    lag = FirstOrderLag(tau, DT)
    out = [lag.step(1.0) for _ in range(200)]
    t = DT * np.arange(1, 201)
    np.testing.assert_allclose(out, 1.0 - np.exp(-t / tau), rtol=0, atol=1e-12)


def test_the_lags_period_mean_has_the_same_impulse():
    """The mean over a period is the integral of the exact response over it, / dt."""
    tau = 3e-3
    lag = FirstOrderLag(tau, DT, initial=2.0)
    lag.step(5.0)
    # integral of 5 + (2 - 5) exp(-t / tau) over [0, dt], / dt
    expected = 5.0 - 3.0 * tau / DT * (1.0 - math.exp(-DT / tau))
    assert lag.mean == pytest.approx(expected, rel=1e-12)
    assert lag.value == pytest.approx(5.0 - 3.0 * math.exp(-DT / tau), rel=1e-12)


def test_zero_lag_passes_the_input():
    lag = FirstOrderLag(0.0, DT, initial=3.0)
    assert lag.step(7.0) == 7.0 and lag.mean == 7.0


@pytest.mark.parametrize("steps", [0, 1, 5, 17])
def test_a_delay_shifts_by_exactly_its_length(steps):
    delay = Delay(steps, initial=-1.0)
    signal = [float(k) for k in range(60)]
    out = [delay.push(x) for x in signal]
    assert out == [-1.0] * steps + signal[: len(signal) - steps]


def test_a_delay_needs_whole_steps():
    with pytest.raises(ValueError, match="integer number of steps"):
        Delay(1.5)
    assert whole_steps("latency_s", 0.005, DT) == 5
    with pytest.raises(ValueError, match="not a whole number of control periods"):
        whole_steps("latency_s", 0.0025, DT)


def test_noise_has_the_configured_spread():
    noise = SensorNoise(D(0.2), 0.3, episode_rng(seed=7, episode=1))
    samples = np.array([noise.sample() for _ in range(40000)])
    assert np.std(samples[:, 0]) == pytest.approx(D(0.2), rel=0.03)
    assert np.std(samples[:, 1]) == pytest.approx(0.3, rel=0.03)
    assert abs(np.mean(samples[:, 0])) < 4 * D(0.2) / math.sqrt(len(samples))
    assert abs(np.corrcoef(samples.T)[0, 1]) < 0.03


def test_noise_is_reproducible_per_seed_and_episode():
    def draws(seed, episode):
        noise = SensorNoise(1.0, 1.0, episode_rng(seed, episode))
        return [noise.sample() for _ in range(5)]

    assert draws(3, 2) == draws(3, 2)
    assert draws(3, 2) != draws(3, 3) and draws(3, 2) != draws(4, 2)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"theta_noise_std": -1.0}, "theta_noise_std must be a finite number >= 0"),
        ({"latency_s": math.inf}, "latency_s"),
        ({"mass_error": -1.0}, "mass_error must be a finite fraction > -1"),
        ({"seed": -2}, "seed"),
        ({"accel_limit": -5.0}, "accel_limit"),
    ],
)
def test_bad_imperfections_are_refused(kwargs, words):
    with pytest.raises(ValueError, match=words):
        Imperfections(**kwargs)


def test_every_imperfection_is_documented_with_a_unit_and_off_by_default():
    import dataclasses

    off = Imperfections()
    assert not off.plant_active and not off.model_active
    for f in dataclasses.fields(Imperfections):
        text = f.metadata.get("doc", "")
        assert "," in text and text.rsplit(",", 1)[1].strip(), f.name


# -- model mismatch ------------------------------------------------------------------------


def test_model_mismatch_changes_the_controllers_bar():
    imp = Imperfections(mass_error=0.1, inertia_error=-0.2, com_offset_error=0.05,
                        nu_error=0.5)
    bar = imp.controller_bar(BAR)
    assert bar.mass == pytest.approx(1.1 * BAR.mass)
    assert bar.inertia_com == pytest.approx(0.8 * BAR.inertia_com)
    assert bar.com_offset == pytest.approx(1.05 * BAR.com_offset)
    assert bar.nu == pytest.approx(1.5 * BAR.nu)
    assert bar.gamma == pytest.approx(bar.nu)  # raised with nu: gamma >= nu
    assert (bar.mu, bar.gravity) == (BAR.mu, BAR.gravity)
    assert Imperfections().controller_bar(BAR) is BAR


def test_the_headless_run_gives_the_controller_the_mismatched_bar(monkeypatch):
    seen = []
    real = headless.make_controller

    def spy(bar, cfg):
        seen.append(bar)
        return real(bar, cfg)

    monkeypatch.setattr(headless, "make_controller", spy)
    imp = Imperfections(mass_error=0.05)
    row = headless.run_regrasp(D(30), D(-30), imperfections=imp)
    assert seen == [BAR.scaled(mass=0.05)]
    assert row["outcome"] in ("success", "failed")


def test_a_true_bar_goes_to_the_simulator_and_bar_yaml_to_the_controller(monkeypatch):
    """issue 13's unknown bar: ``true_bar`` is the simulator's, the controller plans and runs
    with its own bar file's (the default, BarParams()), as ``scripts/demo --true-bar``."""
    controllers, simulators = [], []
    real_controller, real_simulator = headless.make_controller, headless._simulator

    def controller_spy(bar, cfg):
        controllers.append(bar)
        return real_controller(bar, cfg)

    def simulator_spy(bar, cfg):
        simulators.append(bar)
        return real_simulator(bar, cfg)

    monkeypatch.setattr(headless, "make_controller", controller_spy)
    monkeypatch.setattr(headless, "_simulator", simulator_spy)
    heavy = BAR.scaled(mass=0.2)
    row = headless.run_regrasp(D(30), D(-30), true_bar=heavy, max_time=0.05)
    assert controllers == [BAR] and simulators == [heavy]
    assert row["outcome"] == "failed" and row["reason_code"] == "NO_CATCH"  # cut at 50 ms


# -- ImperfectPlant on a recording stand-in --------------------------------------------------


class _Recorder:
    """Stands in for the Simulator: records its inputs, a bar swinging freely."""

    def __init__(self) -> None:
        self.cfg = SimpleNamespace(control_dt=DT, max_normal_force=100.0)
        self.bar = BAR
        self.inputs: list[tuple[float, float]] = []
        self.state = None

    def _state(self, k: int, episode: int = 1) -> SimState:
        theta, theta_dot, psi = 0.3 + 0.01 * k, 0.5 + 0.1 * k, 0.2
        return SimState(
            step=k, episode=episode, t=k * DT, theta=theta, theta_dot=theta_dot,
            phi=theta + psi, phi_dot=theta_dot, psi=psi, theta_goal=math.nan, energy=0.0,
            energy_goal=math.nan, contact=Contact.SLIP, friction_torque=0.0,
            holding_torque=0.0, normal_force=100.0, pivot_position=0.5 + k,
            pivot_velocity=float(k), pivot_acceleration=0.0, pivot_reaction=0.0,
            linear_slip=False, linear_slip_count=0, joint_positions=(0.0, 0.0, 0.0, theta),
            joint_velocities=(0.0, 0.0, 0.0, theta_dot))

    def reset(self, theta_initial, pitch, theta_goal=math.nan, pivot_x=math.nan,
              pivot_z=math.nan):
        self.state = self._state(0)
        return self.state

    def step(self, a, f):
        self.inputs.append((a, f))
        self.state = self._state(self.state.step + 1)
        return self.state

    def safe_stop(self):
        return "delegated"


@pytest.fixture
def recorder():
    return _Recorder()


def test_the_accel_limit_clips_the_command(recorder):
    plant = ImperfectPlant(recorder, Imperfections(accel_limit=10.0))
    plant.reset(0.0, 0.0)
    for a in (3.0, 25.0, -40.0, -10.0):
        plant.step(a, 1.0)
    assert [a for a, _ in recorder.inputs] == [3.0, 10.0, -10.0, -10.0]


def test_the_force_goes_through_the_delay_then_the_lag(recorder):
    tau = 2e-3
    plant = ImperfectPlant(recorder, Imperfections(force_delay_s=3e-3, force_lag_s=tau))
    plant.reset(0.0, 0.0)
    for _ in range(10):
        plant.step(0.0, 10.0)  # a step from the reset's 100 N down to 10 N
    forces = [f for _, f in recorder.inputs]
    assert forces[:3] == [100.0] * 3  # the delay: the reset's force for 3 periods
    lag = FirstOrderLag(tau, DT, initial=100.0)
    expected = []
    for _ in range(7):
        lag.step(10.0)
        expected.append(lag.mean)
    np.testing.assert_allclose(forces[3:], expected, rtol=1e-12)


def test_latency_and_noise_make_a_consistent_measured_state(recorder):
    n = 4
    imp = Imperfections(latency_s=n * DT, theta_noise_std=1e-3, theta_dot_noise_std=1e-2,
                        seed=5)
    plant = ImperfectPlant(recorder, imp)
    plant.reset(0.0, 0.0)
    noise = SensorNoise(1e-3, 1e-2, episode_rng(5, 1))
    noise.sample()  # the reset's draw
    for k in range(1, 12):
        measured = plant.step(0.0, 1.0)
        true = recorder.state
        sensed = recorder._state(max(k - n, 0))
        d_theta, d_rate = noise.sample()
        assert (measured.step, measured.episode, measured.t) == (true.step, 1, true.t)
        assert measured.pivot_position == true.pivot_position  # the arm: current
        assert measured.theta == pytest.approx(sensed.theta + d_theta, abs=1e-15)
        assert measured.theta_dot == pytest.approx(sensed.theta_dot + d_rate, abs=1e-15)
        assert measured.phi == pytest.approx(measured.theta + true.psi, abs=1e-15)
        assert measured.phi_dot == pytest.approx(measured.theta_dot, abs=1e-15)
        assert measured.energy == pytest.approx(energy(BAR, measured.phi, measured.phi_dot))
        assert measured.joint_positions[-1] == pytest.approx(measured.theta, abs=1e-15)
        assert plant.true_state is true
    assert plant.safe_stop() == "delegated"  # the rest is the simulator's


def test_all_off_the_plant_is_the_simulator(recorder):
    plant = ImperfectPlant(recorder, Imperfections())
    assert plant.reset(0.0, 0.0) is recorder.state
    assert plant.step(2.0, 3.0) is recorder.state
    assert recorder.inputs == [(2.0, 3.0)]


# -- on the simulator ------------------------------------------------------------------------


def test_imperfect_plant_on_the_simulator_delays_the_measured_bar():
    sim = Simulator(BAR, SimConfig())
    plant = ImperfectPlant(sim, Imperfections(latency_s=3e-3))
    plant.reset(D(80), D(130), D(-110))
    history = [sim.state.theta]
    for _ in range(30):
        plant.step(-5.0, 0.5)
        history.append(sim.state.theta)
    assert plant.state.theta == history[-4]
    assert plant.state.step == sim.state.step == 30
    assert plant.at_rest is sim.at_rest


def test_the_torque_limit_clips_the_arm_torques():
    """The paper's case 1 at the paper's pitch, pivot 1 cm from the +x end of the travel,
    driven at -40 m/s^2: the ideal arm needs more shoulder torque than the UR5's 150 N m;
    limited, it never has it. (The planner no longer starts there: at the outer end the
    elbow reaches its speed limit in 16 ms, but the shoulder saturates first.)"""
    start_x = headless.travel_function(SimConfig())(D(130))[1] - 0.01
    regrasp = SimpleNamespace(theta_initial=D(80), pitch=D(130), theta_goal=D(-110),
                              pivot_x=start_x)
    peaks = {}
    for scale in (0.0, 1.0, 0.6):
        # scale 0 here: the ideal arm (limits none; under the default limits urdf, 0 would
        # lift only the torque limit and keep the protective stop at the speed limits).
        cfg = SimConfig(limits="none") if scale == 0.0 else SimConfig(torque_limit_scale=scale)
        sim = Simulator(BAR, cfg)
        sim.reset(regrasp.theta_initial, regrasp.pitch, regrasp.theta_goal, regrasp.pivot_x)
        for _ in range(60):
            sim.step(-40.0, 2.0)
            if sim.fault is not None:  # the protective stop at the elbow's speed limit
                break
        stats = sim.stats
        peaks[scale] = stats.peak_torque
        if scale:
            assert np.all(stats.peak_torque <= scale * stats.effort_limit * (1 + 1e-12))
            assert max(stats.torque_ratio) == pytest.approx(scale)  # it did saturate
    assert peaks[0.0][0] > 150.0  # without the limit: beyond the URDF's
    with pytest.raises(ValueError, match="torque_limit_scale"):
        SimConfig(torque_limit_scale=-1.0)


def test_a_noisy_headless_run_is_reproducible():
    """The noise of a run depends on its seed only, not on what ran before in the process
    (the headless worker reuses its simulator, whose episode count goes on)."""
    imp = Imperfections(theta_noise_std=D(0.3), theta_dot_noise_std=0.1, seed=2)
    first = headless.run_regrasp(D(30), D(-30), imperfections=imp)
    headless.run_regrasp(D(0), D(90))
    again = headless.run_regrasp(D(30), D(-30), imperfections=imp)
    assert repr(first) == repr(again)  # repr: NaN fields compare equal


@pytest.mark.parametrize("case", [(80.0, -110.0, 130.0), (30.0, -30.0, None)])
def test_an_arm_that_falls_short_of_the_command_does_not_lose_the_bar(case):
    """An acceleration limit the controller does not know (25 m/s^2, below the law's 40):
    eq. (11)'s bound at the acceleration the arm *realises* can exceed the one at the
    command, so a grip sized for the command alone let the bar slip out (linear slip at
    t = 0.280 s and 0.068 s, the robustness study on the limited arm). The controller sizes
    the grip for both once it sees the shortfall (``RegraspController._arm_reach``)."""
    theta_i, theta_g, pitch = case
    row = headless.run_regrasp(D(theta_i), D(theta_g), None if pitch is None else D(pitch),
                               imperfections=Imperfections(accel_limit=25.0), estimator=True)
    assert row["linear_slip_steps"] == 0, row["reason"]
    assert row["outcome"] == "success", row["reason"]
    assert abs(row["final_error_deg"]) <= 0.5
