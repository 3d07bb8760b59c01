"""bag_checks.assert_finalised can fail where the old checks could not (issue 18 item 2)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from bag_checks import assert_finalised
from test_bag_writer import topic

from mcap_recorder.writer import Rosbag2McapWriter


def old_checks_pass(bag: Path) -> bool:
    """What test_faults, test_demo_signals and test_soak checked: metadata.yaml only."""
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    named = bag / info["relative_file_paths"][0]
    return info["message_count"] > 0 and named.stat().st_size > 0


def write(bag: Path, finalise: bool) -> None:
    writer = Rosbag2McapWriter(bag, chunk_size=1024)
    writer.add_topic(topic("/a", "std_msgs/msg/Float64"))
    for i in range(300):
        writer.write("/a", b"\x00\x01\x00\x00" + bytes(8), 1_000_000 * (i + 1))
    if finalise:
        writer.close()
    else:
        writer.abort()  # what a SIGKILL leaves: no summary, metadata.yaml of the last chunk


def test_an_aborted_bag_passes_the_old_checks_and_fails_the_new_one(tmp_path: Path) -> None:
    aborted = tmp_path / "aborted"
    write(aborted, finalise=False)
    assert old_checks_pass(aborted)
    with pytest.raises(AssertionError, match="no summary"):
        assert_finalised(aborted)


def test_a_finalised_bag_passes_and_gives_its_counts(tmp_path: Path) -> None:
    bag = tmp_path / "closed"
    write(bag, finalise=True)
    assert old_checks_pass(bag)
    assert assert_finalised(bag) == {"/a": 300}


def test_counts_that_disagree_with_metadata_yaml_fail(tmp_path: Path) -> None:
    bag = tmp_path / "edited"
    write(bag, finalise=True)
    text = (bag / "metadata.yaml").read_text()
    (bag / "metadata.yaml").write_text(text.replace("message_count: 300", "message_count: 299"))
    with pytest.raises(AssertionError, match=r"metadata\.yaml"):
        assert_finalised(bag)
