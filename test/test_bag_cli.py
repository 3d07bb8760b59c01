"""scripts/bag: info, export --csv, recover (mcap_recorder.cli, generic), plot
(swingup_studies.bag_plot, the paper's figures), and their one-line errors."""

from __future__ import annotations

import csv
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from test_bag_writer import make_msg, write_sample_bag

from mcap_recorder import cli
from mcap_recorder.writer import (
    MessageDefinitionNotFoundError,
    Rosbag2McapWriter,
    TopicInfo,
    message_definition,
    qos_profile,
    search_prefixes,
    type_hash_from_share,
)
from swingup_studies import bag_plot

SRC = os.pathsep.join(str(ROOT / "src" / p) for p in ("mcap_recorder", "swingup_studies"))
STATE = "swingup_interfaces/msg/ObjectState"
COMMAND = "swingup_interfaces/msg/GripperCommand"
# (phase, duration in steps) of the synthetic episode: IDLE, IMPACT, SWING, CATCH, BRAKE, DONE
EPISODE = [(0, 50), (1, 20), (2, 300), (3, 30), (4, 60), (5, 40)]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``scripts/bag`` without the shell wrapper: ``plot`` goes to the project's module."""
    env = dict(os.environ)
    env["PYTHONPATH"] = f"{SRC}{os.pathsep}{env.get('PYTHONPATH', '')}"
    module = "mcap_recorder.cli"
    if args and args[0] == "plot":
        module, args = "swingup_studies.bag_plot", args[1:]
    return subprocess.run([sys.executable, "-m", module, *args], env=env,
                          capture_output=True, text=True, timeout=120, check=False)


def assert_one_line_error(result: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert result.returncode == 2, result
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bag: error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0]


@pytest.fixture(scope="module")
def sample_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("cli") / "sample"
    write_sample_bag(bag, {"/a": 500, "/b": 100, "/c": 20}, chunk_size=8192)
    return bag


def _definitions(tmp: Path) -> tuple[dict[str, str], dict[str, str]]:
    """Definition texts and hashes of the project's types: installed, else from src/*.msg."""
    try:
        return ({t: message_definition(t) for t in (STATE, COMMAND)},
                {t: type_hash_from_share(t) for t in (STATE, COMMAND)})
    except MessageDefinitionNotFoundError:
        share = tmp / "prefix" / "share" / "swingup_interfaces" / "msg"
        share.mkdir(parents=True)
        for msg in (ROOT / "src" / "swingup_interfaces" / "msg").glob("*.msg"):
            shutil.copy(msg, share)
        prefixes = [tmp / "prefix", *search_prefixes()]
        return {t: message_definition(t, prefixes) for t in (STATE, COMMAND)}, {}


@pytest.fixture(scope="module")
def episode_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A synthetic regrasp: ObjectState and GripperCommand at 1 kHz sim time, phases in turn."""
    tmp = tmp_path_factory.mktemp("episode")
    texts, hashes = _definitions(tmp)
    store = get_typestore(Stores.EMPTY)
    for type_name, text in texts.items():
        store.register(get_types_from_msg(text, type_name))
    bag = tmp / "episode"
    with Rosbag2McapWriter(bag) as writer:
        for topic, type_name in ((bag_plot.STATE_TOPIC, STATE),
                                 (bag_plot.COMMAND_TOPIC, COMMAND)):
            writer.add_topic(TopicInfo(topic, type_name, (qos_profile(),),
                                       hashes.get(type_name, "")), texts[type_name])
        step = 0
        for phase, steps in EPISODE:
            for _ in range(steps):
                _write_step(writer, store, step, phase)
                step += 1
    return bag


def _write_step(writer: Rosbag2McapWriter, store: Any, step: int, phase: int) -> None:
    ns = 20_000_000_000 + step * 1_000_000
    stamp = make_msg(store, "builtin_interfaces/msg/Time", sec=ns // 10**9, nanosec=ns % 10**9)
    header = make_msg(store, "std_msgs/msg/Header", stamp=stamp, frame_id="world")
    theta = 0.002 * step
    state = make_msg(store, STATE, header=header, step=step, theta=theta, phi=theta + 0.1,
                     energy=0.001 * step, energy_goal=0.25, pivot_acceleration=math.sin(step),
                     normal_force=2.0)
    command = make_msg(store, COMMAND, header=header, step=step, pivot_acceleration=1.5,
                       normal_force=2.5, phase=phase)
    writer.write(bag_plot.STATE_TOPIC, bytes(store.serialize_cdr(state, STATE)), ns)
    writer.write(bag_plot.COMMAND_TOPIC, bytes(store.serialize_cdr(command, COMMAND)), ns + 1000)


# --------------------------------------------------------------------------- info


def test_info_lists_topics_counts_rates_and_times(sample_bag: Path, capsys) -> None:
    assert cli.main(["info", str(sample_bag)]) == 0
    out = capsys.readouterr().out
    assert "Files:             sample_0.mcap" in out
    assert "Storage id:        mcap" in out and "ROS Distro:        jazzy" in out
    assert "Messages:          620" in out and "Finalised:         yes" in out
    assert "Duration:          0.499000000s" in out
    assert "Start:             " in out and "(1.000000000)" in out
    lines = {line.split("Topic: ")[1].split()[0]: line for line in out.splitlines()
             if "Topic: " in line}
    assert set(lines) == {"/a", "/b", "/c"}
    assert "Type: std_msgs/msg/Float64" in lines["/a"] and "Count: 500" in lines["/a"]
    assert "Rate:   1000.0 Hz" in lines["/a"] and "Count:  20" in lines["/c"]
    assert "Serialization Format: cdr" in lines["/b"] and "Warning" not in out


def test_info_on_a_killed_bag_then_recover(tmp_path: Path, capsys) -> None:
    bag = tmp_path / "halfway"
    writer = Rosbag2McapWriter(bag, chunk_size=1024)
    writer.add_topic(TopicInfo("/a", "std_msgs/msg/Float64", (qos_profile(),)))
    for i in range(300):
        writer.write("/a", b"\x00\x01\x00\x00" + bytes(8), 1_000_000 * (i + 1))
    committed = writer.committed_stats.message_count
    writer.abort()
    assert cli.main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Finalised:         no" in out and f"Count: {committed}" in out
    assert "scripts/bag recover" in out
    assert cli.main(["recover", str(bag)]) == 0
    assert f"recovered {committed} messages" in capsys.readouterr().out
    assert cli.main(["info", str(bag)]) == 0
    assert "Finalised:         yes" in capsys.readouterr().out
    assert (bag / "halfway_0.mcap.bak").exists()
    assert cli.main(["recover", str(bag)]) == 0
    assert "nothing to do" in capsys.readouterr().out


def test_info_on_a_killed_bag_shows_the_distro_of_its_metadata_yaml(tmp_path: Path,
                                                                    capsys) -> None:
    """A killed bag has no rosbag2 metadata record yet; metadata.yaml says jazzy (issue 15)."""
    bag = tmp_path / "killed"
    writer = Rosbag2McapWriter(bag, chunk_size=1024)
    writer.add_topic(TopicInfo("/a", "std_msgs/msg/Float64", (qos_profile(),)))
    for i in range(300):
        writer.write("/a", b"\x00\x01\x00\x00" + bytes(8), 1_000_000 * (i + 1))
    writer.abort()
    assert cli.main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Finalised:         no" in out and "ROS Distro:        jazzy" in out


def test_info_says_which_file_metadata_yaml_names_and_misses(tmp_path: Path) -> None:
    bag = tmp_path / "moved"
    write_sample_bag(bag, {"/a": 5})
    (bag / "moved_0.mcap").rename(tmp_path / "elsewhere.mcap")
    assert_one_line_error(run_cli("info", str(bag)), "metadata.yaml names moved_0.mcap",
                          "which is missing")
    (tmp_path / "elsewhere.mcap").rename(bag / "other.mcap")
    assert_one_line_error(run_cli("info", str(bag)), "which is missing",
                          "the directory holds other.mcap")


def test_info_of_a_lone_mcap_file(sample_bag: Path, capsys) -> None:
    assert cli.main(["info", str(sample_bag / "sample_0.mcap")]) == 0
    assert "Messages:          620" in capsys.readouterr().out


# --------------------------------------------------------------------------- errors


def test_missing_empty_and_corrupt_bags_give_one_line(tmp_path: Path, sample_bag: Path) -> None:
    assert_one_line_error(run_cli("info", str(tmp_path / "nope")), "no bag at")
    (tmp_path / "empty_dir").mkdir()
    assert_one_line_error(run_cli("info", str(tmp_path / "empty_dir")), "is empty")
    (tmp_path / "zero.mcap").write_bytes(b"")
    assert_one_line_error(run_cli("info", str(tmp_path / "zero.mcap")), "empty (0 bytes)")
    (tmp_path / "junk.mcap").write_bytes(os.urandom(4096))
    assert_one_line_error(run_cli("info", str(tmp_path / "junk.mcap")), "not an MCAP file")
    data = (sample_bag / "sample_0.mcap").read_bytes()
    (tmp_path / "head.mcap").write_bytes(data[:40])
    assert_one_line_error(run_cli("info", str(tmp_path / "head.mcap")), "header (truncated)")
    (tmp_path / "chunk.mcap").write_bytes(data[:200])
    assert_one_line_error(run_cli("info", str(tmp_path / "chunk.mcap")), "not a readable",
                          "truncated")
    for command in (["plot"], ["export", "--csv"], ["recover"]):
        assert_one_line_error(run_cli(*command, str(tmp_path / "nope")), "no bag at")


def test_non_ros2_profile_is_refused(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros1", library="test")
        writer.finish()
    assert_one_line_error(run_cli("info", str(path)), "not ros2")


# --------------------------------------------------------------------------- plot


def test_plot_writes_one_png_with_four_panels(episode_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "fig" / "episode.png"
    result = run_cli("plot", str(episode_bag), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    height, width = matplotlib.image.imread(out).shape[:2]
    assert height > width > 800  # four stacked panels


def test_plot_reads_the_series_and_the_phases(episode_bag: Path) -> None:
    view = cli.open_bag(episode_bag)
    state, command = bag_plot.read_plot_series(view, bag_plot.STATE_TOPIC,
                                               bag_plot.COMMAND_TOPIC)
    total = sum(steps for _, steps in EPISODE)
    assert len(state.t) == len(command.t) == total
    assert state.t[0] == pytest.approx(20.0) and state.t[-1] == pytest.approx(20.0 + 0.001 * 499)
    assert state.values["theta"][10] == pytest.approx(0.02)
    assert bag_plot.phase_names(view, bag_plot.COMMAND_TOPIC) == {
        0: "IDLE", 1: "IMPACT", 2: "SWING", 3: "CATCH", 4: "BRAKE", 5: "DONE", 6: "ABORTED",
        7: "PROBE"}
    spans = bag_plot.phase_spans(command.t, command.values["phase"])
    assert [phase for _, _, phase in spans] == [phase for phase, _ in EPISODE]
    assert spans[1][0] == pytest.approx(20.05) and spans[1][1] == pytest.approx(20.07)


def test_plot_without_the_swingup_topics_is_an_error(sample_bag: Path, tmp_path: Path) -> None:
    result = run_cli("plot", str(sample_bag), "-o", str(tmp_path / "x.png"))
    assert_one_line_error(result, "no messages on /swingup/object_state")


def test_phase_spans_edges() -> None:
    assert bag_plot.phase_spans([0.0], [2.0]) == [(0.0, 0.0, 2)]
    assert bag_plot.phase_spans([0.0, 1.0, 2.0, 3.0], [1, 1, 2, 2]) == [(0.0, 2.0, 1),
                                                                        (2.0, 3.0, 2)]


# --------------------------------------------------------------------------- export


def test_export_csv_one_file_per_topic(episode_bag: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "csv"
    assert cli.main(["export", str(episode_bag), "--csv", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["swingup__command.csv",
                                                    "swingup__object_state.csv"]
    with (out / "swingup__object_state.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == sum(steps for _, steps in EPISODE)
    assert {"log_time_ns", "publish_time_ns", "header.stamp.sec", "header.stamp.nanosec",
            "theta", "energy", "normal_force"} <= set(rows[0])
    assert "header.frame_id" not in rows[0]  # numeric fields only
    assert float(rows[10]["theta"]) == pytest.approx(0.02)
    assert int(rows[0]["log_time_ns"]) == 20_000_000_000
    with (out / "swingup__command.csv").open() as handle:
        phases = [int(row["phase"]) for row in csv.DictReader(handle)]
    assert phases == [phase for phase, steps in EPISODE for _ in range(steps)]
    with AnyReader([episode_bag]) as reader:  # the CSV has every message of the bag
        assert reader.message_count == 2 * len(rows)


def test_export_needs_a_format(sample_bag: Path) -> None:
    assert_one_line_error(run_cli("export", str(sample_bag)), "--csv")


def test_export_flattens_arrays(sample_bag: Path, tmp_path: Path) -> None:
    assert cli.main(["export", str(sample_bag), "--csv", "-o", str(tmp_path), "--topics",
                     "/c"]) == 0
    with (tmp_path / "c.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 20 and rows[3]["position[0]"] == "3.0" and rows[3]["position[1]"] == "-1.0"


# --------------------------------------------------------------------------- wrapper


def test_scripts_bag_wrapper(sample_bag: Path) -> None:
    if not (ROOT / "install" / "setup.bash").exists():
        pytest.skip("scripts/_env.sh needs the built workspace (scripts/setup)")
    result = subprocess.run(["bash", str(ROOT / "scripts" / "bag"), "info", str(sample_bag)],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert "Messages:          620" in result.stdout


def test_scripts_bag_plot_runs_the_projects_plot(episode_bag: Path, tmp_path: Path) -> None:
    """The bag package has no plot of its own; ``scripts/bag plot`` runs swingup_studies'."""
    if not (ROOT / "install" / "setup.bash").exists():
        pytest.skip("scripts/_env.sh needs the built workspace (scripts/setup)")
    assert "plot" not in cli.build_parser()._subparsers._group_actions[0].choices
    out = tmp_path / "wrapped.png"
    result = subprocess.run(["bash", str(ROOT / "scripts" / "bag"), "plot", str(episode_bag),
                             "-o", str(out)], capture_output=True, text=True, timeout=120,
                            check=False)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
