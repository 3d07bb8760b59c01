"""Pitch selection, Algorithm 1 line 1: constraints (23)-(26) and an automatic choice.

The pitch psi is constant through the regrasp and sets phi_o = theta_o + psi and
phi_d = theta_d + psi (line 2). :func:`check_pitch` tells whether a pitch is usable and why
not; :func:`select_pitch` chooses one when the caller leaves it open. Angles are wrapped to
(-pi, pi] (``bar.wrap``); psi = 0 is the gripper pointing up.

Constraints, in the order checked (the first failure is the reason given):

1. The paper's case split: swing-up (23) E(phi_d, 0) > E(phi_o, 0), swing-down (25) the
   reverse. Added: the gap |E_d - E_o| must be at least ``min_energy_gap`` of the energy
   range 2 m g l (a nearly level regrasp leaves the law, eq. 18, almost nothing to do and
   the impact alone decides where the bar goes).
2. Swing-up: (24) |phi_d| >= lambda (the bar must not reach the upright and fall over).
   Departure: also required for swing-down, where a goal near the upright is as hard to
   catch.
3. Swing-down: (26) sgn(phi_o) != sgn(phi_d) (the bar passes the bottom and arrives at the
   goal rising, so it can arrive at rest).
4. Added, from the friction model (eqs. 4, 11): the bar must break free at the impact,
   |tau_t(phi_o, a(0))| > 2 gamma f_N(eq. 11), or it never starts; and gravity at the goal
   must exceed the static capacity under the swing grip by ``STICK_MARGIN``, or the bar can
   stick near (not at) the goal, where the energy law has no authority left (a = 0 when
   phi_dot = 0) and the regrasp stalls. This excludes goals within a few degrees of the
   bottom.
5. Added (with ``rollout=True``): a closed-loop run of the controller on the fast model of
   ``swingup_controller.rollout`` (with friction or without, ``friction``, as the simulator
   has it) must reach DONE, and the horizontal pivot excursion from the start, x - x_0
   including the brake, must stay within the arm's reach:
   +-``reach_limit_m`` by default (the simulator's UR5 at its default pivot has 0.37 m
   either way), or the (lowest, highest) x - x_0 the caller passes as ``reach`` (e.g. from
   ``Simulator.travel_limits`` and the start pivot).

Criterion of :func:`select_pitch` (documented choice, the paper leaves psi to the user):
candidates on a grid of ``pitch_step_rad`` in (-pi, pi] that pass 1-4 are ranked by their
smallest *relative* margin (maximin), each margin being (value - threshold) / threshold:
the goal's distance from the upright against lambda, the energy gap against its minimum,
gravity at the goal against the stick limit, the impact's torque against breakaway. The
candidates are rolled out (5) in that order, at most ``pitch_rollouts`` of them, until
three pass; among those the one whose smallest margin, now including the reach margin
(reach - excursion) / reach, is largest is returned. A rollout stops as soon as the pivot
leaves the reach, so rejected candidates are cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from swingup_controller.algorithm import Phase, RegraspController, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.impact import impact_acceleration
from swingup_controller.outcome import Reason
from swingup_controller.rollout import ModelPlant, RolloutResult, run
from swingup_core.bar import (
    BarParams,
    angular_acceleration,
    drive_torque,
    grip_force,
    sign,
    wrap,
)

#: Gravity at the goal must exceed the static capacity under the swing grip by this factor.
STICK_MARGIN = 2.0
#: select_pitch stops after this many candidates passed their rollout and takes the best.
ACCEPTED_ROLLOUTS = 3
#: Breakaway at the impact needs the net torque above the static capacity by this factor.
BREAKAWAY_MARGIN = 1.2


@dataclass(frozen=True)
class PitchAssessment:
    """Result of the analytic checks 1-4 for one pitch."""

    ok: bool
    text: str  # why, in words
    margin: float  # smallest relative margin (maximin score); -inf when not ok
    swing_up: bool
    reason: Reason = Reason.NONE  # the first check that fails (NONE when ok)


class PitchCheck(NamedTuple):
    """:func:`check_pitch`'s answer: usable or not, why in words, and the refusal's code."""

    ok: bool
    text: str
    reason: Reason  # NONE when ok


class PitchChoice(NamedTuple):
    """:func:`select_pitch`'s answer: the pitch (None: none usable), why, the refusal's code."""

    pitch: float | None
    text: str
    reason: Reason  # NONE when a pitch was chosen


def _gap(phi_o: float, phi_d: float) -> float:
    """(E_d - E_o) / (2 m g l) for the bar at rest: (cos phi_d - cos phi_o) / 2."""
    return 0.5 * (math.cos(phi_d) - math.cos(phi_o))


def _static_ratio(bar: BarParams, phi: float, a: float, physical: bool) -> float:
    """|tau_t| at rest over the static capacity 2 gamma f_N under the eq. (11) grip."""
    tau_t = drive_torque(bar, phi, a)
    phi_ddot = angular_acceleration(bar, phi, a, 0.0)
    force = grip_force(bar, phi, 0.0, phi_ddot, a, physical)
    capacity = 2.0 * bar.gamma * force
    return math.inf if capacity <= 0.0 else abs(tau_t) / capacity


def assess(theta_o: float, theta_d: float, psi: float, bar: BarParams,
           cfg: ControllerConfig) -> PitchAssessment:
    """Checks 1-4 (no rollout) with the smallest relative margin."""
    if not all(math.isfinite(v) for v in (theta_o, theta_d, psi)):
        return PitchAssessment(False, "theta_initial, theta_goal and pitch must be finite",
                               -math.inf, False, Reason.BAD_REQUEST)
    phi_o, phi_d = wrap(theta_o + psi), wrap(theta_d + psi)
    where = (f"psi {math.degrees(wrap(psi)):.1f} deg: phi_o {math.degrees(phi_o):.1f}, "
             f"phi_d {math.degrees(phi_d):.1f} deg")
    gap = _gap(phi_o, phi_d)
    up = gap > 0.0
    if gap == 0.0 or abs(gap) < cfg.min_energy_gap:
        return _fail(Reason.ENERGY_GAP, f"{where}: neither (23) nor (25) holds with the least "
                     f"energy gap (|E_d - E_o| = {abs(gap):.3f} of 2mgl < "
                     f"{cfg.min_energy_gap:.3f})", up)
    if abs(phi_d) < cfg.lambda_rad:
        eq = "(24)" if up else "(24) (applied to swing-down too)"
        return _fail(Reason.GOAL_NEAR_UPRIGHT,
                     f"{where}: {eq} fails, goal {math.degrees(abs(phi_d)):.1f} deg from "
                     f"upright < lambda {math.degrees(cfg.lambda_rad):.1f} deg", up)
    if not up and sign(phi_o) == sign(phi_d):
        return _fail(Reason.SAME_SIDE,
                     f"{where}: swing-down but (26) fails, phi_o and phi_d on the same side "
                     "of the vertical", up)
    a0 = impact_acceleration(cfg.impact, phi_o, phi_d)
    breakaway = _static_ratio(bar, phi_o, a0, cfg.physical_slip)
    if breakaway < BREAKAWAY_MARGIN:
        return _fail(Reason.NO_BREAKAWAY,
                     f"{where}: the impact cannot break the bar free (|tau_t| is "
                     f"{breakaway:.2f} x the static capacity)", up)
    stick = _static_ratio(bar, phi_d, 0.0, cfg.physical_slip)
    if stick < STICK_MARGIN:
        return _fail(Reason.WOULD_STICK,
                     f"{where}: the bar could stick short of the goal (gravity there is "
                     f"{stick:.2f} x the static capacity < {STICK_MARGIN})", up)
    margins = (
        (abs(phi_d) - cfg.lambda_rad) / cfg.lambda_rad,
        (abs(gap) - cfg.min_energy_gap) / max(cfg.min_energy_gap, 0.01),
        (stick - STICK_MARGIN) / STICK_MARGIN,
        (breakaway - BREAKAWAY_MARGIN) / BREAKAWAY_MARGIN,
    )
    kind = "swing-up (23)-(24)" if up else "swing-down (25)-(26)"
    return PitchAssessment(True, f"{where}: {kind} hold", min(margins), up)


def _fail(reason: Reason, text: str, up: bool) -> PitchAssessment:
    return PitchAssessment(False, text, -math.inf, up, reason)


Reach = tuple[float, float]


def default_reach(cfg: ControllerConfig) -> Reach:
    """(lowest, highest) x - x_0 allowed: +-``reach_limit_m``."""
    return -cfg.reach_limit_m, cfg.reach_limit_m



def model_plant(bar: BarParams, cfg: ControllerConfig, friction: bool) -> ModelPlant:
    """The planner's fast model, with the controller's model of its gripper."""
    return ModelPlant(bar, friction=friction, period=cfg.control_period_s,
                      gripper_tau=cfg.gripper_tau_s, gripper_delay=cfg.gripper_delay_s,
                      reset_force=cfg.max_normal_force)

def rollout(theta_o: float, theta_d: float, psi: float, bar: BarParams,
            cfg: ControllerConfig, reach: Reach = (-math.inf, math.inf),
            friction: bool = True) -> RolloutResult:
    """Algorithm 1 on the fast model, from rest at theta_o to DONE/ABORTED.

    Stops early once the pivot leaves ``reach`` = (lowest, highest) x - x_0, m.
    ``friction`` must be the simulator's ``sim.friction_enabled``: the frictionless
    swing (eq. 15) of the paper's law travels much farther than the damped one.
    """
    plant = model_plant(bar, cfg, friction)
    plant.reset(theta_o, psi, theta_d)
    goal = RegraspGoal(plant.state.episode, theta_d, psi)
    controller = RegraspController(bar, cfg)
    return run(controller, plant, goal, cfg.timeout_s + cfg.settle_timeout_s, reach=reach)


def _rollout_verdict(result: RolloutResult, reach: Reach) -> tuple[Reason, str, float]:
    """(refusal code, NONE if it passes; why; reach margin) of a rollout."""
    lo, hi = result.pivot_excursion
    if lo < reach[0] or hi > reach[1]:
        return Reason.TRAVEL, (f"expected pivot excursion {lo:+.3f}..{hi:+.3f} m exceeds the "
                               f"reach {reach[0]:+.3f}..{reach[1]:+.3f} m"), -math.inf
    if result.phase != Phase.DONE:
        return (Reason.ROLLOUT_FAILS, f"the model rollout does not finish: {result.text}",
                -math.inf)
    margin = min((lo - reach[0]) / -reach[0] if reach[0] < 0.0 else 1.0,
                 (reach[1] - hi) / reach[1] if reach[1] > 0.0 else 1.0)
    return Reason.NONE, (f"model: catch at {result.catch_time:.3f} s, pivot excursion "
                         f"{lo:+.3f}..{hi:+.3f} m"), margin


def check_pitch(theta_o: float, theta_d: float, psi: float, bar: BarParams | None = None,
                cfg: ControllerConfig | None = None, rollout_check: bool = True,
                reach: Reach | None = None, friction: bool = True) -> PitchCheck:
    """Whether ``psi`` (rad) is usable for theta_o -> theta_d (rad), and why (checks 1-5).

    ``reach``: the (lowest, highest) pivot x - x_0 (m) the arm allows from where the
    regrasp starts; default +-``cfg.reach_limit_m``. ``friction`` as for :func:`rollout`.
    """
    bar = bar or BarParams()
    cfg = cfg or ControllerConfig()
    reach = reach or default_reach(cfg)
    verdict = assess(theta_o, theta_d, psi, bar, cfg)
    if not verdict.ok or not rollout_check:
        return PitchCheck(verdict.ok, verdict.text, verdict.reason)
    result = rollout(theta_o, theta_d, psi, bar, cfg, reach=reach, friction=friction)
    reason, why, _ = _rollout_verdict(result, reach)
    return PitchCheck(reason == Reason.NONE, f"{verdict.text}; {why}", reason)


def candidates(step: float) -> list[float]:
    """Pitches on a grid of ``step`` rad covering (-pi, pi], 0 included."""
    n = max(1, round(math.pi / step))
    return [k * math.pi / n for k in range(-n + 1, n + 1)]


def select_pitch(theta_o: float, theta_d: float, bar: BarParams | None = None,
                 cfg: ControllerConfig | None = None, reach: Reach | None = None,
                 friction: bool = True) -> PitchChoice:
    """A pitch (rad) for theta_o -> theta_d by the maximin criterion, or None and why.

    ``reach`` as for :func:`check_pitch`, ``friction`` as for :func:`rollout`.
    """
    bar = bar or BarParams()
    cfg = cfg or ControllerConfig()
    reach = reach or default_reach(cfg)
    ranked = _ranked(theta_o, theta_d, bar, cfg)
    if not ranked:
        return PitchChoice(None, *_no_candidate_reason(theta_o, theta_d, bar, cfg))
    best: tuple[float, float, str] | None = None
    failures: list[tuple[Reason, str]] = []
    passed = 0
    for verdict, psi in ranked[: cfg.pitch_rollouts]:
        result = rollout(theta_o, theta_d, psi, bar, cfg, reach=reach, friction=friction)
        reason, why, reach_margin = _rollout_verdict(result, reach)
        if reason != Reason.NONE:
            failures.append((reason, f"psi {math.degrees(psi):.1f} deg: {why}"))
            continue
        score = min(verdict.margin, reach_margin)
        if best is None or score > best[0]:
            best = (score, psi, f"{verdict.text}; {why}; smallest margin {score:.2f}")
        passed += 1
        if passed >= ACCEPTED_ROLLOUTS:
            break
    if best is None:
        shown = failures[:3]
        # The arm's reach if that is what stopped a candidate shown, else no usable pitch.
        reason = Reason.TRAVEL if Reason.TRAVEL in [r for r, _ in shown] else Reason.NO_PITCH
        return PitchChoice(None, f"no pitch: {len(ranked)} pass (23)-(26) and the margins, but "
                           f"the {len(failures)} tried fail in the model: "
                           + "; ".join(why for _, why in shown), reason)
    return PitchChoice(best[1], best[2], Reason.NONE)


def _ranked(theta_o: float, theta_d: float, bar: BarParams, cfg: ControllerConfig
            ) -> list[tuple[PitchAssessment, float]]:
    """Candidates passing checks 1-4, best margin first."""
    ranked = []
    for psi in candidates(cfg.pitch_step_rad):
        verdict = assess(theta_o, theta_d, psi, bar, cfg)
        if verdict.ok:
            ranked.append((verdict, psi))
    ranked.sort(key=lambda item: -item[0].margin)
    return ranked


def _no_candidate_reason(theta_o: float, theta_d: float, bar: BarParams,
                         cfg: ControllerConfig) -> tuple[str, Reason]:
    """Why no grid pitch passes (the most frequent first-failing check), and the code."""
    if not (math.isfinite(theta_o) and math.isfinite(theta_d)):
        return "theta_initial and theta_goal must be finite", Reason.BAD_REQUEST
    if abs(wrap(theta_d - theta_o)) < 1e-9:
        return ("no pitch: the goal equals the initial angle, there is nothing to regrasp",
                Reason.NOTHING_TO_REGRASP)
    counts: dict[str, int] = {}
    for psi in candidates(cfg.pitch_step_rad):
        reason = assess(theta_o, theta_d, psi, bar, cfg).text.split(": ", 2)[-1]
        key = reason.split(",")[0].split("(|")[0].strip()
        counts[key] = counts.get(key, 0) + 1
    summary = "; ".join(f"{n} x {k}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    return (f"no pitch on the {math.degrees(cfg.pitch_step_rad):.1f} deg grid passes: "
            f"{summary}", Reason.NO_PITCH)


# ---- the arm's limits (controller.arm_limits: urdf), beyond the paper -------------------
#
# With the arm known (``limits.ArmSpec``) the planner rolls out the *limited* law at the real
# absolute pivot positions: the same envelope and limiter as the controller, so the rollout
# predicts the joint speeds and torques along the regrasp. A candidate (pitch, start x)
# passes when the rollout reaches DONE inside the travel window with every predicted peak at
# or below ``speed_margin`` / ``effort_margin`` (90 %) of the limits. The start x candidates
# are ordered by headroom: first the point of the window whose slowest v_max within +-0.15 m is
# largest (far from both singular boundaries), then 0.1 m steps either side; the
# first candidate that passes is taken (each rollout costs 0.1-0.4 s here, and planning must
# stay well under 1 s), pitches in the maximin order above.

#: Half-width of the neighbourhood over which a start's speed headroom is judged, m.
HEADROOM_SPAN = 0.15
#: Start x candidates: offsets from the point of most speed headroom, m.
PLACEMENT_OFFSETS = (0.0, 0.1, -0.1, 0.2)
#: Kept free between a start candidate and either end of the window, m.
START_CLEARANCE = 0.08
#: Round-off allowed above the margins in a predicted peak ratio.
RATIO_TOLERANCE = 0.005
#: Limited candidates tried at most (pitch x start) per plan.
LIMITED_ROLLOUTS = 6


@dataclass(frozen=True)
class Placement:
    """Where a limited regrasp runs: pitch, start and height of the pivot, its window."""

    psi: float
    pivot_x: float
    pivot_z: float
    window: tuple[float, float]
    result: RolloutResult
    text: str


class PlacementChoice(NamedTuple):
    placement: Placement | None
    text: str
    reason: Reason


def _line(spec, psi: float) -> tuple[float, tuple[float, float]]:
    z = spec.default_height(psi)
    return z, spec.window(psi, z)


def _env(spec, psi: float, z: float, window: tuple[float, float]):
    from swingup_controller.limits import envelope
    return envelope(float(spec.gripper_length), float(spec.gravity), float(psi), float(z),
                    float(window[0]), float(window[1]))


def start_candidates(spec, psi: float) -> list[float]:
    """Start x candidates at pitch ``psi``, most headroom first (see above)."""
    z, (lo, hi) = _line(spec, psi)
    env = _env(spec, psi, z, (lo, hi))
    a, b = lo + START_CLEARANCE, hi - START_CLEARANCE
    # Headroom: the slowest v_max within +-HEADROOM_SPAN of the start, largest first.
    k = max(1, round(HEADROOM_SPAN / (env.x[1] - env.x[0])))
    vm = env.v_max
    worst = np.array([vm[max(0, i - k):i + k + 1].min() for i in range(len(vm))])
    best = float(env.x[int(np.argmax(worst))])
    out: list[float] = []
    for off in PLACEMENT_OFFSETS:
        x = min(max(best + off, a), b)
        if all(abs(x - y) > 0.03 for y in out):
            out.append(x)
    return out


def limited_rollout(theta_o: float, theta_d: float, psi: float, bar: BarParams,
                    cfg: ControllerConfig, spec, pivot_x: float, friction: bool = True,
                    observer=None) -> RolloutResult:
    """Algorithm 1 with the arm's limits (``cfg.arm_limits``) from an absolute start x."""
    z, window = _line(spec, psi)
    plant = model_plant(bar, cfg, friction)
    plant.reset(theta_o, psi, theta_d, pivot_x)
    goal = RegraspGoal(plant.state.episode, theta_d, psi, pivot_x=pivot_x, pivot_z=z,
                       gripper_length=spec.gripper_length, travel_min=window[0],
                       travel_max=window[1])
    controller = RegraspController(bar, cfg)
    reach = (window[0] - pivot_x, window[1] - pivot_x)
    return run(controller, plant, goal, cfg.timeout_s + cfg.settle_timeout_s,
               observer=observer, reach=reach)


def _limited_verdict(result: RolloutResult, window: tuple[float, float], x0: float,
                     cfg: ControllerConfig) -> tuple[Reason, str]:
    lo, hi = x0 + result.pivot_excursion[0], x0 + result.pivot_excursion[1]
    if lo < window[0] or hi > window[1]:
        return Reason.TRAVEL, (f"pivot x {lo:.3f}..{hi:.3f} m leaves the window "
                               f"{window[0]:.3f}..{window[1]:.3f} m")
    if result.phase != Phase.DONE:
        return Reason.ROLLOUT_FAILS, f"the limited model rollout does not finish: {result.text}"
    for ratios, limit, kind in ((result.predicted_speed_ratio, cfg.speed_margin, "speed"),
                                (result.predicted_effort_ratio, cfg.effort_margin, "effort")):
        if ratios and max(ratios) > limit + RATIO_TOLERANCE:
            from swingup_core.arm_limits import describe
            j = max(range(len(ratios)), key=lambda i: ratios[i])
            return Reason.ARM_LIMIT, f"needs {describe(ratios[j], j, kind)}"
    return Reason.NONE, ""


def _needs(theta_o: float, theta_d: float, psi: float, bar: BarParams, cfg: ControllerConfig,
           spec, friction: bool) -> tuple[float, int, str]:
    """What the ideal-arm law needs of the arm: (ratio, joint, kind) of its peak over the
    swing, its excursion centred in the window as the ideal-arm planner places it."""
    from dataclasses import replace

    from swingup_core.arm_limits import LimitTracker
    from swingup_core.friction import Contact, kinetic_torque
    z, window = _line(spec, psi)
    env = _env(spec, psi, z, window)
    ideal = replace(cfg, arm_limits="none")
    lo, hi = rollout(theta_o, theta_d, psi, bar, ideal, friction=friction).pivot_excursion
    x0 = 0.5 * (window[0] + window[1]) - 0.5 * (lo + hi)
    tracker = LimitTracker(env)

    def watch(state, cmd) -> None:
        if cmd.phase not in (Phase.IMPACT, Phase.SWING):
            return  # the swing's needs (the catch and brake have their own limits)
        fr = (None if state.contact != Contact.SLIP
              else kinetic_torque(bar.nu, cmd.normal_force, state.phi_dot))
        x, v, a = state.pivot_position, state.pivot_velocity, cmd.pivot_acceleration
        tracker.add(x, v, env.torques(x, v, a, bar, state.phi, state.phi_dot, fr))

    plant = model_plant(bar, cfg, friction)
    plant.reset(theta_o, psi, theta_d, x0)
    goal = RegraspGoal(plant.state.episode, theta_d, psi)
    run(RegraspController(bar, ideal), plant, goal, cfg.timeout_s + cfg.settle_timeout_s,
        observer=watch, reach=(window[0] - x0, window[1] - x0))
    speed = tracker.speed[:]
    torque = tracker.torque[:]
    i_s = max(range(3), key=lambda i: speed[i])
    i_t = max(range(3), key=lambda i: torque[i])
    return (speed[i_s], i_s, "speed") if speed[i_s] >= torque[i_t] else (torque[i_t], i_t,
                                                                          "effort")


def select_placement(theta_o: float, theta_d: float, pitch: float, bar: BarParams,
                     cfg: ControllerConfig, spec, friction: bool = True) -> PlacementChoice:
    """(pitch, start) for the limited arm (see above); ``pitch`` NaN = chosen here."""
    if math.isnan(pitch):
        ranked = [psi for _, psi in _ranked(theta_o, theta_d, bar, cfg)]
        if not ranked:
            return PlacementChoice(None, *_no_candidate_reason(theta_o, theta_d, bar, cfg))
    else:
        verdict = assess(theta_o, theta_d, pitch, bar, cfg)
        if not verdict.ok:
            return PlacementChoice(None, verdict.text, verdict.reason)
        ranked = [pitch]
    failures: list[tuple[Reason, float, float, str]] = []
    tried = 0
    for psi in ranked:
        try:
            z, window = _line(spec, psi)
        except ValueError as exc:
            failures.append((Reason.TRAVEL, psi, math.nan, str(exc)))
            continue
        for x0 in start_candidates(spec, psi):
            if tried >= LIMITED_ROLLOUTS:
                break
            tried += 1
            result = limited_rollout(theta_o, theta_d, psi, bar, cfg, spec, x0, friction)
            reason, why = _limited_verdict(result, window, x0, cfg)
            if reason == Reason.NONE:
                sp = max(result.predicted_speed_ratio, default=math.nan)
                ef = max(result.predicted_effort_ratio, default=math.nan)
                lo, hi = (x0 + e for e in result.pivot_excursion)
                text = (f"psi {math.degrees(psi):.1f} deg, pivot start x {x0:.3f} m (window "
                        f"{window[0]:.3f}..{window[1]:.3f} m): limited model catches at "
                        f"{result.catch_time:.3f} s, pivot x {lo:.3f}..{hi:.3f} m, peak "
                        f"joint speed {sp:.2f} and effort {ef:.2f} of the limits")
                return PlacementChoice(Placement(psi, x0, z, window, result, text), text,
                                       Reason.NONE)
            failures.append((reason, psi, x0, why))
            if result.reason == Reason.NO_CATCH:
                break  # not enough energy within the timeout: another start will not help
        if tried >= LIMITED_ROLLOUTS:
            break
    return PlacementChoice(None, *_limited_refusal(theta_o, theta_d, bar, cfg, spec, failures,
                                                   friction))


def _limited_refusal(theta_o, theta_d, bar, cfg, spec, failures, friction) -> tuple[str, Reason]:
    """Why no candidate fits: the arm limit the ideal-arm law needs, named by joint."""
    from swingup_core.arm_limits import describe
    shown = "; ".join(f"psi {math.degrees(p):.1f} deg, x0 {x:.3f} m: {w}"
                      for _, p, x, w in failures[:3])
    needs = []
    seen: set[float] = set()
    for _, psi, x0, _ in failures:
        if psi in seen or not math.isfinite(x0):
            continue
        seen.add(psi)
        needs.append(_needs(theta_o, theta_d, psi, bar, cfg, spec, friction))
        if len(seen) >= 2:
            break
    over = [n for n in needs if n[0] > 1.0]
    arm_limited = any(r in (Reason.ARM_LIMIT, Reason.ROLLOUT_FAILS) for r, *_ in failures)
    if over and len(over) == len(needs) and arm_limited:
        ratio, joint, kind = min(over, key=lambda n: n[0])
        where = "at every pitch tried" if len(needs) > 1 else "at this pitch"
        return (f"the arm's limits do not allow it: the ideal-arm law needs at least "
                f"{describe(ratio, joint, kind)} {where}, and the speed- and torque-limited "
                f"law does not finish ({len(failures)} placement(s) tried: {shown})",
                Reason.ARM_LIMIT)
    if any(r == Reason.ARM_LIMIT for r, *_ in failures):
        return f"the arm's limits do not allow it: {shown}", Reason.ARM_LIMIT
    reason = Reason.TRAVEL if all(r == Reason.TRAVEL for r, *_ in failures) else (
        Reason.ROLLOUT_FAILS)
    return f"no placement fits the limited arm ({len(failures)} tried): {shown}", reason
