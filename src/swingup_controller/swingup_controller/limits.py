"""The arm's limits in Algorithm 1: every commanded pivot acceleration made feasible.

Beyond the paper (Section III-A assumes an arm that realises any pivot acceleration). With
``controller.arm_limits: urdf`` every phase's command (impact, swing, catch, brake, hold) goes
through :meth:`ArmLimiter.limit`, which projects it onto the accelerations that keep

1. the pivot speed within ``speed_margin`` x v_max(x), the largest pivot speed the joints'
   velocity limits allow at the posture (``swingup_core.arm_limits``), *and* slow enough to
   stop inside the travel window with the deceleration the brake actually has (the clamp
   limit of ``grip.brake_limit`` at the goal and the torque the arm has there), coasting
   ``coast_s`` first (the catch holds the velocity until the bar sticks): the stop curves
   of :meth:`~swingup_core.arm_limits.Envelope.stop_caps`, tracked dead-beat one period
   ahead;
2. every joint torque within ``effort_margin`` x effortLimit, the torques being affine in a
   (mass matrix, Coriolis, gravity and the bar's load at its present state, eqs. 3, 9-10).

When both cannot hold (rare: a cap reached faster than the torque allows), the speed wins:
the real arm stops on a velocity excess, while the torque keeps 1 - effort_margin in hand.
The projection keeps eq. (18)'s sign whenever a = 0 is feasible (the law is only scaled
down); the energy then comes over several half-swings instead of one (the timeout of 3 s
leaves room for that, see the README's figures).

The controller does not read the pivot position (PlantState has none): it integrates the
measured pivot velocity from the start ``pivot_x`` the goal carries (trapezoidal rule; the
simulator realises the commanded horizontal motion to ~1e-6 m).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from swingup_controller import grip
from swingup_core import arm as arm_model
from swingup_core.arm_limits import Envelope, build_envelope
from swingup_core.bar import BarParams

#: Time the catch coasts at constant pivot velocity before the brake, budgeted in the stop
#: room, s (the bar sticks within a few ms of the clamp).
COAST_S = 0.02
#: Fraction of the available deceleration the stop curves plan with (the rest absorbs the
#: v^2 terms and the bar's swing while the curve is followed).
STOP_FRACTION = 0.7
#: Distance kept free at each end of the window (m), beyond the singularity margin.
END_MARGIN = 0.005


@dataclass(frozen=True)
class ArmSpec:
    """What the controller knows of the arm: the gripper and the window's margin."""

    gripper_length: float  # m, tool0 to the pivot
    singularity_margin: float  # m, the simulator's
    gravity: float = 9.81  # m/s^2

    def geometry(self) -> arm_model.PlanarGeometry:
        return _arm(self.gripper_length, self.gravity).geometry

    def default_height(self, psi: float) -> float:
        return arm_model.default_pivot(self.geometry(), psi)[1]

    def window(self, psi: float, z: float) -> tuple[float, float]:
        return arm_model.travel_limits(self.geometry(), z, psi, self.singularity_margin)


@functools.lru_cache(maxsize=8)
def _arm(gripper_length: float, gravity: float) -> arm_model.ArmModel:
    return arm_model.build_arm(BarParams(gravity=gravity), gripper_length)


@functools.lru_cache(maxsize=256)
def envelope(gripper_length: float, gravity: float, psi: float, z: float, x_min: float,
             x_max: float) -> Envelope:
    """The envelope on the window (x_min, x_max) at (psi, z), cached per process."""
    return build_envelope(_arm(gripper_length, gravity), psi, z, window=(x_min, x_max))


@functools.lru_cache(maxsize=256)
def _stop_curves(env: Envelope, bar: BarParams, phi_goal: float, speed_margin: float,
                 effort_margin: float, brake_decel: float, clamp_margin: float,
                 max_force: float) -> tuple[list[float], list[float], float]:
    """(cap_up, cap_down, decel): the stop curves on env's grid, lists of floats."""
    # The brake after the catch: the clamp holds the bar at the goal (grip.brake_limit).
    clamp = min(grip.brake_limit(bar, phi_goal, v, brake_decel, clamp_margin, max_force)
                for v in (1.0, -1.0))
    b = np.full(len(env.x), max(clamp, 0.5))
    for k, x in enumerate(env.x):
        row = env.row(float(x))
        for v in (0.0, speed_margin * float(env.v_max[k])):
            alpha, beta = env.torque_affine(row, v, bar, phi_goal, 0.0, None)
            lo, hi, _, _ = env.accel_interval(alpha, beta, effort_margin)
            b[k] = min(b[k], max(hi, 0.0), max(-lo, 0.0))  # both directions
    b = np.maximum(STOP_FRACTION * b, 0.2)
    vmax = max(float(np.max(env.v_max)) * speed_margin, 1e-3)
    shrink = END_MARGIN + vmax * COAST_S
    up, down = env.stop_caps(speed_margin, b)
    # Shift each curve by the coast distance: it reaches 0 that far before the end.
    n = len(env.x)
    dx = (env.x_max - env.x_min) / (n - 1)
    k = math.ceil(shrink / dx)
    up_s = np.concatenate([up[k:], np.zeros(k)])
    down_s = np.concatenate([np.zeros(k), down[:n - k]])
    up_s = np.minimum(up_s, speed_margin * env.v_max)
    down_s = np.minimum(down_s, speed_margin * env.v_max)
    return [float(u) for u in up_s], [float(d) for d in down_s], float(np.min(b))


class ArmLimiter:
    """Projects pivot accelerations onto what the arm can do (module doc)."""

    def __init__(self, bar: BarParams, env: Envelope, phi_goal: float, speed_margin: float,
                 effort_margin: float, brake_decel: float, clamp_margin: float,
                 max_force: float, period: float, x0: float) -> None:
        self.bar, self.env, self.period = bar, env, period
        #: How long a command may act before the next one does, s: one period in lockstep;
        #: free-running (a late answer), more (RegraspController.lead_steps). The speed caps
        #: are met at its end, so a command held longer does not overshoot them.
        self.horizon = period
        self.effort_margin, self.speed_margin = effort_margin, speed_margin
        self._up, self._down, self.stop_decel = _stop_curves(
            env, bar, phi_goal, speed_margin, effort_margin, brake_decel, clamp_margin,
            max_force)
        self._scale = (len(self._up) - 1) / (env.x_max - env.x_min)
        self.x = float(x0)
        self._v = 0.0
        self.peak_speed = [0.0, 0.0, 0.0]  # predicted |qdot| / limit
        self.peak_effort = [0.0, 0.0, 0.0]  # predicted |tau| / limit
        self.binding = [0, 0, 0]  # steps a joint's torque bound cut the command
        self.speed_bound_steps = 0  # steps the speed / stop curve cut the command
        self._vl = [float(v) for v in env.velocity_limit]
        self._el = [float(v) for v in env.effort_limit]

    def observe(self, v: float, periods: int = 1) -> None:
        """Advance the pivot position with the measured velocity (trapezoidal) over the
        ``periods`` since the last observed state (more than one free-running, after a gap)."""
        self.x += 0.5 * (self._v + v) * self.period * periods
        self._v = v

    def _caps(self, x: float) -> tuple[float, float]:
        """Both stop curves at ``x`` (linear between grid points, clamped at the ends): one
        grid lookup for the two, as the projection always needs both."""
        up, down = self._up, self._down
        u = (x - self.env.x_min) * self._scale
        n = len(up) - 1
        if u <= 0.0:
            return up[0], down[0]
        if u >= n:
            return up[n], down[n]
        i = int(u)
        f = u - i
        return up[i] + f * (up[i + 1] - up[i]), down[i] + f * (down[i + 1] - down[i])

    def limit(self, a: float, v: float, phi: float, phi_dot: float,
              friction: float | None) -> float:
        """``a`` projected onto the feasible interval at the present state (module doc).

        ``friction``: the jaws' torque on the slipping bar (N m, both jaws), None if held.
        Records the predicted joint peaks and what bound the command (:meth:`project` does
        not).
        """
        out, row, alpha, beta, bound = self._project(a, self.x, v, phi, phi_dot, friction)
        if bound is not None:
            if bound >= 0:
                self.binding[bound] += 1
            else:
                self.speed_bound_steps += 1
        # Predicted joint speeds (at the next step's velocity) and torques of the command.
        dt = self.period
        vn = v + out * dt
        ps, pe, vl, el = self.peak_speed, self.peak_effort, self._vl, self._el
        for i in range(3):
            r = abs(row[i] * vn) / vl[i]
            if r > ps[i]:
                ps[i] = r
            r = abs(alpha[i] * out + beta[i]) / el[i]
            if r > pe[i]:
                pe[i] = r
        return out

    def project(self, a: float, x: float, v: float, phi: float, phi_dot: float,
                friction: float | None) -> float:
        """:meth:`limit` at a pivot position ``x`` (m) of one's own, recording nothing: for
        a look-ahead of the commands to come (``swingup_controller.grip_ahead``)."""
        return self._project(a, x, v, phi, phi_dot, friction)[0]

    def _project(self, a: float, x: float, v: float, phi: float, phi_dot: float,
                 friction: float | None) -> tuple[float, Any, Any, Any, int | None]:
        """The projected command, the Jacobian row and torque map used, and what bound it
        (a joint's torque: its index; the speed or stop curve: -1; nothing: None)."""
        dt = self.horizon
        xn = x + v * dt
        env = self.env
        row = env.row(x)
        vl = self._vl
        # v_max from the interpolated s itself: the interpolated v_max overestimates it
        # between grid points where s changes fast (1/|s| is convex).
        here = self.speed_margin * min(vl[0] / max(abs(row[0]), 1e-9),
                                       vl[1] / max(abs(row[1]), 1e-9),
                                       vl[2] / max(abs(row[2]), 1e-9))
        cap_up, cap_down = self._caps(xn)
        hi_v = (min(cap_up, here) - v) / dt
        lo_v = (-min(cap_down, here) - v) / dt
        alpha, beta = env.torque_affine(row, v, self.bar, phi, phi_dot, friction)
        lo_t, hi_t, j_lo, j_hi = env.accel_interval(alpha, beta, self.effort_margin)
        lo, hi = max(lo_v, lo_t), min(hi_v, hi_t)
        # Both bounds if they meet; else the speed first (module doc).
        out = (min(max(a, lo), hi) if lo <= hi
               else min(max(min(max(a, lo_t), hi_t), lo_v), hi_v))
        bound = None
        if out != a:
            if out == hi_t and a > hi_t and j_hi >= 0:
                bound = j_hi
            elif out == lo_t and a < lo_t and j_lo >= 0:
                bound = j_lo
            else:
                bound = -1
        return out, row, alpha, beta, bound


__all__ = ["COAST_S", "ArmLimiter", "ArmSpec", "envelope"]
