"""The energy law of the swing (Section IV-A, Algorithm 1 line 8), bare or friction-aware.

The paper drops the friction power ``2 tau phi_dot`` of eq. (14) to get eq. (15), and from
it the law eq. (18), ``a = Gamma (E - E_d) phi_dot cos phi``, with dV/dt <= 0 (eq. 19).

Departure (the default ``law='compensated'``): friction is not negligible here. With
nu = 0.0015 m and the grip force of eq. (11) (which grows with the pivot acceleration), the
jaws remove energy at a rate of the same order as the swing needs, so the bare law settles
*below* E_d: its fixed point with friction is E - E_d = -2 nu f_N / (m l Gamma |phi_dot|
cos^2 phi) and the bar turns back short of the goal. The controller commands f_N itself, so
the kinetic friction (eq. 5, both jaws) ``2 tau = -2 nu f_N sgn(theta_dot)`` is known in
advance (theta_dot = phi_dot, the pitch is constant). The compensated law adds the pivot
acceleration whose power cancels it in eq. (14):

    -m a_c l phi_dot cos phi = +2 nu f_N |phi_dot|
    =>  a_c = -2 nu f_N sgn(phi_dot) / (m l cos phi)                      (eq. 14, solved)

Aim above E_d, bleed with the gripper: where the pivot cannot act (|cos phi| small, and
phi_dot -> 0 on the final approach, where eq. 18 vanishes with phi_dot^2) friction still
takes energy, and even a compensated law ends the approach a few 1e-4 J short of E_d,
i.e. the bar turns back some tenths of a degree before the goal (outside a tight eq. 22
ellipse). So the compensated law targets E_d + b (``energy_bias`` of the range 2 m g l)
and, once the bar is heading for the goal with an angle ``dist`` still to go within the
``bleed_window``, the target falls linearly to E_d at the goal, E* = E_d + b dist/window,
while the gripper dissipates the excess dead-beat over the remaining angle: the per-jaw
force whose kinetic friction (eq. 5) removes E - E_d over ``dist`` is

    f_bleed = (E - E_d) / (2 nu dist)          (friction work 2 nu f_N dist = E - E_d)

(the jaws can only take energy, eq. 8, hence the bias: the bar must arrive with a small
excess). The compensation then cancels only the part of the friction beyond f_bleed.

so that, with a perfect prediction, dE/dt is eq. (15) again. Near phi = +-pi/2 the pivot has
no authority on the energy (cos phi -> 0) and a_c would diverge: |cos phi| is floored at
``cos_min`` (sign kept), there the compensation is partial.

The compensation is one-sided: it is added only while E < E_d, where friction works against
the law. Above E_d friction helps, and it is left to act. Then eq. (19) still holds whatever
the true friction is, as long as it dissipates (eq. 8): with V = (E - E_d)^2 / 2,
  E < E_d:  dV/dt = (E - E_d)(dE_law + P_f + P_c) = (E - E_d) dE_law + (E - E_d)(P_f + P_c)
            where P_c = -P_pred >= 0; with P_f = P_pred the last term vanishes (where
            the compensation is not saturated: |cos phi| >= cos_min and |a| below the
            limit; elsewhere friction wins a little, made up by the bias below), with
            less friction than predicted (P_f > P_pred, e.g. friction off) it is < 0;
  E > E_d:  dV/dt = (E - E_d)(dE_law + P_f) <= (E - E_d) dE_law <= 0.
The arm's limits (``controller.arm_limits: urdf``, a second departure): the paper's
Section III-A lets the arm realise any pivot acceleration; a UR5 cannot (the paper's case 1
needs 3.11x the elbow's velocity limit). The law here is unchanged, but its output is
projected by ``swingup_controller.limits.ArmLimiter`` onto the accelerations that keep the
pivot speed within the joints' velocity limits at the posture, the pivot able to stop
inside its travel, and the torques within the effort limits. Whenever a = 0 is in that
interval the projection only scales eq. (18) down, so its sign, and dV/dt <= 0 (eq. 19),
are kept; where it is not (the pivot must brake for its speed cap or its stop room) the
energy may fall a little, and the law makes it up on the next half-swing: the energy is
pumped over several half-swings instead of one.

A two-sided compensation would push a frictionless plant to the fixed point
E - E_d = +2 nu f_N / (m l Gamma |phi_dot| cos^2 phi) above the goal. The acceleration
limit clips the sum; for the bare law clipping keeps the sign of eq. (18).
"""

from __future__ import annotations

import math

from swingup_core.bar import BarParams, energy
from swingup_core.friction import kinetic_torque


def clip(value: float, limit: float) -> float:
    """``value`` limited to [-limit, limit]."""
    return max(-limit, min(limit, value))


def paper_law(bar: BarParams, gain: float, phi: float, phi_dot: float, e_goal: float) -> float:
    """Eq. (18): a = Gamma (E - E_d) phi_dot cos phi, E from eq. (12)."""
    return gain * (energy(bar, phi, phi_dot) - e_goal) * phi_dot * math.cos(phi)


def friction_power(bar: BarParams, normal_force: float, phi_dot: float) -> float:
    """Predicted friction power 2 tau phi_dot of eq. (14) while slipping (eq. 5): <= 0, W."""
    return kinetic_torque(bar.nu, normal_force, phi_dot) * phi_dot


def friction_compensation(
    bar: BarParams, normal_force: float, phi: float, phi_dot: float, cos_min: float
) -> float:
    """Pivot acceleration whose power cancels the predicted friction power (eq. 14), m/s^2.

    |cos phi| is floored at ``cos_min`` (sign kept) so the term stays bounded where the pivot
    cannot act on the energy; there it compensates the fraction |cos phi| / cos_min.
    """
    c = math.cos(phi)
    c_sat = math.copysign(max(abs(c), cos_min), c)
    return kinetic_torque(bar.nu, normal_force, phi_dot) / (bar.mass * bar.com_offset * c_sat)


def target_energy(e_goal: float, bias: float, dist: float, window: float) -> float:
    """E* = E_d + b min(1, dist / window): the bias falls linearly to 0 at the goal, J."""
    return e_goal + bias * min(1.0, dist / window)


def bleed_force(excess: float, dist: float, nu: float) -> float:
    """Per-jaw force whose kinetic friction removes ``excess`` J over ``dist`` rad, N."""
    if excess <= 0.0:
        return 0.0
    return excess / (2.0 * nu * max(dist, 1e-9))


def swing_acceleration(
    bar: BarParams,
    gain: float,
    phi: float,
    phi_dot: float,
    e_goal: float,
    normal_force: float,
    compensate: bool,
    cos_min: float,
    limit: float,
) -> float:
    """The commanded pivot acceleration of the swing, limited to ``limit`` (m/s^2).

    ``e_goal`` is the law's target energy (E_d, or E* for the compensated law) and
    ``normal_force`` the per-jaw force whose friction is to be cancelled (only used when
    ``compensate``, and only while E < target: one-sided compensation, see the module doc).
    """
    e = energy(bar, phi, phi_dot)  # once: the law and the one-sided test both need it
    a = gain * (e - e_goal) * phi_dot * math.cos(phi)  # paper_law, eq. (18)
    if compensate and e < e_goal:
        a += friction_compensation(bar, normal_force, phi, phi_dot, cos_min)
    return clip(a, limit)
