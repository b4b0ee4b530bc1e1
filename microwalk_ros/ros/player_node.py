"""``player``: replays a rosbag2 MCAP bag onto its topics with the recorded timing.

Parameters: ``bag`` (directory or .mcap), ``rate``, ``loop``, ``topics`` (empty: all),
``start_offset`` (s into the bag), ``clock`` (publish /clock from the bag's time line,
at ``clock_rate``). Service ``~/pause`` (std_srvs/SetBool) pauses and resumes. A
truncated, corrupt or unknown-format file, or a message type not installed here, ends
the node with a one-line error and exit code 2 before anything is published.
"""

from __future__ import annotations

import threading
import time

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from ..io.bag import BagError, metadata_disagreements, offered_qos, read_messages
from . import messages
from .runtime import declare, ending_on_shutdown, qos_profile, read_at_start, report, ros_main


class PlayerNode(Node):
    def __init__(self, context=None, **overrides) -> None:
        super().__init__(
            "microwalk_player",
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        settings = (
            ("bag", "", "bag directory or .mcap file"),
            ("rate", 1.0, "playback rate (> 0)"),
            ("loop", False, "start again at the end"),
            ("topics", [""], "topics to play; [''] = all"),
            ("start_offset", 0.0, "seconds into the bag to start at"),
            ("clock", False, "publish /clock from the bag's time line"),
            ("clock_rate", 100.0, "/clock rate (Hz) when clock is true"),
            ("wait_for_subscribers", 0, "before playing, wait until every played topic has this many subscribers"),
            ("wait_timeout", 30.0, "longest wait for subscribers (s)"),
        )
        for name, default, text in settings:
            declare(self, name, default, ParameterDescriptor(description=text))
        read_at_start(self, [name for name, _, _ in settings])
        self.rate = float(self.get_parameter("rate").value)
        if not self.rate > 0:
            raise ValueError(f"rate must be > 0, got {self.rate}")
        bag = str(self.get_parameter("bag").value)
        if not bag:
            raise ValueError("parameter 'bag' is required (a bag directory or .mcap file)")
        wanted = [t for t in self.get_parameter("topics").value if t]
        for problem in metadata_disagreements(bag):
            self.get_logger().warning(problem)
        self.clock = bool(self.get_parameter("clock").value)
        if self.clock and not wanted:
            wanted_clock = False  # the player's own /clock replaces the recorded one: never two clocks
        else:
            wanted_clock = "/clock" in wanted
        if self.clock and wanted_clock:
            raise ValueError("clock is true and topics names /clock: the bag's /clock and the player's would mix")
        # Read the whole bag first: a damaged file fails here, before anything is published.
        self.messages = [
            (topic, type_name, t, data)
            for topic, type_name, t, data in read_messages(bag)
            if (not wanted or topic in wanted) and not (self.clock and topic == "/clock")
        ]
        if self.clock and not wanted:
            self.get_logger().info("clock is true: the bag's own /clock is not replayed")
        if not self.messages:
            raise BagError(f"{bag}: no messages" + (f" on {', '.join(wanted)}" if wanted else ""))
        offset_s = float(self.get_parameter("start_offset").value)
        length_s = (max(m[2] for m in self.messages) - self.messages[0][2]) * 1e-9
        if not 0 <= offset_s <= length_s:
            raise ValueError(f"start_offset must be in [0, {length_s:.3f}] s (the bag's length), got {offset_s:g}")
        self.t0 = self.messages[0][2] + int(round(offset_s * 1e9))
        self.messages = [m for m in self.messages if m[2] >= self.t0]
        self.pubs = {}
        self.qos = offered_qos(bag)  # replayed as recorded: a latched topic stays latched
        for topic, type_name, _, _ in self.messages:
            if topic not in self.pubs:
                try:
                    cls = messages.message_class(type_name)
                except (ImportError, AttributeError, ValueError):
                    raise BagError(f"{bag}: message type {type_name!r} of {topic} is not installed") from None
                self.pubs[topic] = self.create_publisher(
                    cls, topic, qos_profile(self.qos.get(topic, messages.SENSOR_QOS))
                )
        # its own /clock reliable, which every subscriber matches (best effort and reliable alike)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.clock else None
        self.paused = threading.Event()
        self.played = 0
        self.create_service(SetBool, "~/pause", self._srv_pause)
        self._thread = threading.Thread(target=self._play, daemon=True)
        self.exit_code = 0

    def _srv_pause(self, request, response):
        if request.data:
            self.paused.set()
        else:
            self.paused.clear()
        response.success, response.message = True, "paused" if request.data else "playing"
        return response

    def start(self) -> None:
        self._thread.start()

    def _wait_for_subscribers(self) -> None:
        need = int(self.get_parameter("wait_for_subscribers").value)
        t_end = time.monotonic() + float(self.get_parameter("wait_timeout").value)
        while need > 0 and self.context.ok() and time.monotonic() < t_end:
            if all(p.get_subscription_count() >= need for p in self.pubs.values()):
                time.sleep(0.2)  # let the matched readers finish discovery
                return
            time.sleep(0.05)

    def _play(self) -> None:
        with ending_on_shutdown(self.context):  # a signal between our check and a publish
            self._replay()

    def _replay(self) -> None:
        self._wait_for_subscribers()
        loop = bool(self.get_parameter("loop").value)
        clock_period_ns = max(1, round(1e9 / float(self.get_parameter("clock_rate").value)))
        while self.context.ok():
            wall0 = time.monotonic()
            paused_total = 0.0
            next_clock = self.t0
            for topic, _, t, data in self.messages:
                while self.paused.is_set() and self.context.ok():
                    p0 = time.monotonic()
                    time.sleep(0.01)
                    paused_total += time.monotonic() - p0
                due = wall0 + paused_total + (t - self.t0) * 1e-9 / self.rate
                while self.clock_pub is not None and next_clock <= t:
                    self.clock_pub.publish(Clock(clock=messages.stamp_ns(next_clock)))
                    next_clock += clock_period_ns  # whole nanoseconds: bag times are exact
                delay = due - time.monotonic()
                while delay > 0 and self.context.ok():  # short sleeps: a stop is seen at once
                    time.sleep(min(delay, 0.05))
                    delay = due - time.monotonic()
                if not self.context.ok():
                    return
                self.pubs[topic].publish(data)
                self.played += 1
            if not loop:
                break
        report(f"player: {self.played} messages played")
        time.sleep(0.2)  # let the last messages leave before shutting down
        if self.context.ok():
            rclpy.try_shutdown(context=self.context)


def main(argv: list[str] | None = None) -> int:
    return ros_main(PlayerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
