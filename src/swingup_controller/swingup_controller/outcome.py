"""Typed outcomes of a regrasp: what happened and why, as codes beside the sentence.

Pure Python (no rclpy). The codes mirror ``swingup_interfaces/msg/RegraspOutcome``
(``test/test_interfaces.py`` keeps the two equal), so the planner, Algorithm 1, the nodes
and the studies all say why with the same code, and a client (the sweep's legend, a user's
script) branches on the code, never on the words.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Outcome(IntEnum):
    SUCCESS = 0
    REFUSED = 1
    FAILED = 2


class Reason(IntEnum):
    """Why; 1-19 are refusals (nothing moved), 20-39 failures (see RegraspOutcome.msg)."""

    NONE = 0
    BAD_REQUEST = 1
    BUSY = 2
    NOTHING_TO_REGRASP = 3
    NO_PITCH = 4
    TRAVEL = 5
    ENERGY_GAP = 6
    GOAL_NEAR_UPRIGHT = 7
    SAME_SIDE = 8
    NO_BREAKAWAY = 9
    WOULD_STICK = 10
    ROLLOUT_FAILS = 11
    PITCH_REFUSED = 12
    UNAVAILABLE = 13
    ARM_LIMIT = 14
    NO_CATCH = 20
    NOT_SETTLED = 21
    LINEAR_SLIP = 22
    CLAMP_LOST = 23
    WORKSPACE = 24
    INACCURATE = 25
    LOST_STATE = 26
    PROTECTIVE_STOP = 27
    CONTROLLER_LOST = 28
    SIMULATOR_LOST = 29
    CANCELED = 30
    INTERNAL_ERROR = 31
    OTHER = 39

    @property
    def is_refusal(self) -> bool:
        return 1 <= self.value <= 19

    @property
    def is_failure(self) -> bool:
        return self.value >= 20


@dataclass(frozen=True)
class Verdict:
    """An outcome, its reason code and the sentence (RegraspOutcome as a value)."""

    outcome: Outcome
    reason: Reason
    text: str

    @classmethod
    def success(cls, text: str) -> Verdict:
        return cls(Outcome.SUCCESS, Reason.NONE, text)

    @classmethod
    def refused(cls, reason: Reason, text: str) -> Verdict:
        return cls(Outcome.REFUSED, reason, text)

    @classmethod
    def failed(cls, reason: Reason, text: str) -> Verdict:
        return cls(Outcome.FAILED, reason, text)


__all__ = ["Outcome", "Reason", "Verdict"]
