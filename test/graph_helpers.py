"""Shared pieces of the graph tests: start the nodes, ask for regrasps."""

from __future__ import annotations

from pathlib import Path

from conftest import ros_env
from graph import Graph  # scripts/lib, on sys.path via conftest

from swingup_supervisor.regrasp_client import as_dict, build_request, call


def start_graph(log_dir: Path, friction: bool = True, record: bool = False,
                env: dict | None = None, bag_dir: Path | None = None) -> Graph:
    """The graph without the recorder. One graph per domain at a time: two would talk.
    ``record``: the supervisor asks a recorder for episode bags, under ``bag_dir`` (the
    test's, never the checkout's ``bags/``)."""
    graph = Graph(log_dir=log_dir, env=env or ros_env())
    try:
        graph.start("simulator", params=[f"sim.friction_enabled:={str(friction).lower()}"])
        # Without friction the paper's bare law: the compensation and the bleed need it.
        graph.start("controller", params=[] if friction else ["controller.law:=paper"])
        bags = [f"bag_dir:={bag_dir or log_dir / 'bags'}"]
        graph.start("supervisor", params=[f"record_episodes:={str(record).lower()}", *bags])
    except BaseException:
        graph.stop()  # never leave half a graph running in the test domain
        raise
    return graph


def regrasp(node, theta_from: float, theta_to: float, pitch: float | None, **kw) -> dict:
    return as_dict(call(node, build_request(theta_from, theta_to, pitch, **kw)))


