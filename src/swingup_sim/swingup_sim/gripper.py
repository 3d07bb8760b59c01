"""The gripper as an actuator: commanded per-jaw normal force -> the force the jaws press.

Pure library (no rclpy). The paper (Section III-A, and Algorithm 1 lines 9 and 11) assumes
the normal force f_N changes at once when commanded; its conclusion names a fast gripper
as what a real regrasp needs. A real parallel gripper answers a force command through its
bus (a transport delay), its force loop and mechanics (a lag) and its motor (a rate limit),
within a force range. :class:`Gripper` models exactly that, in this order:

1. the command is clipped to [``min_force``, ``max_force``] (the gripper's setpoint range);
2. a transport delay of ``delay`` substeps (:class:`~swingup_sim.imperfections.Delay`);
3. a first-order lag ``tau y' + y = u`` (:class:`~swingup_sim.imperfections.FirstOrderLag`),
   exact for the input held over a substep: ``y+ = u + (y - u) alpha``,
   ``alpha = exp(-dt / tau)``, so the step response is ``1 - exp(-t / tau)`` at every
   sample;
4. the force rate limited to ``rate_limit`` (N/s): the change per substep is clipped to
   ``rate_limit dt``. In the saturated regime this is the exact ramp of slope
   ``rate_limit``; in the linear regime the exact lag; only the substep that crosses from
   one to the other is approximate (by at most one substep's change).

``mode = "ideal"`` is the paper's gripper: the actual force is the clipped command, at once.

Stepped per *physics substep* (the simulator calls :meth:`Gripper.step` once per substep
with the command of the control period held): the friction model (eqs. 4-8) and the
linear-slip check (eqs. 9-11) are evaluated per substep, and with tau = 10 ms a force moves
by up to 10 % within one 1 ms control period, which a per-period step would hide from both.
The delay is therefore a whole number of physics substeps (0.1 ms by default).
"""

from __future__ import annotations

import math

from swingup_sim.imperfections import Delay, FirstOrderLag

#: ``mode`` values: the actuator model, or the paper's instant force.
MODES = ("lag", "ideal")


class Gripper:
    """Commanded and actual per-jaw normal force, N; :meth:`step` once per substep ``dt``."""

    def __init__(self, mode: str, tau: float, delay_steps: int, rate_limit: float,
                 min_force: float, max_force: float, dt: float) -> None:
        if mode not in MODES:
            raise ValueError(f"gripper mode must be one of {', '.join(MODES)}, got {mode!r}")
        if not (math.isfinite(rate_limit) and rate_limit >= 0.0):
            raise ValueError(f"the force-rate limit must be finite and >= 0 (0 = none), "
                             f"got {rate_limit!r}")
        if not (math.isfinite(min_force) and math.isfinite(max_force)
                and 0.0 <= min_force <= max_force):
            raise ValueError(f"the force range needs 0 <= min_force <= max_force, got "
                             f"{min_force!r}..{max_force!r}")
        self.mode = mode
        self.ideal = mode == "ideal"
        self.min_force, self.max_force = float(min_force), float(max_force)
        self._lag = FirstOrderLag(tau, dt)
        self._delay = Delay(delay_steps)
        self._step_max = rate_limit * dt if rate_limit > 0.0 else math.inf
        self.reset(max_force)

    @property
    def tau(self) -> float:
        """The lag's time constant, s."""
        return self._lag.tau

    @property
    def delay_steps(self) -> int:
        """The transport delay, substeps."""
        return self._delay.steps

    def clip(self, force: float) -> float:
        """``force`` within the gripper's range, N."""
        return min(max(force, self.min_force), self.max_force)

    def reset(self, force: float) -> None:
        """At rest at ``force`` (clipped): commanded, delayed and actual are all it."""
        f = self.clip(force)
        self.command = self.actual = f
        self._delay.reset(f)
        self._lag.reset(f)

    def step(self, command: float) -> float:
        """One substep with ``command`` held; returns the actual force at its end, N."""
        u = self.command = self.clip(command)
        if self.ideal:
            self.actual = u
            return u
        target = self._lag.step(self._delay.push(u))
        y = self.actual
        change = target - y
        limit = self._step_max
        if change > limit or change < -limit:
            y += limit if change > 0.0 else -limit
            self._lag.reset(y)  # the lag goes on from where the motor got to
        else:
            y = target
        self.actual = y
        return y
