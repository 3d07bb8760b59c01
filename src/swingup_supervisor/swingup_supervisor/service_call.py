"""Calling a service from inside a callback of a multi-threaded executor.

``rclpy`` futures complete on the executor's threads, so a callback that blocks on
``spin_until_future_complete`` would deadlock; waiting on an event set by the future's
done-callback lets another executor thread deliver the answer.

A call returns the response or raises :class:`CallError`, whose ``failure`` says which way
it went wrong (no server, no answer in time, an exception in the middleware), so that
callers branch on the kind, never on the sentence.
"""

from __future__ import annotations

import enum
import threading
from typing import Any


class Failure(enum.Enum):
    """Why a call has no response."""

    UNAVAILABLE = "unavailable"  # no server appeared within the wait
    NO_ANSWER = "no answer"  # the server did not answer in time
    ERROR = "error"  # the future completed with an exception


class CallError(RuntimeError):
    """A service call without a response; ``str()`` is the one-line reason."""

    def __init__(self, failure: Failure, text: str) -> None:
        super().__init__(text)
        self.failure = failure


def call(client: Any, request: Any, what: str, wait_s: float, answer_s: float,
         attempts: int = 1) -> Any:
    """The response of ``client`` to ``request``; raises :class:`CallError` without one.

    ``attempts`` > 1 re-sends an unanswered request (for idempotent services only): right
    after a server (re)starts, DDS can report it available before the reply path is
    matched, and the first answer is lost.
    """
    if not client.wait_for_service(timeout_sec=wait_s):
        raise CallError(Failure.UNAVAILABLE, f"{what} is not available: is that node running?")
    per_try = answer_s / attempts
    for _ in range(attempts):
        future = client.call_async(request)
        if wait(future, per_try):
            if future.exception() is not None:
                raise CallError(Failure.ERROR, f"{what} failed: {future.exception()!r}")
            return future.result()
        client.remove_pending_request(future)
    raise CallError(Failure.NO_ANSWER, f"{what} did not answer within {answer_s:g} s")


def wait(future: Any, timeout_s: float | None) -> bool:
    """Block this thread until ``future`` is done (another executor thread completes it),
    at most ``timeout_s``; whether it is done."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(timeout_s) or future.done()
