"""A fast model of the plant for look-ahead: the bar of eq. (3) on an ideal pivot.

The controller's own prediction model, used by the pitch selection to estimate, before a
regrasp, whether Algorithm 1 reaches the goal and how far the pivot travels (the arm's
reach). It is *not* the simulator (``swingup_sim.simulator`` integrates the full arm): the
pivot realises the commanded acceleration exactly and the bar follows eq. (3) (net torque
``bar.drive_torque``) with the simulator's friction model ``swingup_core.friction`` (eqs.
4-8, Karnopp's band; both jaws), integrated with semi-implicit Euler substeps. With
``friction=False`` the swing is frictionless (the paper's eq. 15 assumption), but a clamp
still works: kinetic friction acts only under a clamp-level force, at least m g l / gamma
(what holds the bar against gravity in any pose; swing forces stay well below it). The
jaws press the commanded force through the controller's own model of its gripper (the
transport delay and the first-order lag of ``controller.gripper_*``, ``grip_ahead``; the
period's mean force is applied), so a plan is made for the gripper the controller
commands. Its
``state`` has the fields of ObjectState that the controller reads, so the same
:class:`~swingup_controller.algorithm.RegraspController` drives it and the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from swingup_controller.algorithm import Command, Phase, RegraspController, RegraspGoal
from swingup_controller.grip_ahead import delay_periods
from swingup_controller.identification import ArmSample
from swingup_controller.outcome import Reason
from swingup_core.bar import BarParams, drive_torque, energy, wrap
from swingup_core.friction import Contact, joint_friction, stop_reversal
from swingup_core.plant import PlantState
from swingup_sim.imperfections import Delay, FirstOrderLag


@dataclass
class ModelState:
    """The ObjectState fields the controller reads, plus ``t`` (s)."""

    t: float = 0.0
    step: int = 0
    episode: int = 0
    theta: float = 0.0
    theta_dot: float = 0.0
    phi: float = 0.0
    phi_dot: float = 0.0
    psi: float = 0.0
    energy: float = 0.0
    contact: Contact = Contact.STICK
    normal_force: float = 0.0
    pivot_position: float = 0.0
    pivot_velocity: float = 0.0
    pivot_acceleration: float = 0.0
    linear_slip: bool = False
    linear_slip_count: int = 0

    def plant_state(self) -> PlantState:
        """What Algorithm 1 reads of this state (the adapter to the controller's type)."""
        return PlantState(self.episode, self.step, self.t, self.theta, self.theta_dot,
                          self.phi, self.phi_dot, self.psi, self.pivot_velocity,
                          self.contact, self.linear_slip)


class Plant(Protocol):
    """What :func:`run` steps: this model, the simulator or the imperfect plant."""

    @property
    def state(self) -> Any: ...  # with plant_state() -> PlantState and pivot_position

    def step(self, pivot_acceleration: float, normal_force: float) -> Any: ...


class ModelPlant:
    """Eq. (3) with eq. (7) friction on an ideal pivot; one :meth:`step` per control period."""

    def __init__(self, bar: BarParams, friction: bool = True, period: float = 0.001,
                 substeps: int = 4, gripper_tau: float = 0.0, gripper_delay: float = 0.0,
                 reset_force: float = 0.0) -> None:
        """``gripper_tau``, ``gripper_delay`` (s): the gripper's lag and delay (0: the
        paper's instant force); ``reset_force`` (N): its force at rest after a reset."""
        self.bar = bar
        self.friction = friction
        self.period = period
        self.substeps = substeps
        self.state = ModelState()
        self._contact = Contact.STICK
        #: half-width of Karnopp's stick band, rad/s
        self.stick_band = 1e-3
        #: per-jaw force from which friction acts even with ``friction=False``, N
        self.clamp_force = bar.mgl / bar.gamma
        self._delay = Delay(delay_periods(gripper_delay, period))
        self._lag = FirstOrderLag(gripper_tau, period)
        self.reset_force = reset_force

    def reset(self, theta_initial: float, pitch: float, theta_goal: float = math.nan,
              pivot_x: float = 0.0) -> None:
        """Bar at rest at ``theta_initial``, pivot at rest at ``pivot_x`` (m, absolute when the
        controller respects the arm's limits); a new episode."""
        phi = wrap(theta_initial + pitch)
        self.state = ModelState(episode=self.state.episode + 1, theta=wrap(theta_initial),
                                phi=phi, psi=pitch, energy=energy(self.bar, phi, 0.0),
                                pivot_position=float(pivot_x))
        self._phi = phi
        self._contact = Contact.STICK
        self._delay.reset(self.reset_force)
        self._lag.reset(self.reset_force)

    def step(self, pivot_acceleration: float, normal_force: float) -> ModelState:
        """Hold (a, f_N) for one period; returns the new state."""
        h = self.period / self.substeps
        s = self.state
        if self._delay.steps or self._lag.tau > 0.0:
            self._lag.step(self._delay.push(normal_force))
            normal_force = self._lag.mean
        x, v, phi_dot = s.pivot_position, s.pivot_velocity, s.phi_dot
        for _ in range(self.substeps):
            phi_dot = self._substep(pivot_acceleration, normal_force, phi_dot, h)
            self._phi += phi_dot * h
            x += v * h + 0.5 * pivot_acceleration * h * h
            v += pivot_acceleration * h
        phi = wrap(self._phi)
        self.state = ModelState(
            t=s.t + self.period, step=s.step + 1, episode=s.episode,
            theta=wrap(phi - s.psi), theta_dot=phi_dot, phi=phi, phi_dot=phi_dot,
            psi=s.psi, energy=energy(self.bar, phi, phi_dot),
            contact=self._contact, normal_force=normal_force,
            pivot_position=x, pivot_velocity=v, pivot_acceleration=pivot_acceleration)
        return self.state

    def _substep(self, a: float, force: float, phi_dot: float, h: float) -> float:
        """phi_dot after one substep, with the simulator's friction model (eqs. 4-8)."""
        tau_t = drive_torque(self.bar, self._phi, a)
        nu = self.bar.nu if self.friction or force >= self.clamp_force else 0.0
        torque, self._contact, start = joint_friction(
            phi_dot, tau_t, force, nu, self.bar.gamma, self.stick_band)
        new = start + (tau_t + torque) / self.bar.pivot_inertia * h
        return stop_reversal(new, torque)


@dataclass(frozen=True)
class RolloutResult:
    """The outcome of one closed-loop run."""

    phase: Phase
    reason: Reason  # why it did not finish (NONE when DONE): classify by this
    text: str  # the same in words ("done" when DONE)
    catch_time: float
    theta_final: float
    theta_dot_final: float
    pivot_excursion: tuple[float, float]  # m, (min, max) of x - x_0 over the run
    peak_pivot_acceleration: float
    steps: int
    # arm_limits urdf: the controller's predicted peak |qdot| / velocityLimit and
    # |tau| / effortLimit per joint (empty without the arm's limits)
    predicted_speed_ratio: tuple[float, ...] = ()
    predicted_effort_ratio: tuple[float, ...] = ()


def run(controller: RegraspController, plant: Plant, goal: RegraspGoal | None,
        max_time: float, observer: Callable[[Any, Command], None] | None = None,
        reach: tuple[float, float] = (-math.inf, math.inf)) -> RolloutResult:
    """Arm ``controller`` and step ``plant`` in lockstep until DONE, ABORTED or ``max_time``.

    ``plant`` is anything with ``state`` and ``step(a, f_N)`` (this model or the simulator),
    already reset for ``goal``'s episode; ``goal=None``: the controller is already armed.
    ``observer(state, command)`` sees every step. The run stops early once the pivot is
    outside ``reach`` = (lowest, highest) x - x_0 (m) allowed.
    """
    if goal is not None:
        ok, message = controller.arm(goal)
        if not ok:
            raise ValueError(message)
    x0 = plant.state.pivot_position
    x_min = x_max = x0
    n = 0
    limit = round(max_time / controller.cfg.control_period_s)
    while n < limit:
        state = plant.state
        if controller.wants_arm_sample:  # PROBE: the arm's efforts with the state
            controller.observe_arm(ArmSample.of(state))
        cmd = controller.update(state.plant_state())
        if observer is not None:
            observer(state, cmd)
        if cmd.phase in (Phase.DONE, Phase.ABORTED):
            break
        plant.step(cmd.pivot_acceleration, cmd.normal_force)
        x = plant.state.pivot_position
        x_min, x_max = min(x_min, x), max(x_max, x)
        n += 1
        if x_min - x0 < reach[0] or x_max - x0 > reach[1]:
            break
    rec = controller.record
    phase = controller.phase
    reason, text = (rec.reason, rec.text) if phase != Phase.DONE else (Reason.NONE, "done")
    if phase not in (Phase.DONE, Phase.ABORTED):
        # Cut by max_time: counted as no catch, whatever the phase (as the studies did).
        reason, text = Reason.NO_CATCH, f"not finished within {max_time:.3f} s (phase {phase.name})"
        if x_min - x0 < reach[0] or x_max - x0 > reach[1]:
            reason = Reason.WORKSPACE
            text = (f"the pivot left {reach[0]:+.3f}..{reach[1]:+.3f} m around its start "
                    f"(phase {phase.name})")
    return RolloutResult(phase, reason, text, rec.catch_time, rec.theta_final,
                         rec.theta_dot_final, (x_min - x0, x_max - x0),
                         rec.peak_pivot_acceleration, n, rec.predicted_speed_ratio,
                         rec.predicted_effort_ratio)
