"""Shared pieces of the graph tests: start the nodes, ask for regrasps."""

from __future__ import annotations

import time
from pathlib import Path

import rclpy
from conftest import ros_env
from graph import Graph  # scripts/lib, on sys.path via conftest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from swingup_bringup.nodes import (
    arm_profiles,
    friction_profiles,
    graph_nodes,
    gripper_profiles,
    rate_overrides,
    recorder_profiles,
    true_bar_files,
)
from swingup_supervisor.regrasp_client import as_dict, build_request, call


def start_graph(log_dir: Path, friction: bool = True, record: bool = False,
                env: dict | None = None, bag_dir: Path | None = None,
                ideal_arm: bool = False, ideal_gripper: bool = False,
                control_dt: float | None = None, sim_params: tuple[str, ...] = (),
                recorder: str | None = None, ctrl_params: tuple[str, ...] = (),
                true_bar: Path | None = None) -> Graph:
    """The graph. One graph per domain at a time: two would talk.
    ``record``: the supervisor asks the recorder for episode bags, under ``bag_dir`` (the
    test's, never the checkout's ``bags/``); ``recorder``: how the graph records (the node
    table's ``RECORDERS``; default: the simulator hosts the recorder when ``record``, else
    none records). ``ideal_arm``: the node table's ideal_arm
    profile (no URDF limits in the simulator, the controller's unlimited law);
    ``ideal_gripper``: its ideal_gripper profile (the paper's instant gripper force).
    ``control_dt``: the graph's control period (``nodes.rate_overrides``), s;
    ``sim_params``, ``ctrl_params``: more ``name:=value`` for the simulator, the
    controller; ``true_bar``: the simulator's bar file (``scripts/demo --true-bar``)."""
    graph = Graph(log_dir=log_dir, env=env or ros_env())
    recorder = recorder or ("in_process" if record else "off")
    bags = bag_dir or log_dir / "bags"
    try:
        # The node table's friction_off, ideal_arm, ideal_gripper and recorder profiles.
        profiles = (*friction_profiles(friction), *arm_profiles(ideal_arm),
                    *gripper_profiles(ideal_gripper), *recorder_profiles(recorder))
        params = {"simulator": list(sim_params), "controller": list(ctrl_params),
                  "bag_recorder": [f"bag_root:={bags}"],
                  "supervisor": [f"record_episodes:={str(record).lower()}", f"bag_dir:={bags}"]}
        for name in graph_nodes(recorder):
            rate = [f"{k}:={v}" for k, v in rate_overrides(name, control_dt).items()]
            graph.start(name, profiles=profiles, params=[*rate, *params.get(name, [])],
                        files=true_bar_files(name, true_bar))
    except BaseException:
        graph.stop()  # never leave half a graph running in the test domain
        raise
    return graph


def regrasp(node, theta_from: float, theta_to: float, pitch: float | None, **kw) -> dict:
    return as_dict(call(node, build_request(theta_from, theta_to, pitch, **kw)))




def set_parameter(node, target: str, name: str, value) -> tuple[bool, str]:
    """``ros2 param set <target> <name> <value>``: (successful, reason)."""
    client = node.create_client(SetParameters, f"{target}/set_parameters")
    try:
        assert client.wait_for_service(timeout_sec=30), f"no {target}"
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        deadline = time.monotonic() + 30
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert future.done(), f"{target} did not answer the parameter set"
        result = future.result().results[0]
        return result.successful, result.reason
    finally:
        node.destroy_client(client)


def answer_census(graph: Graph | Path) -> str:
    """What the graph's supervisor log says of the answers it sent, for a crowd test's
    failure message: the busy refusals (a lost request if fewer than asked) and the answers
    sent before the asking client's reply path was known. ``graph``: a running graph, or
    its supervisor's log once it is stopped."""
    if isinstance(graph, Graph):
        graph = next(p for p in graph.processes if p.name == "supervisor").log_path
    log = graph.read_text()
    return (f"the supervisor refused {log.count('refusing a regrasp request')}, and "
            f"{log.count('reply reader(s) known')} answer(s) went before the reply path "
            "was known")

