"""A grid of (theta_initial, theta_goal) pairs with automatic pitch, friction on, in the
simulator library (UR5 at its default pivot, as the supervisor runs it).

Every pair the pitch selection accepts must succeed (DONE within 0.5 deg and 0.05 rad/s,
no linear slip, no workspace fault); every pair it rejects must come with a reason. The
counts are printed (pytest -s).
"""

from __future__ import annotations

import math

from swingup_controller.algorithm import Phase, RegraspController, RegraspGoal
from swingup_controller.config import ControllerConfig
from swingup_controller.pitch import select_pitch
from swingup_controller.rollout import run
from swingup_core.bar import BarParams, wrap
from swingup_sim.simulator import SimConfig, Simulator, WorkspaceError

BAR = BarParams()
CFG = ControllerConfig()
D = math.radians
ANGLES = [-150, -110, -70, -30, 10, 50, 90, 130, 170]


def _pairs() -> list[tuple[int, int]]:
    """All ordered pairs of ANGLES, plus the trivial and the too-small regrasps."""
    pairs = [(a, b) for a in ANGLES for b in ANGLES if a != b]
    pairs += [(a, a) for a in ANGLES[::3]]  # nothing to regrasp
    pairs += [(a, a + 2) for a in ANGLES[1::3]]  # an energy gap too small for any pitch
    return pairs


def _regrasp(sim: Simulator, theta_o: float, theta_d: float, psi: float) -> str:
    """'' on success, else what went wrong."""
    sim.reset(theta_o, psi, theta_d)
    ctl = RegraspController(BAR, CFG)
    try:
        result = run(ctl, sim, RegraspGoal(sim.state.episode, theta_d, psi), 6.0)
    except WorkspaceError as exc:
        return f"workspace: {exc}"
    s = sim.state
    error = abs(wrap(s.theta - theta_d))
    if result.phase != Phase.DONE:
        return f"{result.phase.name}: {result.text}"
    if error > D(0.5) or abs(s.theta_dot) > 0.05 or s.linear_slip_count:
        return (f"final {math.degrees(error):.3f} deg, {s.theta_dot:.3f} rad/s, "
                f"slip {s.linear_slip_count}")
    return ""


def test_grid_with_automatic_pitch():
    sim = Simulator(BAR, SimConfig(friction_enabled=True))
    pairs = _pairs()
    assert len(pairs) >= 50
    accepted, rejected, failures, errors = 0, 0, [], []
    for a, b in pairs:
        psi, reason, code = select_pitch(D(a), D(b), BAR, CFG)
        if psi is None:
            rejected += 1
            assert reason.strip() and code.is_refusal, (a, b, code)
            continue
        accepted += 1
        problem = _regrasp(sim, D(a), D(b), psi)
        if problem:
            failures.append(f"{a} -> {b} deg at psi {math.degrees(psi):.1f}: {problem}")
        else:
            errors.append(abs(math.degrees(wrap(sim.state.theta - D(b)))))
    print(f"\ngrid: {len(pairs)} pairs, {accepted} accepted, {rejected} rejected with a reason, "
          f"{accepted - len(failures)} succeeded; worst final error {max(errors):.3f} deg")
    assert not failures, "\n".join(failures)
    assert accepted >= 50 and rejected >= 6
