"""Free-running answer latency: how late each command acts, and the lead to predict over.

Pure library (no rclpy), beyond the paper (whose Algorithm 1 answers each state at once).
Free-running (issue 14; ``ControllerConfig.free_running``) the plant steps on its own clock
and holds the last command it received, as a robot driver does: the state of step k goes
out at wall time w_k, and the answer, reaching the plant L seconds later, first acts on the
step floor(L / dt) after k (within the period, L < dt, it acts at once, as in lockstep).
:class:`AnswerLatency` keeps L per answer (the caller measures it: the state's publish
stamp to the command's publish, plus the state's own delivery once more for the command's
way back), the lead ``floor(L_mean / dt)`` the estimator predicts over
(:attr:`~swingup_controller.estimator.PendulumEKF.lead_steps`), and per regrasp the
latency percentiles, the deadline misses (answers that acted a period late or more) and
the states skipped (never answered: a newer one had arrived).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Weight of the newest latency in the running mean the lead comes from, 1: about the last
#: 20 answers (a slow drift in load, not one late answer, moves the lead).
MEAN_WEIGHT = 0.05
#: Largest lead predicted over, periods: beyond it the prediction is a guess (and the
#: controller's lost-state check will end the regrasp anyway).
MAX_LEAD = 20


@dataclass(frozen=True)
class LatencySummary:
    """One regrasp's answers: latency percentiles (ms), misses and skipped states."""

    answers: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    deadline_misses: int
    skipped_states: int

    def describe(self) -> str:
        return (f"{self.answers} answers, latency p50 {self.p50_ms:.2f} ms, p99 "
                f"{self.p99_ms:.2f} ms, max {self.max_ms:.2f} ms; {self.deadline_misses} "
                f"deadline misses, {self.skipped_states} states skipped")


def percentile(values: list[float], q: float) -> float:
    """The nearest-rank ``q``-th percentile of ``values`` (NaN if empty)."""
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q / 100.0 * len(ordered)) - 1))]


class AnswerLatency:
    """The latencies of one regrasp's answers and the running lead (see the module doc)."""

    def __init__(self, period: float) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        self.period = period
        self._mean = math.nan
        self.reset()

    def reset(self) -> None:
        """A new regrasp: forget its samples (the running mean, i.e. the lead, stays)."""
        self.samples: list[float] = []
        self.skipped = 0
        self._last_step: int | None = None

    @property
    def lead_steps(self) -> int:
        """Periods the answer acts late on average: floor(mean L / dt), at most MAX_LEAD."""
        if math.isnan(self._mean):
            return 0
        return min(MAX_LEAD, int(self._mean / self.period))

    def observe(self, step: int, latency_s: float) -> None:
        """One answer, to the state of ``step``, acting ``latency_s`` after it went out."""
        if self._last_step is not None and step > self._last_step + 1:
            self.skipped += step - self._last_step - 1
        self._last_step = step
        if not math.isfinite(latency_s):
            return
        self.samples.append(latency_s)
        # One stall (a descheduled process) must not move the lead for the next 20 answers.
        x = min(latency_s, MAX_LEAD * self.period)
        self._mean = x if math.isnan(self._mean) else self._mean + MEAN_WEIGHT * (x - self._mean)

    def summary(self) -> LatencySummary:
        ms = [x * 1e3 for x in self.samples]
        misses = sum(1 for x in self.samples if x >= self.period)
        return LatencySummary(len(ms), percentile(ms, 50.0), percentile(ms, 99.0),
                              max(ms) if ms else math.nan, misses, self.skipped)
