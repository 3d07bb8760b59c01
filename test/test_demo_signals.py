"""Ctrl-C or SIGTERM of scripts/demo at any moment: every node stops, no orphan, a
finalised bag (issue 6)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest
from bag_checks import assert_finalised
from conftest import ROOT, private_domain, ros_env

pytestmark = pytest.mark.ros


def descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.parametrize("sig, after_s", [
    (signal.SIGINT, 1.0),   # while the nodes start
    (signal.SIGINT, 4.0),   # around the regrasp
    (signal.SIGTERM, 2.5),
])
def test_signal_stops_everything_and_finalises_the_bag(sig, after_s, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    env = ros_env(ROS_DOMAIN_ID=private_domain())
    demo = subprocess.Popen([str(ROOT / "scripts" / "demo"), "--bag", str(bag)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    seen: dict[int, psutil.Process] = {}
    deadline = time.monotonic() + after_s
    while time.monotonic() < deadline and demo.poll() is None:
        for child in descendants(demo.pid):
            seen[child.pid] = child
        time.sleep(0.05)
    demo.send_signal(sig)
    out, _ = demo.communicate(timeout=60)
    time.sleep(0.5)
    alive = [p for p in seen.values() if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert not alive, f"orphans: {[p.cmdline()[:2] for p in alive]}\n{out}"
    assert not descendants(demo.pid)
    # Whatever was recorded is a finalised bag; nothing is half-written.
    if bag.exists() and any(bag.iterdir()):
        assert_finalised(bag)  # summary, footer and counts, not metadata.yaml alone
    if demo.returncode == 0:  # the regrasp may have finished before the signal
        assert "success" in out
