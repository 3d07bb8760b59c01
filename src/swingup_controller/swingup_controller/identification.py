"""Identifying the bar on the robot before the regrasp: the probe and its estimators.

Pure library (Pinocchio + numpy, no rclpy). The paper assumes m, I and l "fully known"
(Section III-A) and takes nu = 0.0015 for the material (Section V); a bar picked off a
table is known only roughly. Issue 13 asks for its m, I, l and nu from what a real cell
has: the arm's joint efforts (the wrist carries the bar's load), the bar angle sensing
(theta, noisy) and the gripper's force (its feedback, or the command through a known
gripper model).

The probe (:func:`run_probe`, :class:`ProbeConfig`, ``config/identification.yaml``), two
parts, from the bar held at rest at its initial angle:

(a) **Bar clamped, a small pivot excitation.** The pivot runs along its horizontal line
    ``x = travel/2 (1 - cos(2 pi t / period))`` for ``cycles`` periods (back to its start, at
    rest; 4 cm and 0.5 s by default: peak |a| 3.2 m/s^2, peak speed 0.25 m/s; at 0.25 s,
    12.6 m/s^2, a bar with half bar.yaml's gamma turned in the 100 N clamp, which the
    regression cannot see, and the fit gave I < 0), clamped at
    ``clamp_force``, then rests ``settle_s``. The arm's rigid-body dynamics are linear in the
    ten inertial parameters of each body, ``tau = Y(q, qd, qdd) pi`` (Pinocchio's
    ``computeJointTorqueRegressor``); the arm's own are known (the UR5 model), so
    ``tau - Y_arm pi_arm = Y_bar pi_bar``. With the bar clamped it moves with the pivot frame,
    so its parameters are taken in that frame (the bar joint at 0 in the regressor) and theta
    is not needed: of the ten, the plane sees ``m``, ``m c_x`` and ``m c_z`` (the pivot
    never rotates here, so the inertia column is zero). Three arm joints at different
    places give m apart from m c even at rest; the horizontal acceleration brings in the
    moment arm along the gripper axis. Then ``l = |m c| / m``, and
    ``atan2(m c_x, m c_z)`` is the clamp angle (a check on the theta sensor). Accelerations
    are the backward differences of the joint velocities (the mean over each control
    period, what a held command realises), the efforts those logged with them.
(b) **A short loosened-grip swing, pivot still.** The grip ramps down from the clamp
    (e-folding ``release_tau_s``) until the bar breaks away, whatever its true gamma,
    to the least per-jaw force that still carries the bar along its length (as the
    paper's swing grips, "as minimal as possible", Section III-C): ``slip_margin`` x eq.
    (11) at the sensed rate plus what it can gain in ``force_lead_s`` (:func:`swing_bound`,
    bar.yaml's bar), at most that at the bottom of a frictionless swing from the start,
    ``m (g + l phi_dot^2) / mu`` with phi_dot^2 = 2 m g l (1 - cos A0) / I_p from eq.
    (12) (A0 its angle from hanging; :func:`swing_peak`). The force is found, not sized
    from bar.yaml's nu: near upright a fixed force for the bottom's speed held a bar with
    twice bar.yaml's gamma for good. The fits start at the breakaway (:func:`breakaway`),
    seen on theta: before it the jaws hold the bar by static friction (gamma, not
    identified). That grip is not light: the
    jaws that hold the bar's weight drag it with 2 nu f_N >= nu m g / mu, so each half-swing
    loses about 4 nu f_N / (m g l) ~ 2 nu / (mu l) or more (7 deg for the paper's bar). The
    bar swings ``half_swings`` times and is clamped again at the turning point on its
    starting side (or where it sticks, for a bar with more friction than bar.yaml's), so
    the regrasp starts at rest, short of the angle it was asked from by those losses: the
    paper's first case (30 deg from hanging) ends 28 deg short after its 4 half-swings,
    and the plan must start from the measured angle. (2 half-swings end nearer the start,
    but the paper's second case then ends with the goal's energy, which eqs. (23)/(25)
    refuse.)
    Eq. (3) with eq. (5), divided by I_p = I + m l^2:
    ``phi_ddot = beta_1 (g sin phi - a cos phi) - beta_2 2 f_N sgn(theta_dot)`` with
    ``beta_1 = m l / I_p`` and ``beta_2 = nu / I_p``: linear in beta. The swing alone fixes
    only these ratios (eq. 3 is homogeneous in I_p, m l, nu); (a) gives the scale m l.
    theta is noisy, so phi_ddot is never differenced: on each window between two turning
    points (the friction's sign is constant there) the equation is multiplied by a
    modulating function w = tau^2 (1 - tau)^2 (tau the window's time from 0 to 1; w and
    w' vanish at its ends) and integrated by parts twice, ``int w phi_ddot = int w'' phi``
    (Shinbrot's method): white noise on theta averages out of ``int w'' phi``, which is
    the regression's left side (so the noise is in y, not in the regressors).

Estimates (:func:`identify`): linear least squares for each part, each with the covariance
``s^2 (A^T A)^-1`` from its residuals (s^2 = RSS / (n - p)); the two parts are independent
experiments, and the reported 1-sigma of m, I (about the COM), l, nu and I_p come from the
joint covariance by the delta method (a numerical Jacobian). I about the COM is
``I_p - (m l)^2 / m``, a small difference of two large terms for a slender bar (for the
paper's bar I is 7 % of I_p), so its relative sigma is ~15 x that of I_p: the controller's
model needs I_p (eq. 3) and m, l (eqs. 9-11), which are far better known.

Budget (:func:`budget`): time ``cycles * period + 2 settle_s`` plus the grip's ramp
(:func:`ramp_time`) and the swing's ``half_swings`` half-periods (at the small-angle
period of bar.yaml's bar; a wide swing takes longer), 1.82 s for the paper's bar (1.85 s
measured on its first case); travel ``travel`` (4 cm) along the pivot's line one way
(``direction``) and back, none during the swing. On the UR5 the paper's first case peaks
at 0.23 of the elbow's velocity limit and 0.27 of the shoulder's effort limit.

Departures from the paper: the paper identifies nothing; its Coulomb torque (eq. 5) is
the model fitted for nu. The probe assumes gamma / nu as in bar.yaml (gamma only sets the
breakaway and is not identified). A bar within ``min_amplitude`` of hanging straight down
does not swing on its own: a pivot kick (:func:`kick`) starts it once the ramp is down,
which adds 2.8 cm of travel and 0.15 s. A fit that is not a bar (m, I, l, nu or I_p not
> 0: :func:`physical`) is refused with its reason and never used.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from swingup_core import arm as arm_model
from swingup_core.bar import BarParams, grip_force, wrap
from swingup_core.params import doc, require_non_negative, require_positive, shipped

#: Dynamic-parameter indices (Pinocchio's ``[m, mc_x, mc_y, mc_z, Ixx, ...]``) the plane sees
#: of a body that translates with the pivot frame: m, m c_x, m c_z.
_PLANAR_TRANSLATION = (0, 1, 3)
#: Relative step of the numerical Jacobian of the delta method.
_JAC_STEP = 1e-6
#: The output-error fit has converged once no parameter moves by more than this, relative
#: (the sigmas of beta are ~1e-4 relative: far below them).
_FIT_TOL = 1e-7
#: The bar counts as moving once theta's moving average is off its clamped value by this
#: many of the average's noise sigmas ...
_MOVED_SIGMAS = 5.0
#: ... and by at least this, rad (0.1 deg: a noise-free sensor).
_MOVED_FLOOR = math.radians(0.1)
#: Samples of the line through the measured phi that starts the fit's phi and phi_dot.
_SLOPE_SAMPLES = 15
#: A turning point of the running swing counts once the rate has passed this x stuck_rate.
_TURN_FACTOR = 3.0


@dataclass(frozen=True)
@shipped("identification.yaml", "identification.")
class ProbeConfig:
    """The probe's settings (SI units); see the module doc for what each part does."""

    travel: float = doc("pivot travel of the clamped excitation, peak to peak, m")
    period_s: float = doc("period of one cycle of the clamped excitation, s")
    cycles: int = doc("cycles of the clamped excitation, 1")
    settle_s: float = doc("rest after the excitation and after the swing, s")
    clamp_force: float = doc("per-jaw clamp force during the excitation and after the swing, N")
    slip_margin: float = doc(
        "factor on eq. (11)'s force, the loosened grip's least f_N, 1")
    release_tau_s: float = doc(
        "e-folding time of the loosened grip's ramp down from clamp_force, s")
    force_lead_s: float = doc(
        "look-ahead of the loosened grip's eq. (11) bound on the bar's rate (covers the "
        "gripper's lag and delay), s")
    half_swings: int = doc("half-swings of the loosened swing, even (ends on the start side), 1")
    stuck_s: float = doc("the swing also ends when the bar has been still this long, s")
    stuck_rate: float = doc("|moving average of theta_dot| below which the bar is still, rad/s")
    swing_timeout_s: float = doc("longest loosened swing before the probe gives up, s")
    min_amplitude: float = doc(
        "least bar angle from hanging that swings without a kick of the pivot, rad")
    kick_acceleration: float = doc("pivot acceleration of the kick that starts a swing, m/s^2")
    kick_s: float = doc("duration of each of the kick's four pulses, s")
    rate_window: int = doc("samples of the moving average of theta_dot for turning points, 1")
    windows_per_half_swing: int = doc("modulating-function windows per half-swing, 1")
    fit_hold_s: float = doc(
        "after the probe, the bar held clamped at rest while the fit runs (the controller's "
        "PROBE phase; the same steps headless and over the graph), s")

    def __post_init__(self) -> None:
        require_positive(self, "travel", "period_s", "clamp_force", "slip_margin",
                         "release_tau_s", "force_lead_s",
                         "swing_timeout_s", "min_amplitude", "stuck_s", "stuck_rate",
                         "kick_acceleration", "kick_s")
        require_non_negative(self, "settle_s", "fit_hold_s")
        for name in ("cycles", "half_swings", "rate_window", "windows_per_half_swing"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.half_swings % 2:
            raise ValueError(f"half_swings must be even (the bar is clamped back on its "
                             f"starting side), got {self.half_swings}")


@dataclass(frozen=True)
class ProbeData:
    """What the cell logs during the probe, one row per control step (SI units).

    ``q``, ``v``, ``tau``: the arm's 3 joints' positions, velocities and efforts (the bar
    joint's are not measured on a robot); ``theta``: the sensed bar angle; ``psi``: the
    pitch (from the arm's encoders); ``a``: the pivot's realised horizontal acceleration;
    ``f_n``: the gripper's per-jaw normal force; ``clamped``: the excitation and its
    settling (part a); ``swing``: the loosened swing, from release to the re-clamp (part b).
    """

    dt: float
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    theta: np.ndarray
    psi: np.ndarray
    a: np.ndarray
    f_n: np.ndarray
    clamped: np.ndarray
    swing: np.ndarray
    travel: float  # m, the largest pivot excursion from the start

    @property
    def duration(self) -> float:
        """The probe's time, s."""
        return float(len(self.t) * self.dt)

    @property
    def final_theta(self) -> float:
        """The bar's angle after the probe (rad): the mean of the sensed theta over the last
        settle, clamped and still (the regrasp's start; one sample would carry the noise)."""
        after = np.flatnonzero(self.swing)[-1] + 1 if self.swing.any() else len(self.t) - 1
        return float(np.mean(np.unwrap(self.theta[after:])))


class ArmSample(NamedTuple):
    """What a cell measures at one control step besides Algorithm 1's state (SI units):
    the arm's joint positions, velocities and efforts (``/joint_states``: the arm's joints
    first; the wrist carries the bar's load), the pivot's horizontal position and realised
    acceleration (the arm's encoders) and the jaws' force (the gripper's feedback), at sim
    time ``t`` (the state's: the controller pairs the two by it)."""

    t: float
    joint_positions: tuple[float, ...]
    joint_velocities: tuple[float, ...]
    joint_efforts: tuple[float, ...]
    pivot_position: float
    pivot_acceleration: float
    normal_force: float

    @classmethod
    def of(cls, state: Any) -> ArmSample:
        """From a state with these fields (the simulator's ``SimState``)."""
        return cls(state.t, tuple(state.joint_positions), tuple(state.joint_velocities),
                   tuple(state.joint_efforts), state.pivot_position, state.pivot_acceleration,
                   state.normal_force)


class ProbeSample(NamedTuple):
    """One step of the probe's input (:class:`ProbeRun`): Algorithm 1's measured bar
    angles and the :class:`ArmSample` of the same step."""

    t: float
    theta: float
    theta_dot: float
    phi: float
    psi: float
    joint_positions: tuple[float, ...]
    joint_velocities: tuple[float, ...]
    joint_efforts: tuple[float, ...]
    pivot_position: float
    pivot_acceleration: float
    normal_force: float

    @classmethod
    def of(cls, state: Any, arm: ArmSample) -> ProbeSample:
        """From a ``PlantState`` (theta, theta_dot, phi, psi) and the arm's sample."""
        return cls(arm.t, state.theta, state.theta_dot, state.phi, state.psi,
                   arm.joint_positions, arm.joint_velocities, arm.joint_efforts,
                   arm.pivot_position, arm.pivot_acceleration, arm.normal_force)


@dataclass(frozen=True)
class Estimate:
    """A value and its 1-sigma (same unit)."""

    value: float
    sigma: float

    def relative_error(self, true: float) -> float:
        """(value - true) / true."""
        return (self.value - true) / true


@dataclass(frozen=True)
class Identified:
    """The bar as the probe found it: each field an :class:`Estimate` (value, 1-sigma).

    ``mass`` m (kg), ``inertia`` I about the COM (kg m^2), ``com_offset`` l (m), ``nu``
    (m); ``pivot_inertia`` I + m l^2 (kg m^2) and ``clamp_angle`` (rad, the clamped bar's
    theta seen by the arm's efforts) besides. ``probe_time_s`` and ``probe_travel_m`` are
    what the probe took; ``residual_rms`` the two fits' residual RMS (N m, rad).
    """

    mass: Estimate
    inertia: Estimate
    com_offset: Estimate
    nu: Estimate
    pivot_inertia: Estimate
    clamp_angle: Estimate
    probe_time_s: float
    probe_travel_m: float
    residual_rms: tuple[float, float]

    def bar_params(self, nominal: BarParams) -> BarParams:
        """The bar the controller plans with: ``nominal`` (bar.yaml) with the identified
        m, I, l and nu; gamma keeps bar.yaml's ratio gamma / nu (it is not identified)."""
        nu = self.nu.value
        return dataclasses.replace(
            nominal, mass=self.mass.value, inertia_com=self.inertia.value,
            com_offset=self.com_offset.value, nu=nu, gamma=nu * nominal.gamma / nominal.nu)

    def as_dict(self) -> dict[str, float]:
        """Flat ``{name: value, name_sigma: sigma}`` of the four bar fields (for JSON)."""
        out: dict[str, float] = {}
        for name in ("mass", "inertia", "com_offset", "nu"):
            est = getattr(self, name)
            out[name], out[f"{name}_sigma"] = est.value, est.sigma
        return out


# --------------------------------------------------------------------- the probe


def excitation(cfg: ProbeConfig, dt: float, direction: float = 1.0) -> np.ndarray:
    """Part (a)'s pivot accelerations, one per control period (m/s^2).

    ``x = direction * travel/2 (1 - cos(w t))``, w = 2 pi / period: a = x'' at each
    period's middle, so the held samples integrate back to rest at the start after whole
    cycles (the midpoint sums of cos and sin over a whole period vanish).
    """
    n = round(cfg.cycles * cfg.period_s / dt)
    w = 2.0 * math.pi / cfg.period_s
    t_mid = (np.arange(n) + 0.5) * dt
    return direction * 0.5 * cfg.travel * w * w * np.cos(w * t_mid)


def swing_bound(cfg: ProbeConfig, nominal: BarParams, phi: float, rate: float,
                a: float = 0.0) -> float:
    """The loosened grip's least per-jaw force (N): ``slip_margin`` x eq. (11) (bar.yaml's
    bar) at the rate the bar can reach within ``force_lead_s`` (|rate| + force_lead_s x
    the largest |phi_ddot| of eq. 3 without friction, m l (g + |a|) / I_p: the command
    leads the gripper's lag and delay), the larger of that at ``phi`` and at the bottom
    (phi = pi, where gravity adds to the centripetal load). Evaluated each step on the
    sensed rate, it rises as the bar speeds up and falls at the turning points."""
    lead = nominal.mass * nominal.com_offset * (nominal.gravity + abs(a)) / nominal.pivot_inertia
    reach = abs(rate) + cfg.force_lead_s * lead
    return cfg.slip_margin * max(grip_force(nominal, phi, reach, 0.0, a),
                                 grip_force(nominal, math.pi, reach, 0.0, a))


def swing_peak(cfg: ProbeConfig, nominal: BarParams, phi0: float) -> float:
    """``slip_margin`` x eq. (11) at the bottom of a frictionless swing from rest at
    ``phi0`` (eq. 12 for the speed there), bar.yaml's bar, N per jaw: the most any point of
    the loosened swing needs, so :func:`swing_bound`'s look-ahead is capped at it."""
    rate2 = 2.0 * nominal.mgl * (1.0 - math.cos(phi0 - math.pi)) / nominal.pivot_inertia
    return cfg.slip_margin * grip_force(nominal, math.pi, math.sqrt(rate2), 0.0, 0.0)


def needs_kick(cfg: ProbeConfig, nominal: BarParams, phi0: float) -> bool:
    """Whether the bar at ``phi0`` is too near hanging (``min_amplitude``) to swing usefully
    on its own once loosened. A bar held by the jaws elsewhere (near upright, or with more
    friction than bar.yaml's) is not kicked: the grip's ramp (:func:`_loosened_swing`)
    goes down until it breaks away. ``nominal`` is kept for the signature's callers."""
    del nominal
    return abs(wrap(phi0 - math.pi)) < cfg.min_amplitude


def kick(cfg: ProbeConfig, dt: float, phi0: float) -> np.ndarray:
    """The pivot pulse that starts a swing a loosened grip alone would not (m/s^2, one per
    period): +k then -k for ``kick_s`` each, so the pivot ends at rest k kick_s^2 further
    on; the first pulse's torque -m a l cos phi (eq. 3) turns the bar the way gravity pulls
    it (either way hanging straight down). A hanging bar of natural frequency w gets an
    amplitude of about (m l k / I_p) (2 sin(w kick_s / 2))^2 / w^2: 17 deg for the paper's
    bar at the defaults (5 m/s^2, 75 ms: 2.8 cm of travel). (+k, -k, -k, +k, back where
    it began, would cancel the pulse's effect on the bar to first order.)"""
    n = round(cfg.kick_s / dt)
    lean = math.sin(phi0) or 1.0
    k = -cfg.kick_acceleration * math.copysign(1.0, lean * math.cos(phi0))
    return np.repeat([k, -k], n)


def ramp_time(cfg: ProbeConfig, nominal: BarParams, phi0: float) -> float:
    """The grip's ramp from ``clamp_force`` down to the bound at rest at ``phi0``
    (:func:`swing_bound`), s: the longest the bar can stay held before it breaks away."""
    floor = swing_bound(cfg, nominal, phi0, 0.0)
    return cfg.release_tau_s * math.log(max(cfg.clamp_force / floor, 1.0))


def budget(cfg: ProbeConfig, nominal: BarParams, dt: float, phi0: float
           ) -> tuple[float, float]:
    """(time s, travel m) the probe is planned to take from ``phi0`` (module doc): the
    excitation, two settles, the grip's ramp (:func:`ramp_time`), ``half_swings``
    small-angle half-periods pi sqrt(I_p / (m g l)) and a kick if one is needed (its travel
    k kick_s^2 added: it may go either way)."""
    half_period = math.pi * math.sqrt(nominal.pivot_inertia / nominal.mgl)
    steps = round(cfg.cycles * cfg.period_s / dt) + 2 * round(cfg.settle_s / dt)
    travel = cfg.travel
    if needs_kick(cfg, nominal, phi0):
        steps += 2 * round(cfg.kick_s / dt)
        travel += cfg.kick_acceleration * cfg.kick_s**2
    return (steps * dt + ramp_time(cfg, nominal, phi0) + cfg.half_swings * half_period,
            travel)


class ProbeRun:
    """The probe as control steps: fed one measured sample a step, it answers one command.

    Each :meth:`step` takes what the cell measured after the last command (the first: the
    bar held at rest at its initial angle, before any command) and returns the next
    ``(pivot acceleration m/s^2, per-jaw force N)``, or None once the probe is over (the
    bar clamped and still again; :attr:`data` then holds the log). A sample is anything
    with :class:`ProbeSample`'s fields (the pivot's acceleration the one realised over the
    last period): the simulator's ``SimState``, or the controller's ``ProbeSample`` of
    ObjectState + /joint_states.
    :func:`run_probe` drives a plant with it (headless), the controller's PROBE phase
    over the graph: one code path. The script is that of :func:`run_probe`'s doc;
    raises RuntimeError if the swing runs past ``swing_timeout_s``.
    """

    def __init__(self, cfg: ProbeConfig, nominal: BarParams, dt: float,
                 direction: float = 1.0) -> None:
        self.cfg, self.nominal, self.dt, self.direction = cfg, nominal, dt, direction
        self._log: list[tuple[Any, int]] = []  # (sample, part: 0 none, 1 clamped, 2 swing)
        self._script: Any = None
        self._part = 0
        self.done = False

    def step(self, sample: Any) -> tuple[float, float] | None:
        """Log ``sample`` (the state after the last command) and answer the next command."""
        if self.done:
            return None
        self._log.append((sample, self._part))
        try:
            if self._script is None:
                self._script = self._commands(sample)
                a, force, self._part = next(self._script)
            else:
                a, force, self._part = self._script.send(sample)
        except StopIteration:
            self.done = True
            return None
        return a, force

    @property
    def data(self) -> ProbeData:
        """The log so far as :class:`ProbeData`."""
        return _as_data(self._log, self.dt)

    def _commands(self, first: Any) -> Any:
        """The script: yields (a, f_N, part) and is sent the sample that command led to."""
        cfg, dt, nominal = self.cfg, self.dt, self.nominal
        for a in excitation(cfg, dt, self.direction):
            yield float(a), cfg.clamp_force, 1
        for _ in range(round(cfg.settle_s / dt)):
            yield 0.0, cfg.clamp_force, 1
        pulses = kick(cfg, dt, first.phi) if needs_kick(cfg, nominal, first.phi) else ()
        yield from _loosened_swing(cfg, dt, nominal, first, [float(a) for a in pulses])
        for _ in range(round(cfg.settle_s / dt)):
            yield 0.0, cfg.clamp_force, 0


def run_probe(plant: Any, cfg: ProbeConfig, nominal: BarParams,
              direction: float = 1.0) -> ProbeData:
    """Drive ``plant`` (a plant after its reset, bar held at rest: anything with
    ``step(a, f_N)`` returning a state with the simulator's ``SimState`` fields, e.g. the
    simulator seen through sensor noise) through the probe (:class:`ProbeRun`), and log it.

    The loosened swing ends at the ``half_swings``-th turning point, found on the moving
    average (``rate_window`` samples) of the measured theta_dot as it happens (half a
    window late), or once that average has stayed below ``stuck_rate`` for ``stuck_s``
    after a turning point (a bar falling from near upright starts as slowly).
    A bar the loosened grip alone would leave where it is (:func:`needs_kick`) is started
    by a pivot pulse (:func:`kick`) at the swing's force. Raises RuntimeError if the swing
    runs past ``swing_timeout_s``.
    """
    probe = ProbeRun(cfg, nominal, plant.cfg.control_dt, direction)
    command = probe.step(plant.state)
    while command is not None:
        command = probe.step(plant.step(*command))
    return probe.data


def _loosened_swing(cfg: ProbeConfig, dt: float, nominal: BarParams, first: Any,
                    pulses: list[float]) -> Any:
    """Part (b), pivot still: f_N ramps down from ``clamp_force`` (e-folding
    ``release_tau_s``) to :func:`swing_bound` of each sensed sample, so the bar breaks
    away at whatever force its true gamma allows, and the jaws then follow eq. (11) through
    the swing (at most :func:`swing_peak`, all the swing needs: the old fixed force). The
    force is found, not sized from bar.yaml's nu: with a stickier bar than bar.yaml's, a
    force sized for bar.yaml's held it for good (near upright the fixed force must carry
    the bottom's speed from the start; the bound on the sensed rate rises only with it).
    ``pulses`` (a kick, near hanging) start once the ramp is down to the bound. The swing
    ends at the
    ``half_swings``-th turning point: the moving average of theta_dot changes sign after it
    has passed ``_TURN_FACTOR`` x ``stuck_rate`` the other way (noise flips it back and
    forth near a turning point, and through a slow start from near upright; neither
    counts). A generator of commands (a, f_N, part) sent the sample each led to
    (:meth:`ProbeRun._commands`)."""
    window = cfg.rate_window
    threshold = _TURN_FACTOR * cfg.stuck_rate
    decay = math.exp(-dt / cfg.release_tau_s)
    rates: list[float] = []
    turns, still, armed, direction = 0, 0, False, 0.0
    ramp, kicked, s = cfg.clamp_force, 0, first
    least, peak = math.inf, swing_peak(cfg, nominal, first.phi)
    for _ in range(round(cfg.swing_timeout_s / dt)):
        ramp *= decay
        a = 0.0
        if pulses and kicked < len(pulses) and (
                kicked or ramp <= swing_bound(cfg, nominal, s.phi, s.theta_dot,
                                              cfg.kick_acceleration)):
            a, kicked = pulses[kicked], kicked + 1
        bound = swing_bound(cfg, nominal, s.phi, s.theta_dot, a)
        force = max(ramp, bound if a else min(bound, peak))
        least = min(least, force)
        s = yield a, force, 2
        rates.append(s.theta_dot)
        if len(rates) < window:
            continue
        mean = sum(rates[-window:]) / window
        still = still + 1 if abs(mean) < cfg.stuck_rate and turns else 0
        if still * dt >= cfg.stuck_s:
            return  # stuck after a turning point: more friction than bar.yaml says
        sign_now = math.copysign(1.0, mean)
        if abs(mean) >= threshold:
            direction = direction or sign_now
            armed = armed or sign_now == direction
        if armed and mean and sign_now != direction:
            turns, armed, direction = turns + 1, False, sign_now
            if turns == cfg.half_swings:
                return
    if not direction:
        raise RuntimeError(f"the bar did not break away in {cfg.swing_timeout_s} s, the grip "
                           f"down to {least:.2f} N (eq. 11's bound)")
    raise RuntimeError(f"the loosened swing did not make {cfg.half_swings} half-swings in "
                       f"{cfg.swing_timeout_s} s ({turns} turning points)")


def _as_data(log: list[tuple[Any, int]], dt: float) -> ProbeData:
    states = [s for s, _ in log]
    part = np.array([p for _, p in log])
    x = np.array([s.pivot_position for s in states])
    return ProbeData(
        dt=dt,
        t=np.array([s.t for s in states]),
        q=np.array([s.joint_positions[:3] for s in states]),
        v=np.array([s.joint_velocities[:3] for s in states]),
        tau=np.array([s.joint_efforts[:3] for s in states]),
        theta=np.array([s.theta for s in states]),
        psi=np.array([s.psi for s in states]),
        a=np.array([s.pivot_acceleration for s in states]),
        f_n=np.array([s.normal_force for s in states]),
        clamped=part == 1,
        swing=part == 2,
        travel=float(np.max(np.abs(x - x[0]))),
    )


# ------------------------------------------------------------------ the estimators


@dataclass(frozen=True)
class Fit:
    """A linear least-squares fit: the estimate, its covariance from the residuals, the
    residual RMS and the number of equations."""

    x: np.ndarray
    cov: np.ndarray
    rms: float
    n: int


def least_squares(a: np.ndarray, y: np.ndarray) -> Fit:
    """x = argmin |A x - y|, cov = s^2 (A^T A)^-1 with s^2 = RSS / (n - p)."""
    n, p = a.shape
    if n <= p:
        raise ValueError(f"{n} equations for {p} unknowns: the probe gave too little data")
    x, _, rank, _ = np.linalg.lstsq(a, y, rcond=None)
    if rank < p:
        raise ValueError(f"the probe's data do not excite all {p} parameters (rank {rank})")
    r = y - a @ x
    s2 = float(r @ r) / (n - p)
    return Fit(x, s2 * np.linalg.inv(a.T @ a), math.sqrt(float(r @ r) / n), n)


def clamped_regression(arm: arm_model.ArmModel, q: np.ndarray, v: np.ndarray,
                       qdd: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, y) of part (a): ``tau - Y_arm pi_arm = Y_bar [m, m c_x, m c_z]`` for each sample
    (rows of q, v, qdd, tau: the 3 arm joints), stacked joint by joint.

    The bar joint is put at 0 with no motion, so the bar's parameters are those in the pivot
    frame (the clamped bar moves with it); the arm's own come from ``arm.model``.
    """
    model = arm.model
    data = model.createData()
    pi = np.concatenate([model.inertias[j].toDynamicParameters()
                         for j in range(1, model.njoints)])
    cols = slice(10 * (arm.bar_joint - 1), 10 * arm.bar_joint)
    pi_arm = pi.copy()
    pi_arm[cols] = 0.0
    bar_cols = [10 * (arm.bar_joint - 1) + i for i in _PLANAR_TRANSLATION]
    rows_a, rows_y = [], []
    z = np.zeros(1)
    for qk, vk, ak, tk in zip(q, v, qdd, tau, strict=True):
        y_reg = pin.computeJointTorqueRegressor(
            model, data, np.append(qk, z), np.append(vk, z), np.append(ak, z))[:3]
        rows_a.append(y_reg[:, bar_cols])
        rows_y.append(tk - y_reg @ pi_arm)
    return np.vstack(rows_a), np.concatenate(rows_y)


def fit_clamped(arm: arm_model.ArmModel, data: ProbeData) -> Fit:
    """Part (a): [m, m c_x, m c_z] (pivot frame) from the clamped samples' efforts."""
    qdd = np.zeros_like(data.v)
    qdd[1:] = np.diff(data.v, axis=0) / data.dt  # the mean over each control period
    use = data.clamped.copy()
    use[0] = False  # no period before the first sample
    a, y = clamped_regression(arm, data.q[use], data.v[use], qdd[use], data.tau[use])
    return least_squares(a, y)


def _modulating(n: int) -> tuple[np.ndarray, np.ndarray]:
    """w and w'' * T^2 of w = tau^2 (1 - tau)^2 on n samples of tau in [0, 1]."""
    tau = np.linspace(0.0, 1.0, n)
    w = tau**2 * (1.0 - tau) ** 2
    wdd = 2.0 * (1.0 - tau) ** 2 - 8.0 * tau * (1.0 - tau) + 2.0 * tau**2
    return w, wdd


def _merge(flips: np.ndarray, gap: int) -> list[int]:
    """Sign flips closer than ``gap`` samples are one turning point (noise near a turning
    point flips the smoothed rate back and forth): the middle of each cluster."""
    clusters: list[list[int]] = []
    for f in flips.tolist():
        if clusters and f - clusters[-1][-1] < gap:
            clusters[-1].append(f)
        else:
            clusters.append([f])
    return [round((c[0] + c[-1]) / 2) for c in clusters]


def min_turn_gap(nominal: BarParams, dt: float) -> int:
    """Samples within which two turning points cannot both be real: a quarter of the
    nominal bar's small-angle half-period pi sqrt(I_p / (m g l))."""
    return max(1, round(0.25 * math.pi * math.sqrt(nominal.pivot_inertia / nominal.mgl) / dt))


def breakaway(data: ProbeData, cfg: ProbeConfig) -> int:
    """The sample at which the loosened bar is first seen moving: the centre of the first
    ``rate_window``-sample moving average of the sensed theta, after the release, that is
    off its clamped value (the mean of the last window before the release) by more than
    :data:`_MOVED_SIGMAS` of that average's noise (the sensor's sigma from the clamped
    samples, where theta does not move in the jaws; at least :data:`_MOVED_FLOOR` rad).

    Before it the jaws still hold the bar (the grip is ramping down: static friction,
    gamma, which is not identified), so the fits of part (b) start here, the bar already
    sliding at the kinetic nu they identify. ValueError if it never moves."""
    idx = np.flatnonzero(data.swing)
    if idx.size < 3:
        raise ValueError("the probe's data hold no loosened swing")
    w = cfg.rate_window
    release, end = int(idx[0]), int(idx[-1])
    theta = np.unwrap(data.theta)
    clamped = theta[data.clamped]
    sigma = float(np.std(clamped)) if clamped.size > 1 else 0.0
    reference = float(np.mean(theta[max(0, release - w):release]))
    average = np.convolve(theta[release:end + 1], np.ones(w) / w, mode="valid")
    moved = np.flatnonzero(np.abs(average - reference)
                           > max(_MOVED_SIGMAS * sigma / math.sqrt(w), _MOVED_FLOOR))
    if moved.size == 0:
        raise ValueError("the bar never broke away in the loosened swing")
    return release + int(moved[0]) + w // 2


def swing_windows(data: ProbeData, cfg: ProbeConfig, min_gap: int) -> list[tuple[int, int]]:
    """Sample ranges [i, j] of part (b)'s windows: each half-swing (release, turning points
    of the smoothed theta_dot, re-clamp) split into ``windows_per_half_swing`` pieces.

    The turning points come from theta by a centred difference over ``rate_window``
    samples (noise-robust; flips within ``min_gap`` samples merged); the friction's sign
    is constant inside each window, and w
    vanishes at its ends, where a turning point's timing is uncertain. The first window
    starts at :func:`breakaway` (before it the jaws hold the bar).
    """
    start, end = breakaway(data, cfg), int(np.flatnonzero(data.swing)[-1])
    phi = np.unwrap(data.theta[start:end + 1])
    half = cfg.rate_window // 2
    rate = np.zeros_like(phi)
    rate[half:-half] = phi[2 * half:] - phi[:-2 * half]
    signs = np.sign(rate[half:-half])
    flips = np.flatnonzero(signs[1:] * signs[:-1] < 0) + half + 1
    # At the release the rate rises from noise: no turning point within min_gap of it.
    turns = [start + f for f in _merge(flips, min_gap) if f >= min_gap]
    if turns and end - turns[-1] < min_gap:  # the re-clamp's turning point (seen late)
        end = turns.pop()
    edges = [start, *turns, end]
    windows = []
    for i, j in itertools.pairwise(edges):
        cuts = np.linspace(i, j, cfg.windows_per_half_swing + 1).round().astype(int)
        windows.extend((int(p), int(r)) for p, r in itertools.pairwise(cuts) if r - p >= 10)
    return windows


def swing_regression(data: ProbeData, windows: list[tuple[int, int]], gravity: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(A, y) of part (b), one row per window: ``int w'' phi = beta_1 int w (g sin phi -
    a cos phi) - beta_2 int w 2 f_N sgn(theta_dot)`` (module doc; trapezoidal sums)."""
    rows_a, rows_y = [], []
    phi_all = np.unwrap(data.theta) + data.psi
    for i, j in windows:
        sl = slice(i, j + 1)
        phi = phi_all[sl]
        w, wdd = _modulating(j - i + 1)
        span = (j - i) * data.dt
        direction = math.copysign(1.0, phi[-1] - phi[0])
        drive = gravity * np.sin(phi) - data.a[sl] * np.cos(phi)
        y = np.trapezoid(wdd * phi, dx=data.dt) / span**2
        rows_y.append(y)
        rows_a.append([np.trapezoid(w * drive, dx=data.dt),
                       -direction * np.trapezoid(2.0 * w * data.f_n[sl], dx=data.dt)])
    return np.array(rows_a), np.array(rows_y)


def fit_swing_windows(data: ProbeData, cfg: ProbeConfig, nominal: BarParams) -> Fit:
    """Part (b), linear: [beta_1, beta_2] = [m l / I_p, nu / I_p] by modulating functions."""
    windows = swing_windows(data, cfg, min_turn_gap(nominal, data.dt))
    a, y = swing_regression(data, windows, nominal.gravity)
    return least_squares(a, y)


def swing_trajectory(data: ProbeData, span: tuple[int, int], beta: tuple[float, float],
                     start: tuple[float, float], gravity: float, substeps: int) -> np.ndarray:
    """phi over samples ``span`` = [i, j] by eq. (3) with eq. (5) divided by I_p, from
    ``start`` = (phi, phi_dot) at sample i, the realised a and f_N of each period held over
    it (``substeps`` semi-implicit Euler steps a period; friction opposes the rate, and at
    a turning point, where the bar is at rest an instant, the drive's way)."""
    b1, b2 = beta
    i, j = span
    h = data.dt / substeps
    phi, rate = start
    out = np.empty(j - i + 1)
    out[0] = phi
    a_all, f_all = data.a.tolist(), data.f_n.tolist()
    sin, cos = math.sin, math.cos
    for k in range(i + 1, j + 1):
        a, drag = a_all[k], 2.0 * b2 * f_all[k]
        for _ in range(substeps):
            drive = b1 * (gravity * sin(phi) - a * cos(phi))
            if rate == 0.0 and abs(drive) <= drag:
                continue  # held (at the kinetic level: gamma is not identified)
            direction = rate if rate else drive
            new = rate + h * (drive - math.copysign(drag, direction))
            if new * rate < 0.0:
                # The turning point inside the substep: friction turns with the motion for
                # the rest of it (continuous in beta, so the fit's differences are smooth).
                rest = h * new / (new - rate)
                after = drive - math.copysign(drag, new)
                new = rest * after if after * new > 0.0 else 0.0
            rate = new
            phi += h * rate
        out[k - i] = phi
    return out


def swing_sensitivity(data: ProbeData, span: tuple[int, int], beta: tuple[float, float],
                      start: tuple[float, float], gravity: float, substeps: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`swing_trajectory` (the same steps, the same phi) and, in the same pass, its
    Jacobian d phi / d (beta_1, beta_2, phi_0, phi_dot_0) by the sensitivity equations of
    those steps (forward mode: each step's derivative carried along; held at rest, the
    rate's is 0). One pass instead of the 1 + 4 trajectories of forward differences: the
    fit's cost (issue 13: it runs before every regrasp) is mostly this loop."""
    b1, b2 = beta
    i, j = span
    h = data.dt / substeps
    phi, rate = start
    n = j - i + 1
    out, jac = np.empty(n), np.zeros((n, 4))
    out[0] = phi
    jac[0, 2] = 1.0
    sp0, sp1, sp2, sp3 = 0.0, 0.0, 1.0, 0.0  # d phi / d p
    sr0, sr1, sr2, sr3 = 0.0, 0.0, 0.0, 1.0  # d rate / d p
    a_all, f_all = data.a.tolist(), data.f_n.tolist()
    sin, cos, copysign = math.sin, math.cos, math.copysign
    for k in range(i + 1, j + 1):
        a, f2 = a_all[k], 2.0 * f_all[k]
        drag = b2 * f2
        for _ in range(substeps):
            s_, c_ = sin(phi), cos(phi)
            torque = gravity * s_ - a * c_
            drive = b1 * torque
            if rate == 0.0 and abs(drive) <= drag:
                sr0 = sr1 = sr2 = sr3 = 0.0  # held: the rate stays 0 whatever p
                continue
            sign = copysign(1.0, rate if rate else drive)
            stiff = b1 * (gravity * c_ + a * s_)  # d drive / d phi
            # d acc / d p = stiff d phi / d p + (torque, -sign 2 f_N, 0, 0)
            da0, da1 = stiff * sp0 + torque, stiff * sp1 - sign * f2
            da2, da3 = stiff * sp2, stiff * sp3
            new = rate + h * (drive - sign * drag)
            n0, n1, n2, n3 = sr0 + h * da0, sr1 + h * da1, sr2 + h * da2, sr3 + h * da3
            if new * rate < 0.0:  # the turning point inside the substep (swing_trajectory)
                after = drive - copysign(drag, new)
                if after * new > 0.0:
                    gap = new - rate
                    rest = h * new / gap
                    q = h / (gap * gap)  # d rest = q (new d rate - rate d new)
                    sign2 = copysign(1.0, new)
                    dr0 = q * (new * sr0 - rate * n0)
                    dr1 = q * (new * sr1 - rate * n1)
                    dr2 = q * (new * sr2 - rate * n2)
                    dr3 = q * (new * sr3 - rate * n3)
                    # d after = stiff d phi / d p + (torque, -sign2 2 f_N, 0, 0)
                    n0 = dr0 * after + rest * (stiff * sp0 + torque)
                    n1 = dr1 * after + rest * (stiff * sp1 - sign2 * f2)
                    n2 = dr2 * after + rest * stiff * sp2
                    n3 = dr3 * after + rest * stiff * sp3
                    new = rest * after
                else:
                    new, n0, n1, n2, n3 = 0.0, 0.0, 0.0, 0.0, 0.0
            rate, sr0, sr1, sr2, sr3 = new, n0, n1, n2, n3
            phi += h * rate
            sp0, sp1, sp2, sp3 = sp0 + h * sr0, sp1 + h * sr1, sp2 + h * sr2, sp3 + h * sr3
        out[k - i] = phi
        jac[k - i] = (sp0, sp1, sp2, sp3)
    return out, jac


def _swing_start(data: ProbeData, cfg: ProbeConfig, nominal: BarParams) -> np.ndarray:
    """Where the output-error fit starts: the linear fit's (beta_1, beta_2), or bar.yaml's
    when that fit cannot be made (too few windows: a short, kicked swing) or is not
    physical (beta <= 0). From a negative beta_2 (a kicked swing's windows, seen on the
    paper's bar 5 deg from hanging) Gauss-Newton converged to -nu: the model's friction
    term is odd in beta_2 through the rate's sign, a second minimum on the wrong side."""
    try:
        beta = fit_swing_windows(data, cfg, nominal).x
    except ValueError:
        beta = np.zeros(2)
    if not np.all(beta > 0.0):
        beta = np.array([nominal.mass * nominal.com_offset, nominal.nu]) / nominal.pivot_inertia
    return beta


def fit_swing(data: ProbeData, cfg: ProbeConfig, nominal: BarParams,
              iterations: int = 6, substeps: int = 5) -> Fit:
    """Part (b): [beta_1, beta_2] = [m l / I_p, nu / I_p] from the loosened swing.

    The linear fit (:func:`fit_swing_windows`) starts a Gauss-Newton output-error fit of
    (beta_1, beta_2, and phi, phi_dot where the fit starts) to the measured phi
    (:func:`swing_trajectory`; its Jacobian from :func:`swing_sensitivity`), whose
    residuals are the sensor's white noise: the phase of the whole swing constrains
    beta_1 (the frequency) far better than windows of one half-swing can (for the paper's
    bar at 0.5 deg of noise, ~10 x smaller sigma). Its covariance is s^2 (J^T J)^-1 of the
    residuals, the (beta_1, beta_2) block returned.
    """
    end = swing_windows(data, cfg, min_turn_gap(nominal, data.dt))[-1][1]
    # From the breakaway (the grip ramps down until the bar slides: before it, static
    # friction, gamma, which is not identified), with the bar's angle and rate there free:
    # the release's timing does not bias the frequency.
    begin = breakaway(data, cfg)
    span = (begin, end)
    phi_all = np.unwrap(data.theta) + data.psi
    measured = phi_all[begin:end + 1]
    ahead = np.arange(_SLOPE_SAMPLES) * data.dt
    rate0, phi0 = np.polyfit(ahead, measured[:_SLOPE_SAMPLES], 1)
    p = np.array([*_swing_start(data, cfg, nominal), phi0, rate0])

    def model(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(residual data - model, d model / d params) at ``params``."""
        phi, jac = swing_sensitivity(data, span, (params[0], params[1]),
                                     (params[2], params[3]), nominal.gravity, substeps)
        return measured - phi, jac

    r, jac = model(p)
    for _ in range(iterations):
        step = np.linalg.lstsq(jac, r, rcond=None)[0]  # jac: of the model, r = data - model
        for _halving in range(10):  # a step that does not lower the RSS is halved
            trial, trial_jac = model(p + step)
            if trial @ trial <= r @ r:
                break
            step = 0.5 * step
        else:
            break
        p, r, jac = p + step, trial, trial_jac
        if np.all(np.abs(step) <= _FIT_TOL * np.maximum(np.abs(p), 1e-3)):
            break
    # A swing that starts held (a lagging gripper's force settled while the jaws still hold
    # the bar, e.g. near upright) starts at rest: the model's friction stops any small start
    # rate within a substep, so the start rate has no effect on phi and its column of the
    # Jacobian is zero. That parameter is then not seen (it is 0, held) and the covariance
    # is of the others; (J^T J)^-1 of all four is singular there.
    seen = np.linalg.norm(jac, axis=0) > 0.0
    if not seen[:2].all():
        raise ValueError("the loosened swing does not excite m l / I_p and nu / I_p")
    s2 = float(r @ r) / (r.size - int(seen.sum()))
    cov = s2 * np.linalg.inv(jac[:, seen].T @ jac[:, seen])
    return Fit(p[:2], cov[:2, :2], math.sqrt(float(r @ r) / r.size), r.size)


def _bar_of(p: np.ndarray) -> np.ndarray:
    """(m, I, l, nu, I_p, clamp angle) of p = (m, m c_x, m c_z, beta_1, beta_2)."""
    m, mcx, mcz, b1, b2 = p
    ml = math.hypot(mcx, mcz)
    ip = ml / b1
    return np.array([m, ip - ml * ml / m, ml / m, b2 * ip, ip, math.atan2(mcx, mcz)])


def combine(clamped: Fit, swing: Fit) -> tuple[np.ndarray, np.ndarray]:
    """The bar's (m, I, l, nu, I_p, clamp angle) and their 1-sigma: the two independent fits'
    block covariance through the delta method (central-difference Jacobian)."""
    p = np.concatenate([clamped.x, swing.x])
    cov = np.zeros((5, 5))
    cov[:3, :3], cov[3:, 3:] = clamped.cov, swing.cov
    value = _bar_of(p)
    jac = np.zeros((value.size, p.size))
    for k in range(p.size):
        h = _JAC_STEP * max(abs(p[k]), 1e-12)
        up, down = p.copy(), p.copy()
        up[k] += h
        down[k] -= h
        jac[:, k] = (_bar_of(up) - _bar_of(down)) / (2.0 * h)
    return value, np.sqrt(np.diag(jac @ cov @ jac.T))


def physical(value: np.ndarray) -> None:
    """Refuse a fit (``combine``'s m, I, l, nu, I_p, ...) that is not a bar: m, I, l, nu
    and I_p finite and > 0. ValueError naming each bad value: such a fit is never used
    (I = I_p - (m l)^2 / m is a small difference, so a poor swing can give I <= 0)."""
    names = ("m", "I", "l", "nu", "I_p")
    bad = [f"{n} = {v:.4g}" for n, v in zip(names, value, strict=False)
           if not (math.isfinite(v) and v > 0.0)]
    if bad:
        raise ValueError(f"the fit is not a physical bar ({', '.join(bad)}): not used")


def identify(arm: arm_model.ArmModel, data: ProbeData, cfg: ProbeConfig,
             nominal: BarParams) -> Identified:
    """Both parts' fits, combined (module doc). ``arm``: the model whose arm bodies are the
    robot's (its bar body is ignored); ``nominal``: bar.yaml's bar (its g, and its period
    for telling turning points from noise)."""
    clamped, swing = fit_clamped(arm, data), fit_swing(data, cfg, nominal)
    value, sigma = combine(clamped, swing)
    physical(value)
    est = [Estimate(float(v), float(s)) for v, s in zip(value, sigma, strict=True)]
    return Identified(*est, probe_time_s=data.duration, probe_travel_m=data.travel,
                      residual_rms=(clamped.rms, swing.rms))
