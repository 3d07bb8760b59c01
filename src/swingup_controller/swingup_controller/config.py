"""The controller's parameters (Algorithm 1, Section IV) as one validated dataclass.

Pure Python, no rclpy. ``ControllerConfig`` is loaded from ``config/controller.yaml`` (node
name ``controller``) with :func:`load`, or declared as ROS parameters by the node via
``swingup_core.ros_params.declare``; both go through the dataclass validation, so a bad value
is refused with the same message everywhere. Every field's doc string carries its unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import swingup_sim  # noqa: F401 -- the gripper defaults below live in its sim.yaml
from swingup_core.params import (
    ConfigError,
    build,
    doc,
    load_files,
    require_non_negative,
    require_positive,
    shipped,
)

#: Parameter prefix of the controller group in the YAML files and on the nodes.
PREFIX = "controller."
#: ``law`` values: the paper's bare eq. (18), or eq. (18) plus friction compensation.
LAWS = ("compensated", "paper")
#: ``slip_model`` values, as ``swingup_core.bar.pivot_reaction(physical=...)``.
SLIP_MODELS = ("physical", "paper")
#: ``arm_limits`` values: the UR5's URDF joint limits respected, or the paper's ideal arm.
ARM_LIMITS = ("urdf", "none")
#: ``estimator`` values: the measured state as is, or the EKF of ``estimator``.
ESTIMATORS = ("none", "ekf")
#: Fields whose default is the simulator's number, written once in sim.yaml: the
#: controller's model of the gripper it commands (``grip_ahead``).
_FROM_SIM = {
    "gripper_tau_s": ("swingup_sim", "sim.yaml", "sim.gripper_tau_s"),
    "gripper_delay_s": ("swingup_sim", "sim.yaml", "sim.gripper_delay_s"),
}


@dataclass(frozen=True)
@shipped("controller.yaml", "controller.", borrowed=_FROM_SIM)
class ControllerConfig:
    """Gains, tolerances and limits of the swing-up regrasp controller (SI units, radians)."""

    gain: float = doc("Gamma of the energy law eq. (18), m s^-1 J^-1")
    impact: float = doc("delta of the initial impact eq. (20), m/s^2")
    impact_duration_s: float = doc("Delta t of the initial impact (Algorithm 1 line 5), s")
    tolerance: float = doc("epsilon of the goal ellipse eq. (22), rad")
    velocity_weight_s: float = doc(
        "w in H = diag(1, w^2) of eq. (22): phi_dot is weighted by this time constant, s")
    lambda_rad: float = doc("lambda of eq. (24): least distance of phi_d from upright, rad")
    law: str = doc("energy law: 'compensated' (eq. 18 + friction compensation of eq. 14) or "
                   "'paper' (bare eq. 18)")
    compensation_cos_min: float = doc(
        "saturation of the friction compensation: |cos phi| is floored at this value, 1")
    energy_bias: float = doc(
        "compensated law: target E_d + this fraction of the energy range 2 m g l, 1")
    bleed_window_rad: float = doc(
        "compensated law: angle before the goal over which the gripper bleeds the bias, rad")
    friction_learning: bool = doc(
        "compensated law: measure nu from the swing's energy balance (friction_estimate) "
        "and plan with it when it departs from the bar file's by more than the band, bool")
    friction_learning_band: float = doc(
        "compensated law: |nu measured / nu of the bar file - 1| beyond which the measured "
        "nu is used, 1")
    identify: bool = doc(
        "identify the bar on the robot before each regrasp (issue 13: the probe of "
        "identification, config/identification.yaml) and plan with what it finds; false: "
        "plan with the bar file, as the paper (which knows m, I, l), bool")
    slip_model: str = doc("linear-slip model of eq. (10)-(11), as the simulator's: "
                          "'physical' (m (a_COM - g)) or 'paper' (m a_COM)")
    grip_margin: float = doc("factor on the eq. (11) grip force during the swing, 1")
    accel_limit: float = doc("limit on |pivot acceleration| commanded, m/s^2")
    arm_limits: str = doc(
        "arm limits respected by the law and the planner: 'urdf' (the UR5's joint velocity "
        "and effort limits, see limits) or 'none' (the paper's ideal arm)")
    speed_margin: float = doc(
        "arm_limits urdf: fraction of the joint velocity limits the pivot speed may use, 1")
    effort_margin: float = doc(
        "arm_limits urdf: fraction of the joint effort limits the commands may use, 1")
    brake_decel: float = doc("largest pivot deceleration of the brake (line 12), m/s^2")
    clamp_margin: float = doc("factor on |tau_t|/gamma of the clamp force (line 11), 1")
    max_normal_force: float = doc(
        "largest per-jaw normal force commanded (the simulator clips at its own), N")
    gripper_tau_s: float = doc(
        "the gripper's force time constant the grip is planned ahead for (0 with no delay "
        "either: the paper's instant force); default the simulator's sim.gripper_tau_s, s")
    gripper_delay_s: float = doc(
        "the gripper's transport delay the grip is planned ahead for (rounded up to whole "
        "control periods); default the simulator's sim.gripper_delay_s, s")
    stick_velocity: float = doc("|theta_dot| below which the bar counts as stuck, rad/s")
    escape_tolerance: float = doc(
        "after the catch, |theta - theta_d| beyond which the clamp has lost the bar, rad")
    rest_velocity: float = doc("|pivot velocity| below which the arm counts as at rest, m/s")
    control_period_s: float = doc("control period (one lockstep step), s")
    lost_state_periods: float = doc(
        "a state later than this many control periods after the previous one is lost, 1")
    free_running: bool = doc(
        "the plant does not wait for the answer (a robot driver, the simulator's lockstep "
        "false): a state may skip steps, the skipped periods ran on the held command, and "
        "only a gap past lost_state_periods is a lost state (false: lockstep, any gap is)")
    timeout_s: float = doc("sim time from the impact to the catch before aborting, s")
    settle_timeout_s: float = doc("sim time from the catch to DONE before aborting, s")
    min_energy_gap: float = doc(
        "pitch selection: least |E_d - E_o| as a fraction of the energy range 2 m g l, 1")
    reach_limit_m: float = doc(
        "pitch selection: largest horizontal pivot excursion |x - x_0| either way, m "
        "(UR5 at the simulator's default pivot: 0.37 m to the singularity margin)")
    pitch_step_rad: float = doc("pitch selection: candidate grid spacing, rad")
    pitch_rollouts: int = doc("pitch selection: model rollouts tried at most, 1")
    estimator: str = doc(
        "state estimate fed to Algorithm 1: 'none' (the measured state as is) or 'ekf' "
        "(extended Kalman filter on (phi, phi_dot) with the eq. (3) model, see estimator)")
    estimator_theta_std: float = doc("EKF: std of the measured theta, rad")
    estimator_rate_std: float = doc(
        "EKF: std of the measured theta_dot it fuses (0 = theta_dot is not used, only "
        "theta), rad/s")
    estimator_accel_std: float = doc(
        "EKF: process noise, std of the unmodelled angular acceleration held over a control "
        "period, rad/s^2")
    estimator_disturbance_std: float = doc(
        "EKF: random-walk intensity of the estimated disturbance acceleration that absorbs "
        "model errors (0 = no disturbance state), rad/s^2 per sqrt(s)")
    estimator_latency_s: float = doc(
        "EKF: known sensing latency, predicted through with the commands sent since "
        "(a whole number of control periods), s")

    def __post_init__(self) -> None:
        require_positive(
            self, "gain", "impact", "impact_duration_s", "tolerance", "velocity_weight_s",
            "lambda_rad", "compensation_cos_min", "bleed_window_rad", "grip_margin",
            "accel_limit", "brake_decel",
            "clamp_margin", "max_normal_force", "stick_velocity", "escape_tolerance",
            "rest_velocity",
            "control_period_s", "lost_state_periods", "timeout_s", "settle_timeout_s",
            "reach_limit_m", "pitch_step_rad",
        )
        require_non_negative(self, "min_energy_gap", "energy_bias", "estimator_rate_std",
                             "friction_learning_band",
                             "estimator_disturbance_std", "estimator_latency_s",
                             "gripper_tau_s", "gripper_delay_s")
        require_positive(self, "estimator_theta_std", "estimator_accel_std")
        self._check_choices()
        self._check_ranges()

    def _check_choices(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"law must be one of {', '.join(LAWS)}, got {self.law!r}")
        if self.slip_model not in SLIP_MODELS:
            raise ValueError(
                f"slip_model must be one of {', '.join(SLIP_MODELS)}, got {self.slip_model!r}"
            )
        if self.arm_limits not in ARM_LIMITS:
            raise ValueError(
                f"arm_limits must be one of {', '.join(ARM_LIMITS)}, got {self.arm_limits!r}"
            )
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"estimator must be one of {', '.join(ESTIMATORS)}, got {self.estimator!r}"
            )

    def _check_ranges(self) -> None:
        if self.compensation_cos_min > 1.0:
            raise ValueError(f"compensation_cos_min must be <= 1, got {self.compensation_cos_min}")
        if self.clamp_margin <= 1.0:
            raise ValueError(f"clamp_margin must be > 1 (line 11 needs f_N > |tau_t|/gamma), "
                             f"got {self.clamp_margin}")
        if self.lambda_rad >= math.pi:
            raise ValueError(f"lambda_rad must be < pi, got {self.lambda_rad}")
        if self.lost_state_periods < 1.0:
            raise ValueError(f"lost_state_periods must be >= 1, got {self.lost_state_periods}")
        if self.min_energy_gap >= 1.0:
            raise ValueError(f"min_energy_gap must be < 1, got {self.min_energy_gap}")
        for name in ("speed_margin", "effort_margin"):
            value = getattr(self, name)
            if not (0.0 < value <= 1.0):
                raise ValueError(f"{name} must be in (0, 1], got {value}")
        if self.pitch_rollouts < 1:
            raise ValueError(f"pitch_rollouts must be >= 1, got {self.pitch_rollouts}")

    @property
    def physical_slip(self) -> bool:
        """The ``physical`` flag of ``swingup_core.bar.grip_force``."""
        return self.slip_model == "physical"


def load(paths: list[str | Path], node_name: str = "controller") -> ControllerConfig:
    """``ControllerConfig`` from ROS parameter files (later files override earlier ones).

    The controller's keys are ``controller.*`` (config/controller.yaml puts them under
    ``/**``, so the controller and the supervisor read the same values); an unknown
    ``controller.*`` key is refused as a typo.
    """
    values = load_files(paths, node_name)
    return build(ControllerConfig, values, PREFIX, strict=True)


__all__ = ["ARM_LIMITS", "ESTIMATORS", "LAWS", "SLIP_MODELS", "ConfigError", "ControllerConfig",
           "load"]
