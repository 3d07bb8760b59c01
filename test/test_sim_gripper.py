"""The gripper as an actuator (swingup_sim.gripper, issue 13): exact lag and delay, the rate
limit's slope, the force range, the ideal mode.

The references are written here (1 - exp(-t / tau), a shift by d, a ramp of slope r), not
taken from the module.
"""

from __future__ import annotations

import math

import pytest

from swingup_sim.gripper import Gripper

DT = 1e-4  # s, the physics substep the simulator steps the gripper with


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
