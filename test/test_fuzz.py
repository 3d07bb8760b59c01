"""Bad input never crashes anything (issue 6): fuzzed requests and parameter files.

Property-based (hypothesis) on the pure layers, where thousands of cases are cheap, and a
sample of the same over DDS against the real nodes, which must all still be alive after.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
from conftest import ROOT, ros_env
from graph import command
from graph_helpers import regrasp, start_graph
from hypothesis import given, settings
from hypothesis import strategies as st

from swingup_controller.config import ControllerConfig
from swingup_controller.outcome import Reason
from swingup_controller.request import (
    MAX_GAIN,
    MAX_TIMEOUT_S,
    MAX_TOLERANCE,
    RegraspPlan,
    RequestError,
    plan,
)
from swingup_core.bar import BarParams
from swingup_core.params import ConfigError, build
from swingup_sim.simulator import SimConfig

BAR = BarParams()
CFG = ControllerConfig()
#: Floats people (and programs) send: specials, huge, negative, near the limits.
WILD = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e300, -1e300, 1e-300,
                     math.pi, -math.pi, 2 * math.pi, 400.0, -7.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10.0, 10.0),
)


#: The codes a refused pitch may carry: the check that failed (eqs. 23-26 and the added
#: ones, the reach, the rollout) or, where pitch.py does not name it, the stage.
PITCH_CODES = {Reason.ENERGY_GAP, Reason.GOAL_NEAR_UPRIGHT, Reason.SAME_SIDE,
               Reason.NO_BREAKAWAY, Reason.WOULD_STICK, Reason.TRAVEL, Reason.ROLLOUT_FAILS,
               Reason.PITCH_REFUSED}
#: ... and an automatic choice that finds none.
NO_PITCH_CODES = {Reason.NO_PITCH, Reason.TRAVEL}


def _bad_angle(value: float) -> bool:
    return not math.isfinite(value) or abs(value) > math.pi + 1e-9


def _bad_optional(value: float, upper: float) -> bool:
    """srv/Regrasp: 0 or NaN is the default; else finite, > 0 and at most ``upper``."""
    return not (math.isnan(value) or value == 0.0) and not 0.0 < value <= upper


def expected_codes(theta_o: float, theta_d: float, pitch: float, gain: float = 0.0,
                   impact: float = 0.0, tolerance: float = 0.0, timeout: float = 0.0
                   ) -> set[Reason]:
    """The refusal codes a request may get, written out from srv/Regrasp's rules."""
    if _bad_angle(theta_o) or _bad_angle(theta_d) or (
            not math.isnan(pitch) and _bad_angle(pitch)) or any(
            _bad_optional(v, upper) for v, upper in (
                (gain, MAX_GAIN), (impact, CFG.accel_limit), (tolerance, MAX_TOLERANCE),
                (timeout, MAX_TIMEOUT_S))):
        return {Reason.BAD_REQUEST}
    if math.isclose(math.remainder(theta_d - theta_o, 2 * math.pi), 0.0, abs_tol=1e-9):
        return {Reason.NOTHING_TO_REGRASP}
    return NO_PITCH_CODES if math.isnan(pitch) else PITCH_CODES


def assert_refused_as_expected(exc: RequestError, expected: set[Reason]) -> None:
    assert str(exc), "a refusal must say why"
    assert exc.reason != Reason.INTERNAL_ERROR and exc.reason.is_refusal, exc.reason
    assert exc.reason in expected, (exc.reason, str(exc))


@settings(max_examples=300)
@given(theta_o=WILD, theta_d=WILD, gain=WILD, impact=WILD, tolerance=WILD, timeout=WILD)
def test_requests_are_planned_or_refused_with_a_reason(theta_o, theta_d, gain, impact,
                                                       tolerance, timeout) -> None:
    # A fixed, infeasible pitch keeps each case fast (no model rollout); the rest is wild.
    try:
        result = plan(theta_o, theta_d, 0.0, gain, impact, tolerance, timeout, BAR, CFG)
    except RequestError as exc:
        assert_refused_as_expected(exc, expected_codes(theta_o, theta_d, 0.0, gain, impact,
                                                       tolerance, timeout))
        return
    assert expected_codes(theta_o, theta_d, 0.0, gain, impact, tolerance,
                          timeout) == PITCH_CODES, "a bad request was planned"
    assert isinstance(result, RegraspPlan)
    for value in (result.theta_initial, result.theta_goal, result.gain, result.timeout):
        assert math.isfinite(value)


@settings(max_examples=200)
@given(pitch=WILD)
def test_any_pitch_is_checked_or_refused(pitch) -> None:
    theta_o, theta_d = math.radians(80.0), math.radians(-110.0)
    try:
        plan(theta_o, theta_d, pitch, 0.0, 0.0, 0.0, 0.0, BAR, CFG.__class__(pitch_rollouts=1))
    except RequestError as exc:
        assert_refused_as_expected(exc, expected_codes(theta_o, theta_d, pitch))
        return
    assert not _bad_angle(pitch) or math.isnan(pitch), "a bad pitch was accepted"


VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10**9, 10**9),
                   st.floats(allow_nan=True), st.text(max_size=8), st.lists(st.integers()))


@settings(max_examples=400)
@given(group=st.sampled_from([(BarParams, "bar."), (SimConfig, "sim."),
                              (ControllerConfig, "controller.")]),
       key=st.data(), value=VALUES)
def test_parameter_values_are_validated_with_a_message(group, key, value) -> None:
    cls, prefix = group
    names = [f.name for f in cls.__dataclass_fields__.values()]
    name = key.draw(st.sampled_from([*names, "no_such_parameter"]))
    try:
        build(cls, {prefix + name: value}, prefix, strict=True)
    except ConfigError as exc:
        assert str(exc)


NODES_AND_FILES = ["simulator", "controller", "supervisor"]
BAD_FILES = {
    "missing": None,
    "not yaml": "{{{: [",
    "wrong type": "/**:\n  ros__parameters:\n    bar:\n      mass: heavy\n",
    "out of range": "/**:\n  ros__parameters:\n    bar:\n      mass: -1.0\n",
    "zero step": "/**:\n  ros__parameters:\n    sim:\n      physics_dt: 0.0\n",
    "bad choice": "/**:\n  ros__parameters:\n    controller:\n      law: bare\n",
    "bad guard": "/**:\n  ros__parameters:\n    stall_wall_s: -1.0\n",
}
#: Which node reads which group: the supervisor reads none of the bar, sim or controller
#: groups (it asks the controller and the simulator for their live values).
READS = {"simulator": {"wrong type", "out of range", "zero step"},
         "controller": {"wrong type", "out of range", "bad choice"},
         "supervisor": {"bad guard"}}


@pytest.mark.ros
@pytest.mark.parametrize("node", NODES_AND_FILES)
@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_parameter_files_stop_a_node_with_one_line(node, case, tmp_path: Path) -> None:
    if BAD_FILES[case] is not None and case not in READS[node] and case != "not yaml":
        pytest.skip(f"{node} does not read that group")
    path = tmp_path / "bad.yaml"
    if BAD_FILES[case] is not None:
        path.write_text(BAD_FILES[case])
    assert_stops_with_one_line(node, ["--params-file", str(path)])


def assert_stops_with_one_line(node: str, extra: list[str], naming: str = "") -> None:
    """The node exits with status 2 and a last stderr line "<node>: ..." that names
    ``naming``; no traceback anywhere."""
    done = subprocess.run([*command(node), *extra], cwd=ROOT, env=ros_env(),
                          capture_output=True, text=True, timeout=60)
    out = done.stdout + done.stderr
    assert done.returncode == 2, out
    assert "Traceback" not in out, out
    last = [line for line in done.stderr.splitlines() if line.strip()][-1]
    assert last.startswith(f"{node}:") and naming in last, last


@pytest.mark.ros
def test_the_live_graph_survives_a_stream_of_bad_requests(client_node, tmp_path) -> None:
    graph = start_graph(tmp_path)
    try:
        bad = [(math.nan, 0.0, None), (1e300, -110.0, 130.0), (80.0, -110.0, math.inf),
               (80.0, 720.0, None), (-7.0, 7.0, 130.0), (80.0, 80.0, None),
               (80.0, -110.0, -70.0), (0.0, 0.0, 0.0)]
        for theta_from, theta_to, pitch in bad:
            result = regrasp(client_node, theta_from, theta_to, pitch)
            assert not result["success"] and result["message"], result
            assert result["outcome"] == "REFUSED", result
            expected = expected_codes(*(math.radians(v) for v in (
                theta_from, theta_to, math.nan if pitch is None else pitch)))
            assert result["reason"] in {r.name for r in expected}, result
        timeouts = regrasp(client_node, 80.0, -110.0, 130.0, timeout=-1.0)
        assert timeouts["reason"] == "BAD_REQUEST" and "timeout" in timeouts["message"]
        assert all(p.alive() for p in graph.processes), "a node died"
        good = regrasp(client_node, 80.0, -110.0, 130.0)
        assert good["success"], good["message"]
    finally:
        graph.stop()


RECORDER_BAD = ["batch_period:=abc", "batch_period:=-0.5", "nice:=2.5", "queue_depth:=0",
                "discovery_period:=0.0", "executor:=fast", "compression:=gzip"]


@pytest.mark.ros
@pytest.mark.parametrize("override", RECORDER_BAD)
def test_bad_recorder_parameters_stop_it_with_one_line(override: str, tmp_path: Path) -> None:
    assert_stops_with_one_line("bag_recorder", [
        "--ros-args", "-p", override, "-p", f"bag_root:={tmp_path}", "-p",
        "record_on_start:=true"], naming=override.split(":=")[0])


@pytest.mark.ros
@pytest.mark.parametrize("node, override", [
    ("simulator", "bar.mass:=heavy"), ("controller", "controller.gain:=abc"),
    ("supervisor", "stall_wall_s:=long")])
def test_a_wrongly_typed_command_line_value_is_not_dropped(node, override) -> None:
    """rcl silently drops a -p value whose type differs from the parameter file's; the
    node must say so instead of running with the file's value."""
    assert_stops_with_one_line(node, ["--ros-args", "-p", override],
                               naming=override.split(":=")[0])
