"""The planar UR5 + bar model of arm.py: frames, conventions, limits, inverse kinematics."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from swingup_core import arm as A  # noqa: N812
from swingup_core.bar import BarParams

BAR = BarParams()
ARM = A.build_arm(BAR, gripper_length=0.1)


def test_model_is_three_planar_joints_plus_the_bar() -> None:
    model = ARM.model
    assert model.nq == model.nv == 4
    assert [model.names[i] for i in range(1, 5)] == [*A.ARM_JOINTS, A.BAR_JOINT]
    assert ARM.joint_names == (*A.ARM_JOINTS, A.BAR_JOINT)
    # URDF limits of shoulder_lift, elbow, wrist_1 (ur5_robot.urdf).
    np.testing.assert_allclose(ARM.effort_limit, [150.0, 150.0, 28.0])
    np.testing.assert_allclose(ARM.velocity_limit, [3.15, 3.15, 3.2])
    assert ARM.model.inertias[ARM.bar_joint].mass == BAR.mass
    assert tuple(model.gravity.linear) == (0.0, 0.0, -BAR.gravity)


def test_pivot_frame_and_bar_follow_the_angle_conventions() -> None:
    """psi from +z about +y, gripper axis (sin psi, cos psi); COM at l (sin phi, cos phi)."""
    model, data = ARM.model, ARM.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 4)
        x, z, psi = A.pivot_pose(ARM, data, q)
        pin.updateFramePlacements(model, data)
        pivot = data.oMf[ARM.pivot_frame]
        np.testing.assert_allclose(pivot.rotation[:, 1], [0.0, 1.0, 0.0], atol=1e-12)
        axis = pivot.rotation[:, 2]
        np.testing.assert_allclose(axis, [math.sin(psi), 0.0, math.cos(psi)], atol=1e-12)
        # psi is the sum of the joint angles plus the offset at q = 0.
        expected = ARM.geometry.psi0 + q[:3].sum()
        assert math.remainder(psi - expected, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        phi = psi + q[3]
        com = data.oMi[ARM.bar_joint].act(model.inertias[ARM.bar_joint].lever)
        np.testing.assert_allclose(
            [com[0] - x, com[2] - z],
            [BAR.com_offset * math.sin(phi), BAR.com_offset * math.cos(phi)], atol=1e-12)
        # The bar joint's inertia about the pivot is I + m l^2.
        assert pin.crba(model, data, q)[3, 3] == pytest.approx(BAR.pivot_inertia, rel=1e-12)



@pytest.mark.parametrize("gripper_length", [0.0, 0.1, 0.25])
def test_closed_form_pivot_jacobian_is_pinocchios(gripper_length: float) -> None:
    """``pivot_jacobian`` (the simulator's per-substep kinematics) against Pinocchio's
    LOCAL_WORLD_ALIGNED frame Jacobian and its time variation, at random configurations
    and rates over the whole circle: rows x and z, the pitch row (1, 1, 1) with a zero
    product, the out-of-plane rows zero, and the bar column zero."""
    arm = ARM if gripper_length == 0.1 else A.build_arm(BAR, gripper_length)
    model, data, lwa = arm.model, arm.model.createData(), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 4)
        v = rng.uniform(-4.0, 4.0, 4)
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        jac = pin.getFrameJacobian(model, data, arm.pivot_frame, lwa)
        bias = pin.getFrameJacobianTimeVariation(model, data, arm.pivot_frame, lwa) @ v
        *rows, bx, bz = A.pivot_jacobian(arm.geometry.chain, *q[:3], *v[:3])
        np.testing.assert_allclose(rows, np.r_[jac[0, :3], jac[2, :3]], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose([bx, bz], bias[[0, 2]], rtol=0.0, atol=1e-11)
        np.testing.assert_array_equal(jac[4, :3], [1.0, 1.0, 1.0])
        assert abs(bias[4]) < 1e-12
        np.testing.assert_allclose(jac[[1, 3, 5], :3], 0.0, atol=1e-12)
        np.testing.assert_allclose(jac[:, 3], 0.0, atol=1e-12)
    # The segment lengths are the model's: a longer gripper moves the pivot's columns.
    assert arm.geometry.wrist_to_pivot == pytest.approx(A.WRIST_TO_TOOL0 + gripper_length)

@pytest.mark.parametrize("psi_deg", [-180.0, -130.0, -45.0, 0.0, 60.0, 130.0, 180.0])
def test_inverse_kinematics_round_trip(psi_deg: float) -> None:
    psi = math.radians(psi_deg)
    data = ARM.model.createData()
    x0, z0 = A.default_pivot(ARM.geometry, psi)
    for dx, dz in [(0.0, 0.0), (-0.3, 0.0), (0.3, 0.0), (0.1, 0.2), (0.0, -0.25)]:
        q = A.inverse_kinematics(ARM, (x0 + dx, z0 + dz), psi)
        x, z, p = A.pivot_pose(ARM, data, np.append(q, 0.0))
        assert (x, z) == pytest.approx((x0 + dx, z0 + dz), abs=1e-12)
        assert math.remainder(p - psi, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert np.all(q >= ARM.model.lowerPositionLimit[:3])
        assert np.all(q <= ARM.model.upperPositionLimit[:3])
        pin.forwardKinematics(ARM.model, data, np.append(q, 0.0))
        elbow, wrist = data.oMi[2].translation, data.oMi[3].translation
        shoulder = data.oMi[1].translation
        line_z = shoulder[2] + (wrist[2] - shoulder[2]) * (elbow[0] - shoulder[0]) / (
            wrist[0] - shoulder[0])
        assert elbow[2] >= line_z  # elbow up


def test_default_pivot_is_farthest_from_the_singular_reach() -> None:
    geo = ARM.geometry
    r_min, r_max = geo.reach
    best = (r_max - r_min) / 2
    assert best == pytest.approx(min(geo.link1, geo.link2))
    for psi in np.radians([-150.0, 0.0, 130.0]):
        x0, z0 = A.default_pivot(geo, psi)
        x_min, x_max = A.travel_limits(geo, z0, psi)
        assert x0 - x_min == pytest.approx(best)  # +- min(L1, L2) of horizontal travel
        assert x_max - x0 == pytest.approx(best)
        assert A.singularity_margin(geo, (x0, z0), psi) == pytest.approx(best)
        for dx, dz in [(0.05, 0.0), (-0.05, 0.0), (0.0, 0.05), (0.0, -0.05)]:
            assert A.singularity_margin(geo, (x0 + dx, z0 + dz), psi) < best
        # Along the travel the margin shrinks only linearly (radial motion).
        for dx in (-0.2, 0.2):
            assert A.singularity_margin(geo, (x0 + dx, z0), psi) == pytest.approx(best - 0.2)


def test_unreachable_pivot_is_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="out of reach"):
        A.inverse_kinematics(ARM, (1.2, 0.0), 0.0)
    with pytest.raises(ValueError, match="finite"):
        A.inverse_kinematics(ARM, (math.nan, 0.0), 0.0)
    with pytest.raises(ValueError, match="gripper_length"):
        A.build_arm(BAR, gripper_length=-0.1)
