"""The gripper as an actuator (swingup_sim.gripper, issue 13): exact lag and delay, the rate
limit's slope, the force range, the ideal mode; and the simulator applying the *actual*
force to the friction and the linear-slip check, with the safe-stop clamp going through it.

The references are written here (1 - exp(-t / tau), a shift by d, a ramp of slope r), not
taken from the module.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from swingup_core.bar import BarParams
from swingup_core.friction import Contact
from swingup_sim.config import load_config
from swingup_sim.gripper import Gripper
from swingup_sim.simulator import SimConfig, Simulator

DT = 1e-4  # s, the physics substep the simulator steps the gripper with
PITCH = math.radians(130.0)


def _gripper(tau: float = 0.01, delay: int = 0, rate: float = 0.0, low: float = 0.0,
             high: float = 100.0, mode: str = "lag") -> Gripper:
    g = Gripper(mode, tau, delay, rate, low, high, DT)
    g.reset(0.0 if low == 0.0 else low)
    return g


def test_the_lag_step_response_is_exactly_one_minus_exp() -> None:
    tau, f = 0.01, 50.0
    g = _gripper(tau)
    for k in range(1, 1001):
        y = g.step(f)
        assert y == pytest.approx(f * (1.0 - math.exp(-k * DT / tau)), rel=1e-12, abs=1e-12)
    assert g.command == f


def test_the_delay_is_an_exact_shift() -> None:
    steps, tau = 40, 0.01
    delayed, plain = _gripper(tau, delay=steps), _gripper(tau)
    ref = [plain.step(30.0 if k > 3 else 5.0) for k in range(600)]
    out = [delayed.step(30.0 if k > 3 else 5.0) for k in range(600)]
    # held at its reset value (0) for the delay, then exactly the undelayed response
    assert out[:steps] == [0.0] * steps
    assert out[steps:] == pytest.approx(ref[:-steps], rel=1e-12, abs=1e-12)


def test_a_pure_delay_without_lag() -> None:
    g = _gripper(0.0, delay=20)
    out = [g.step(10.0) for _ in range(25)]
    assert out[:20] == [0.0] * 20 and out[20:] == [10.0] * 5


def test_the_rate_limit_is_a_ramp_of_its_slope() -> None:
    rate = 4500.0
    g = _gripper(0.001, rate=rate)  # a fast lag: the rate limit binds
    out = [g.step(100.0) for _ in range(150)]
    slopes = [(b - a) / DT for a, b in zip([0.0, *out], out, strict=False)]
    ramp = [s for s, y in zip(slopes, out, strict=True) if y < 90.0]
    assert len(ramp) > 100 and all(s == pytest.approx(rate, rel=1e-9) for s in ramp)
    assert max(slopes) <= rate * (1 + 1e-12)
    # down as well
    down = [g.step(0.0) for _ in range(300)]
    assert min((b - a) / DT for a, b in zip(out[-1:] + down, down, strict=False)) >= -rate * (
        1 + 1e-12)
    # unlimited when the lag is slower than the limit
    slow = _gripper(0.05, rate=rate)
    first = slow.step(10.0)
    assert first == pytest.approx(10.0 * (1.0 - math.exp(-DT / 0.05)), rel=1e-12)


def test_the_force_stays_within_its_range() -> None:
    g = _gripper(0.002, low=2.0, high=80.0)
    assert g.actual == 2.0
    for _ in range(500):
        assert 2.0 <= g.step(500.0) <= 80.0
    assert g.command == 80.0 and g.actual == pytest.approx(80.0)
    for _ in range(500):
        assert 2.0 <= g.step(-5.0) <= 80.0
    assert g.command == 2.0 and g.actual == pytest.approx(2.0)


def test_ideal_mode_is_the_papers_instant_force() -> None:
    g = _gripper(0.02, delay=50, rate=100.0, mode="ideal")
    assert [g.step(f) for f in (3.0, 70.0, 0.5, 300.0)] == [3.0, 70.0, 0.5, 100.0]


def test_reset_puts_the_gripper_at_rest() -> None:
    g = _gripper(0.01, delay=30)
    for _ in range(100):
        g.step(40.0)
    g.reset(77.0)
    assert g.command == g.actual == 77.0
    assert [g.step(77.0) for _ in range(50)] == [77.0] * 50


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"mode": "slow"}, "mode"), ({"rate": -1.0}, "rate"), ({"low": 5.0, "high": 1.0}, "range"),
    ({"tau": -0.1}, "time constant")])
def test_bad_gripper_settings_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _gripper(**kwargs)


# -- in the simulator ----------------------------------------------------------------------


def test_the_shipped_gripper_is_a_real_one() -> None:
    """The defaults: an actuator no faster than the issue's floor (tau 10 ms, d 2 ms)."""
    _bar, cfg = load_config()
    assert cfg.gripper == "lag"
    assert cfg.gripper_tau_s >= 0.01 and cfg.gripper_delay_s >= 0.002
    assert 0.0 <= cfg.gripper_min_force <= cfg.max_normal_force


@pytest.mark.parametrize(("field", "value", "match"), [
    ("gripper", "instant", "gripper must be one of"),
    ("gripper_delay_s", 0.00015, "whole number of physics substeps"),
    ("gripper_tau_s", -0.01, "gripper_tau_s"),
    ("gripper_min_force", 200.0, "gripper_min_force"),
    ("gripper_rate_limit", math.inf, "gripper_rate_limit")])
def test_bad_simulator_gripper_values_are_refused(field: str, value, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SimConfig(**{field: value})


def _held(cfg: SimConfig) -> Simulator:
    sim = Simulator(BarParams(), cfg)
    sim.reset(math.radians(80.0), PITCH)
    return sim


def test_the_simulator_publishes_command_and_actual_force() -> None:
    cfg = dataclasses.replace(SimConfig(), gripper_tau_s=0.01, gripper_delay_s=0.002,
                              gripper_rate_limit=0.0)
    sim = _held(cfg)
    assert sim.state.normal_force == sim.state.normal_force_command == cfg.max_normal_force
    s = sim.step(0.0, 20.0)
    assert s.normal_force_command == 20.0
    assert s.normal_force == cfg.max_normal_force  # still inside the 2 ms delay
    s = sim.step(0.0, 20.0)
    assert s.normal_force == cfg.max_normal_force
    for _ in range(10):  # 10 ms later: the lag has gone 1 - exp(-1) of the way
        s = sim.step(0.0, 20.0)
    assert s.normal_force == pytest.approx(20.0 + 80.0 * math.exp(-1.0), rel=1e-9)


def test_the_friction_sees_the_actual_force() -> None:
    """A bar released by a command to 0 N goes on being held while the jaws still press."""
    ideal = _held(SimConfig(gripper="ideal"))
    lagged = _held(dataclasses.replace(SimConfig(), gripper_delay_s=0.004))
    ideal.step(0.0, 0.0)
    assert ideal.state.contact == Contact.SLIP  # at once
    for _ in range(4):
        lagged.step(0.0, 0.0)
        assert lagged.state.contact != Contact.SLIP  # the jaws have not opened yet
    for _ in range(30):
        lagged.step(0.0, 0.0)
    assert lagged.state.contact == Contact.SLIP


def test_the_linear_slip_check_uses_the_actual_force() -> None:
    """The same command holds the bar with an instant gripper and lets it slip linearly
    while a slow gripper is still on its way up: the check is of the actual force."""
    def slips(cfg: SimConfig) -> bool:
        sim = _held(dataclasses.replace(cfg, limits="none"))
        for _ in range(400):  # let the jaws open to 2 N (the bar swings, held linearly)
            assert not sim.step(0.0, 2.0).linear_slip
        # a hard push with a grip that would hold it if it were there
        return any(sim.step(-40.0, 40.0).linear_slip for _ in range(20))

    assert not slips(SimConfig(gripper="ideal"))
    assert slips(dataclasses.replace(SimConfig(), gripper_tau_s=0.05, gripper_delay_s=0.005))


def test_min_grip_ratio_is_the_closest_approach_to_linear_slip() -> None:
    sim = _held(SimConfig(gripper="ideal"))
    assert sim.stats.min_grip_ratio > 1.0
    for _ in range(5):
        sim.step(0.0, 1.0)
    expected = 2.0 * sim.bar.mu * 1.0 / sim.state.pivot_reaction
    assert sim.stats.min_grip_ratio == pytest.approx(expected, rel=1e-6)


def test_the_safe_stop_clamp_goes_through_the_gripper_and_holds() -> None:
    """A protective stop or a lost controller clamps at max force at the gripper's pace,
    and that clamp still holds the bar while the arm brakes."""
    cfg = SimConfig()
    sim = _held(cfg)
    for _ in range(300):  # a loose grip, the bar swinging
        sim.step(0.0, 2.0)
    assert sim.state.contact == Contact.SLIP
    sim.safe_stop()
    s = sim.step(0.0, 0.0)
    assert s.normal_force_command == cfg.max_normal_force
    assert s.normal_force < 0.5 * cfg.max_normal_force  # not at once
    for _ in range(1500):
        s = sim.step(0.0, 0.0)
        if sim.at_rest:
            break
    assert sim.at_rest and s.contact != Contact.SLIP
    for _ in range(200):  # held from then on, the clamp reaching the gripper's maximum
        s = sim.step(0.0, 0.0)
        assert s.contact != Contact.SLIP and s.theta_dot == 0.0
    assert s.normal_force == pytest.approx(cfg.max_normal_force, rel=1e-6)
    assert s.linear_slip_count == 0
