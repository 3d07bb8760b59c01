"""Stopping the graph: every node exits 0 on Ctrl-C and logs no traceback.

A module of its own: its graph must be the only one on the test run's domain (a module
fixture graph elsewhere would answer the regrasp instead).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from graph_helpers import regrasp, start_graph

pytestmark = pytest.mark.ros


def test_a_stopped_graph_exits_cleanly(client_node, tmp_path: Path) -> None:
    """SIGINT to every node after a recorded regrasp: exit 0, no traceback in any log
    (threads included: an exception in a helper thread is printed, not raised)."""
    logs = tmp_path / "logs"
    graph = start_graph(logs, record=True, bag_dir=tmp_path / "bags")
    try:
        result = regrasp(client_node, 80.0, -110.0, 130.0)
        assert result["success"], result["message"]
        assert result["bag"] and Path(result["bag"]).is_relative_to(tmp_path), result
    finally:
        codes = graph.stop()
    # Three nodes: the simulator hosts the recorder (the default, issue 14).
    assert codes == dict.fromkeys(codes, 0) and len(codes) == 3, codes
    for log in logs.glob("*.log"):
        text = log.read_text()
        assert "Traceback" not in text and "Exception" not in text, f"{log.name}:\n{text}"
