"""The gripper's normal force and the arm brake (eq. 11, Algorithm 1 lines 9, 11, 12).

Jaw convention (``swingup_core.bar``): f_N is the force of *each* jaw; the pair's torsional
capacity is 2 gamma f_N (static) and 2 nu f_N (kinetic).

- Swing (line 9): the least force against linear slip, eq. (11) f_N = ||F|| / mu, through
  ``bar.grip_force`` with the simulator's slip model (``physical``: the pivot also carries
  the weight; ``paper``: eq. (10) as printed). ||F|| depends on phi_ddot, which depends on
  the friction torque, which depends on f_N: the fixed point is found by two substitutions
  from the previous step's force (the friction term moves phi_ddot by a few per cent).
- Clamp (line 11): f_N > |tau_t| / gamma, tau_t the holding torque of eq. (6) (sign of
  gravity as in ``bar.drive_torque``), times a margin, evaluated for the pivot
  accelerations the clamped bar will see (coasting and braking) so it does not slip while
  the arm stops, and never below the linear-slip force at rest. Note that line 11's
  |tau_t| / gamma is already twice the least holding force |tau_t| / (2 gamma) of
  Section III-B (two jaws), so the bar is held with a factor 2 x margin.
- Brake (line 12): the pivot acceleration that stops the pivot in the least time within a
  deceleration limit, reduced if needed so that the clamp force stays within the gripper's
  force limit (a brake harder than the grip can hold would spin the bar off the goal).
"""

from __future__ import annotations

import math

from swingup_controller.energy_law import clip
from swingup_core.bar import BarParams, angular_acceleration, drive_torque, grip_force, sign
from swingup_core.friction import kinetic_torque


def swing_force(
    bar: BarParams,
    phi: float,
    phi_dot: float,
    a: float,
    physical: bool,
    margin: float,
    previous: float,
    limit: float,
    floor: float = 0.0,
    iterations: int = 2,
) -> float:
    """Eq. (11) grip force for pivot acceleration ``a`` while the bar slips, per jaw, N.

    ``floor`` is a force commanded anyway (the terminal bleed): the friction predicted in
    phi_ddot is that of max(force, floor), which is what the jaws will press.
    ``iterations`` substitutions start from ``previous`` (one is enough from a warm start).
    """
    force = previous
    for _ in range(iterations):
        tau = kinetic_torque(bar.nu, max(force, floor), phi_dot)  # eq. (5), both jaws
        phi_ddot = angular_acceleration(bar, phi, a, tau)
        force = margin * grip_force(bar, phi, phi_dot, phi_ddot, a, physical)
    return min(force, limit)


def slip_force(bar: BarParams, phi: float, phi_dot: float, phi_ddot: float, a: float,
               physical: bool, margin: float, limit: float) -> float:
    """Eq. (11) at a known phi_ddot: margin ||F|| / mu, at most ``limit``, per jaw, N (one
    substitution of :func:`swing_force`, for a caller that has eq. 3's phi_ddot already)."""
    return min(margin * grip_force(bar, phi, phi_dot, phi_ddot, a, physical), limit)


def clamp_force(
    bar: BarParams, phi: float, accels: tuple[float, ...], margin: float, physical: bool,
    limit: float,
) -> float:
    """Line 11: f_N = margin max |tau_t(a)| / gamma over the pivot accelerations ``accels``.

    ``accels`` are those the clamped bar will see (0 while the pivot coasts, the brake's),
    tau_t of eq. (6) for the bar at rest. Also at least the linear-slip force of eq. (11)
    for the bar at rest under the largest of them (phi_dot = phi_ddot = 0). Per jaw, N.
    """
    torque = max(abs(drive_torque(bar, phi, a)) for a in accels)
    a_max = max(accels, key=abs)
    linear = grip_force(bar, phi, 0.0, 0.0, a_max, physical)
    return min(margin * max(torque / bar.gamma, linear), limit)


def brake_limit(
    bar: BarParams, phi: float, velocity: float, decel: float, margin: float, limit: float
) -> float:
    """The brake deceleration: ``decel``, reduced so the clamp force fits ``limit``, m/s^2.

    The brake accelerates by a_b = -sgn(v) d, giving tau_t = m g l sin phi + k d with
    k = m l cos phi sgn(v) (eq. 6). The clamp needs margin |tau_t| / gamma <= limit, i.e.
    |tau_t| <= C = limit gamma / margin, for the coasting (d = 0) and the braking pivot.
    The sign matters: braking often *unloads* the grip (k < 0 against gravity), which
    allows close to twice the deceleration of a symmetric bound. Returns 0 when gravity
    alone needs more than ``limit`` (the arm is then not moved).
    """
    capacity = limit * bar.gamma / margin
    g0 = bar.mgl * math.sin(phi)
    if abs(g0) > capacity:
        return 0.0
    k = bar.mass * bar.com_offset * math.cos(phi) * sign(velocity)
    if abs(k) < 1e-12:
        return decel
    room = capacity - g0 if k > 0.0 else capacity + g0
    return min(decel, room / abs(k))


def brake_acceleration(velocity: float, decel: float, period: float) -> float:
    """Line 12: -v / period (rest at the end of the step) limited to ``decel``, m/s^2."""
    return clip(-velocity / period, decel)
