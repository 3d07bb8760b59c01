"""bag.writer: rosbag2 (Jazzy) MCAP bags, checked with independent readers.

Readers: ``rosbags`` (``AnyReader`` with the types taken from the bag itself, no type
registration here) and ``mcap`` + ``mcap_ros2``'s decoder. Message bytes are made with
rosbags' CDR serializer (rclpy's ``serialize_message`` pads some types with stray bytes).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT, wait_for
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from mcap_recorder.writer import (
    DURATION_INFINITE_NS,
    ROSBAG2_CHUNK_SIZE,
    TIME_MAX_NS,
    BagError,
    BagStats,
    MessageDefinitionNotFoundError,
    Rosbag2McapWriter,
    TopicInfo,
    bag_metadata,
    dump_yaml,
    find_interface_file,
    message_definition,
    metadata_yaml,
    msg_dependencies,
    qos_profile,
    recover_bag,
    scan_mcap,
    serialize_qos_profiles,
    type_hash_from_share,
)

SRC = ROOT / "src" / "swingup_controller"
SEP = "=" * 80
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


# --------------------------------------------------------------------------- helpers


def _default(typestore: Any, desc: tuple[Any, Any]) -> Any:
    kind, sub = desc
    if kind == Nodetype.BASE:
        return {"string": "", "bool": False}.get(sub[0], 0)
    if kind == Nodetype.NAME:
        return make_msg(typestore, sub)
    if kind == Nodetype.ARRAY:
        return [_default(typestore, sub[0]) for _ in range(sub[1])]
    return []


def make_msg(typestore: Any, type_name: str, **values: Any) -> Any:
    """A message of ``type_name`` with ``values`` and zeros elsewhere (whatever its fields)."""
    fields = typestore.fielddefs[type_name][1]
    kwargs = {name: values[name] if name in values else _default(typestore, desc)
              for name, desc in fields}
    return typestore.types[type_name](**kwargs)


def cdr(typestore: Any, type_name: str, **values: Any) -> bytes:
    return bytes(typestore.serialize_cdr(make_msg(typestore, type_name, **values), type_name))


def topic(name: str, type_name: str, **qos: Any) -> TopicInfo:
    return TopicInfo(name, type_name, (qos_profile(**qos),), type_hash_from_share(type_name))


def write_sample_bag(path: Path, counts: dict[str, int], **options: Any) -> dict[str, list]:
    """Float64 on /a, String on /b, JointState on /c; message i at 1 ms * i (+ topic offset)."""
    types = {"/a": "std_msgs/msg/Float64", "/b": "std_msgs/msg/String",
             "/c": "sensor_msgs/msg/JointState"}
    sent: dict[str, list] = {name: [] for name in counts}
    with Rosbag2McapWriter(path, **options) as bag:
        for name in counts:
            bag.add_topic(topic(name, types[name], depth=7))
        for i in range(max(counts.values())):
            for k, name in enumerate(counts):
                if i >= counts[name]:
                    continue
                log_time = 1_000_000_000 + i * 1_000_000 + k * 1000
                bag.write(name, _sample(name, i), log_time, publish_time=log_time - 5)
                sent[name].append((log_time, i))
    return sent


def _sample(name: str, i: int) -> bytes:
    if name == "/a":
        return cdr(TYPESTORE, "std_msgs/msg/Float64", data=float(i))
    if name == "/b":
        return cdr(TYPESTORE, "std_msgs/msg/String", data=f"message {i}")
    import numpy as np

    return cdr(TYPESTORE, "sensor_msgs/msg/JointState", name=["j0", "j1"],
               position=np.array([float(i), -1.0]), velocity=np.array([], dtype=float),
               effort=np.array([], dtype=float))


def _value(name: str, msg: Any) -> int:
    if name == "/a":
        return int(msg.data)
    if name == "/b":
        return int(msg.data.split()[1])
    return int(msg.position[0])


def read_rosbags(path: Path) -> dict[str, list[tuple[int, int]]]:
    """``{topic: [(log_time, value)]}`` through rosbags, types from the bag's own schemas."""
    found: dict[str, list[tuple[int, int]]] = {}
    with AnyReader([path]) as reader:
        for conn in reader.connections:
            found.setdefault(conn.topic, [])
        for conn, log_time, raw in reader.messages():
            found[conn.topic].append((log_time, _value(conn.topic, reader.deserialize(
                raw, conn.msgtype))))
    return found


def read_mcap(mcap_path: Path) -> dict[str, list[tuple[int, int]]]:
    """The same through mcap + mcap_ros2 (dynamic decoders from the schemas)."""
    found: dict[str, list[tuple[int, int]]] = {}
    with mcap_path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            found.setdefault(channel.topic, []).append(
                (message.log_time, _value(channel.topic, decoded)))
    return found


def load_metadata(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def yaml_counts(bag: Path) -> dict[str, int]:
    return {t["topic_metadata"]["name"]: t["message_count"]
            for t in load_metadata(bag)["topics_with_message_count"]}


# --------------------------------------------------------------------------- definitions


def _msg_text(type_name: str) -> str:
    return find_interface_file(type_name).read_text()


def test_definition_is_the_msg_text_then_each_dependency_once() -> None:
    header = message_definition("std_msgs/msg/Header")
    assert header == (_msg_text("std_msgs/msg/Header") + f"\n{SEP}\nMSG: builtin_interfaces/Time\n"
                      + _msg_text("builtin_interfaces/msg/Time"))
    pose = message_definition("geometry_msgs/msg/PoseStamped")
    names = [line[5:] for line in pose.splitlines() if line.startswith("MSG: ")]
    # Depth first in sorted order, as rosbag2's LocalMessageDefinitionSource lists them.
    assert names == ["geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
                     "std_msgs/Header", "builtin_interfaces/Time"]
    assert pose.count(SEP) == len(names)
    assert pose.startswith(_msg_text("geometry_msgs/msg/PoseStamped"))


def test_same_package_types_without_prefix_resolve() -> None:
    assert msg_dependencies("Marker[] markers\n# Foo x\nuint8 A=1\n", "visualization_msgs") == [
        "visualization_msgs/Marker"]
    text = message_definition("visualization_msgs/msg/MarkerArray")
    assert f"{SEP}\nMSG: visualization_msgs/Marker\n" in text
    assert text.count("MSG: std_msgs/Header") == 1


@pytest.mark.parametrize("type_name", [
    "std_msgs/msg/Float64", "std_msgs/msg/Header", "sensor_msgs/msg/JointState",
    "sensor_msgs/msg/Imu", "geometry_msgs/msg/PoseStamped", "rosgraph_msgs/msg/Clock",
    "visualization_msgs/msg/MarkerArray", "rcl_interfaces/msg/Log",
])
def test_definition_hashes_like_rosidl(type_name: str) -> None:
    """rosbags' RIHS01 hash of the text equals the hash rosidl installed with the type."""
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(type_name), type_name))
    assert store.hash_rihs01(type_name) == type_hash_from_share(type_name) != ""


def test_project_interfaces_hash_like_rosidl() -> None:
    for type_name in ("swingup_interfaces/msg/ObjectState",
                      "swingup_interfaces/msg/GripperCommand"):
        try:
            text = message_definition(type_name)
        except MessageDefinitionNotFoundError:
            pytest.skip("swingup_interfaces is not built (source install/setup.bash)")
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(text, type_name))
        assert store.hash_rihs01(type_name) == type_hash_from_share(type_name)
        assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text


def test_unknown_type_is_a_clear_error() -> None:
    with pytest.raises(MessageDefinitionNotFoundError, match=r"nope_msgs/msg/Thing\.msg"):
        message_definition("nope_msgs/msg/Thing")
    with pytest.raises(BagError, match="not a ROS interface type"):
        message_definition("not a type")


# --------------------------------------------------------------------------- YAML


def test_yaml_is_block_style_and_round_trips() -> None:
    tree = {"a": "", "b": None, "c": [], "d": {"x": 1, "y": True}, "e": ["p", {"q": "7"}],
            "f": "/topic/name", "g": "yes", "h": "RIHS01_00ff"}
    text = dump_yaml(tree)
    assert yaml.safe_load(text) == tree
    assert 'a: ""' in text and "b: ~" in text and "c: []" in text and "f: /topic/name" in text
    profiles = [qos_profile(), qos_profile(history="unknown", depth=0, reliability="best_effort")]
    qos_text = serialize_qos_profiles(profiles)
    assert qos_text.startswith("- history: keep_last\n  depth: 10\n")
    assert yaml.safe_load(qos_text) == profiles
    assert profiles[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert DURATION_INFINITE_NS == 2**63 - 1


#: metadata.yaml of the one-topic bag below, as the hand-written emitter (before PyYAML) wrote it.
ONE_TOPIC_YAML = """\
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2000000
  starting_time:
    nanoseconds_since_epoch: 1000000000
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /a
        type: std_msgs/msg/Float64
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 7
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_abababababababababababababababababababababababab
      message_count: 3
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - one_0.mcap
  files:
    - path: one_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1000000000
      duration:
        nanoseconds: 2000000
      message_count: 3
  custom_data: ~
  ros_distro: jazzy
"""
#: sha256 of what the hand-written emitter wrote for each bag of ``golden_bags`` (and for
#: the channel QoS text), taken from commit 568c7e2 before it was replaced by PyYAML.
GOLDEN_SHA256 = {
    "one_topic": "69ecbe6e7875c0f7f620960adc35af7f0133217c19bcdb927be78692aacf57a2",
    "three_topics": "9816315e246f712c731eca34838a26d32863e7e106a0cb3bed714c1d5d1362d7",
    "empty": "f80f15d36a4febff8b907d299a4e0b0e76b7243c3ac9cb06cadee45ecec43741",
    "no_topics": "d1f824d45e4ffbe736fa0f0f522549447dfb4a00ddde3c389e50a467943f3f8a",
    "qos": "d130d8d0b75b85545506abdf8335337a18334a69a661ffdf1936f59559f10c2d",
}


def golden_bags() -> dict[str, str]:
    """metadata.yaml texts of four bags (QoS variety, no hash, no messages, no topics)."""
    qos = (qos_profile(depth=7),)
    odd = (qos_profile(history="keep_all", depth=0, reliability="best_effort",
                       durability="transient_local", deadline_ns=1_500_000_000,
                       liveliness="manual_by_topic", avoid_ros_namespace_conventions=True),
           qos_profile())
    a = TopicInfo("/a", "std_msgs/msg/Float64", qos, "RIHS01_" + "ab" * 24)
    b = TopicInfo("/b", "std_msgs/msg/String", odd, "")
    c = TopicInfo("/swingup/object_state", "swingup_interfaces/msg/ObjectState", (), "RIHS01_00ff")
    counts = {"/a": 500, "/b": 100, "/swingup/object_state": 0}
    return {
        "one_topic": metadata_yaml(bag_metadata(
            "one_0.mcap", [a], BagStats({"/a": 3}, 1_000_000_000, 1_002_000_000))),
        "three_topics": metadata_yaml(bag_metadata(
            "run_0.mcap", [a, b, c], BagStats(counts, 1_000_000_000, 1_499_000_000))),
        "empty": metadata_yaml(bag_metadata("empty_0.mcap", [a], BagStats())),
        "no_topics": metadata_yaml(bag_metadata("none_0.mcap", [], BagStats(), ros_distro="")),
        "qos": serialize_qos_profiles([qos_profile(depth=7),
                                       qos_profile(reliability="best_effort")]),
    }


def test_metadata_yaml_is_byte_identical_to_the_hand_written_emitters() -> None:
    """PyYAML replaced a 70-line emitter (issue 16); what it writes did not change a byte."""
    import hashlib

    texts = golden_bags()
    assert texts["one_topic"] == ONE_TOPIC_YAML
    assert {name: hashlib.sha256(text.encode()).hexdigest()
            for name, text in texts.items()} == GOLDEN_SHA256
    assert yaml.safe_load(texts["three_topics"])["rosbag2_bagfile_information"][
        "topics_with_message_count"][1]["topic_metadata"]["type_description_hash"] == ""


# --------------------------------------------------------------------------- bags


def test_bag_reads_back_with_rosbags_and_mcap(tmp_path: Path) -> None:
    counts = {"/a": 700, "/b": 350, "/c": 90}
    bag = tmp_path / "run1"
    sent = write_sample_bag(bag, counts, chunk_size=16 * 1024)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run1_0.mcap"]
    expected = {name: [(t, i) for t, i in items] for name, items in sent.items()}
    assert read_rosbags(bag) == expected
    assert read_rosbags(bag / "run1_0.mcap") == expected
    assert read_mcap(bag / "run1_0.mcap") == expected


def test_mcap_layout_is_rosbag2s(tmp_path: Path) -> None:
    bag = tmp_path / "run2"
    write_sample_bag(bag, {"/a": 400, "/c": 50}, chunk_size=8 * 1024)
    with (bag / "run2_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        header, summary = reader.get_header(), reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 450
    assert len(summary.chunk_indexes) > 2
    for chunk in summary.chunk_indexes:
        assert chunk.compression == "zstd" and chunk.message_index_offsets
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {"std_msgs/msg/Float64", "sensor_msgs/msg/JointState"}
    assert all(s.encoding == "ros2msg" for s in schemas.values())
    assert schemas["sensor_msgs/msg/JointState"].data.decode() == message_definition(
        "sensor_msgs/msg/JointState")
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert isinstance(profiles, list) and profiles[0]["depth"] == 7
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    inner = yaml.safe_load(metadata["rosbag2"]["serialized_metadata"])
    assert inner == load_metadata(bag)


def test_metadata_yaml_matches_the_file(tmp_path: Path) -> None:
    counts = {"/a": 300, "/b": 120}
    bag = tmp_path / "meta"
    sent = write_sample_bag(bag, counts)
    info = load_metadata(bag)
    times = [t for items in sent.values() for t, _ in items]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == ["meta_0.mcap"]
    assert info["message_count"] == 420 and yaml_counts(bag) == counts
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    assert info["files"] == [{"path": "meta_0.mcap",
                              "starting_time": info["starting_time"],
                              "duration": info["duration"], "message_count": 420}]
    assert info["custom_data"] is None
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert isinstance(meta["offered_qos_profiles"], list)
        assert meta["type_description_hash"] == type_hash_from_share(meta["type"])
    with AnyReader([bag]) as reader:
        assert reader.message_count == 420
        assert reader.duration == max(times) - min(times) + 1  # rosbags counts end inclusive


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_other_compressions(tmp_path: Path, compression: str) -> None:
    bag = tmp_path / compression
    sent = write_sample_bag(bag, {"/a": 200}, chunk_size=2048, compression=compression)
    assert read_rosbags(bag) == sent
    with (bag / f"{compression}_0.mcap").open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert {c.compression for c in chunks} == {"lz4" if compression == "lz4" else ""}


def test_rosbag2s_default_no_compression_no_chunk_crc(tmp_path: Path) -> None:
    """rosbag2 writes no compression and no chunk CRC by default; the writer offers that."""
    plain = tmp_path / "plain"
    sent = write_sample_bag(plain, {"/a": 200}, chunk_size=2048, compression="none",
                            chunk_crc=False)
    assert read_rosbags(plain) == sent and read_mcap(plain / "plain_0.mcap") == sent
    chunks = chunk_records(plain / "plain_0.mcap")
    assert len(chunks) > 2
    assert {c.compression for c in chunks} == {""} and {c.uncompressed_crc for c in chunks} == {0}
    default = tmp_path / "default"
    write_sample_bag(default, {"/a": 200}, chunk_size=2048)
    chunks = chunk_records(default / "default_0.mcap")
    assert {c.compression for c in chunks} == {"zstd"} and 0 not in {c.uncompressed_crc
                                                                      for c in chunks}


def chunk_records(mcap_path: Path) -> list[Any]:
    """Every Chunk record of a file, read linearly."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with mcap_path.open("rb") as stream:
        return [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]


def idl_only_prefix(tmp: Path) -> Path:
    """An install prefix holding std_msgs/Header and builtin_interfaces/Time as .idl only."""
    for type_name in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time"):
        source = find_interface_file(type_name, ".idl")
        target = tmp / "share" / Path(*type_name.split("/")).with_suffix(".idl")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(source.read_text())
    return tmp


def test_a_type_without_msg_file_gets_rosbag2s_idl_definition(tmp_path: Path) -> None:
    """As rosbag2's LocalMessageDefinitionSource: no .msg -> ros2idl, each file after IDL:."""
    from mcap_recorder.writer import full_definition

    prefix = idl_only_prefix(tmp_path / "prefix")
    with pytest.raises(MessageDefinitionNotFoundError):
        message_definition("std_msgs/msg/Header", [prefix])
    definition = full_definition("std_msgs/msg/Header", [prefix])
    header_idl = find_interface_file("std_msgs/msg/Header", ".idl").read_text()
    time_idl = find_interface_file("builtin_interfaces/msg/Time", ".idl").read_text()
    assert '#include "builtin_interfaces/msg/Time.idl"' in header_idl
    assert definition.encoding == "ros2idl"
    assert definition.text == (f"{SEP}\nIDL: std_msgs/msg/Header\n{header_idl}"
                               f"\n{SEP}\nIDL: builtin_interfaces/msg/Time\n{time_idl}")
    assert full_definition("std_msgs/msg/Header").encoding == "ros2msg"  # .msg first
    with pytest.raises(MessageDefinitionNotFoundError):
        full_definition("std_msgs/msg/Float64", [prefix])

    bag = tmp_path / "idl"
    with Rosbag2McapWriter(bag, definition_prefixes=[prefix]) as writer:
        writer.add_topic(topic("/h", "std_msgs/msg/Header"))
        for i in range(3):
            stamp = make_msg(TYPESTORE, "builtin_interfaces/msg/Time", sec=i, nanosec=7)
            data = cdr(TYPESTORE, "std_msgs/msg/Header", stamp=stamp, frame_id=f"f{i}")
            writer.write("/h", data, 1_000 + i)
    with (bag / "idl_0.mcap").open("rb") as stream:
        (schema,) = make_reader(stream).get_summary().schemas.values()
    assert schema.encoding == "ros2idl" and schema.data.decode() == definition.text
    # rosbags 0.11.9 cannot parse the #include lines rosbag2 keeps in ros2idl schemas (so
    # AnyReader refuses rosbag2's own IDL bags too); its IDL parser reads each part without them.
    from rosbags.typesys import get_types_from_idl

    store = get_typestore(Stores.EMPTY)
    for part in schema.data.decode().split(f"{SEP}\n")[1:]:
        header, idl = part.split("\n", 1)
        assert header.startswith("IDL: ")
        store.register(get_types_from_idl(re.sub(r"(?m)^#include.*$", "", idl)))
    with (bag / "idl_0.mcap").open("rb") as stream:
        raws = [m.data for _, _, m in make_reader(stream).iter_messages()]
    frames = [store.deserialize_cdr(raw, "std_msgs/msg/Header").frame_id for raw in raws]
    assert frames == ["f0", "f1", "f2"]
    recover_bag(bag, force=True)  # a rewrite keeps the schema's encoding
    with (bag / "idl_0.mcap").open("rb") as stream:
        (schema,) = make_reader(stream).get_summary().schemas.values()
    assert schema.encoding == "ros2idl"


def test_empty_bag_is_valid(tmp_path: Path) -> None:
    bag = tmp_path / "empty"
    with Rosbag2McapWriter(bag) as writer:
        writer.add_topic(topic("/a", "std_msgs/msg/Float64"))
    info = load_metadata(bag)
    assert info["message_count"] == 0 and yaml_counts(bag) == {"/a": 0}
    assert info["starting_time"]["nanoseconds_since_epoch"] == TIME_MAX_NS  # as rosbag2
    assert info["duration"]["nanoseconds"] == 0
    assert read_rosbags(bag) == {"/a": []}


def test_refuses_a_non_empty_directory_and_unknown_topics(tmp_path: Path) -> None:
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "x").write_text("x")
    with pytest.raises(BagError, match="already exists"):
        Rosbag2McapWriter(tmp_path / "taken")
    with Rosbag2McapWriter(tmp_path / "ok") as writer, pytest.raises(BagError, match="/nope"):
        writer.write("/nope", b"", 1)
    with pytest.raises(BagError, match="compression"):
        Rosbag2McapWriter(tmp_path / "c", compression="gzip")


def test_default_chunk_size_is_rosbag2s() -> None:
    assert ROSBAG2_CHUNK_SIZE == 786432


# --------------------------------------------------------------------------- crashes


def test_unfinalised_bag_reads_up_to_its_last_chunk(tmp_path: Path) -> None:
    bag = tmp_path / "crash"
    writer = Rosbag2McapWriter(bag, chunk_size=4096)
    writer.add_topic(topic("/a", "std_msgs/msg/Float64"))
    for i in range(1000):
        writer.write("/a", _sample("/a", i), 1_000 + i)
    committed = writer.committed_stats.counts["/a"]
    assert 0 < committed < 1000
    writer.abort()  # what a kill leaves: no summary, the tail of the last commit
    prefix = [(1_000 + i, i) for i in range(committed)]
    assert read_rosbags(bag) == {"/a": prefix}
    assert read_mcap(bag / "crash_0.mcap") == {"/a": prefix}
    assert yaml_counts(bag) == {"/a": committed}
    result = recover_bag(bag)
    assert result.message_count == committed and not result.was_finalised
    assert result.backup_path == bag / "crash_0.mcap.bak"
    with (bag / "crash_0.mcap").open("rb") as stream:
        assert make_reader(stream).get_summary() is not None
    assert read_rosbags(bag) == {"/a": prefix} and yaml_counts(bag) == {"/a": committed}


_KILL_WRITER = """
import struct, sys
from mcap_recorder.writer import Rosbag2McapWriter, TopicInfo, qos_profile
bag = Rosbag2McapWriter(sys.argv[1], chunk_size=2048)
bag.add_topic(TopicInfo("/a", "std_msgs/msg/Float64", (qos_profile(),)))
i = 0
while True:
    bag.write("/a", b"\\x00\\x01\\x00\\x00" + struct.pack("<d", i), 1000 + i)
    if i % 50 == 0:
        print(bag.committed_stats.message_count, flush=True)
    i += 1
"""


def test_sigkill_mid_write_leaves_a_readable_file(tmp_path: Path) -> None:
    """A real SIGKILL of a writing process: both readers get a prefix, recover finalises it.

    The one window the writer leaves (module docstring, README "Bags") is the kill tearing
    the single pwrite of a chunk and its tail: seen once in a fresh run under load, with the
    2 KiB chunks here committed every ~60 messages. Then the file has no valid end, and
    ``recover_bag`` must still salvage every committed message; otherwise both readers
    read the prefix as it is."""
    bag = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    proc = subprocess.Popen([sys.executable, "-c", _KILL_WRITER, str(bag)], env=env,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    committed = 0
    try:
        assert wait_for(lambda: int(proc.stdout.readline() or 0) > 2000, 60)
        for _ in range(3):
            committed = int(proc.stdout.readline())
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    assert committed > 2000
    try:
        times = rosbags_times(bag)
    except AnyReaderError as exc:  # the torn chunk write: no valid end until recovered
        assert "end magic" in str(exc), exc
        recovered = recover_bag(bag).message_count
        assert recovered >= committed
        assert rosbags_times(bag) == [1000 + i for i in range(recovered)]
        assert yaml_counts(bag) == {"/a": recovered}
        return
    assert len(times) >= committed
    assert times == [1000 + i for i in range(len(times))]  # an unbroken prefix
    with (bag / "killed_0.mcap").open("rb") as stream:
        assert sum(1 for _ in make_reader(stream).iter_messages()) == len(times)
    assert recover_bag(bag).message_count == len(times)
    assert yaml_counts(bag) == {"/a": len(times)}


def rosbags_times(bag: Path) -> list[int]:
    """The log times of every message of ``bag``, as rosbags reads them."""
    with AnyReader([bag]) as reader:
        return [t for _, t, _ in reader.messages()]


@pytest.fixture(scope="module")
def chunked_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, list[tuple[int, int]]]:
    """An intact file and, per chunk, (end offset, messages up to and including that chunk)."""
    bag = tmp_path_factory.mktemp("cut") / "src"
    write_sample_bag(bag, {"/a": 600, "/b": 200}, chunk_size=3000)
    data = (bag / "src_0.mcap").read_bytes()
    with (bag / "src_0.mcap").open("rb") as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    ends, total = [], 0
    for chunk in chunks:
        total += sum(chunk_counts(data, chunk))
        ends.append((chunk.chunk_start_offset + chunk.chunk_length, total))
    return data, ends


def chunk_counts(data: bytes, chunk: Any) -> list[int]:
    """Messages per channel in one chunk, from its message index record lengths."""
    offsets = sorted(chunk.message_index_offsets.values())
    bounds = [*offsets, chunk.chunk_start_offset + chunk.chunk_length + chunk.message_index_length]
    return [(b - a - 15) // 16 for a, b in zip(offsets, bounds[1:], strict=False)]


@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fraction=st.floats(min_value=0.0, max_value=1.0))
def test_truncated_file_keeps_every_complete_chunk(
    tmp_path_factory: pytest.TempPathFactory, chunked_bag: tuple[bytes, list], fraction: float
) -> None:
    data, ends = chunked_bag
    cut = int(fraction * len(data))
    bag = tmp_path_factory.mktemp("t") / "cut"
    bag.mkdir()
    (bag / "cut_0.mcap").write_bytes(data[:cut])
    expected = max([n for end, n in ends if end <= cut], default=0)
    scan = scan_mcap(bag / "cut_0.mcap")
    assert scan.message_count == expected
    if not scan.channels:
        with pytest.raises(BagError):
            recover_bag(bag)
        return
    assert recover_bag(bag, backup=False).message_count == expected
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == expected
    assert sum(yaml_counts(bag).values()) == expected
