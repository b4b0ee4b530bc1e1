"""rosbag2 MCAP bags: read back by the independent rosbags library, repaired after a kill."""

import os
import shutil

import numpy as np
import pytest
import yaml

from microwalk_ros.cli.main import main
from microwalk_ros.io.bag import BagError, BagWriter, read_messages, repair


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("bags") / "run"
    assert (
        main(["simulate", "--robot", "proto_80mm", "--frequency", "130", "--duration", "1.0", "--out", str(out)]) == 0
    )
    return out


def test_bag_layout_and_metadata(bag):
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    for key in (
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
    ):
        assert key in meta
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/microwalk/odom"]["topic_metadata"]["type"] == "nav_msgs/msg/Odometry"
    assert topics["/microwalk/odom"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert topics["/microwalk/odom"]["message_count"] == pytest.approx(1000, abs=2)
    assert meta["message_count"] == sum(t["message_count"] for t in topics.values())


def test_rosbags_reads_back_types_and_values(bag):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/microwalk/feet/state"] == "sensor_msgs/msg/JointState"
        assert types["/clock"] == "rosgraph_msgs/msg/Clock"
        odom = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/microwalk/odom"]
        feet = [
            reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/microwalk/feet/state"
        ]
    x = np.array([m.pose.pose.position.x for m in odom])
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in odom])
    assert np.all(np.diff(t) > 0)
    assert 0 < (x[-1] - x[len(x) // 2]) / (t[-1] - t[len(t) // 2]) < 0.01  # walks forward, mm/s scale
    assert feet[0].name[:2] == ["leg1_y", "leg1_z"] and len(feet[0].position) == 18


def test_killed_writer_bag_is_repaired(bag, tmp_path):
    killed = tmp_path / "killed"
    shutil.copytree(bag, killed)
    (killed / "metadata.yaml").unlink()
    f = next(killed.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: int(len(data) * 0.6)])  # the tail (summary, footer) never written
    with pytest.raises(BagError, match="bag repair"):
        list(read_messages(killed))
    counts = repair(killed)
    assert 0 < counts["/microwalk/odom"] < 1000
    n = sum(1 for _ in read_messages(killed))
    assert n == sum(counts.values())
    from rosbags.highlevel import AnyReader

    with AnyReader([killed]) as reader:
        assert sum(1 for _ in reader.messages()) == n


def test_writer_refuses_a_non_empty_directory(tmp_path):
    (tmp_path / "x").write_text("keep me")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path)
    assert (tmp_path / "x").read_text() == "keep me"


def test_not_an_mcap_file_is_a_clear_error(tmp_path):
    d = tmp_path / "junk"
    d.mkdir()
    (d / "junk_0.mcap").write_bytes(os.urandom(4096))
    with pytest.raises(BagError, match="not a readable MCAP file"):
        list(read_messages(d))
