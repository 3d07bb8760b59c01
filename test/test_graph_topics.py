"""Issue 16: no topic of the running graph carries JSON in ``std_msgs/String``; issue 14:
the 1 kHz topics have only the readers the lockstep needs.

The default graph (simulator hosting the bag recorder, controller, supervisor asking for
episode bags) runs one recorded regrasp, so that every topic a regrasp creates exists; then
the graph's topic types are read from DDS discovery, as ``ros2 topic list -t`` does, and
each per-step topic's readers, as ``ros2 topic info -v`` lists them.
"""

from __future__ import annotations

import pytest
from conftest import wait_for
from graph_helpers import regrasp, start_graph

pytestmark = pytest.mark.ros

STRING = "std_msgs/msg/String"
#: The typed topics that replaced the JSON ones (issue 16), with their types.
TYPED = {"/swingup/controller/phase": "swingup_interfaces/msg/ControllerPhase",
         "/swingup/sim/status": "swingup_interfaces/msg/SimStatus"}
DISCOVERY_S = 60.0  # a guard for discovery on a loaded machine, not a measure


@pytest.fixture(scope="module")
def recorded_graph(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("graph_topics")
    graph = start_graph(log_dir, record=True, bag_dir=log_dir / "bags")  # recorder: the default
    yield graph
    graph.stop()


#: Issue 14: each per-step topic's readers on the default graph (node names). The state goes
#: to the controller, the command to the simulator, and nothing else: not the supervisor
#: (it follows the controller's action and the simulator's status), not the recorder (the
#: simulator hands these to it in its own process). The controller also reads the joint
#: states: its identification probe (issue 13, ``controller.identify``) needs the efforts.
PER_STEP_READERS = {"/swingup/object_state": ["controller"], "/swingup/command": ["simulator"],
                    "/clock": [], "/joint_states": ["controller"]}


def topic_types(node) -> dict[str, list[str]]:
    """Every topic's types as DDS discovery knows them (``ros2 topic list -t``)."""
    return dict(node.get_topic_names_and_types())


def test_no_topic_of_the_graph_carries_a_string(client_node, recorded_graph) -> None:
    result = regrasp(client_node, 80.0, -110.0, 130.0)
    assert result["success"], result["message"]
    # Discovery runs in the middleware's own threads: poll, no spinning needed.
    assert wait_for(lambda: set(TYPED) <= topic_types(client_node).keys(), DISCOVERY_S)
    topics = topic_types(client_node)
    for name, expected in TYPED.items():
        assert topics.get(name) == [expected], (name, topics.get(name))
    strings = sorted(name for name, types in topics.items() if STRING in types)
    assert strings == [], f"std_msgs/String on {strings}"


def test_a_string_topic_would_be_seen(client_node, recorded_graph) -> None:
    """The check above can fail: a String publisher on the graph is listed as such."""
    from std_msgs.msg import String

    probe = client_node.create_publisher(String, "/test_graph_topics/probe", 1)
    try:
        assert wait_for(lambda: STRING in topic_types(client_node).get(
            "/test_graph_topics/probe", []), DISCOVERY_S)
    finally:
        client_node.destroy_publisher(probe)


def test_the_per_step_topics_have_only_the_lockstep_readers(client_node, recorded_graph) -> None:
    """A supervisor (or recorder) reading a 1 kHz topic would be one more delivery per step
    on the lockstep's critical path: it shows here as a reader, whatever its node's name."""
    result = regrasp(client_node, 80.0, -110.0, 130.0)
    assert result["success"] and result["recorded"], result

    def readers() -> dict[str, list[str]]:
        return {topic: sorted(i.node_name for i in client_node.get_subscriptions_info_by_topic(
            topic)) for topic in PER_STEP_READERS}

    assert wait_for(lambda: readers() == PER_STEP_READERS, 5.0), readers()
    # The supervisor's own subscriptions: events and statuses, all latched, none per step.
    supervisor = {t for t, _ in client_node.get_subscriber_names_and_types_by_node(
        "supervisor", "/")}
    assert supervisor == {"/swingup/sim/status", "/bag_recorder/status",
                          "/swingup/controller/execute/_action/feedback",
                          "/swingup/controller/execute/_action/status"}, supervisor
