"""Unit tests of the controller library: impact direction, ellipse, energy law, grip, config."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swingup_controller import energy_law, grip
from swingup_controller.config import ControllerConfig, load
from swingup_controller.goal import distance_ahead, ellipse_distance_sq, in_ellipse
from swingup_controller.impact import (
    direction,
    goal_direction,
    impact_acceleration,
    paper_direction,
)
from swingup_core.bar import (
    BarParams,
    drive_torque,
    energy,
    energy_rate,
    goal_energy,
    grip_force,
    wrap,
)
from swingup_core.friction import kinetic_torque
from swingup_core.params import ConfigError

ROOT = Path(__file__).resolve().parents[1]
BAR = BarParams()
D = math.radians
angles = st.floats(-math.pi, math.pi, allow_nan=False)
rates = st.floats(-30.0, 30.0, allow_nan=False)


# -- direction function, eqs. (20)-(21) -------------------------------------------------------


def test_paper_cases_direction():
    """Case 1 (phi_o -150 -> 20 deg) turns negative: our g is -1 where the paper prints +1."""
    phi_o, phi_d = wrap(D(80 + 130)), wrap(D(-110 + 130))
    assert goal_direction(phi_o, phi_d) == -1.0
    assert direction(phi_o, phi_d) == -1.0
    assert paper_direction(phi_o) == 1.0
    phi_o, phi_d = wrap(D(-80 + 130)), wrap(D(110 + 130))  # case 2: 50 -> -120
    assert goal_direction(phi_o, phi_d) == 1.0
    assert direction(phi_o, phi_d) == paper_direction(phi_o) == -1.0


@pytest.mark.parametrize("phi_o_deg", [-170, -120, -95, -60, -10, 10, 60, 95, 120, 170])
def test_direction_equals_paper_when_goal_is_positive(phi_o_deg):
    """The paper's two cases of Fig. 3 (below / above the horizontal) are ours with s = +1."""
    phi_o = D(phi_o_deg)
    # turning positive: from phi_o < 0 toward the upright (not past it), from phi_o > 0 down
    phi_d = phi_o / 2.0 if phi_o < 0.0 else wrap(phi_o + D(30))
    assert goal_direction(phi_o, phi_d) == 1.0
    assert direction(phi_o, phi_d) == paper_direction(phi_o)


@given(angles, angles)
def test_kick_accelerates_the_bar_toward_the_goal(phi_o, phi_d):
    """Eq. (3): the kick's own torque -m a l cos phi_o has the sign of the goal direction."""
    s = goal_direction(phi_o, phi_d)
    if s == 0.0 or abs(math.cos(phi_o)) < 1e-6:
        return
    a = impact_acceleration(5.0, phi_o, phi_d)
    kick_torque = drive_torque(BAR, phi_o, a) - drive_torque(BAR, phi_o, 0.0)
    assert math.copysign(1.0, kick_torque) == s
    assert abs(a) == 5.0


def test_goal_direction_goes_through_the_bottom():
    assert goal_direction(D(-30), D(30)) == -1.0  # -30 -> -180 = 180 -> 30, not over the top
    assert goal_direction(D(30), D(-30)) == 1.0
    assert goal_direction(D(170), D(-170)) == 1.0  # 20 deg through the bottom
    assert goal_direction(D(40), D(40)) == 0.0


# -- goal ellipse, eq. (22) ---------------------------------------------------------------------


def test_ellipse_wraps_and_weights():
    assert ellipse_distance_sq(D(-179), 0.0, D(179), 0.02) == pytest.approx(D(2) ** 2)
    assert in_ellipse(D(20.2), 0.0, D(20), 0.02, 0.005)
    assert not in_ellipse(D(20.3), 0.0, D(20), 0.02, 0.005)
    assert in_ellipse(D(20), 0.24, D(20), 0.02, 0.005)  # |phi_dot| <= epsilon / w = 0.25
    assert not in_ellipse(D(20), 0.26, D(20), 0.02, 0.005)
    assert in_ellipse(D(20) + 0.003, 0.19, D(20), 0.02, 0.005)  # 0.003^2 + 0.0038^2 < 0.005^2
    assert not in_ellipse(D(20) + 0.004, 0.19, D(20), 0.02, 0.005)


def test_distance_ahead():
    assert distance_ahead(D(170), 1.0, D(-170)) == pytest.approx(D(20))
    assert distance_ahead(D(170), -1.0, D(-170)) == math.inf  # moving away
    assert distance_ahead(D(-100), -2.0, D(100)) == pytest.approx(D(160))


# -- energy law, eqs. (14), (18), (19) ----------------------------------------------------------


@given(angles, rates, angles)
def test_bare_law_is_eq_18(phi, phi_dot, phi_d):
    e_d = goal_energy(BAR, phi_d)
    expected = 80.0 * (energy(BAR, phi, phi_dot) - e_d) * phi_dot * math.cos(phi)
    assert energy_law.paper_law(BAR, 80.0, phi, phi_dot, e_d) == pytest.approx(expected)


@given(angles, rates, st.floats(0.0, 50.0))
def test_compensation_cancels_the_predicted_friction_power(phi, phi_dot, force):
    """-m a_c l phi_dot cos phi = -2 tau phi_dot where |cos phi| >= cos_min (eq. 14)."""
    if abs(math.cos(phi)) < 0.2:
        return
    a_c = energy_law.friction_compensation(BAR, force, phi, phi_dot, 0.2)
    power = energy_rate(BAR, phi, phi_dot, a_c, 0.0)
    assert power == pytest.approx(-energy_law.friction_power(BAR, force, phi_dot), abs=1e-12)


@given(angles, rates, st.floats(0.0, 100.0))
def test_compensation_is_bounded_where_cos_vanishes(phi, phi_dot, force):
    a_c = energy_law.friction_compensation(BAR, force, phi, phi_dot, 0.2)
    bound = 2.0 * BAR.nu * force / (BAR.mass * BAR.com_offset * 0.2)
    assert abs(a_c) <= bound * (1.0 + 1e-12)
    assert energy_rate(BAR, phi, phi_dot, a_c, 0.0) >= -1e-12  # it only ever adds energy


@settings(max_examples=300)
@given(angles, rates, angles, st.floats(0.0, 50.0), st.booleans(), st.booleans())
def test_dv_dt_never_positive(phi, phi_dot, phi_d, force, compensate, friction):
    """Eq. (19), continuous time: dV/dt = (E - E_d) dE/dt <= 0 for the bare law without
    friction, and for the one-sided compensated law with friction absent, or as predicted
    where the compensation is not saturated (|cos phi| >= cos_min, |a| below the limit)."""
    if compensate is False and friction is True:
        return  # the bare law with friction: that is what the compensation is for
    e_d = goal_energy(BAR, phi_d)
    a = energy_law.swing_acceleration(BAR, 80.0, phi, phi_dot, e_d, force, compensate, 0.2, 40.0)
    if friction and (abs(math.cos(phi)) < 0.2 or abs(a) >= 40.0):
        return  # saturated: friction can win there (the bias and the bleed make up for it)
    tau = kinetic_torque(BAR.nu, force, phi_dot) if friction else 0.0
    v_dot = (energy(BAR, phi, phi_dot) - e_d) * energy_rate(BAR, phi, phi_dot, a, tau)
    assert v_dot <= 1e-12


def test_compensation_is_one_sided():
    phi, phi_dot = D(-150), -5.0
    e = energy(BAR, phi, phi_dot)
    above = energy_law.swing_acceleration(BAR, 80.0, phi, phi_dot, e - 0.01, 10.0, True, 0.2, 1e3)
    bare = energy_law.paper_law(BAR, 80.0, phi, phi_dot, e - 0.01)
    assert above == pytest.approx(bare)
    below = energy_law.swing_acceleration(BAR, 80.0, phi, phi_dot, e + 0.01, 10.0, True, 0.2, 1e3)
    assert below != pytest.approx(energy_law.paper_law(BAR, 80.0, phi, phi_dot, e + 0.01))


def test_acceleration_limit():
    a = energy_law.swing_acceleration(BAR, 80.0, D(180), 20.0, 0.3, 0.0, False, 0.2, 40.0)
    assert abs(a) == 40.0


def test_bleed_removes_the_excess_over_the_remaining_angle():
    force = energy_law.bleed_force(1e-3, 0.1, BAR.nu)
    assert 2.0 * BAR.nu * force * 0.1 == pytest.approx(1e-3)  # friction work = excess
    assert energy_law.bleed_force(-1e-3, 0.1, BAR.nu) == 0.0
    assert energy_law.target_energy(0.2, 0.01, 0.05, 0.1) == pytest.approx(0.205)
    assert energy_law.target_energy(0.2, 0.01, math.inf, 0.1) == pytest.approx(0.21)


# -- grip, eq. (11) and Algorithm 1 lines 11-12 -------------------------------------------------


@given(angles, st.floats(-3.0, 3.0))
def test_clamp_force_exceeds_line_11(phi, velocity):
    decel = grip.brake_limit(BAR, phi, velocity, 20.0, 1.2, 100.0)
    assert 0.0 <= decel <= 20.0
    a_brake = -math.copysign(decel, velocity) if velocity else 0.0
    force = grip.clamp_force(BAR, phi, (0.0, a_brake), 1.2, True, 100.0)
    assert force <= 100.0 + 1e-9
    if decel > 0.0 or abs(BAR.mgl * math.sin(phi)) * 1.2 / BAR.gamma <= 100.0:
        for a in (0.0, a_brake):
            assert force * BAR.gamma >= abs(drive_torque(BAR, phi, a)) * (1.0 - 1e-9)


def test_brake_uses_the_unloading_direction():
    """Braking against gravity unloads the grip: about twice the symmetric deceleration."""
    phi = D(20)
    toward = grip.brake_limit(BAR, phi, -2.0, 1e3, 1.2, 100.0)  # a > 0 against gravity
    away = grip.brake_limit(BAR, phi, 2.0, 1e3, 1.2, 100.0)
    assert toward > 1.5 * away


def test_brake_is_dead_beat_within_the_limit():
    assert grip.brake_acceleration(0.005, 20.0, 0.001) == pytest.approx(-5.0)
    assert grip.brake_acceleration(-2.0, 20.0, 0.001) == 20.0
    assert grip.brake_acceleration(0.0, 20.0, 0.001) == 0.0


def _eq_11_written_out(phi: float, phi_dot: float, phi_ddot: float, a: float,
                      physical: bool) -> float:
    """Eqs. (9)-(11) as the paper writes them, in vectors (not through bar.py).

    The motion plane is the world x-z plane and k the rotation axis, world +y (so that
    k x l = d l / d phi); l points from the pivot to the COM, l (sin phi, 0, cos phi).
    (9)  a_COM = a_gp + phi_ddot k x l + phi_dot k x (phi_dot k x l), a_gp = (a, 0, 0)
    (10) F = m a_COM (the paper) or m (a_COM - g), g = (0, 0, -g) (the project's departure:
         the grip also carries the weight)
    (11) f_N = ||F|| / mu
    """
    m, l = BAR.mass, BAR.com_offset
    k = np.array([0.0, 1.0, 0.0])
    lever = l * np.array([math.sin(phi), 0.0, math.cos(phi)])
    a_com = (np.array([a, 0.0, 0.0]) + np.cross(phi_ddot * k, lever)
             + np.cross(phi_dot * k, np.cross(phi_dot * k, lever)))
    force = m * (a_com - np.array([0.0, 0.0, -BAR.gravity])) if physical else m * a_com
    return float(np.linalg.norm(force)) / BAR.mu


def _eq_3_phi_ddot(phi: float, phi_dot: float, a: float, normal_force: float) -> float:
    """Eq. (3) for phi_ddot with the jaws slipping, 2 tau = -2 nu f_N sgn(phi_dot) (eq. 5)."""
    m, l = BAR.mass, BAR.com_offset
    two_tau = -2.0 * BAR.nu * normal_force * float(np.sign(phi_dot))
    return ((m * BAR.gravity * l * math.sin(phi) - m * a * l * math.cos(phi) + two_tau)
            / (BAR.inertia_com + m * l * l))


@given(angles, rates, st.floats(-500.0, 500.0), st.floats(-60.0, 60.0), st.booleans())
def test_grip_force_is_eqs_9_to_11(phi, phi_dot, phi_ddot, a, physical):
    expected = _eq_11_written_out(phi, phi_dot, phi_ddot, a, physical)
    got = grip_force(BAR, phi, phi_dot, phi_ddot, a, physical)
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)


@given(angles, rates, st.floats(-60.0, 60.0), st.booleans())
def test_swing_force_is_the_fixed_point_of_eqs_3_and_11(phi, phi_dot, a, physical):
    """The swing's grip: f_N = ||F(phi_ddot(f_N))|| / mu, phi_ddot from eq. (3) with the
    friction of that very force, solved here by plain substitution."""
    force = 0.0
    for _ in range(60):
        force = _eq_11_written_out(phi, phi_dot, _eq_3_phi_ddot(phi, phi_dot, a, force), a,
                                   physical)
    got = grip.swing_force(BAR, phi, phi_dot, a, physical, 1.0, 0.0, math.inf, iterations=30)
    assert got == pytest.approx(force, rel=1e-9, abs=1e-12)


def _rk4_bar(phi: float, phi_dot: float, a: float, normal_force: float, h: float,
             steps: int) -> tuple[float, float]:
    """Eq. (3) (slipping jaws, ``_eq_3_phi_ddot``) rolled ``steps`` RK4 steps of ``h`` s
    (h < 0 rolls back in time), at a constant pivot acceleration ``a``."""
    def rate(p: float, w: float) -> tuple[float, float]:
        return w, _eq_3_phi_ddot(p, w, a, normal_force)

    for _ in range(steps):
        k1 = rate(phi, phi_dot)
        k2 = rate(phi + 0.5 * h * k1[0], phi_dot + 0.5 * h * k1[1])
        k3 = rate(phi + 0.5 * h * k2[0], phi_dot + 0.5 * h * k2[1])
        k4 = rate(phi + h * k3[0], phi_dot + h * k3[1])
        phi += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        phi_dot += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    return phi, phi_dot


def _com_acceleration_by_differences(phi: float, phi_dot: float, a: float,
                                     normal_force: float) -> np.ndarray:
    """The COM's acceleration (x, z) at t = 0 from its *position* alone: the bar rolled
    forward and back by eq. (3) under the pivot's constant acceleration a, the COM at
    x_pivot(t) + l sin phi(t), l cos phi(t), and its central second difference. Nothing of
    eq. (9) is used: this is what eq. (9) must agree with."""
    h, sub = 1e-4, 10  # truncation ~ h^2 p'''' / 12: 1e-6 of a_COM here

    def com(t: float) -> np.ndarray:
        p, _ = _rk4_bar(phi, phi_dot, a, normal_force, t / sub, sub) if t else (phi, 0.0)
        return np.array([0.5 * a * t * t + BAR.com_offset * math.sin(p),
                         BAR.com_offset * math.cos(p)])

    return (com(h) - 2.0 * com(0.0) + com(-h)) / (h * h)


@pytest.mark.parametrize("phi_deg, phi_dot, a, physical", [
    (60.0, 1.0, -20.0, True),   # l phi_ddot ~ 17 m/s^2: the angular-acceleration term leads
    (-60.0, -1.0, 20.0, True),
    (100.0, 0.5, 0.0, False),   # gravity alone tips the bar: l phi_ddot ~ 9 m/s^2
])
def test_swing_force_is_eq_11_on_the_com_acceleration_of_a_rolled_out_bar(
        phi_deg: float, phi_dot: float, a: float, physical: bool) -> None:
    """Known answer for eq. (11) through eq. (9): at states where the bar's angular
    acceleration carries most of the COM's acceleration, the swing force equals
    ||m (a_COM - g)|| / mu (eq. 10 as printed: ||m a_COM|| / mu) with a_COM taken by finite
    differences of the COM position along the rolled-out bar, with the friction of that
    very force (the fixed point). A bound that drops the phi_ddot term of eq. (9) is short
    here by tens of per cent; the test fails on it."""
    phi = D(phi_deg)
    force = grip.swing_force(BAR, phi, phi_dot, a, physical, 1.0, 0.0, math.inf,
                             iterations=30)
    a_com = _com_acceleration_by_differences(phi, phi_dot, a, force)
    carried = BAR.mass * (a_com + (np.array([0.0, BAR.gravity]) if physical else 0.0))
    assert force == pytest.approx(float(np.linalg.norm(carried)) / BAR.mu, rel=1e-5)
    phi_ddot = _eq_3_phi_ddot(phi, phi_dot, a, force)
    assert BAR.com_offset * abs(phi_ddot) > 0.5 * np.linalg.norm(a_com)  # the term matters


def test_grip_force_departure_at_rest():
    """Hanging at rest the grip carries the weight, m g / mu (physical); eq. (10) as printed
    gives 0. Swinging through the bottom at 5 rad/s adds the centripetal m l phi_dot^2."""
    assert grip_force(BAR, math.pi, 0.0, 0.0, 0.0, True) == pytest.approx(
        BAR.mass * BAR.gravity / BAR.mu)
    assert grip_force(BAR, math.pi, 0.0, 0.0, 0.0, False) == pytest.approx(0.0, abs=1e-15)
    centripetal = BAR.mass * BAR.com_offset * 25.0
    assert grip_force(BAR, math.pi, 5.0, 0.0, 0.0, False) == pytest.approx(centripetal / BAR.mu)
    assert grip_force(BAR, math.pi, 5.0, 0.0, 0.0, True) == pytest.approx(
        (centripetal + BAR.mass * BAR.gravity) / BAR.mu)


def test_swing_force_is_eq_11_fixed_point():
    phi, phi_dot, a = D(-150), -8.0, 30.0
    force = grip.swing_force(BAR, phi, phi_dot, a, True, 1.0, 0.0, 100.0)
    again = grip.swing_force(BAR, phi, phi_dot, a, True, 1.0, force, 100.0)
    assert force == pytest.approx(again, rel=1e-3)
    assert force > BAR.mass * a / BAR.mu * 0.5


# -- config -----------------------------------------------------------------------------------


def test_every_field_has_a_doc_with_unit():
    for f in dataclasses.fields(ControllerConfig):
        text = f.metadata.get("doc", "")
        if f.type == "str":
            assert "'" in text, f.name  # a choice: the doc lists the values
            continue
        assert "," in text and text.rsplit(",", 1)[1].strip(), f.name


@pytest.mark.parametrize(
    "change, words",
    [
        ({"law": "bare"}, "law must be one of"),
        ({"slip_model": "none"}, "slip_model"),
        ({"gain": -1.0}, "gain"),
        ({"clamp_margin": 1.0}, "clamp_margin"),
        ({"compensation_cos_min": 1.5}, "compensation_cos_min"),
        ({"lambda_rad": 4.0}, "lambda_rad"),
        ({"pitch_rollouts": 0}, "pitch_rollouts"),
        ({"energy_bias": -0.1}, "energy_bias"),
    ],
)
def test_config_refuses_bad_values(change, words):
    with pytest.raises(ValueError, match=words):
        ControllerConfig(**change)


def test_config_file_refuses_unknown_and_mistyped(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("/**:\n  ros__parameters:\n    controller:\n      gian: 80.0\n")
    with pytest.raises(ConfigError, match="unknown parameter"):
        load([path])
    path.write_text("/**:\n  ros__parameters:\n    controller:\n      gain: fast\n")
    with pytest.raises(ConfigError, match="gain must be a number"):
        load([path])
