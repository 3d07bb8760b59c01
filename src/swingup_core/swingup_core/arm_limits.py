"""What the UR5 can do along the pivot's horizontal line: speed and torque envelope.

Pure library (numpy + Pinocchio, no rclpy). The paper assumes an arm that realises any
pivot acceleration (Section III-A); a real UR5 has a velocityLimit and an effortLimit per
joint (the URDF's, :class:`swingup_core.arm.ArmModel`). This module tabulates, once per
regrasp (pitch psi, pivot height z), what those limits mean for the pivot moving along x at
constant height and pitch, so the controller can respect them at 1 kHz by interpolation
(no Pinocchio call per control step).

Kinematics. With z and psi fixed, the arm's joints follow the pivot: J qdot = (v, 0, 0)
(J the 3x3 planar pivot Jacobian, rows x, z, pitch), so ``qdot = s(x) v`` with
``s = dq/dx`` (from the closed-form IK, central differences), and
``qddot = s a + s'(x) v^2``. The largest pivot speed at x is
``v_max(x) = min_i vlim_i / |s_i(x)|``; the joint that attains the min is the limiting one.

Dynamics. The arm's own torques (the bar left out) along the line are affine in a and v^2:
``tau_arm = A(x) a + B(x) v^2 + G(x)``, with ``G = rnea(q, 0, 0)``, ``A = rnea(q, 0, s) - G``
(= M s) and ``B = rnea(q, s, s') - G`` (= M s' + C(q, s) s). The bar is added exactly at run
time, through the wrench the arm applies to it at the pivot: the force
``F = m (a_COM - g)`` (eq. 9-10 with gravity) and the moment about y, which is the bar
joint's torque, ``tau_b = I_p phi_ddot - m l (g sin phi - a cos phi)`` (eq. 3 solved):
``tau = tau_arm + Jx F_x + Jz F_z + tau_b`` (the pitch row of J is (1, 1, 1)). With the bar
slipping, phi_ddot follows eq. (3) from a and the jaws' torque, so tau stays affine in a;
with the bar held (stuck or clamped) phi_ddot = 0. The tests check this against
``pin.rnea`` of the full model (arm + bar).

Stop curves. :meth:`Envelope.stop_caps` builds, for each direction of motion, the largest
speed from which the pivot can still come to rest inside the window at a given deceleration
while never exceeding ``fraction * v_max``: a backward pass from the window's end,
``cap(x) = min(fraction v_max(x), sqrt(cap(x + dx)^2 + 2 b(x) dx))``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from swingup_core import arm as arm_model
from swingup_core.bar import BarParams

#: Grid spacing of the tabulated envelope along x, m.
GRID_STEP = 0.004
#: Central-difference step of the IK for s = dq/dx and s', m.
_FD_STEP = 1e-5
#: Row layout of the tabulated values (one row of floats per grid point).
_S, _VMAX, _A, _B, _G, _JX, _JZ = 0, 3, 4, 7, 10, 13, 16
_ROW = 19
#: Short names of the arm joints, for sentences.
SHORT_NAMES = ("shoulder", "elbow", "wrist")


def joint_label(index: int) -> str:
    """'elbow (elbow_joint)': how a sentence names arm joint ``index``."""
    return SHORT_NAMES[index]


@dataclass(frozen=True)
class Posture:
    """The envelope interpolated at one x (floats, cheap)."""

    s: tuple[float, float, float]  # dq/dx, rad/m
    v_max: float  # m/s
    a_coef: tuple[float, float, float]  # A, N m s^2/m
    b_coef: tuple[float, float, float]  # B, N m s^2/m^2
    gravity: tuple[float, float, float]  # G, N m
    jx: tuple[float, float, float]  # pivot Jacobian row x, m/rad (torque per N along x)
    jz: tuple[float, float, float]  # row z


@dataclass(frozen=True, eq=False)
class Envelope:
    """The posture envelope along the pivot line at pitch ``psi`` and height ``z``."""

    psi: float  # rad
    z: float  # m
    x_min: float  # m, the window (within the singularity margin)
    x_max: float  # m
    x: np.ndarray  # (N,) grid, m
    s: np.ndarray  # (N, 3) dq/dx, rad/m
    v_max: np.ndarray  # (N,) m/s
    limiting: np.ndarray  # (N,) int, the joint that sets v_max
    a_coef: np.ndarray  # (N, 3)
    b_coef: np.ndarray  # (N, 3)
    gravity: np.ndarray  # (N, 3)
    jx: np.ndarray  # (N, 3)
    jz: np.ndarray  # (N, 3)
    velocity_limit: np.ndarray  # (3,) rad/s
    effort_limit: np.ndarray  # (3,) N m
    joint_names: tuple[str, ...]
    _rows: list = field(repr=False, compare=False, default_factory=list)

    # -- fast queries (pure Python floats) -------------------------------------------------

    def row(self, x: float) -> list[float]:
        """The 19 tabulated values at ``x``, linearly interpolated (clamped at the ends)."""
        rows = self._rows
        u = (x - self.x_min) / (self.x_max - self.x_min) * (len(rows) - 1)
        if u <= 0.0:
            return rows[0]
        n = len(rows) - 1
        if u >= n:
            return rows[n]
        i = int(u)
        f = u - i
        # p + f (q - p) with q - p tabulated (__post_init__): the same floats, one
        # subtraction fewer per value (the controller interpolates ~20 rows a period).
        return [p + f * d for p, d in zip(rows[i], self._steps[i], strict=True)]

    def at(self, x: float) -> Posture:
        r = self.row(x)
        return Posture(tuple(r[0:3]), r[3], tuple(r[4:7]), tuple(r[7:10]), tuple(r[10:13]),
                       tuple(r[13:16]), tuple(r[16:19]))

    def speed_limit(self, x: float) -> float:
        """v_max(x), m/s."""
        return self.row(x)[_VMAX]

    def joint_speeds(self, x: float, v: float) -> list[float]:
        """qdot (3,) for pivot speed v at x, rad/s."""
        r = self.row(x)
        return [r[0] * v, r[1] * v, r[2] * v]

    def torque_affine(self, row: list[float], v: float, bar: BarParams, phi: float,
                      phi_dot: float, friction: float | None
                      ) -> tuple[list[float], list[float]]:
        """(alpha, beta): the joint torques are ``alpha_i a + beta_i`` at pivot speed ``v``.

        ``friction``: the jaws' torque on the slipping bar (N m, both jaws, eq. 5), or None
        for a bar held by the jaws (phi_ddot = 0). See the module doc.
        """
        m, l, g, ip = bar.mass, bar.com_offset, bar.gravity, bar.pivot_inertia
        sn, cs = math.sin(phi), math.cos(phi)
        if friction is None:
            p0 = p1 = 0.0
        else:  # eq. (3): I_p phi_dd = m g l sin phi - m a l cos phi + 2 tau
            p0 = (m * g * l * sn + friction) / ip
            p1 = -m * l * cs / ip
        w2 = phi_dot * phi_dot
        # F = m (a_COM - g) = fx1 a + fx0, fz1 a + fz0 (eq. 9 with phi_dd = p0 + p1 a)
        fx1, fx0 = m * (1.0 + l * cs * p1), m * (l * cs * p0 - l * sn * w2)
        fz1, fz0 = -m * l * sn * p1, m * (g - l * sn * p0 - l * cs * w2)
        # moment on the bar: tau_b = I_p phi_dd - m l (g sin phi - a cos phi)
        tb1, tb0 = ip * p1 + m * l * cs, ip * p0 - m * l * g * sn
        v2 = v * v
        # The three joints written out (A_i + Jx_i fx1 + Jz_i fz1 + tb1, ...): a loop with
        # appends cost as much as the arithmetic, at ~20 calls per control period.
        a0, a1, a2, b0, b1, b2, g0, g1, g2, x0, x1, x2, z0, z1, z2 = row[_A:_JZ + 3]
        return ([a0 + x0 * fx1 + z0 * fz1 + tb1, a1 + x1 * fx1 + z1 * fz1 + tb1,
                 a2 + x2 * fx1 + z2 * fz1 + tb1],
                [b0 * v2 + g0 + x0 * fx0 + z0 * fz0 + tb0,
                 b1 * v2 + g1 + x1 * fx0 + z1 * fz0 + tb0,
                 b2 * v2 + g2 + x2 * fx0 + z2 * fz0 + tb0])

    def torques(self, x: float, v: float, a: float, bar: BarParams, phi: float,
                phi_dot: float, friction: float | None) -> list[float]:
        """Joint torques (3,) at pivot (x, v, a) with the bar at (phi, phi_dot), N m."""
        alpha, beta = self.torque_affine(self.row(x), v, bar, phi, phi_dot, friction)
        return [al * a + be for al, be in zip(alpha, beta, strict=True)]

    def accel_interval(self, alpha: list[float], beta: list[float], fraction: float
                       ) -> tuple[float, float, int, int]:
        """(a_lo, a_hi, joint_lo, joint_hi): |alpha_i a + beta_i| <= fraction effort_i.

        a_lo > a_hi when no acceleration fits (e.g. gravity alone is beyond the fraction).
        The joints are those that set each bound (-1: unbounded).
        """
        lo, hi, j_lo, j_hi = -math.inf, math.inf, -1, -1
        lim = self._limits
        for i in range(3):
            t = fraction * lim[i]
            al, be = alpha[i], beta[i]
            if abs(al) < 1e-12:
                if abs(be) > t:
                    return math.inf, -math.inf, i, i
                continue
            u, w = (-t - be) / al, (t - be) / al
            if u > w:
                u, w = w, u
            if u > lo:
                lo, j_lo = u, i
            if w < hi:
                hi, j_hi = w, i
        return lo, hi, j_lo, j_hi

    def __post_init__(self) -> None:
        object.__setattr__(self, "_limits", [float(x) for x in self.effort_limit])
        rows = self._rows
        object.__setattr__(self, "_steps", [[q - p for p, q in zip(r0, r1, strict=True)]
                                            for r0, r1 in itertools.pairwise(rows)])

    def stop_caps(self, fraction: float, decel: np.ndarray | float
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(cap_up, cap_down) on the grid: the largest |v| moving +x (resp. -x) from which
        the pivot stops inside the window at deceleration ``decel`` (scalar or per grid
        point, m/s^2) without exceeding ``fraction * v_max`` (module doc)."""
        vm = fraction * self.v_max
        b = np.broadcast_to(np.asarray(decel, dtype=float), vm.shape)
        dx = np.diff(self.x)
        up = vm.copy()
        up[-1] = 0.0
        for k in range(len(vm) - 2, -1, -1):
            up[k] = min(vm[k], math.sqrt(up[k + 1] ** 2 + 2.0 * b[k] * dx[k]))
        down = vm.copy()
        down[0] = 0.0
        for k in range(1, len(vm)):
            down[k] = min(vm[k], math.sqrt(down[k - 1] ** 2 + 2.0 * b[k] * dx[k - 1]))
        return up, down

    def limiting_joint(self, x: float) -> int:
        """The joint whose speed limit sets v_max at x."""
        k = int(np.argmin(np.abs(self.x - x)))
        return int(self.limiting[k])


def _ik(arm: arm_model.ArmModel, x: float, z: float, psi: float) -> np.ndarray:
    return arm_model.inverse_kinematics(arm, (x, z), psi, -1.0)


def _arm_only(arm: arm_model.ArmModel) -> pin.Model:
    """The arm's model with the bar's body removed (its load is added at run time)."""
    model = pin.Model(arm.model)
    model.inertias[arm.bar_joint] = pin.Inertia.Zero()
    return model


def build_envelope(arm: arm_model.ArmModel, psi: float, z: float, margin: float = 0.02,
                   step: float = GRID_STEP, window: tuple[float, float] | None = None
                   ) -> Envelope:
    """Tabulate the envelope on ``window`` (x_min, x_max), by default the window of
    ``arm.travel_limits(z, psi, margin)`` (the margin must exceed the IK's finite step)."""
    geo = arm.geometry
    x_min, x_max = window if window is not None else arm_model.travel_limits(
        geo, z, psi, margin)
    n = max(8, math.ceil((x_max - x_min) / step) + 1)
    xs = np.linspace(x_min, x_max, n)
    model = _arm_only(arm)
    data = model.createData()
    nv = model.nv
    zero = np.zeros(nv)
    rows = np.zeros((n, _ROW))
    h = _FD_STEP
    for k, x in enumerate(xs):
        # Central differences of the closed-form IK (the window keeps ``margin`` > h).
        xl, xr = x - h, x + h
        q0, ql, qr = (_ik(arm, xv, z, psi) for xv in (x, xl, xr))
        d = _unwrap(qr - ql)
        s = d / (xr - xl)
        s2 = (_unwrap(qr - q0) / (xr - x) - _unwrap(q0 - ql) / (x - xl)) / (0.5 * (xr - xl))
        q = np.append(q0, 0.0)
        sv, s2v = np.append(s, 0.0), np.append(s2, 0.0)
        g = pin.rnea(model, data, q, zero, zero)[:3].copy()
        a_c = pin.rnea(model, data, q, zero, sv)[:3] - g
        b_c = pin.rnea(model, data, q, sv, s2v)[:3] - g
        jac = pin.computeFrameJacobian(model, data, q, arm.pivot_frame,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        rows[k, _S:_S + 3] = s
        with np.errstate(divide="ignore"):
            rows[k, _VMAX] = float(np.min(arm.velocity_limit / np.abs(s)))
        rows[k, _A:_A + 3] = a_c
        rows[k, _B:_B + 3] = b_c
        rows[k, _G:_G + 3] = g
        rows[k, _JX:_JX + 3] = jac[0, :3]
        rows[k, _JZ:_JZ + 3] = jac[2, :3]
    s_all = rows[:, _S:_S + 3]
    with np.errstate(divide="ignore"):
        limiting = np.argmin(arm.velocity_limit / np.abs(s_all), axis=1)
    return Envelope(
        psi=float(psi), z=float(z), x_min=float(x_min), x_max=float(x_max), x=xs,
        s=s_all.copy(), v_max=rows[:, _VMAX].copy(), limiting=limiting,
        a_coef=rows[:, _A:_A + 3].copy(), b_coef=rows[:, _B:_B + 3].copy(),
        gravity=rows[:, _G:_G + 3].copy(), jx=rows[:, _JX:_JX + 3].copy(),
        jz=rows[:, _JZ:_JZ + 3].copy(), velocity_limit=np.array(arm.velocity_limit),
        effort_limit=np.array(arm.effort_limit), joint_names=tuple(arm.joint_names[:3]),
        _rows=[list(map(float, r)) for r in rows],
    )


def _unwrap(d: np.ndarray) -> np.ndarray:
    return (d + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class LimitTracker:
    """Peak predicted joint speed and torque ratios along a trajectory (the planner's)."""

    envelope: Envelope
    speed: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    torque: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def add(self, x: float, v: float, torques: list[float] | None) -> None:
        env = self.envelope
        r = env.row(x)
        vl, el = env.velocity_limit, env.effort_limit
        sp = self.speed
        for i in range(3):
            ratio = abs(r[i] * v) / vl[i]
            if ratio > sp[i]:
                sp[i] = ratio
        if torques is not None:
            tq = self.torque
            for i in range(3):
                ratio = abs(torques[i]) / el[i]
                if ratio > tq[i]:
                    tq[i] = ratio

    @property
    def peak(self) -> tuple[float, int, str]:
        """(largest ratio, its joint, 'speed' or 'effort')."""
        i_s = max(range(3), key=lambda i: self.speed[i])
        i_t = max(range(3), key=lambda i: self.torque[i])
        if self.speed[i_s] >= self.torque[i_t]:
            return self.speed[i_s], i_s, "speed"
        return self.torque[i_t], i_t, "effort"


def describe(ratio: float, joint: int, kind: str) -> str:
    """'1.40x the elbow's speed limit'."""
    return f"{ratio:.2f}x the {joint_label(joint)}'s {kind} limit"


__all__ = ["GRID_STEP", "SHORT_NAMES", "Envelope", "LimitTracker", "Posture",
           "build_envelope", "describe", "joint_label"]
