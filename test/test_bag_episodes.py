"""The supervisor's client of the recorder (swingup_supervisor.episode_bags) against a real
bag_recorder process: start/stop, a recorder SIGKILLed mid-episode noticed at once, a
restarted recorder used by the next episode, a missing recorder refused in one line."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from bag_checks import assert_finalised
from conftest import graph_census, wait_for
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64
from test_bag_recorder import recorder_args, recorder_env

from swingup_supervisor import episode_bags
from swingup_supervisor.episode_bags import BagStartError, EpisodeBags

pytestmark = pytest.mark.ros


class Supervisor:
    """A node spun by a multi-threaded executor on a thread, as the supervisor's is."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("episode_bags_test", context=self.context)
        self.float = self.node.create_publisher(Float64, "/test/float", QoSProfile(depth=1000))
        self.bags = EpisodeBags(self.node)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def publish(self, values: range) -> None:
        for value in values:
            self.float.publish(Float64(data=float(value)))
        assert self.float.wait_for_all_acked(rclpy.duration.Duration(seconds=60))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self.thread.join(5)


@pytest.fixture
def sup(monkeypatch) -> Iterator[Supervisor]:
    monkeypatch.setattr(episode_bags, "CORE_TOPICS", ("/test/float",))
    s = Supervisor()
    yield s
    s.close()


def start_recorder(nodes, name: str):
    return nodes(recorder_args("use_sim_time:=false"), name, env=recorder_env())


def test_start_and_stop_a_finalised_episode_bag(sup: Supervisor, nodes, tmp_path: Path) -> None:
    start_recorder(nodes, "recorder")
    path = sup.bags.start(tmp_path / "ep", time.time_ns())
    assert path == str(tmp_path / "ep") and sup.bags.recording and sup.bags.lost() is None
    sup.publish(range(100))
    result = sup.bags.stop()
    assert result.complete and result.text == "" and result.path == path
    counts = assert_finalised(Path(path))
    assert counts["/test/float"] == 100 and result.message_count == sum(counts.values())
    assert not sup.bags.recording and sup.bags.stop().path == ""  # idempotent


@pytest.mark.kills
def test_a_killed_recorder_is_noticed_and_a_restarted_one_records_again(
        sup: Supervisor, nodes, tmp_path: Path) -> None:
    """Issue 15 item 2: SIGKILL mid-episode -> lost() says so without any call timing out;
    stop() answers at once, incomplete; the next episode records with the new recorder."""
    recorder = start_recorder(nodes, "recorder")
    first = sup.bags.start(tmp_path / "killed", time.time_ns())
    sup.publish(range(50))
    recorder.stop(signal.SIGKILL)
    # Only the status publisher's liveliness can say it: nothing here calls the recorder.
    assert wait_for(lambda: sup.bags.lost() is not None, 30), (
        f"the kill went unnoticed: {graph_census(sup.node, topic='/bag_recorder/status')}")
    assert "vanished" in sup.bags.lost()
    result = sup.bags.stop()
    assert not result.complete and result.path == first and "vanished" in result.text
    assert not sup.bags.recording

    start_recorder(nodes, "recorder_2")
    from builtin_interfaces.msg import Time

    now = time.time_ns()  # as ResetSim answers it: a Time
    floor = Time(sec=now // 1_000_000_000, nanosec=now % 1_000_000_000)
    second = sup.bags.start(tmp_path / "after_restart", floor)
    sup.publish(range(20))
    again = sup.bags.stop()
    assert again.complete, again.text
    assert assert_finalised(Path(second))["/test/float"] == 20


def test_no_recorder_is_a_one_line_refusal(sup: Supervisor, tmp_path: Path) -> None:
    with pytest.raises(BagStartError) as refused:
        sup.bags.start(tmp_path / "nobody", time.time_ns())
    assert "no bag_recorder answers" in str(refused.value) and "\n" not in str(refused.value)
    assert sup.bags.lost() is None and not sup.bags.stop().complete
