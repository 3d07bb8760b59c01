"""``scripts/bag``: look into rosbag2 (MCAP) bags (a stand-in for ``ros2 bag``).

    bag info BAG                      topics, types, counts, rates, duration, start/end
    bag export BAG --csv [-o DIR]     one CSV per topic, numeric fields flattened
    bag recover BAG [--no-backup]     finalise a bag left by a crash (see bag.writer)

``BAG`` is a bag directory or an ``.mcap`` file. Messages are decoded with ``mcap_ros2`` from
the schemas in the bag itself, so no message package needs to be installed to read one.
A missing, empty or unreadable bag gives one ``bag: error: ...`` line and exit code 2.
An unfinalised bag (left by a kill) is read up to its last complete chunk, with a warning.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, MessageIndex, Schema
from mcap.summary import Summary

from .writer import (
    MCAP_MAGIC,
    PROFILE,
    BagError,
    ScanResult,
    iter_intact_messages,
    mcap_file_of,
    mcap_from_metadata,
    read_metadata_yaml,
    recover_bag,
)

# --------------------------------------------------------------------------- reading


@dataclass
class TopicStats:
    """One topic of a bag as ``bag info`` shows it."""

    name: str
    type: str
    serialization_format: str
    count: int
    first_ns: int | None = None
    last_ns: int | None = None

    @property
    def rate_hz(self) -> float | None:
        if self.count < 2 or self.first_ns is None or self.last_ns is None:
            return None
        span = self.last_ns - self.first_ns
        return (self.count - 1) * 1e9 / span if span > 0 else None


@dataclass
class BagView:
    """A bag opened for reading: indexed if finalised, scanned linearly if not."""

    path: Path
    mcap_path: Path
    channels: dict[int, Channel]
    schemas: dict[int, Schema]
    counts: dict[int, int]
    start_ns: int | None
    end_ns: int | None
    finalised: bool
    damage: str | None = None
    summary: Summary | None = None
    ros_distro: str = ""
    yaml_counts: dict[str, int] | None = None
    ranges: dict[int, tuple[int, int]] = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def topic(self, name: str) -> Channel | None:
        return next((c for c in self.channels.values() if c.topic == name), None)

    def schema_of(self, channel: Channel) -> Schema | None:
        return self.schemas.get(channel.schema_id)

    def topics(self) -> list[TopicStats]:
        result = []
        for cid, channel in sorted(self.channels.items()):
            schema = self.schema_of(channel)
            first, last = self.ranges.get(cid, (None, None))
            result.append(TopicStats(channel.topic, schema.name if schema else "?",
                                     channel.message_encoding, self.counts.get(cid, 0),
                                     first, last))
        return result

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[tuple[Channel, Message]]:
        """Messages of ``topics`` (all if None) in receive-time order where indexed."""
        wanted = None if topics is None else set(topics)
        if self.finalised:
            with self.mcap_path.open("rb") as stream:
                reader = make_reader(stream)
                for _, channel, message in reader.iter_messages(topics=wanted):
                    yield channel, message
            return
        for _, channel, message in iter_intact_messages(self.mcap_path):
            if wanted is None or channel.topic in wanted:
                yield channel, message

    def decoded(self, topics: Sequence[str] | None = None) -> Iterator[tuple[str, Message, Any]]:
        """``(topic, message record, decoded message)``; decoders come from the bag's schemas."""
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        decoders: dict[int, Any] = {}
        for channel, message in self.messages(topics):
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(
                    channel.message_encoding, self.schema_of(channel)
                )
            decode = decoders[channel.id]
            if decode is None:
                raise BagError(f"cannot decode {channel.topic}: no ros2msg schema in the bag")
            yield channel.topic, message, decode(message.data)


def open_bag(path: str | os.PathLike[str]) -> BagView:
    """Open a bag directory or .mcap file; :class:`BagError` with a readable line if it fails."""
    bag_path = Path(path)
    mcap_path = mcap_file_of(bag_path)
    size = mcap_path.stat().st_size
    if size == 0:
        raise BagError(f"{mcap_path} is empty (0 bytes)")
    _check_header(mcap_path)
    view = _open_indexed(bag_path, mcap_path) or _open_scanned(bag_path, mcap_path)
    if bag_path.is_dir() or mcap_from_metadata(mcap_path.parent) == mcap_path:
        info = read_metadata_yaml(mcap_path.parent)
        view.yaml_counts = _yaml_counts(info)
        if not view.ros_distro and info is not None:
            # A bag left by a kill has no rosbag2 metadata record yet; metadata.yaml says it.
            view.ros_distro = str(info.get("ros_distro") or "")
    return view


def _check_header(mcap_path: Path) -> None:
    with mcap_path.open("rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise BagError(f"{mcap_path} is not an MCAP file (bad magic bytes)")
        stream.seek(0)
        try:
            header = make_reader(stream).get_header()
        except EndOfFile:
            raise BagError(f"{mcap_path} ends inside its MCAP header (truncated)") from None
        except Exception as err:  # any other failure here means an unusable file
            detail = str(err) or type(err).__name__
            raise BagError(f"{mcap_path} has no readable MCAP header ({detail})") from None
    if header.profile != PROFILE:
        raise BagError(f"{mcap_path} is an MCAP file of profile {header.profile!r}, not ros2")


def _open_indexed(bag_path: Path, mcap_path: Path) -> BagView | None:
    """Open through the summary (a cleanly closed file); None if there is none."""
    with mcap_path.open("rb") as stream:
        try:
            reader = make_reader(stream)
            summary = reader.get_summary()
        except Exception:  # no valid footer: the file was not closed cleanly
            return None
        if summary is None or summary.statistics is None:
            return None
        stats = summary.statistics
        distro = ""
        try:
            for record in reader.iter_metadata():
                if record.name == "rosbag2":
                    distro = _distro_of(record.metadata.get("serialized_metadata", ""))
        except (McapError, ValueError, OSError):
            distro = ""
        ranges = _channel_ranges(stream, summary)
    return BagView(
        path=bag_path, mcap_path=mcap_path, channels=dict(summary.channels),
        schemas=dict(summary.schemas), counts=dict(stats.channel_message_counts),
        start_ns=stats.message_start_time if stats.message_count else None,
        end_ns=stats.message_end_time if stats.message_count else None,
        finalised=True, summary=summary, ros_distro=distro, ranges=ranges,
    )


def _open_scanned(bag_path: Path, mcap_path: Path) -> BagView:
    """Read linearly up to the last complete chunk (a file left by a kill, or truncated)."""
    scan = ScanResult()
    ranges: dict[int, tuple[int, int]] = {}
    for _, channel, message in iter_intact_messages(mcap_path, scan):
        first, last = ranges.get(channel.id, (message.log_time, message.log_time))
        ranges[channel.id] = (min(first, message.log_time), max(last, message.log_time))
    if not scan.channels and scan.error:
        raise BagError(f"{mcap_path} is not a readable MCAP bag: {scan.error}")
    return BagView(
        path=bag_path, mcap_path=mcap_path, channels=scan.channels, schemas=scan.schemas,
        counts=dict(scan.counts), start_ns=scan.first_ns, end_ns=scan.last_ns,
        finalised=scan.finalised, damage=scan.error, ranges=ranges,
    )


def _channel_ranges(stream: Any, summary: Summary) -> dict[int, tuple[int, int]]:
    """First and last receive time per channel, from the message indexes (no decompression)."""
    ranges: dict[int, tuple[int, int]] = {}
    for chunk in summary.chunk_indexes:
        for cid, offset in chunk.message_index_offsets.items():
            stream.seek(offset + 1 + 8)  # opcode, record length
            index = MessageIndex.read(ReadDataStream(stream))
            if not index.records:
                continue
            times = [t for t, _ in index.records]
            first, last = ranges.get(cid, (min(times), max(times)))
            ranges[cid] = (min(first, *times), max(last, *times))
    return ranges


def _distro_of(serialized: str) -> str:
    import yaml

    try:
        return str((yaml.safe_load(serialized) or {}).get("ros_distro", ""))
    except yaml.YAMLError:
        return ""


def _yaml_counts(info: dict[str, Any] | None) -> dict[str, int] | None:
    """Per-topic counts of metadata.yaml, or None if there is none (or it is unreadable)."""
    if info is None:
        return None
    try:
        return {t["topic_metadata"]["name"]: int(t["message_count"])
                for t in info["topics_with_message_count"]}
    except (KeyError, TypeError, ValueError):
        return None


# --------------------------------------------------------------------------- info


def _format_stamp(ns: int) -> str:
    seconds, rest = divmod(ns, 1_000_000_000)
    local = time.strftime("%b %e %Y %H:%M:%S", time.localtime(seconds))
    return f"{local}.{rest:09d} ({seconds}.{rest:09d})"


def _format_size(size: int) -> str:
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{size} B"
        value /= 1024
    return f"{size} B"


def info_text(view: BagView) -> str:
    """The ``bag info`` report (layout of ``ros2 bag info``, plus rates and finalisation)."""
    lines = [
        f"Files:             {view.mcap_path.name}",
        f"Bag size:          {_format_size(view.mcap_path.stat().st_size)}",
        "Storage id:        mcap",
        f"ROS Distro:        {view.ros_distro or 'unknown'}",
    ]
    if view.start_ns is not None and view.end_ns is not None:
        duration = view.end_ns - view.start_ns
        lines += [
            f"Duration:          {duration / 1e9:.9f}s",
            f"Start:             {_format_stamp(view.start_ns)}",
            f"End:               {_format_stamp(view.end_ns)}",
        ]
    else:
        lines.append("Duration:          0s (no messages)")
    lines.append(f"Messages:          {view.message_count}")
    lines.append(f"Finalised:         {_finalised_text(view)}")
    lines += _topic_lines(view)
    lines += _yaml_warnings(view)
    return "\n".join(lines)


def _finalised_text(view: BagView) -> str:
    if view.finalised:
        return "yes"
    why = f" ({view.damage})" if view.damage else ""
    return (f"no: read up to the last complete chunk{why}; "
            f"`scripts/bag recover {view.path}` finalises it")


def _topic_lines(view: BagView) -> list[str]:
    topics = view.topics()
    if not topics:
        return ["Topic information: (none)"]
    width = max(len(t.name) for t in topics)
    twidth = max(len(t.type) for t in topics)
    cwidth = max(len(str(t.count)) for t in topics)
    lines = []
    for i, topic in enumerate(topics):
        rate = f"{topic.rate_hz:.1f} Hz" if topic.rate_hz is not None else "-"
        label = "Topic information: " if i == 0 else " " * 19
        lines.append(
            f"{label}Topic: {topic.name:<{width}} | Type: {topic.type:<{twidth}} | "
            f"Count: {topic.count:>{cwidth}} | Rate: {rate:>11} | "
            f"Serialization Format: {topic.serialization_format}"
        )
    return lines


def _yaml_warnings(view: BagView) -> list[str]:
    if view.yaml_counts is None:
        return ["Warning:           no readable metadata.yaml beside the file "
                "(`scripts/bag recover` writes one)"] if view.path.is_dir() else []
    mcap_counts = {t.name: t.count for t in view.topics()}
    if view.yaml_counts != mcap_counts:
        return ["Warning:           metadata.yaml counts differ from the .mcap file "
                "(`scripts/bag recover` rewrites it)"]
    return []


# --------------------------------------------------------------------------- export


def flatten(value: Any, prefix: str = "", out: dict[str, float] | None = None,
            max_array: int = 64) -> dict[str, float]:
    """Numeric leaves of a decoded message as ``{'a.b[0]': x}``; strings and big arrays skipped."""
    out = {} if out is None else out
    if isinstance(value, bool):
        out[prefix] = float(value)
    elif isinstance(value, (int, float)):
        out[prefix] = value
    elif isinstance(value, (bytes, bytearray, list, tuple)):
        if len(value) <= max_array:
            for i, item in enumerate(value):
                flatten(item, f"{prefix}[{i}]", out, max_array)
    elif hasattr(value, "__slots__"):
        for name in value.__slots__:
            flatten(getattr(value, name), f"{prefix}.{name}" if prefix else name, out, max_array)
    return out


def csv_name(topic: str) -> str:
    """``/robot/joint_states`` -> ``robot__joint_states.csv``."""
    return topic.strip("/").replace("/", "__") + ".csv"


def export_csv(view: BagView, out_dir: Path, topics: Sequence[str] | None = None) -> dict[str, int]:
    """One CSV per topic (columns fixed by its first message); rows written per topic."""
    out_dir.mkdir(parents=True, exist_ok=True)
    writers: dict[str, tuple[Any, csv.DictWriter]] = {}
    rows: dict[str, int] = {}
    try:
        for topic, message, msg in view.decoded(topics):
            if topic not in writers:
                writers[topic] = _open_csv(out_dir / csv_name(topic), flatten(msg))
                rows[topic] = 0
            row = flatten(msg)
            row["log_time_ns"] = message.log_time
            row["publish_time_ns"] = message.publish_time
            writers[topic][1].writerow(row)
            rows[topic] += 1
    finally:
        for handle, _ in writers.values():
            handle.close()
    return rows


def _open_csv(path: Path, first: dict[str, float]) -> tuple[Any, csv.DictWriter]:
    handle = path.open("w", newline="", encoding="utf-8")
    columns = ["log_time_ns", "publish_time_ns", *first]
    writer = csv.DictWriter(handle, fieldnames=columns, extrasaction="ignore", restval="")
    writer.writeheader()
    return handle, writer


# --------------------------------------------------------------------------- commands


def _cmd_info(args: argparse.Namespace) -> int:
    view = open_bag(args.bag)
    print(info_text(view))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    if not args.csv:
        raise BagError("choose an export format: --csv")
    view = open_bag(args.bag)
    warn_unfinalised(view)
    base = view.path if view.path.is_dir() else view.mcap_path.with_suffix("")
    out_dir = Path(args.output) if args.output else base.parent / f"{base.name}_csv"
    rows = export_csv(view, out_dir, args.topics or None)
    for topic, count in sorted(rows.items()):
        print(f"{out_dir / csv_name(topic)}: {count} rows")
    return 0


def _cmd_recover(args: argparse.Namespace) -> int:
    result = recover_bag(args.bag, backup=not args.no_backup, force=args.force)
    if not result.rewritten:
        print(f"{result.mcap_path} is finalised and its metadata.yaml matches: nothing to do "
              "(--force rewrites it anyway)")
        return 0
    state = "was finalised" if result.was_finalised else "was not finalised"
    print(f"recovered {result.message_count} messages from {result.complete_chunks} complete "
          f"chunks ({state}) into {result.mcap_path}")
    if result.reason:
        print(f"the original stopped being readable: {result.reason}")
    if result.backup_path:
        print(f"original kept as {result.backup_path}")
    return 0


def warn_unfinalised(view: BagView) -> None:
    if not view.finalised:
        print(f"bag: warning: {view.path} is not finalised; reading up to its last complete "
              "chunk", file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bag", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="topics, counts, rates, duration")
    p.add_argument("bag")
    p.set_defaults(func=_cmd_info)
    p = sub.add_parser("export", help="CSV per topic")
    p.add_argument("bag")
    p.add_argument("--csv", action="store_true", help="write CSV files")
    p.add_argument("-o", "--output", help="directory (default: <bag>_csv beside the bag)")
    p.add_argument("--topics", nargs="*", help="only these topics")
    p.set_defaults(func=_cmd_export)
    p = sub.add_parser("recover", help="finalise a bag left by a crash")
    p.add_argument("bag")
    p.add_argument("--no-backup", action="store_true", help="do not keep <file>.bak")
    p.add_argument("--force", action="store_true", help="rewrite even a finalised bag")
    p.set_defaults(func=_cmd_recover)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return guarded(lambda: int(args.func(args)), args.bag)


def guarded(command: Callable[[], int], bag: str) -> int:
    """Run a bag command; any failure is one ``bag: error: ...`` line and status 2.

    Shared with the tools built on this package (e.g. a project's own plot of its bags).
    """
    try:
        return command()
    except BagError as err:
        print(f"bag: error: {err}", file=sys.stderr)
    except (McapError, OSError, ValueError, KeyError, AttributeError) as err:
        print(f"bag: error: cannot read {bag}: {type(err).__name__}: {err}", file=sys.stderr)
    except KeyboardInterrupt:
        print("bag: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # the promise is one line, never a traceback
        if os.environ.get("MCAP_RECORDER_DEBUG"):
            raise
        print(f"bag: error: {type(err).__name__}: {err}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

