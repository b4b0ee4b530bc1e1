"""The player replays a bag as it was recorded: its QoS, every file, one clock."""

from __future__ import annotations

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from microwalk_ros.io.bag import BagWriter, Qos
from microwalk_ros.ros.player_node import PlayerNode


@pytest.fixture
def recorded(tmp_path):
    """A bag with a latched drive, a best-effort /clock and a reliable topic."""
    path = tmp_path / "bag"
    with BagWriter(path) as w:
        w.add_topic(
            "/microwalk/drive/square", "std_msgs/msg/Float64MultiArray", Qos("reliable", "transient_local", depth=1)
        )
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock", Qos("best_effort", "volatile", depth=1))
        w.add_topic("/other", "std_msgs/msg/Float64MultiArray", Qos("reliable", "volatile", depth=7))
        for k in range(20):
            t = 1_000_000 * (k + 1)
            c = Clock()
            c.clock.nanosec = t
            w.write("/clock", serialize_message(c), t)
            w.write("/other", serialize_message(Float64MultiArray(data=[float(k)])), t)
        w.write("/microwalk/drive/square", serialize_message(Float64MultiArray(data=[1.0])), 2_000_000)
    return path


def test_replayed_topics_keep_their_recorded_qos(recorded, context):
    player = PlayerNode(context=context, bag=str(recorded))
    try:
        latched = player.pubs["/microwalk/drive/square"].qos_profile
        assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 1
        clock = player.pubs["/clock"].qos_profile
        assert clock.reliability == ReliabilityPolicy.BEST_EFFORT
        assert player.pubs["/other"].qos_profile.depth == 7
    finally:
        player.destroy_node()


def test_the_player_never_publishes_two_clocks(recorded, context):
    player = PlayerNode(context=context, bag=str(recorded), clock=True)
    try:
        assert "/clock" not in player.pubs, "the bag's /clock would interleave with the player's"
        assert player.clock_pub is not None
        assert all(topic != "/clock" for topic, *_ in player.messages)
    finally:
        player.destroy_node()
    with pytest.raises(ValueError, match="would mix"):
        PlayerNode(context=context, bag=str(recorded), clock=True, topics=["/clock"])


def test_settings_read_at_start_are_refused_at_run_time_not_ignored(recorded, context, tmp_path):
    """``ros2 param set /microwalk_player rate 2`` was accepted and changed nothing."""
    from rclpy.parameter import Parameter

    from microwalk_ros.ros.recorder_node import RecorderNode

    player = PlayerNode(context=context, bag=str(recorded))
    recorder = RecorderNode(context=context, output=str(tmp_path / "rec"), topics=["/other"])
    try:
        for node, name, value in ((player, "rate", 2.0), (player, "loop", True), (recorder, "output", "elsewhere")):
            res = node.set_parameters([Parameter(name, value=value)])[0]
            assert not res.successful and f"{name}: read when the node starts" in res.reason, res.reason
        assert player.rate == 1.0 and player.get_parameter("rate").value == 1.0
    finally:
        player.destroy_node()
        recorder.stop()
        recorder.destroy_node()
