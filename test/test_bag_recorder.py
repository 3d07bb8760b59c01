"""bag_recorder as a real process, fed over DDS by this test process; bags read independently.

The test process is a node that publishes /clock and a few std_msgs/sensor_msgs topics. The
recorder runs as ``python -m mcap_recorder.recorder_node``; its bags are read with
rosbags (types from the bag) and with mcap + mcap_ros2. Waiting is on the recorder's
``~/status`` counts, never on elapsed time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from conftest import ROOT, ros_env, wait_for
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from mcap_recorder.recorder_node import split_request
from mcap_recorder.writer import type_hash_from_share

pytestmark = pytest.mark.ros

SRC = ROOT / "src" / "swingup_controller"
RECORDER = [sys.executable, "-m", "mcap_recorder.recorder_node", "--ros-args"]
QOS = QoSProfile(depth=1000)  # deep enough that the publisher never drops an unacked sample
T0_NS = 50_000_000_000  # first sim time tick (50 s)


def recorder_env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH", "")
    return ros_env(PYTHONPATH=f"{SRC}{os.pathsep}{path}" if path else str(SRC))


def recorder_args(bag: Path, *params: str) -> list[str]:
    args = [*RECORDER, "-p", f"bag_path:={bag}", "-p", "discovery_period:=0.1"]
    for param in params:
        args += ["-p", param]
    return args


class Peer:
    """This test's node: publishers, recorder service clients, a private context."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("bag_test_peer", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clock = self.node.create_publisher(Clock, "/clock", QOS)
        self.float = self.node.create_publisher(Float64, "/test/float", QOS)
        self.string = self.node.create_publisher(String, "/test/string", QOS)
        self.joints = self.node.create_publisher(JointState, "/test/joints", QOS)
        self.skip = self.node.create_publisher(Float64, "/test/skip", QOS)
        self.status_client = self.node.create_client(Trigger, "/bag_recorder/status")
        self.stop_client = self.node.create_client(Trigger, "/bag_recorder/stop")
        self.params_client = self.node.create_client(SetParameters, "/bag_recorder/set_parameters")

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 60.0) -> bool:
        return wait_for(lambda: self.executor.spin_once(timeout_sec=0.01) or predicate(), timeout)

    def call(self, client: Any, request: Any) -> Any:
        assert client.wait_for_service(timeout_sec=60), f"{client.srv_name} never appeared"
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=60)
        assert future.done(), f"{client.srv_name} did not answer"
        return future.result()

    def status(self) -> dict[str, Any]:
        return json.loads(self.call(self.status_client, Trigger.Request()).message)

    def wait_matched(self, *publishers: Any) -> None:
        assert self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers)), \
            "the recorder never subscribed"

    def wait_counts(self, expected: dict[str, int]) -> dict[str, Any]:
        state: dict[str, Any] = {}

        def reached() -> bool:
            state.update(self.status())
            return all(state["topics"].get(t, 0) >= n for t, n in expected.items())

        assert wait_for(reached, 60), f"recorder counts {state.get('topics')} != {expected}"
        return state

    def tick(self, ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock.publish(msg)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def peer() -> Iterator[Peer]:
    p = Peer()
    yield p
    p.close()


# --------------------------------------------------------------------------- reading


def rosbags_messages(path: Path) -> dict[str, list[tuple[int, Any]]]:
    found: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([path]) as reader:
        for conn in reader.connections:
            found.setdefault(conn.topic, [])
        for conn, log_time, raw in reader.messages():
            found[conn.topic].append((log_time, reader.deserialize(raw, conn.msgtype)))
    return found


def mcap_messages(mcap_path: Path) -> dict[str, list[tuple[int, int, Any]]]:
    found: dict[str, list[tuple[int, int, Any]]] = {}
    with mcap_path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            found.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, decoded))
    return found


def metadata(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def yaml_counts(bag: Path) -> dict[str, int]:
    return {t["topic_metadata"]["name"]: t["message_count"]
            for t in metadata(bag)["topics_with_message_count"]}


def assert_finalised(bag: Path) -> None:
    """Summary written, and metadata.yaml agrees with the file's statistics."""
    mcap_path = bag / f"{bag.name}_0.mcap"
    with mcap_path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None, "bag was not finalised"
    by_topic = {c.topic: summary.statistics.channel_message_counts.get(cid, 0)
                for cid, c in summary.channels.items()}
    assert yaml_counts(bag) == by_topic
    assert metadata(bag)["message_count"] == summary.statistics.message_count


# --------------------------------------------------------------------------- tests


def test_sim_time_episodes_split_and_stop(peer: Peer, nodes, tmp_path: Path) -> None:
    ep1, ep2 = tmp_path / "ep1", tmp_path / "ep2"
    recorder = nodes(recorder_args(ep1, "use_sim_time:=true", "max_chunk_interval:=0.2"),
                     "recorder", env=recorder_env())
    peer.wait_matched(peer.clock, peer.float, peer.string, peer.joints)
    # One /clock reader: the recorder's own; rclpy's TimeSource one is dropped (a second
    # 1 kHz delivery per tick for nothing).
    peer.spin_until(lambda: peer.clock.get_subscription_count() >= 2, timeout=1.0)
    assert peer.clock.get_subscription_count() == 1

    # Before the first /clock tick: held back, then stamped with that tick (not 0).
    early = 5
    for i in range(early):
        peer.float.publish(Float64(data=float(i)))
    assert wait_for(lambda: peer.status()["pending_before_clock"] >= early, 60)
    steps = 300
    for k in range(steps + 1):
        peer.tick(T0_NS + k * 1_000_000)
        if k:
            peer.float.publish(Float64(data=float(early + k - 1)))
            peer.string.publish(String(data=f"s{k}"))
            if k % 10 == 0:
                peer.joints.publish(JointState(name=["j"], position=[float(k)]))
        peer.executor.spin_once(timeout_sec=0)
    first = {"/test/float": early + steps, "/test/string": steps, "/test/joints": steps // 10,
             "/clock": steps + 1}
    peer.wait_counts(first)

    answer = peer.call(peer.params_client, split_request(ep2)).results[0]
    assert answer.successful, answer.reason
    assert_finalised(ep1)
    got = rosbags_messages(ep1)
    assert {t: len(got[t]) for t in first} == first
    assert {t: yaml_counts(ep1)[t] for t in first} == first
    floats = got["/test/float"]
    assert [m.data for _, m in floats] == [float(i) for i in range(early + steps)]
    assert [t for t, _ in floats[:early]] == [T0_NS] * early
    stamps = [t for items in got.values() for t, _ in items]
    assert min(stamps) >= T0_NS and max(stamps) <= T0_NS + steps * 1_000_000
    times = [t for t, _ in floats]
    assert times == sorted(times)
    decoded = mcap_messages(ep1 / "ep1_0.mcap")
    assert [m.data for _, _, m in decoded["/test/string"]] == [f"s{k}" for k in range(1, steps + 1)]
    assert [m.position[0] for _, _, m in decoded["/test/joints"]] == [
        float(k) for k in range(10, steps + 1, 10)]
    topic_meta = {t["topic_metadata"]["name"]: t["topic_metadata"]
                  for t in metadata(ep1)["topics_with_message_count"]}
    offered = topic_meta["/test/float"]["offered_qos_profiles"]
    assert offered[0]["reliability"] == "reliable" and offered[0]["durability"] == "volatile"
    assert topic_meta["/test/float"]["type_description_hash"] == type_hash_from_share(
        "std_msgs/msg/Float64")

    # Second episode: only what came after the split.
    more = 100
    for k in range(steps + 1, steps + 1 + more):
        peer.tick(T0_NS + k * 1_000_000)
        peer.float.publish(Float64(data=float(1000 + k)))
        peer.executor.spin_once(timeout_sec=0)
    peer.wait_counts({"/test/float": more, "/clock": more})
    refused = peer.call(peer.params_client, split_request(ep1)).results[0]
    assert not refused.successful and "already exists" in refused.reason
    state = peer.status()
    assert state["recording"] and state["bag_path"] == str(ep2)

    stop = peer.call(peer.stop_client, Trigger.Request())
    assert stop.success and json.loads(stop.message)["bag_path"] == str(ep2)
    assert_finalised(ep2)
    second = rosbags_messages(ep2)
    assert [m.data for _, m in second["/test/float"]] == [
        float(1000 + k) for k in range(steps + 1, steps + 1 + more)]
    assert len(second["/test/string"]) == 0 and len(second["/clock"]) == more
    assert not peer.status()["recording"]
    assert not peer.call(peer.stop_client, Trigger.Request()).success
    assert recorder.alive()


@pytest.mark.parametrize(("sig", "executor"), [(signal.SIGINT, "events"),
                                                (signal.SIGTERM, "single")])
def test_signal_finalises_the_bag(peer: Peer, nodes, tmp_path: Path, sig: int,
                                  executor: str) -> None:
    bag = tmp_path / "signalled"
    recorder = nodes(recorder_args(bag, f"executor:={executor}", "topics_exclude:=['/test/skip']"),
                     "recorder", env=recorder_env())
    peer.wait_matched(peer.float, peer.string)
    count = 400
    for i in range(count):
        peer.float.publish(Float64(data=float(i)))
        peer.string.publish(String(data=str(i)))
        peer.skip.publish(Float64(data=-1.0))
        peer.executor.spin_once(timeout_sec=0)
    peer.wait_counts({"/test/float": count, "/test/string": count})
    assert recorder.stop(sig, timeout=30) == 0
    assert_finalised(bag)
    got = mcap_messages(bag / "signalled_0.mcap")
    assert "/test/skip" not in yaml_counts(bag)
    assert [m.data for _, _, m in got["/test/float"]] == [float(i) for i in range(count)]
    assert [m.data for _, _, m in got["/test/string"]] == [str(i) for i in range(count)]
    same = [log == pub for log, pub, _ in got["/test/float"]]
    if executor == "events":
        assert all(same)  # EventsExecutor gives no message info: publish_time = log_time
    else:
        assert not all(same)  # the DDS source timestamp
    assert {t: len(v) for t, v in rosbags_messages(bag).items()} == yaml_counts(bag)


@pytest.mark.kills
def test_sigkill_leaves_a_bag_readable_to_its_last_chunk(peer: Peer, nodes,
                                                          tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    recorder = nodes(recorder_args(bag, "chunk_size:=4096", "max_chunk_interval:=0.05"),
                     "recorder", env=recorder_env())
    peer.wait_matched(peer.float)
    sent = 0

    def committed_enough() -> bool:
        nonlocal sent
        for _ in range(50):
            peer.float.publish(Float64(data=float(sent)))
            sent += 1
        peer.executor.spin_once(timeout_sec=0)
        return peer.status()["committed_message_count"] >= 1000

    assert wait_for(committed_enough, 120)
    committed = peer.status()["committed_message_count"]
    recorder.stop(signal.SIGKILL)

    got = rosbags_messages(bag)  # the directory, through the metadata.yaml kept current
    values = [m.data for _, m in got["/test/float"]]
    assert sum(len(items) for items in got.values()) >= committed
    assert values == [float(i) for i in range(len(values))]  # an unbroken prefix
    with (bag / "killed_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is None
        via_mcap = [d.data for _, c, _, d in reader.iter_decoded_messages()
                    if c.topic == "/test/float"]
    assert via_mcap == values

    result = subprocess.run(
        [sys.executable, "-m", "mcap_recorder.cli", "recover", str(bag)],
        env=recorder_env(), capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert_finalised(bag)
    assert [m.data for _, m in rosbags_messages(bag)["/test/float"]] == values


def test_idle_until_the_supervisor_starts_an_episode(peer: Peer, nodes, tmp_path: Path) -> None:
    """As config/recorder.yaml runs it: record_on_start false, the first bag_path opens a bag."""
    nodes([*RECORDER, "--params-file", str(ROOT / "config" / "recorder.yaml"),
           "-p", "discovery_period:=0.1", "-p", "use_sim_time:=false"],
          "recorder", env=recorder_env())
    peer.wait_matched(peer.float)
    state = peer.status()
    assert not state["recording"] and state["bag_path"] == ""
    assert not peer.call(peer.stop_client, Trigger.Request()).success
    bag = tmp_path / "regrasp_0001"
    answer = peer.call(peer.params_client, split_request(bag)).results[0]
    assert answer.successful, answer.reason
    for i in range(50):
        peer.float.publish(Float64(data=float(i)))
    peer.wait_counts({"/test/float": 50})
    summary = json.loads(peer.call(peer.stop_client, Trigger.Request()).message)
    assert summary["topics"]["/test/float"] == 50 and summary["bag_path"] == str(bag)
    assert_finalised(bag)
    assert yaml_counts(bag)["/test/float"] == 50
