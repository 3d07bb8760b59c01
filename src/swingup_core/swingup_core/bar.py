"""The pinched bar as a pendulum on a horizontally accelerated pivot (paper Section III).

Pure numpy, no rclpy: the simulator integrates the full arm + bar with Pinocchio, and the
controller uses these closed forms as its model (model-based control).

Conventions (the paper's, mapped onto the simulator's world frame):
- The motion plane is the world x-z plane; every angle is a rotation about world +y.
  A bar at absolute angle ``phi`` points along ``(sin phi, cos phi)`` in (x, z): phi = 0 is
  upright, phi = pi hangs straight down. With the pivot accelerating by ``a`` along +x this
  gives exactly eq. (3), so ``a`` in this code is the paper's ``a``.
- ``theta`` is the bar relative to the gripper axis, ``psi`` the gripper pitch from the
  upward vertical, ``phi = theta + psi`` (Section III-A).
- Jaw convention: ``f_N`` is the normal force of *each* of the two parallel jaws (the
  paper's eq. (3) has ``2 tau``, tau per jaw). The pair's torsional capacity is therefore
  ``2 gamma f_N`` (static) and ``2 nu f_N`` (kinetic); every torque this package reports is
  the total of both jaws. Linear slip (eq. 11) is discussed in :func:`grip_force`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path

from swingup_core.params import ConfigError, build, doc, load_yaml, require_positive, shipped

#: Standard gravity (m/s^2); the simulator reads its own value from config.
G0 = 9.81


@dataclass(frozen=True)
@shipped("bar.yaml", "bar.")
class BarParams:
    """Physical properties of the pinched object and its contact (SI units).

    Defaults are the paper's Section V values; ``gamma`` (static torsional coefficient) is
    not given in the paper, so a static coefficient 20 % above the kinetic ``nu`` is assumed.
    """

    mass: float = doc("bar mass m, kg")
    inertia_com: float = doc("bar moment of inertia I about its COM, kg m^2")
    com_offset: float = doc("distance l from the pivot to the COM, m")
    nu: float = doc("kinetic torsional friction coefficient nu, m (N m per N)")
    gamma: float = doc("static torsional friction coefficient gamma, m (N m per N)")
    mu: float = doc("linear (tangential) friction coefficient mu, dimensionless")
    gravity: float = doc("gravitational acceleration g, m/s^2")

    def __post_init__(self) -> None:
        require_positive(
            self, "mass", "inertia_com", "com_offset", "nu", "gamma", "mu", "gravity"
        )
        if self.gamma < self.nu:
            raise ValueError(
                f"static torsional coefficient gamma ({self.gamma}) must not be below the "
                f"kinetic one nu ({self.nu})"
            )

    # Cached on the (frozen) instance: the control step reads these ~35 times a period
    # through eqs. (3), (12) and the look-ahead; a property call each time cost ~3 % of it.
    @functools.cached_property
    def pivot_inertia(self) -> float:
        """I + m l^2: inertia about the pivot, the coefficient of phi_ddot in eq. (3)."""
        return self.inertia_com + self.mass * self.com_offset**2

    @functools.cached_property
    def mgl(self) -> float:
        """m g l (N m): the gravity torque scale and half the energy range of eq. (12)."""
        return self.mass * self.gravity * self.com_offset

    def scaled(self, **fractions: float) -> BarParams:
        """A copy with fields scaled by ``1 + fraction`` (for model-mismatch studies)."""
        values = {k: getattr(self, k) * (1.0 + f) for k, f in fractions.items()}
        return dataclasses.replace(self, **values)


def load_bar_file(path: str | Path) -> BarParams:
    """The bar of a parameter file in the format of ``config/bar.yaml`` (``bar.*`` under
    ``/**``), e.g. a true bar that differs from the controller's (issue 13's unknown bar).

    A field the file leaves out keeps the shipped ``bar.yaml`` value; an unknown ``bar.*``
    key, a wrong type or an invalid value is a :class:`~swingup_core.params.ConfigError`
    naming the file and the key (as a node refuses the same file).
    """
    values = load_yaml(path, None)
    try:
        return build(BarParams, values, "bar.", strict=True)
    except ConfigError as exc:  # build's words name the key, not the file
        raise ConfigError(f"{path}: {exc}") from None


def wrap(angle: float) -> float:
    """Wrap to (-pi, pi], in floats (the control step and the simulator wrap at 1-10 kHz;
    ``math.remainder`` costs a fraction of numpy's per call). The one wrap of the project."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


#: The old name of :func:`wrap`, kept for callers outside the pure library.
wrap_angle = wrap


def sign(value: float) -> float:
    """sgn with sgn(0) = 0 (as the paper's eq. 5 reads it). The one sign of the project."""
    return (value > 0.0) - (value < 0.0)


def energy(p: BarParams, phi: float, phi_dot: float) -> float:
    """Eq. (12): E = 1/2 (I + m l^2) phi_dot^2 + m g l (cos phi + 1), zero hanging down."""
    return 0.5 * p.pivot_inertia * phi_dot**2 + p.mgl * (math.cos(phi) + 1.0)


def goal_energy(p: BarParams, phi_goal: float) -> float:
    """E_d = E(phi_d, 0): pure potential energy at the goal angle (Section IV-A)."""
    return p.mgl * (math.cos(phi_goal) + 1.0)


def drive_torque(p: BarParams, phi: float, a: float) -> float:
    """Net non-friction torque on the bar about the pivot (N m), from eq. (3).

    This is the torque the jaws must cancel to hold the bar (Karnopp's tau_t, eq. 6).
    Departure: the paper prints eq. (6) as ``-mgl sin phi - mal cos phi``; eq. (3) gives
    ``+mgl sin phi - mal cos phi`` (gravity tips an upright bar over, phi_ddot ~ +sin phi),
    so the gravity sign of eq. (6) is taken as a typo. Only |tau_t| enters the paper's
    force law; the sign matters for the stick-slip direction, so eq. (3) is followed.
    """
    return p.mgl * math.sin(phi) - p.mass * a * p.com_offset * math.cos(phi)


def angular_acceleration(p: BarParams, phi: float, a: float, friction_torque: float) -> float:
    """Eq. (3) solved for phi_ddot; ``friction_torque`` is the total of both jaws (2 tau)."""
    return (drive_torque(p, phi, a) + friction_torque) / p.pivot_inertia


def energy_rate(
    p: BarParams, phi: float, phi_dot: float, a: float, friction_torque: float
) -> float:
    """Eq. (14): dE/dt = -m a l phi_dot cos phi + 2 tau phi_dot."""
    return -p.mass * a * p.com_offset * phi_dot * math.cos(phi) + friction_torque * phi_dot


def com_acceleration(
    p: BarParams, phi: float, phi_dot: float, phi_ddot: float, a: float
) -> tuple[float, float]:
    """Eq. (9): COM acceleration (x, z) for a pivot accelerating by ``a`` along x.

    With r = l (sin phi, cos phi): a_COM = a_pivot + phi_ddot k x r + phi_dot k x (k x r).
    Plain floats, not an array: the grip force of every control step (and of every sample
    of the grip's look-ahead) goes through here, and a 2-vector array cost more than the
    arithmetic.
    """
    s, c = math.sin(phi), math.cos(phi)
    l = p.com_offset
    w2 = phi_dot * phi_dot
    return a + l * (c * phi_ddot - s * w2), -l * (s * phi_ddot + c * w2)


def pivot_reaction(
    p: BarParams,
    phi: float,
    phi_dot: float,
    phi_ddot: float,
    a: float,
    physical: bool = True,
) -> float:
    """Magnitude of the force the grip must transmit to the bar (N), eq. (10).

    Departure: the paper's eq. (10) is ``F = m a_COM``. The pivot actually carries
    ``m (a_COM - g)``: a bar at rest is held against its weight, which eq. (10) forgets.
    ``physical=True`` (the default) uses the latter, ``physical=False`` the paper's.
    """
    ax, az = com_acceleration(p, phi, phi_dot, phi_ddot, a)
    if physical:
        az += p.gravity
    return p.mass * math.hypot(ax, az)


def grip_force(
    p: BarParams,
    phi: float,
    phi_dot: float,
    phi_ddot: float,
    a: float,
    physical: bool = True,
) -> float:
    """Eq. (11): the per-jaw normal force f_N = ||F|| / mu that prevents linear slip.

    Jaw convention: two jaws each pressing f_N give a linear capacity of 2 mu f_N, but the
    paper sizes f_N with mu alone; the controller keeps the paper's sizing, which leaves a
    factor-of-two margin against linear slip (the simulator checks the physical 2 mu f_N).
    """
    return pivot_reaction(p, phi, phi_dot, phi_ddot, a, physical) / p.mu
