"""The caller's wait for a supervisor it started: as long as that process runs (no DDS)."""

from __future__ import annotations

import pytest

from swingup_supervisor import regrasp_client
from swingup_supervisor.regrasp_client import _wait_for_service


class FakeClient:
    """A service client whose service appears after ``appears_after`` waits."""

    def __init__(self, appears_after: int) -> None:
        self.left, self.waits = appears_after, []

    def wait_for_service(self, timeout_sec: float) -> bool:
        self.waits.append(timeout_sec)
        self.left -= 1
        return self.left < 0


@pytest.fixture(autouse=True)
def _no_real_waiting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(regrasp_client, "WAIT_PROGRESS_S", 0.0)


def test_a_running_supervisor_is_waited_for_past_the_first_timeout(capsys) -> None:
    client = FakeClient(appears_after=3)
    assert _wait_for_service(client, 30.0, 300.0, starting=lambda: True)
    assert client.waits[0] == 30.0 and len(client.waits) == 4
    assert "still waiting for the supervisor" in capsys.readouterr().err


def test_without_a_process_to_watch_the_first_timeout_is_final() -> None:
    client = FakeClient(appears_after=3)
    assert not _wait_for_service(client, 30.0, 300.0, starting=None)
    assert client.waits == [30.0]


def test_a_supervisor_that_died_is_not_waited_for() -> None:
    client = FakeClient(appears_after=3)
    alive = iter([True, False])
    assert not _wait_for_service(client, 30.0, 300.0, starting=lambda: next(alive))
    assert len(client.waits) == 2
