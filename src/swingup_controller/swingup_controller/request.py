"""Validating a regrasp request and turning it into a plan (the supervisor's pure half).

A request comes from a person (``scripts/regrasp``, a service call): everything in it is
checked here, in SI units and radians, and every refusal says what was wrong in degrees,
the unit people type. Zero or NaN in an optional field means "the configured default"
(srv/Regrasp). The pitch is checked or chosen with Algorithm 1 line 1 (``pitch``).
Every refusal carries a :class:`~swingup_controller.outcome.Reason` code beside the
sentence (RegraspOutcome.msg), so that callers branch on the code, never on the words.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from swingup_controller.config import ControllerConfig
from swingup_controller.limits import ArmSpec
from swingup_controller.outcome import Reason
from swingup_controller.pitch import (
    assess,
    check_pitch,
    rollout,
    select_pitch,
    select_placement,
)
from swingup_core.bar import BarParams, wrap_angle

#: psi -> (x_min, x_max): the horizontal pivot range the arm allows at that pitch, m.
Travel = Callable[[float], tuple[float, float]]

#: Largest accepted |angle| (rad): a request is a relative angle in (-180, 180] deg.
ANGLE_LIMIT = math.pi + 1e-9
#: Upper bounds on the optional tuning fields: beyond these a value is a typo, not a choice.
MAX_GAIN = 1000.0  # m s^-1 J^-1
MAX_TOLERANCE = 0.5  # eq. (22) epsilon
MAX_TIMEOUT_S = 120.0  # s of sim time
#: Kept free at each end of the pivot's travel: the model's excursion is a prediction.
PLACEMENT_MARGIN_M = 0.01


class RequestError(ValueError):
    """A request that cannot be run; the message is the reason given to the caller and
    ``reason`` its code (a refusal code of RegraspOutcome, 1-19)."""

    def __init__(self, message: str, reason: Reason = Reason.BAD_REQUEST) -> None:
        super().__init__(message)
        self.reason = Reason(reason)


@dataclass(frozen=True)
class RegraspPlan:
    """A validated regrasp with every default filled in (SI units, radians)."""

    theta_initial: float
    theta_goal: float
    pitch: float
    pitch_reason: str
    gain: float
    impact: float
    tolerance: float
    timeout: float
    pivot_x: float = math.nan  # m, where the pivot starts (NaN: the simulator's default)
    pivot_z: float = math.nan  # m, the pivot's height (NaN: the simulator's default)
    # The arm's line the controller needs for its limits (NaN: not planned with the arm):
    pivot_height: float = math.nan  # m, the height the pivot runs at (pivot_z resolved)
    gripper_length: float = math.nan  # m
    travel_min: float = math.nan  # m, absolute x window within the singularity margin
    travel_max: float = math.nan  # m

    def goal_fields(self) -> dict[str, float]:
        """The ExecuteRegrasp goal's / RegraspGoal's arm fields."""
        return {"pivot_x": self.pivot_x, "pivot_z": self.pivot_height,
                "gripper_length": self.gripper_length, "travel_min": self.travel_min,
                "travel_max": self.travel_max}


def _deg(value: float) -> str:
    return f"{math.degrees(value):.1f} deg" if math.isfinite(value) else str(value)


def _angle(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise RequestError(f"{name} must be a finite angle, got {value}")
    if abs(value) > ANGLE_LIMIT:
        raise RequestError(f"{name} = {_deg(value)} is outside [-180, 180] deg")
    return float(value)


def _optional(name: str, value: float, default: float, upper: float, unit: str) -> float:
    """NaN or 0 -> default; otherwise finite, > 0 and at most ``upper``."""
    if math.isnan(value) or value == 0.0:
        return default
    if not math.isfinite(value) or value < 0.0:
        raise RequestError(f"{name} must be a finite number > 0 (or 0/NaN for the default "
                       f"{default:g} {unit}), got {value}")
    if value > upper:
        raise RequestError(f"{name} = {value:g} {unit} is above the accepted maximum {upper:g}")
    return float(value)


def plan(
    theta_initial: float,
    theta_goal: float,
    pitch: float,
    gain: float,
    impact: float,
    tolerance: float,
    timeout: float,
    bar: BarParams,
    cfg: ControllerConfig,
    travel: Travel | None = None,
    friction: bool = True,
    arm: ArmSpec | None = None,
) -> RegraspPlan:
    """Check a request and fill in the defaults; raises :class:`RequestError` with the reason.

    With ``travel`` (the arm's pivot range per pitch) the pitch is judged against the whole
    range, and the start of the pivot is placed so that the swing's predicted excursion
    fits in it; without it, against +-``cfg.reach_limit_m`` around the default start.
    ``friction`` is the simulator's ``sim.friction_enabled``: the model rollouts must swing
    as the simulator will, or a frictionless swing outgrows the travel planned for it.

    ``arm`` (the simulator's gripper length and singularity margin, ``limits.ArmSpec``):
    the arm's line per pitch (the default pivot's height, its travel window). With
    ``cfg.arm_limits == 'urdf'`` the pitch and the start are chosen by
    ``pitch.select_placement`` (the speed- and torque-limited law rolled out at the real
    positions; refusal ``ARM_LIMIT`` names the joint), else as without limits, on
    ``arm``'s travel when ``travel`` is not given.
    """
    theta_o = _angle("theta_initial", theta_initial)
    theta_d = _angle("theta_goal", theta_goal)
    if not math.isnan(pitch):
        pitch = _angle("pitch", pitch)
    gain = _optional("gain", gain, cfg.gain, MAX_GAIN, "m s^-1 J^-1")
    impact = _optional("impact", impact, cfg.impact, cfg.accel_limit, "m/s^2")
    tolerance = _optional("tolerance", tolerance, cfg.tolerance, MAX_TOLERANCE, "")
    timeout = _optional("timeout", timeout, cfg.timeout_s, MAX_TIMEOUT_S, "s")
    if abs(wrap_angle(theta_d - theta_o)) < 1e-9:
        raise RequestError(f"theta_goal {_deg(theta_d)} equals theta_initial: there is "
                           "nothing to regrasp", Reason.NOTHING_TO_REGRASP)
    # The pitch checks roll the controller out on the model: use the request's own tuning.
    tuned = _tuned(cfg, gain, impact, tolerance, timeout)
    if arm is not None and cfg.arm_limits == "urdf":
        return _plan_limited(theta_o, theta_d, pitch, gain, impact, tolerance, timeout, bar,
                             tuned, arm, friction)
    if arm is not None and travel is None:
        def travel(psi: float) -> tuple[float, float]:
            return arm.window(psi, arm.default_height(psi))
    reach = None
    if travel is not None:
        lo, hi = travel(0.0 if math.isnan(pitch) else pitch)
        reach = (-(hi - lo), hi - lo)  # any start: only the width is a limit yet
    psi, reason = _pitch(theta_o, theta_d, pitch, bar, tuned, reach, friction)
    pivot_x = math.nan if travel is None else _place(theta_o, theta_d, psi, bar, tuned, travel,
                                                     friction)
    line = {}
    if arm is not None:
        z = arm.default_height(psi)
        lo, hi = arm.window(psi, z)
        line = {"pivot_height": z, "gripper_length": arm.gripper_length, "travel_min": lo,
                "travel_max": hi}
    return RegraspPlan(theta_o, theta_d, psi, reason, gain, impact, tolerance, timeout,
                       pivot_x, **line)


def _plan_limited(theta_o: float, theta_d: float, pitch: float, gain: float, impact: float,
                  tolerance: float, timeout: float, bar: BarParams, cfg: ControllerConfig,
                  arm: ArmSpec, friction: bool) -> RegraspPlan:
    choice = select_placement(theta_o, theta_d, pitch, bar, cfg, arm, friction)
    p = choice.placement
    if p is None:
        what = ("no usable pitch for" if math.isnan(pitch)
                else f"pitch {_deg(pitch)} cannot regrasp")
        raise RequestError(f"{what} {_deg(theta_o)} -> {_deg(theta_d)} "
                           f"within the arm's limits: {choice.text}", choice.reason)
    how = "chosen automatically: " if math.isnan(pitch) else ""
    return RegraspPlan(theta_o, theta_d, p.psi, how + choice.text, gain, impact, tolerance,
                       timeout, p.pivot_x, math.nan, p.pivot_z, arm.gripper_length,
                       p.window[0], p.window[1])


def _place(theta_o: float, theta_d: float, psi: float, bar: BarParams,
           cfg: ControllerConfig, travel: Travel, friction: bool) -> float:
    """Start x of the pivot centring the predicted excursion in the arm's range."""
    lo, hi = rollout(theta_o, theta_d, psi, bar, cfg, friction=friction).pivot_excursion
    x_min, x_max = travel(psi)
    x_min, x_max = x_min + PLACEMENT_MARGIN_M, x_max - PLACEMENT_MARGIN_M
    need, room = hi - lo, x_max - x_min
    if need > room:
        raise RequestError(f"the swing needs {need:.3f} m of horizontal pivot travel; at "
                           f"pitch {_deg(psi)} the arm has {room:.3f} m", Reason.TRAVEL)
    return x_min - lo + 0.5 * (room - need)


def _tuned(cfg: ControllerConfig, gain: float, impact: float, tolerance: float,
           timeout: float) -> ControllerConfig:
    return replace(cfg, gain=gain, impact=impact, tolerance=tolerance, timeout_s=timeout)


def _pitch(theta_o: float, theta_d: float, pitch: float, bar: BarParams,
           cfg: ControllerConfig, reach: tuple[float, float] | None,
           friction: bool) -> tuple[float, str]:
    if math.isnan(pitch):
        choice = select_pitch(theta_o, theta_d, bar, cfg, reach=reach, friction=friction)
        psi, reason = choice[0], choice[1]
        if psi is None:
            raise RequestError(f"no usable pitch for {_deg(theta_o)} -> {_deg(theta_d)}: "
                               f"{reason}", _code(choice, Reason.NO_PITCH))
        return psi, f"chosen automatically: {reason}"
    psi = pitch
    check = check_pitch(theta_o, theta_d, psi, bar, cfg, reach=reach, friction=friction)
    ok, reason = check[0], check[1]
    if not ok:
        fallback = Reason.PITCH_REFUSED if not assess(theta_o, theta_d, psi, bar, cfg).ok \
            else Reason.ROLLOUT_FAILS
        raise RequestError(f"pitch {_deg(psi)} cannot regrasp {_deg(theta_o)} -> "
                           f"{_deg(theta_d)}: {reason}", _code(check, fallback))
    return psi, reason


def _code(verdict: tuple, fallback: Reason) -> Reason:
    """The refusal code pitch.py gives with its verdict (its ``reason`` field, where it
    names the failed check: ENERGY_GAP ... TRAVEL), else ``fallback``: which stage failed
    (an analytic check, eqs. 23-26 and the added ones, or the model rollout), decided from
    the structure, never read from the words."""
    code = getattr(verdict, "reason", None)
    return Reason(code) if code is not None and code != Reason.NONE else fallback
