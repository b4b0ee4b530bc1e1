"""rosbag2 bags in MCAP storage, written without rosbag2 (not installable here).

A bag is a directory with ``metadata.yaml`` (rosbag2 version 9, as Jazzy writes it) and
one ``.mcap`` file: profile ``ros2``, ``ros2msg`` schemas assembled from the installed
``.msg`` definitions, CDR messages, chunks with message and chunk indexes, and the
``rosbag2`` metadata record. Messages arrive already serialised (CDR bytes), so a
recorder never deserialises. A bag whose writer died keeps every complete chunk;
:func:`repair` rewrites it into a readable bag.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Footer, Message, RecordBuilder, Schema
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


RESERVE_BYTES = 1 << 20  # kept free beside a bag being written, for closing it on a full disk
RESERVE_NAME = ".microwalk-reserve"


class BagError(RuntimeError):
    """A bag cannot be read or written; the message says which file and why."""


class _YamlDumper(yaml.SafeDumper):
    """YAML as rosbag2 writes it: no anchors or aliases for repeated values."""

    def ignore_aliases(self, data) -> bool:
        return True


def dump_yaml(data) -> str:
    return yaml.dump(data, Dumper=_YamlDumper, sort_keys=False, default_flow_style=False)


class _GuardedFile:
    """A file that never keeps half a write: a failed write is cut off where it began.

    The MCAP writer flushes whole records at a time, so the file always ends on a record
    boundary, and a bag whose disk filled up can still be closed readable.
    """

    def __init__(self, fh) -> None:
        self._fh = fh
        self._pos = fh.tell()
        self.error: OSError | None = None

    def write(self, data) -> int:
        if self.error is not None:
            raise self.error
        view = memoryview(data)
        start = self._pos
        try:
            done = 0
            while done < len(view):
                done += self._fh.write(view[done:])
        except OSError as exc:
            self.error = exc
            self._fh.truncate(start)
            self._fh.seek(start)
            raise
        self._pos = start + len(view)
        return len(view)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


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
        if self.path.exists() and not self.path.is_dir():
            raise BagError(f"{self.path}: exists and is a file; a bag is a directory")
        if self.path.exists() and any(self.path.iterdir()):
            raise BagError(f"{self.path}: bag directory exists and is not empty")
        self.file_name = f"{self.path.name}_0.mcap"
        created = not self.path.exists()
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            with open(self.path / RESERVE_NAME, "wb") as reserve:
                reserve.write(b"\0" * RESERVE_BYTES)
                reserve.flush()
                os.fsync(reserve.fileno())
            self._raw = open(self.path / self.file_name, "wb", buffering=0)
        except OSError as exc:  # nothing of the bag left behind: the directory as it was
            for leftover in (self.path / RESERVE_NAME, self.path / self.file_name):
                with contextlib.suppress(OSError):  # (no such file, or no directory to hold it)
                    leftover.unlink()
            if created:
                with contextlib.suppress(OSError):
                    self.path.rmdir()
            raise BagError(f"{self.path}: cannot create the bag ({exc.strerror or exc})") from None
        self._fh = _GuardedFile(self._raw)
        self.error: OSError | None = None  # the write error that ended recording, if any
        self.offered: dict[str, int] = {}  # messages given to write() per topic, written or not
        comp = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}[
            self.compression
        ]
        self._mcap = Writer(self._fh, chunk_size=self.chunk_size, compression=comp)
        self._guard(lambda: self._mcap.start(profile="ros2", library=f"microwalk_ros (rosbag2 {ROS_DISTRO} format)"))
        self.start_ns: int | None = None
        self.end_ns = 0
        self._sequence = 0
        self.closed = False

    def _guard(self, write) -> bool:
        """Run a write of the MCAP writer; a failure ends recording (kept in ``error``)."""
        if self.error is not None:
            return False
        try:
            write()
            return True
        except OSError as exc:
            self.error = exc
            return False

    def add_topic(self, name: str, type_name: str, qos: Qos | None = None) -> None:
        if name in self._topics:
            return
        definition = message_definition(type_name).encode()  # an uninstalled type: BagError, nothing written
        digest = type_hash(type_name)
        qos = qos or Qos()
        if type_name not in self._schemas:
            ids: list[int] = []
            if not self._guard(
                lambda: ids.append(self._mcap.register_schema(name=type_name, encoding="ros2msg", data=definition))
            ):
                self._topics[name] = _Topic(name, type_name, qos, -1)
                return
            self._schemas[type_name] = ids[0]
        ids = []
        self._guard(
            lambda: ids.append(
                self._mcap.register_channel(
                    topic=name,
                    message_encoding="cdr",
                    schema_id=self._schemas[type_name],
                    metadata={"offered_qos_profiles": dump_yaml([qos.as_dict()]), "topic_type_hash": digest},
                )
            )
        )
        self._topics[name] = _Topic(name, type_name, qos, ids[0] if ids else -1)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialised message received at ``log_time_ns``."""
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f"topic {topic!r} was not added to the bag")
        self.offered[topic] = self.offered.get(topic, 0) + 1
        if self.error is not None or t.channel_id < 0:
            return  # recording ended on a write error: counted as lost at close
        ok = self._guard(
            lambda: self._mcap.add_message(
                t.channel_id,
                log_time=log_time_ns,
                data=data,
                publish_time=publish_time_ns if publish_time_ns is not None else log_time_ns,
                sequence=self._sequence,
            )
        )
        if not ok:
            return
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

    @property
    def lost(self) -> dict[str, int]:
        """Messages given to :meth:`write` that are not in the bag (after a write error), per topic."""
        return {
            n: self.offered.get(n, 0) - t.count for n, t in self._topics.items() if self.offered.get(n, 0) > t.count
        }

    def close(self) -> None:
        """Finish the MCAP summary and write ``metadata.yaml``; idempotent.

        After a write error (a full disk) the bag is still closed readable: the file ends
        after its last complete record, with a footer and no summary, ``metadata.yaml``
        counts what the file holds, and :attr:`lost` what did not reach it.
        """
        if self.closed:
            return
        self.closed = True
        if self.error is None:
            meta = self.metadata()
            serialized = dump_yaml(meta["rosbag2_bagfile_information"])
            self._guard(
                lambda: self._mcap.add_metadata(
                    "rosbag2", {"serialized_metadata": serialized, "ROS_DISTRO": ROS_DISTRO}
                )
            )
            self._guard(self._mcap.finish)
        _remove(self.path / RESERVE_NAME)  # room for the ending and metadata.yaml on a full disk
        if self.error is not None:
            self._end_without_summary()
        self._raw.close()
        try:
            (self.path / "metadata.yaml").write_text(dump_yaml(self.metadata()))
        except OSError as exc:
            raise BagError(f"{self.path}: cannot write metadata.yaml ({exc.strerror or exc})") from None

    def _end_without_summary(self) -> None:
        """End the data where the last complete record ends: data end, footer, magic."""
        pos = self._fh.tell()
        self._raw.truncate(pos)
        self._raw.seek(pos)
        rb = RecordBuilder()
        DataEnd(0).write(rb)
        Footer(0, 0, 0).write(rb)
        try:
            self._raw.write(rb.end() + b"\x89MCAP0\r\n")
        except OSError:
            return  # no room even now: readable by `microwalk bag repair`
        # what the file holds, per topic: the messages of its complete chunks
        by_channel = {t.channel_id: t for t in self._topics.values()}
        for t in self._topics.values():
            t.count = 0
        self.start_ns, self.end_ns = None, 0
        with open(self.path / self.file_name, "rb") as fh:
            try:
                for record in StreamReader(fh, skip_magic=False).records:
                    if isinstance(record, Message) and record.channel_id in by_channel:
                        by_channel[record.channel_id].count += 1
                        lt = record.log_time
                        self.start_ns = lt if self.start_ns is None else min(self.start_ns, lt)
                        self.end_ns = max(self.end_ns, lt)
            except Exception:  # noqa: BLE001 - counted up to the first unreadable record
                pass

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass


MCAP_MAGIC = b"\x89MCAP0\r\n"


def mcap_file(bag: Path) -> Path:
    """The first data file of a bag (a directory or an ``.mcap`` file)."""
    return bag_files(bag)[0]


def read_metadata(bag: Path) -> dict | None:
    """``metadata.yaml``'s ``rosbag2_bagfile_information`` of a bag directory (None: it has none)."""
    meta = Path(bag) / "metadata.yaml"
    if not meta.is_file():
        return None
    try:
        data = yaml.safe_load(meta.read_text())
        return data["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError, OSError) as exc:
        raise BagError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__}: {exc})") from None


def bag_files(bag: Path) -> list[Path]:
    """Every data file of a bag in order: those ``metadata.yaml`` lists, else every ``.mcap``."""
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    if not bag.exists():
        raise BagError(f"{bag}: no such bag (a rosbag2 directory or an .mcap file)")
    meta = read_metadata(bag)
    if meta is not None and meta.get("relative_file_paths"):
        files = [bag / Path(f).name for f in meta["relative_file_paths"]]
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{bag}: metadata.yaml lists {', '.join(missing)}, which the bag directory lacks")
        return files
    files = sorted(bag.glob("*.mcap"), key=_split_index)
    if not files:
        raise BagError(f"{bag}: no .mcap file in the bag directory")
    return files


def _split_index(path: Path) -> tuple:
    """``name_10.mcap`` after ``name_9.mcap``, as rosbag2 numbers split files."""
    m = re.search(r"_(\d+)\.mcap$", path.name)
    return (path.name[: m.start()] if m else path.name, int(m.group(1)) if m else -1)


def _unreadable(path: Path, exc: Exception, bag: Path) -> BagError:
    """A reader's failure as a BagError that says what is wrong with the file and what to do."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            starts_well = fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC
            fh.seek(max(0, size - len(MCAP_MAGIC)))
            ends_well = fh.read() == MCAP_MAGIC
    except OSError:
        starts_well = ends_well = True
    name = type(exc).__name__
    if not starts_well:
        return BagError(f"{path}: not a readable MCAP file (it does not begin with the MCAP magic bytes)")
    if "CRC" in name or "crc" in str(exc).lower():
        return BagError(f"{path}: corrupt data: {exc} (a chunk's checksum does not match; the file was damaged)")
    if not ends_well:
        return BagError(
            f"{path}: truncated (it does not end with the MCAP footer: its recorder was killed, or the copy is "
            f"incomplete); run 'microwalk bag repair {bag}' to keep every complete chunk"
        )
    return BagError(f"{path}: not a readable MCAP file ({name}: {exc})")


def _file_messages(path: Path, bag: Path, topics: set[str] | None):
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            header = reader.get_header()
            if header.profile != "ros2":
                raise BagError(f"{path}: MCAP profile is {header.profile!r}, not 'ros2'")
            for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                yield message.log_time, channel.topic, schema.name if schema else "", message.data
    except BagError:
        raise
    except Exception as exc:  # noqa: BLE001 - mcap raises many kinds on corrupt input
        raise _unreadable(path, exc, bag) from None


def read_messages(bag: Path, topics=None):
    """Yield ``(topic, type_name, log_time_ns, cdr_bytes)`` in log-time order over every file of
    the bag; chunk checksums are checked; errors are BagError naming the file."""
    import heapq

    wanted = set(topics) if topics else None
    streams = [_file_messages(f, Path(bag), wanted) for f in bag_files(bag)]
    for t, topic, type_name, data in heapq.merge(*streams, key=lambda m: m[0]):
        yield topic, type_name, t, data


@dataclass
class TopicInfo:
    name: str
    type: str
    count: int
    serialization_format: str
    qos: list[dict]


@dataclass
class BagInfo:
    """What ``ros2 bag info`` shows of a bag, read from its files (not from metadata.yaml)."""

    files: list[Path]
    size_bytes: int
    start_ns: int
    end_ns: int
    topics: list[TopicInfo]
    storage: str = "mcap"

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9


def info(bag: Path) -> BagInfo:
    """Files, size, time span and per-topic type, count, format and offered QoS of a bag."""
    files = bag_files(bag)
    topics: dict[str, TopicInfo] = {}
    start, end = None, 0
    for path in files:
        try:
            with open(path, "rb") as fh:
                summary = make_reader(fh).get_summary()
        except Exception as exc:  # noqa: BLE001
            raise _unreadable(path, exc, Path(bag)) from None
        if summary is None or summary.statistics is None:  # no summary: count by reading through
            for topic, type_name, t, _ in _plain(_file_messages(path, Path(bag), None)):
                ti = topics.setdefault(topic, TopicInfo(topic, type_name, 0, "cdr", []))
                ti.count += 1
                start, end = (t if start is None else min(start, t)), max(end, t)
            continue
        stats = summary.statistics
        if stats.message_count:
            start = stats.message_start_time if start is None else min(start, stats.message_start_time)
            end = max(end, stats.message_end_time)
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            ti = topics.setdefault(
                ch.topic, TopicInfo(ch.topic, schema.name if schema else "", 0, ch.message_encoding, [])
            )
            ti.count += stats.channel_message_counts.get(cid, 0)
            if not ti.qos:
                try:
                    ti.qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "")) or []
                except yaml.YAMLError:
                    ti.qos = []
    return BagInfo(
        files, sum(f.stat().st_size for f in files), start or 0, end, sorted(topics.values(), key=lambda t: t.name)
    )


def _plain(stream):
    for t, topic, type_name, data in stream:
        yield topic, type_name, t, data


def offered_qos(bag: Path) -> dict[str, Qos]:
    """The QoS each topic's publishers offered when it was recorded (rosbag2's offered_qos_profiles)."""
    return {t.name: _qos_of(t.qos) for t in info(bag).topics}


def _qos_of(profiles) -> Qos:
    """The first of rosbag2's offered_qos_profiles as a :class:`Qos` (the default if unreadable)."""
    try:
        prof = profiles[0]
        return Qos(
            prof.get("reliability", "reliable"),
            prof.get("durability", "volatile"),
            prof.get("history", "keep_last"),
            int(prof.get("depth", 10)),
        )
    except (AttributeError, IndexError, KeyError, TypeError, ValueError):
        return Qos()


def metadata_disagreements(bag: Path) -> list[str]:
    """Where ``metadata.yaml`` and the bag's files disagree (empty: they agree, or it is a lone file)."""
    bag = Path(bag)
    if bag.is_file():
        return []
    meta = read_metadata(bag)
    if meta is None:
        return [f"{bag} has no metadata.yaml: its .mcap files are read as they are"]
    found = info(bag)
    out = []
    listed = {}
    for entry in meta.get("topics_with_message_count") or []:
        try:
            listed[entry["topic_metadata"]["name"]] = (entry["topic_metadata"].get("type"), int(entry["message_count"]))
        except (KeyError, TypeError, ValueError):
            out.append("metadata.yaml: a topics_with_message_count entry is malformed")
    for t in found.topics:
        if t.name not in listed:
            out.append(f"{t.name}: in the files ({t.count} messages) but not in metadata.yaml")
            continue
        type_name, count = listed.pop(t.name)
        if count != t.count:
            out.append(f"{t.name}: metadata.yaml says {count} messages, the files hold {t.count}")
        if type_name and type_name != t.type:
            out.append(f"{t.name}: metadata.yaml says type {type_name}, the files {t.type}")
    for name, (_, count) in listed.items():
        if count:
            out.append(f"{name}: metadata.yaml says {count} messages, the files hold none")
    total = meta.get("message_count")
    if isinstance(total, int) and total != found.message_count:
        out.append(f"metadata.yaml says {total} messages in all, the files hold {found.message_count}")
    return out


def repair(bag: Path, out: Path | None = None) -> dict[str, int]:
    """Rewrite a bag whose writer died into a complete bag; returns messages kept per topic.

    Reads the MCAP file as a stream up to the first damaged record (everything in complete
    chunks survives) and writes a new bag at ``out`` (default: replaces the original).
    """
    src = mcap_file(bag)
    if Path(bag).is_file() and out is None:  # a lone .mcap file: a bag directory beside it
        out = Path(bag).with_suffix("")
        if out.exists():
            raise BagError(f"{bag}: give --out; {out} exists already")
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
        try:
            profiles = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "")) or []
        except yaml.YAMLError:
            profiles = []
        writer.add_topic(ch.topic, schema.name, _qos_of(profiles))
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


def step_dividing(time_step_s: float, sample_rate_hz: float) -> float:
    """The longest step at most ``time_step_s`` that divides the bag's sample period exactly."""
    period = 1.0 / sample_rate_hz
    return period / math.ceil(period / time_step_s * (1 - 1e-9))


def bag_sampling(sample_rate_hz: float, time_step_s: float, drive_frequency_hz: float) -> tuple[int, int]:
    """How a run records for a bag: every ``every`` steps, the bag taking every ``decimate``-th sample.

    The bag's rate sits exactly on the time-step grid, and the run's own samples (for its
    summary) number at least 20 a drive period. Returns ``(every, decimate)``.
    """
    bag_every = max(1, round(1.0 / (sample_rate_hz * time_step_s)))
    need = math.ceil(20 * drive_frequency_hz * bag_every * time_step_s)
    decimate = next((d for d in range(max(1, need), bag_every + 1) if bag_every % d == 0), bag_every)
    return bag_every // decimate, decimate
