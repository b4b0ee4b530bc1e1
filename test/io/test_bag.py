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


def test_metadata_is_written_as_rosbag2_writes_it(bag):
    text = (bag / "metadata.yaml").read_text()
    assert "&id" not in text and "*id" not in text, "YAML anchors, which rosbag2 never writes"
    from mcap.reader import make_reader

    with open(next(bag.glob("*.mcap")), "rb") as fh:
        records = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert records["rosbag2"]["ROS_DISTRO"] == "jazzy"
    meta = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert meta["message_count"] == yaml.safe_load(text)["rosbag2_bagfile_information"]["message_count"]
    assert not (bag / ".microwalk-reserve").exists()


def test_recorded_qos_depth_is_the_offered_one(bag):
    from microwalk_ros.io.bag import offered_qos

    qos = offered_qos(bag)
    assert qos["/clock"].depth == 100 and qos["/clock"].reliability == "reliable"
    assert qos["/microwalk/markers"].depth == 100


class _FullDisk:
    """A file whose disk fills after ``room`` bytes (ENOSPC), as a full tmpfs behaves."""

    def __init__(self, fh, room: int) -> None:
        self._fh, self.room = fh, room

    def write(self, data) -> int:
        import errno

        if len(data) > self.room:
            n = self._fh.write(bytes(data[: self.room]))  # a partial write, then the error
            self.room = 0
            if n:
                raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(data)
        return self._fh.write(data)

    def __getattr__(self, name):
        return getattr(self._fh, name)


def _write_until_full(path, room: int, n: int = 3000):
    w = BagWriter(path, chunk_size=16384)
    w._fh._fh = _FullDisk(w._fh._fh, room)
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    for k in range(n):
        msg = Clock()
        msg.clock.nanosec = k
        w.write("/clock", serialize_message(msg), 1000 + k)
    w.close()
    return w


def test_a_full_disk_ends_in_a_closed_readable_bag_with_the_loss_counted(tmp_path):
    path = tmp_path / "full"
    w = _write_until_full(path, room=60_000)
    assert w.error is not None and "No space" in str(w.error)
    assert (path / "metadata.yaml").exists() and not (path / ".microwalk-reserve").exists()
    kept = sum(1 for _ in read_messages(path))
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert 0 < kept < 3000 and meta["message_count"] == kept
    assert w.lost == {"/clock": 3000 - kept}
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == kept


def test_a_full_tmpfs_ends_in_a_closed_readable_bag(tmp_path):
    """The same on a real 2 MiB file system (needs the permission to mount one)."""
    import subprocess

    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        w = _write_until_full(mnt / "bag", room=1 << 40, n=60_000)
        assert w.error is not None
        kept = sum(1 for _ in read_messages(mnt / "bag"))
        assert 0 < kept < 60_000 and w.lost["/clock"] == 60_000 - kept
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_a_bag_a_full_disk_cannot_start_leaves_nothing_behind(tmp_path):
    """On a 600 kiB tmpfs the writer's 1 MiB reserve does not fit: the error says so and
    neither the reserve nor an empty .mcap stays (needs the permission to mount one)."""
    import subprocess

    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        with pytest.raises(BagError, match=r"bag: cannot create the bag \(No space left on device\)"):
            BagWriter(mnt / "bag")
        assert list(mnt.iterdir()) == []
        (mnt / "given").mkdir()  # a directory the user made stays, empty
        with pytest.raises(BagError, match="cannot create the bag"):
            BagWriter(mnt / "given")
        assert list(mnt.iterdir()) == [mnt / "given"] and list((mnt / "given").iterdir()) == []
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_an_existing_file_as_the_bag_is_an_error(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(BagError, match="is a file"):
        BagWriter(f)
    with pytest.raises(BagError, match=r"afile/bag: cannot create the bag \(Not a directory\)"):
        BagWriter(f / "bag")


def test_a_split_bag_is_read_whole_in_time_order(bag, tmp_path):
    split = tmp_path / "split"
    shutil.copytree(bag, split)
    first = next(split.glob("*.mcap"))
    shutil.copy(first, split / "split_1.mcap")  # a second file, as rosbag2 splits them
    first.rename(split / "split_0.mcap")
    meta = yaml.safe_load((split / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["relative_file_paths"] = ["split_0.mcap", "split_1.mcap"]
    (split / "metadata.yaml").write_text(yaml.safe_dump(meta))
    one = sum(1 for _ in read_messages(bag))
    times = [t for _, _, t, _ in read_messages(split)]
    assert len(times) == 2 * one and times == sorted(times)
    (split / "split_1.mcap").unlink()
    with pytest.raises(BagError, match="split_1.mcap"):
        list(read_messages(split))


def test_a_corrupt_chunk_is_named_not_read(bag, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(bag, bad)
    f = next(bad.glob("*.mcap"))
    from mcap.reader import make_reader

    with open(f, "rb") as fh:
        chunk = make_reader(fh).get_summary().chunk_indexes[2]
    data = bytearray(f.read_bytes())
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside a chunk's messages
    data[mid : mid + 20] = bytes(b ^ 0xFF for b in data[mid : mid + 20])
    f.write_bytes(bytes(data))
    with pytest.raises(BagError, match="corrupt data"):
        list(read_messages(bad))


def test_metadata_that_disagrees_with_the_files_is_reported(bag, tmp_path):
    from microwalk_ros.io.bag import metadata_disagreements

    assert metadata_disagreements(bag) == []
    lying = tmp_path / "lying"
    shutil.copytree(bag, lying)
    text = (lying / "metadata.yaml").read_text()
    meta = yaml.safe_load(text)
    meta["rosbag2_bagfile_information"]["topics_with_message_count"][0]["message_count"] += 5
    (lying / "metadata.yaml").write_text(yaml.safe_dump(meta))
    assert any("metadata.yaml says" in p for p in metadata_disagreements(lying))
    (lying / "metadata.yaml").unlink()
    assert any("no metadata.yaml" in p for p in metadata_disagreements(lying))


def test_a_truncated_file_says_so_and_a_lone_file_is_repaired_beside_it(bag, tmp_path):
    f = tmp_path / "cut.mcap"
    data = next(bag.glob("*.mcap")).read_bytes()
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="truncated"):
        list(read_messages(f))
    counts = repair(f)
    assert counts["/microwalk/odom"] > 0 and (tmp_path / "cut" / "metadata.yaml").exists()


def test_bag_info_shows_what_ros2_bag_info_shows(bag, capsys):
    assert main(["bag", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    for field in ("Files:", "Bag size:", "Storage id:", "Duration:", "Start:", "End:", "Messages:"):
        assert field in out
    assert "Topic: /microwalk/odom | Type: nav_msgs/msg/Odometry | Count:" in out
    assert "Serialization Format: cdr | QoS: reliable, volatile, depth 1000" in out


@pytest.mark.parametrize("rate, dt, f", [(1000.0, 20e-6, 120.0), (250.0, 80e-6, 130.0), (1000.0, 7e-6, 1000.0)])
def test_a_bag_s_samples_sit_on_the_step_grid_and_the_run_sees_20_a_period(rate, dt, f):
    from microwalk_ros.io.bag import bag_sampling, step_dividing

    step = step_dividing(dt, rate)
    assert step <= dt and (1.0 / rate) / step == pytest.approx(round((1.0 / rate) / step), abs=1e-9)
    every, decimate = bag_sampling(rate, step, f)
    assert every * decimate * step == pytest.approx(1.0 / rate, rel=1e-9)
    assert 1.0 / (every * step) >= 20 * f or every == 1
