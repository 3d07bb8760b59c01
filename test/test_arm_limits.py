"""The arm's limits envelope, the saturated law and the limit-aware planner (issue 12).

Pure library tests (no ROS): ``swingup_core.arm_limits`` against Pinocchio itself,
``swingup_controller.limits`` on model rollouts, and the planner's refusal.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pinocchio as pin
import pytest

from swingup_controller import limits, pitch
from swingup_controller.algorithm import Phase
from swingup_controller.config import ControllerConfig
from swingup_controller.limits import COAST_S, ArmSpec
from swingup_controller.outcome import Reason
from swingup_controller.request import RequestError, plan
from swingup_core import arm as arm_model
from swingup_core.arm_limits import build_envelope
from swingup_core.bar import BarParams, wrap

BAR = BarParams()
SPEC = ArmSpec(0.1, 0.02, BAR.gravity)
PSI = math.radians(130.0)
NAN = math.nan


@pytest.fixture(scope="module")
def arm() -> arm_model.ArmModel:
    return arm_model.build_arm(BAR, 0.1)


@pytest.fixture(scope="module")
def env(arm):
    z = arm_model.default_pivot(arm.geometry, PSI)[1]
    return build_envelope(arm, PSI, z, 0.02)


def _ik_derivatives(arm, x: float, z: float, h: float = 1e-6):
    q = arm_model.inverse_kinematics(arm, (x, z), PSI, 0.0)
    qp = arm_model.inverse_kinematics(arm, (x + h, z), PSI, -1.0)
    qm = arm_model.inverse_kinematics(arm, (x - h, z), PSI, -1.0)
    return q, (qp - qm) / (2 * h), (qp - 2 * q + qm) / (h * h)


def test_dq_dx_moves_the_pivot_along_x_only(arm, env) -> None:
    data = arm.model.createData()
    for k in range(3, len(env.x) - 3, 23):
        x = float(env.x[k])
        q = np.append(arm_model.inverse_kinematics(arm, (x, env.z), PSI, 0.0), 0.0)
        jac = pin.computeFrameJacobian(arm.model, data, q, arm.pivot_frame,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        s = np.append(env.at(float(x)).s, 0.0)
        twist = jac @ s  # (vx, vy, vz, wx, wy, wz) per unit pivot speed
        assert twist[0] == pytest.approx(1.0, abs=1e-5)
        assert twist[2] == pytest.approx(0.0, abs=1e-5)
        assert twist[4] == pytest.approx(0.0, abs=1e-5)


def test_v_max_puts_the_limiting_joint_exactly_at_its_limit(env) -> None:
    for k in range(0, len(env.x), 17):
        x = float(env.x[k])
        speeds = np.abs(env.joint_speeds(x, float(env.v_max[k]))) / env.velocity_limit
        assert max(speeds) == pytest.approx(1.0, rel=1e-9)
        assert int(np.argmax(speeds)) == env.limiting_joint(x)


@pytest.mark.parametrize("held", [False, True])
def test_tabulated_torques_equal_rnea_of_the_full_model(arm, env, held) -> None:
    """tau(x, v, a) of the envelope (bar included) = pin.rnea of arm + bar."""
    rng = np.random.default_rng(3)
    data = arm.model.createData()
    m, l, ip = BAR.mass, BAR.com_offset, BAR.pivot_inertia
    for _ in range(6):
        k = int(rng.integers(5, len(env.x) - 5))
        x = float(env.x[k])  # a grid point: the interpolation error is tested elsewhere
        v, a = rng.uniform(-1.0, 1.0), rng.uniform(-20.0, 20.0)
        theta = rng.uniform(-math.pi, math.pi)
        phi = PSI + theta
        q, s, s2 = _ik_derivatives(arm, x, env.z)
        if held:
            theta_dot, friction, phi_ddot = 0.0, None, 0.0
        else:
            theta_dot, friction = rng.uniform(-8.0, 8.0), rng.uniform(-0.2, 0.2)
            phi_ddot = (m * BAR.gravity * l * math.sin(phi) - m * a * l * math.cos(phi)
                        + friction) / ip
        qf, vf = np.append(q, theta), np.append(s * v, theta_dot)
        af = np.append(s * a + s2 * v * v, phi_ddot)
        expected = pin.rnea(arm.model, data, qf, vf, af)[:3]
        got = env.torques(x, v, a, BAR, phi, theta_dot, friction)
        assert np.allclose(got, expected, rtol=1e-3, atol=2e-3), (got, expected)


def test_row_is_the_linear_interpolation_of_the_table_clamped_at_the_ends(env) -> None:
    table = env._rows
    dx = (env.x_max - env.x_min) / (len(table) - 1)
    for k, f in ((0, 0.0), (3, 0.25), (len(table) // 2, 0.5), (len(table) - 2, 0.9)):
        got = env.row(env.x_min + (k + f) * dx)
        u = (env.x_min + (k + f) * dx - env.x_min) / (env.x_max - env.x_min) * (len(table) - 1)
        i, w = int(u), u - int(u)
        assert got == [p + w * (q - p) for p, q in zip(table[i], table[i + 1], strict=True)]
        assert got == pytest.approx([p + f * (q - p) for p, q in zip(table[k], table[k + 1],
                                                                      strict=True)])
    assert env.row(env.x_min - 1.0) == table[0]
    assert env.row(env.x_max + 1.0) == table[-1]


def test_accel_interval_keeps_every_torque_within_the_fraction(env) -> None:
    row = env.row(0.6)
    alpha, beta = env.torque_affine(row, 0.5, BAR, 1.0, 2.0, 0.05)
    lo, hi, j_lo, j_hi = env.accel_interval(alpha, beta, 0.9)
    assert lo < 0.0 < hi
    for a in (lo, hi):
        ratios = [abs(al * a + be) / e for al, be, e in zip(alpha, beta, env.effort_limit,
                                                            strict=True)]
        assert max(ratios) == pytest.approx(0.9, rel=1e-9)
    assert j_lo >= 0 and j_hi >= 0


def _checked_rollout(theta_o: float, theta_d: float, x0: float, cfg: ControllerConfig):
    """A limited model rollout, checking every step: speed under the cap, room to stop."""
    z, window = pitch._line(SPEC, PSI)
    env = pitch._env(SPEC, PSI, z, window)
    worst = {"speed": 0.0, "room": math.inf}
    phi_goal = wrap(theta_d + PSI)
    stop_decel = limits._stop_curves(env, BAR, phi_goal, cfg.speed_margin, cfg.effort_margin,
                                     cfg.brake_decel, cfg.clamp_margin,
                                     cfg.max_normal_force)[2]

    def watch(state, cmd) -> None:
        x, v = state.pivot_position, state.pivot_velocity
        worst["speed"] = max(worst["speed"], abs(v) / env.speed_limit(x))
        if abs(v) > 1e-6:
            end = window[1] if v > 0.0 else window[0]
            # Stop from here at the brake deceleration the limiter plans with, after the
            # catch's coast: the stop must end inside the window.
            decel = stop_decel
            need = abs(v) * COAST_S + v * v / (2.0 * decel)
            worst["room"] = min(worst["room"], abs(end - x) - need)

    result = pitch.limited_rollout(theta_o, theta_d, PSI, BAR, cfg, SPEC, x0, observer=watch)
    return result, worst


@pytest.mark.parametrize(("theta_o", "theta_d"), [(80.0, -110.0), (-80.0, 110.0)])
def test_saturated_law_never_exceeds_the_speed_cap_and_keeps_room_to_stop(
        theta_o, theta_d) -> None:
    cfg = ControllerConfig()
    assert cfg.arm_limits == "urdf"
    result, worst = _checked_rollout(math.radians(theta_o), math.radians(theta_d), 0.445, cfg)
    assert result.phase == Phase.DONE, result.text
    assert worst["speed"] <= cfg.speed_margin * 1.01
    assert worst["room"] > 0.0
    assert max(result.predicted_speed_ratio) <= cfg.speed_margin + pitch.RATIO_TOLERANCE
    assert max(result.predicted_effort_ratio) <= cfg.effort_margin + pitch.RATIO_TOLERANCE
    assert abs(math.degrees(result.theta_final) - theta_d) < 0.5


def test_without_limits_the_law_is_todays() -> None:
    """arm_limits none: the paper's case 1 catches at ~0.33 s, as before (an arm line in the
    goal changes nothing). On the paper's gripper, as the paper's timing is."""
    cfg = dataclasses.replace(ControllerConfig(), arm_limits="none", gripper_tau_s=0.0,
                              gripper_delay_s=0.0)
    a = pitch.rollout(math.radians(80), math.radians(-110), PSI, BAR, cfg)
    b = pitch.limited_rollout(math.radians(80), math.radians(-110), PSI, BAR, cfg, SPEC, 0.93)
    assert a.phase == b.phase == Phase.DONE
    assert a.catch_time == pytest.approx(0.343, abs=0.01)
    assert b.catch_time == a.catch_time and b.steps == a.steps
    assert b.predicted_speed_ratio == ()


def test_planner_places_the_paper_cases_within_the_limits() -> None:
    cfg = ControllerConfig()
    for theta_o, theta_d in ((80.0, -110.0), (-80.0, 110.0)):
        p = plan(math.radians(theta_o), math.radians(theta_d), PSI, NAN, NAN, NAN, NAN, BAR,
                 cfg, arm=SPEC)
        assert p.travel_min < p.pivot_x < p.travel_max
        assert p.pivot_height == pytest.approx(SPEC.default_height(PSI))
        assert "peak joint speed" in p.pitch_reason


@pytest.mark.parametrize(("gripper", "factors"), [
    ({"gripper_tau_s": 0.0, "gripper_delay_s": 0.0}, (3.11, 3.11)),  # the 3.11x
    ({}, (3.11, 3.5)),  # the default gripper's (3.29x): the grip planned ahead drags more
], ids=["paper's gripper", "default gripper"])
def test_planner_refuses_what_the_limited_arm_cannot_do_naming_the_joint(gripper,
                                                                         factors) -> None:
    """At 20 % of the speed limits the paper's case cannot pump its energy in time at
    pitch 130 deg: ARM_LIMIT, with what the ideal-arm law would need, joint named. With
    the default gripper too: while its kick was timed from the lagging jaws' breakaway the
    ideal-arm swing outgrew the travel and the refusal was ROLLOUT_FAILS, no joint named."""
    cfg = dataclasses.replace(ControllerConfig(), speed_margin=0.2, **gripper)
    with pytest.raises(RequestError) as err:
        plan(math.radians(80), math.radians(-110), PSI, NAN, NAN, NAN, NAN, BAR, cfg, arm=SPEC)
    assert err.value.reason == Reason.ARM_LIMIT
    assert "the elbow's speed limit" in str(err.value)
    factor = float(re.search(r"needs at least ([0-9.]+)x", str(err.value)).group(1))
    assert factors[0] <= factor <= factors[1]


def test_config_validates_the_limits_parameters() -> None:
    with pytest.raises(ValueError, match="arm_limits"):
        dataclasses.replace(ControllerConfig(), arm_limits="ur10")
    with pytest.raises(ValueError, match="speed_margin"):
        dataclasses.replace(ControllerConfig(), speed_margin=1.5)
    with pytest.raises(ValueError, match="effort_margin"):
        dataclasses.replace(ControllerConfig(), effort_margin=0.0)
