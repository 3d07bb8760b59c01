"""The EKF in front of Algorithm 1 (swingup_controller.estimator). Pure library, no ROS.

The bar is swung on the simulator by a fixed command sequence (an impact, then a slipping
grip), the filter is fed the same commands; its estimate is compared with the simulator's
true state.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from swingup_controller.algorithm import RegraspController
from swingup_controller.config import ControllerConfig
from swingup_controller.estimator import EstimatingController, PendulumEKF, make_controller
from swingup_core.bar import BarParams
from swingup_sim.imperfections import Imperfections, ImperfectPlant
from swingup_sim.simulator import SimConfig, Simulator
from swingup_studies.headless import run_regrasp

BAR = BarParams()
CFG = ControllerConfig()
D = math.radians


def _command(k: int) -> tuple[float, float]:
    """An impact toward the goal for 20 ms, then the pivot still and a light grip."""
    return (-5.0, 0.4) if k < 20 else (0.0, 0.4)


def _swing(steps: int, imperfections: Imperfections | None = None):
    """(measured states, true states, commands) of a free swing of the paper's case 1, on
    the paper's gripper (the commands here are the forces the jaws press)."""
    sim = Simulator(BAR, SimConfig(gripper="ideal"))
    plant = ImperfectPlant(sim, imperfections) if imperfections else sim
    plant.reset(D(80), D(130), D(-110))
    measured, true, commands = [plant.state], [sim.state], []
    for k in range(steps):
        a, f = _command(k)
        commands.append((a, f))
        measured.append(plant.step(a, f))
        true.append(sim.state)
    return measured, true, commands


def _filter(cfg: ControllerConfig, measured, commands, start: int = 0):
    ekf = PendulumEKF(BAR, cfg)
    out = {}
    for k in range(start, len(measured)):
        out[k] = ekf.estimate(measured[k].plant_state())
        if k < len(commands):
            ekf.record(*commands[k])
    return out


def test_the_estimate_converges_on_a_clean_pendulum():
    """Started mid-swing with phi_dot = 0 (the true one is several rad/s), the filter
    converges to the simulator's state within 0.1 s and stays there."""
    measured, true, commands = _swing(400)
    start = 100
    assert abs(true[start].theta_dot) > 2.0
    est = _filter(CFG, measured, commands, start)
    errors = [abs(est[k].theta_dot - true[k].theta_dot) for k in range(start, 401)]
    assert errors[0] > 2.0
    # From 0.1 s after the start on, rad/s (the swing's rate is several rad/s; what is left
    # is the model's integration error against the simulator's, which the filter tracks).
    assert max(errors[100:]) < 0.05
    assert float(np.sqrt(np.mean(np.square(errors[100:])))) < 0.015
    angle = [abs(est[k].theta - true[k].theta) for k in range(start + 100, 401)]
    assert max(angle) < D(0.01)
    k = 300
    assert est[k].phi == pytest.approx(est[k].theta + true[k].psi, abs=1e-12)
    assert est[k].step == measured[k].step and est[k].psi == measured[k].psi


def test_the_estimate_beats_finite_differences_of_a_noisy_theta():
    std = D(0.2)
    imp = Imperfections(theta_noise_std=std, seed=3)
    measured, true, commands = _swing(600, imp)
    cfg = dataclasses.replace(CFG, estimator_theta_std=std)
    est = _filter(cfg, measured, commands)
    ks = range(100, 601)
    dt = CFG.control_period_s
    raw = np.array([(measured[k].theta - measured[k - 1].theta) / dt for k in ks])
    ekf = np.array([est[k].theta_dot for k in ks])
    truth = np.array([true[k].theta_dot for k in ks])
    rms_raw = float(np.sqrt(np.mean((raw - truth) ** 2)))
    rms_ekf = float(np.sqrt(np.mean((ekf - truth) ** 2)))
    print(f"\ntheta_dot RMS error: finite differences {rms_raw:.3f} rad/s, EKF {rms_ekf:.3f}")
    assert rms_raw > 3.0  # ~ sqrt(2) std / dt
    assert rms_ekf < 0.05 * rms_raw
    angle_rms = np.sqrt(np.mean([(est[k].theta - true[k].theta) ** 2 for k in ks]))
    assert angle_rms < 0.5 * std  # the angle is smoothed too


def test_the_estimate_predicts_through_a_known_latency():
    n = 8
    imp = Imperfections(latency_s=n * 1e-3)
    measured, true, commands = _swing(300, imp)
    cfg = dataclasses.replace(CFG, estimator_latency_s=n * 1e-3)
    est = _filter(cfg, measured, commands)
    ks = range(50, 301)
    late = max(abs(measured[k].theta - true[k].theta) for k in ks)
    ekf = max(abs(est[k].theta - true[k].theta) for k in ks)
    rate = max(abs(est[k].theta_dot - true[k].theta_dot) for k in ks)
    print(f"\nlatency {n} ms: raw angle error up to {math.degrees(late):.2f} deg, "
          f"EKF {math.degrees(ekf):.4f} deg, rate {rate:.4f} rad/s")
    assert late > D(2.0)
    assert ekf < D(0.05)
    assert rate < 0.05


def test_the_same_state_again_is_not_filtered_twice_and_a_reset_restarts():
    measured, _, commands = _swing(40)
    ekf = PendulumEKF(BAR, CFG)
    for k in range(30):
        ekf.estimate(measured[k].plant_state())
        ekf.record(*commands[k])
    first = ekf.estimate(measured[30].plant_state())
    x, p = ekf.x, ekf.p
    assert ekf.estimate(measured[30].plant_state()) is first
    assert (ekf.x, ekf.p) == (x, p)
    again = ekf.estimate(measured[5].plant_state())  # not the next step: start afresh
    assert again.phi == pytest.approx(measured[5].phi)
    assert again.theta_dot == pytest.approx(0.0, abs=1e-9)


def test_make_controller_and_the_config():
    assert type(make_controller(BAR, CFG)) is RegraspController
    wrapped = make_controller(BAR, dataclasses.replace(CFG, estimator="ekf"))
    assert isinstance(wrapped, EstimatingController)
    assert isinstance(wrapped, RegraspController)  # Algorithm 1 itself, not a forwarder
    assert not hasattr(wrapped, "__getattr__")
    with pytest.raises(ValueError, match="estimator must be one of none, ekf"):
        ControllerConfig(estimator="kalman")
    with pytest.raises(ValueError, match="estimator_theta_std"):
        ControllerConfig(estimator_theta_std=0.0)
    with pytest.raises(ValueError, match="not a whole number of control periods"):
        PendulumEKF(BAR, dataclasses.replace(CFG, estimator_latency_s=0.0015))


def test_clean_regrasps_succeed_behind_the_estimator():
    for theta_o, theta_d, pitch in ((80, -110, 130), (-80, 110, 130), (0, 90, None)):
        row = run_regrasp(D(theta_o), D(theta_d), None if pitch is None else D(pitch),
                          estimator=True)
        assert row["outcome"] == "success", row
        assert row["estimator"] == "ekf"


def test_the_estimator_rescues_a_noisy_rate_and_a_late_sensor():
    """Where the measured state alone fails (noisy theta_dot; 5 ms latency), the EKF (told
    the sensor's specification, headless.calibrated) succeeds. On the paper's gripper, where
    these figures were measured (through the default gripper the bare controller with the
    grip planned ahead no longer fails both)."""
    from swingup_studies.headless import calibrated

    sim = SimConfig(gripper="ideal")
    paper = dataclasses.replace(CFG, gripper_tau_s=0.0, gripper_delay_s=0.0)
    for imp in (Imperfections(theta_dot_noise_std=1.0, seed=1),
                Imperfections(latency_s=5e-3)):
        bare = run_regrasp(D(80), D(-110), D(130), sim_cfg=sim, ctrl_cfg=paper,
                           imperfections=imp, estimator=False)
        ekf = run_regrasp(D(80), D(-110), D(130), sim_cfg=sim, imperfections=imp,
                          ctrl_cfg=calibrated(paper, imp), estimator=True)
        assert bare["outcome"] == "failed", bare
        assert ekf["outcome"] == "success", ekf
