"""Calling a service from inside a callback of a multi-threaded executor.

``rclpy`` futures complete on the executor's threads, so a callback that blocks on
``spin_until_future_complete`` would deadlock; waiting on an event set by the future's
done-callback lets another executor thread deliver the answer.
"""

from __future__ import annotations

import threading
from typing import Any


def call(client: Any, request: Any, what: str, wait_s: float, answer_s: float,
         attempts: int = 1) -> Any:
    """The response, or a sentence saying why there is none.

    ``attempts`` > 1 re-sends an unanswered request (for idempotent services only): right
    after a server (re)starts, DDS can report it available before the reply path is
    matched, and the first answer is lost.
    """
    if not client.wait_for_service(timeout_sec=wait_s):
        return f"{what} is not available: is that node running?"
    per_try = answer_s / attempts
    for _ in range(attempts):
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f, done=done: done.set())
        if done.wait(per_try):
            if future.exception() is not None:
                return f"{what} failed: {future.exception()!r}"
            return future.result()
        client.remove_pending_request(future)
    return f"{what} did not answer within {answer_s:g} s"
