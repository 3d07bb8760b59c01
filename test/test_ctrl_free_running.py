"""Free-running (issue 14), on the library: the plant steps on its own clock and holds the
last command it received, the controller answers the newest state, late.

The emulation is the graph's timing with the simulator's free-running timer: state j goes
out at j dt; an answer to state k computed with latency L (periods) reaches the plant at
(k + L) dt and first drives the step into state k + ceil(L) (L <= 1: at once, as lockstep);
until then the plant holds the previous command; the controller, free again at (k + L) dt,
answers the newest state out by then. The latencies are drawn (seeded) from a loaded
machine's shape: mostly within the period, some one to three periods late.
"""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from swingup_bringup.nodes import PROFILES
from swingup_controller.algorithm import Phase, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.estimator import PendulumEKF, make_controller
from swingup_controller.latency import AnswerLatency, percentile
from swingup_controller.outcome import Reason
from swingup_core.bar import BarParams
from swingup_sim.simulator import Simulator
from swingup_studies.headless import at_rate, plan_regrasp

D = math.radians
#: (latency in periods, weight): 70 % within the period, the rest one to three late.
LATENCIES = ((0.4, 0.7), (1.3, 0.2), (2.6, 0.08), (3.5, 0.02))


def draw(rng: random.Random) -> float:
    values, weights = zip(*LATENCIES, strict=True)
    return rng.choices(values, weights)[0]


def free_run(cfg: ControllerConfig, sim_cfg, seed: int, case=(80.0, -110.0, 130.0)):
    """The paper's case, free-running as the module doc says: the controller, its answers'
    latencies (periods) and the final state."""
    bar = BarParams()
    regrasp = plan_regrasp(D(case[0]), D(case[1]), D(case[2]), bar, cfg, sim_cfg)
    sim = Simulator(bar, sim_cfg)
    sim.reset(regrasp.theta_initial, regrasp.pitch, regrasp.theta_goal, regrasp.pivot_x)
    ctrl = make_controller(bar, cfg)
    ok, message = ctrl.arm(RegraspGoal(sim.state.episode, regrasp.theta_goal, regrasp.pitch,
                                       regrasp.gain, regrasp.impact, regrasp.tolerance,
                                       regrasp.timeout, **regrasp.goal_fields()))
    assert ok, message
    rng = random.Random(seed)
    latency = AnswerLatency(cfg.control_period_s)
    held = (0.0, cfg.max_normal_force)  # the plant's reset: clamped, at rest
    arriving: dict[int, tuple[float, float]] = {}  # step it first drives -> command
    free_at, lags = 0.0, []
    limit = round((regrasp.timeout + cfg.settle_timeout_s + 1.0) / cfg.control_period_s)
    for j in range(limit):
        if j >= free_at:  # the controller answers state j, the newest out
            lag = draw(rng)
            ctrl.lead_steps = latency.lead_steps
            cmd = ctrl.update(sim.state.plant_state())
            latency.observe(j, lag * cfg.control_period_s)
            lags.append(lag)
            if cmd.phase in (Phase.DONE, Phase.ABORTED):
                break
            arriving[j + max(1, math.ceil(lag))] = (cmd.pivot_acceleration, cmd.normal_force)
            free_at = j + lag
        held = arriving.pop(j + 1, held)  # the newest command in by the coming step
        sim.step(*held)
    return ctrl, latency, sim.state


def free_config(control_dt: float, **changes):
    sim_cfg, cfg = at_rate(control_dt)
    return sim_cfg, dataclasses.replace(cfg, **changes)


#: The node table's free_running profile, as the controller node gets it.
FREE = {k.removeprefix("controller."): v
        for k, v in PROFILES["free_running"]["controller"].items()}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_free_running_at_500_hz_succeeds_with_late_answers(seed: int) -> None:
    sim_cfg, cfg = free_config(0.002, **FREE)
    ctrl, latency, final = free_run(cfg, sim_cfg, seed)
    summary = latency.summary()
    assert summary.deadline_misses > 0.2 * summary.answers  # the test is late, and often
    assert summary.skipped_states > 0
    assert ctrl.phase == Phase.DONE, ctrl.record.text
    error = math.degrees(abs(final.theta - ctrl.goal.theta_goal))
    assert error <= 0.5 and final.linear_slip_count == 0, (error, final.linear_slip_count)


def test_lockstep_rules_abort_the_same_run_as_a_lost_state() -> None:
    """The same late answers to a controller that expects lockstep: the first skipped
    state is lost (so the free-running rules are what the test above relies on)."""
    sim_cfg, cfg = free_config(0.002, **{**FREE, "free_running": False})
    ctrl, _, _ = free_run(cfg, sim_cfg, 1)
    assert ctrl.phase == Phase.ABORTED and ctrl.record.reason == Reason.LOST_STATE


def test_a_gap_past_lost_state_periods_is_still_lost() -> None:
    sim_cfg, cfg = free_config(0.002, **{**FREE, "lost_state_periods": 2.0})
    ctrl, _, _ = free_run(cfg, sim_cfg, 1)
    assert ctrl.phase == Phase.ABORTED and ctrl.record.reason == Reason.LOST_STATE
    assert "since the previous state" in ctrl.record.text


def test_the_filter_predicts_through_a_gap_and_over_the_lead() -> None:
    """Known answer: skipping states k+1..k+g-1 and fusing k+g predicts g times with the
    held command first, as feeding the filter every state (each fused with the same
    measurement weight) would not; the lead is that many more mean-only periods."""
    sim_cfg, cfg = free_config(0.002, free_running=True, estimator="ekf")
    bar = BarParams()
    sim = Simulator(bar, sim_cfg)
    sim.reset(D(80.0), D(130.0))
    ekf = PendulumEKF(bar, cfg)
    held = (3.0, 20.0)
    ekf.estimate(sim.state.plant_state())
    ekf.record(*held)
    x0, p0 = ekf.x.copy(), ekf.p.copy()
    for _ in range(4):
        sim.step(*held)
    state = sim.state.plant_state()  # three states skipped, the fourth fused
    twin = PendulumEKF(bar, cfg)
    twin.x, twin.p = x0.copy(), p0.copy()
    for _ in range(4):
        twin.predict(*held)
    twin.update(math.atan2(math.sin(state.theta + state.psi), math.cos(state.theta + state.psi)))
    ekf.lead_steps = 2
    out = ekf.estimate(state)
    assert ekf.x == pytest.approx(twin.x, abs=1e-12)
    phi, rate, d = twin.x.tolist()
    for _ in range(2):
        phi, rate = twin._advance(phi, rate, d, *held)
    assert out.phi_dot == pytest.approx(rate, abs=1e-12)
    assert math.remainder(out.phi - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_latency_lead_misses_and_skips() -> None:
    lat = AnswerLatency(0.002)
    assert lat.lead_steps == 0  # nothing measured: lockstep's answer within the period
    for step, ms in ((10, 1.0), (11, 3.0), (14, 5.0)):
        lat.observe(step, ms * 1e-3)
    s = lat.summary()
    assert (s.answers, s.deadline_misses, s.skipped_states) == (3, 2, 2)
    assert s.p50_ms == pytest.approx(3.0) and s.max_ms == pytest.approx(5.0)
    mean = 1.0e-3
    for x in (3.0e-3, 5.0e-3):
        mean += 0.05 * (x - mean)
    assert lat.lead_steps == int(mean / 0.002)
    for k in range(200):  # a steady 4.5 ms: two periods late
        lat.observe(20 + k, 4.5e-3)
    assert lat.lead_steps == 2
    lat.reset()
    assert lat.summary().answers == 0 and lat.lead_steps == 2  # the lead carries over
    assert percentile([], 50) != percentile([], 50)  # NaN
    with pytest.raises(ValueError):
        AnswerLatency(0.0)
