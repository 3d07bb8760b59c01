"""Headless simulator of the planar UR5 swinging the pinched bar (pure library, no rclpy).

One :class:`Simulator` holds the Pinocchio model of :mod:`swingup_core.arm` (3 arm joints +
the passive bar joint) and advances it one control period per :meth:`Simulator.step`, in
fixed physics substeps. Inputs per control period (held constant over it): the horizontal
pivot acceleration ``a`` (the paper's eq. 3 input) and the per-jaw normal force ``f_N``.

Arm: an ideal computed-torque plant. Each substep the commanded pivot motion (horizontal
acceleration ``a``, vertical acceleration 0 and pitch acceleration 0, Section III-A, plus
PD corrections of the pivot height and pitch against integration drift) is mapped to arm
joint accelerations through the 3x3 planar pivot Jacobian (rows x, z, pitch):
``J qdd_arm = xdd_des - Jdot qd``. The bar row then gives the bar's acceleration from the
friction torque, the joint torques come from RNEA on the full model with that acceleration,
and ABA with those torques (and the friction torque on the bar joint) is the forward
dynamics that is integrated.

Forward dynamics, and where the substep departs from the text above for speed (same
physics, measured: issue 14). Where no arm torque saturates, ABA of RNEA's torques is the
inverse of RNEA (both evaluate ``M(q) qdd + h(q, qd) = tau`` of the same model), so it
returns the commanded accelerations up to round-off; the substep then integrates those
directly and calls ``pin.aba`` only in a substep whose torques were clipped (below), where
the motion differs from the command. ``Simulator(..., always_aba=True)`` evaluates ABA in
every substep; test_sim_dynamics runs both on the same saturating run: ABA agrees with the
commanded accelerations to 1e-13 relative where nothing saturated, and the two
simulators' states to 1e-9. The pivot's Jacobian and ``Jdot qd`` (rows x, z, pitch) are
:func:`swingup_core.arm.pivot_jacobian`, closed form for the three parallel axes from the
model's link lengths (test_sim_arm checks it against Pinocchio's frame Jacobian and its
time variation), and the position update ``pin.integrate`` is ``q + dq`` when every joint
is 1-DoF with nq == nv (revolute, checked at construction; otherwise ``pin.integrate``).

Arm limits (``limits``). ``urdf`` (the default), the UR5 as the real robot enforces its
URDF limits: the three arm torques are clipped to ``torque_limit_scale`` x the URDF
``effortLimit`` before ABA (1.0 = the UR5's; 0 = no torque limit), so a demand beyond the
motors' makes the pivot fall short of the commanded motion (and the PD terms then fight
the resulting height and pitch errors). The friction state and the grip reaction of such a
substep are still evaluated for the commanded motion (the bar row above); ABA integrates
the bar under the clipped torques, and the next substep sees the realised motion. And a
joint whose |velocity| passes its URDF ``velocityLimit`` at the end of any substep triggers
a *protective stop*, as on the robot: :attr:`Simulator.fault` records the joint, its speed
and the limit (:class:`Fault`), and the simulator enters its safe state (below) within
that same control period, braking under the same torque limits. ``none`` is the paper's
ideal arm (Section III-A): the exact computed-torque plant, no saturation, no stop
(``torque_limit_scale`` is ignored); peak torques and velocities are still *reported*
against the URDF limits (:class:`RunStats`).

Bar row. With the pivot's classical acceleration (ax, az) and the gripper's angular
acceleration psi_ddot, the bar obeys ``I_p theta_ddot = tau_t + tau`` with the drive torque
``tau_t = m l (sin phi (g + az) - cos phi ax) - I_p psi_ddot`` and I_p = I + m l^2; for
az = psi_ddot = 0 this is eq. (3) exactly (and ``tau_t`` is Karnopp's net torque, eq. 6,
with the gravity sign of eq. 3, see :func:`swingup_core.bar.drive_torque`). Since the arm
realises (ax, az, psi_ddot) exactly, this is the bar row of ``M qdd + h = tau`` of the full
model; the tests check it against RNEA. Friction is :mod:`swingup_core.friction`.

Integrator: leapfrog (Stoermer-Verlet, kick-drift) with the positions kept half a substep
ahead of the velocities, ``v += dt * qdd(q_half, v); q_half = integrate(q_half, dt * v)``,
i.e. semi-implicit Euler on a staggered grid, one dynamics evaluation per substep (the
positions are re-synchronised with the velocities only for the published state). It is
second order and symplectic for the bar on a still pivot, so eq. (12)'s energy shows no
drift, only an O((omega dt)^2) ripple; plain semi-implicit Euler would ripple at
O(omega dt) ~ 5e-4 relative at 0.1 ms.

Friction (:mod:`swingup_core.friction`): each substep the jaws' torque comes from the bar's
relative velocity and ``tau_t`` (Karnopp's band, eqs. 4-7); a held bar gets exactly
``-tau_t`` and zero relative velocity. A slipping step whose end velocity has the friction's
sign (the jaws would have reversed the bar) is resolved inside the step
(:func:`~swingup_core.friction.stop_at_zero`): the bar stops at the crossing and is held or
breaks away the drive's way. So ``tau * theta_dot <= 0`` (eq. 8) holds after every substep.

Linear slip, eqs. (9)-(11): every substep the force the grip transmits to the bar is
``m (a_COM - g)`` (physical; the paper's eq. 10 ``m a_COM`` with ``physical_reaction:
false``), a_COM from eq. (9) with the pivot's full acceleration. Each substep's value is
compared with the jaws' capacity 2 mu f_N at that substep's *actual* force (two jaws, the
paper's eq. 11 has mu f_N; :attr:`RunStats.min_grip_ratio` is the closest it came). A
control step in which it exceeds the capacity is flagged ``linear_slip`` and counted; the
bar sliding along its length is not modelled, so a flagged run is invalid
from that step on (the controller aborts on it).

Published state (:class:`SimState`, one per control step): positions re-synchronised with
the velocities; ``pivot_acceleration`` is the *realised* mean over the period,
``(v_x(end) - v_x(start)) / control_dt``, ``pivot_reaction`` the period's largest grip
force, ``friction_torque``, ``holding_torque`` (= |tau_t|) and ``contact`` those of the last
substep.

Gripper (``gripper``, :mod:`swingup_sim.gripper`): the commanded force goes through an
actuator stepped per physics substep (transport delay, first-order lag, force-rate limit,
range [gripper_min_force, max_normal_force]); ``gripper: ideal`` is the paper's instant
force. ``normal_force`` in the state is the actual force, ``normal_force_command`` the
command. A reset puts the actuator at rest at ``max_normal_force`` (the bar held).

Safe state (:meth:`Simulator.safe_stop`, or a protective stop): the sim itself commands the
clamp at ``max_normal_force`` (through the gripper, which reaches it at its own pace) and
brakes the pivot's horizontal motion at ``brake_deceleration`` (harder if needed to stop
inside the workspace) until the arm is at rest, ignoring the commands;
:meth:`Simulator.reset` leaves it. Workspace: a step that brings the wrist within
``singularity_margin`` of a singular boundary raises :class:`WorkspaceError` (and sets
:attr:`Simulator.fault`), and the simulator refuses to step until a reset.

Departures from the paper, and why: eq. (6)'s gravity sign follows eq. (3) (see
:func:`swingup_core.bar.drive_torque`); eq. (7)'s band torque is replaced by the dissipative
hold/breakaway rule (see :mod:`swingup_core.friction`); the grip reaction includes gravity by
default and the linear capacity counts both jaws (above); the paper's ideal pivot (exactly
horizontal, constant pitch, any acceleration) is realised by the arm only with
``limits: none``, up to the PD-corrected integration drift (about 1e-6 m in height, 1e-13
rad in pitch on a 100 m/s^2 profile). By default the arm is the UR5 with its URDF limits
(above): the paper's first case needs 1.41x the shoulder's effort limit and 3.11x the
elbow's velocity limit on the ideal arm, so the limited arm stops it (protective stop)
unless the controller keeps within the limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from swingup_core import arm as arm_model
from swingup_core.bar import BarParams, energy, goal_energy, wrap
from swingup_core.friction import (
    Contact,
    joint_friction,
    kinetic_torque,
    linear_capacity,
    stop_at_zero,
)
from swingup_core.params import doc, require_non_negative, require_positive, shipped
from swingup_core.plant import PlantState
from swingup_sim.gripper import MODES as GRIPPER_MODES
from swingup_sim.gripper import Gripper

#: Contact.SLIP as a module constant for the substep: an Enum member lookup costs about
#: 0.35 us on Python 3.11 (its members are descriptors), twice per substep.
_SLIP = Contact.SLIP
#: Velocity (m/s, rad/s) below which the arm and the bar count as at rest.
REST_SPEED = 1e-6
#: ``SimConfig.limits`` values: the UR5's URDF limits enforced, or the paper's ideal arm.
LIMITS = ("urdf", "none")


class WorkspaceError(RuntimeError):
    """The pivot reached the margin of the arm's workspace; the episode cannot continue."""


@dataclass(frozen=True)
class Fault:
    """What stopped an episode (:attr:`Simulator.fault`).

    ``kind``: ``protective_stop`` (``joint`` passed its URDF velocity limit: ``value`` its
    speed and ``limit`` the limit, rad/s) or ``workspace`` (the pivot reached the margin of
    the arm's reach: ``joint`` is "", ``value`` the pivot's x and ``limit`` the end of the
    travel it passed, m). ``text``: the reason in words, naming all of them.
    """

    kind: str
    joint: str
    value: float
    limit: float
    text: str


@dataclass(frozen=True)
@shipped("sim.yaml", "sim.")
class SimConfig:
    """Simulator settings (SI units). Loaded from ``config/sim.yaml`` under ``sim.``."""

    physics_dt: float = doc("physics substep, s")
    control_dt: float = doc("control period (one step), s; a multiple of physics_dt")
    karnopp_epsilon: float = doc(
        "half-width of Karnopp's stick band |theta_dot| <= epsilon, rad/s")
    friction_enabled: bool = doc(
        "kinetic torsional friction while the bar slips (eq. 5); false = none (the paper's "
        "eq. 15 assumption), the jaws still hold and clamp it (static friction, eq. 4)")
    physical_reaction: bool = doc(
        "linear slip checks m (a_COM - g) (true) or the paper's eq. (10) m a_COM (false)")
    gripper_length: float = doc("tool0 to the pivot (jaw centre) along the gripper axis, m")
    auto_pivot: bool = doc(
        "start the pivot farthest from the singular reach, arm.default_pivot (true), or at "
        "pivot_x/pivot_z (false)")
    pivot_x: float = doc("initial pivot x when auto_pivot is false, m")
    pivot_z: float = doc("initial pivot z when auto_pivot is false, m")
    kp_vertical: float = doc("PD stiffness on the pivot height error, 1/s^2")
    kd_vertical: float = doc("PD damping on the pivot vertical velocity, 1/s")
    kp_pitch: float = doc("PD stiffness on the gripper pitch error, 1/s^2")
    kd_pitch: float = doc("PD damping on the gripper pitch rate, 1/s")
    brake_deceleration: float = doc(
        "safe state: horizontal pivot deceleration used to bring the arm to rest, m/s^2")
    max_normal_force: float = doc(
        "largest per-jaw normal force the gripper applies (commands are clipped), N")
    gripper: str = doc(
        "gripper model: 'lag' (an actuator: transport delay, first-order lag, force-rate "
        "limit, force range; swingup_sim.gripper) or 'ideal' (the paper's instant force)")
    gripper_tau_s: float = doc("gripper 'lag': time constant of the force response, s")
    gripper_delay_s: float = doc(
        "gripper 'lag': transport delay of the force command, a whole number of physics "
        "substeps, s")
    gripper_rate_limit: float = doc(
        "gripper 'lag': largest rate of change of the per-jaw force (0 = none), N/s")
    gripper_min_force: float = doc(
        "smallest per-jaw normal force the gripper applies (commands are clipped), N")
    singularity_margin: float = doc(
        "closest the wrist may come to a singular boundary of its reach, m")
    limits: str = doc(
        "arm limits: 'urdf' (the UR5's: torques saturate at torque_limit_scale x the URDF "
        "effortLimit, a joint past its URDF velocityLimit triggers a protective stop) or "
        "'none' (the paper's ideal arm: no saturation, no stop)")
    torque_limit_scale: float = doc(
        "with limits 'urdf': arm joint torques are clipped to this fraction of the URDF "
        "effortLimit before the forward dynamics (1 = the UR5's; 0 = no torque limit); "
        "ignored with limits 'none', 1")

    def __post_init__(self) -> None:
        if self.limits not in LIMITS:
            raise ValueError(f"limits must be one of {', '.join(LIMITS)} ('urdf': the UR5's "
                             f"URDF limits, 'none': the ideal arm), got {self.limits!r}")
        require_positive(
            self, "physics_dt", "control_dt", "brake_deceleration", "max_normal_force"
        )
        require_non_negative(
            self, "karnopp_epsilon", "gripper_length", "kp_vertical", "kd_vertical",
            "kp_pitch", "kd_pitch", "singularity_margin", "torque_limit_scale",
            "gripper_tau_s", "gripper_delay_s", "gripper_rate_limit", "gripper_min_force",
        )
        if self.gripper not in GRIPPER_MODES:
            raise ValueError(f"gripper must be one of {', '.join(GRIPPER_MODES)} ('lag': the "
                             f"actuator model, 'ideal': the paper's instant force), got "
                             f"{self.gripper!r}")
        if self.gripper_min_force > self.max_normal_force:
            raise ValueError(f"gripper_min_force ({self.gripper_min_force}) must be <= "
                             f"max_normal_force ({self.max_normal_force})")
        delay = self.gripper_delay_s / self.physics_dt
        if abs(delay - round(delay)) > 1e-6 * max(1.0, delay):
            raise ValueError(f"gripper_delay_s ({self.gripper_delay_s}) must be a whole number "
                             f"of physics substeps of {self.physics_dt} s")
        if not (math.isfinite(self.pivot_x) and math.isfinite(self.pivot_z)):
            raise ValueError("pivot_x and pivot_z must be finite")
        ratio = self.control_dt / self.physics_dt
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ValueError(
                f"control_dt ({self.control_dt}) must be a whole multiple of physics_dt "
                f"({self.physics_dt})"
            )

    @property
    def substeps(self) -> int:
        """Physics substeps per control period."""
        return round(self.control_dt / self.physics_dt)

    def make_gripper(self) -> Gripper:
        """The gripper these settings describe, stepped per physics substep."""
        return Gripper(self.gripper, self.gripper_tau_s,
                       round(self.gripper_delay_s / self.physics_dt), self.gripper_rate_limit,
                       self.gripper_min_force, self.max_normal_force, self.physics_dt)


@dataclass(slots=True)
class SimState:
    """Snapshot after a control step: every ObjectState field, then the joint state.

    A new object every step, to be treated as read-only (not frozen only because a frozen
    dataclass of this size costs ten times more to build, once per control step).
    """

    step: int
    episode: int
    t: float  # s, sim time
    theta: float  # rad, (-pi, pi]
    theta_dot: float  # rad/s
    phi: float  # rad, (-pi, pi]
    phi_dot: float  # rad/s
    psi: float  # rad
    theta_goal: float  # rad (NaN: none)
    energy: float  # J, eq. (12)
    energy_goal: float  # J (NaN: no goal)
    contact: Contact
    friction_torque: float  # N m, both jaws
    holding_torque: float  # N m, |tau_t|
    normal_force: float  # N per jaw, actual (the gripper's output at the period's end)
    pivot_position: float  # m, world x
    pivot_velocity: float  # m/s
    pivot_acceleration: float  # m/s^2, realised: mean over the control period
    pivot_reaction: float  # N, largest over the control period
    linear_slip: bool
    linear_slip_count: int
    joint_positions: tuple[float, ...] = ()  # rad: 3 arm joints, then the bar joint (theta)
    joint_velocities: tuple[float, ...] = ()  # rad/s
    joint_efforts: tuple[float, ...] = ()  # N m: arm torques, then the bar friction torque
    pivot_height: float = 0.0  # m, world z
    safe_stop: bool = False
    normal_force_command: float = 0.0  # N per jaw, commanded (clipped to the gripper's range)

    def plant_state(self) -> PlantState:
        """What Algorithm 1 reads of this state (the adapter to the controller's type)."""
        return PlantState(self.episode, self.step, self.t, self.theta, self.theta_dot,
                          self.phi, self.phi_dot, self.psi, self.pivot_velocity, self.contact,
                          self.linear_slip)


@dataclass(frozen=True)
class RunStats:
    """Statistics since the last reset: peaks against the URDF limits, slip events."""

    effort_limit: np.ndarray  # (3,) URDF effortLimit of the arm joints, N m
    velocity_limit: np.ndarray  # (3,) URDF velocityLimit, rad/s
    peak_torque: np.ndarray  # (3,) peak |joint torque| over all substeps, N m
    peak_velocity: np.ndarray  # (3,) peak |joint velocity| over all substeps, rad/s
    linear_slip_events: int  # onsets of linear slip (a run of slipping steps counts once)
    linear_slip_steps: int  # control steps with linear slip (ObjectState.linear_slip_count)
    peak_pivot_reaction: float  # N
    min_singularity_margin: float  # m, closest approach of the wrist to a singular boundary
    # min over the substeps of the jaws' linear capacity 2 mu f_N (actual force) / the grip
    # reaction: linear slip iff < 1; the controller's eq. (11) sizing mu f_N is half of it
    min_grip_ratio: float = math.inf

    @property
    def torque_ratio(self) -> np.ndarray:
        """Peak |joint torque| / effortLimit per arm joint."""
        return self.peak_torque / self.effort_limit

    @property
    def speed_ratio(self) -> np.ndarray:
        """Peak |joint velocity| / velocityLimit per arm joint."""
        return self.peak_velocity / self.velocity_limit

    @property
    def peak_speed_ratio(self) -> float:
        """The largest :attr:`speed_ratio` of the arm joints (1.0: at the velocity limit)."""
        return float(np.max(self.speed_ratio))

    @property
    def peak_effort_ratio(self) -> float:
        """The largest :attr:`torque_ratio` of the arm joints (1.0: at the effort limit)."""
        return float(np.max(self.torque_ratio))

    @property
    def limiting_joint(self) -> str:
        """The arm joint (a name of ``swingup_core.arm.ARM_JOINTS``) closest to, or furthest
        past, one of its limits: the one with the largest of its speed and effort ratios
        (a tie: the first in ARM_JOINTS order, e.g. before any motion)."""
        ratios = np.maximum(self.speed_ratio, self.torque_ratio)
        return arm_model.ARM_JOINTS[int(np.argmax(ratios))]


class Simulator:
    """The arm + bar; ``reset`` then ``step`` once per control period (see module doc)."""

    def __init__(self, bar: BarParams, cfg: SimConfig | None = None,
                 first_episode: int = 1, always_aba: bool = False) -> None:
        """``first_episode``: the number the first :meth:`reset` gives its episode.

        ``always_aba``: evaluate the forward dynamics (``pin.aba``) in every substep, also
        where nothing saturates and it would return the commanded accelerations (module
        doc, "Forward dynamics"); the tests run both paths to show they agree.
        """
        self.bar = bar
        self.cfg = cfg if cfg is not None else SimConfig()
        self.arm = arm_model.build_arm(bar, self.cfg.gripper_length)
        self._model = self.arm.model
        self._aba_always = always_aba
        self._data = self._model.createData()
        self._qdd = np.zeros(self._model.nv)  # reused RNEA input
        self._dq = np.zeros(self._model.nv)  # reused integration increment
        self._episode = first_episode - 1  # reset() counts up
        self._constants()
        self._state: SimState | None = None

    def _constants(self) -> None:
        """Scalars the substep needs, as Python floats (cheaper than numpy scalars)."""
        bar, cfg = self.bar, self.cfg
        self._ip = bar.pivot_inertia
        self._ml = bar.mass * bar.com_offset
        self._sx, self._sz = self.arm.geometry.shoulder
        self._h = cfg.physics_dt
        # Friction off removes only the drag of a slipping bar: a gripper that could not
        # hold the bar could not regrasp it (Algorithm 1 line 11), so stick/clamp stay.
        nu = bar.nu if cfg.friction_enabled else 0.0
        self._fric = (nu, bar.gamma, cfg.karnopp_epsilon)
        self._gains = (cfg.kp_vertical, cfg.kd_vertical, cfg.kp_pitch, cfg.kd_pitch)
        self._brake = cfg.brake_deceleration
        self._g, self._l, self._m = bar.gravity, bar.com_offset, bar.mass
        # The grip carries m (a_COM - g) (physical) or the paper's eq. (10) m a_COM.
        self._g_reaction = bar.gravity if cfg.physical_reaction else 0.0
        self._fid = self.arm.pivot_frame
        self._chain, self._jacobian = self.arm.geometry.chain, arm_model.pivot_jacobian
        # Every joint 1-DoF with nq == nv (revolute here): pin.integrate is then q + dq.
        model = self._model
        self._additive = all(model.nqs[j] == model.nvs[j] == 1 for j in range(1, model.njoints))
        self._substeps = cfg.substeps
        self._gripper = cfg.make_gripper()
        self._capacity = linear_capacity(1.0, bar.mu)  # per N of normal force, eq. (11)
        # Joint torque and speed limits (None: the ideal arm); floats for the inner loop.
        limited = cfg.limits == "urdf"
        scale = cfg.torque_limit_scale if limited else 0.0
        self._tmax = tuple(float(x) * scale for x in self.arm.effort_limit) if scale else None
        self._vlim = tuple(float(x) for x in self.arm.velocity_limit) if limited else None
        self._vmax = self._vlim  # the speed check while armed (None once tripped)

    # ----------------------------------------------------------------------------- API

    @property
    def state(self) -> SimState:
        """The state after the last reset or step."""
        if self._state is None:
            raise RuntimeError("Simulator.reset() has not been called")
        return self._state

    @property
    def stats(self) -> RunStats:
        """Run statistics since the last reset."""
        self.state  # noqa: B018 -- raises before the first reset
        pk = self._peaks
        return RunStats(
            effort_limit=self.arm.effort_limit.copy(),
            velocity_limit=self.arm.velocity_limit.copy(),
            peak_torque=np.array(pk[:3]),
            peak_velocity=np.array(pk[3:]),
            linear_slip_events=self._slip_events,
            linear_slip_steps=self._slip_count,
            peak_pivot_reaction=self._peak_reaction,
            min_singularity_margin=self._min_margin,
            min_grip_ratio=self._min_grip_ratio,
        )

    @property
    def fault(self) -> Fault | None:
        """What stopped the episode (protective stop, workspace), None while none did."""
        return self._fault

    @property
    def safe_stopping(self) -> bool:
        """True once :meth:`safe_stop` was called (until the next reset)."""
        return self._safe

    @property
    def travel_limits(self) -> tuple[float, float]:
        """Horizontal pivot range (m) at the current height and pitch, within the margin."""
        self.state  # noqa: B018 -- raises before the first reset
        return arm_model.travel_limits(
            self.arm.geometry, self._z_ref, self._psi_ref, self.cfg.singularity_margin
        )

    @property
    def at_rest(self) -> bool:
        """Arm and bar still, the bar held."""
        s = self.state
        speeds = (*s.joint_velocities, s.pivot_velocity)
        held = s.contact != Contact.SLIP
        return max(abs(x) for x in speeds) < REST_SPEED and held

    def reset(self, theta_initial: float, pitch: float, theta_goal: float = math.nan,
              pivot_x: float = math.nan, pivot_z: float = math.nan) -> SimState:
        """Arm at rest with gripper pitch ``pitch``, bar at rest at ``theta_initial``, held.

        The pivot goes to :func:`swingup_core.arm.default_pivot` (or the configured point);
        a finite ``pivot_x`` (m) moves it along the horizontal line of the default pivot,
        so that a swing whose pivot runs one way can start at the other end of the travel,
        and a finite ``pivot_z`` (m) moves that line up or down (NaN: the default height).
        Raises ValueError with the reason if that is out of the arm's reach. Starts a new
        episode; the normal force starts at ``max_normal_force`` (the bar is held).
        """
        if not (math.isfinite(theta_initial) and math.isfinite(pitch)):
            raise ValueError(f"theta_initial ({theta_initial}) and pitch ({pitch}) must be finite")
        geo, cfg = self.arm.geometry, self.cfg
        pivot = arm_model.default_pivot(geo, pitch) if cfg.auto_pivot else (cfg.pivot_x,
                                                                           cfg.pivot_z)
        if math.isfinite(pivot_x):
            pivot = (float(pivot_x), pivot[1])
        if math.isfinite(pivot_z):
            pivot = (pivot[0], float(pivot_z))
        q_arm = arm_model.inverse_kinematics(self.arm, pivot, pitch, cfg.singularity_margin)
        self._q = np.append(q_arm, theta_initial)
        self._v = np.zeros(self._model.nv)
        self._z_ref, self._psi_ref = float(pivot[1]), float(pitch)
        self._psi_offset = pitch - float(q_arm.sum())  # psi = offset + q1 + q2 + q3
        self._theta_goal = float(theta_goal)
        self._safe = False
        self._faulted = False
        self._fault: Fault | None = None
        self._vmax = self._vlim  # the protective stop is armed again
        self._step = 0
        self._episode += 1
        self._slip_count = self._slip_events = 0
        self._slipping = False
        self._peaks = [0.0] * 6  # |tau| of the 3 arm joints, then |qdot|
        self._peak_reaction, self._min_margin = 0.0, math.inf
        self._min_grip_ratio = math.inf
        self._tau = (0.0,) * self._model.nv
        self._gripper.reset(cfg.max_normal_force)  # at rest, holding the bar
        self._fn = self._gripper.actual
        self._reaction = 0.0
        self._hold_initial(theta_initial)
        self._state = self._snapshot(0.0, False)
        return self._state

    def step(self, pivot_acceleration: float, normal_force: float) -> SimState:
        """Advance one control period with the inputs held; returns the new state.

        ``normal_force`` (per jaw) is the gripper's command: clipped to [gripper_min_force,
        max_normal_force] (the jaws can only press, and only so hard), then, with gripper
        'lag', delayed, lagged and rate limited per substep (:mod:`swingup_sim.gripper`);
        the friction and the linear-slip check of each substep use the actual force. In the
        safe state both inputs are ignored and the gripper is commanded max_normal_force
        (which it reaches at its own pace).
        """
        if self._state is None:
            raise RuntimeError("Simulator.reset() has not been called")
        if self._faulted:
            raise WorkspaceError("the pivot left the workspace; reset the simulator")
        if not (math.isfinite(pivot_acceleration) and math.isfinite(normal_force)):
            raise ValueError(
                f"inputs must be finite: a={pivot_acceleration}, f_N={normal_force}"
            )
        f_max = self.cfg.max_normal_force
        command = f_max if self._safe else normal_force
        self._reaction = 0.0
        self._slip_step = False
        vx_start = self._state.pivot_velocity
        substep, actuate = self._substep, self._gripper.step
        fn = self._fn
        for _ in range(self._substeps):
            fn = actuate(command)
            if substep(pivot_acceleration, fn):  # a protective stop: clamp from now on
                command = f_max
        self._fn = fn
        self._step += 1
        slip = self._slip_step
        self._count_slip(slip)
        self._state = self._snapshot(vx_start, slip)
        self._check_workspace()
        return self._state

    def safe_stop(self) -> None:
        """Enter the safe state: clamp at max force, brake the arm to rest (until reset).

        The pivot decelerates at ``brake_deceleration``, harder if that would carry it past
        the workspace margin (it then stops at the margin).
        """
        if not self._safe:
            self._brake_room = self.travel_limits
        self._safe = True

    # ------------------------------------------------------------------- internals

    def _hold_initial(self, theta: float) -> None:
        """Contact state of the bar held at rest at reset (pivot still)."""
        self._tau_t = self.bar.mgl * math.sin(self._psi_ref + theta)  # eq. (3) with a = 0
        self._tau_f, self._contact, _ = joint_friction(0.0, self._tau_t, self._fn, *self._fric)

    def _substep(self, a_cmd: float, fn: float) -> bool:
        """One physics substep: computed-torque arm, friction, RNEA, ABA, leapfrog.

        Written for speed (it is the inner loop): Python floats instead of small numpy
        arrays, the pivot kinematics in closed form, one RNEA, ABA only where a torque
        saturates (module doc, "Forward dynamics"), preallocated numpy inputs. True when a
        joint passed its velocity limit in it (the protective stop has begun).
        """
        model, data, q, v, h = self._model, self._data, self._q, self._v, self._h
        v0, v1, v2, vb = v.tolist()
        q0, q1, q2, qb = q.tolist()
        # Rows x and z of the pivot Jacobian J and of Jdot qd (the pitch row is (1, 1, 1),
        # its product 0), as Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian gives them.
        a, b, c, d, e, f, dx, dz = self._jacobian(self._chain, q0, q1, q2, v0, v1, v2)
        vx = a * v0 + b * v1 + c * v2
        vz = d * v0 + e * v1 + f * v2
        wp = v0 + v1 + v2
        psi = self._psi_offset + q0 + q1 + q2
        # The shoulder column of J_lin is y x (p - shoulder): the pivot height comes for free.
        pz = self._sz + a
        if self._safe:
            a_cmd = self._brake_acceleration(self._sx - d, vx)
        kpz, kdz, kpp, kdp = self._gains
        az = kpz * (self._z_ref - pz) - kdz * vz
        ap = kpp * (self._psi_ref - psi) - kdp * wp
        # J qdd_arm = xdd_des - Jdot qd (rows x, z, pitch), by Cramer's rule in floats: one
        # 3x3 system is cheaper than through numpy; det != 0 inside the workspace margin.
        r0, r1, r2 = a_cmd - dx, az - dz, ap
        c00, c01, c02 = e - f, f - d, d - e
        inv = 1.0 / (a * c00 + b * c01 + c * c02)
        qa0 = (c00 * r0 + (c - b) * r1 + (b * f - c * e) * r2) * inv
        qa1 = (c01 * r0 + (a - c) * r1 + (c * d - a * f) * r2) * inv
        qa2 = (c02 * r0 + (b - a) * r1 + (a * e - b * d) * r2) * inv
        # Bar row (module doc): drive torque at the realised pivot motion, then friction.
        phi = psi + qb
        s, c = math.sin(phi), math.cos(phi)
        ip = self._ip
        tau_t = self._ml * (s * (self._g + az) - c * a_cmd) - ip * ap
        fric = self._fric
        if vb > fric[2] or vb < -fric[2]:  # outside the band: joint_friction's eq. (5) branch
            tau_f, contact = kinetic_torque(fric[0], fn, vb), _SLIP
        else:
            tau_f, contact, vb_used = joint_friction(vb, tau_t, fn, *fric)
            if vb_used != vb:
                v[3] = vb = vb_used
        qdd_b = (tau_t + tau_f) / ip
        qdd = self._qdd
        qdd[0], qdd[1], qdd[2], qdd[3] = qa0, qa1, qa2, qdd_b
        tau = pin.rnea(model, data, q, v, qdd)
        t0, t1, t2, _ = tau.tolist()
        lim = self._tmax
        saturated = lim is not None and (abs(t0) > lim[0] or abs(t1) > lim[1] or
                                         abs(t2) > lim[2])
        if saturated:  # ABA below integrates what the motors can give
            t0 = tau[0] = max(-lim[0], min(lim[0], t0))
            t1 = tau[1] = max(-lim[1], min(lim[1], t1))
            t2 = tau[2] = max(-lim[2], min(lim[2], t2))
        if saturated or self._aba_always:
            tau[3] = tau_f
            a0, a1, a2, ab = pin.aba(model, data, q, v, tau).tolist()
        else:
            # Nothing saturates: ABA of RNEA's torques would return qdd itself, up to
            # round-off (module doc, "Forward dynamics"), so it is skipped.
            a0, a1, a2, ab = qa0, qa1, qa2, qdd_b
        if contact is not _SLIP:
            vb_new = 0.0  # held: no relative motion (ABA leaves only round-off here)
        else:
            vb_new = vb + ab * h
            # The relative velocity passes zero in this substep: friction would reverse the
            # bar, or (no kinetic friction) static friction may catch it at the crossing.
            if tau_f * vb_new > 0.0 or (vb * vb_new < 0.0 and fn > 0.0):
                vb_new, tau_f, contact = stop_at_zero(vb, tau_t, tau_f, fn, fric[0], fric[1],
                                                      ip, h)
        n0, n1, n2 = v0 + a0 * h, v1 + a1 * h, v2 + a2 * h
        v[0], v[1], v[2], v[3] = n0, n1, n2, vb_new
        if self._additive:  # revolute joints: pin.integrate is q + dq (checked at build)
            q[0], q[1], q[2], q[3] = q0 + n0 * h, q1 + n1 * h, q2 + n2 * h, qb + vb_new * h
        else:
            np.multiply(v, h, out=self._dq)
            self._q = pin.integrate(model, q, self._dq)
        # Eqs. (9)-(10): COM acceleration with the full pivot acceleration, grip reaction.
        phid, phidd, l = wp + vb, ap + qdd_b, self._l
        fx = a_cmd + l * (c * phidd - s * phid * phid)
        fz = az - l * (s * phidd + c * phid * phid) + self._g_reaction
        reaction = self._m * math.sqrt(fx * fx + fz * fz)
        if reaction > self._reaction:
            self._reaction = reaction
        # Eq. (11) against the jaws' linear capacity 2 mu f_N at this substep's actual force.
        capacity = self._capacity * fn
        if reaction > capacity:
            self._slip_step = True
        if reaction * self._min_grip_ratio > capacity:
            self._min_grip_ratio = capacity / reaction
        self._contact, self._tau_f, self._tau_t = contact, tau_f, tau_t
        self._tau = (t0, t1, t2, tau_f)  # tau_f: the torque at the end of the substep
        # Peaks against the URDF limits, unrolled in floats (the inner loop's cheapest form).
        pk = self._peaks
        if abs(t0) > pk[0]:
            pk[0] = abs(t0)
        if abs(t1) > pk[1]:
            pk[1] = abs(t1)
        if abs(t2) > pk[2]:
            pk[2] = abs(t2)
        if abs(v0) > pk[3]:
            pk[3] = abs(v0)
        if abs(v1) > pk[4]:
            pk[4] = abs(v1)
        if abs(v2) > pk[5]:
            pk[5] = abs(v2)
        # The protective stop: three float comparisons while armed (limits 'urdf').
        vmax = self._vmax
        if vmax is not None and (abs(n0) > vmax[0] or abs(n1) > vmax[1] or abs(n2) > vmax[2]):
            self._protective_stop((n0, n1, n2))
            return True
        return False

    def _protective_stop(self, speeds: tuple[float, float, float]) -> None:
        """A joint passed its URDF velocity limit: record the fault, enter the safe state."""
        vlim = self._vlim
        ratios = [abs(w) / lim for w, lim in zip(speeds, vlim, strict=True)]
        k = ratios.index(max(ratios))
        joint, speed, limit = arm_model.ARM_JOINTS[k], abs(speeds[k]), vlim[k]
        self._vmax = None  # once per episode: the braking arm may stay past it a while
        self._fault = Fault(
            "protective_stop", joint, speed, limit,
            f"protective stop: {joint} reached {speed:.3f} rad/s, past its velocity limit "
            f"{limit:.3f} rad/s (x{speed / limit:.4f}) at step {self._step + 1} "
            f"(t = {(self._step + 1) * self.cfg.control_dt:.3f} s); bar clamped, arm braking")
        self.safe_stop()

    def _brake_acceleration(self, px: float, vx: float) -> float:
        """Safe state: decelerate the pivot at ``brake_deceleration``, or harder if needed to
        stop inside the workspace; dead-beat (within one substep) once that suffices."""
        x_min, x_max = self._brake_room
        room = x_max - px if vx > 0.0 else px - x_min
        b = self._brake
        if room > 0.0:
            b = max(b, vx * vx / (2.0 * room))
        return max(-b, min(b, -vx / self._h))

    def _count_slip(self, slip: bool) -> None:
        """Eq. (11) check of the step: count slipping steps and slip onsets."""
        if slip:
            self._slip_count += 1
            self._slip_events += not self._slipping
        self._slipping = slip
        self._peak_reaction = max(self._peak_reaction, self._reaction)

    def _snapshot(self, vx_start: float, slip: bool) -> SimState:
        """The published state, at synchronised positions (the leapfrog's are dt/2 ahead)."""
        v, back = self._v, -0.5 * self._h
        if self._additive:  # as in _substep
            qs = [x + back * w for x, w in zip(self._q.tolist(), v.tolist(), strict=True)]
        else:
            qs = pin.integrate(self._model, self._q, back * v).tolist()
        vs = v.tolist()
        jx0, jx1, jx2, jz0, *_ = self._jacobian(self._chain, *qs[:3], *vs[:3])
        px, pz = self._sx - jz0, self._sz + jx0  # see _substep
        vx = jx0 * vs[0] + jx1 * vs[1] + jx2 * vs[2]
        psi = self._psi_offset + qs[0] + qs[1] + qs[2]
        psi_dot = vs[0] + vs[1] + vs[2]
        theta, theta_dot = qs[3], vs[3]
        phi, phi_dot = psi + theta, psi_dot + theta_dot
        self._margin = arm_model.singularity_margin(self.arm.geometry, (px, pz), psi)
        self._min_margin = min(self._min_margin, self._margin)
        goal = self._theta_goal
        return SimState(
            step=self._step,
            episode=self._episode,
            t=self._step * self.cfg.control_dt,
            theta=wrap(theta),
            theta_dot=theta_dot,
            phi=wrap(phi),
            phi_dot=phi_dot,
            psi=psi,
            theta_goal=goal,
            energy=energy(self.bar, phi, phi_dot),
            energy_goal=goal_energy(self.bar, goal + psi) if math.isfinite(goal) else math.nan,
            contact=self._contact,
            friction_torque=self._tau_f,
            holding_torque=abs(self._tau_t),
            normal_force=self._fn,
            normal_force_command=self._gripper.command,
            pivot_position=px,
            pivot_velocity=vx,
            # Realised, as the mean over the period: what the arm actually did.
            pivot_acceleration=(vx - vx_start) / self.cfg.control_dt if self._step else 0.0,
            pivot_reaction=self._reaction,
            linear_slip=slip,
            linear_slip_count=self._slip_count,
            joint_positions=tuple(qs),
            joint_velocities=tuple(vs),
            joint_efforts=self._tau,
            pivot_height=pz,
            safe_stop=self._safe,
        )

    def _check_workspace(self) -> None:
        if self._margin < self.cfg.singularity_margin:
            self._faulted = True
            x = self._state.pivot_position
            text = (f"step {self._step}: the pivot reached x = {x:.3f} m, "
                    f"{self._margin * 1e3:.1f} mm from the arm's singular reach (margin "
                    f"{self.cfg.singularity_margin * 1e3:.0f} mm); reset the simulator")
            try:
                low, high = self.travel_limits
                limit = high if abs(x - high) <= abs(x - low) else low
            except ValueError:  # no travel at all left at this height and pitch
                limit = math.nan
            if self._fault is None or self._fault.kind != "protective_stop":
                self._fault = Fault("workspace", "", x, limit, text)
            raise WorkspaceError(text)
