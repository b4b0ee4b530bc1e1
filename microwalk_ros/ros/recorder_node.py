"""``recorder``: writes topics into a rosbag2 MCAP bag without deserialising them.

Subscriptions are raw (CDR bytes straight into the bag); QoS follows what the
publishers offer, as rosbag2 does (a latched publisher is recorded latched). Each
message is stamped with its DDS receive time (log time) and send time (publish time),
as rosbag2 does. The subscriptions live on a second node that no executor spins: a
thread takes what has arrived every few milliseconds, and DDS keeps what arrives between
takes (depth >= 1000). Through an executor every message paid for a rebuilt wait set over
all subscriptions, timers and services: most of a core at the simulator's ~4000
messages/s, taken from the two cores the simulator shares (``python bench/realtime.py``).
The bag is closed cleanly on SIGINT/SIGTERM; after a SIGKILL every complete chunk
survives and ``microwalk bag repair BAG`` makes it readable. Loss is measured against
the simulator's own published counts (``/diagnostics``) and reported at the end (exit 1).
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from datetime import datetime
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from ..io.bag import BagError, BagWriter, Qos
from . import messages
from .runtime import declare, ending_on_shutdown, qos_profile, read_at_start, report, ros_main

TAKE_PERIOD_S = 0.005  # how often the taker drains the subscriptions
RECEIVE_DEPTH = 1000  # the readers' history: what may arrive between two takes
# published by every node from its start, not part of a recording's data: no loss counted
NOT_COUNTED = ("/diagnostics", "/rosout", "/parameter_events")

DRIVER_TOPICS = [
    ("/microwalk/drive/square", "std_msgs/msg/Float64MultiArray"),
    ("/microwalk/drive/segments", "trajectory_msgs/msg/JointTrajectory"),
    ("/microwalk/drive/voltage", "sensor_msgs/msg/JointState"),
]


def default_topics(n_legs: int = 6) -> list[str]:
    return [t.name for t in messages.simulator_topics(n_legs)] + [n for n, _ in DRIVER_TOPICS] + ["/diagnostics"]


KNOWN_TYPES = dict(
    [(t.name, t.type_name) for t in messages.simulator_topics(6)]
    + DRIVER_TOPICS
    + [("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")]
)


def _unused(_msg) -> None:
    """The sink node's subscription callback: never run (messages are taken, not called back)."""


class RecorderNode(Node):
    def __init__(self, context=None, **overrides) -> None:
        super().__init__(
            "microwalk_recorder",
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        stamp = datetime.now().strftime("%Y_%m_%d-%H_%M_%S")
        declare(self, "topics", default_topics(), ParameterDescriptor(description="topics to record"))
        self.declare_parameter("output", f"microwalk_{stamp}", ParameterDescriptor(description="bag directory"))
        self.declare_parameter("chunk_size", 256 * 1024, ParameterDescriptor(description="MCAP chunk size (bytes)"))
        self.declare_parameter("discovery_period", 0.5, ParameterDescriptor(description="topic discovery period (s)"))
        read_at_start(self, ("topics", "output", "chunk_size", "discovery_period"))
        self.topics = [t for t in self.get_parameter("topics").value if t]
        if not self.topics:
            raise ValueError("topics must name at least one topic (default: the simulator's, the driver's and /clock)")
        if not int(self.get_parameter("chunk_size").value) > 0:
            raise ValueError(f"chunk_size must be > 0 bytes, got {self.get_parameter('chunk_size').value}")
        self.path = Path(self.get_parameter("output").value)
        self.bag = BagWriter(self.path, chunk_size=int(self.get_parameter("chunk_size").value))
        # the subscriptions' node: not spun, not remapped, no parameter services or rosout
        self._sink = Node(
            "microwalk_recorder_sink",
            context=context,
            use_global_arguments=False,
            enable_rosout=False,
            start_parameter_services=False,
        )
        self._bag_lock = threading.Lock()  # discovery adds topics while the taker writes
        self._taking = False
        self._taker = threading.Thread(target=self._take_loop, name="microwalk-recorder", daemon=True)
        self.subs = {}
        self.received: dict[str, int] = {}
        self.sequences: dict[str, list[int]] = {}  # per topic: first and last publication sequence number
        self.publishers_seen: dict[str, int] = {}
        self._write_error_reported = False
        self._snapshots: list[tuple[dict, dict]] = []  # (published by the simulator, received here)
        self._diag_cls = messages.message_class("diagnostic_msgs/msg/DiagnosticArray")
        self._discover()
        self.create_timer(float(self.get_parameter("discovery_period").value), self._discover)
        self.get_logger().info(f"recording to {self.path}: {', '.join(self.topics)}")

    def _offered(self, topic: str) -> Qos | None:
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return None
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        return Qos(
            "reliable" if reliable else "best_effort",
            "transient_local" if latched else "volatile",
            depth=max(i.qos_profile.depth for i in infos),
        )

    def _discover(self) -> None:
        graph = dict(self.get_topic_names_and_types())
        for topic in self.topics:
            if topic in self.subs:
                continue
            type_name = KNOWN_TYPES.get(topic) or (graph.get(topic) or [None])[0]
            offered = self._offered(topic)
            if type_name is None or offered is None:
                continue  # not published yet
            cls = messages.message_class(type_name)
            with self._bag_lock:
                self.bag.add_topic(topic, type_name, offered)  # the bag keeps the offered profile
                self.received[topic] = 0
            self.publishers_seen[topic] = len(self.get_publishers_info_by_topic(topic))
            # taken by _take_all, never called back (the sink node is not spun); DDS keeps what
            # arrives between takes, so the reader's history is deeper than what is offered
            reader = replace(offered, depth=max(RECEIVE_DEPTH, offered.depth))
            self.subs[topic] = self._sink.create_subscription(cls, topic, _unused, qos_profile(reader), raw=True)

    def start(self) -> None:
        self._taking = True
        self._taker.start()

    def _take_loop(self) -> None:
        while self._taking:
            try:
                with ending_on_shutdown(self.context):
                    self._take_all()
            except Exception as exc:  # noqa: BLE001 - a failed take must not end the recording
                self.get_logger().error(f"taking messages failed: {exc}", throttle_duration_sec=1.0)
            time.sleep(TAKE_PERIOD_S)

    def _take_all(self) -> None:
        """Write every message that has arrived on any subscription."""
        for topic, sub in list(self.subs.items()):
            try:
                with sub.handle:
                    while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                        self._record(topic, *taken)
            except InvalidHandle:  # destroyed while shutting down
                continue

    def _record(self, topic: str, data: bytes, info: dict) -> None:
        received = info.get("received_timestamp") or time.time_ns()
        with self._bag_lock:
            if self.bag.closed:
                return
            self.bag.write(topic, data, received, info.get("source_timestamp") or received)
        if self.bag.error is not None and not self._write_error_reported:
            self._write_error_reported = True
            self.get_logger().error(
                f"writing {self.path} failed ({self.bag.error.strerror or self.bag.error}): recording stopped; "
                "the bag is closed readable at the end, with what it could not write counted"
            )
        self.received[topic] += 1
        seq = info.get("publication_sequence_number")
        if seq:
            span = self.sequences.setdefault(topic, [seq, seq])
            span[0], span[1] = min(span[0], seq), max(span[1], seq)
        if topic == "/diagnostics":
            from rclpy.serialization import deserialize_message

            msg = deserialize_message(data, self._diag_cls)
            for st in msg.status:
                if st.name == "microwalk_simulator":
                    published = {
                        kv.key[len("published") :]: int(kv.value) for kv in st.values if kv.key.startswith("published/")
                    }
                    self._snapshots.append((published, dict(self.received)))

    def sequence_losses(self) -> dict[str, int]:
        """Messages each publisher sent that did not arrive, from its first message on.

        DDS numbers every message of a publisher from 1, so on a topic with one publisher
        the last number received, less the messages received, were lost (or published
        before the recorder subscribed). On a latched topic the count starts at the first
        message received (a late subscriber is sent only the history). Topics with several
        publishers, whose numbers interleave, are left to :meth:`losses`.
        """
        out = {}
        for topic in self._numbered():
            first, last = self.sequences[topic]
            start = first if self.bag._topics[topic].qos.durability == "transient_local" else 1
            missing = (last - start + 1) - self.received[topic]
            if missing > 0:
                out[topic] = missing
        return out

    def _numbered(self) -> list[str]:
        """Topics whose loss the publisher's sequence numbers count exactly (one publisher)."""
        return [t for t in self.sequences if t not in NOT_COUNTED and self.publishers_seen.get(t, 0) == 1]

    def losses(self) -> dict[str, int]:
        """Messages lost on the simulator's topics that sequence numbers do not count.

        A report's received counts are read when the report is taken, which may be before
        or after messages published just before or after it were taken (even by a
        millisecond: a message of the next tick). So between the reports 1 and k-1 the
        simulator published ``pub[k-1] - pub[1]`` messages, and all of them were taken
        between reports 0 and k: fewer is loss. This sees only losses larger than the
        two report periods of margin; topics one publisher numbers are counted exactly.
        """
        if len(self._snapshots) < 4:
            return {}
        _, recv0 = self._snapshots[0]
        pub1, _ = self._snapshots[1]
        pub2, _ = self._snapshots[-2]
        _, recv3 = self._snapshots[-1]
        exact = set(self._numbered())
        out = {}
        for t in pub2:
            if t in self.subs and t not in NOT_COUNTED and t not in exact and t in pub1:
                deficit = (pub2[t] - pub1[t]) - (recv3.get(t, 0) - recv0.get(t, 0))
                if deficit > 0:
                    out[t] = deficit
        return out

    def stop(self) -> None:
        if self.bag.closed:
            return
        self._taking = False
        if self._taker.is_alive():
            self._taker.join(timeout=5.0)
        if self.context.ok():  # what arrived since the last take (after a signal, DDS is gone)
            with ending_on_shutdown(self.context):
                self._take_all()
        close_error = None
        with self._bag_lock:
            try:
                self.bag.close()
            except BagError as exc:
                close_error = exc
        self._sink.destroy_node()
        lost = self.losses()
        for topic, n in self.sequence_losses().items():
            lost[topic] = max(lost.get(topic, 0), n)
        for topic, n in self.bag.lost.items():  # received, but not written (a write error)
            lost[topic] = lost.get(topic, 0) + n
        total = sum(self.bag.counts.values())
        report(f"recorder: {total} messages on {len(self.bag.counts)} topics -> {self.path}")
        for t, n in sorted(self.bag.counts.items()):
            report(f"recorder: {n:9d}  {t}")
        if self.bag.error is not None:
            report(f"recorder: error: writing the bag failed ({self.bag.error.strerror or self.bag.error})")
            self.exit_code = 1
        if close_error is not None:
            report(f"recorder: error: {close_error}")
            self.exit_code = 1
        if lost:
            report(f"recorder: LOST messages (published but not recorded): {lost}")
            self.exit_code = 1
        elif total == 0:
            report("recorder: error: nothing was recorded (no publisher of the topics appeared)")
            self.exit_code = 1
        else:
            report("recorder: no message lost")


def main(argv: list[str] | None = None) -> int:
    return ros_main(RecorderNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
