"""Is a bag really finalised? Checks read by two independent readers (issue 18, item 2).

``metadata.yaml`` alone proves nothing: the crash-safe writer rewrites it at start-up and
after every chunk, so a bag whose recorder was killed (or aborted) has a metadata.yaml that
reads fine. A finalised bag also has, in its ``.mcap``, a summary section with statistics
and a footer pointing at it (written only by a clean close), and the same per-topic counts
in the summary, in metadata.yaml and in what ``rosbags`` and ``mcap`` actually read.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader
from mcap.records import Footer
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader


def bag_metadata(bag_dir: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of the bag's metadata.yaml."""
    text = (Path(bag_dir) / "metadata.yaml").read_text()
    return yaml.safe_load(text)["rosbag2_bagfile_information"]


def footer_of(mcap_path: Path) -> Footer:
    """The file's Footer record, read linearly (no index trusted)."""
    with mcap_path.open("rb") as stream:
        footers = [r for r in StreamReader(stream, emit_chunks=True).records
                   if isinstance(r, Footer)]
    assert footers, f"{mcap_path} has no footer"
    return footers[-1]


def assert_finalised(bag_dir: Path | str) -> dict[str, int]:
    """Fail unless ``bag_dir`` was closed cleanly; its per-topic message counts.

    - metadata.yaml names an existing .mcap and counts its messages per topic;
    - the .mcap's footer points at a summary section (``summary_start != 0``) holding
      statistics, which agree with metadata.yaml (per topic and in total);
    - ``rosbags`` (through metadata.yaml, types from the bag's schemas) and ``mcap``
      (through the summary's indexes) each read exactly those counts.
    """
    bag_dir = Path(bag_dir)
    info = bag_metadata(bag_dir)
    assert info["relative_file_paths"], f"{bag_dir}/metadata.yaml names no file"
    mcap_path = bag_dir / info["relative_file_paths"][0]
    assert mcap_path.is_file(), f"{mcap_path} is missing"
    assert footer_of(mcap_path).summary_start != 0, f"{mcap_path}: no summary (not finalised)"
    with mcap_path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None, \
        f"{mcap_path}: no summary statistics (not finalised)"
    by_summary = {c.topic: summary.statistics.channel_message_counts.get(cid, 0)
                  for cid, c in summary.channels.items()}
    by_yaml = {t["topic_metadata"]["name"]: t["message_count"]
               for t in info["topics_with_message_count"]}
    assert by_yaml == by_summary, f"metadata.yaml {by_yaml} != summary {by_summary}"
    assert info["message_count"] == summary.statistics.message_count == sum(by_yaml.values())
    by_mcap: Counter = Counter()
    with mcap_path.open("rb") as stream:
        for _, channel, _ in make_reader(stream).iter_messages():
            by_mcap[channel.topic] += 1
    by_rosbags: Counter = Counter()
    with AnyReader([bag_dir]) as reader:
        for connection, _, _ in reader.messages():
            by_rosbags[connection.topic] += 1
    nonzero = {topic: n for topic, n in by_yaml.items() if n}
    assert dict(by_mcap) == nonzero, f"mcap read {dict(by_mcap)}, metadata says {nonzero}"
    assert dict(by_rosbags) == nonzero, f"rosbags read {dict(by_rosbags)}, metadata {nonzero}"
    return by_yaml
