"""A state estimator in front of Algorithm 1: an extended Kalman filter on (phi, phi_dot, d).

Pure library (no rclpy). Beyond the paper: Section III-A assumes theta and theta_dot "fully
known", and the conclusion names state estimation as the way to reduce the dependence on
fast, accurate sensing. Algorithm 1 line 7 ("measure phi and phi_dot") is here replaced by
an estimate.

Model (process). The bar of eq. (3) on the horizontally accelerated pivot, with the pitch
constant (psi_dot = 0, as Algorithm 1 keeps it), plus a disturbance acceleration d:

    (I + m l^2) (phi_ddot - d) = m g l sin phi - m a l cos phi + 2 tau           (eq. 3)

driven by the inputs the controller *commanded* for the period: the pivot acceleration a and
the jaws' friction torque 2 tau predicted from the commanded normal force f_N by the
friction model of eqs. (4)-(8) (``swingup_core.friction``: kinetic ``2 nu f_N`` while the bar
slips, held when the jaws can hold it, with d's torque counted in the drive of eq. 6), with
the controller's own bar (so a model mismatch is the filter's too). The state is
x = (phi, phi_dot, d); d is a random walk (intensity ``estimator_disturbance_std``) that
soaks up what the model gets wrong (m, I, l, nu, the gripper's response), so that a wrong
friction coefficient does not bias the rate estimate; 0 removes it (a plain (phi, phi_dot)
filter). The model's stick band is ten times the simulator's (``STICK_BAND``). The mean is
propagated over each control period with the same semi-implicit Euler substeps as the
controller's look-ahead (``rollout.ModelPlant``). The covariance uses the Jacobian of the
smooth part,

    F = [[1 + k dt^2/2, dt, dt^2/2], [k dt, 1, dt], [0, 0, 1]],   k = d phi_ddot / d phi
      = (m g l cos phi + m a l sin phi) / (I + m l^2),

also while the model holds the bar: the hold's velocity reset (which has no derivative)
would cut the velocity off from the angle's innovations, and a filter that wrongly believes
the bar held would then never notice it moving. Process noise: an unmodelled angular
acceleration of std ``estimator_accel_std`` held over each period (discrete white noise
acceleration), s^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] on (phi, phi_dot), and
``estimator_disturbance_std``^2 dt on d. The update is in Joseph form.

Measurement. theta (std ``estimator_theta_std``) plus the arm's pitch psi (exact: the
arm's encoders), i.e. phi = theta + psi, innovation wrapped to (-pi, pi]; and, if
``estimator_rate_std`` > 0, theta_dot + psi_dot too. With the default 0 the measured
theta_dot is not used at all: the velocity comes from the model and the angle alone.

Latency. With ``estimator_latency_s`` = n control periods, the measurement is taken to be
of the bar n periods ago: the filter runs on that delayed time line (each new measurement
is fused after a prediction with the command sent n + 1 periods ago), and the estimate
handed to the controller is the filter's state predicted forward (mean only) through the
n commands sent since. For the first n periods of an episode the plant's sensors still show
the state at its reset, which is the filter's own start, so it just fuses that again.

Free-running (``free_running``, issue 14: the plant holds the last command and does not wait
for the answer). A state that skips steps follows the last one: the filter predicts through
each skipped period with the command the plant held (the last one sent), then fuses it. And
the answer acts late: a command that reaches the plant ``lead_steps`` periods after the
state it answers first acts on the state that many steps on, so the estimate handed to the
controller is predicted that much further (mean only) with the held command, the pivot's
velocity with it (the held acceleration). The caller measures the lag and sets
``RegraspController.lead_steps`` (the controller node, from its measured state-to-command
latency), which :class:`EstimatingController` hands to the filter; 0, the default, is
lockstep's answer within the period.

:class:`EstimatingController` puts the filter in front of a
:class:`~swingup_controller.algorithm.RegraspController` (same interface); choose with
:func:`make_controller` from ``ControllerConfig.estimator`` ('none' | 'ekf').
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from swingup_controller.algorithm import Command, RegraspController
from swingup_controller.config import ControllerConfig
from swingup_controller.identification import ProbeConfig
from swingup_core.bar import BarParams, wrap
from swingup_core.friction import joint_friction, stop_reversal
from swingup_core.plant import PlantState
from swingup_sim.imperfections import whole_steps

#: Substeps of the mean's propagation per control period (as rollout.ModelPlant).
SUBSTEPS = 4
#: Half-width of the model's stick band, rad/s: ten times the simulator's Karnopp band
#: (rollout.ModelPlant's 1e-3), since an estimated rate is never exactly the bar's and a bar
#: the jaws hold must be recognised as held (else a model with too little friction keeps
#: it sliding, and the rate estimate stays biased after the catch).
STICK_BAND = 1e-2
#: Initial std of phi_dot when the rate is not measured, rad/s (a regrasp starts at rest).
INITIAL_RATE_STD = 1.0
#: The disturbance starts with the variance its random walk reaches in this time, s.
DISTURBANCE_SETTLE_S = 0.01
#: Measurement matrices: phi; phi and phi_dot.
_H1 = np.array([[1.0, 0.0, 0.0]])
_H2 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


class PendulumEKF:
    """The extended Kalman filter of the module doc, for one bar and one config.

    State ``x = (phi, phi_dot, d)``: the bar's angle and rate on the measurement's time line
    and the disturbance acceleration d (rad/s^2); ``p`` its 3 x 3 covariance.
    """

    def __init__(self, bar: BarParams, cfg: ControllerConfig) -> None:
        self.bar = bar
        self.dt = dt = cfg.control_period_s
        self.latency_steps = whole_steps("estimator_latency_s", cfg.estimator_latency_s, dt)
        self.free_running = cfg.free_running
        #: Periods by which the answer will act late (free-running; set by the caller).
        self.lead_steps = 0
        self.r_theta = cfg.estimator_theta_std ** 2
        self.r_rate = cfg.estimator_rate_std ** 2  # 0: the rate is not fused
        s2, d2 = cfg.estimator_accel_std ** 2, cfg.estimator_disturbance_std ** 2
        self._q = np.array([[s2 * dt**4 / 4.0, s2 * dt**3 / 2.0, 0.0],
                            [s2 * dt**3 / 2.0, s2 * dt**2, 0.0],
                            [0.0, 0.0, d2 * dt]])
        self._d_var0 = d2 * DISTURBANCE_SETTLE_S  # the disturbance's initial variance
        self._ip = bar.pivot_inertia
        self._mgl, self._ml = bar.mgl, bar.mass * bar.com_offset
        self._fric = (bar.nu, bar.gamma, STICK_BAND)
        self.reset_filter()

    def reset_filter(self) -> None:
        """Forget everything: the next state starts the filter afresh."""
        self._key: tuple[int, int] | None = None
        self._estimate: PlantState | None = None
        self._cmd: tuple[float, float] | None = None
        self._pending: deque[tuple[float, float]] = deque()
        self.x = np.zeros(3)
        self.p = np.diag([1.0, 1.0, self._d_var0])

    # -- the model -----------------------------------------------------------------------

    def _advance(self, phi: float, rate: float, d: float, a: float,
                 force: float) -> tuple[float, float]:
        """Mean over one control period: eq. (3) with the eqs. (4)-(8) friction, plus d."""
        h = self.dt / SUBSTEPS
        ip, mgl, ml = self._ip, self._mgl, self._ml
        nu, gamma, band = self._fric
        extra = ip * d  # the disturbance as a torque: it also loads the jaws (eq. 6)
        for _ in range(SUBSTEPS):
            tau_t = mgl * math.sin(phi) - ml * a * math.cos(phi) + extra  # bar.drive_torque
            torque, _, start = joint_friction(rate, tau_t, force, nu, gamma, band)
            rate = stop_reversal(start + (tau_t + torque) / ip * h, torque)
            phi += rate * h
        return phi, rate

    def predict(self, a: float, force: float) -> None:
        """One period of the process model with the commanded (a, f_N)."""
        phi, rate, d = self.x.tolist()
        dt = self.dt
        k = (self._mgl * math.cos(phi) + self._ml * a * math.sin(phi)) / self._ip
        f = np.array([[1.0 + 0.5 * k * dt * dt, dt, 0.5 * dt * dt],
                      [k * dt, 1.0, dt],
                      [0.0, 0.0, 1.0]])
        self.p = f @ self.p @ f.T + self._q
        phi, rate = self._advance(phi, rate, d, a, force)
        self.x = np.array([phi, rate, d])

    def update(self, phi_meas: float, rate_meas: float | None = None) -> None:
        """Fuse phi (and phi_dot when ``r_rate`` > 0 and it is given)."""
        if self.r_rate > 0.0 and rate_meas is not None:
            h = _H2
            innovation = np.array([wrap(phi_meas - self.x[0]), rate_meas - self.x[1]])
            r = np.diag([self.r_theta, self.r_rate])
        else:
            h = _H1
            innovation = np.array([wrap(phi_meas - self.x[0])])
            r = np.array([[self.r_theta]])
        ph = self.p @ h.T
        gain = ph @ np.linalg.inv(h @ ph + r)
        x = self.x + gain @ innovation
        x[0] = wrap(x[0])
        self.x = x
        joseph = np.eye(3) - gain @ h  # Joseph form: stays symmetric positive definite
        self.p = joseph @ self.p @ joseph.T + gain @ r @ gain.T

    # -- the control-step interface ------------------------------------------------------

    def estimate(self, state: PlantState) -> PlantState:
        """The estimate for the measured ``state``: the same state with theta, theta_dot, phi
        and phi_dot replaced by the filter's (the arm's fields, the step and the time are
        the measured ones). The same state again (same episode and step) gives the same
        estimate without filtering twice."""
        key = (int(state.episode), int(state.step))
        if key == self._key and self._estimate is not None:
            return self._estimate
        psi_dot = state.phi_dot - state.theta_dot
        phi_meas = wrap(state.theta + state.psi)
        rate_meas = state.theta_dot + psi_dot
        gap = key[1] - self._key[1] if self._key is not None and key[0] == self._key[0] else 0
        follows = gap == 1 or (self.free_running and gap > 1)
        if not follows:
            self.reset_filter()
            rate0 = rate_meas if self.r_rate > 0.0 else 0.0
            var0 = self.r_rate if self.r_rate > 0.0 else INITIAL_RATE_STD**2
            self.x = np.array([phi_meas, rate0, 0.0])
            self.p = np.diag([self.r_theta, var0, self._d_var0])
        else:
            held = self._cmd if self._cmd is not None else (0.0, 0.0)
            for _ in range(gap):  # one period, or the skipped ones too (free-running)
                self._pending.append(held)
                if len(self._pending) > self.latency_steps:
                    self.predict(*self._pending.popleft())
            self.update(phi_meas, rate_meas)
        phi, rate, d = self.x.tolist()
        for a, force in self._pending:  # the latency: on to the present, mean only
            phi, rate = self._advance(phi, rate, d, a, force)
        if self.lead_steps > 0:  # free-running: on to when the answer acts, held command
            held = self._cmd if self._cmd is not None else (0.0, 0.0)
            for _ in range(self.lead_steps):
                phi, rate = self._advance(phi, rate, d, *held)
        phi = wrap(phi)
        self._key, self._cmd = key, None
        self._estimate = state._replace(theta=wrap(phi - state.psi), theta_dot=rate - psi_dot,
                                        phi=phi, phi_dot=rate)
        if self.lead_steps > 0:  # the pivot too: the held acceleration over the lead
            velocity = state.pivot_velocity + held[0] * self.lead_steps * self.dt
            self._estimate = self._estimate._replace(pivot_velocity=velocity)
        return self._estimate

    def record(self, pivot_acceleration: float, normal_force: float) -> None:
        """The command answering the last estimated state (sent for the coming period)."""
        self._cmd = (float(pivot_acceleration), float(normal_force))


class EstimatingController(RegraspController):
    """A :class:`RegraspController` fed with :class:`PendulumEKF` estimates.

    ``update(state)`` filters the measured state, lets Algorithm 1 answer the estimate, and
    remembers the command for the filter's next prediction, with the force the jaws will
    actually press through the gripper's lag and delay (the controller's model of its
    gripper, ``grip_ahead``; the command itself on the paper's gripper); the rest is
    Algorithm 1's.
    """

    def __init__(self, bar: BarParams, cfg: ControllerConfig,
                 probe: ProbeConfig | None = None) -> None:
        super().__init__(bar, cfg, probe)
        self.filter = PendulumEKF(bar, cfg)

    def update(self, state: PlantState) -> Command:
        self.filter.lead_steps = self.lead_steps
        cmd = super().update(self.filter.estimate(state))
        self.filter.record(cmd.pivot_acceleration, self.gripper.applied)
        return cmd


def make_controller(bar: BarParams, cfg: ControllerConfig,
                    probe: ProbeConfig | None = None) -> RegraspController:
    """The controller ``cfg.estimator`` asks for: bare ('none') or behind the EKF ('ekf');
    ``probe``: its identification settings (default the shipped identification.yaml)."""
    if cfg.estimator == "ekf":
        return EstimatingController(bar, cfg, probe)
    return RegraspController(bar, cfg, probe)
