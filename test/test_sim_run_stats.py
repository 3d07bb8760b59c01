"""RunStats: the run's peaks against the UR5's URDF limits (issue 12's limit figures).

Pure library (no ROS). The ratios are checked against what the simulator publishes at each
control step (``SimState.joint_velocities`` / ``joint_efforts``, the values /joint_states
carries), on the paper's first case.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swingup_core.arm import ARM_JOINTS
from swingup_core.bar import BarParams
from swingup_sim.simulator import RunStats, SimConfig
from swingup_studies import headless

D = math.radians


@pytest.fixture(scope="module")
def paper_case_run():
    """The paper's case 1 at pitch 130 deg, run as the studies run it
    (``headless.run_regrasp``: its plan, reset and goal, whatever the arm profile): (stats,
    the published steps' |joint velocities|, |joint efforts|) of the three arm joints."""
    speeds, efforts = [], []

    def record(state) -> None:
        speeds.append(np.abs(state.joint_velocities[:3]))
        efforts.append(np.abs(state.joint_efforts[:3]))

    def recording_run(controller, plant, goal, max_time, observer=None, **kwargs):
        def both(state, cmd) -> None:
            record(state)
            if observer is not None:
                observer(state, cmd)

        result = real_run(controller, plant, goal, max_time, observer=both, **kwargs)
        record(plant.state)  # the last published state
        return result

    real_run = headless.run
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(headless, "run", recording_run)
        row = headless.run_regrasp(D(80), D(-110), D(130))
    assert row["outcome"] != "rejected", row["reason"]
    stats = headless._simulator(BarParams(), SimConfig()).stats  # that run's
    assert row["peak_joint_speed_ratio"] == stats.peak_speed_ratio
    return stats, np.array(speeds), np.array(efforts)


def test_the_speed_ratio_is_the_published_peak_over_the_velocity_limit(paper_case_run):
    stats, speeds, _ = paper_case_run
    published = speeds.max(axis=0) / stats.velocity_limit
    assert stats.speed_ratio.shape == (3,)
    # The peak is taken over every substep: at least the published one, and within a
    # control period of it (the joint speeds change little in 1 ms).
    assert np.all(stats.speed_ratio >= published * (1 - 1e-12))
    assert stats.speed_ratio == pytest.approx(published, rel=0.01)
    assert stats.peak_speed_ratio == pytest.approx(float(published.max()), rel=0.01)
    assert isinstance(stats.peak_speed_ratio, float)


def test_the_effort_ratio_is_the_published_peak_over_the_effort_limit(paper_case_run):
    stats, _, efforts = paper_case_run
    published = efforts.max(axis=0) / stats.effort_limit
    assert np.all(stats.torque_ratio >= published * (1 - 1e-12))
    assert stats.torque_ratio == pytest.approx(published, rel=0.03)  # substep peaks
    assert stats.peak_effort_ratio == pytest.approx(float(published.max()), rel=0.03)
    assert stats.peak_effort_ratio == float(stats.torque_ratio.max())


def test_the_limiting_joint_is_the_one_nearest_a_limit_on_the_published_steps(paper_case_run):
    """Whatever the arm profile (on the ideal arm the elbow passes its speed limit 3.1x):
    the joint whose published speed or effort comes nearest (or furthest past) its limit."""
    stats, speeds, efforts = paper_case_run
    nearest = np.maximum(speeds.max(axis=0) / stats.velocity_limit,
                         efforts.max(axis=0) / stats.effort_limit)
    assert stats.limiting_joint == ARM_JOINTS[int(np.argmax(nearest))]
    assert stats.limiting_joint in ARM_JOINTS


def _stats(speed: tuple[float, float, float], effort: tuple[float, float, float]) -> RunStats:
    vmax, tmax = np.array([3.15, 3.15, 3.2]), np.array([150.0, 150.0, 28.0])
    return RunStats(effort_limit=tmax, velocity_limit=vmax,
                    peak_torque=np.array(effort) * tmax, peak_velocity=np.array(speed) * vmax,
                    linear_slip_events=0, linear_slip_steps=0, peak_pivot_reaction=0.0,
                    min_singularity_margin=math.inf)


@pytest.mark.parametrize(("speed", "effort", "joint"), [
    ((0.2, 0.9, 0.1), (0.5, 0.1, 0.3), 1),  # a speed ratio is the largest
    ((0.2, 0.5, 0.1), (0.5, 0.1, 0.95), 2),  # an effort ratio is the largest
    ((1.2, 0.5, 0.1), (1.3, 0.1, 0.2), 0),  # both on one joint
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0),  # nothing moved: the first joint
])
def test_the_limiting_joint_has_the_largest_of_either_ratio(speed, effort, joint):
    stats = _stats(speed, effort)
    assert stats.limiting_joint == ARM_JOINTS[joint]
    assert stats.peak_speed_ratio == pytest.approx(max(speed))
    assert stats.peak_effort_ratio == pytest.approx(max(effort))
    assert stats.speed_ratio == pytest.approx(np.array(speed))
