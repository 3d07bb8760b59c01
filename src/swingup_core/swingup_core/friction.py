"""The semi-active pivot: torsional friction of the two jaws on the bar, eqs. (4)-(8).

Pure Python (no rclpy, no numpy in the hot path: the simulator calls this every physics
substep). Conventions are those of :mod:`swingup_core.bar`: ``normal_force`` is the force
of *each* jaw, so the pair holds up to ``2 gamma f_N`` at rest (eq. 4 for both jaws) and
drags with ``2 nu f_N`` while slipping (eq. 5 for both jaws); every torque here is the
total of both jaws, acting on the bar about the pivot, positive about world +y.

``drive_torque`` is Karnopp's net torque tau_t (eq. 6), i.e. everything but friction on
the bar's row of the coupled dynamics: ``I_p theta_ddot = tau_t + tau``. For a pivot with
horizontal acceleration only it is :func:`swingup_core.bar.drive_torque`; the simulator
computes it for the full arm motion.

The model (Karnopp's stick band |theta_dot| <= epsilon, Section III-B):

* In the band, the jaws *hold* the bar if the torque needed, ``|tau_t|``, does not exceed
  the static capacity ``2 gamma f_N``: then ``tau = -tau_t`` exactly (the paper's "friction
  torque equal to the net torque") and the bar's relative velocity is set to zero, so it
  neither moves nor accelerates (contact STICK, or CLAMPED when ``f_N >= |tau_t| / gamma``,
  the level of Algorithm 1 line 11).
* Otherwise the bar slips and the jaws drag with the kinetic torque
  ``tau = -2 nu f_N sgn(theta_dot)`` (eq. 5). At ``theta_dot == 0`` (breakaway from rest)
  the sign is that of the motion about to start, ``sgn(tau_t)``.
* Friction never reverses the motion within a step (:func:`stop_at_zero`): if the new
  velocity would have the same sign as the friction torque, the bar stops at zero at the
  crossing instead, and there it is held or breaks away (the drive's way) for the rest of
  the step. Hence ``tau * theta_dot <= 0`` holds for the velocity at the start *and* the
  end of every step by construction, the dissipativity constraint (8) (with ``<=``: at
  rest the product is zero).

Departure from eq. (7): in the band the paper writes ``tau = -gamma f_N sgn(tau_t)``
regardless of ``theta_dot``. When the bar is still moving inside the band against the
drive (``theta_dot`` and ``tau_t`` of opposite signs, i.e. decelerating through zero) that
torque points *along* the motion and violates eq. (8): the jaws would push the bar. Here a
held bar gets exactly ``-tau_t`` (no more than needed, which is what the paper's text says
Karnopp's band means), and a bar that breaks away gets kinetic friction opposing its actual
velocity, ``sgn(theta_dot)``, falling back to ``sgn(tau_t)`` only at exactly zero velocity.
The static coefficient gamma thus only sets the breakaway threshold (eq. 4), and a slipping
bar always feels the kinetic coefficient nu (eq. 5).
"""

from __future__ import annotations

from enum import IntEnum

from swingup_core.bar import sign

#: Relative slack on the static capacity: a force of exactly |tau_t| / (2 gamma) must hold,
#: and tau_t carries round-off of the arm kinematics (~1e-15 relative).
_HOLD_ROUNDING = 1.0 + 1e-12


def kinetic_torque(nu: float, normal_force: float, direction: float) -> float:
    """Eq. (5) for both jaws, -2 nu f_N sgn(direction) (N m): the drag of a slipping bar.

    ``direction`` is the relative velocity theta_dot (or, at breakaway from rest, the drive
    tau_t: the motion about to start); sgn(0) = 0. The one kinetic-friction expression of
    the project (the simulator, the model plant, the EKF and the energy law all call it).
    """
    return -2.0 * nu * normal_force * sign(direction)


class Contact(IntEnum):
    """Contact state of the jaws on the bar; the values are ObjectState's constants."""

    STICK = 0
    SLIP = 1
    CLAMPED = 2


def joint_friction(
    theta_dot: float,
    drive_torque: float,
    normal_force: float,
    nu: float,
    gamma: float,
    epsilon: float,
) -> tuple[float, Contact, float]:
    """Friction torque of the two jaws and the contact state, eqs. (4)-(7) with Karnopp's band.

    ``normal_force`` is per jaw (N), ``nu`` and ``gamma`` the kinetic and static torsional
    coefficients (m), ``epsilon`` the half-width of the stick band (rad/s). See the module
    docstring for the departure from eq. (7). Returns ``(torque, contact, theta_dot)``: the
    torque of both jaws (N m), the contact state, and the relative velocity to integrate
    from (0 when held), as a plain tuple (the simulator calls this every substep).
    """
    if abs(theta_dot) <= epsilon:
        need = abs(drive_torque)
        if need <= 2.0 * gamma * normal_force * _HOLD_ROUNDING:
            clamped = normal_force * gamma * _HOLD_ROUNDING >= need
            return -drive_torque, Contact.CLAMPED if clamped else Contact.STICK, 0.0
        # Breakaway: kinetic friction opposes the motion (the current one, else the coming one).
        direction = theta_dot if theta_dot != 0.0 else drive_torque
    else:
        direction = theta_dot
    return kinetic_torque(nu, normal_force, direction), Contact.SLIP, theta_dot


def stop_at_zero(
    theta_dot: float,
    drive_torque: float,
    torque: float,
    normal_force: float,
    nu: float,
    gamma: float,
    inertia: float,
    dt: float,
) -> tuple[float, float, Contact]:
    """End of a slipping step in which the velocity crossed zero: ``(theta_dot, torque, contact)``.

    Call it when the step's end velocity has the sign of the friction ``torque`` (which
    opposed the start velocity ``theta_dot``): the jaws would otherwise have reversed the
    bar. The bar stops at zero at the crossing time ``t0 = -theta_dot / alpha`` (alpha the
    step's acceleration ``(drive_torque + torque) / inertia``); from rest it is held if the
    jaws can hold it (eq. 4: velocity 0, torque ``-drive_torque``), else it breaks away the
    drive's way under kinetic friction for the rest of the step. The returned torque is the
    one acting at the end of the step, so ``torque * theta_dot <= 0`` holds there (eq. 8).
    Resolving the crossing inside the step (rather than just zeroing the velocity) keeps
    the velocity the drive builds up after the stop, so turning points cost no energy
    beyond friction's.
    """
    need = abs(drive_torque)
    if need <= 2.0 * gamma * normal_force * _HOLD_ROUNDING:
        clamped = normal_force * gamma * _HOLD_ROUNDING >= need
        return 0.0, -drive_torque, Contact.CLAMPED if clamped else Contact.STICK
    alpha = (drive_torque + torque) / inertia
    t0 = min(max(-theta_dot / alpha, 0.0), dt) if alpha != 0.0 else dt
    kinetic = kinetic_torque(nu, normal_force, drive_torque)
    rest = (drive_torque + kinetic) / inertia * (dt - t0)
    if kinetic * rest > 0.0:  # round-off at |tau_t| ~ 2 nu f_N: stay at zero
        rest = 0.0
    return rest, kinetic, Contact.SLIP


def stop_reversal(theta_dot_new: float, torque: float) -> float:
    """The simple form of :func:`stop_at_zero`: a step that friction would have reversed
    ends at zero velocity (the next step decides hold or breakaway).

    Enough for a coarse model (the controller's look-ahead uses it); it drops the velocity
    built up after the crossing, at most one step's acceleration, which the simulator avoids.
    """
    if torque * theta_dot_new > 0.0:
        return 0.0
    return theta_dot_new


def linear_capacity(normal_force: float, mu: float) -> float:
    """Linear (tangential) capacity of the two jaws, 2 mu f_N (N), against eqs. (10)-(11)."""
    return 2.0 * mu * normal_force
