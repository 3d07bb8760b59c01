"""Shared pieces of the graph tests: start the nodes, ask for regrasps."""

from __future__ import annotations

from pathlib import Path

from conftest import ros_env
from graph import Graph  # scripts/lib, on sys.path via conftest

from swingup_bringup.nodes import friction_profiles
from swingup_supervisor.regrasp_client import as_dict, build_request, call


def start_graph(log_dir: Path, friction: bool = True, record: bool = False,
                env: dict | None = None, bag_dir: Path | None = None) -> Graph:
    """The graph without the recorder. One graph per domain at a time: two would talk.
    ``record``: the supervisor asks a recorder for episode bags, under ``bag_dir`` (the
    test's, never the checkout's ``bags/``)."""
    graph = Graph(log_dir=log_dir, env=env or ros_env())
    try:
        profiles = friction_profiles(friction)  # the node table's friction_off, or none
        graph.start("simulator", profiles=profiles)
        graph.start("controller", profiles=profiles)
        bags = [f"bag_dir:={bag_dir or log_dir / 'bags'}"]
        graph.start("supervisor", params=[f"record_episodes:={str(record).lower()}", *bags])
    except BaseException:
        graph.stop()  # never leave half a graph running in the test domain
        raise
    return graph


def regrasp(node, theta_from: float, theta_to: float, pitch: float | None, **kw) -> dict:
    response = call(node, build_request(theta_from, theta_to, pitch, **kw))
    assert not isinstance(response, str), response
    return as_dict(response)


