"""trajectory_msgs/JointTrajectory as CDR bytes, written and read with numpy.

A segments message carries thousands of points. rclpy builds and reads one Python object
per point (about 20 us each: 38 ms for 1920 points), holding the interpreter lock the
simulator's tick thread needs. Here the points are one structured array: the driver
publishes the bytes raw and the simulator subscribes raw, so neither creates the objects.

The layout is XCDR1 little-endian, as every ROS 2 middleware writes it: a 4-byte
encapsulation header, then fields aligned to their size relative to the byte after it
(a float64 array on 8, unless it is empty). The reader handles any JointTrajectory (points of
different lengths, velocities, big-endian); the uniform case (every point with the same
number of positions and nothing else, the driver's) is read without a loop over points.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from . import messages

LITTLE = b"\x00\x01\x00\x00"  # CDR_LE encapsulation
BIG = b"\x00\x00\x00\x00"  # CDR_BE


class CdrError(ValueError):
    """Bytes that are not a JointTrajectory."""


@dataclass
class Trajectory:
    """The fields of a JointTrajectory the simulator uses."""

    stamp_s: float
    frame_id: str
    joint_names: list[str]
    offsets_s: np.ndarray  # time_from_start of each point, seconds
    positions: np.ndarray | list[np.ndarray]  # (points, joints); one array per point when their lengths differ


def _point_dtype(n: int, start: int) -> np.dtype:
    """One point with ``n`` positions and empty velocities/accelerations/effort at payload offset ``start``.

    Only a non-empty float64 array aligns to 8, so after the first point (which may start
    on 8 or on 4) every point starts on 4 and takes ``24 + 8 n`` bytes: two layouts in all.
    """
    names, formats, offsets = [], [], []
    o = start

    def field(name: str, fmt: str, size: int, align: int) -> None:
        nonlocal o
        if size:
            o += -o % align
            names.append(name)
            formats.append(fmt)
            offsets.append(o - start)
        o += size

    field("n_pos", "<u4", 4, 4)
    field("pos", f"<({n},)f8", 8 * n, 8)
    for name in ("n_vel", "n_acc", "n_eff"):
        field(name, "<u4", 4, 4)
    field("sec", "<i4", 4, 4)
    field("nanosec", "<u4", 4, 4)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": o - start})


def _fill(pts: np.ndarray, offsets_s: np.ndarray, positions: np.ndarray) -> None:
    pts["n_pos"] = positions.shape[1]
    if positions.shape[1]:
        pts["pos"] = positions
    sec, nanosec = np.divmod(np.round(offsets_s * 1e9).astype(np.int64), 1_000_000_000)
    pts["sec"], pts["nanosec"] = sec, nanosec


def encode(stamp_s: float, joint_names: list[str], offsets_s: np.ndarray, positions: np.ndarray) -> bytes:
    """A JointTrajectory (header stamp, joint names, one point per row of ``positions``) as CDR."""
    positions = np.asarray(positions, dtype=float)
    offsets_s = np.asarray(offsets_s, dtype=float)
    if positions.ndim != 2 or len(positions) != len(offsets_s):
        raise ValueError("positions must be (points, joints), one row per offset")
    head = bytearray()

    def align(k: int) -> None:
        head.extend(b"\x00" * (-len(head) % k))

    head += struct.pack("<iI", *messages.split_seconds(stamp_s))
    head += struct.pack("<I", 1) + b"\x00"  # frame_id ""
    align(4)
    head += struct.pack("<I", len(joint_names))
    for name in joint_names:
        raw = name.encode() + b"\x00"
        align(4)
        head += struct.pack("<I", len(raw)) + raw
    align(4)
    head += struct.pack("<I", len(offsets_s))
    n = positions.shape[1]
    out = [LITTLE, bytes(head)]
    if len(offsets_s):
        d0 = _point_dtype(n, len(head))
        first = np.zeros(1, dtype=d0)
        _fill(first, offsets_s[:1], positions[:1])
        rest = np.zeros(len(offsets_s) - 1, dtype=_point_dtype(n, len(head) + d0.itemsize))
        _fill(rest, offsets_s[1:], positions[1:])
        out += [first.tobytes(), rest.tobytes()]
    return b"".join(out)


class _Reader:
    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[:2] not in (LITTLE[:2], BIG[:2]):
            raise CdrError("not CDR: unknown encapsulation header")
        self.data = memoryview(data)
        self.e = "<" if data[1] == 1 else ">"
        self.o = 4

    def align(self, k: int) -> None:
        self.o += -(self.o - 4) % k

    def unpack(self, fmt: str, size: int, align: int):
        self.align(align)
        if self.o + size > len(self.data):
            raise CdrError("truncated JointTrajectory")
        out = struct.unpack_from(self.e + fmt, self.data, self.o)
        self.o += size
        return out

    def u32(self) -> int:
        return self.unpack("I", 4, 4)[0]

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.o + n > len(self.data):
            raise CdrError("truncated or malformed string")
        raw = bytes(self.data[self.o : self.o + n - 1])
        self.o += n
        try:
            return raw.decode()
        except UnicodeDecodeError:
            raise CdrError("a string is not UTF-8") from None

    def count(self, what: str) -> int:
        n = self.u32()
        if n > len(self.data) - self.o:  # every element takes at least a byte: a corrupt count
            raise CdrError(f"{what} count {n} exceeds the message")
        return n

    def doubles(self) -> np.ndarray:
        n = self.u32()
        if n:
            self.align(8)
        if self.o + 8 * n > len(self.data):
            raise CdrError("truncated float64 array")
        out = np.frombuffer(self.data, dtype=self.e + "f8", count=n, offset=self.o)
        self.o += 8 * n
        return out


def _uniform(data: bytes, at: int, n_points: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(offsets, positions) when every point has the same positions and nothing else, else None."""
    n = struct.unpack_from("<I", data, at)[0]
    d0 = _point_dtype(n, at - 4)
    d1 = _point_dtype(n, at - 4 + d0.itemsize)
    if at + d0.itemsize + d1.itemsize * (n_points - 1) > len(data):  # (a middleware may pad the end)
        return None
    pts = [np.frombuffer(data, dtype=d0, count=1, offset=at)]
    pts.append(np.frombuffer(data, dtype=d1, count=n_points - 1, offset=at + d0.itemsize))
    for p in pts:
        if np.any(p["n_pos"] != n) or p["n_vel"].any() or p["n_acc"].any() or p["n_eff"].any():
            return None
    offsets = np.concatenate([p["sec"] + 1e-9 * p["nanosec"] for p in pts])
    if n == 0:
        return offsets, np.zeros((n_points, 0))
    return offsets, np.concatenate([p["pos"] for p in pts]).astype(float)


def decode(data: bytes) -> Trajectory:
    """The header, joint names and points of a JointTrajectory's CDR bytes; raises CdrError."""
    r = _Reader(data)
    sec, nanosec = r.unpack("iI", 8, 4)
    frame_id = r.string()
    names = [r.string() for _ in range(r.count("joint name"))]
    n_points = r.count("point")
    if n_points and r.e == "<":
        fast = _uniform(data, r.o, n_points)
        if fast is not None:
            return Trajectory(sec + 1e-9 * nanosec, frame_id, names, *fast)
    offsets = np.empty(n_points)
    positions = []
    for k in range(n_points):
        positions.append(r.doubles())
        for _ in range(3):  # velocities, accelerations, effort
            r.doubles()
        s, ns = r.unpack("iI", 8, 4)
        offsets[k] = s + 1e-9 * ns
    if len({len(p) for p in positions}) <= 1:  # same length everywhere: one array
        positions = np.array(positions, dtype=float).reshape(n_points, -1 if n_points else 0)
    return Trajectory(sec + 1e-9 * nanosec, frame_id, names, offsets, positions)
