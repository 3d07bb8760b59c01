"""One regrasp headless, on the library: plan, simulate, judge; one row of results.

Pure library (no rclpy): what the supervisor + simulator + controller nodes do for one
request, in one process, for sweeps and benchmarks (``scripts/sweep``,
``scripts/robustness``). :func:`run_regrasp` is the entry point:

1. Plan (Algorithm 1 line 1 and the start of the pivot), as the supervisor does:
   ``request.plan`` with the arm's travel per pitch (``swingup_core.arm.travel_limits`` on the
   line of ``arm.default_pivot``, within the simulator's ``singularity_margin``), so the
   predicted excursion is centred in the arm's horizontal range. The plan uses the bar the
   *controller* believes in: its bar file (``bar``), scaled by the model mismatch of the
   imperfections. A refused request is outcome ``rejected``.
2. Simulate: :class:`~swingup_sim.simulator.Simulator` with the true bar, ``true_bar``
   (issue 13's unknown bar: a bar file that differs from the controller's, as
   ``scripts/demo --true-bar FILE`` gives the simulator node; by default ``bar``), friction
   as in ``sim_cfg`` (on by default), seen and driven through
   :class:`~swingup_sim.imperfections.ImperfectPlant` when an imperfection is on; the
   controller is ``estimator.make_controller`` (Algorithm 1, behind the EKF if asked), in
   lockstep through ``rollout.run``.
With ``identify`` (issue 13), step 1 is preceded by the probe of
``swingup_controller.identification`` on the simulator (at the default pivot, the plan's
pitch, the same imperfections): the plan then uses the identified bar, from the angle the
probe left the bar at (measured), and the regrasp starts there. Between the probe and the
regrasp the simulator is reset at the plan's pivot with the bar at that (true) angle: the
arm carrying the clamped bar to the start, which does not move it in the jaws, is not
simulated.

3. Judge on the simulator's *true* state: ``success`` is DONE with the bar within
   ``SUCCESS_ANGLE`` of the goal, slower than ``SUCCESS_RATE``, and no linear slip (as
   test_ctrl_grid); anything else is ``failed``. A simulator fault (``Simulator.fault``:
   a protective stop at a joint's velocity limit, the workspace edge) ends the run at once
   as ``failed`` with its code (:data:`FAULT_CODES`) and sentence, as the supervisor ends a
   regrasp on HELD. Every run the simulator ran carries its limit figures
   (:func:`limit_figures`: ``Simulator.stats``). Why is a reason code (``reason_code``,
   labelled ``kind`` by :data:`LABELS`), the code the planner or Algorithm 1
   gives, never read from the sentence.

Times are sim times; nothing here measures wall-clock time.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

from swingup_controller.algorithm import Phase, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.estimator import make_controller
from swingup_controller.identification import ProbeConfig, identify, run_probe
from swingup_controller.limits import ArmSpec
from swingup_controller.outcome import Reason
from swingup_controller.request import RegraspPlan, RequestError, plan
from swingup_controller.rollout import run
from swingup_core import arm as arm_model
from swingup_core.bar import BarParams, wrap_angle
from swingup_sim.imperfections import Imperfections, ImperfectPlant
from swingup_sim.simulator import RunStats, SimConfig, Simulator, WorkspaceError

#: A success ends within this of the goal (rad) ...
SUCCESS_ANGLE = math.radians(0.5)
#: ... slower than this (rad/s).
SUCCESS_RATE = 0.05
#: Sim time beyond the controller's own timeouts before a run is cut, s.
EXTRA_TIME_S = 0.5
OUTCOMES = ("success", "rejected", "failed")
#: The one place that says how each reason code (``swingup_controller.outcome.Reason``) is
#: labelled in a row's ``kind`` and the sweep's legend (in code order: the legend's order).
LABELS: dict[Reason, str] = {
    Reason.NONE: "done",
    Reason.BAD_REQUEST: "bad request",
    Reason.BUSY: "busy",
    Reason.NOTHING_TO_REGRASP: "nothing to regrasp",
    Reason.NO_PITCH: "no pitch",
    Reason.TRAVEL: "travel",
    Reason.ENERGY_GAP: "energy gap (23)/(25)",
    Reason.GOAL_NEAR_UPRIGHT: "goal near upright (24)",
    Reason.SAME_SIDE: "same side (26)",
    Reason.NO_BREAKAWAY: "no breakaway",
    Reason.WOULD_STICK: "would stick",
    Reason.ROLLOUT_FAILS: "model rollout fails",
    Reason.PITCH_REFUSED: "pitch refused",
    Reason.UNAVAILABLE: "unavailable",
    Reason.ARM_LIMIT: "arm limit",
    Reason.NO_CATCH: "no catch (timeout)",
    Reason.NOT_SETTLED: "not settled (timeout)",
    Reason.LINEAR_SLIP: "linear slip",
    Reason.CLAMP_LOST: "clamp lost",
    Reason.WORKSPACE: "workspace",
    Reason.INACCURATE: "inaccurate",
    Reason.LOST_STATE: "lost state",
    Reason.PROTECTIVE_STOP: "protective stop",
    Reason.CONTROLLER_LOST: "controller lost",
    Reason.SIMULATOR_LOST: "simulator lost",
    Reason.CANCELED: "cancelled",
    Reason.INTERNAL_ERROR: "internal error",
    Reason.OTHER: "other",
}
#: ``kind`` values (why), by outcome, in the order the sweep's legend lists them.
KINDS = {
    "success": (LABELS[Reason.NONE],),
    "rejected": tuple(label for code, label in LABELS.items() if code.is_refusal),
    "failed": tuple(label for code, label in LABELS.items() if code.is_failure),
}
#: The columns of a row, in CSV order.
FIELDS = (
    "theta_initial_deg", "theta_goal_deg", "outcome", "kind", "reason", "pitch_deg",
    "pivot_x_m", "catch_time_s", "peak_pivot_acceleration_m_s2",
    "peak_realised_acceleration_m_s2", "final_error_deg", "final_theta_dot_rad_s",
    "linear_slip_steps", "peak_joint_speed_ratio", "peak_joint_effort_ratio", "limiting_joint",
    "nu_ratio_measured", "peak_swing_force_n", "min_grip_ratio", "sim_time_s", "estimator",
    "reason_code",
)

#: The extra columns of a row with ``identify``: the identified bar with its 1-sigma, the
#: probe's time and travel and the angle it left the bar at (the regrasp's start).
IDENTIFIED_FIELDS = (
    "identified_mass", "identified_mass_sigma", "identified_inertia",
    "identified_inertia_sigma", "identified_com_offset", "identified_com_offset_sigma",
    "identified_nu", "identified_nu_sigma", "probe_time_s", "probe_travel_m",
    "start_after_probe_deg",
)

Travel = Callable[[float], tuple[float, float]]
#: A simulator fault (``Simulator.fault``'s ``kind``) as the reason code of the row.
FAULT_CODES = {"protective_stop": Reason.PROTECTIVE_STOP, "workspace": Reason.WORKSPACE}


class _FaultError(Exception):
    """Ends a run the simulator has stopped (its ``fault``), as the supervisor does on HELD."""


@functools.lru_cache(maxsize=8)
def _geometry(gripper_length: float) -> arm_model.PlanarGeometry:
    return arm_model.build_arm(BarParams(), gripper_length).geometry


def travel_function(sim_cfg: SimConfig) -> Travel:
    """psi -> (x_min, x_max): the pivot's horizontal range on the simulator's start line
    (``arm.default_pivot``'s height) within ``singularity_margin``, as the supervisor's."""
    geo = _geometry(sim_cfg.gripper_length)
    margin = sim_cfg.singularity_margin

    def travel(psi: float) -> tuple[float, float]:
        _, z = arm_model.default_pivot(geo, psi)
        return arm_model.travel_limits(geo, z, psi, margin)

    return travel


def _planning_config(cfg: ControllerConfig) -> ControllerConfig:
    """``cfg`` without the estimator's settings (the plan does not depend on them)."""
    defaults = ControllerConfig()
    names = [f.name for f in dataclasses.fields(cfg) if f.name.startswith("estimator")]
    return dataclasses.replace(cfg, **{n: getattr(defaults, n) for n in names})


@functools.lru_cache(maxsize=4096)
def _plan_cached(theta_o: float, theta_d: float, pitch: float | None, bar: BarParams,
                 cfg: ControllerConfig, sim_cfg: SimConfig) -> RegraspPlan | RequestError:
    psi = math.nan if pitch is None else pitch
    try:
        return plan(theta_o, theta_d, psi, math.nan, math.nan, math.nan, math.nan, bar,
                    cfg, travel_function(sim_cfg), friction=sim_cfg.friction_enabled,
                    arm=ArmSpec(sim_cfg.gripper_length, sim_cfg.singularity_margin,
                                bar.gravity))
    except RequestError as exc:
        return exc  # kept whole: its sentence and its reason code


def plan_regrasp(theta_o: float, theta_d: float, pitch: float | None, bar: BarParams,
                 cfg: ControllerConfig, sim_cfg: SimConfig) -> RegraspPlan:
    """``request.plan`` with the arm's travel (cached per process: sweeps repeat plans).

    ``pitch`` None or NaN: chosen automatically. Raises RequestError with the reason.
    """
    psi = None if pitch is None or math.isnan(pitch) else float(pitch)  # NaN is no cache key
    result = _plan_cached(float(theta_o), float(theta_d), psi, bar, _planning_config(cfg),
                          sim_cfg)
    if isinstance(result, RequestError):
        raise result.with_traceback(None)  # the cached refusal, without the last raise's
    return result


@functools.lru_cache(maxsize=8)
def _simulator(bar: BarParams, sim_cfg: SimConfig) -> Simulator:
    """One simulator per (bar, config) and process: building the Pinocchio model costs more
    than a reset, and every reset starts a clean episode."""
    return Simulator(bar, sim_cfg)


def code_of(source: Any) -> Reason | None:
    """The reason code ``source`` carries in its ``reason`` (a RequestError, Algorithm 1's
    Record, a RolloutResult, a PitchCheck/PitchChoice), None if it has none."""
    value = getattr(source, "reason", None)
    return value if isinstance(value, Reason) else None


def refusal_code(exc: RequestError) -> Reason:
    """Why the planner refused: the code its RequestError carries."""
    code = code_of(exc)
    return code if code is not None else Reason.PITCH_REFUSED


def failure_code(source: Any) -> Reason:
    """Why Algorithm 1 aborted: the code of its record (``source``); OTHER without one,
    never guessed from the words."""
    code = code_of(source)
    return code if code is not None else Reason.OTHER


def limit_figures(stats: RunStats) -> dict[str, Any]:
    """A run's closeness to the arm's URDF limits, as a row's columns."""
    return {"peak_joint_speed_ratio": stats.peak_speed_ratio,
            "peak_joint_effort_ratio": stats.peak_effort_ratio,
            "limiting_joint": stats.limiting_joint}


def _row(theta_o: float, theta_d: float, estimator: str, code: Reason,
         **values: Any) -> dict[str, Any]:
    """One row; ``outcome`` and ``kind`` follow from the reason ``code``."""
    outcome = "success" if code == Reason.NONE else (
        "rejected" if code.is_refusal else "failed")
    row: dict[str, Any] = dict.fromkeys(FIELDS, math.nan)
    row.update(theta_initial_deg=math.degrees(theta_o), theta_goal_deg=math.degrees(theta_d),
               reason="", limiting_joint="", linear_slip_steps=0, estimator=estimator,
               outcome=outcome, kind=LABELS[code], reason_code=code.name)
    row.update(values)
    return row


def at_rate(control_dt: float, sim_cfg: SimConfig | None = None,
            ctrl_cfg: ControllerConfig | None = None) -> tuple[SimConfig, ControllerConfig]:
    """``sim_cfg`` and ``ctrl_cfg`` (defaults: the shipped ones) with one control period,
    ``control_dt`` s (the simulator's ``control_dt``, the controller's ``control_period_s``:
    one lockstep step), the physics substep unchanged. ValueError if ``control_dt`` is not a
    whole number of the simulator's substeps."""
    sim_cfg = dataclasses.replace(sim_cfg if sim_cfg is not None else SimConfig(),
                                  control_dt=control_dt)
    ctrl_cfg = dataclasses.replace(ctrl_cfg if ctrl_cfg is not None else ControllerConfig(),
                                   control_period_s=control_dt)
    return sim_cfg, ctrl_cfg


def calibrated(cfg: ControllerConfig, imperfections: Imperfections | None) -> ControllerConfig:
    """``cfg`` with the EKF told the sensors' specification: the imposed theta noise std
    (floored at ``cfg``'s), the theta_dot noise std (the rate is then fused; with none
    imposed ``cfg``'s ``estimator_rate_std`` stays) and the latency. The model mismatch and
    the actuation imperfections are *not* passed on (the controller does not know them)."""
    if imperfections is None:
        return cfg
    imp = imperfections
    rate_std = imp.theta_dot_noise_std or cfg.estimator_rate_std
    return dataclasses.replace(
        cfg,
        estimator_theta_std=max(cfg.estimator_theta_std, imp.theta_noise_std),
        estimator_rate_std=rate_std,
        estimator_latency_s=imp.latency_s,
    )


def _probe(theta_o: float, theta_d: float, pitch: float | None, bar: BarParams,
           believed: BarParams, ctrl_cfg: ControllerConfig, sim_cfg: SimConfig,
           imp: Imperfections) -> tuple[float, BarParams, dict[str, Any]]:
    """The identification probe before the plan: (the bar's true angle after it, the
    identified bar, {"measured": that angle as sensed, "fields": the IDENTIFIED_FIELDS}).

    At ``pitch``, or the one the plan with the ``believed`` bar would choose; raises
    RequestError (that plan refused), ValueError or RuntimeError (the probe's own).
    """
    if pitch is None or math.isnan(pitch):
        pitch = plan_regrasp(theta_o, theta_d, None, believed, ctrl_cfg, sim_cfg).pitch
    sim = _simulator(bar, sim_cfg)
    plant = ImperfectPlant(sim, imp) if imp.plant_active else sim
    plant.reset(theta_o, pitch)
    cfg = ProbeConfig()
    data = run_probe(plant, cfg, believed)
    found = identify(arm_model.build_arm(believed, sim_cfg.gripper_length), data, cfg,
                     believed)
    fields = {f"identified_{k}": v for k, v in found.as_dict().items()}
    fields.update(probe_time_s=found.probe_time_s, probe_travel_m=found.probe_travel_m,
                  start_after_probe_deg=math.degrees(sim.state.theta))
    return sim.state.theta, found.bar_params(believed), {"measured": data.final_theta,
                                                        "fields": fields}


def run_regrasp(
    theta_o: float,
    theta_d: float,
    pitch: float | None = None,
    bar: BarParams | None = None,
    sim_cfg: SimConfig | None = None,
    ctrl_cfg: ControllerConfig | None = None,
    imperfections: Imperfections | None = None,
    estimator: bool | str | None = False,
    max_time: float | None = None,
    identify_bar: bool = False,
    true_bar: BarParams | None = None,
) -> dict[str, Any]:
    """One regrasp from ``theta_o`` to ``theta_d`` (rad), headless; returns one row.

    Arguments (SI units, radians):

    - ``pitch``: the gripper pitch psi; None (or NaN) = chosen automatically (Algorithm 1
      line 1 by ``pitch.select_pitch``, as the supervisor does).
    - ``bar``: the controller's bar, its ``config/bar.yaml`` (default the shipped one,
      ``BarParams()``: the paper's); also the simulator's unless ``true_bar`` is given.
    - ``true_bar``: the simulator's bar when it differs from the controller's (a true-bar
      file, ``swingup_core.bar.load_bar_file``); the controller still plans and runs with
      ``bar`` (or what the probe finds, with ``identify_bar``). None: ``bar``.
    - ``sim_cfg``: the simulator (default ``SimConfig()``: friction on, default pivot line;
      ``torque_limit_scale`` for the URDF torque limits).
    - ``ctrl_cfg``: the controller (default ``ControllerConfig()``).
    - ``imperfections``: sensing/actuation imperfections and the controller's model
      mismatch (default none).
    - ``estimator``: True or 'ekf' runs Algorithm 1 behind the EKF (``estimator``), False or
      'none' without it (either overrides ``ctrl_cfg.estimator``); None keeps
      ``ctrl_cfg.estimator``. The EKF's settings are ``ctrl_cfg``'s (see :func:`calibrated`).
    - ``max_time``: sim time before the run is cut (default the controller's timeouts +
      ``EXTRA_TIME_S``).
    - ``identify_bar``: probe the bar first and plan with what the probe found (module
      doc); the row then also has the :data:`IDENTIFIED_FIELDS`.

    Returns a dict with the keys :data:`FIELDS`: angles in degrees, ``outcome`` in
    :data:`OUTCOMES`, ``reason_code`` (why: the name of a ``swingup_controller.outcome.Reason``),
    ``kind`` (that code's label in :data:`LABELS`), ``reason`` (the planner's or the
    controller's words), ``pitch_deg``, ``pivot_x_m`` (start), ``catch_time_s`` (from the
    request: the impact's start on the paper's gripper; through a lagging one the jaws
    open first), ``peak_pivot_acceleration_m_s2`` (largest commanded |a|),
    ``peak_realised_acceleration_m_s2`` (largest |a| the arm realised, per period),
    ``final_error_deg`` (true theta - theta_d at the end, wrapped), ``final_theta_dot_rad_s``,
    ``linear_slip_steps``, ``peak_joint_speed_ratio`` and ``peak_joint_effort_ratio`` (the
    largest peak |joint velocity| / URDF velocityLimit and |joint torque| / effortLimit of the
    arm joints: 1.0 is the limit), ``limiting_joint`` (the arm joint with the largest of
    those ratios; ``Simulator.stats``), ``nu_ratio_measured`` (the controller's measured nu /
    its bar file's, ``Record.nu_ratio_measured``), ``peak_swing_force_n`` (the largest per-jaw
    force commanded in the impact and the swing), ``min_grip_ratio`` (the least linear capacity
    2 mu f_N of the jaws' *actual* force over the grip reaction, over the run's substeps:
    below 1 is linear slip; ``RunStats.min_grip_ratio``), ``sim_time_s``, ``estimator``.
    Values that do not apply are NaN (``limiting_joint``: empty).
    """
    bar = bar if bar is not None else BarParams()
    sim_bar = true_bar if true_bar is not None else bar
    sim_cfg = sim_cfg if sim_cfg is not None else SimConfig()
    ctrl_cfg = ctrl_cfg if ctrl_cfg is not None else ControllerConfig()
    imp = imperfections if imperfections is not None else Imperfections()
    if estimator is not None:
        choice = ("ekf" if estimator else "none") if isinstance(estimator, bool) else estimator
        ctrl_cfg = dataclasses.replace(ctrl_cfg, estimator=choice)
    ctrl_bar = imp.controller_bar(bar)
    start, probed = theta_o, {}
    try:
        if identify_bar:
            start, ctrl_bar, probed = _probe(theta_o, theta_d, pitch, sim_bar, ctrl_bar,
                                             ctrl_cfg, sim_cfg, imp)
        regrasp = plan_regrasp(probed.get("measured", start), theta_d, pitch, ctrl_bar,
                               ctrl_cfg, sim_cfg)
    except RequestError as exc:  # the probe's figures kept: where it left the bar, what it found
        return _row(theta_o, theta_d, ctrl_cfg.estimator, refusal_code(exc), reason=str(exc),
                    pitch_deg=math.nan if pitch is None else math.degrees(pitch),
                    **probed.get("fields", {}))
    except (ValueError, RuntimeError) as exc:  # the probe could not run or finish
        return _row(theta_o, theta_d, ctrl_cfg.estimator, Reason.OTHER, reason=f"probe: {exc}",
                    pitch_deg=math.nan if pitch is None else math.degrees(pitch))
    common = {"pitch_deg": math.degrees(regrasp.pitch), "pivot_x_m": regrasp.pivot_x,
              **probed.get("fields", {})}
    sim = _simulator(sim_bar, sim_cfg)
    plant = ImperfectPlant(sim, imp) if imp.plant_active else sim
    try:
        initial = start if identify_bar else regrasp.theta_initial
        plant.reset(initial, regrasp.pitch, regrasp.theta_goal, regrasp.pivot_x)
    except ValueError as exc:
        return _row(theta_o, theta_d, ctrl_cfg.estimator, Reason.OTHER, reason=f"reset: {exc}",
                    **common)
    controller = make_controller(ctrl_bar, ctrl_cfg)
    goal = RegraspGoal(plant.state.episode, regrasp.theta_goal, regrasp.pitch,
                       **regrasp.goal_fields())
    peak = [0.0]

    def watch(state: Any, _cmd: Any) -> None:
        peak[0] = max(peak[0], abs(state.pivot_acceleration))
        fault = sim.fault  # a protective stop (the limits) or the edge
        if fault is not None:
            raise _FaultError(fault)

    limit = max_time if max_time is not None else (
        ctrl_cfg.timeout_s + ctrl_cfg.settle_timeout_s + EXTRA_TIME_S)
    try:
        result = run(controller, plant, goal, limit, observer=watch)
        phase, reason = result.phase, result.text
        code = (failure_code(controller.record) if phase == Phase.ABORTED
                else Reason.NO_CATCH)  # not DONE either: cut at ``limit``
    except WorkspaceError as exc:  # the simulator's: the arm left its workspace
        phase, reason, code = Phase.ABORTED, f"workspace: {exc}", Reason.WORKSPACE
    except _FaultError as stop:
        fault = stop.args[0]
        phase, reason = Phase.ABORTED, fault.text
        code = FAULT_CODES.get(fault.kind, Reason.OTHER)
    true = sim.state
    rec = controller.record
    error = float(wrap_angle(true.theta - theta_d))
    values = {
        **common,
        "catch_time_s": rec.catch_time,
        "peak_pivot_acceleration_m_s2": rec.peak_pivot_acceleration,
        "peak_realised_acceleration_m_s2": peak[0],
        "final_error_deg": math.degrees(error),
        "final_theta_dot_rad_s": true.theta_dot,
        "linear_slip_steps": true.linear_slip_count,
        "nu_ratio_measured": rec.nu_ratio_measured,
        **limit_figures(sim.stats),
        "peak_swing_force_n": rec.peak_swing_force,
        "min_grip_ratio": sim.stats.min_grip_ratio,
        "sim_time_s": true.t,
    }
    if phase == Phase.DONE:
        bad = (abs(error) > SUCCESS_ANGLE or abs(true.theta_dot) > SUCCESS_RATE
               or true.linear_slip_count > 0)
        if not bad:
            return _row(theta_o, theta_d, ctrl_cfg.estimator, Reason.NONE, reason="done",
                        **values)
        code = Reason.LINEAR_SLIP if true.linear_slip_count > 0 else Reason.INACCURATE
        reason = (f"final error {math.degrees(error):+.3f} deg, {true.theta_dot:+.3f} rad/s, "
                  f"{true.linear_slip_count} linear slip steps")
    return _row(theta_o, theta_d, ctrl_cfg.estimator, code, reason=reason, **values)


__all__ = ["FIELDS", "IDENTIFIED_FIELDS", "KINDS", "LABELS", "OUTCOMES", "calibrated",
           "code_of", "failure_code", "limit_figures", "plan_regrasp", "refusal_code",
           "run_regrasp", "travel_function"]
