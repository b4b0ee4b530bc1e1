"""rosbag2 bags in MCAP storage, written without rosbag2 (not installable here).

A bag is a directory with ``metadata.yaml`` (rosbag2 version 9, as Jazzy writes it) and
one ``.mcap`` file: profile ``ros2``, ``ros2msg`` schemas assembled from the installed
``.msg`` definitions, CDR messages, chunks with message and chunk indexes, and the
``rosbag2`` metadata record. Messages arrive already serialised (CDR bytes), so a
recorder never deserialises. A bag whose writer died keeps every complete chunk;
:func:`repair` rewrites it into a readable bag.
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

ROS_DISTRO = "jazzy"
BAG_VERSION = 9
SEPARATOR = "=" * 80 + "\n"
PRIMITIVES = {
    "bool",
    "byte",
    "char",
    "float32",
    "float64",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "string",
    "wstring",
}


class BagError(RuntimeError):
    """A bag cannot be read or written; the message says which file and why."""


def share_dirs() -> list[Path]:
    """Where installed interface packages keep their ``.msg`` files."""
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs.append(Path(sys.prefix) / "share")
    return dirs


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, kind, name = _split(type_name)
    for d in share_dirs():
        p = d / pkg / kind / f"{name}{suffix}"
        if p.exists():
            return p
    raise BagError(
        f"message type {type_name!r} is not installed (no {pkg}/{kind}/{name}{suffix} under AMENT_PREFIX_PATH)"
    )


def _split(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    raise BagError(f"message type {type_name!r} must be 'package/msg/Name'")


def _dependencies(type_name: str, text: str) -> list[str]:
    """Message types a ``.msg`` text refers to (fields of non-primitive type)."""
    pkg, _, _ = _split(type_name)
    deps = []
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2:
            continue
        ftype = re.sub(r"\[.*?\]$", "", tokens[0])
        ftype = re.sub(r"<=\d+$", "", ftype)
        if ftype in PRIMITIVES:
            continue
        full = "std_msgs/Header" if ftype == "Header" else (ftype if "/" in ftype else f"{pkg}/{ftype}")
        p, _, n = _split(full)
        deps.append(f"{p}/msg/{n}")
    return deps


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text: the type's ``.msg``, then each dependency once."""
    root = _interface_file(type_name, ".msg").read_text()
    out = [root.rstrip("\n") + "\n"]
    seen = {type_name}
    queue = _dependencies(type_name, root)
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _interface_file(dep, ".msg").read_text()
        p, _, n = _split(dep)
        out.append(SEPARATOR + f"MSG: {p}/{n}\n" + text.rstrip("\n") + "\n")
        queue.extend(_dependencies(dep, text))
    return "".join(out)


def type_hash(type_name: str) -> str:
    """RIHS01 type description hash, from the interface package's generated JSON."""
    pkg, kind, name = _split(type_name)
    data = json.loads(_interface_file(f"{pkg}/{kind}/{name}", ".json").read_text())
    full = f"{pkg}/{kind}/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return entry["hash_string"]
    raise BagError(f"no type hash for {full}")


@dataclass(frozen=True)
class Qos:
    """An offered QoS profile, in the fields rosbag2 stores."""

    reliability: str = "reliable"  # or best_effort
    durability: str = "volatile"  # or transient_local
    history: str = "keep_last"
    depth: int = 10

    def as_dict(self) -> dict:
        zero = {"sec": 0, "nsec": 0}
        infinite = {"sec": 2147483647, "nsec": 4294967295}
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": infinite,
            "lifespan": infinite,
            "liveliness": "automatic",
            "liveliness_lease_duration": infinite,
            "avoid_ros_namespace_conventions": False,
        } | ({} if self.depth else {"deadline": zero})


@dataclass
class _Topic:
    name: str
    type: str
    qos: Qos
    channel_id: int
    count: int = 0


@dataclass
class BagWriter:
    """Writes a rosbag2 MCAP bag; use as a context manager or call :meth:`close`."""

    path: Path
    chunk_size: int = 256 * 1024
    compression: str = "none"
    _topics: dict = field(default_factory=dict)
    _schemas: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.path.exists() and any(self.path.iterdir()):
            raise BagError(f"{self.path}: bag directory exists and is not empty")
        self.file_name = f"{self.path.name}_0.mcap"
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path / self.file_name, "wb")
        except OSError as exc:
            raise BagError(f"{self.path}: cannot create the bag ({exc.strerror or exc})") from None
        comp = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}[
            self.compression
        ]
        self._mcap = Writer(self._fh, chunk_size=self.chunk_size, compression=comp)
        self._mcap.start(profile="ros2", library=f"microwalk_ros bag writer (rosbag2 {ROS_DISTRO} format)")
        self.start_ns: int | None = None
        self.end_ns = 0
        self._sequence = 0
        self.closed = False

    def add_topic(self, name: str, type_name: str, qos: Qos | None = None) -> None:
        if name in self._topics:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._mcap.register_schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode()
            )
        qos = qos or Qos()
        channel = self._mcap.register_channel(
            topic=name,
            message_encoding="cdr",
            schema_id=self._schemas[type_name],
            metadata={
                "offered_qos_profiles": yaml.safe_dump([qos.as_dict()], sort_keys=False),
                "topic_type_hash": type_hash(type_name),
            },
        )
        self._topics[name] = _Topic(name, type_name, qos, channel)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialised message received at ``log_time_ns``."""
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f"topic {topic!r} was not added to the bag")
        self._mcap.add_message(
            t.channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=publish_time_ns if publish_time_ns is not None else log_time_ns,
            sequence=self._sequence,
        )
        self._sequence += 1
        t.count += 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = max(self.end_ns, log_time_ns)

    @property
    def counts(self) -> dict[str, int]:
        return {n: t.count for n, t in self._topics.items()}

    def metadata(self) -> dict:
        start = self.start_ns or 0
        duration = max(0, self.end_ns - start)
        count = sum(t.count for t in self._topics.values())
        return {
            "rosbag2_bagfile_information": {
                "version": BAG_VERSION,
                "storage_identifier": "mcap",
                "duration": {"nanoseconds": duration},
                "starting_time": {"nanoseconds_since_epoch": start},
                "message_count": count,
                "topics_with_message_count": [
                    {
                        "topic_metadata": {
                            "name": t.name,
                            "type": t.type,
                            "serialization_format": "cdr",
                            "offered_qos_profiles": [t.qos.as_dict()],
                            "type_description_hash": type_hash(t.type),
                        },
                        "message_count": t.count,
                    }
                    for t in self._topics.values()
                ],
                "compression_format": "",
                "compression_mode": "",
                "relative_file_paths": [self.file_name],
                "files": [
                    {
                        "path": self.file_name,
                        "starting_time": {"nanoseconds_since_epoch": start},
                        "duration": {"nanoseconds": duration},
                        "message_count": count,
                    }
                ],
                "custom_data": {"writer": "microwalk_ros"},
                "ros_distro": ROS_DISTRO,
            }
        }

    def close(self) -> None:
        """Finish the MCAP summary and write ``metadata.yaml``; idempotent."""
        if self.closed:
            return
        self.closed = True
        meta = self.metadata()
        self._mcap.add_metadata(
            "rosbag2", {"serialized_metadata": yaml.safe_dump(meta["rosbag2_bagfile_information"], sort_keys=False)}
        )
        self._mcap.finish()
        self._fh.close()
        (self.path / "metadata.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def mcap_file(bag: Path) -> Path:
    bag = Path(bag)
    if bag.is_file():
        return bag
    if not bag.exists():
        raise BagError(f"{bag}: no such bag (a rosbag2 directory or an .mcap file)")
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag}: no .mcap file in the bag directory")
    return files[0]


def read_messages(bag: Path):
    """Yield ``(topic, type_name, log_time_ns, cdr_bytes)`` in log-time order; errors are BagError."""
    path = mcap_file(bag)
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            header = reader.get_header()
            if header.profile != "ros2":
                raise BagError(f"{path}: MCAP profile is {header.profile!r}, not 'ros2'")
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                yield channel.topic, schema.name if schema else "", message.log_time, message.data
    except BagError:
        raise
    except Exception as exc:  # noqa: BLE001 - mcap raises many kinds on corrupt input
        raise BagError(
            f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc}); "
            f"if its recorder was killed, run 'microwalk bag repair {bag}'"
        ) from None


def repair(bag: Path, out: Path | None = None) -> dict[str, int]:
    """Rewrite a bag whose writer died into a complete bag; returns messages kept per topic.

    Reads the MCAP file as a stream up to the first damaged record (everything in complete
    chunks survives) and writes a new bag at ``out`` (default: replaces the original).
    """
    src = mcap_file(bag)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    with open(src, "rb") as fh:
        try:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except Exception:  # noqa: BLE001 - a truncated tail ends the stream
            pass
    if not channels:
        raise BagError(f"{src}: nothing recoverable (no complete channel record)")
    target = Path(out) if out else Path(str(bag).rstrip("/") + ".repaired")
    writer = BagWriter(target)
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        if schema is None:
            continue
        qos = Qos()
        try:
            prof = yaml.safe_load(ch.metadata.get("offered_qos_profiles", ""))[0]
            qos = Qos(
                prof.get("reliability", "reliable"),
                prof.get("durability", "volatile"),
                prof.get("history", "keep_last"),
                int(prof.get("depth", 10)),
            )
        except Exception:  # noqa: BLE001 - keep the default profile
            pass
        writer.add_topic(ch.topic, schema.name, qos)
    by_id = {ch.id: ch.topic for ch in channels.values() if ch.schema_id in schemas}
    for m in sorted(messages, key=lambda m: m.log_time):
        if m.channel_id in by_id:
            writer.write(by_id[m.channel_id], m.data, m.log_time, m.publish_time)
    writer.close()
    if out is None:
        import shutil

        shutil.rmtree(bag)
        target.rename(bag)
    return writer.counts
