"""The UR5's URDF limits in the simulator (issue 12): ``SimConfig.limits`` 'urdf' | 'none'.

'urdf' (the default): the arm torques saturate at ``torque_limit_scale`` x the URDF effort
limit, and a joint past its URDF velocity limit triggers a protective stop (the fault names
the joint, its speed and the limit; the bar is clamped and the arm braked within the torque
limits until at rest). 'none': the paper's ideal arm.

The speed tests drive the pivot with a known profile (accelerate at A for N steps, then
decelerate at -A for N steps, the bar clamped), and choose A from the ideal arm's own peak
joint speed ratio on that profile, so that the limiting joint's peak is exactly 1 % below
or just past its limit.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from swingup_core.arm import ARM_JOINTS
from swingup_core.bar import BarParams
from swingup_sim.imperfections import Imperfections, ImperfectPlant
from swingup_sim.simulator import Fault, SimConfig, Simulator, WorkspaceError

BAR = BarParams()
PITCH = math.radians(130.0)
THETA = math.radians(-90.0)
STEPS = 150  # per half of the profile (0.15 s accelerating, 0.15 s braking)
F_N = 100.0  # N per jaw: the bar stays clamped


def _run(limits: str, accel: float, steps: int = STEPS, **cfg) -> Simulator:
    """The profile on a fresh simulator; stops stepping once at rest after a fault."""
    sim = Simulator(BAR, SimConfig(limits=limits, **cfg))
    sim.reset(THETA, PITCH)
    for k in range(2 * steps):
        sim.step(accel if k < steps else -accel, F_N)
    return sim


def _speed_ratio(sim: Simulator) -> np.ndarray:
    stats = sim.stats
    return stats.peak_velocity / stats.velocity_limit


def _accel_for(ratio: float) -> float:
    """The profile's A whose limiting joint peaks at ``ratio`` x its velocity limit, on
    the ideal arm. Start from the Jacobian (the pivot's speed at the end of the ramp, at the
    start posture), then a few fixed-point steps A <- A ratio / measured (the posture
    changes along the ramp, so the peak is nearly but not exactly linear in A)."""
    sim = Simulator(BAR, SimConfig(limits="none"))
    q = np.asarray(sim.reset(THETA, PITCH).joint_positions)
    full = pin.computeFrameJacobian(sim.arm.model, sim.arm.model.createData(), q,
                                    sim.arm.pivot_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    planar = full[[0, 2, 4], :3]  # rows x, z, pitch; the arm's three joints
    per_speed = np.abs(np.linalg.solve(planar, [1.0, 0.0, 0.0]))  # rad/s per m/s of pivot
    v_pivot = ratio * min(sim.arm.velocity_limit / per_speed)
    accel = v_pivot / (STEPS * sim.cfg.control_dt)
    for _ in range(8):
        measured = _speed_ratio(_run("none", accel)).max()
        if abs(measured / ratio - 1.0) < 1e-6:
            break
        accel *= ratio / measured
    return accel


@pytest.fixture(scope="module")
def profile() -> dict[str, float]:
    return {"below": _accel_for(0.99), "past": _accel_for(1.0005)}


def test_the_ideal_arm_profiles_are_what_the_test_wants(profile) -> None:
    below, past = _run("none", profile["below"]), _run("none", profile["past"])
    assert _speed_ratio(below).max() == pytest.approx(0.99, abs=1e-5)
    assert _speed_ratio(past).max() == pytest.approx(1.0005, abs=1e-5)
    assert int(np.argmax(_speed_ratio(past))) == ARM_JOINTS.index("elbow_joint")
    # Within the effort limits: below the speed limit, 'urdf' must be the ideal arm exactly.
    assert below.stats.torque_ratio.max() < 0.9 and past.stats.torque_ratio.max() < 0.9
    assert below.fault is None and past.fault is None  # 'none' never stops


def test_no_protective_stop_one_percent_below_the_velocity_limit(profile) -> None:
    ideal, limited = _run("none", profile["below"]), _run("urdf", profile["below"])
    assert limited.fault is None
    assert not limited.safe_stopping
    # Below every limit the limited arm is the ideal arm, bit for bit.
    assert limited.state.joint_velocities == ideal.state.joint_velocities
    assert limited.state.joint_positions == ideal.state.joint_positions
    assert np.array_equal(limited.stats.peak_velocity, ideal.stats.peak_velocity)


def test_protective_stop_at_the_velocity_limit(profile) -> None:
    sim = Simulator(BAR, SimConfig(limits="urdf"))
    sim.reset(THETA, PITCH)
    limit = float(sim.arm.velocity_limit[ARM_JOINTS.index("elbow_joint")])
    tripped_at = None
    for k in range(2 * STEPS):
        state = sim.step(profile["past"] if k < STEPS else -profile["past"], F_N)
        if sim.fault is not None and tripped_at is None:
            tripped_at = k
            assert state.safe_stop and state.normal_force == sim.cfg.max_normal_force
    fault = sim.fault
    assert isinstance(fault, Fault) and tripped_at is not None
    assert fault.kind == "protective_stop"
    assert fault.joint == "elbow_joint"
    assert fault.limit == limit
    # Caught in the substep that passed it: above the limit by less than one substep's gain.
    assert limit < fault.value < limit * 1.001
    for words in ("elbow_joint", f"{fault.value:.3f} rad/s", f"{limit:.3f} rad/s"):
        assert words in fault.text, (words, fault.text)
    with pytest.raises(AttributeError):
        fault.value = 0.0  # frozen
    # The safe state: commands are ignored (a wild one here) until the arm is at rest.
    for _ in range(3000):
        if sim.at_rest:
            break
        state = sim.step(80.0, 0.0)
        assert state.normal_force == sim.cfg.max_normal_force
    assert sim.at_rest and sim.state.safe_stop
    # Braked within the effort limits (saturation is on), and the stop is recorded once.
    assert np.all(sim.stats.peak_torque <= sim.stats.effort_limit * (1 + 1e-12))
    assert sim.fault is fault
    # A reset clears it and arms the stop again.
    sim.reset(THETA, PITCH)
    assert sim.fault is None and not sim.safe_stopping


def test_limits_none_does_not_stop_past_the_velocity_limit(profile) -> None:
    sim = _run("none", 1.5 * profile["past"])
    assert sim.fault is None and not sim.safe_stopping
    assert _speed_ratio(sim).max() > 1.3


def test_arm_torques_saturate_at_the_effort_limit() -> None:
    """A hard start (150 m/s^2 from rest) asks the shoulder for 1.5x its 150 N m."""
    def demand(limits: str, scale: float = 1.0) -> Simulator:
        sim = Simulator(BAR, SimConfig(limits=limits, torque_limit_scale=scale))
        sim.reset(THETA, PITCH)
        for _ in range(5):  # 5 ms: within 70 % of the velocity limits
            state = sim.step(-150.0, F_N)
            efforts = np.abs(state.joint_efforts[:3])
            if limits == "urdf" and scale:
                assert np.all(efforts <= scale * sim.arm.effort_limit * (1 + 1e-12))
        assert sim.fault is None
        return sim

    ideal = demand("none")
    assert ideal.stats.torque_ratio.max() > 1.4  # what the ideal arm gives
    assert demand("none", 0.5).stats.torque_ratio.max() > 1.2  # 'none' ignores the scale
    for scale in (1.0, 0.6):
        limited = demand("urdf", scale)
        assert limited.stats.torque_ratio.max() == pytest.approx(scale)  # it saturated
        # ... and so the pivot fell short of the commanded motion.
        assert abs(limited.state.pivot_velocity) < abs(ideal.state.pivot_velocity)
    assert demand("urdf", 0.0).stats.torque_ratio.max() > 1.2  # scale 0: no torque limit


def test_limits_are_validated() -> None:
    with pytest.raises(ValueError, match="limits must be one of urdf, none"):
        SimConfig(limits="ur5")
    assert SimConfig().limits == "urdf" and SimConfig().torque_limit_scale == 1.0


def test_the_workspace_edge_is_a_fault_too() -> None:
    sim = Simulator(BAR, SimConfig(limits="none"))
    sim.reset(THETA, PITCH)
    with pytest.raises(WorkspaceError) as caught:
        for _ in range(3000):
            sim.step(5.0, F_N)
    fault = sim.fault
    assert fault is not None and fault.kind == "workspace" and fault.joint == ""
    assert fault.text == str(caught.value)
    assert fault.value == sim.state.pivot_position
    assert fault.limit == pytest.approx(sim.travel_limits[1], abs=5e-3)  # the +x end


def test_reset_pivot_height() -> None:
    sim = Simulator(BAR, SimConfig())
    default = sim.reset(THETA, PITCH)
    same = sim.reset(THETA, PITCH, math.nan, math.nan, math.nan)
    assert same.pivot_height == default.pivot_height
    assert same.pivot_position == default.pivot_position
    lower = sim.reset(THETA, PITCH, math.nan, math.nan, default.pivot_height - 0.1)
    assert lower.pivot_height == pytest.approx(default.pivot_height - 0.1, abs=1e-9)
    assert lower.pivot_position == pytest.approx(default.pivot_position, abs=1e-9)
    moved = sim.reset(THETA, PITCH, math.nan, 0.5, 0.2)
    assert (moved.pivot_position, moved.pivot_height) == pytest.approx((0.5, 0.2), abs=1e-9)
    with pytest.raises(ValueError, match="out of reach"):
        sim.reset(THETA, PITCH, math.nan, math.nan, 5.0)


def test_the_imperfect_plant_passes_the_fault_and_the_height_through(profile) -> None:
    plant = ImperfectPlant(Simulator(BAR, SimConfig()), Imperfections(latency_s=2e-3))
    start = plant.reset(THETA, PITCH, math.nan, math.nan, 0.0)
    assert plant.true_state.pivot_height == pytest.approx(0.0, abs=1e-9)
    assert start.step == 0 and plant.fault is None
    for k in range(2 * STEPS):  # harder: the posture on this line is another
        plant.step(1.5 * profile["past"] * (1 if k < STEPS else -1), F_N)
        if plant.fault is not None:
            break
    assert plant.fault is plant.sim.fault and plant.fault.kind == "protective_stop"
