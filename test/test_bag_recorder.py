"""bag_recorder as a real process, fed over DDS by this test process; bags read independently.

The test process is a node that publishes /clock and a few std_msgs/sensor_msgs topics and
drives the recorder through its typed services (``StartBag``, ``StopBag``) and its
``RecorderStatus`` topic. The recorder runs as ``python -m mcap_recorder.recorder_node``; its
bags are read with rosbags (types from the bag) and with mcap + mcap_ros2. Waiting is on DDS
acknowledgements (every message published is in the recorder's reader queue) and on the
recorder's status, never on elapsed time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from bag_checks import assert_finalised
from builtin_interfaces.msg import Time
from conftest import ROOT, graph_census, ros_env, wait_for
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rcl_interfaces.srv import GetParameters
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from mcap_recorder.writer import type_hash_from_share
from mcap_recorder_interfaces.msg import RecorderStatus
from mcap_recorder_interfaces.srv import StartBag, StopBag

pytestmark = pytest.mark.ros

RECORDER = [sys.executable, "-m", "mcap_recorder.recorder_node", "--ros-args"]
QOS = QoSProfile(depth=1000)  # deep enough that the publisher never drops an unacked sample
STATUS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
T0_NS = 50_000_000_000  # first sim time tick (50 s)


def recorder_env() -> dict[str, str]:
    src = str(ROOT / "src" / "mcap_recorder")
    path = os.environ.get("PYTHONPATH", "")
    return ros_env(PYTHONPATH=f"{src}{os.pathsep}{path}" if path else src)


def recorder_args(*params: str) -> list[str]:
    args = [*RECORDER, "-p", "discovery_period:=0.1"]
    for param in params:
        args += ["-p", param]
    return args


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Peer:
    """This test's node: publishers, the recorder's clients and status, a private context."""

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
        self.start_client = self.node.create_client(StartBag, "/bag_recorder/start")
        self.stop_client = self.node.create_client(StopBag, "/bag_recorder/stop")
        self.statuses: list[RecorderStatus] = []
        self.node.create_subscription(RecorderStatus, "/bag_recorder/status",
                                      self.statuses.append, STATUS_QOS)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 60.0) -> bool:
        return wait_for(lambda: self.executor.spin_once(timeout_sec=0.01) or predicate(), timeout)

    def call(self, client: Any, request: Any) -> Any:
        assert client.wait_for_service(timeout_sec=60), f"{client.srv_name} never appeared"
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=60)
        assert future.done(), (f"{client.srv_name} did not answer: "
                               f"{graph_census(self.node, service=client.srv_name)}")
        return future.result()

    def start(self, path: Path | str, floor_ns: int = 0) -> StartBag.Response:
        return self.call(self.start_client,
                         StartBag.Request(path=str(path), start_time=stamp(floor_ns)))

    def stop(self) -> StopBag.Response:
        return self.call(self.stop_client, StopBag.Request())

    def status(self) -> RecorderStatus:
        assert self.spin_until(lambda: bool(self.statuses)), "no /bag_recorder/status"
        return self.statuses[-1]

    def wait_matched(self, *publishers: Any) -> None:
        assert self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers)), \
            "the recorder never subscribed"

    def wait_delivered(self, *publishers: Any) -> None:
        """Every message published so far is in the recorder's reader queues (acknowledged)."""
        for publisher in publishers:
            assert publisher.wait_for_all_acked(Duration(seconds=60)), publisher.topic_name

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


# --------------------------------------------------------------------------- tests


def test_sim_time_episodes_split_and_stop(peer: Peer, nodes, tmp_path: Path) -> None:
    ep1, ep2 = tmp_path / "ep1", tmp_path / "ep2"
    recorder = nodes(recorder_args("use_sim_time:=true", "max_chunk_interval:=0.2"),
                     "recorder", env=recorder_env())
    peer.wait_matched(peer.clock, peer.float, peer.string, peer.joints)
    # One /clock reader: the recorder's own; rclpy's TimeSource one is dropped (a second
    # 1 kHz delivery per tick for nothing).
    peer.spin_until(lambda: peer.clock.get_subscription_count() >= 2, timeout=1.0)
    assert peer.clock.get_subscription_count() == 1
    started = peer.start(ep1)
    assert started.success and started.path == str(ep1), started.message

    # Before the first /clock tick: held back, then stamped with that tick (not 0).
    early = 5
    for i in range(early):
        peer.float.publish(Float64(data=float(i)))
    peer.wait_delivered(peer.float)  # received before the first tick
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
    peer.wait_delivered(peer.clock, peer.float, peer.string, peer.joints)

    answer = peer.start(ep2)  # a split: ep1 is finalised with all it received
    assert answer.success, answer.message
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
    peer.wait_delivered(peer.clock, peer.float)
    refused = peer.start(ep1)
    assert not refused.success and "already exists" in refused.message
    assert peer.spin_until(lambda: peer.status().path == str(ep2))
    assert peer.status().state == RecorderStatus.RECORDING

    stop = peer.stop()
    assert stop.success and stop.path == str(ep2)
    assert stop.message_count == sum(assert_finalised(ep2).values())
    second = rosbags_messages(ep2)
    assert [m.data for _, m in second["/test/float"]] == [
        float(1000 + k) for k in range(steps + 1, steps + 1 + more)]
    assert len(second["/test/string"]) == 0 and len(second["/clock"]) == more
    assert peer.spin_until(lambda: peer.status().state == RecorderStatus.IDLE)
    assert not peer.stop().success
    assert recorder.alive()


@pytest.mark.parametrize(("sig", "executor"), [(signal.SIGINT, "events"),
                                                (signal.SIGTERM, "single")])
def test_signal_finalises_the_bag(peer: Peer, nodes, tmp_path: Path, sig: int,
                                  executor: str) -> None:
    bag = tmp_path / "signalled"
    recorder = nodes(recorder_args(f"executor:={executor}", "topics_exclude:=['/test/skip']",
                                   "use_sim_time:=false"), "recorder", env=recorder_env())
    peer.wait_matched(peer.float, peer.string)
    assert peer.start(bag).success
    count = 400
    for i in range(count):
        peer.float.publish(Float64(data=float(i)))
        peer.string.publish(String(data=str(i)))
        peer.skip.publish(Float64(data=-1.0))
        peer.executor.spin_once(timeout_sec=0)
    peer.wait_delivered(peer.float, peer.string)
    assert recorder.stop(sig, timeout=30) == 0
    assert_finalised(bag)
    got = mcap_messages(bag / "signalled_0.mcap")
    assert "/test/skip" not in yaml_counts(bag)
    assert [m.data for _, _, m in got["/test/float"]] == [float(i) for i in range(count)]
    assert [m.data for _, _, m in got["/test/string"]] == [str(i) for i in range(count)]
    # publish_time is the DDS source timestamp (issue 15 item 10), with either executor:
    # before the receive time, and in publication order.
    publish = [pub for _, pub, _ in got["/test/float"]]
    assert all(pub < log for log, pub, _ in got["/test/float"])
    assert publish == sorted(publish)
    assert {t: len(v) for t, v in rosbags_messages(bag).items()} == yaml_counts(bag)


@pytest.mark.kills
def test_sigkill_leaves_a_bag_readable_to_its_last_chunk(peer: Peer, nodes,
                                                          tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    recorder = nodes(recorder_args("chunk_size:=4096", "max_chunk_interval:=0.05",
                                   "use_sim_time:=false"), "recorder", env=recorder_env())
    peer.wait_matched(peer.float)
    assert peer.start(bag).success
    sent = 0

    def committed_enough() -> bool:
        nonlocal sent
        for _ in range(50):
            peer.float.publish(Float64(data=float(sent)))
            sent += 1
        peer.executor.spin_once(timeout_sec=0)
        return bool(peer.statuses) and peer.statuses[-1].message_count >= 1000

    assert wait_for(committed_enough, 120)  # the status says what is on disk, per chunk
    committed = peer.statuses[-1].message_count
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
    with pytest.raises(AssertionError, match="not finalised"):
        assert_finalised(bag)

    result = subprocess.run(
        [sys.executable, "-m", "mcap_recorder.cli", "recover", str(bag)],
        env=recorder_env(), capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert_finalised(bag)
    assert [m.data for _, m in rosbags_messages(bag)["/test/float"]] == values


def test_idle_until_the_supervisor_starts_an_episode(peer: Peer, nodes, tmp_path: Path) -> None:
    """As config/recorder.yaml runs it: idle until /bag_recorder/start opens a bag."""
    nodes([*RECORDER, "--params-file", str(ROOT / "config" / "recorder.yaml"),
           "-p", "discovery_period:=0.1", "-p", "use_sim_time:=false"],
          "recorder", env=recorder_env())
    peer.wait_matched(peer.float)
    state = peer.status()
    assert state.state == RecorderStatus.IDLE and state.path == ""
    assert not peer.stop().success
    bag = tmp_path / "regrasp_0001"
    answer = peer.start(bag)
    assert answer.success and answer.path == str(bag), answer.message
    assert peer.start(bag).success  # asked again (a lost answer re-sent): the same bag goes on
    for i in range(50):
        peer.float.publish(Float64(data=float(i)))
    peer.wait_delivered(peer.float)
    stop = peer.stop()
    assert stop.path == str(bag) and stop.message_count == sum(assert_finalised(bag).values())
    assert yaml_counts(bag)["/test/float"] == 50


def test_no_parameter_file_behaves_as_the_shipped_file(peer: Peer, nodes) -> None:
    """``ros2 run`` with no file: the defaults are config/recorder.yaml's (issue 15 item 5)."""
    nodes(RECORDER[:-1], "recorder", env=recorder_env())
    assert peer.spin_until(lambda: bool(peer.statuses))
    assert peer.status().state == RecorderStatus.IDLE  # the code's default recorded at once
    shipped = yaml.safe_load((ROOT / "config" / "recorder.yaml").read_text())
    shipped = shipped["/**"]["ros__parameters"]
    client = peer.node.create_client(GetParameters, "/bag_recorder/get_parameters")
    names = sorted(shipped)
    values = peer.call(client, GetParameters.Request(names=names)).values
    from rclpy.parameter import parameter_value_to_python

    assert {n: parameter_value_to_python(v) for n, v in zip(names, values, strict=True)} == \
        shipped


def test_a_bag_started_after_the_event_holds_it_from_its_floor(peer: Peer, nodes,
                                                                tmp_path: Path) -> None:
    """The idle ring buffer and the publish-time floor (issue 15 items 1, 18 item 1): a bag
    started after a reset holds the reset's first tick and state, and nothing older."""
    nodes(recorder_args("use_sim_time:=true"), "recorder", env=recorder_env())
    peer.wait_matched(peer.clock, peer.float)
    for k in range(5):  # the previous episode, recorded by no one
        peer.tick(T0_NS + k * 1_000_000)
        peer.float.publish(Float64(data=-1.0 - k))
    peer.wait_delivered(peer.clock, peer.float)
    floor = time.time_ns()  # the reset: what is published from now on is the new episode's
    peer.tick(T0_NS + 10_000_000)
    for k in range(3):
        peer.float.publish(Float64(data=float(k)))
    peer.wait_delivered(peer.clock, peer.float)
    bag = tmp_path / "after_reset"
    assert peer.start(bag, floor).success  # asked only now, after the episode's first messages
    peer.float.publish(Float64(data=3.0))
    peer.wait_delivered(peer.float)
    assert peer.stop().message_count == sum(assert_finalised(bag).values())
    got = mcap_messages(bag / "after_reset_0.mcap")
    assert [m.data for _, _, m in got["/test/float"]] == [0.0, 1.0, 2.0, 3.0]
    assert [(m.clock.sec, m.clock.nanosec) for _, _, m in got["/clock"]] == [(50, 10_000_000)]
    ours = [item for topic in ("/clock", "/test/float") for item in got[topic]]
    assert all(pub >= floor for _, pub, _ in ours)
    assert {log for log, _, _ in ours} == {T0_NS + 10_000_000}
