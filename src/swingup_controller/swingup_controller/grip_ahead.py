"""The grip planned ahead of a gripper that is late and slow (beyond the paper).

Pure library (no rclpy). The paper's gripper changes its force at once (Section III-A), so
Algorithm 1 line 9 commands this step's eq. (11) force, f_N = ||F|| / mu for this step's
pivot acceleration, and line 11 clamps when the state is in the goal ellipse. A real
gripper (``swingup_sim.gripper``) answers after a transport delay d and through a
first-order lag tau: a force sized for this step arrives d + ~tau later, short of the bound
whenever the demand rises (the impact's end, the law's jumps), and a clamp commanded at the
goal lands after the bar has turned back. Here the controller plans the grip with its own
model of the gripper (``controller.gripper_tau_s``, ``controller.gripper_delay_s``):

- :class:`ForceModel`: the commands sent, delayed by d (whole control periods, rounded
  up), through the exact lag (:class:`~swingup_sim.imperfections.FirstOrderLag`): the
  actual force now and at t + d, when the command sent now starts to act.
- :func:`look_ahead`: the bar of eq. (3) rolled forward from the present state over the
  window under the controller's *own* coming accelerations (the caller's ``accel``: the
  impact, its end, the energy law of eq. 18, each through the arm's limits), with the
  eq. (11) bound of ``grip.swing_force`` at every sample.
- :func:`required_command`: the least command that, held, keeps the modelled actual force
  above every bound of the window [t + d, t + d + 3 tau]: the lag inverted at each sample,
  ``u = y_d + (B_j - y_d) / (1 - exp(-s_j / tau))`` (y_d the model's force at t + d, s_j
  the sample's time after it), the largest over the window. It rises ahead of a coming
  peak (the impact's end, the law's jumps) and lets the force fall only as fast as the
  lag keeps it above a falling bound.

Departures from the paper, and why: line 9's force is commanded early for the window's
coming bounds (often more force than eq. 11 needs now, so more friction, which the compensated
law of ``energy_law`` cancels with the *modelled actual* force rather than the command);
line 11's clamp is commanded when the rolled-forward state enters the goal ellipse within
d + tau, not when the present state does (:mod:`~swingup_controller.algorithm`), so the
actual clamp force arrives as the bar reaches the goal. With tau = d = 0 none of this
acts and the controller is the paper's (and today's) exactly. The gripper's force-rate
limit and force range are not modelled here (the controller knows only tau and d).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

from swingup_controller import grip
from swingup_core.bar import BarParams, angular_acceleration
from swingup_core.friction import kinetic_torque
from swingup_sim.imperfections import FirstOrderLag

#: The look-ahead window after the delay, in time constants (95 % of a step's response).
WINDOW_TAUS = 3.0
#: Samples of the look-ahead rollout at most (its step is a whole number of periods).
MAX_SAMPLES = 16


def delay_periods(delay: float, period: float) -> int:
    """The transport delay ``delay`` (s) in whole control periods, rounded up."""
    return max(0, math.ceil(delay / period - 1e-9))


class ForceModel:
    """The controller's copy of its gripper: actual force from the commands sent, N."""

    def __init__(self, tau: float, delay: float, period: float, initial: float = 0.0) -> None:
        self.period = period
        self.delay_steps = delay_periods(delay, period)
        self._lag = FirstOrderLag(tau, period)
        self.alpha = math.exp(-period / tau) if tau > 0.0 else 0.0
        # Mean over a period of the deviation from the input, per unit of the starting one.
        self._mean = tau / period * (1.0 - self.alpha) if tau > 0.0 else 0.0
        self._window: tuple[int, int, int] | None = None  # window(self), once
        self._gains: dict[tuple[int, float, float], list[tuple[int, float]]] = {}
        self.reset(initial)

    @property
    def tau(self) -> float:
        return self._lag.tau

    @property
    def active(self) -> bool:
        """The gripper is not the paper's (a lag or a delay to plan for)."""
        return self._lag.tau > 0.0 or self.delay_steps > 0

    @property
    def delay(self) -> float:
        """The modelled delay, s (whole periods)."""
        return self.delay_steps * self.period

    def reset(self, force: float) -> None:
        """At rest at ``force`` (what the plant's gripper does at its reset)."""
        self._pending: deque[float] = deque([float(force)] * self.delay_steps)
        self._lag.reset(force)

    @property
    def now(self) -> float:
        """The modelled actual force at the start of the coming period, N."""
        return self._lag.value

    def during(self) -> float:
        """The modelled mean actual force over the coming period, N (with no delay the
        coming command is not chosen yet: the force now)."""
        if not self._pending:
            return self._lag.value
        u, y = self._pending[0], self._lag.value
        return u + (y - u) * self._mean

    def at_effect(self) -> float:
        """The modelled actual force at t + d, when a command sent now starts to act, N."""
        y, alpha = self._lag.value, self.alpha
        for u in self._pending:
            y = u + (y - u) * alpha
        return y

    @property
    def applied(self) -> float:
        """The modelled mean actual force over the period last committed, N (the command
        itself with the paper's gripper): what the jaws press while it runs."""
        return self._lag.mean

    def lag_gains(self, n: int, step: float, lead: float) -> list[tuple[int, float]]:
        """(j, 1 / (1 - exp(-s_j / tau))) for the samples j = 1 .. n - 1 at
        s_j = j step - lead > 0 s after t + d (1 with no lag): :func:`required_command`'s
        inverse of the lag, the same few (n, step, lead) every period, so kept."""
        key = (n, step, lead)
        gains = self._gains.get(key)
        if gains is None:
            tau = self.tau
            gains = []
            for j in range(1, n):
                s_j = j * step - lead
                if s_j > 1e-12:
                    gains.append((j, 1.0 / (1.0 - math.exp(-s_j / tau)) if tau > 0.0 else 1.0))
            if len(self._gains) >= 256:  # bounded (the leads are few: one per age)
                self._gains.clear()
            self._gains[key] = gains
        return gains

    def commit(self, command: float) -> None:
        """The command sent for the coming period (one call per control period)."""
        if self._pending:
            self._pending.append(float(command))
            self._lag.step(self._pending.popleft())
        else:
            self._lag.step(float(command))


def required_command(model: ForceModel, bounds: list[float], step: float,
                     lead: float = 0.0) -> float:
    """The least constant command whose modelled actual force stays above ``bounds``, N.

    ``bounds[j]`` is the bound at ``j * step - lead`` s after t + d (``lead`` >= 0: a
    rollout made earlier, or sampled from before t + d); those at or before t + d are
    beyond this command's reach and skipped. Held from t + d, a command u gives
    y(s) = u + (y_d - u) exp(-s / tau), so y(s_j) >= B_j needs
    ``u >= y_d + (B_j - y_d) / (1 - exp(-s_j / tau))``: the lag's inverse, for a bound
    above y_d (a rising demand: more than the bound, early) and below it (a falling one:
    the force may drop as fast as the lag lets it stay above). The largest over the
    window; not clipped to the gripper's range. Planned again every period (a receding
    horizon), so only its first period is ever sent.
    """
    y_d = model.at_effect()
    need = 0.0
    for j, gain in model.lag_gains(len(bounds), step, lead):
        u = y_d + (bounds[j] - y_d) * gain
        if u > need:  # max(need, u), without the call
            need = u
    return need


def bleed_command(model: ForceModel, excess: float, dist: float, speed: float, nu: float,
                  limit: float) -> float:
    """The terminal bleed (``energy_law.bleed_force``) through the gripper's lag, N.

    The paper's gripper bleeds ``excess`` (J) over the ``dist`` (rad) left to the goal with
    f = excess / (2 nu dist). Through a lag and a delay the force the jaws press over that
    distance is the pending commands' (already sent) plus the lagged response to the one
    sent now, so the command is chosen for the *dissipation* to come,
    ``2 nu int y |phi_dot| dt = excess``, with the bar slowing uniformly to rest at the
    goal (|phi_dot| from ``speed`` to 0 in T = 2 dist / speed; the dissipation is linear in
    the command). 0 when the pending force already dissipates the excess or the goal comes
    before the delay; at most ``limit``.
    """
    if excess <= 0.0 or speed <= 0.0 or dist <= 0.0:
        return 0.0
    period, alpha = model.period, model.alpha
    t_goal = 2.0 * dist / speed
    pending = list(model._pending)
    y = model.now  # the force with a zero command from now on
    response = 0.0  # the lagged response to a unit command sent now
    base = gain = covered = 0.0
    # Period by period while the lag still matters (d + 5 tau), then at its end value.
    horizon = len(pending) + math.ceil(5.0 * model.tau / period) + 1
    for i in range(min(horizon, max(1, math.ceil(t_goal / period)))):
        step = speed * max(0.0, 1.0 - (i + 0.5) * period / t_goal) * period  # rad
        u = pending[i] if i < len(pending) else 0.0
        y = u + (y - u) * alpha
        if i >= len(pending):
            response = 1.0 + (response - 1.0) * alpha
        base += 2.0 * nu * y * step
        gain += 2.0 * nu * response * step
        covered += step
    gain += 2.0 * nu * response * max(0.0, dist - covered)
    if gain <= 0.0:
        return 0.0
    return min(max(0.0, (excess - base) / gain), limit)


Accel = Callable[[float, float, float, float, float], float]


def look_ahead(bar: BarParams, phi: float, phi_dot: float, x: float, v: float,
               accel: Accel, force: float, step: float, samples: int, physical: bool,
               margin: float, limit: float,
               reach: float = math.inf) -> list[tuple[float, float, float, float]]:
    """The bar rolled forward under the controller's coming accelerations.

    ``accel(t, phi, phi_dot, x, v)`` is the pivot acceleration the controller would command
    at ``t`` s from now in that state (m/s^2); the bar slips under the kinetic friction of
    ``force`` (the modelled actual force, N per jaw), eq. (5), and follows eq. (3)
    (semi-implicit Euler, ``step`` s). Returns ``samples + 1`` tuples ``(phi, phi_dot, a,
    bound)`` from now, ``bound`` the eq. (11) force of ``grip.swing_force`` for that state
    and acceleration (N per jaw, at most ``limit``). ``reach`` (m/s^2): the |a| the arm
    realised when it last fell short of a command (``RegraspController._arm_reach``);
    where ``|a|`` exceeds it the bound covers both ends of [reach, |a|] (eq. 11's norm is
    of an affine function of a, so convex in a: the ends bound the interval).
    """
    out = []
    t = 0.0
    for _ in range(samples + 1):
        a = accel(t, phi, phi_dot, x, v)
        # eq. (3) once for the bound and the step: what grip.swing_force(..., force,
        # iterations=1) computes (its friction is that of max(force, 0), i.e. force's).
        phi_ddot = angular_acceleration(bar, phi, a, kinetic_torque(bar.nu, force, phi_dot))
        if force >= 0.0:
            bound = grip.slip_force(bar, phi, phi_dot, phi_ddot, a, physical, margin, limit)
        else:
            bound = grip.swing_force(bar, phi, phi_dot, a, physical, margin, force, limit,
                                     iterations=1)
        if abs(a) > reach:
            bound = max(bound, grip.swing_force(bar, phi, phi_dot, math.copysign(reach, a),
                                                physical, margin, force, limit, iterations=1))
        out.append((phi, phi_dot, a, bound))
        phi_dot += phi_ddot * step
        phi += phi_dot * step
        v += a * step
        x += v * step
        t += step
    return out


def window(model: ForceModel) -> tuple[int, int, int]:
    """The rollout for ``model``: (periods per sample, samples, sample index of t + d).

    The rollout reaches t + d + 3 tau + one period in at most :data:`MAX_SAMPLES` samples,
    plus one stride: it is read until a stride old (``RegraspController._planned_force``).
    Computed once per model (it is read every period).
    """
    if model._window is not None:
        return model._window
    span = model.delay_steps + math.ceil(WINDOW_TAUS * model.tau / model.period - 1e-9) + 1
    stride = max(1, math.ceil(span / MAX_SAMPLES))
    samples = math.ceil((span + stride - 1) / stride)
    model._window = (stride, samples, model.delay_steps // stride)
    return model._window
