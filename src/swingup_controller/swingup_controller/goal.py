"""The goal ellipse of eq. (22): ||x - x_d||_H^2 <= epsilon^2, x = (phi, phi_dot).

The paper leaves H open. Here H = diag(1, w^2): the angle error in rad and the velocity in
rad/s times a time constant w (s), so both terms are angles and epsilon is in rad. With
w = 0.02 s and epsilon = 0.005 rad the catch happens within 0.29 deg of phi_d while
|phi_dot| <= 0.25 rad/s. Why not a tighter velocity band: the bar turns at the goal under
gravity, phi_ddot up to m g l / (I + m l^2) = 115 rad/s^2, so phi_dot crosses a band of
+-0.05 rad/s in less than one 1 ms control period and a sampled check can miss the turning
point altogether; +-0.25 rad/s spans about four samples. The clamp then stops the residual
motion within about a millisecond (2 nu f_N at the clamp force decelerates at
~250 rad/s^2), i.e. within hundredths of a degree. The angle difference is wrapped to
(-pi, pi] (phi_d = 179 deg and phi = -179 deg are 2 deg apart, not 358).

``distance_ahead`` serves the terminal bleed of the compensated law (``energy_law``): how
far the bar still has to go to the goal along its way (through the bottom).
"""

from __future__ import annotations

import math

from swingup_core.bar import wrap


def ellipse_distance_sq(phi: float, phi_dot: float, phi_d: float, weight_s: float) -> float:
    """||x - x_d||_H^2 with H = diag(1, w^2) and x_d = (phi_d, 0), rad^2."""
    err = wrap(phi - phi_d)
    return err * err + (weight_s * phi_dot) ** 2


def in_ellipse(
    phi: float, phi_dot: float, phi_d: float, weight_s: float, epsilon: float
) -> bool:
    """Eq. (22): the state is close enough to the goal to clamp (Algorithm 1 line 6)."""
    return ellipse_distance_sq(phi, phi_dot, phi_d, weight_s) <= epsilon * epsilon


def distance_ahead(phi: float, phi_dot: float, phi_d: float) -> float:
    """Angle (rad) still to travel to phi_d if the bar is moving toward it, else inf.

    Measured along the arc through the bottom (the bar never passes the upright), i.e. in
    rho = wrap(phi - pi), the angle from the hanging position.
    """
    ahead = wrap(phi_d - math.pi) - wrap(phi - math.pi)
    if ahead * phi_dot <= 0.0:
        return math.inf
    return abs(ahead)
