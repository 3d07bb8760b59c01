"""Algorithm 1 (swing-up regrasp) as an explicit state machine, without ROS.

    IDLE --arm--> [PROBE --identified-->] IMPACT --Delta t--> SWING --eq. (22)--> CATCH
      --stuck--> BRAKE --rest--> DONE
      any active phase --timeout / cancel / linear slip / lost state--> ABORTED
      CATCH, BRAKE --|theta - theta_d| > escape_tolerance (the clamp lost the bar)--> ABORTED

Lost state: a step that does not follow the last one (a gap, an older state), a state more
than ``lost_state_periods`` control periods after the previous one (by its sim time), or a
new episode (the plant was reset under the regrasp). Free-running (``free_running``, issue
14: the plant holds the last command and does not wait for the next, as a robot driver
does) a gap of whole steps is not lost while it stays within ``lost_state_periods``: the
skipped periods ran on the held command, and the gripper models advance through them with
it (a late answer costs accuracy, not the regrasp). A repeated (episode, step) is not lost:
it gets the same command again and the machine does not advance. After :meth:`arm`, states
of an older episode are held (phase IMPACT, hold command) until the first state of the
goal's episode, which starts the impact.

One :meth:`RegraspController.update` per control step answers one
:class:`~swingup_core.plant.PlantState` (ObjectState's fields that the algorithm reads plus
``t``, the sim time in s; each source has its adapter, e.g. ``SimState.plant_state()``) with
one :class:`Command`. Line 1
(pitch) is ``pitch.select_pitch``, done by the caller before resetting the plant; lines 2-4
happen in :meth:`arm`; line 5 is IMPACT; lines 6-10 SWING; line 11 CATCH; line 12 BRAKE.

Departures from Algorithm 1: CATCH holds the pivot velocity (a = 0) until the bar is stuck,
so the clamp does not fight a large swing acceleration, and only then BRAKE stops the arm;
IDLE, DONE and ABORTED answer with a hold command (clamp force, brake any pivot motion), so
the bar is never left loose. The goal is relative to the gripper: the ellipse uses
theta - theta_d (= phi - phi_d at constant pitch) and E_d uses the measured pitch. The
default law is not the bare eq. (18) but the friction-aware one of ``energy_law``
(``law='paper'`` gives the bare law, with the eq. 11 grip as printed).

The arm's limits (``arm_limits: urdf``, beyond the paper, whose Section III-A assumes any
pivot acceleration is realised): when the goal says where the pivot starts and on which
line it moves (``pivot_x``, ``pivot_z``, ``gripper_length``, ``travel_min/max``), every
phase's acceleration is projected by :class:`~swingup_controller.limits.ArmLimiter` onto
what the UR5 can do at its posture: pivot speed within the joints' velocity limits and
always able to stop inside the travel window, torques within the effort limits. The swing's
grip force (eq. 11) is computed for the projected acceleration. The law (eq. 18 and its
friction compensation) is unchanged; only its output is bounded, so when one pass cannot
bring E to E_d the energy comes over several half-swings. A goal without the arm's line,
or ``arm_limits: none``, runs the ideal-arm law exactly as before.

The bar's nu (``friction_learning``, beyond the paper, which knows nu): from the impact on,
every state feeds the energy balance of ``friction_estimate``; at each turning point whose
measured nu departs from the bar file's by more than ``friction_learning_band``, the swing
plans with the measured one (compensation, bleed, the limiter's friction, eq. 11). Within the
band ``bar`` is the file's object itself, so the commands are exactly the file's.

The bar identified before the regrasp (``RegraspGoal.identify``, issue 13, beyond the paper,
whose m, I, l are "fully known"): PROBE runs ``identification.ProbeRun`` from the episode's
first state, one command a step, fed the state with the arm's sample of the same step
(:meth:`RegraspController.observe_arm`: joint efforts, the pivot, the jaws' force). When it
ends, ``identification.identify`` gives the bar; from then on it is the bar file
(``bar_file``: eqs. 3, 11, 18, the limiter, the friction learning), and the regrasp starts
at that state: from the angle the probe left the bar at, and from where the pivot is (the
limiter is built again there, within the goal's travel window). Its time (sim) counts from
there: the probe has its own bound (``swing_timeout_s``). The probe's travel is checked
against the window before it starts. Without ``identify`` nothing of this runs: the
commands are exactly the bar file's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

from swingup_controller import energy_law, grip, identification
from swingup_controller.config import ControllerConfig
from swingup_controller.friction_estimate import FrictionEstimate
from swingup_controller.goal import distance_ahead, in_ellipse
from swingup_controller.grip_ahead import (
    ForceModel,
    bleed_command,
    look_ahead,
    required_command,
    window,
)
from swingup_controller.impact import impact_acceleration, impact_periods, impulse_scale
from swingup_controller.limits import ArmLimiter, envelope
from swingup_controller.outcome import Reason
from swingup_core import arm as arm_model
from swingup_core.bar import (
    BarParams,
    angular_acceleration,
    drive_torque,
    energy,
    goal_energy,
    sign,
    wrap,
)
from swingup_core.friction import Contact, kinetic_torque
from swingup_core.plant import PlantState

#: Largest |measured pitch - goal pitch| accepted at the start, rad.
PITCH_TOLERANCE = 0.01
#: The arm fell short of the commanded pivot acceleration when it realised less than the
#: command's |a| by more than this (m/s^2) plus this fraction of |a|: well above the
#: simulator's tracking error (~1e-3 m/s^2), so a plant that does what it is told never
#: triggers it.
SHORTFALL_ABS = 0.5
SHORTFALL_REL = 0.02
#: Friction work (J) the bar file's nu must predict before the measured nu is trusted: about
#: ten times m g l x 0.2 deg (0.5 mJ), the order of the EKF's angle error at a turning point
#: with 1 deg of theta noise (an estimate of scale, not a measured bound).
FRICTION_MIN_WORK = 0.005
#: The measured nu is bounded to this factor of the bar file's either way: a plant with no
#: friction (sim.friction_enabled false) measures ~0, and BarParams needs nu > 0.
FRICTION_RATIO_BOUND = 20.0
#: Through a lagging gripper on the ideal arm the impact starts once the jaws' modelled
#: kinetic drag is at most this fraction of its drive torque (``RegraspController._released``).
RELEASE_DRAG = 0.25


#: Free-running: periods a command may act beyond its period and the measured lead (the lead
#: is a mean; an answer later than it holds the command that much longer), 1.
FREE_RUNNING_SLACK = 2  # 1 still met the elbow's limit x1.0003 on the graph at 500 Hz
#: Rounding slack of the catch-ahead's ellipse test, rad: far above its arithmetic's
#: (~1e-15), far below the tolerance (5e-3). Only skipping a segment reads it.
CATCH_SLACK = 1e-9


class Phase(IntEnum):
    """Algorithm 1 phases; the values are GripperCommand's phase constants."""

    IDLE = 0
    IMPACT = 1
    SWING = 2
    CATCH = 3
    BRAKE = 4
    DONE = 5
    ABORTED = 6
    PROBE = 7  # the bar identified before the impact (issue 13; beyond Algorithm 1)


ACTIVE = (Phase.PROBE, Phase.IMPACT, Phase.SWING, Phase.CATCH, Phase.BRAKE)


@dataclass(frozen=True)
class RegraspGoal:
    """One regrasp (the goal of action/ExecuteRegrasp); None, NaN or 0 = config default."""

    episode: int
    theta_goal: float
    pitch: float
    gain: float | None = None
    impact: float | None = None
    tolerance: float | None = None
    timeout: float | None = None
    # The arm's line (NaN: unknown, the ideal-arm law): start x and height of the pivot, m,
    # the gripper's length, m, and the absolute x window within the singularity margin, m.
    pivot_x: float = math.nan
    pivot_z: float = math.nan
    gripper_length: float = math.nan
    travel_min: float = math.nan
    travel_max: float = math.nan
    # Identify the bar first (PROBE, module doc); needs gripper_length (the arm's model).
    identify: bool = False

    @property
    def has_arm(self) -> bool:
        """The line is given: all finite and a window of positive width (a ROS goal that
        leaves the fields at their 0.0 default has none)."""
        return (all(math.isfinite(v) for v in (self.pivot_x, self.pivot_z,
                                                self.gripper_length, self.travel_min,
                                                self.travel_max))
                and self.travel_max > self.travel_min)


@dataclass(frozen=True)
class Command:
    """The answer to one state: what the arm and the gripper do during the next step."""

    pivot_acceleration: float  # m/s^2
    normal_force: float  # N, per jaw
    phase: Phase


@dataclass
class Record:
    """What happened in the last regrasp (sim times in s from the impact start)."""

    phase: Phase = Phase.IDLE
    reason: Reason = Reason.NONE  # why it ABORTED (NONE otherwise): classify by this
    text: str = ""  # the same in words, for people
    catch_time: float = math.nan
    energy_error_at_catch: float = math.nan  # J, E - E_d
    peak_pivot_acceleration: float = 0.0  # m/s^2, largest |commanded|
    theta_final: float = math.nan  # rad, when DONE
    theta_dot_final: float = math.nan  # rad/s, when DONE
    steps: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    # arm_limits urdf: the peak predicted |qdot| / velocityLimit and |tau| / effortLimit per
    # joint of the commands sent (empty without the limiter)
    predicted_speed_ratio: tuple[float, ...] = ()
    predicted_effort_ratio: tuple[float, ...] = ()
    # friction_learning: nu measured / the bar file's at the last turning point (NaN: not
    # measured), and whether the swing then planned with it
    nu_ratio_measured: float = math.nan
    nu_learned: bool = False
    peak_swing_force: float = 0.0  # N per jaw, largest force commanded in IMPACT and SWING
    # identify: what the probe found (identification.Identified; None: no probe) and the
    # measured theta it left the bar at (rad), the regrasp's start
    identified: identification.Identified | None = None
    theta_after_probe: float = math.nan


def _default(value: float | None, fallback: float) -> float:
    """None, NaN and 0 mean 'use the configured default' (as in srv/Regrasp)."""
    if value is None or math.isnan(value) or value == 0.0:
        return fallback
    return float(value)


class RegraspController:
    """Algorithm 1 for one bar: arm a goal, then call :meth:`update` once per state."""

    def __init__(self, bar: BarParams, cfg: ControllerConfig,
                 probe: identification.ProbeConfig | None = None) -> None:
        self.bar_configured = bar  # the bar file; ``bar_file`` the identified bar once probed
        self.bar_file = bar  # the bar the regrasp plans with; ``bar``: with the learnt nu
        self.bar = bar
        self.cfg = cfg
        #: The probe's settings (identification.yaml) for goals with ``identify``.
        self.probe_cfg = probe if probe is not None else identification.ProbeConfig()
        self._probe: identification.ProbeRun | None = None
        self._arm_sample: identification.ArmSample | None = None
        # the probe's fit: (Identified, its BarParams) or (None, why it failed); None: not run
        self._found: tuple[Any, Any] | None = None
        #: The probe's fit runs elsewhere (the node's worker thread, :meth:`identify_probe`):
        #: until it is in, each state is answered clamped at rest (PROBE), so the simulator's
        #: watchdog sees commands; False (headless): it runs at once, in the step.
        self.defer_fit = False
        self._fit_held = 0  # steps held clamped after the probe (ProbeConfig.fit_hold_s)
        self.phase = Phase.IDLE
        self.record = Record()
        self._goal: RegraspGoal | None = None
        self._gain = cfg.gain
        self._impact = cfg.impact
        self._tolerance = cfg.tolerance
        self._timeout = cfg.timeout_s
        self._reset_episode_state()
        self._last_key: tuple[int, int] | None = None
        #: Free-running: periods the coming answer will act late (the caller measures it,
        #: ``swingup_controller.latency``); 0 in lockstep.
        self.lead_steps = 0
        self._last_cmd = Command(0.0, 0.0, Phase.IDLE)
        self.limiter: ArmLimiter | None = None
        #: The controller's model of its gripper (``grip_ahead``); inactive: the paper's.
        self.gripper = ForceModel(cfg.gripper_tau_s, cfg.gripper_delay_s,
                                  cfg.control_period_s, cfg.max_normal_force)
        #: The same gripper with its delay rounded *down* to whole periods, when it is not
        #: a whole number of them (4 ms at 125 Hz): the model above rounds it up, which is
        #: late for a falling command (the plant lowers the force up to a period before the
        #: model says), so the grip is also planned through this one (``_planned_force``).
        floor = math.floor(cfg.gripper_delay_s / cfg.control_period_s + 1e-9)
        self._early = (ForceModel(cfg.gripper_tau_s, floor * cfg.control_period_s,
                                  cfg.control_period_s, cfg.max_normal_force)
                       if floor != self.gripper.delay_steps else None)

    def _reset_episode_state(self) -> None:
        self.bar = self.bar_file
        self._friction = (FrictionEstimate(self.bar_file, FRICTION_MIN_WORK)
                          if self.cfg.friction_learning and self.cfg.law == "compensated"
                          else None)
        self._started = False
        self._start_step = -1
        self._t_start = math.nan
        self._t_impact = math.nan
        self._t_catch = math.nan
        self._last_step = -1
        self._observed_step = -1  # the step _learn_friction saw last
        self._limited_step = -1  # the step the limiter saw last
        self._last_t = math.nan
        self._impact_accel = 0.0
        self._impact_periods = 1
        self._force = 0.0
        self._grip = 0.0
        self._bias = self.cfg.energy_bias * 2.0 * self.bar.mgl
        self._decel = self.cfg.brake_decel
        self._clamp_force = self.cfg.max_normal_force
        self._last_velocity = math.nan  # m/s, the pivot's, in the state answered last
        self._reach = math.inf  # |a| the arm realised when it fell short of the command
        # the look-ahead's rollout (grip_ahead.look_ahead) ...
        self._ahead: list[tuple[float, float, float, float]] = []
        self._ahead_t = math.nan  # ... made at this time, s ...
        self._ahead_reach = math.inf  # ... for this shortfall of the arm (_arm_reach)
        # (rollout, [(phi_d, room)] per segment): how far outside the goal ellipse each
        # segment tried was, for that goal (_catch_ahead)
        self._outside: tuple[list, list[tuple[float, float]]] | None = None
        self._phi_d = self._e_goal = math.nan

    # -- commands from outside -----------------------------------------------------------

    @property
    def active(self) -> bool:
        """A regrasp is under way (IMPACT, SWING, CATCH or BRAKE)."""
        return self.phase in ACTIVE

    @property
    def goal(self) -> RegraspGoal | None:
        return self._goal

    def arm(self, goal: RegraspGoal) -> tuple[bool, str]:
        """Lines 2-4: accept a goal; the impact starts with the first state of its episode."""
        if self.active and goal == self._goal:
            # A repeated request (its answer was lost in discovery): the same arming.
            return True, f"already armed for episode {goal.episode}"
        if self.active:
            return False, f"busy: a regrasp is in phase {self.phase.name}"
        values = (goal.theta_goal, goal.pitch)
        if not all(math.isfinite(v) for v in values):
            return False, "theta_goal and pitch must be finite"
        if goal.identify and not (math.isfinite(goal.gripper_length)
                                  and goal.gripper_length > 0.0):
            return False, "identify needs the gripper's length (the arm's model)"
        gain = _default(goal.gain, self.cfg.gain)
        impact = _default(goal.impact, self.cfg.impact)
        tolerance = _default(goal.tolerance, self.cfg.tolerance)
        timeout = _default(goal.timeout, self.cfg.timeout_s)
        for name, value in (("gain", gain), ("impact", impact), ("tolerance", tolerance),
                            ("timeout", timeout)):
            if not math.isfinite(value) or value <= 0.0:
                return False, f"{name} must be a finite number > 0, got {value!r}"
        try:
            limiter = self._make_limiter(goal)
        except ValueError as exc:
            return False, f"the arm's line does not fit: {exc}"
        self._goal = goal
        self.limiter = limiter
        self._gain, self._impact, self._tolerance, self._timeout = gain, impact, tolerance, timeout
        self.bar_file = self.bar_configured  # a last regrasp's identified bar is not this one's
        self._reset_episode_state()
        self.phase = Phase.PROBE if goal.identify else Phase.IMPACT
        self._probe, self._found, self._fit_held = None, None, 0
        self.record = Record(phase=self.phase)
        self._last_key = None  # the state we answered IDLE to gets a fresh answer now
        limits = ("identifying the bar first, " if goal.identify else "") + (
                  "within the arm's limits" if limiter is not None else
                  "ideal arm (no arm line in the goal)" if self.cfg.arm_limits == "urdf"
                  else "ideal arm")
        return True, (f"armed for episode {goal.episode}: theta_goal {goal.theta_goal:.4f} rad, "
                      f"pitch {goal.pitch:.4f} rad, {limits}")

    def _make_limiter(self, goal: RegraspGoal) -> ArmLimiter | None:
        """The arm's limits for this goal (None: ideal arm, see the module doc)."""
        cfg = self.cfg
        if cfg.arm_limits != "urdf" or not goal.has_arm:
            return None
        if not goal.travel_min < goal.pivot_x < goal.travel_max:
            raise ValueError(f"pivot_x {goal.pivot_x:.3f} m is outside the travel "
                             f"{goal.travel_min:.3f}..{goal.travel_max:.3f} m")
        env = envelope(float(goal.gripper_length), self.bar_file.gravity, float(goal.pitch),
                       float(goal.pivot_z), float(goal.travel_min), float(goal.travel_max))
        # The file's bar: the limiter reads m, I, l (never nu; the friction comes per call),
        # and ``bar`` may still hold the last regrasp's measured nu.
        return ArmLimiter(self.bar_file, env, wrap(goal.theta_goal + goal.pitch),
                          cfg.speed_margin, cfg.effort_margin, cfg.brake_decel, cfg.clamp_margin,
                          cfg.max_normal_force, cfg.control_period_s, goal.pivot_x)

    def _limited(self, state: PlantState, a: float, force: float) -> float:
        """``a`` within the arm's limits (identity without a limiter)."""
        lim = self.limiter
        if lim is None or not self._started:
            return a
        friction = (None if state.contact != Contact.SLIP
                    else kinetic_torque(self.bar.nu, force, state.phi_dot))
        return lim.limit(a, state.pivot_velocity, state.phi, state.phi_dot, friction)

    def cancel(self, reason: str = "cancelled") -> bool:
        """Abort a regrasp under way (the bar is then clamped and the arm braked)."""
        if not self.active:
            return False
        self._abort(Reason.CANCELED, f"cancelled: {reason}")
        return True

    # -- the control step ----------------------------------------------------------------

    def update(self, state: PlantState) -> Command:
        """Answer one state; a repeated (episode, step) gets the same command again."""
        key = (int(state.episode), int(state.step))
        if key == self._last_key:
            return self._last_cmd
        self._hold_through_gap(state)
        cmd = self._step(state)
        self._last_key, self._last_cmd = key, cmd
        return cmd

    def _step(self, state: PlantState) -> Command:
        self._reach = self._arm_reach(state)
        if self.active:
            self._supervise(state)
        elif self._goal is not None and state.episode != self._goal.episode:
            self.phase = Phase.IDLE  # a new episode (reset) ends the last one's DONE/ABORTED
        lim, goal = self.limiter, self._goal
        if (lim is not None and self._started and goal is not None
                and state.episode == goal.episode and state.step > self._start_step):
            # The pivot's x, from its velocity, over the periods since (a gap free-running).
            periods = max(1, int(state.step) - self._limited_step)
            lim.observe(state.pivot_velocity, periods)
            lim.horizon = self._horizon()
        self._limited_step = int(state.step)
        if self.phase in (Phase.IMPACT, Phase.SWING) and self._started:
            self._learn_friction(state)
        if self.phase == Phase.PROBE:
            return self._probe_step(state)
        if self.phase == Phase.IMPACT:
            return self._impact_step(state)
        if self.phase == Phase.SWING:
            return self._swing_step(state)
        if self.phase == Phase.CATCH:
            return self._catch_step(state)
        if self.phase == Phase.BRAKE:
            return self._brake_step(state)
        return self._hold(state, self.phase)

    def _horizon(self) -> float:
        """How long the coming command may act before the next one does, s: one period in
        lockstep; free-running, 1 + ``lead_steps`` (the answer acts that late and holds
        until the next one acts), so a stop or a speed cap aimed at the period's end is not
        overshot by a late, held command (a dead-beat -v/dt on a delayed plant rings)."""
        if not self.cfg.free_running:
            return self.cfg.control_period_s
        return self.cfg.control_period_s * (1 + FREE_RUNNING_SLACK + self.lead_steps)

    def _hold_through_gap(self, state: PlantState) -> None:
        """Free-running: the periods skipped since the last answered state ran on the held
        command; the gripper models advance through them with its force (one commit per
        period, as the plant's gripper saw it). Lockstep (or no gap): nothing."""
        last = self._last_key
        if (not self.cfg.free_running or not self._started or last is None
                or last[0] != state.episode):
            return
        for _ in range(int(state.step) - last[1] - 1):
            self._commit(self._last_cmd.normal_force)

    def _arm_reach(self, state: PlantState) -> float:
        """|a| the arm realised over the last period if it fell short of the command, m/s^2
        (inf when it did what it was told, or when there is no previous state to tell).

        Beyond the paper (which assumes the commanded a is realised): an arm whose actuators
        saturate below the command (an acceleration or torque limit the controller's model
        does not know) realises less, and eq. (11)'s bound at the *realised* a can be larger
        than at the commanded one. Seen with a 25 m/s^2 limit: linear slip.
        """
        previous, self._last_velocity = self._last_velocity, float(state.pivot_velocity)
        # update() keeps the key it answered last: the previous state, if this one follows it.
        # Free-running the plant ran on an older command than the last (a late answer): the
        # comparison would see a shortfall that is only the delay.
        if (self._last_key != (state.episode, state.step - 1) or math.isnan(previous)
                or self.cfg.free_running):
            return math.inf
        realised = (state.pivot_velocity - previous) / self.cfg.control_period_s
        asked = abs(self._last_cmd.pivot_acceleration)
        if asked - abs(realised) > SHORTFALL_ABS + SHORTFALL_REL * asked:
            return abs(realised)
        return math.inf

    def _learn_friction(self, state: PlantState) -> None:
        """Feed the energy balance (``friction_estimate``); at a turning point whose measured
        nu departs from the bar file's by more than the band, plan with the measured one.

        The static coefficient gamma is not measured by the balance (the bar slips
        throughout it) and stays the bar file's, raised to nu if needed (gamma >= nu). A
        gamma scaled down with nu was tried: on the limited UR5 the clamp's model then
        could not hold the bar near horizontal at the largest force, so the arm never
        braked (NOT_SETTLED at 170 -> -170 deg with nu x0.5).
        """
        est = self._friction
        if est is None or state.episode != self._goal.episode:
            return
        # The jaws' mean actual force over the period just ended, as the gripper model
        # knows it (the command itself with the paper's gripper): what did the work.
        force = self.gripper.applied if state.step > self._start_step else 0.0
        # Periods since the state observed last (more than one free-running after a gap).
        periods = max(1, int(state.step) - self._observed_step)
        self._observed_step = int(state.step)
        if not est.observe(state.phi, state.phi_dot, state.pivot_velocity, force,
                           periods * self.cfg.control_period_s):
            return
        bound = FRICTION_RATIO_BOUND
        ratio = min(bound, max(1.0 / bound, est.ratio))
        self.record.nu_ratio_measured = ratio
        if abs(ratio - 1.0) <= self.cfg.friction_learning_band:
            self.bar = self.bar_file  # within the band the file's nu stands, exactly
            self.record.nu_learned = False
            return
        file = self.bar_file
        nu = file.nu * ratio
        self.bar = dataclasses.replace(file, nu=nu, gamma=max(nu, file.gamma))
        self.record.nu_learned = True

    def _supervise(self, state: PlantState) -> None:
        """Episode, lost-state, linear-slip and timeout checks of an active regrasp."""
        goal = self._goal
        assert goal is not None
        if not self._started:
            if state.episode != goal.episode:
                return  # a state from before the reset: held until our episode starts
            self._start(state)
            return
        if state.episode != goal.episode:
            self._abort(Reason.LOST_STATE,
                        f"lost state: episode changed {goal.episode} -> {state.episode}")
        elif state.step <= self._last_step or (state.step != self._last_step + 1
                                               and not self.cfg.free_running):
            self._abort(Reason.LOST_STATE,
                        f"lost state: step {self._last_step} followed by {state.step}")
        elif state.t - self._last_t > self.cfg.lost_state_periods * self.cfg.control_period_s:
            self._abort(Reason.LOST_STATE,
                        f"lost state: {state.t - self._last_t:.4f} s since the previous state")
        elif state.linear_slip:
            self._abort(Reason.LINEAR_SLIP, f"linear slip at t = {state.t - self._t_start:.3f} s")
        else:
            self._check_timeout(state)
        self._last_step, self._last_t = int(state.step), float(state.t)

    def _start(self, state: PlantState) -> None:
        goal = self._goal
        assert goal is not None
        self._started = True
        for model in self._gripper_models:  # the plant's reset: held at the max
            model.reset(self.cfg.max_normal_force)
        self._start_step = int(state.step)
        self._t_start = float(state.t)
        # The paper's gripper releases the bar at once: the impact starts now.
        self._t_impact = math.nan if self.gripper.active else self._t_start
        self._last_step, self._last_t = int(state.step), float(state.t)
        if abs(wrap(state.psi - goal.pitch)) > PITCH_TOLERANCE:
            # No code of its own in RegraspOutcome: OTHER (nothing moved yet).
            self._abort(Reason.OTHER,
                        f"pitch mismatch: plant at {state.psi:.4f} rad, goal {goal.pitch:.4f}")
            return
        if self.phase == Phase.PROBE:
            self._begin_probe(state)
            return
        phi_d = wrap(goal.theta_goal + state.psi)
        # Held for whole periods with its impulse kept (impact.impulse_scale): any rate.
        cfg = self.cfg
        self._impact_periods = impact_periods(cfg.impact_duration_s, cfg.control_period_s)
        self._impact_accel = impact_acceleration(self._impact, state.phi, phi_d) * (
            impulse_scale(cfg.impact_duration_s, cfg.control_period_s))
        self._phi_d, self._e_goal = phi_d, goal_energy(self.bar, phi_d)

    def _check_timeout(self, state: PlantState) -> None:
        # Half a period of slack: sim times are sums of periods, not exact multiples.
        slack = 0.5 * self.cfg.control_period_s
        elapsed = state.t - self._t_start
        if self.phase in (Phase.IMPACT, Phase.SWING) and elapsed > self._timeout + slack:
            self._abort(Reason.NO_CATCH, f"timeout: no catch within {self._timeout:.3f} s")
        elif (self.phase in (Phase.CATCH, Phase.BRAKE)
              and state.t - self._t_catch > self.cfg.settle_timeout_s + slack):
            self._abort(Reason.NOT_SETTLED,
                        f"timeout: not at rest {self.cfg.settle_timeout_s:.3f} s after the catch")

    def _abort(self, reason: Reason, text: str) -> None:
        self.phase = Phase.ABORTED
        self.record.phase = Phase.ABORTED
        self.record.reason, self.record.text = reason, text

    # -- phases --------------------------------------------------------------------------

    def _phi_goal(self, state: PlantState) -> float:
        assert self._goal is not None
        return wrap(self._goal.theta_goal + state.psi)

    @property
    def wants_arm_sample(self) -> bool:
        """The next state needs its :class:`~identification.ArmSample` first (PROBE)."""
        return self.phase == Phase.PROBE

    def observe_arm(self, sample: identification.ArmSample) -> None:
        """The arm's sample of the coming state's step (PROBE reads it with the state)."""
        self._arm_sample = sample

    def _begin_probe(self, state: PlantState) -> None:
        """The probe from this state: its direction the side of the travel window with more
        room, refused (TRAVEL) if its budgeted travel does not fit (``identification.budget``;
        a kick may go either way)."""
        goal, cfg, dt = self._goal, self.probe_cfg, self.cfg.control_period_s
        direction = 1.0
        if goal.has_arm:
            ahead, behind = goal.travel_max - goal.pivot_x, goal.pivot_x - goal.travel_min
            direction = 1.0 if ahead >= behind else -1.0
            _, travel = identification.budget(cfg, self.bar_file, dt, state.phi)
            kick = travel - cfg.travel
            if travel > max(ahead, behind) or kick > min(ahead, behind):
                self._abort(Reason.TRAVEL, f"the probe needs {travel:.3f} m of travel, the "
                            f"window has {ahead:.3f} m ahead and {behind:.3f} m behind")
                return
        self._probe = identification.ProbeRun(cfg, self.bar_file, dt, direction)

    def _probe_step(self, state: PlantState) -> Command:
        """One step of the probe: its command, or at its end the identified bar and the
        regrasp's impact from this state (module doc)."""
        if not self._started or self._probe is None:
            return self._hold(state, self.phase)
        if self._probe.done:
            return self._end_probe(state)
        arm = self._arm_sample
        if arm is None or arm.t != state.t:
            self._abort(Reason.LOST_STATE, f"lost state: no arm sample with the state at "
                        f"t = {state.t:.4f} s (the probe needs the joint efforts)")
            return self._hold(state, Phase.ABORTED)
        try:
            command = self._probe.step(identification.ProbeSample.of(state, arm))
        except RuntimeError as exc:  # the swing did not finish
            self._abort(Reason.OTHER, f"probe: {exc}")
            return self._hold(state, Phase.ABORTED)
        if command is None:  # one more step, clamped at rest: the fit (identify_probe) runs
            command = (0.0, self.probe_cfg.clamp_force)  # before the next state is answered
        a, force = command
        self._commit(force)
        self.record.steps += 1
        return Command(a, force, Phase.PROBE)

    @property
    def identifying(self) -> bool:
        """The probe has ended and its fit (:meth:`identify_probe`) has not run yet: it runs
        in the next step, or with ``defer_fit`` on the caller's worker thread (the node's:
        the fit takes seconds, which must not block its executor). Either way the bar is
        then held clamped at rest for ``fit_hold_s`` (longer only if the fit is not in by
        then), so the regrasp's course is the same headless and over the graph."""
        return (self.phase == Phase.PROBE and self._probe is not None and self._probe.done
                and self._found is None)

    def identify_probe(self) -> None:
        """The fit of the probe's log (:func:`fit_probe`), here; idempotent."""
        job = self.fit_job()
        if job is not None:
            self.set_found(fit_probe(*job))

    def fit_job(self) -> tuple[BarParams, float, Any, Any] | None:
        """:func:`fit_probe`'s arguments (for a caller that fits elsewhere: the node, in a
        worker process), or None when there is nothing to fit."""
        if self._found is not None or self._probe is None:
            return None
        return self.bar_file, self._goal.gripper_length, self._probe.data, self.probe_cfg

    def set_found(self, found: tuple[Any, BarParams | str]) -> None:
        """What :func:`fit_probe` returned: (Identified, its bar) or (None, why not)."""
        self._found = found

    def _end_probe(self, state: PlantState) -> Command:
        """The regrasp from here with the identified bar as the bar file (module doc)."""
        if not self.defer_fit:
            self.identify_probe()
        held = self._fit_held < round(self.probe_cfg.fit_hold_s / self.cfg.control_period_s)
        if held or self._found is None:  # the fit's time (fit_hold_s): clamped at rest
            self._fit_held += 1
            a = grip.brake_acceleration(state.pivot_velocity, self.cfg.brake_decel,
                                        self.cfg.control_period_s)
            self._commit(self.probe_cfg.clamp_force)
            return Command(a, self.probe_cfg.clamp_force, Phase.PROBE)
        found, bar = self._found
        arm = self._arm_sample
        if found is None:
            self._abort(Reason.OTHER, bar)
            return self._hold(state, Phase.ABORTED)
        if arm is None or arm.t != state.t:
            self._abort(Reason.LOST_STATE, f"lost state: no arm sample with the state at "
                        f"t = {state.t:.4f} s (the pivot's position after the probe)")
            return self._hold(state, Phase.ABORTED)
        data = self._probe.data
        self.bar_file = bar
        try:  # the arm's limits from where the probe left the pivot, with the identified bar
            limiter = self._make_limiter(dataclasses.replace(self._goal,
                                                             pivot_x=arm.pivot_position))
        except ValueError as exc:
            self._abort(Reason.TRAVEL, f"after the probe: {exc}")
            return self._hold(state, Phase.ABORTED)
        steps = self.record.steps
        self._reset_episode_state()
        self.limiter = limiter
        self.phase = Phase.IMPACT
        self.record = Record(phase=Phase.IMPACT, steps=steps, identified=found,
                             theta_after_probe=data.final_theta)
        self._start(state)
        if self.phase == Phase.ABORTED:
            return self._hold(state, Phase.ABORTED)
        return self._impact_step(state)

    def _impact_step(self, state: PlantState) -> Command:
        """Line 5: a(0) = delta g for Delta t, with the eq. (11) grip so the bar is released.

        Through a lagging gripper the jaws open late (from the reset's clamp), so Delta t
        does not count from the first step (a departure from line 5); from when depends on
        what binds the arm (:meth:`_released`):

        - with the arm's limits (the limiter): from breakaway, the step the modelled actual
          force falls below what holds the bar against the kick (|tau_t| / 2 gamma,
          eq. 6), kicking from the first step. The speed-capped law needs that running
          start: held still until the jaws were open, the 20 ms / 5 ms gripper's first
          paper case no longer finished in the planner's model (timeout; every threshold
          of 0.05 to 0.45 tried), and it does with the kick from the first step;
        - on the ideal arm (no limiter), whose travel only the planner checks: the pivot
          is held still until the jaws' kinetic drag 2 nu f_N (eq. 5) is at most
          :data:`RELEASE_DRAG` of the kick's |tau_t| (eq. 3), and Delta t counts from
          there. A kick on a held bar only spends travel (the bar turns with the
          gripper), and from breakaway to there the drag still brakes the bar: timed from
          breakaway, the kick left the paper's first case at 65 % of the ideal gripper's
          speed, the law made up for it with pivot travel, and the swing needed 0.777 m
          where the arm has 0.745 m (TRAVEL); this way 0.714 m, caught at 0.358 s.
        """
        if not self._started:
            return self._hold(state, Phase.IMPACT)
        if math.isnan(self._t_impact) and self._released(state):
            self._t_impact = float(state.t)
        period = self.cfg.control_period_s
        if state.t - self._t_impact >= (self._impact_periods - 0.5) * period:
            self.phase = Phase.SWING
            return self._swing_step(state)
        if math.isnan(self._t_impact) and self.limiter is None:
            a = 0.0  # the ideal arm waits for the release
        else:
            a = self._limited(state, self._impact_accel, self._force_now())
        return self._command(a, self._swing_grip(state, a), Phase.IMPACT)

    def _released(self, state: PlantState) -> bool:
        """The modelled jaws have let the bar go far enough for Delta t to start
        (:meth:`_impact_step`): below the kick's breakaway force with the arm's limits,
        below :data:`RELEASE_DRAG` of its drive torque in drag on the ideal arm."""
        tau_t = abs(drive_torque(self.bar, state.phi, self._impact_accel))
        if self.limiter is not None:
            return self.gripper.now <= tau_t / (2.0 * self.bar.gamma)
        return self.gripper.now <= RELEASE_DRAG * tau_t / (2.0 * self.bar.nu)

    def _swing_step(self, state: PlantState) -> Command:
        """Lines 6-10: the energy law until the state enters the goal ellipse."""
        assert self._goal is not None
        phi_d = self._phi_goal(state)
        err = wrap(state.theta - self._goal.theta_goal)
        if in_ellipse(phi_d + err, state.phi_dot, phi_d, self.cfg.velocity_weight_s,
                      self._tolerance):
            return self._enter_catch(state, phi_d)
        e_goal = goal_energy(self.bar, phi_d)
        if self.cfg.law == "paper":
            a = energy_law.swing_acceleration(
                self.bar, self._gain, state.phi, state.phi_dot, e_goal, 0.0, False, 1.0,
                self.cfg.accel_limit)
            a = self._limited(state, a, self._force_now())
            force = self._swing_grip(state, a)
        else:
            a, force = self._compensated_step(state, phi_d, e_goal)
        if self._ahead and self._catch_ahead(state.t, phi_d):
            # Line 11 ahead of the gripper: the clamp lands as the bar reaches the goal.
            return self._enter_catch(state, phi_d)
        return self._command(a, force, Phase.SWING)

    def _compensated_step(self, state: PlantState, phi_d: float,
                          e_goal: float) -> tuple[float, float]:
        """Eq. (18) aimed at E* with one-sided friction compensation and the bleed: the
        acceleration and the force."""
        cfg = self.cfg
        dist = distance_ahead(state.phi, state.phi_dot, phi_d)
        target = energy_law.target_energy(e_goal, self._bias, dist, cfg.bleed_window_rad)
        bleed = 0.0
        model = self.gripper
        if dist <= cfg.bleed_window_rad:
            excess = energy(self.bar, state.phi, state.phi_dot) - e_goal
            bleed = (bleed_command(model, excess, dist, abs(state.phi_dot), self.bar.nu,
                                   cfg.max_normal_force) if model.active else
                     min(energy_law.bleed_force(excess, dist, self.bar.nu),
                         cfg.max_normal_force))
        if model.active:
            # The friction to cancel is the jaws' actual force (grip_ahead), not the command.
            actual = self.gripper.during()
            a = energy_law.swing_acceleration(
                self.bar, self._gain, state.phi, state.phi_dot, target,
                max(0.0, actual - bleed), True, cfg.compensation_cos_min, cfg.accel_limit)
            a = self._limited(state, a, actual)
            self._grip = self._planned_force(state, a)
            self._force = max(self._grip, bleed)
            return a, self._force
        grip_force = self._grip
        for _ in range(2):  # the grip force depends on a, a on the force to compensate
            a = energy_law.swing_acceleration(
                self.bar, self._gain, state.phi, state.phi_dot, target,
                max(0.0, grip_force - bleed), True, cfg.compensation_cos_min, cfg.accel_limit)
            grip_force = self._grip = self._swing_force(state, a, bleed, iterations=1)
        if self.limiter is not None:  # the arm's limits, then eq. (11) for what is sent
            limited = self._limited(state, a, max(grip_force, bleed))
            if limited != a:
                a = limited
                grip_force = self._grip = self._swing_force(state, a, bleed, iterations=1)
        self._force = max(grip_force, bleed)
        return a, self._force

    def _swing_force(self, state: PlantState, a: float, floor: float = 0.0,
                     iterations: int = 2) -> float:
        cfg = self.cfg
        force = grip.swing_force(self.bar, state.phi, state.phi_dot, a, cfg.physical_slip,
                                 cfg.grip_margin, self._grip, cfg.max_normal_force, floor,
                                 iterations)
        if abs(a) > self._reach:  # the arm fell short last period: cover both ends of
            # [what it realised, what is asked] (the bound is convex in a: its norm is of an
            # affine function of a)
            force = max(force, grip.swing_force(
                self.bar, state.phi, state.phi_dot, math.copysign(self._reach, a),
                cfg.physical_slip, cfg.grip_margin, force, cfg.max_normal_force, floor,
                iterations))
        if self.limiter is None:
            return force
        # With the arm's limits the command often rides a speed cap where the grip reaction
        # m (a_COM - g) is small and changes fast within the period: eq. (11) is also
        # evaluated at the state predicted for the period's end, and the larger force held.
        dt = cfg.control_period_s
        tau = kinetic_torque(self.bar.nu, max(force, floor), state.phi_dot)
        phi_ddot = angular_acceleration(self.bar, state.phi, a, tau)
        end = grip.swing_force(self.bar, state.phi + state.phi_dot * dt,
                               state.phi_dot + phi_ddot * dt, a, cfg.physical_slip,
                               cfg.grip_margin, force, cfg.max_normal_force, floor, 1)
        return max(force, end)

    def _swing_grip(self, state: PlantState, a: float) -> float:
        """Line 9's force for acceleration ``a``: eq. (11) now (the paper's gripper), or
        planned ahead of the gripper's lag and delay (``grip_ahead``)."""
        force = (self._planned_force(state, a) if self.gripper.active
                 else self._swing_force(state, a))
        self._grip = self._force = force
        return force

    def _force_now(self) -> float:
        """The force the jaws press in the coming period, as the controller knows it: the
        last command (the paper's gripper) or its gripper model's."""
        return self.gripper.during() if self.gripper.active else self._grip

    def _planned_force(self, state: PlantState, a: float) -> float:
        """The command that keeps the actual force above eq. (11) through the gripper's lag
        and delay, for the controller's own coming accelerations (``grip_ahead``), N.

        The look-ahead is rolled out once per sample step (``window``'s stride of control
        periods) and read shifted by its age in between: its samples are that far apart
        anyway, and a rollout every period cost the controller ~7x the paper's gripper's
        step. It is rolled out afresh whenever the arm's shortfall (``_arm_reach``)
        changes, so a plant that stops doing what it is told is planned for at once."""
        cfg, model = self.cfg, self.gripper
        period = cfg.control_period_s
        stride, samples, _ = window(model)
        age = round((state.t - self._ahead_t) / period) if self._ahead else stride
        if age >= stride or age < 0 or self._ahead_reach != self._reach:
            self._look_ahead(state, a, stride, samples)
            age = 0
        command = 0.0
        for m in self._gripper_models:
            at = m.delay_steps // stride
            bounds = [row[3] for row in self._ahead[at:]]
            lead = age * period + m.delay - at * stride * period
            command = max(command, required_command(m, bounds, stride * period, lead))
        return min(command, cfg.max_normal_force)

    def _look_ahead(self, state: PlantState, a: float, stride: int, samples: int) -> None:
        """Roll the bar forward from ``state`` under ``a`` now and the accelerations to come
        (``grip_ahead.look_ahead``), and keep the rollout with its time."""
        cfg, lim = self.cfg, self.limiter
        force = self.gripper.during()
        # The impact as _impact_step runs it: whole periods (impact.impact_periods).
        impact_left = ((self._impact_periods - 0.5) * cfg.control_period_s
                       - (state.t - self._t_impact)) if math.isfinite(self._t_impact) else math.inf

        def accel(t: float, phi: float, phi_dot: float, x: float, v: float) -> float:
            if t == 0.0:
                return a
            return self._predicted_accel(t < impact_left, phi, phi_dot, x, v, force)

        self._ahead = look_ahead(
            self.bar, state.phi, state.phi_dot, lim.x if lim is not None else 0.0,
            state.pivot_velocity, accel, force, stride * cfg.control_period_s, samples,
            cfg.physical_slip, cfg.grip_margin, cfg.max_normal_force, self._reach)
        self._ahead_t, self._ahead_reach = float(state.t), self._reach

    def _predicted_accel(self, impact: bool, phi: float, phi_dot: float, x: float, v: float,
                         force: float) -> float:
        """The acceleration the controller would command in that state (the impact, or the
        law of this regrasp), through the arm's limits at that pivot position, m/s^2."""
        cfg = self.cfg
        if impact and self.phase == Phase.IMPACT:
            a = self._impact_accel
        elif cfg.law == "paper":
            a = energy_law.swing_acceleration(self.bar, self._gain, phi, phi_dot, self._e_goal,
                                              0.0, False, 1.0, cfg.accel_limit)
        else:
            dist = distance_ahead(phi, phi_dot, self._phi_d)
            target = energy_law.target_energy(self._e_goal, self._bias, dist,
                                              cfg.bleed_window_rad)
            a = energy_law.swing_acceleration(self.bar, self._gain, phi, phi_dot, target,
                                              force, True, cfg.compensation_cos_min,
                                              cfg.accel_limit)
        lim = self.limiter
        if lim is not None:
            a = lim.project(a, x, v, phi, phi_dot, kinetic_torque(self.bar.nu, force, phi_dot))
        return a

    def _catch_ahead(self, t: float, phi_d: float) -> bool:
        """The rolled-forward state enters the goal ellipse within the gripper's response
        d + tau (between two samples: the segment's closest point)."""
        cfg, model, rows = self.cfg, self.gripper, self._ahead
        stride, period = window(model)[0], cfg.control_period_s
        # the rollout's samples count from its own time (_planned_force): d + tau from t
        reach = model.delay + model.tau + (t - self._ahead_t)
        lead = math.ceil(reach / (stride * period) - 1e-9)
        w, eps = cfg.velocity_weight_s, self._tolerance
        eps2 = eps * eps
        # A segment found outside by ``room`` rad at a goal phi_ref is not tried again while
        # the goal has moved by less (phi_d follows the measured pitch, which jitters by
        # ~1e-15 rad): the distance to a segment is 1-Lipschitz in a shift of the goal
        # along phi, so it is still outside, and the answer is the test's (CATCH_SLACK
        # covers the test's rounding). The reach grows by a period a step, so each step
        # adds at most one segment to try.
        known = self._outside
        if known is None or known[0] is not rows:
            known = self._outside = (rows, [])
        clear = known[1]
        for k in range(min(lead, len(rows) - 1)):
            if k < len(clear):
                ref, room = clear[k]
                if room > abs(phi_d - ref) + CATCH_SLACK:
                    continue
            (p0, v0, _, _), (p1, v1, _, _) = rows[k], rows[k + 1]
            e0, de = wrap(p0 - phi_d), wrap(p1 - p0)
            w0, dw = w * v0, w * (v1 - v0)
            span = de * de + dw * dw
            s = min(1.0, max(0.0, -(e0 * de + w0 * dw) / span)) if span > 0.0 else 0.0
            e, ww = e0 + s * de, w0 + s * dw
            d2 = e * e + ww * ww
            if d2 <= eps2:
                return True
            entry = (phi_d, math.sqrt(d2) - eps)
            if k < len(clear):
                clear[k] = entry
            else:
                clear.append(entry)
        return False

    def _enter_catch(self, state: PlantState, phi_d: float) -> Command:
        self.phase = Phase.CATCH
        self._t_catch = float(state.t)
        self.record.catch_time = self._t_catch - self._t_start
        self.record.energy_error_at_catch = (
            energy(self.bar, state.phi, state.phi_dot) - goal_energy(self.bar, phi_d))
        self._plan_brake(state.phi, state.pivot_velocity)
        return self._catch_step(state)

    def _plan_brake(self, phi: float, velocity: float) -> None:
        """The brake's acceleration and the clamp force that holds the bar through it."""
        cfg = self.cfg
        decel = grip.brake_limit(self.bar, phi, velocity, cfg.brake_decel, cfg.clamp_margin,
                                 cfg.max_normal_force)
        self._decel = decel
        self._clamp_force = grip.clamp_force(
            self.bar, phi, (0.0, -sign(velocity) * decel), cfg.clamp_margin,
            cfg.physical_slip, cfg.max_normal_force)

    def _stuck(self, state: PlantState) -> bool:
        return state.contact != Contact.SLIP and abs(state.theta_dot) <= self.cfg.stick_velocity

    def _escaped(self, state: PlantState) -> bool:
        assert self._goal is not None
        error = abs(wrap(state.theta - self._goal.theta_goal))
        return error > self.cfg.escape_tolerance

    def _catch_step(self, state: PlantState) -> Command:
        """Line 11: clamp with f_N > |tau_t|/gamma, pivot velocity held until the bar sticks."""
        if self._escaped(state):
            self._abort(Reason.CLAMP_LOST,
                        f"the clamp lost the bar: {math.degrees(state.theta):.2f} deg, goal "
                        f"{math.degrees(self._goal.theta_goal):.2f} deg")
            return self._hold(state, Phase.ABORTED)
        if self._stuck(state):
            self.phase = Phase.BRAKE
            return self._brake_step(state)
        a = self._limited(state, 0.0, self._clamp_force)
        return self._command(a, self._clamp_force, Phase.CATCH)

    def _brake_step(self, state: PlantState) -> Command:
        """Line 12: stop the arm within the deceleration limit while clamped."""
        if self._escaped(state):
            self._abort(Reason.CLAMP_LOST,
                        f"the bar slipped during the brake: {math.degrees(state.theta):.2f} deg")
            return self._hold(state, Phase.ABORTED)
        if abs(state.pivot_velocity) <= self.cfg.rest_velocity and self._stuck(state):
            self.phase = Phase.DONE
            self.record.phase = Phase.DONE
            self.record.theta_final = float(state.theta)
            self.record.theta_dot_final = float(state.theta_dot)
            return self._hold(state, Phase.DONE)
        a = grip.brake_acceleration(state.pivot_velocity, self._decel, self._horizon())
        a = self._limited(state, a, self._clamp_force)
        return self._command(a, self._clamp_force, Phase.BRAKE)

    def _hold(self, state: PlantState, phase: Phase) -> Command:
        """IDLE/DONE/ABORTED (and IMPACT before its episode): clamp and brake the pivot."""
        v = state.pivot_velocity
        # At rest: clamp against gravity only; the residual (<= rest_velocity / period) is
        # still braked, well within the clamp's margin.
        self._plan_brake(state.phi, 0.0 if abs(v) <= self.cfg.rest_velocity else v)
        a = grip.brake_acceleration(v, self._decel, self._horizon())
        if phase != Phase.IDLE and self._goal is not None and state.episode == self._goal.episode:
            a = self._limited(state, a, self._clamp_force)
        self._commit(self._clamp_force)
        return Command(a, self._clamp_force, phase)

    @property
    def _gripper_models(self) -> tuple[ForceModel, ...]:
        return (self.gripper,) if self._early is None else (self.gripper, self._early)

    def _commit(self, force: float) -> None:
        for model in self._gripper_models:
            model.commit(force)

    def _command(self, a: float, force: float, phase: Phase) -> Command:
        self._commit(force)
        if phase in (Phase.IMPACT, Phase.SWING):
            self.record.peak_swing_force = max(self.record.peak_swing_force, force)
        lim = self.limiter
        if lim is not None:
            self.record.predicted_speed_ratio = tuple(lim.peak_speed)
            self.record.predicted_effort_ratio = tuple(lim.peak_effort)
        self.record.steps += 1
        peak = self.record.peak_pivot_acceleration
        self.record.peak_pivot_acceleration = max(peak, abs(a))
        return Command(a, force, phase)


def warm_fit() -> None:
    """Load what :func:`fit_probe` needs once per process: the UR5's model (Pinocchio's
    URDF parse, ~1 s of CPU the first time; later arms reuse it). The node runs this in
    its fit worker at start, so the first regrasp's fit costs only the fit (~0.2 s)."""
    arm_model.build_arm(BarParams())


def fit_probe(nominal: BarParams, gripper_length: float, data: Any,
              cfg: Any) -> tuple[Any, BarParams | str]:
    """The fit of the probe's log (``identification.identify``): (the Identified, its
    BarParams), or (None, why not). Pure computation on picklable arguments, so the node
    runs it in a worker process: on a thread of its own process it held the GIL for
    seconds and starved the lockstep answers (the simulator's watchdog safe-stopped)."""
    try:
        found = identification.identify(arm_model.build_arm(nominal, gripper_length), data,
                                        cfg, nominal)
        return found, found.bar_params(nominal)
    except ValueError as exc:
        return None, f"probe: {exc}"
    except Exception as exc:
        # Any other failure ends the probe too: uncaught, it would leave the regrasp held
        # in PROBE for good.
        return None, f"probe: {type(exc).__name__}: {exc}"
