"""Write rosbag2-compatible (ROS 2 Jazzy, metadata version 9) MCAP bags without rosbag2.

Pure library: no rclpy import, so the CLI, the tests and the recorder all share it.

What a bag written here contains (the layout rosbag2 Jazzy's ``mcap`` storage plugin writes;
see ``rosbag2_storage_mcap/src/mcap_storage.cpp``, ``rosbag2_storage/yaml.hpp`` and
``rosbag2_storage/qos.cpp``):

- ``<dir>/<dir-name>_0.mcap``: header profile ``ros2``; one schema per message type whose
  data is the full definition text built like rosbag2's ``LocalMessageDefinitionSource``
  (see :func:`full_definition`: ``ros2msg`` from the ``.msg`` files, ``ros2idl`` from the
  ``.idl`` files for a type without ``.msg``); ``cdr`` channels with metadata
  ``offered_qos_profiles`` (YAML list, v9 enum strings) and ``topic_type_hash``; chunks of at
  most :data:`ROSBAG2_CHUNK_SIZE` bytes with message indexes; at close a metadata record
  ``rosbag2`` / ``serialized_metadata``, chunk indexes, statistics and the summary section.
- Chunks are zstd-compressed with a CRC by default: a choice of this package (smaller
  bags, and a damaged chunk is detected). ``compression="none", chunk_crc=False`` writes
  rosbag2's own default (no compression, no chunk CRC); ``lz4`` is offered too.
- ``<dir>/metadata.yaml`` in the layout rosbag2 Jazzy writes (version 9).

Crash safety (what is left after SIGKILL, OOM kill or a crash):

The file is kept a *valid MCAP file at every chunk boundary*. Data only reaches the file one
whole chunk at a time (plus its message indexes), and each such write is followed by a
provisional tail: a ``DataEnd`` record, a ``Footer`` with ``summary_start = 0`` ("no summary")
and the closing magic. The next chunk overwrites that tail. ``metadata.yaml`` is rewritten
(atomically, by rename) after every chunk so that it always describes what the file holds.
After a hard kill the bag therefore reads, up to its last complete chunk, with

- ``rosbags``: ``AnyReader([Path(bag_dir)])`` (linear scan, as the file has no summary),
- ``mcap``: ``make_reader(f).iter_messages()`` (falls back to a linear read), and
- ``ros2 bag info/play`` on a full ROS install.

Chunks are closed at :data:`ROSBAG2_CHUNK_SIZE` and, when ``max_chunk_interval`` is set, at
least that often (wall clock), which bounds what a kill can lose. The one window in which a kill
leaves a file without a valid end is the single ``pwrite`` of a chunk itself; such a file (or any
truncated MCAP, e.g. from rosbag2 itself) is repaired by :func:`recover_bag`, which is what
``scripts/bag recover BAG`` runs: it salvages every complete chunk into a finalised bag (summary,
indexes, ``rosbag2`` metadata record, fresh ``metadata.yaml``) and keeps the original file as
``<file>.bak``. A power loss is not covered (no fsync per chunk; the file is fsynced at close).
"""

from __future__ import annotations

import os
import re
import struct
import sys
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer

#: rosbag2's default MCAP chunk size (``mcap::McapWriterOptions::chunkSize``, 768 KiB).
ROSBAG2_CHUNK_SIZE = 768 * 1024
#: rosbag2 metadata version of ROS 2 Jazzy.
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
IDL_SCHEMA_ENCODING = "ros2idl"
MESSAGE_ENCODING = "cdr"
LIBRARY = "mcap_recorder (mcap-python)"
#: ``RMW_DURATION_INFINITE`` in nanoseconds; written as ``sec: 9223372036, nsec: 854775807``.
DURATION_INFINITE_NS = 2**63 - 1
#: Largest int64: rosbag2's ``starting_time`` of a bag without messages.
TIME_MAX_NS = 2**63 - 1
MCAP_MAGIC = b"\x89MCAP0\r\n"
_SEPARATOR = "=" * 80 + "\n"
_PRIMITIVES = frozenset(
    ("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
     "uint32", "int64", "uint64", "string")
)
# Same expression as rosbag2's MSG_FIELD_TYPE_REGEX: the first word of a field line.
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
# rosbag2's IDL_FIELD_TYPE_REGEX: the types an .idl file includes.
_IDL_INCLUDE_RE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_RE = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")


class BagError(Exception):
    """A bag could not be written, read or recovered; the message is one readable line."""


class MessageDefinitionNotFoundError(BagError, LookupError):
    """No ``share/<pkg>/msg/<Type>.msg`` was found on the search prefixes."""


# --------------------------------------------------------------------------- definitions


def search_prefixes(extra: Iterable[str | os.PathLike[str]] = ()) -> list[Path]:
    """Install prefixes holding ``share/<pkg>/msg``: ``extra``, AMENT_PREFIX_PATH, the venv.

    This is the ament index's package lookup reduced to what a definition needs: the pip
    wheels ship their ``.msg`` files under ``<venv>/share`` without setting AMENT_PREFIX_PATH,
    so ``sys.prefix`` is searched last.
    """
    prefixes = [Path(p) for p in extra]
    prefixes += [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    unique: list[Path] = []
    for prefix in prefixes:
        if prefix not in unique:
            unique.append(prefix)
    return unique


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'msg', 'Type')``."""
    match = _TYPE_RE.match(type_name)
    if match is None:
        raise BagError(f"not a ROS interface type name: {type_name!r}")
    package, namespace, name = match.groups()
    return package, namespace or "msg", name


def find_interface_file(
    type_name: str, suffix: str = ".msg", prefixes: Sequence[Path] | None = None
) -> Path:
    """Path of ``<prefix>/share/<pkg>/<ns>/<Type><suffix>`` on the first prefix that has it."""
    package, namespace, name = split_type_name(type_name)
    for prefix in prefixes if prefixes is not None else search_prefixes():
        candidate = prefix / "share" / package / namespace / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    raise MessageDefinitionNotFoundError(
        f"no {package}/{namespace}/{name}{suffix} under share/ of AMENT_PREFIX_PATH or "
        f"{sys.prefix} (is the package built and install/setup.bash sourced?)"
    )


def msg_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, sorted, as rosbag2 lists them.

    A type written without a package (``Foo``) belongs to the referencing package.
    """
    found: set[str] = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        word = match.group(1)
        if word in _PRIMITIVES:
            continue
        found.add(word if "/" in word else f"{package}/{word}")
    return sorted(found)


@dataclass(frozen=True)
class MessageDefinition:
    """A schema's data as rosbag2 stores it: ``encoding`` ``ros2msg`` or ``ros2idl``."""

    encoding: str
    text: str


def message_definition(type_name: str, prefixes: Sequence[Path] | None = None) -> str:
    """Full ``ros2msg`` definition text of ``type_name`` as rosbag2 stores it in a schema.

    The type's ``.msg`` text verbatim, then for each dependency, depth first and each only
    once, a newline, a line of 80 ``=``, ``MSG: pkg/Type`` and that type's ``.msg`` text.
    """
    prefixes = list(prefixes) if prefixes is not None else search_prefixes()
    return _full_text(type_name, ".msg", prefixes)


def full_definition(type_name: str, prefixes: Sequence[Path] | None = None) -> MessageDefinition:
    """The schema of ``type_name``: ``ros2msg`` from ``.msg`` files, else ``ros2idl``.

    As rosbag2's ``LocalMessageDefinitionSource::get_full_text``: when the type or one of its
    dependencies has no ``.msg`` file, the whole definition is built from ``.idl`` files
    instead, each one (the type's own too) preceded by a line of 80 ``=`` and
    ``IDL: pkg/ns/Type``, the dependencies taken from the ``#include "pkg/ns/Type.idl"``
    lines. :class:`MessageDefinitionNotFoundError` if neither exists.
    """
    prefixes = list(prefixes) if prefixes is not None else search_prefixes()
    try:
        return MessageDefinition(SCHEMA_ENCODING, _full_text(type_name, ".msg", prefixes))
    except MessageDefinitionNotFoundError as no_msg:
        try:
            text = _full_text(type_name, ".idl", prefixes)
        except MessageDefinitionNotFoundError:
            raise no_msg from None
        return MessageDefinition(IDL_SCHEMA_ENCODING, f"{_SEPARATOR}IDL: {type_name}\n{text}")


def idl_dependencies(text: str) -> list[str]:
    """Types an ``.idl`` text includes (``#include "pkg/msg/Type.idl"``), sorted, as rosbag2."""
    return sorted(set(_IDL_INCLUDE_RE.findall(text)))


def _full_text(type_name: str, suffix: str, prefixes: Sequence[Path]) -> str:
    """The type's ``suffix`` file, then each dependency once (depth first) after a separator."""
    label = "MSG" if suffix == ".msg" else "IDL"
    seen: set[str] = set()
    cache: dict[str, str] = {}

    def text_of(name: str) -> str:
        if name not in cache:
            cache[name] = find_interface_file(name, suffix, prefixes).read_text("utf-8")
        return cache[name]

    def dependencies(name: str, text: str) -> list[str]:
        if suffix == ".msg":
            return msg_dependencies(text, split_type_name(name)[0])
        return idl_dependencies(text)

    def expand(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"message definition of {type_name} nests too deeply")
        text = text_of(name)
        parts = [text]
        for dep in dependencies(name, text):
            if dep not in seen:
                seen.add(dep)
                parts.append(f"\n{_SEPARATOR}{label}: {dep}\n")
                parts.append(expand(dep, depth - 1))
        return "".join(parts)

    return expand(type_name, 50)


def type_hash_from_share(type_name: str, prefixes: Sequence[Path] | None = None) -> str:
    """``RIHS01_...`` hash of a type from the ``<Type>.json`` rosidl installs, or ``''``."""
    import json

    try:
        path = find_interface_file(type_name, ".json", prefixes)
        hashes = json.loads(path.read_text("utf-8")).get("type_hashes", [])
    except (BagError, OSError, ValueError):
        return ""
    package, namespace, name = split_type_name(type_name)
    wanted = f"{package}/{namespace}/{name}"
    for entry in hashes:
        if entry.get("type_name") == wanted:
            return str(entry.get("hash_string", ""))
    return ""


# --------------------------------------------------------------------------- QoS and YAML


def duration_dict(nanoseconds: int) -> dict[str, int]:
    """An ``rmw_time_t`` as rosbag2 writes it (``{sec, nsec}``)."""
    nanoseconds = min(max(int(nanoseconds), 0), DURATION_INFINITE_NS)
    return {"sec": nanoseconds // 1_000_000_000, "nsec": nanoseconds % 1_000_000_000}


def qos_profile(
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int = DURATION_INFINITE_NS,
    lifespan_ns: int = DURATION_INFINITE_NS,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's v9 form (policies as rmw strings)."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": duration_dict(deadline_ns),
        "lifespan": duration_dict(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": duration_dict(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


_PLAIN_RE = re.compile(r"^[A-Za-z0-9_/][A-Za-z0-9_./+-]*$")
_YAML_WORDS = frozenset(("true", "false", "yes", "no", "on", "off", "null", "~", "y", "n"))


class _MetadataDumper(yaml.SafeDumper):
    """PyYAML in the layout rosbag2's yaml-cpp writes metadata.yaml in.

    Block style, two spaces per level with sequences indented under their key, ``~`` for
    null, and strings plain only when they are simple words (names, types, hashes),
    otherwise double-quoted (``""`` for empty), as yaml-cpp does for these values.
    """

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)  # "key:\n  - item", never "key:\n- item"


def _represent_str(dumper: yaml.SafeDumper, text: str) -> yaml.ScalarNode:
    plain = (_PLAIN_RE.match(text) is not None and text.lower() not in _YAML_WORDS
             and not _is_number(text)
             and dumper.resolve(yaml.ScalarNode, text, (True, False)) == _STR_TAG)
    return dumper.represent_scalar(_STR_TAG, text, style=None if plain else '"')


def _represent_none(dumper: yaml.SafeDumper, _value: None) -> yaml.ScalarNode:
    return dumper.represent_scalar("tag:yaml.org,2002:null", "~")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


_STR_TAG = "tag:yaml.org,2002:str"
_MetadataDumper.add_representer(str, _represent_str)
_MetadataDumper.add_representer(type(None), _represent_none)


def dump_yaml(value: Mapping[str, Any] | Sequence[Any]) -> str:
    """Serialise a metadata tree (dicts, lists, str, int, bool, None) as block YAML.

    PyYAML's pure-Python emitter takes ~50-100 ms for a ten-topic metadata.yaml, and the
    crash-safe writer rewrites that file after every chunk. Between two chunks only numbers
    change (counts, times), and PyYAML writes an int as its plain digits whatever its value,
    so the tree is emitted once per shape with each int as a numbered placeholder and the
    numbers are put in afterwards: the same bytes as dumping the tree, at string-join cost.
    """
    numbers: list[int] = []
    shape = _number_slots(value, numbers)
    key = repr(shape)
    parts = _TEMPLATES.get(key)
    if parts is None:
        text = yaml.dump(shape, Dumper=_MetadataDumper, default_flow_style=False,
                         sort_keys=False, allow_unicode=True, width=2**31 - 1)
        parts = _SLOT_RE.split(text)
        if len(_TEMPLATES) >= 256:
            _TEMPLATES.clear()
        _TEMPLATES[key] = parts
    out = list(parts)
    for i in range(1, len(out), 2):  # odd parts are slot numbers
        out[i] = str(numbers[int(out[i])])
    return "".join(out)


#: Placeholder for the n-th int of a tree: _SLOT_BASE + n, written as its digits.
_SLOT_BASE = 10**40
_SLOT_RE = re.compile(r"(?<![0-9])1(\d{40})(?![0-9])")
_TEMPLATES: dict[str, list[str]] = {}


def _number_slots(value: Any, numbers: list[int]) -> Any:
    """The tree as plain dicts and lists, each int (not bool) replaced by a placeholder."""
    if isinstance(value, Mapping):
        return {key: _number_slots(item, numbers) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_number_slots(item, numbers) for item in value]
    if type(value) is int:
        numbers.append(value)
        return _SLOT_BASE + len(numbers) - 1
    return value


def serialize_qos_profiles(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Channel metadata ``offered_qos_profiles``: the profiles as a YAML list (rosbag2 v9)."""
    return dump_yaml(list(profiles)).rstrip("\n")


# --------------------------------------------------------------------------- metadata


@dataclass(frozen=True)
class TopicInfo:
    """A topic as the bag records it (rosbag2's ``TopicMetadata``)."""

    name: str
    type: str  #: ``pkg/msg/Type``
    offered_qos_profiles: tuple[Mapping[str, Any], ...] = ()
    type_description_hash: str = ""  #: ``RIHS01_<hex>`` or ``''``
    serialization_format: str = MESSAGE_ENCODING

    def metadata_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "type": self.type,
            "serialization_format": self.serialization_format,
            "offered_qos_profiles": [dict(p) for p in self.offered_qos_profiles],
            "type_description_hash": self.type_description_hash,
        }


@dataclass
class BagStats:
    """Message counts and receive-time range of what a bag holds."""

    counts: dict[str, int] = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int | None = None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    @property
    def starting_time_ns(self) -> int:
        return TIME_MAX_NS if self.first_ns is None else self.first_ns

    @property
    def duration_ns(self) -> int:
        if self.first_ns is None or self.last_ns is None:
            return 0
        return self.last_ns - self.first_ns

    def add(self, topic: str, log_time: int) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.first_ns = log_time if self.first_ns is None else min(self.first_ns, log_time)
        self.last_ns = log_time if self.last_ns is None else max(self.last_ns, log_time)

    def copy(self) -> BagStats:
        return BagStats(dict(self.counts), self.first_ns, self.last_ns)


def bag_metadata(
    file_name: str,
    topics: Sequence[TopicInfo],
    stats: BagStats,
    ros_distro: str = ROS_DISTRO,
) -> dict[str, Any]:
    """rosbag2's ``BagMetadata`` (version 9, one ``mcap`` file) as a dict in its key order."""
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": stats.duration_ns},
        "starting_time": {"nanoseconds_since_epoch": stats.starting_time_ns},
        "message_count": stats.message_count,
        "topics_with_message_count": [
            {"topic_metadata": t.metadata_dict(), "message_count": stats.counts.get(t.name, 0)}
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [
            {
                "path": file_name,
                "starting_time": {"nanoseconds_since_epoch": stats.starting_time_ns},
                "duration": {"nanoseconds": stats.duration_ns},
                "message_count": stats.message_count,
            }
        ],
        "custom_data": None,
        "ros_distro": ros_distro,
    }


def metadata_yaml(metadata: Mapping[str, Any]) -> str:
    """The text of ``metadata.yaml``: the metadata under ``rosbag2_bagfile_information``."""
    return dump_yaml({"rosbag2_bagfile_information": metadata})


def write_text_atomic(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` so that a reader sees the old or the new file, never half."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, "utf-8")
    os.replace(tmp, path)


# --------------------------------------------------------------------------- writing


def _provisional_tail() -> bytes:
    """``DataEnd``, a ``Footer`` saying "no summary", and the magic: a valid end of file."""
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return builder.end() + MCAP_MAGIC


class _CommitSink:
    """Output stream for :class:`mcap.writer.Writer` that reaches the file only on ``commit``.

    The writer sees an ordinary stream (``write``/``tell``/``flush``); bytes are kept until
    :meth:`commit` writes them, followed by a provisional tail, at the logical end of file. The
    tail is overwritten by the next commit, so the file is a complete MCAP after every commit.
    """

    def __init__(self, path: Path, crash_safe: bool) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._end = 0
        self._pending = bytearray()
        self._tail = _provisional_tail() if crash_safe else b""

    @property
    def pending(self) -> int:
        return len(self._pending)

    def write(self, data: bytes) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._end + len(self._pending)

    def flush(self) -> None:
        """Nothing: data is written by :meth:`commit` only."""

    def commit(self, final: bool = False) -> None:
        data = bytes(self._pending) + (b"" if final else self._tail)
        view = memoryview(data)
        offset = self._end
        while view:
            written = os.pwrite(self._fd, view, offset)
            view = view[written:]
            offset += written
        self._end += len(self._pending)
        self._pending.clear()
        if final:
            os.ftruncate(self._fd, self._end)

    def close(self, sync: bool) -> None:
        if sync:
            os.fsync(self._fd)
        os.close(self._fd)


_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class Rosbag2McapWriter:
    """Write one rosbag2 (Jazzy) bag directory holding one MCAP file.

    Usage::

        with Rosbag2McapWriter("bags/run1") as bag:
            bag.add_topic(TopicInfo("/chatter", "std_msgs/msg/String", (qos_profile(),)))
            bag.write("/chatter", cdr_bytes, log_time=t_ns, publish_time=t_ns)

    Not thread-safe: use it from one thread (the recorder gives it a thread of its own).
    See the module docstring for what is on disk after a crash and how to recover it.
    """

    def __init__(
        self,
        bag_dir: str | os.PathLike[str],
        *,
        chunk_size: int = ROSBAG2_CHUNK_SIZE,
        compression: str = "zstd",
        chunk_crc: bool = True,
        max_chunk_interval: float | None = None,
        crash_safe: bool = True,
        ros_distro: str = ROS_DISTRO,
        file_stem: str | None = None,
        definition_prefixes: Sequence[Path] | None = None,
    ) -> None:
        """Create ``bag_dir`` (absent or empty) and start ``<name>_0.mcap`` in it.

        ``compression`` is ``zstd``, ``lz4`` or ``none`` and ``chunk_crc`` puts a CRC of each
        chunk's data in it (``none`` and False are rosbag2's defaults; see the module doc).
        ``max_chunk_interval`` (seconds, wall clock) closes a chunk at least that often so that
        a crash loses little; ``crash_safe`` keeps the file valid at chunk boundaries and
        ``metadata.yaml`` current; ``file_stem`` overrides the file name's stem (default: the
        directory's name, as rosbag2 does).
        """
        if compression not in _COMPRESSION:
            raise BagError(f"unknown compression {compression!r} (zstd, lz4 or none)")
        self.path = Path(bag_dir)
        _prepare_bag_dir(self.path)
        self.file_name = f"{file_stem or self.path.name}_0.mcap"
        self.mcap_path = self.path / self.file_name
        self._crash_safe = crash_safe
        self._ros_distro = ros_distro
        self._prefixes = definition_prefixes
        self._max_chunk_interval = max_chunk_interval
        self._sink = _CommitSink(self.mcap_path, crash_safe)
        self._mcap = Writer(
            self._sink,  # type: ignore[arg-type]
            chunk_size=chunk_size,
            compression=_COMPRESSION[compression],
            index_types=IndexType.ALL,
            enable_crcs=chunk_crc,
        )
        self._topics: dict[str, TopicInfo] = {}
        self._channel_ids: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._stats = BagStats()
        self._committed = BagStats()
        self._committed_topics: list[TopicInfo] = []
        self._chunk_started: float | None = None
        self._closed = False
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._commit()

    # -- topics and messages

    @property
    def topics(self) -> list[TopicInfo]:
        return list(self._topics.values())

    @property
    def stats(self) -> BagStats:
        """Everything written so far (including the chunk still in memory)."""
        return self._stats.copy()

    @property
    def committed_stats(self) -> BagStats:
        """What is on disk in complete chunks, i.e. what survives a kill right now."""
        return self._committed.copy()

    @property
    def closed(self) -> bool:
        return self._closed

    def add_topic(
        self, topic: TopicInfo, definition: str | MessageDefinition | None = None
    ) -> None:
        """Register a topic (once); its schema is built from ``share/`` unless given.

        A ``str`` definition is ``ros2msg`` text; a :class:`MessageDefinition` says its own
        encoding (``ros2idl`` for a type that has only ``.idl`` files).
        """
        self._check_open()
        if topic.name in self._topics:
            return
        if topic.type not in self._schema_ids:
            if definition is None:
                definition = full_definition(topic.type, self._prefixes)
            elif isinstance(definition, str):
                definition = MessageDefinition(SCHEMA_ENCODING, definition)
            self._schema_ids[topic.type] = self._mcap.register_schema(
                name=topic.type, encoding=definition.encoding,
                data=definition.text.encode("utf-8"),
            )
        self._channel_ids[topic.name] = self._mcap.register_channel(
            topic=topic.name,
            message_encoding=topic.serialization_format,
            schema_id=self._schema_ids[topic.type],
            metadata={
                "offered_qos_profiles": serialize_qos_profiles(topic.offered_qos_profiles),
                "topic_type_hash": topic.type_description_hash,
            },
        )
        self._topics[topic.name] = topic
        self._stats.counts.setdefault(topic.name, 0)

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def write(
        self,
        topic: str,
        data: bytes,
        log_time: int,
        publish_time: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one CDR message; ``log_time`` is the receive time in ns (node clock)."""
        self._check_open()
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            raise BagError(f"topic {topic} was not added to the bag")
        if self._chunk_started is None:
            self._chunk_started = time.monotonic()
        self._mcap.add_message(
            channel_id=channel_id,
            log_time=int(log_time),
            data=bytes(data),
            publish_time=int(log_time if publish_time is None else publish_time),
            sequence=int(sequence) & 0xFFFFFFFF,
        )
        self._stats.add(topic, int(log_time))
        if self._sink.pending:
            self._commit()
        elif self._max_chunk_interval is not None:
            self.maybe_flush()

    def maybe_flush(self, now: float | None = None) -> bool:
        """Close the open chunk if it is older than ``max_chunk_interval``; True if it did."""
        if self._closed or self._chunk_started is None or self._max_chunk_interval is None:
            return False
        now = time.monotonic() if now is None else now
        if now - self._chunk_started < self._max_chunk_interval:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Close the open chunk and put it on disk (the file stays a valid MCAP)."""
        self._check_open()
        self._mcap.flush()
        self._commit()

    def _commit(self) -> None:
        """Write what the MCAP writer produced, then refresh metadata.yaml to match it."""
        self._chunk_started = None
        wrote = self._sink.pending > 0
        self._sink.commit()
        if not wrote:
            return
        self._committed = self._stats.copy()
        self._committed_topics = list(self._topics.values())
        if self._crash_safe:
            self._write_metadata_yaml(self._committed_topics, self._committed)

    # -- closing

    def close(self) -> dict[str, Any]:
        """Finalise: ``rosbag2`` metadata record, summary, footer, metadata.yaml. Idempotent."""
        if self._closed:
            return self.metadata()
        metadata = self.metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(metadata)})
        self._mcap.finish()
        self._sink.commit(final=True)
        self._sink.close(sync=True)
        self._closed = True
        self._committed = self._stats.copy()
        self._write_metadata_yaml(self.topics, self._stats)
        return metadata

    def abort(self) -> None:
        """Stop writing without finalising (leaves the file as a crash would)."""
        if not self._closed:
            self._closed = True
            self._sink.close(sync=False)

    def metadata(self) -> dict[str, Any]:
        """The bag's metadata (as in metadata.yaml) for everything written so far."""
        return bag_metadata(self.file_name, self.topics, self._stats, self._ros_distro)

    def _write_metadata_yaml(self, topics: Sequence[TopicInfo], stats: BagStats) -> None:
        metadata = bag_metadata(self.file_name, topics, stats, self._ros_distro)
        write_text_atomic(self.path / "metadata.yaml", metadata_yaml(metadata))

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.path} is already closed")

    def __enter__(self) -> Rosbag2McapWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _prepare_bag_dir(path: Path) -> None:
    """Create the bag directory; like rosbag2, refuse one that already has content."""
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise BagError(f"output {path} already exists and is not an empty directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BagError(f"cannot create bag directory {path}: {err.strerror}") from None


# --------------------------------------------------------------------------- salvage


@dataclass
class ScanResult:
    """What a linear read of an MCAP file found, up to its last intact record."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)  #: messages per channel id
    first_ns: int | None = None
    last_ns: int | None = None
    complete_chunks: int = 0
    finalised: bool = False  #: the file ends with a summary written by a clean close
    error: str | None = None  #: why reading stopped early (truncated/corrupt), else None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def note(self, message: Message) -> None:
        self.counts[message.channel_id] = self.counts.get(message.channel_id, 0) + 1
        t = message.log_time
        self.first_ns = t if self.first_ns is None else min(self.first_ns, t)
        self.last_ns = t if self.last_ns is None else max(self.last_ns, t)


def mcap_file_of(path: str | os.PathLike[str]) -> Path:
    """The ``.mcap`` file of a bag directory (from metadata.yaml, else the only one), or itself."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"no bag at {path}")
    if path.is_file():
        return path
    named = mcap_named_in_metadata(path)
    if named is not None:
        if named.is_file():
            return named
        others = sorted(p.name for p in path.glob("*.mcap"))
        holds = f" (the directory holds {', '.join(others)})" if others else ""
        raise BagError(f"{path / 'metadata.yaml'} names {named.name}, which is missing{holds}")
    files = sorted(path.glob("*.mcap"))
    if not files:
        what = "an unreadable metadata.yaml" if (path / "metadata.yaml").exists() else \
            "no metadata.yaml"
        raise BagError(f"{path} is empty: {what} and no .mcap file in it")
    if len(files) > 1:
        raise BagError(f"{path} holds several .mcap files and no metadata.yaml naming them")
    return files[0]


def read_metadata_yaml(bag_dir: Path) -> dict[str, Any] | None:
    """``rosbag2_bagfile_information`` of ``bag_dir/metadata.yaml``; None if absent or broken."""
    yaml_path = bag_dir / "metadata.yaml"
    if not yaml_path.is_file():
        return None
    try:
        info = yaml.safe_load(yaml_path.read_text("utf-8"))["rosbag2_bagfile_information"]
    except Exception:  # any broken file reads as none: callers look at the .mcap instead
        return None
    return info if isinstance(info, dict) else None


def mcap_named_in_metadata(bag_dir: Path) -> Path | None:
    """The .mcap path that ``bag_dir/metadata.yaml`` names (it may be missing), or None."""
    info = read_metadata_yaml(bag_dir)
    try:
        return bag_dir / Path(info["relative_file_paths"][0]).name  # type: ignore[index]
    except (TypeError, KeyError, IndexError):
        return None


def mcap_from_metadata(bag_dir: Path) -> Path | None:
    """The .mcap file that ``bag_dir/metadata.yaml`` names, if both exist."""
    candidate = mcap_named_in_metadata(bag_dir)
    return candidate if candidate is not None and candidate.is_file() else None


def iter_intact_messages(
    path: str | os.PathLike[str], result: ScanResult | None = None
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """``(schema, channel, message)`` in file order, up to the first damaged record.

    Reads finalised files, files left by a kill (see the module docstring) and truncated files
    from any writer alike: a chunk counts only if it decompresses and its CRC holds. Where and
    why reading stopped is put in ``result`` (``error``), along with schemas, channels, counts.
    """
    result = ScanResult() if result is None else result
    path = Path(path)
    with path.open("rb") as stream:
        try:
            for message in _intact_messages(stream, result):
                result.note(message)
                channel = result.channels.get(message.channel_id)
                if channel is not None:
                    yield result.schemas.get(channel.schema_id), channel, message
        except Exception as err:  # any decode failure marks the end of the good data
            result.error = _describe_damage(err, stream.tell(), path.stat().st_size)


def _describe_damage(err: Exception, position: int, size: int) -> str:
    """One line saying where and why a linear read stopped."""
    if size == 0:
        return "the file is empty"
    if isinstance(err, (EndOfFile, struct.error)) or position >= size:
        return f"the file ends inside a record at byte {position} of {size} (truncated)"
    detail = str(err) or type(err).__name__
    return f"damaged record before byte {position} of {size}: {detail}"


def scan_mcap(path: str | os.PathLike[str]) -> ScanResult:
    """Schemas, channels and message counts of the intact part of an MCAP file."""
    result = ScanResult()
    for _ in iter_intact_messages(path, result):
        pass
    return result


def _intact_messages(stream: BinaryIO, result: ScanResult) -> Iterator[Message]:
    reader = StreamReader(stream, emit_chunks=True, validate_crcs=False)
    in_data = True
    for record in reader.records:
        if isinstance(record, DataEnd):
            in_data = False
        elif isinstance(record, Footer):
            result.finalised = record.summary_start != 0
        elif not in_data:
            continue
        elif isinstance(record, Chunk):
            # Decode the whole chunk before yielding any of it: a chunk is kept or lost whole.
            inner = breakup_chunk(record, validate_crc=True)
            result.complete_chunks += 1
            for item in inner:
                if _keep(item, result):
                    yield item  # type: ignore[misc]
        elif _keep(record, result):
            yield record  # type: ignore[misc]


def _keep(record: object, result: ScanResult) -> bool:
    """File schemas and channels into ``result``; True for a message record."""
    if isinstance(record, Schema):
        result.schemas[record.id] = record
    elif isinstance(record, Channel):
        result.channels[record.id] = record
    return isinstance(record, Message)


def _topic_from_channel(channel: Channel, schema: Schema) -> TopicInfo:
    qos_text = channel.metadata.get("offered_qos_profiles", "")
    try:
        profiles = yaml.safe_load(qos_text) if qos_text else []
    except yaml.YAMLError:
        profiles = []
    return TopicInfo(
        name=channel.topic,
        type=schema.name,
        offered_qos_profiles=tuple(profiles if isinstance(profiles, list) else []),
        type_description_hash=channel.metadata.get("topic_type_hash", ""),
        serialization_format=channel.message_encoding,
    )


@dataclass
class RecoverResult:
    """Outcome of :func:`recover_bag`."""

    bag_dir: Path
    mcap_path: Path
    backup_path: Path | None
    message_count: int
    complete_chunks: int
    was_finalised: bool
    reason: str | None  #: why the original stopped being readable, if it did
    rewritten: bool = True  #: False if the bag was already finalised and consistent


def recover_bag(
    path: str | os.PathLike[str], *, backup: bool = True, force: bool = False
) -> RecoverResult:
    """Rewrite a bag left by a crash (or any truncated MCAP) into a finalised rosbag2 bag.

    ``path`` is a bag directory or its ``.mcap`` file. Every message of every complete chunk is
    kept; the result replaces the original file (kept as ``<file>.bak`` when ``backup``) and
    ``metadata.yaml`` is written anew. A lone ``.mcap`` file outside a bag directory is left as
    it is and the bag is made beside it, in a directory named after the file's stem. A bag
    that is finalised and whose metadata.yaml matches it is left alone unless ``force``.
    """
    source = mcap_file_of(path)
    scan = scan_mcap(source)
    if scan.finalised and not force and _yaml_matches(source, scan):
        return RecoverResult(source.parent, source, None, scan.message_count,
                             scan.complete_chunks, True, None, rewritten=False)
    if not scan.channels:
        reason = scan.error or "no channels"
        raise BagError(f"{source} holds no readable channel, nothing to recover ({reason})")
    missing = {c.schema_id for c in scan.channels.values()} - set(scan.schemas)
    if missing:
        raise BagError(f"{source} lacks schemas {sorted(missing)}; cannot rebuild it")
    bag_dir, stem = _recover_target(Path(path), source)
    tmp_dir = bag_dir.parent / f".{bag_dir.name}.recovering"
    _remove_tree(tmp_dir)
    with Rosbag2McapWriter(tmp_dir, file_stem=stem, crash_safe=False) as out:
        _copy_intact(source, scan, out)
        count = out.stats.message_count
    final = bag_dir / out.file_name
    backup_path = _move_into_place(tmp_dir, bag_dir, out.file_name, source, backup)
    return RecoverResult(
        bag_dir, final, backup_path, count, scan.complete_chunks, scan.finalised, scan.error
    )


def _yaml_matches(source: Path, scan: ScanResult) -> bool:
    """metadata.yaml beside ``source`` names it and has the scan's per-topic counts."""
    if mcap_from_metadata(source.parent) != source:
        return False
    try:
        info = read_metadata_yaml(source.parent)
        listed = {t["topic_metadata"]["name"]: t["message_count"]
                  for t in info["topics_with_message_count"]}  # type: ignore[index]
    except Exception:  # unreadable metadata.yaml: rewrite the bag
        return False
    counts = {c.topic: scan.counts.get(cid, 0) for cid, c in scan.channels.items()}
    return listed == counts


def _recover_target(path: Path, source: Path) -> tuple[Path, str]:
    """Where the recovered bag goes: its own directory, else a new one beside a lone file."""
    if path.is_dir():
        return path, path.name
    if (source.parent / "metadata.yaml").exists() or source.stem == f"{source.parent.name}_0":
        return source.parent, source.parent.name
    return source.parent / source.stem, source.stem


def _copy_intact(source: Path, scan: ScanResult, out: Rosbag2McapWriter) -> None:
    """Channels first (all of them, even those whose messages were lost), then the messages."""
    for channel in scan.channels.values():
        schema = scan.schemas[channel.schema_id]
        definition = MessageDefinition(schema.encoding, schema.data.decode("utf-8"))
        out.add_topic(_topic_from_channel(channel, schema), definition)
    second = ScanResult()
    for _, channel, message in iter_intact_messages(source, second):
        if out.has_topic(channel.topic):
            out.write(
                channel.topic, message.data, message.log_time, message.publish_time,
                message.sequence,
            )


def _move_into_place(
    tmp_dir: Path, bag_dir: Path, file_name: str, source: Path, backup: bool
) -> Path | None:
    """Swap the rebuilt file and metadata.yaml in; keep or drop the original inside bag_dir."""
    bag_dir.mkdir(parents=True, exist_ok=True)
    backup_path: Path | None = None
    if source.parent.resolve() == bag_dir.resolve() and source.exists():
        if backup:
            backup_path = source.with_name(source.name + ".bak")
            os.replace(source, backup_path)
        elif source.name != file_name:
            source.unlink()
    os.replace(tmp_dir / file_name, bag_dir / file_name)
    os.replace(tmp_dir / "metadata.yaml", bag_dir / "metadata.yaml")
    _remove_tree(tmp_dir)
    return backup_path


def _remove_tree(path: Path) -> None:
    if not path.exists():
        return
    for child in path.iterdir():
        child.unlink()
    path.rmdir()
