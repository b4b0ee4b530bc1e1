"""The numpy JointTrajectory codec agrees with rclpy's own serialization, both ways."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from microwalk_ros.ros import trajectory_cdr  # noqa: E402

names = st.lists(st.text(st.characters(min_codepoint=97, max_codepoint=122), min_size=0, max_size=9), max_size=7)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=150, deadline=None)
@given(
    names=names,
    n=st.integers(0, 7),
    n_points=st.integers(0, 6),
    stamp=st.floats(0, 1e6),
    data=st.data(),
)
def test_encoded_bytes_read_back_by_rclpy_and_by_the_decoder(names, n, n_points, stamp, data):
    offsets = np.sort(np.array(data.draw(st.lists(st.floats(0, 100), min_size=n_points, max_size=n_points))))
    pos = np.array(data.draw(st.lists(finite, min_size=n * n_points, max_size=n * n_points))).reshape(n_points, n)
    raw = trajectory_cdr.encode(stamp, names, offsets, pos)
    msg = deserialize_message(raw, JointTrajectory)
    assert list(msg.joint_names) == names and len(msg.points) == n_points
    for k, p in enumerate(msg.points):
        assert np.array_equal(p.positions, pos[k])
        assert len(p.velocities) == len(p.accelerations) == len(p.effort) == 0
        assert p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec == pytest.approx(offsets[k], abs=1e-9)
    back = trajectory_cdr.decode(serialize_message(msg))  # rclpy's bytes (its padding, its trailing bytes)
    assert back.joint_names == names
    assert back.stamp_s == pytest.approx(stamp, abs=1e-9)
    assert np.allclose(back.offsets_s, offsets, atol=1e-9, rtol=0)
    assert np.array_equal(np.asarray(back.positions).reshape(n_points, n), pos)


@settings(max_examples=80, deadline=None)
@given(lengths=st.lists(st.integers(0, 4), min_size=1, max_size=5), extra=st.integers(0, 3), data=st.data())
def test_any_trajectory_rclpy_writes_is_decoded(lengths, extra, data):
    """Points of different lengths, with velocities or efforts: the general reader."""
    msg = JointTrajectory(joint_names=["a", "bc"])
    for k, n in enumerate(lengths):
        p = JointTrajectoryPoint(positions=[float(k + i) for i in range(n)], velocities=[1.5] * extra)
        p.effort = [2.5] * (k % 2)
        p.time_from_start.sec, p.time_from_start.nanosec = k, 7
        msg.points.append(p)
    back = trajectory_cdr.decode(serialize_message(msg))
    assert back.joint_names == ["a", "bc"]
    assert [list(p) for p in back.positions] == [list(p.positions) for p in msg.points]
    assert list(back.offsets_s) == pytest.approx([k + 7e-9 for k in range(len(lengths))])


def test_truncated_or_foreign_bytes_are_refused_with_a_reason():
    raw = trajectory_cdr.encode(1.0, ["leg1", "leg2"], np.arange(50) * 1e-3, np.ones((50, 2)))
    for cut in (0, 3, 9, 40, len(raw) - 1):
        with pytest.raises(trajectory_cdr.CdrError):
            trajectory_cdr.decode(raw[:cut])
    with pytest.raises(trajectory_cdr.CdrError, match="encapsulation"):
        trajectory_cdr.decode(b"\x07\x07" + raw[2:])
    corrupt = bytearray(raw)
    corrupt[4 + 8 + 8 : 4 + 8 + 8 + 4] = (10**9).to_bytes(4, "little")  # a joint-name count beyond the message
    with pytest.raises(trajectory_cdr.CdrError):
        trajectory_cdr.decode(bytes(corrupt))


def test_big_endian_bytes_are_read():
    import struct

    le = trajectory_cdr.decode(trajectory_cdr.encode(2.5, ["x"], np.array([0.0, 0.25]), np.array([[1.0], [-3.0]])))
    # the same message written big-endian by hand
    be = b"\x00\x00\x00\x00" + struct.pack(">iI", 2, 500_000_000) + struct.pack(">I", 1) + b"\x00\x00\x00\x00"
    be += struct.pack(">I", 1) + struct.pack(">I", 2) + b"x\x00\x00\x00" + struct.pack(">I", 2)
    # point 1 at payload 32: n_pos, pad to 8, value, 3 empty arrays, duration; point 2 at 68, no pad
    be += struct.pack(">I", 1) + b"\x00" * 4 + struct.pack(">d", 1.0) + struct.pack(">IIIiI", 0, 0, 0, 0, 0)
    be += struct.pack(">I", 1) + struct.pack(">d", -3.0) + struct.pack(">IIIiI", 0, 0, 0, 0, 250_000_000)
    out = trajectory_cdr.decode(be)
    assert out.stamp_s == le.stamp_s and out.joint_names == le.joint_names
    assert np.array_equal(np.asarray(out.positions), le.positions) and np.allclose(out.offsets_s, le.offsets_s)
