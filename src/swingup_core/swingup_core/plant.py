"""What Algorithm 1 reads of the plant at one control step: one typed state, no duck typing.

Pure Python (no rclpy, no numpy). Every source of a state has its own explicit adapter to
:class:`PlantState`, and nothing else is handed to the controller:

- the simulator library: ``swingup_sim.simulator.SimState.plant_state()``;
- the controller's look-ahead model: ``swingup_controller.rollout.ModelState.plant_state()``;
- the estimator: ``swingup_controller.estimator.PendulumEKF.estimate`` returns a
  :class:`PlantState` with the bar's angle and rate replaced by the estimate;
- the controller node: ObjectState plus its header stamp, through the plain keyword
  constructor ``PlantState(episode=..., step=..., t=..., ...)``.

A NamedTuple, not a frozen dataclass: immutable and typed, and cheap enough to build once per
control step (a frozen dataclass of this size costs several times more).
"""

from __future__ import annotations

from typing import NamedTuple

from swingup_core.friction import Contact


class PlantState(NamedTuple):
    """The bar and the pivot after one control step (SI units, radians; ObjectState's
    fields that Algorithm 1 reads, plus the sim time ``t``)."""

    episode: int  # the plant's reset count: a new one ends the regrasp's state line
    step: int  # control steps since the reset
    t: float  # s, sim time
    theta: float  # rad, the bar relative to the gripper, (-pi, pi]
    theta_dot: float  # rad/s
    phi: float  # rad, absolute bar angle theta + psi, (-pi, pi] (Section III-A)
    phi_dot: float  # rad/s
    psi: float  # rad, gripper pitch
    pivot_velocity: float  # m/s, horizontal
    contact: Contact = Contact.STICK  # the jaws on the bar: STICK, SLIP or CLAMPED
    linear_slip: bool = False  # the grip lost the bar along its length this step (eq. 11)


__all__ = ["PlantState"]
