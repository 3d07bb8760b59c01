"""One home per default, one table of how nodes start, and nodes that die with their parent.

- Every parameter's default lives once, in config/*.yaml: the dataclasses and the nodes read
  it from there, so an edited file is what ``ControllerConfig()`` and a node started with
  no parameter file hold (issue 16, issue 15 item 5).
- Every node refuses a bad value set at run time, with the dataclass's reason (issue 15
  item 3), and the supervisor's library can read another node's live values (``fetch``).
- The launch file, scripts/lib/graph.py and scripts/<node> start nodes from one table, with
  one definition of "friction off" (issue 15 item 4, issue 16).
- Nodes started by tests and scripts die with their parent (issue 15 item 12), and the test
  harness retries nothing by default (issue 18 item 1).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import types
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import NodeProcess, ros_env, wait_for
from graph import NODES, command

from swingup_bringup import nodes as table
from swingup_controller.config import ControllerConfig
from swingup_core.bar import BarParams
from swingup_core.params import CONFIG_ENV, ConfigError, config_dir
from swingup_sim.imperfections import Imperfections
from swingup_sim.simulator import SimConfig

ROOT = Path(__file__).resolve().parents[1]
#: One value changed per file: (file, YAML line as shipped, as edited, dotted key, new value).
EDITS = [
    ("bar.yaml", "mass: 0.171 ", "mass: 0.2 ", "bar.mass", 0.2),
    ("sim.yaml", "karnopp_epsilon: 1.0e-3 ", "karnopp_epsilon: 2.0e-3 ",
     "sim.karnopp_epsilon", 2e-3),
    ("sim.yaml", "marker_decimation: 33 ", "marker_decimation: 7 ", "marker_decimation", 7),
    ("imperfections.yaml", "seed: 0 ", "seed: 3 ", "imperfections.seed", 3),
    ("controller.yaml", "gain: 80.0 ", "gain: 60.0 ", "controller.gain", 60.0),
    ("supervisor.yaml", "stall_wall_s: 5.0 ", "stall_wall_s: 7.5 ", "stall_wall_s", 7.5),
]


def _edited_config(tmp: Path) -> Path:
    """A copy of config/ with one value of each file changed (:data:`EDITS`)."""
    target = tmp / "config"
    shutil.copytree(ROOT / "config", target)
    for file, old, new, _key, _value in EDITS:
        text = (target / file).read_text()
        assert text.count(old) == 1, (file, old)
        (target / file).write_text(text.replace(old, new))
    return target


def _flat_yaml(path: Path) -> dict[str, Any]:
    """The ``/**`` parameters of a file, flattened as ROS does (written out here, not the
    project's loader)."""
    params = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
    flat: dict[str, Any] = {}

    def walk(tree: dict, prefix: str) -> None:
        for key, value in tree.items():
            if isinstance(value, dict):
                walk(value, f"{prefix}{key}.")
            else:
                flat[prefix + key] = value

    walk(params, "")
    return flat


def _param_classes() -> list[tuple[type, str]]:
    from swingup_sim.simulator_node import NodeConfig
    from swingup_supervisor.supervisor_node import SupervisorConfig

    return [(BarParams, "bar."), (SimConfig, "sim."), (NodeConfig, ""),
            (Imperfections, "imperfections."), (ControllerConfig, "controller."),
            (SupervisorConfig, "")]


# -- one home per default (library) ------------------------------------------------------------


def test_no_parameter_dataclass_holds_a_default_of_its_own() -> None:
    for cls, prefix in _param_classes():
        for f in dataclasses.fields(cls):
            assert f.default is dataclasses.MISSING, f"{cls.__name__}.{f.name} = {f.default!r}"
            package, file, key = f.metadata["shipped"]
            if f.metadata["borrowed"]:  # another package's number, written once there
                assert key != prefix + f.name and key.endswith(f.name)
            else:
                assert key == prefix + f.name
            assert file in table.CONFIG_OWNER and table.CONFIG_OWNER[file] == package


def test_the_controllers_gripper_defaults_are_the_simulators_written_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """controller.gripper_tau_s / gripper_delay_s default to sim.gripper_tau_s /
    sim.gripper_delay_s: one edit of sim.yaml changes both sides, controller.yaml has none."""
    assert "gripper_tau_s" not in (ROOT / "config" / "controller.yaml").read_text()
    target = tmp_path / "config"
    shutil.copytree(ROOT / "config", target)
    text = (target / "sim.yaml").read_text()
    for old, new in (("gripper_tau_s: 0.01 ", "gripper_tau_s: 0.025 "),
                     ("gripper_delay_s: 0.004 ", "gripper_delay_s: 0.006 ")):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    (target / "sim.yaml").write_text(text)
    monkeypatch.setenv(CONFIG_ENV, str(target))
    sim, ctrl = SimConfig(), ControllerConfig()
    assert (sim.gripper_tau_s, sim.gripper_delay_s) == (0.025, 0.006)
    assert (ctrl.gripper_tau_s, ctrl.gripper_delay_s) == (0.025, 0.006)


def test_one_edit_of_a_file_changes_the_dataclass_default(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(CONFIG_ENV, str(_edited_config(tmp_path)))
    got = {prefix + f.name: getattr(cls(), f.name)
           for cls, prefix in _param_classes() for f in dataclasses.fields(cls)}
    for _file, _old, _new, key, value in EDITS:
        assert got[key] == value, key
    assert got["controller.impact"] == 5.0  # the rest as shipped


def test_a_broken_shipped_file_is_one_line_naming_file_and_key(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    config = _edited_config(tmp_path)
    monkeypatch.setenv(CONFIG_ENV, str(config))
    path = config / "controller.yaml"
    path.write_text(path.read_text().replace("gain: 60.0 ", "gain: fast "))
    with pytest.raises(ConfigError, match=r"^controller.yaml of swingup_controller: parameter "
                                          r"controller.gain must be a number, got 'fast'$"):
        ControllerConfig()
    path.write_text(path.read_text().replace("gain: fast ", "# gain gone "))
    with pytest.raises(ConfigError, match=r"controller\.yaml of swingup_controller has no "
                                          r"controller\.gain"):
        ControllerConfig()
    assert ControllerConfig(gain=70.0).gain == 70.0  # given values need no default


def test_an_install_reads_the_files_its_packages_installed(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """The share/<pkg>/config lookup of a plain (non-symlink) install, on a made-up package."""
    monkeypatch.delenv(CONFIG_ENV, raising=False)
    prefix = tmp_path / "install" / "demo_pkg"
    module_dir = prefix / "lib" / "python3.11" / "site-packages" / "demo_pkg"
    module_dir.mkdir(parents=True)
    (module_dir / "__init__.py").write_text("")
    share = prefix / "share" / "demo_pkg" / "config"
    share.mkdir(parents=True)
    (share / "demo.yaml").write_text("/**:\n  ros__parameters:\n    x: 1.0\n")
    spec = importlib.util.spec_from_file_location("demo_pkg", module_dir / "__init__.py")
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "demo_pkg", module)
    assert config_dir("demo_pkg", "demo.yaml") == share
    with pytest.raises(ConfigError, match=r"no other\.yaml of demo_pkg found"):
        config_dir("demo_pkg", "other.yaml")


def test_each_file_is_installed_by_the_package_that_owns_it() -> None:
    if not (ROOT / "install" / "swingup_core").is_dir():
        pytest.skip("the workspace is not built (scripts/setup)")
    for file, package in table.CONFIG_OWNER.items():
        installed = ROOT / "install" / package / "share" / package / "config" / file
        assert installed.is_file(), installed
        assert installed.read_text() == (ROOT / "config" / file).read_text()
        others = [p for p in table.CONFIG_OWNER.values() if p != package]
        for other in others:
            assert not (ROOT / "install" / other / "share" / other / "config" / file).exists()


# -- one table: the launch file, graph.py, scripts/<node> --------------------------------------


def test_graph_and_scripts_start_nodes_from_the_one_table() -> None:
    assert NODES is table.NODES
    for node, spec in NODES.items():
        script = (ROOT / "scripts" / node).read_text()
        assert f'scripts/lib/graph.py" run {node} "$@"' in script, node
        args = command(node)
        assert args[0].endswith(f"install/{spec.package}/lib/{spec.package}/{spec.executable}")
        files = [args[i + 1] for i, a in enumerate(args) if a == "--params-file"]
        assert files == [str(ROOT / "config" / f) for f in spec.files]


def test_friction_off_is_one_profile_for_simulator_and_controller() -> None:
    off = table.friction_profiles("off")
    assert off == table.friction_profiles("false") == table.friction_profiles(False)
    assert table.friction_profiles("on") == table.friction_profiles("true") == ()
    sim, ctrl, sup = (command(n, profiles=off) for n in ("simulator", "controller",
                                                          "supervisor"))
    assert sim[-2:] == ["-p", "sim.friction_enabled:=false"]
    assert ctrl[-4:] == ["-p", "controller.law:=paper", "-p", "controller.identify:=false"]
    assert "-p" not in sup
    # -p given by the caller comes after the profile, so it wins
    assert command("controller", params=["controller.law:=compensated"], profiles=off)[-6:] == [
        "-p", "controller.law:=paper", "-p", "controller.identify:=false",
        "-p", "controller.law:=compensated"]
    with pytest.raises(ValueError, match="unknown profile"):
        table.overrides("simulator", ["frictionless"])


def _stub_launch(monkeypatch: pytest.MonkeyPatch) -> None:
    """Minimal stand-ins for launch, launch_ros and ament_index_python (none are wheels
    here): they record what the launch file builds."""

    class Recorded:
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration:
        def __init__(self, name: str) -> None:
            self.name = name

        def perform(self, context: dict) -> str:
            return context[self.name]

    stubs = {
        "launch": {"LaunchDescription": Recorded},
        "launch.actions": {"DeclareLaunchArgument": Recorded, "OpaqueFunction": Recorded},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Recorded},
        "ament_index_python": {},
        "ament_index_python.packages": {
            "get_package_share_directory": lambda package: f"/opt/share/{package}"},
    }
    for name, attrs in stubs.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)


@pytest.mark.parametrize(("friction", "ideal_arm", "ideal_gripper", "control_dt", "recorder"), [
    ("true", "false", "false", "", "in_process"), ("false", "false", "false", "", "in_process"),
    ("true", "true", "false", "", "in_process"), ("true", "false", "true", "", "in_process"),
    ("true", "false", "false", "0.008", "in_process"), ("true", "false", "false", "", "dds"),
    ("true", "false", "false", "", "off")])
def test_the_launch_file_builds_the_table_with_stub_launch(
        friction: str, ideal_arm: str, ideal_gripper: str, control_dt: str, recorder: str,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """With stub launch modules (no launch wheels here): not ``ros2 launch`` itself."""
    _stub_launch(monkeypatch)
    path = ROOT / "src" / "swingup_bringup" / "launch" / "swingup.launch.py"
    spec = importlib.util.spec_from_file_location("swingup_launch", path)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    description = launch_file.generate_launch_description()
    *arguments, opaque = description.args[0]
    defaults = {a.args[0]: a.kwargs["default_value"] for a in arguments}
    assert defaults == {"friction": "true", "ideal_arm": "false", "ideal_gripper": "false",
                        "control_dt": "", "recorder": "in_process", "free_running": "false",
                        "true_bar": ""}
    started = opaque.kwargs["function"]({"friction": friction, "ideal_arm": ideal_arm,
                                         "ideal_gripper": ideal_gripper,
                                         "control_dt": control_dt, "recorder": recorder,
                                         "free_running": "false", "true_bar": ""})
    # Issue 14: the simulator hosts the recorder by default, so no bag_recorder process;
    # recorder:=dds starts it (and the simulator hosts none), recorder:=off records nothing.
    names = [n for n in NODES if n != "bag_recorder" or recorder == "dds"]
    assert [n.kwargs["name"] for n in started] == names == table.graph_nodes(recorder)
    for node, name in zip(started, names, strict=True):
        spec_ = NODES[name]
        assert (node.kwargs["package"], node.kwargs["executable"]) == (spec_.package,
                                                                       spec_.executable)
        files = [p for p in node.kwargs["parameters"] if isinstance(p, str)]
        assert files == [f"/opt/share/{table.CONFIG_OWNER[f]}/config/{f}" for f in spec_.files]
        extra = [p for p in node.kwargs["parameters"] if isinstance(p, dict)]
        want = {**table.overrides(name, (*table.friction_profiles(friction),
                                         *table.arm_profiles(ideal_arm),
                                         *table.gripper_profiles(ideal_gripper),
                                         *table.recorder_profiles(recorder))),
                **table.rate_overrides(name, control_dt)}
        assert extra == ([want] if want else [])
    by_name = {n.kwargs["name"]: n.kwargs["parameters"] for n in started}
    if friction == "false":
        assert by_name["simulator"][-1] == {"sim.friction_enabled": False}
        assert by_name["controller"][-1] == {"controller.law": "paper",
                                             "controller.identify": False}
    if ideal_arm == "true":
        assert by_name["simulator"][-1] == {"sim.limits": "none"}
    if control_dt:  # one period on both sides, each under its own name
        assert by_name["simulator"][-1] == {"sim.control_dt": 0.008}
        assert by_name["controller"][-1] == {"controller.control_period_s": 0.008}
        assert "control_dt" not in str(by_name["supervisor"])
    if recorder != "in_process":  # the stand-alone recorder, or none: the simulator hosts none
        assert by_name["simulator"][-1]["record_in_process"] is False
    else:
        assert "record_in_process" not in str(by_name["simulator"])  # sim.yaml's true
    if ideal_gripper == "true":
        assert by_name["simulator"][-1] == {"sim.gripper": "ideal"}
        assert by_name["controller"][-1] == {"controller.gripper_tau_s": 0.0,
                                             "controller.gripper_delay_s": 0.0}


def test_the_node_scripts_say_the_parameter_names_the_nodes_take() -> None:
    controller = (ROOT / "scripts" / "controller").read_text()
    assert "-p controller.law:=paper" in controller
    assert "-p law:=" not in controller
    simulator = (ROOT / "scripts" / "simulator").read_text()
    assert "loses against" not in simulator and "simulator:" not in simulator


# -- nodes with no parameter file, and run-time refusals -------------------------------------


def _executable(node: str) -> list[str]:
    spec = NODES[node]
    exe = ROOT / "install" / spec.package / "lib" / spec.package / spec.executable
    if not exe.exists():
        pytest.skip(f"{exe} is not built (scripts/setup)")
    return [str(exe)]


@pytest.fixture(scope="module")
def bare_nodes(tmp_path_factory: pytest.TempPathFactory):
    """controller, simulator and supervisor started with no parameter file at all, on an
    edited copy of config/ (SWINGUP_CONFIG_DIR): what they hold must be that copy."""
    tmp = tmp_path_factory.mktemp("bare")
    config = _edited_config(tmp)
    env = ros_env(**{CONFIG_ENV: str(config)})
    started = {n: NodeProcess(_executable(n), n, tmp, env)
               for n in ("controller", "simulator", "supervisor")}
    yield config, started
    for node in started.values():
        node.stop()
        sys.stderr.write(f"--- {node.name} log (last 20 lines) ---\n")
        sys.stderr.write("\n".join(node.log_path.read_text().splitlines()[-20:]) + "\n")


def _call(client, srv_type, service: str, request, timeout: float = 60.0):
    import rclpy

    cli = client.create_client(srv_type, service)
    try:
        assert cli.wait_for_service(timeout_sec=timeout), f"{service} did not appear"
        future = cli.call_async(request)
        rclpy.spin_until_future_complete(client, future, timeout_sec=timeout)
        assert future.done(), f"{service} did not answer"
        return future.result()
    finally:
        client.destroy_client(cli)


def _get(client, node: str, names: list[str]) -> dict[str, Any]:
    from rcl_interfaces.srv import GetParameters

    from swingup_core.ros_params import parameter_values

    response = _call(client, GetParameters, f"/{node}/get_parameters",
                     GetParameters.Request(names=names))
    return parameter_values(names, list(response.values))


def _set(client, node: str, name: str, value: Any):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return _call(client, SetParameters, f"/{node}/set_parameters", request).results[0]


#: node -> the files whose every value it must hold when started with no file.
SHIPPED = {"controller": ("bar.yaml", "controller.yaml"),
           "simulator": ("bar.yaml", "sim.yaml", "imperfections.yaml"),
           "supervisor": ("supervisor.yaml",)}


@pytest.mark.ros
@pytest.mark.parametrize("node", list(SHIPPED))
def test_a_node_started_with_no_file_holds_the_shipped_values(node: str, bare_nodes,
                                                              client_node) -> None:
    config, _started = bare_nodes
    expected: dict[str, Any] = {}
    for file in SHIPPED[node]:
        expected.update(_flat_yaml(config / file))
    got = _get(client_node, node, sorted(expected))
    assert set(got) == set(expected), set(expected) - set(got)
    for name, value in expected.items():
        if isinstance(value, float) and math.isnan(value):
            assert math.isnan(got[name]), name
        else:
            assert got[name] == value and type(got[name]) is type(value), name
    edited = {key: value for file, _o, _n, key, value in EDITS if file in SHIPPED[node]}
    assert edited and all(got[k] == v for k, v in edited.items())


@pytest.mark.ros
@pytest.mark.parametrize(("node", "name", "value", "reason"), [
    ("controller", "controller.gain", -5.0, "gain must be a finite number > 0"),
    ("controller", "bar.gamma", 0.001, "must not be below the kinetic one nu"),
    ("simulator", "sim.physics_dt", 0.0, "physics_dt must be a finite number > 0"),
    ("simulator", "marker_decimation", 0, "marker_decimation must be >= 1"),
    ("simulator", "imperfections.latency_s", -1.0, "latency_s must be a finite number >= 0"),
    ("supervisor", "stall_wall_s", -1.0, "stall_wall_s must be a finite number > 0"),
    ("supervisor", "service_wait_wall_s", 0.0, "service_wait_wall_s must be a finite number > 0"),
])
def test_every_node_refuses_a_bad_value_at_run_time(node: str, name: str, value: Any,
                                                    reason: str, bare_nodes,
                                                    client_node) -> None:
    before = _get(client_node, node, [name])[name]
    result = _set(client_node, node, name, value)
    assert not result.successful and reason in result.reason, result.reason
    assert _get(client_node, node, [name])[name] == before


@pytest.mark.ros
def test_the_supervisor_takes_a_valid_value_of_its_own(bare_nodes, client_node) -> None:
    assert _set(client_node, "supervisor", "stall_wall_s", 6.0).successful
    assert _get(client_node, "supervisor", ["stall_wall_s"])["stall_wall_s"] == 6.0


@pytest.mark.ros
def test_fetch_reads_the_controllers_live_values(bare_nodes, client_node) -> None:
    """The supervisor's library piece: another node's parameters, validated dataclasses."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from swingup_core.ros_params import fetch

    asker = rclpy.create_node("test_fetch")
    executor = SingleThreadedExecutor()
    executor.add_node(asker)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        groups = {"controller.": ControllerConfig, "bar.": BarParams}
        got = fetch(asker, "controller", groups, timeout_s=60.0)
        assert got["controller."].gain == 60.0 and got["bar."].mass == 0.2  # the edited copy
        assert _set(client_node, "controller", "controller.gain", 70.0).successful
        assert fetch(asker, "controller", groups, timeout_s=60.0)["controller."].gain == 70.0
        with pytest.raises(ConfigError, match="/nobody/get_parameters did not appear"):
            fetch(asker, "nobody", groups, timeout_s=0.5)
    finally:
        executor.shutdown()
        asker.destroy_node()
        spinner.join(10)


# -- nodes die with their parent ---------------------------------------------------------------

_PARENTS = {
    "graph": """
import sys, time
sys.path.insert(0, {lib!r})
from graph import Graph
process = Graph().start("controller")
print(process.proc.pid, flush=True)
time.sleep(600)
""",
    "conftest": """
import sys, time
from pathlib import Path
sys.path.insert(0, {lib!r}); sys.path.insert(0, {test!r})
from conftest import NodeProcess
node = NodeProcess({exe!r}, "controller", Path({tmp!r}))
print(node.proc.pid, flush=True)
time.sleep(600)
""",
}


def _gone(pid: int) -> bool:
    """No such process, or a zombie (exited, not yet reaped by its new parent)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rpartition(")")[2].split()[0] == "Z"


@pytest.mark.ros
@pytest.mark.parametrize("starter", list(_PARENTS))
def test_a_node_dies_when_its_parent_is_killed(starter: str, tmp_path: Path) -> None:
    code = _PARENTS[starter].format(lib=str(ROOT / "scripts" / "lib"), test=str(ROOT / "test"),
                                    exe=_executable("controller"), tmp=str(tmp_path))
    parent = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=ros_env(),
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    pid = 0
    try:
        pid = int(parent.stdout.readline())
        assert not _gone(pid)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(30)
        assert wait_for(lambda: _gone(pid), 60), f"node {pid} outlived its parent"
    finally:
        if pid and not _gone(pid):
            os.kill(pid, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()


# -- the harness: no reruns by default, slow tests opt-in ------------------------------------

_PROBE = """
import pytest
from pathlib import Path

COUNT = Path(__file__).with_suffix(".count")


@pytest.mark.slow
def test_slow():
    pass


@pytest.mark.ros
def test_fails_once():
    n = int(COUNT.read_text()) if COUNT.exists() else 0
    COUNT.write_text(str(n + 1))
    assert n >= 1
"""


def _probe(tmp: Path, **env: str) -> str:
    (tmp / "test_probe.count").unlink(missing_ok=True)
    (tmp / "test_probe.py").write_text(_PROBE)
    run_env = {k: v for k, v in os.environ.items() if k not in ("SWINGUP_RERUNS", "SWINGUP_SLOW")}
    run_env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "test"), run_env.get("PYTHONPATH", "")])
    run_env.update(env)
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-c", str(ROOT / "pytest.ini"), "--rootdir", str(tmp),
         "-p", "conftest", "-q", str(tmp / "test_probe.py")],
        cwd=tmp, env=run_env, capture_output=True, text=True, timeout=300)
    return re.sub(r" in [0-9.]+s.*", "", result.stdout.strip().splitlines()[-1]).strip("= ")


def test_the_harness_retries_nothing_and_deselects_slow_by_default(tmp_path: Path) -> None:
    assert _probe(tmp_path) == "1 failed, 1 deselected"
    assert _probe(tmp_path, SWINGUP_RERUNS="1") == "1 passed, 1 deselected, 1 rerun"
    assert _probe(tmp_path, SWINGUP_SLOW="1") == "1 failed, 1 passed"


def test_the_readme_gives_the_measured_limit_ratios(monkeypatch):
    """Issue 15 item 6: the README's arm-limit figures of the paper's first case are the
    ones the simulator measures (Simulator.stats), not stale ones (they said 1.7x / 3.5x).
    They are what the paper's *ideal* arm needs, so the run is on ``limits: none`` (the
    UR5's own limits, the default since issue 12, stop it at the elbow's speed limit)."""
    import math
    import re

    from swingup_sim import simulator
    from swingup_studies.headless import run_regrasp

    seen = []
    stats = simulator.Simulator.stats.fget
    monkeypatch.setattr(simulator.Simulator, "stats",
                        property(lambda sim: seen.append(stats(sim)) or seen[-1]))
    import dataclasses

    from swingup_controller.config import ControllerConfig

    # The README's figures are the ideal arm's: the paper's law (arm_limits: none) on the
    # unlimited simulator (sim.limits: none), the --ideal-arm profile.
    # And the paper's gripper (--ideal-gripper): its force changes at once.
    ideal = dataclasses.replace(ControllerConfig(), arm_limits="none", gripper_tau_s=0.0,
                                gripper_delay_s=0.0)
    row = run_regrasp(math.radians(80), math.radians(-110), pitch=math.radians(130),
                      sim_cfg=SimConfig(limits="none", gripper="ideal"), ctrl_cfg=ideal)
    assert row["outcome"] == "success"
    effort = seen[-1].peak_torque[0] / seen[-1].effort_limit[0]  # shoulder
    speed = seen[-1].peak_velocity[1] / seen[-1].velocity_limit[1]  # elbow
    text = (ROOT / "README.md").read_text()
    said = re.search(r"needs ([\d.]+)x the UR5 shoulder's\s+effort limit and ([\d.]+)x "
                     r"the elbow's velocity limit", text)
    assert said is not None
    assert float(said[1]) == round(effort, 2) and float(said[2]) == round(speed, 2)


def _launch_file(monkeypatch: pytest.MonkeyPatch) -> Any:
    _stub_launch(monkeypatch)
    path = ROOT / "src" / "swingup_bringup" / "launch" / "swingup.launch.py"
    spec = importlib.util.spec_from_file_location("swingup_launch", path)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    return launch_file


TRUE_BAR = """/**:
  ros__parameters:
    bar:
      mass: 0.2052
      inertia_com: 1.155e-4
      com_offset: 0.072
      nu: 0.003
      gamma: 0.0036
"""


def test_true_bar_reaches_the_simulator_alone_in_launch_and_demo(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``true_bar:=FILE`` (stub launch) and ``scripts/demo --true-bar FILE`` (graph.py's
    command lines): the simulator gets FILE after its bar.yaml (later files win, so its
    bar is FILE's), the controller and the supervisor do not; and the simulator's merged
    parameters are FILE's bar."""
    from swingup_core.params import build, load_files

    file = tmp_path / "true_bar.yaml"
    file.write_text(TRUE_BAR)
    launch_file = _launch_file(monkeypatch)
    *_, opaque = launch_file.generate_launch_description().args[0]
    started = opaque.kwargs["function"]({"friction": "true", "ideal_arm": "false",
                                         "ideal_gripper": "false", "control_dt": "",
                                         "recorder": "in_process", "free_running": "false",
                                         "true_bar": str(file)})
    files = {n.kwargs["name"]: [p for p in n.kwargs["parameters"] if isinstance(p, str)]
             for n in started}
    assert files["simulator"][-1] == str(file.resolve())
    assert files["simulator"].index(str(file.resolve())) > files["simulator"].index(
        "/opt/share/swingup_core/config/bar.yaml")
    assert all(str(file) not in f for name, f in files.items() if name != "simulator")
    sim = command("simulator", files=table.true_bar_files("simulator", file))
    assert sim[-2:] == ["--params-file", str(file.resolve())]
    assert str(file) not in " ".join(command(
        "controller", files=table.true_bar_files("controller", file)))
    shipped = [sim[i + 1] for i, a in enumerate(sim) if a == "--params-file"]
    bar = build(BarParams, load_files(shipped, "simulator"), "bar.")
    assert (bar.mass, bar.com_offset, bar.nu) == (0.2052, 0.072, 0.003)
    assert bar.mu == BarParams().mu  # not in FILE: bar.yaml's
    assert table.true_bar_files("simulator", "") == []


@pytest.mark.parametrize(("text", "message"), [
    (None, "does not exist"),
    ("bar: [", "not valid YAML"),
    ("/**:\n  ros__parameters:\n    bar:\n      mas: 0.2\n", "unknown parameter"),
    ("/**:\n  ros__parameters:\n    sim:\n      control_dt: 0.002\n", "only bar"),
    ("/**:\n  ros__parameters:\n    bar:\n      mass: -0.2\n", "mass"),
    ("/**:\n  ros__parameters:\n    bar:\n      mass: 1\n", "decimal point"),
    ("/**:\n  ros__parameters:\n    bar:\n      mass: heavy\n", "must be a number"),
    ("/**:\n  ros__parameters:\n    bar:\n      nu: 0.01\n", "gamma"),
    ("/**:\n  ros__parameters: {}\n", "no parameters"),
])
def test_a_bad_true_bar_is_a_clear_error(tmp_path: Path, text: str | None,
                                         message: str) -> None:
    """Missing file, bad YAML, a wrong key, another node's key, a negative mass, an integer
    for a double, a word, nu above gamma, an empty file: a ConfigError (ValueError) naming
    the file and what is wrong, raised before any node starts; ``scripts/demo`` turns it
    into a usage error (exit 2)."""
    file = tmp_path / "bar.yaml"
    if text is not None:
        file.write_text(text)
    with pytest.raises(ValueError, match=message):
        table.true_bar_files("simulator", file)
    with pytest.raises(ConfigError, match=r"true bar|does not exist|not valid YAML"):
        table.check_true_bar(file)


def test_demo_refuses_a_bad_true_bar_before_starting_nodes(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    bar:\n      mass: -0.2\n")
    done = subprocess.run([str(ROOT / "scripts" / "demo"), "--true-bar", str(bad)],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "true bar" in done.stderr and "mass" in done.stderr
    assert "nodes started" not in done.stdout
