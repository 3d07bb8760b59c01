"""Imperfections the plant can impose: sensing noise and latency, gripper and arm limits.

Pure library (numpy, no rclpy). The paper assumes (Section III-A) that the state (theta,
theta_dot) and the bar's m, I, l are "fully known", the gripper's force acts at once and the
arm provides "acceleration of the gripper/pivot at any direction"; its conclusion names
fast sensing, a fast gripper and estimation as what a real regrasp depends on. Each of
these assumptions can be broken here, one parameter each, all off by default:

- controller-side model mismatch: the controller's BarParams are ``true.scaled(...)``
  (:meth:`Imperfections.controller_bar`): m, I, l and nu as a fraction of the true value
  (the plant is not affected; the controller's eqs. 3, 11, 12, 14 and 18 use the wrong bar);
- Gaussian noise on the measured theta and theta_dot (std in rad, rad/s; white, one draw
  per control step, from a seeded generator: :class:`SensorNoise`);
- sensing latency: the controller sees the bar as it was ``latency_s`` ago (:class:`Delay`,
  a whole number of control periods);
- the gripper's force response: a pure time delay then a first-order lag on the commanded
  normal force (:class:`Delay`, :class:`FirstOrderLag`, exact discretisation);
- a pivot acceleration limit: the arm clips the commanded |a| (m/s^2);
- (in the simulator itself, :class:`~swingup_sim.simulator.SimConfig` ``limits`` and
  ``torque_limit_scale``: the arm's joint torques clipped at the URDF effort limits, a
  protective stop at its velocity limits.)

:class:`ImperfectPlant` wraps a :class:`~swingup_sim.simulator.Simulator`: its
``step(a, f_N)`` applies the actuation imperfections to the commands and its ``state`` is
the *measured* copy of the simulator's state (noisy, delayed bar; the arm's own fields, the
step, episode and time are current, as the arm's encoders and the lockstep protocol are).
``safe_stop``, ``stats``, ``arm``, ... are the simulator's, passed on one by one.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from swingup_core.bar import BarParams, energy, wrap
from swingup_core.params import doc, require_non_negative, shipped

#: Mismatch fields -> the BarParams field they scale.
MISMATCH_FIELDS = {
    "mass_error": "mass",
    "inertia_error": "inertia_com",
    "com_offset_error": "com_offset",
    "nu_error": "nu",
}
#: Relative slack when checking that a time is a whole number of control periods.
_WHOLE = 1e-6


@dataclass(frozen=True)
@shipped("imperfections.yaml", "imperfections.")
class Imperfections:
    """What the plant and the controller's model get wrong; every field 0 = off (SI units).

    Loaded from ``config/imperfections.yaml`` under ``imperfections.`` (simulator node) or
    built in code (``swingup_studies.headless.run_regrasp``).
    """

    mass_error: float = doc(
        "controller's bar mass m = true x (1 + this): model mismatch, fraction, 1")
    inertia_error: float = doc(
        "controller's bar inertia I = true x (1 + this): model mismatch, fraction, 1")
    com_offset_error: float = doc(
        "controller's COM offset l = true x (1 + this): model mismatch, fraction, 1")
    nu_error: float = doc(
        "controller's kinetic torsional friction nu = true x (1 + this), fraction, 1")
    theta_noise_std: float = doc("std of white Gaussian noise on the measured theta, rad")
    theta_dot_noise_std: float = doc(
        "std of white Gaussian noise on the measured theta_dot, rad/s")
    latency_s: float = doc(
        "sensing latency of theta and theta_dot, a whole number of control periods, s")
    force_delay_s: float = doc(
        "pure delay of the gripper's normal force, a whole number of control periods, s")
    force_lag_s: float = doc(
        "time constant of the gripper's first-order force response (after the delay), s")
    accel_limit: float = doc(
        "largest |pivot acceleration| the arm realises, commands are clipped (0 = none), m/s^2")
    seed: int = doc("seed of the noise generator (the k-th reset draws from (seed, k)), 1")

    def __post_init__(self) -> None:
        require_non_negative(self, "theta_noise_std", "theta_dot_noise_std", "latency_s",
                             "force_delay_s", "force_lag_s", "accel_limit")
        for name in MISMATCH_FIELDS:
            value = getattr(self, name)
            if not math.isfinite(value) or value <= -1.0:
                raise ValueError(f"{name} must be a finite fraction > -1, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")

    @property
    def mismatch(self) -> dict[str, float]:
        """The non-zero mismatch fractions, as keyword arguments of :meth:`BarParams.scaled`."""
        return {MISMATCH_FIELDS[k]: getattr(self, k) for k in MISMATCH_FIELDS if getattr(self, k)}

    @property
    def model_active(self) -> bool:
        """Any controller-side model mismatch."""
        return bool(self.mismatch)

    @property
    def plant_active(self) -> bool:
        """Any sensing or actuation imperfection (what :class:`ImperfectPlant` does)."""
        return any((self.theta_noise_std, self.theta_dot_noise_std, self.latency_s,
                    self.force_delay_s, self.force_lag_s, self.accel_limit))

    def controller_bar(self, true_bar: BarParams) -> BarParams:
        """The bar the controller believes in: ``true_bar.scaled(...)`` by the mismatch.

        ``gamma`` is raised with ``nu`` if needed (BarParams requires gamma >= nu).
        """
        if not self.model_active:
            return true_bar
        values = {k: getattr(true_bar, k) * (1.0 + f) for k, f in self.mismatch.items()}
        values["gamma"] = max(true_bar.gamma, values.get("nu", 0.0))
        return dataclasses.replace(true_bar, **values)


def whole_steps(name: str, duration: float, period: float) -> int:
    """``duration`` (s) as a whole number of control periods; ValueError if it is not one."""
    steps = duration / period
    n = round(steps)
    if abs(steps - n) > _WHOLE * max(1.0, steps):
        raise ValueError(f"{name} = {duration:g} s is not a whole number of control periods "
                         f"of {period:g} s")
    return n


class Delay:
    """A FIFO of ``steps`` samples: :meth:`push` returns the sample pushed ``steps`` calls
    earlier (the initial value until then), so the output is the input shifted by exactly
    ``steps``; ``Delay(0)`` passes the input through."""

    def __init__(self, steps: int, initial: Any = 0.0) -> None:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"a delay needs an integer number of steps >= 0, got {steps!r}")
        self.steps = steps
        self.reset(initial)

    def reset(self, initial: Any) -> None:
        """Fill the FIFO with ``initial`` (the value held before the first push)."""
        self._fifo: deque = deque([initial] * self.steps)

    def push(self, value: Any) -> Any:
        if not self.steps:
            return value
        self._fifo.append(value)
        return self._fifo.popleft()


class FirstOrderLag:
    """tau y' + y = u with u held over each period ``dt`` (zero-order hold), exactly.

    :meth:`step` advances one period: ``y(t + dt) = u + (y(t) - u) exp(-dt / tau)``, the
    exact solution, so the step response from 0 is ``1 - exp(-t / tau)`` at every sample.
    :attr:`mean` is the average of y over that period,
    ``u + (y(t) - u) tau / dt (1 - exp(-dt / tau))``: the constant that has the same
    impulse, which is what a plant holding its input per period should be given. ``tau = 0``
    is no lag (y = u at once).
    """

    def __init__(self, tau: float, dt: float, initial: float = 0.0) -> None:
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ValueError(f"the lag's time constant must be a finite number >= 0, got {tau!r}")
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"the lag's period must be a finite number > 0, got {dt!r}")
        self.tau, self.dt = tau, dt
        self._decay = math.exp(-dt / tau) if tau > 0.0 else 0.0
        # Mean over a period of the deviation from u, per unit of the starting deviation.
        self._mean_factor = tau / dt * (1.0 - self._decay) if tau > 0.0 else 0.0
        self.reset(initial)

    def reset(self, value: float) -> None:
        """Set the output (at rest at ``value``)."""
        self.value = float(value)
        self.mean = float(value)

    def step(self, u: float) -> float:
        """Hold ``u`` for one period; returns the output at the end of it."""
        deviation = self.value - u
        self.mean = u + deviation * self._mean_factor
        self.value = u + deviation * self._decay
        return self.value


class SensorNoise:
    """White Gaussian noise on (theta, theta_dot): std in rad and rad/s, from ``rng``."""

    def __init__(self, std_theta: float, std_theta_dot: float,
                 rng: np.random.Generator) -> None:
        if not all(math.isfinite(s) and s >= 0.0 for s in (std_theta, std_theta_dot)):
            raise ValueError(f"noise stds must be finite and >= 0, got {std_theta!r}, "
                             f"{std_theta_dot!r}")
        self.std_theta, self.std_theta_dot, self.rng = std_theta, std_theta_dot, rng

    def sample(self) -> tuple[float, float]:
        """One draw (d_theta, d_theta_dot); zeros for a zero std (and no draw)."""
        if not (self.std_theta or self.std_theta_dot):
            return 0.0, 0.0
        d = self.rng.standard_normal(2)
        return float(d[0]) * self.std_theta, float(d[1]) * self.std_theta_dot


def episode_rng(seed: int, episode: int) -> np.random.Generator:
    """The noise generator of one episode (``episode``: the plant's count of resets, from
    1): reproducible whatever else ran in the process."""
    return np.random.default_rng([int(seed), int(episode)])


def measured(true_now: Any, sensed: Any, d_theta: float, d_theta_dot: float,
             bar: BarParams) -> Any:
    """The measured copy of ``true_now``: the bar as ``sensed`` (a delayed state) plus noise.

    ``true_now`` and ``sensed`` are :class:`~swingup_sim.simulator.SimState` (the same one
    without latency). theta, theta_dot and the contact come from ``sensed``; phi = theta +
    psi and phi_dot = theta_dot + psi_dot with the current pitch (the arm's encoders are
    neither late nor noisy), and the energy is eq. (12) of those, so the copy is consistent;
    the bar joint's entries of ``joint_positions``/``joint_velocities`` follow. Step,
    episode, time and every arm field stay current.
    """
    theta = wrap(sensed.theta + d_theta)
    theta_dot = sensed.theta_dot + d_theta_dot
    psi_dot = true_now.phi_dot - true_now.theta_dot
    phi, phi_dot = wrap(theta + true_now.psi), theta_dot + psi_dot
    joints_q = true_now.joint_positions
    joints_v = true_now.joint_velocities
    if joints_q:
        # The bar joint's angle is unwrapped in the simulator: keep its turn count.
        q_bar = joints_q[-1] + wrap(theta - joints_q[-1])
        joints_q = (*joints_q[:-1], q_bar)
        joints_v = (*joints_v[:-1], theta_dot)
    return dataclasses.replace(
        true_now, theta=theta, theta_dot=theta_dot, phi=phi, phi_dot=phi_dot,
        energy=energy(bar, phi, phi_dot), contact=sensed.contact,
        joint_positions=joints_q, joint_velocities=joints_v)


class ImperfectPlant:
    """A :class:`~swingup_sim.simulator.Simulator` seen and driven through imperfections.

    ``step(a, f_N)``: the acceleration is clipped at ``accel_limit``, the force delayed by
    ``force_delay_s`` then lagged by ``force_lag_s`` (its period mean is applied), then the
    simulator steps. ``state`` (and what ``reset``/``step`` return) is the measured copy
    (:func:`measured`): the bar ``latency_s`` late plus noise. ``true_state`` is the
    simulator's own. The mismatch fields are the controller's business
    (:meth:`Imperfections.controller_bar`) and are ignored here. ``safe_stop``,
    ``safe_stopping``, ``fault``, ``at_rest``, ``stats``, ``arm``, ``bar``, ``cfg`` and
    ``travel_limits`` are the simulator's, each passed on explicitly.
    """

    def __init__(self, sim: Any, imperfections: Imperfections) -> None:
        self.sim = sim
        self.imperfections = imp = imperfections
        dt = sim.cfg.control_dt
        self._latency = Delay(whole_steps("latency_s", imp.latency_s, dt))
        self._force_delay = Delay(whole_steps("force_delay_s", imp.force_delay_s, dt))
        self._lag = FirstOrderLag(imp.force_lag_s, dt)
        self._noise = SensorNoise(imp.theta_noise_std, imp.theta_dot_noise_std,
                                  episode_rng(imp.seed, 0))
        self._state: Any = None
        self._resets = 0  # the noise of the k-th reset is drawn from (seed, k)

    @property
    def state(self) -> Any:
        """The measured state after the last reset or step."""
        if self._state is None:
            raise RuntimeError("ImperfectPlant.reset() has not been called")
        return self._state

    @property
    def true_state(self) -> Any:
        """The simulator's own state (what really happened)."""
        return self.sim.state

    # The simulator's own, named one by one (no attribute forwarding): what the node and
    # the studies use of a plant besides reset, step and state.
    @property
    def at_rest(self) -> bool:
        return self.sim.at_rest

    @property
    def safe_stopping(self) -> bool:
        return self.sim.safe_stopping

    @property
    def fault(self) -> Any:
        return self.sim.fault

    def safe_stop(self) -> Any:
        return self.sim.safe_stop()

    @property
    def arm(self) -> Any:
        return self.sim.arm

    @property
    def bar(self) -> BarParams:
        return self.sim.bar

    @property
    def cfg(self) -> Any:
        return self.sim.cfg

    @property
    def stats(self) -> Any:
        return self.sim.stats

    @property
    def travel_limits(self) -> tuple[float, float]:
        return self.sim.travel_limits

    def reset(self, theta_initial: float, pitch: float, theta_goal: float = math.nan,
              pivot_x: float = math.nan, pivot_z: float = math.nan) -> Any:
        """Reset the simulator and the imperfections' memories (at rest, bar held)."""
        true = self.sim.reset(theta_initial, pitch, theta_goal, pivot_x, pivot_z)
        self._latency.reset(true)
        force = true.normal_force  # the gripper holds the bar at reset
        self._force_delay.reset(force)
        self._lag.reset(force)
        self._resets += 1
        self._noise.rng = episode_rng(self.imperfections.seed, self._resets)
        self._state = self._measure(true)
        return self._state

    def step(self, pivot_acceleration: float, normal_force: float) -> Any:
        """One control period with the actuation imperfections; returns the measured state."""
        limit = self.imperfections.accel_limit
        a = pivot_acceleration
        if limit and math.isfinite(a):
            a = max(-limit, min(limit, a))
        force = normal_force
        if math.isfinite(force):  # a non-finite command goes on to be refused by the sim
            force = self._force_delay.push(force)
            if self._lag.tau > 0.0:
                self._lag.step(force)
                force = self._lag.mean
        true = self.sim.step(a, force)
        self._state = self._measure(true)
        return self._state

    def _measure(self, true: Any) -> Any:
        sensed = self._latency.push(true)
        d_theta, d_theta_dot = self._noise.sample()
        if sensed is true and not (d_theta or d_theta_dot):
            return true
        return measured(true, sensed, d_theta, d_theta_dot, self.sim.bar)
