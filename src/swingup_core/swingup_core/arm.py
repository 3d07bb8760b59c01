"""The planar UR5 holding the bar: Pinocchio model, pivot frame and inverse kinematics.

Pure library (Pinocchio + numpy, no rclpy).

Model. ``example_robot_data.load('ur5')`` reduced with ``pin.buildReducedModel`` by locking
shoulder_pan, wrist_2 and wrist_3 at 0. What is left is a 3R arm (shoulder_lift, elbow,
wrist_1); all three axes are world +y, so the arm moves in the world x-z plane (the bar
model's plane, :mod:`swingup_core.bar`) and every rotation is about +y, the sense of phi.
At q = 0 the arm is stretched along +x at shoulder height and the wrist points down.

Pivot frame ``pivot`` (attached to wrist_1_joint, i.e. rigidly to wrist_3_link). With
wrist_2 locked at 0 the UR5 flange (tool0) faces along world y, out of the motion plane, so
tool0's z axis cannot be the gripper axis. The gripper axis is taken in the plane instead,
along the wrist_2 link: the in-plane direction from the wrist_1 axis to the wrist_3 axis
(as for a jaw gripper mounted on an angle bracket on the flange, jaws pointing along the
last link). The pivot frame's z axis is that gripper axis, its y axis world +y, and its
origin tool0 moved ``gripper_length`` along the gripper axis (the jaw centre). The pitch psi
is the angle of this z axis from the upward vertical about +y, the paper's psi: with
R_y(psi) the frame's world rotation, the axis points along (sin psi, cos psi) in (x, z).
In the plane the pivot lies on the gripper axis through the wrist_1 axis, at
``WRIST_TO_TOOL0 + gripper_length`` from it; the out-of-plane (y) offsets of the UR5 links
do not affect the planar dynamics.

Bar. An extra passive revolute joint ``bar_joint`` about the pivot frame's y axis (world
+y) at the pivot, carrying a body of mass m with its COM at l along the joint frame's z
(so theta = 0 is the bar along the gripper axis and phi = theta + psi), rotational inertia
I about the COM for the in-plane rotation (a thin rod otherwise). Its joint angle is the
paper's theta.

Inverse kinematics. With the pitch fixed the wrist_1 axis moves with the pivot, so the
problem is a 2R chain (upper arm L1 = 0.425 m, forearm L2 = 0.39225 m) placing the wrist_1
axis W = pivot - d (sin psi, cos psi), solved in closed form, elbow up. The wrist's
reachable set is the annulus |L1 - L2| <= |W - S| <= L1 + L2 around the shoulder_lift axis
S, both boundaries singular. The default pivot (:func:`default_pivot`) puts the wrist at
the middle radius (L1 + L2 + |L1 - L2|) / 2 = max(L1, L2), the largest possible distance
(min(L1, L2) ~ 0.39 m) from both singular boundaries, and of that circle at the point in
front (+x) at shoulder height: there a horizontal swing is purely radial (mostly the elbow
folding and unfolding) and the pivot can travel min(L1, L2) ~ 0.39 m either way before a
boundary, the distance to the nearer boundary shrinking only linearly. A horizontal line
off shoulder height has a longer chord of the annulus, but only by passing closer to the
shoulder, where horizontal motion becomes tangential at a small radius and the shoulder
rate grows as 1/r. Floor and self collisions are not modelled.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import example_robot_data
import numpy as np
import pinocchio as pin

from swingup_core.bar import BarParams, wrap

ARM_JOINTS = ("shoulder_lift_joint", "elbow_joint", "wrist_1_joint")
LOCKED_JOINTS = ("shoulder_pan_joint", "wrist_2_joint", "wrist_3_joint")
BAR_JOINT = "bar_joint"
PIVOT_FRAME = "pivot"
BAR_FRAME = "bar"
#: In-plane distance from the wrist_1 axis to tool0 along the gripper axis (UR5 wrist_2 link).
WRIST_TO_TOOL0 = 0.09465
#: Inertia about the bar's own long axis, a thin rod's (only in-plane rotation is exercised).
_ROD_AXIAL_INERTIA = 1e-9


@dataclass(frozen=True)
class PlanarGeometry:
    """The arm's geometry in the x-z plane, read off the Pinocchio model at q = 0."""

    shoulder: tuple[float, float]  # (x, z) of the shoulder_lift axis, m
    link1: float  # shoulder_lift -> elbow, m
    link2: float  # elbow -> wrist_1, m
    wrist_to_pivot: float  # wrist_1 axis -> pivot along the gripper axis, m
    angle1: float  # direction of the upper arm at q = 0, rad (from +z about +y)
    angle2: float  # direction of the forearm at q = 0, rad
    psi0: float  # gripper pitch at q = 0, rad
    angle3: float  # direction from the wrist_1 axis to the pivot at q = 0, rad (= psi0 here)

    @property
    def chain(self) -> tuple[float, float, float, float, float, float]:
        """(angle1, angle2, angle3, link1, link2, wrist_to_pivot): the three segments from
        the shoulder to the pivot, as :func:`pivot_jacobian` takes them."""
        return (self.angle1, self.angle2, self.angle3, self.link1, self.link2,
                self.wrist_to_pivot)

    @property
    def reach(self) -> tuple[float, float]:
        """(r_min, r_max): the wrist's distance range from the shoulder, both singular."""
        return abs(self.link1 - self.link2), self.link1 + self.link2


@dataclass(frozen=True)
class ArmModel:
    """The Pinocchio model of the arm + bar and the indices the simulator needs."""

    model: pin.Model
    pivot_frame: int  # frame id of ``pivot``
    bar_joint: int  # joint id of ``bar_joint``
    geometry: PlanarGeometry
    effort_limit: np.ndarray  # (3,) URDF effortLimit of the arm joints, N m
    velocity_limit: np.ndarray  # (3,) URDF velocityLimit of the arm joints, rad/s
    joint_names: tuple[str, ...]  # the 3 arm joints then the bar joint


def _direction(x: float, z: float) -> float:
    """Angle of the in-plane vector (x, z) from the upward vertical about +y."""
    return math.atan2(x, z)


@functools.cache
def _reduced_ur5_cached() -> pin.Model:
    full = example_robot_data.load("ur5").model
    locked = [full.getJointId(name) for name in LOCKED_JOINTS]
    return pin.buildReducedModel(full, locked, pin.neutral(full))


def _reduced_ur5() -> pin.Model:
    """A fresh copy of the reduced UR5 (parsing the URDF once per process)."""
    return pin.Model(_reduced_ur5_cached())


def build_arm(bar: BarParams, gripper_length: float = 0.1) -> ArmModel:
    """The reduced planar UR5 with the pivot frame and the bar joint + body (see module doc)."""
    if not math.isfinite(gripper_length) or gripper_length < 0.0:
        raise ValueError(f"gripper_length must be a finite number >= 0, got {gripper_length!r}")
    model = _reduced_ur5()
    model.gravity.linear = np.array([0.0, 0.0, -bar.gravity])
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateFramePlacements(model, data)
    joints = [model.getJointId(name) for name in ARM_JOINTS]
    for jid in joints:  # the planar model relies on every axis being world +y
        axis = data.oMi[jid].rotation[:, 1]
        if not np.allclose(axis, [0.0, 1.0, 0.0], atol=1e-9):
            raise RuntimeError(f"{model.names[jid]} axis is {axis}, expected world +y")
    wrist = joints[-1]
    o_wrist = data.oMi[wrist]
    gripper_axis = data.oMf[model.getFrameId("wrist_3_link")].translation - o_wrist.translation
    gripper_axis[1] = 0.0  # the in-plane part: the y offsets are out of the motion plane
    gripper_axis /= np.linalg.norm(gripper_axis)
    psi0 = _direction(gripper_axis[0], gripper_axis[2])
    origin = data.oMf[model.getFrameId("tool0")].translation + gripper_length * gripper_axis
    # Frame rotation R_y(psi0) in the world, expressed relative to the wrist_1 joint frame.
    placement = o_wrist.inverse() * pin.SE3(pin.utils.rpyToMatrix(0.0, psi0, 0.0), origin)
    pivot = model.addFrame(pin.Frame(PIVOT_FRAME, wrist, placement, pin.FrameType.OP_FRAME))
    bar_joint = _add_bar(model, bar, wrist, placement, pivot)
    geometry = _geometry(data, joints, origin, psi0)
    idx = [model.joints[j].idx_v for j in joints]
    return ArmModel(
        model=model,
        pivot_frame=pivot,
        bar_joint=bar_joint,
        geometry=geometry,
        effort_limit=np.array(model.effortLimit[idx]),
        velocity_limit=np.array(model.velocityLimit[idx]),
        joint_names=(*ARM_JOINTS, BAR_JOINT),
    )


def _add_bar(
    model: pin.Model, bar: BarParams, parent: int, placement: pin.SE3, pivot_frame: int
) -> int:
    """The passive bar joint (about world +y) at the pivot and the bar's body."""
    inf = np.array([np.inf])
    bar_joint = model.addJoint(
        parent, pin.JointModelRY(), placement, BAR_JOINT, np.zeros(1), inf, -inf, inf
    )
    rot = np.diag([bar.inertia_com, bar.inertia_com, _ROD_AXIAL_INERTIA])
    inertia = pin.Inertia(bar.mass, np.array([0.0, 0.0, bar.com_offset]), rot)
    model.appendBodyToJoint(bar_joint, inertia, pin.SE3.Identity())
    model.addBodyFrame(BAR_FRAME, bar_joint, pin.SE3.Identity(), pivot_frame)
    return bar_joint


def _geometry(data: pin.Data, joints: list[int], pivot: np.ndarray, psi0: float) -> PlanarGeometry:
    s, e, w = (data.oMi[j].translation for j in joints)
    upper, fore = e - s, w - e
    return PlanarGeometry(
        shoulder=(float(s[0]), float(s[2])),
        link1=float(math.hypot(upper[0], upper[2])),
        link2=float(math.hypot(fore[0], fore[2])),
        wrist_to_pivot=float(math.hypot(pivot[0] - w[0], pivot[2] - w[2])),
        angle1=_direction(upper[0], upper[2]),
        angle2=_direction(fore[0], fore[2]),
        psi0=psi0,
        angle3=_direction(pivot[0] - w[0], pivot[2] - w[2]),
    )


def pivot_jacobian(
    chain: tuple[float, ...], q0: float, q1: float, q2: float, v0: float, v1: float, v2: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """The pivot's planar Jacobian and its velocity product, in closed form from floats.

    The x and z rows of Pinocchio's ``getFrameJacobian`` of the pivot frame
    (LOCAL_WORLD_ALIGNED) for the arm joints (q0, q1, q2), and the x and z parts of
    ``getFrameJacobianTimeVariation(...) @ v``: the pivot's classical acceleration at zero
    joint acceleration. The pitch row is (1, 1, 1) and its product 0 (all three axes are
    world +y, :func:`build_arm` checks it). In the x-z plane the pivot is
    ``shoulder + sum_k L_k (sin t_k, cos t_k)`` over the upper arm, the forearm and the
    wrist-to-pivot segment, ``t_k`` the cumulative joint angle plus the segment's direction
    at q = 0 (directions and lengths read off the model: ``chain`` is
    :attr:`PlanarGeometry.chain`). So column j of J is the sum over the segments k >= j of
    ``L_k (cos t_k, -sin t_k)`` and the product is ``-sum_k L_k (sin t_k, cos t_k) w_k^2``
    (w_k the cumulative joint rate); the bar joint does not move the pivot. Six
    trigonometric calls instead of three Pinocchio calls: the simulator evaluates it every
    physics substep (hence a plain tuple, not the dataclass's attributes); the tests check
    it against Pinocchio.

    Returns (jx0, jx1, jx2, jz0, jz1, jz2, bx, bz).
    """
    a1, a2, a3, l1, l2, l3 = chain
    t1 = a1 + q0
    t2 = a2 + q0 + q1
    t3 = a3 + q0 + q1 + q2
    c1, s1 = l1 * math.cos(t1), l1 * math.sin(t1)
    c2, s2 = l2 * math.cos(t2), l2 * math.sin(t2)
    c3, s3 = l3 * math.cos(t3), l3 * math.sin(t3)
    w1 = v0 * v0
    w2 = (v0 + v1) * (v0 + v1)
    w3 = (v0 + v1 + v2) * (v0 + v1 + v2)
    c23, s23 = c2 + c3, s2 + s3
    return (c1 + c23, c23, c3, -s1 - s23, -s23, -s3,
            -(s1 * w1 + s2 * w2 + s3 * w3), -(c1 * w1 + c2 * w2 + c3 * w3))


def wrist_point(geo: PlanarGeometry, pivot_xz: tuple[float, float], psi: float) -> np.ndarray:
    """The wrist_1 axis (x, z) that puts the pivot at ``pivot_xz`` with pitch ``psi``."""
    d = geo.wrist_to_pivot
    return np.array([pivot_xz[0] - d * math.sin(psi), pivot_xz[1] - d * math.cos(psi)])


def singularity_margin(geo: PlanarGeometry, pivot_xz: tuple[float, float], psi: float) -> float:
    """Distance (m) of the wrist from the nearer singular boundary of its annulus (< 0: out)."""
    d = geo.wrist_to_pivot  # wrist_point in floats: the simulator calls this every step
    wx = pivot_xz[0] - d * math.sin(psi) - geo.shoulder[0]
    wz = pivot_xz[1] - d * math.cos(psi) - geo.shoulder[1]
    r = math.hypot(wx, wz)
    r_min, r_max = geo.reach
    return min(r - r_min, r_max - r)


def default_pivot(geo: PlanarGeometry, psi: float) -> tuple[float, float]:
    """The pivot point with the most horizontal travel at pitch ``psi`` (see module doc)."""
    r_min, r_max = geo.reach
    wx = geo.shoulder[0] + 0.5 * (r_min + r_max)
    wz = geo.shoulder[1]
    d = geo.wrist_to_pivot
    return wx + d * math.sin(psi), wz + d * math.cos(psi)


def travel_limits(
    geo: PlanarGeometry, pivot_z: float, psi: float, margin: float = 0.0
) -> tuple[float, float]:
    """Horizontal pivot range (x_min, x_max) at height ``pivot_z`` and pitch ``psi``.

    The front (+x) part of the horizontal line that keeps the wrist at least ``margin`` from
    both singular boundaries of its annulus; raises ValueError if there is none.
    """
    d = geo.wrist_to_pivot
    h = pivot_z - d * math.cos(psi) - geo.shoulder[1]
    r_min, r_max = geo.reach
    outer = (r_max - margin) ** 2 - h * h
    if outer <= 0.0:
        raise ValueError(f"pivot height {pivot_z:.3f} m is out of reach at pitch {psi:.3f} rad")
    inner = max((r_min + margin) ** 2 - h * h, 0.0)
    offset = geo.shoulder[0] + d * math.sin(psi)
    return offset + math.sqrt(inner), offset + math.sqrt(outer)


def inverse_kinematics(
    arm: ArmModel, pivot_xz: tuple[float, float], psi: float, margin: float = 0.0
) -> np.ndarray:
    """Arm joint angles (3,) placing the pivot at ``pivot_xz`` with gripper pitch ``psi``.

    Closed-form 2R solution for the wrist, elbow up (the elbow above the shoulder-wrist
    line); the wrist_1 angle sets the pitch. Raises ValueError with the reason if the wrist
    would be closer than ``margin`` to a singular boundary (or beyond it).
    """
    geo = arm.geometry
    if not all(math.isfinite(v) for v in (*pivot_xz, psi)):
        raise ValueError(f"pivot {pivot_xz} and pitch {psi} must be finite")
    left = singularity_margin(geo, pivot_xz, psi)
    if left < margin:
        r_min, r_max = geo.reach
        raise ValueError(
            f"pivot ({pivot_xz[0]:.3f}, {pivot_xz[1]:.3f}) m at pitch {math.degrees(psi):.1f} deg"
            f" is out of reach: the wrist would be {-left * 1e3:.1f} mm beyond the"
            f" {margin * 1e3:.1f} mm margin of the reachable annulus"
            f" {r_min:.3f}..{r_max:.3f} m around the shoulder"
        )
    w = wrist_point(geo, pivot_xz, psi)
    dx, dz = w[0] - geo.shoulder[0], w[1] - geo.shoulder[1]
    l1, l2 = geo.link1, geo.link2
    cos_rel = (dx * dx + dz * dz - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    best = None
    for rel in (math.acos(max(-1.0, min(1.0, cos_rel))), -math.acos(max(-1.0, min(1.0, cos_rel)))):
        upper = _direction(dx, dz) - math.atan2(l2 * math.sin(rel), l1 + l2 * math.cos(rel))
        elbow_z = l1 * math.cos(upper)
        if best is None or elbow_z > best[0]:
            best = (elbow_z, upper, rel)
    _, upper, rel = best
    q1 = upper - geo.angle1
    q2 = upper + rel - geo.angle2 - q1
    q3 = psi - geo.psi0 - q1 - q2
    return np.array([wrap(q1), wrap(q2), wrap(q3)])


def pivot_pose(arm: ArmModel, data: pin.Data, q: np.ndarray) -> tuple[float, float, float]:
    """(x, z, psi) of the pivot frame for the full configuration ``q`` (forward kinematics)."""
    pin.forwardKinematics(arm.model, data, q)
    placement = pin.updateFramePlacement(arm.model, data, arm.pivot_frame)
    rot = placement.rotation
    return (
        float(placement.translation[0]),
        float(placement.translation[2]),
        _direction(rot[0, 2], rot[2, 2]),
    )


def link_points(arm: ArmModel, data: pin.Data, q: np.ndarray) -> list[np.ndarray]:
    """World points for drawing: the 3 arm joint axes, the pivot, and the bar's COM."""
    model = arm.model
    pin.forwardKinematics(model, data, q)
    points = [data.oMi[model.getJointId(name)].translation.copy() for name in ARM_JOINTS]
    points.append(pin.updateFramePlacement(model, data, arm.pivot_frame).translation.copy())
    points.append(data.oMi[arm.bar_joint].act(model.inertias[arm.bar_joint].lever))
    return points
