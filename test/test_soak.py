"""The short soak of the default run (issue 6): 10 regrasps back-to-back with the recorder
on; every one succeeds, and no node gains memory, open files or threads. The long soak
(200 regrasps) is ``scripts/soak``."""

from __future__ import annotations

import json
import subprocess

import pytest
from bag_checks import assert_finalised
from conftest import ROOT, private_domain, ros_env

pytestmark = pytest.mark.ros


def test_ten_regrasps_back_to_back_leak_nothing(tmp_path) -> None:
    done = subprocess.run(
        [str(ROOT / "scripts" / "soak"), "--count", "10", "--baseline", "3", "--json",
         "--bags", str(tmp_path)], cwd=ROOT, env=ros_env(ROS_DOMAIN_ID=private_domain()),
        capture_output=True, text=True, timeout=600)
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]
    assert report["regrasps"] == 10 and not report["failures"]
    # The simulator hosts the recorder (the default, issue 14): no bag_recorder process.
    assert set(report["nodes"]) == {"simulator", "controller", "supervisor"}
    for name, row in report["nodes"].items():
        assert row["rss_growth"] < 0.10, name
        assert row["fds"][1] <= row["fds"][0] and row["threads"][1] <= row["threads"][0], name
    assert len(list(tmp_path.glob("regrasp_*"))) == 10  # one finalised bag per regrasp
    for bag in tmp_path.glob("regrasp_*"):
        assert_finalised(bag)
