"""The simulator's topics and the conversion of simulation samples to ROS messages.

Frames follow REP 103: ``odom`` (world, x along the robot's initial heading, z up) and
``base_link`` (x forward, y left, z up). The model uses the paper's axes (x right,
y forward, z up); the conversion happens here and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from ..core import kernel
from ..core.simulation import Trajectory
from ..core.summary import footfall_gap_s, footfalls
from ..io.bag import Qos

NAMESPACE = "/microwalk"
# depth 1000: a reliable writer drops what its history no longer holds, so a reader stalled
# longer than the depth's worth of messages (100: 0.07 s at 1.5 kHz, a VM stall) lost some
SENSOR_QOS = Qos(reliability="reliable", durability="volatile", depth=1000)
LATCHED_QOS = Qos(reliability="reliable", durability="transient_local", depth=1)


@dataclass(frozen=True)
class Topic:
    name: str
    type_name: str
    qos: Qos
    doc: str


def message_class(type_name: str):
    """The Python class of an installed message type ``pkg/msg/Name``."""
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def leg_names(n_legs: int) -> list[str]:
    return [f"leg{j + 1}" for j in range(n_legs)]


def simulator_topics(n_legs: int) -> list[Topic]:
    """Every topic the simulator publishes, with its type, QoS and meaning."""
    ns = NAMESPACE
    topics = [
        # reliable, as the player's own clock: every subscriber matches it (a best-effort one, as
        # rclcpp's time source, too), and a recorder stalled for a moment still gets every tick
        Topic("/clock", "rosgraph_msgs/msg/Clock", Qos(depth=100), "simulated time"),
        Topic(f"{ns}/odom", "nav_msgs/msg/Odometry", SENSOR_QOS, "body pose in odom and twist in base_link"),
        Topic(f"{ns}/pose", "geometry_msgs/msg/PoseStamped", SENSOR_QOS, "body pose in odom"),
        Topic(f"{ns}/twist", "geometry_msgs/msg/TwistStamped", SENSOR_QOS, "body twist in base_link"),
        Topic(
            f"{ns}/feet/state",
            "sensor_msgs/msg/JointState",
            SENSOR_QOS,
            "per foot: legN_y (forward) and legN_z (vertical) displacement and velocity relative to the "
            "body, effort = contact impulse since the previous message (N s); legN_contact position 1/0",
        ),
        Topic(
            f"{ns}/contacts",
            "geometry_msgs/msg/Vector3Stamped",
            Qos(depth=1000),
            "one message per foot impact: frame_id = foot, "
            "vector = (normal velocity before, normal impulse, tangential impulse)",
        ),
        Topic(
            f"{ns}/markers",
            "visualization_msgs/msg/MarkerArray",
            Qos(depth=100),
            "body, legs and feet for RViz/Foxglove",
        ),
    ]
    for leg in leg_names(n_legs):
        topics.append(
            Topic(
                f"{ns}/feet/{leg}/twist",
                "geometry_msgs/msg/TwistStamped",
                SENSOR_QOS,
                f"{leg} foot velocity relative to ground, in base_link",
            )
        )
    return topics


NS_PER_S = 1_000_000_000


def split_seconds(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of ``t`` seconds, rounded to the nanosecond, with ``0 <= nanosec < 1e9``.

    Rounding the whole count of nanoseconds first matters: simulated time accumulates
    float steps, so ``t`` is often a hair below a whole second (1.9999999999), whose
    fraction alone rounds to 1e9 ns; wrapping that to 0 without carrying it turned 2 s
    into 1 s, a clock that jumped back a second.
    """
    sec, nanosec = divmod(int(round(t * NS_PER_S)), NS_PER_S)
    return sec, nanosec


def stamp(t: float) -> Time:
    """builtin_interfaces/Time of ``t`` seconds."""
    sec, nanosec = split_seconds(t)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time of a whole count of nanoseconds (a bag's log times), exactly.

    A float of seconds since the epoch resolves only about 0.2 us: bag times replayed
    through :func:`stamp` moved by up to that much.
    """
    sec, nanosec = divmod(int(t_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def duration(t: float) -> Duration:
    """builtin_interfaces/Duration of ``t`` seconds."""
    sec, nanosec = split_seconds(t)
    return Duration(sec=sec, nanosec=nanosec)


def seconds(time_or_duration) -> float:
    """Seconds of a builtin_interfaces Time or Duration (the inverse of :func:`stamp`)."""
    return time_or_duration.sec + 1e-9 * time_or_duration.nanosec


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the ZYX Euler angles, REP 103 axes."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


class SampleConverter:
    """Turns one trajectory sample into the simulator's messages."""

    def __init__(self, n_legs: int, stand_height_m: float, foot_position_m: np.ndarray) -> None:
        self.n_legs = n_legs
        self.legs = leg_names(n_legs)
        self.stand_height_m = stand_height_m
        self.foot_position_m = foot_position_m
        self.joint_names = [f"{leg}_{axis}" for leg in self.legs for axis in ("y", "z")]
        self.joint_names += [f"{leg}_contact" for leg in self.legs]
        self._zeros = np.zeros(n_legs)
        self._odom = Odometry()
        self._odom.header.frame_id = "odom"
        self._odom.child_frame_id = "base_link"
        self._pose = PoseStamped()
        self._pose.header.frame_id = "odom"
        self._twist = TwistStamped()
        self._twist.header.frame_id = "base_link"
        self._joints = JointState()
        self._joints.header.frame_id = "base_link"
        self._joints.name = self.joint_names
        self._foot_twists = []
        for leg in self.legs:
            ts = TwistStamped()
            ts.header.frame_id = f"{leg}_foot"
            self._foot_twists.append(ts)

    def body(self, t: float, pose: np.ndarray, twist: np.ndarray, path: np.ndarray):
        """Odometry, PoseStamped and TwistStamped of the body (paper axes -> REP 103).

        The three messages are reused from call to call (building ROS messages in Python
        costs more than stepping the model); publish them before the next call.
        """
        h = stamp(t)
        roll, pitch = pose[3], -pose[2]  # paper pitch is nose-up about +x (right)
        q = quaternion(roll, pitch, float(path[kernel.P_HEADING]))
        odom = self._odom
        odom.header.stamp = h
        p = odom.pose.pose
        p.position.x, p.position.y = float(path[kernel.P_X]), float(path[kernel.P_Y])
        p.position.z = float(self.stand_height_m + pose[1])
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
        tw = odom.twist.twist
        tw.linear.x, tw.linear.z = float(twist[0]), float(twist[1])
        tw.angular.x, tw.angular.y, tw.angular.z = float(twist[3]), float(-twist[2]), float(twist[4])
        self._pose.header.stamp = h
        self._pose.pose = p
        self._twist.header.stamp = h
        self._twist.twist = tw
        return odom, self._pose, self._twist

    def feet(self, t: float, feet: np.ndarray, contact: np.ndarray, impulse: np.ndarray) -> JointState:
        """JointState of all feet (reused from call to call)."""
        js = self._joints
        js.header.stamp = stamp(t)
        rel = feet[:, [kernel.F_Y_REL, kernel.F_Z_REL]].ravel()
        vel = feet[:, [kernel.F_VY_REL, kernel.F_VZ_REL]].ravel()
        eff = impulse[:, ::-1].ravel()  # (tangential, normal) to match (y, z)
        js.position = np.concatenate([rel, contact.astype(float)]).tolist()
        js.velocity = np.concatenate([vel, self._zeros]).tolist()
        js.effort = np.concatenate([eff, self._zeros]).tolist()
        return js

    def foot_twists(self, t: float, feet: np.ndarray) -> list[TwistStamped]:
        """One TwistStamped per foot: velocity relative to ground, in base_link."""
        h = stamp(t)
        for j, ts in enumerate(self._foot_twists):
            ts.header.stamp = h
            ts.twist.linear.x = float(feet[j, kernel.F_VY_GROUND])
            ts.twist.linear.z = float(feet[j, kernel.F_VZ_GROUND])
        return self._foot_twists

    def contact_event(self, event: np.ndarray) -> Vector3Stamped:
        msg = Vector3Stamped()
        msg.header.stamp = stamp(float(event[0]))
        msg.header.frame_id = f"{self.legs[int(event[1])]}_foot"
        msg.vector.x, msg.vector.y, msg.vector.z = float(event[2]), float(event[3]), float(event[4])
        return msg

    def markers(self, t: float, feet: np.ndarray, contact: np.ndarray) -> MarkerArray:
        """Body box and one sphere per foot (red when in contact), in base_link."""
        arr = MarkerArray()
        body = Marker()
        body.header.stamp = stamp(t)
        body.header.frame_id = "base_link"
        body.ns, body.id, body.type, body.action = "body", 0, Marker.CUBE, Marker.ADD
        span = np.ptp(self.foot_position_m, axis=0)
        body.scale.x, body.scale.y, body.scale.z = (
            float(max(span[1], 1e-3)),
            float(max(0.3 * span[0], 1e-3)),
            float(0.2 * self.stand_height_m + 1e-4),
        )
        body.color.r = body.color.g = body.color.b = 0.6
        body.color.a = 1.0
        body.pose.orientation.w = 1.0
        arr.markers.append(body)
        for j in range(self.n_legs):
            m = Marker()
            m.header = body.header
            m.ns, m.id, m.type, m.action = "feet", j, Marker.SPHERE, Marker.ADD
            x_lat, y_fwd, z = self.foot_position_m[j]
            m.pose.position.x = float(y_fwd + feet[j, kernel.F_Y_REL])
            m.pose.position.y = float(-x_lat)
            m.pose.position.z = float(z + feet[j, kernel.F_Z_REL])
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = float(0.1 * self.stand_height_m + 1e-4)
            m.color.a = 1.0
            m.color.r, m.color.g = (1.0, 0.2) if contact[j] else (0.2, 0.8)
            arr.markers.append(m)
        return arr


def clock(t: float) -> Clock:
    return Clock(clock=stamp(t))


def write_trajectory_bag(
    bag,
    traj: Trajectory,
    converter: SampleConverter,
    drive_frequency_hz: float,
    marker_rate_hz: float = 30.0,
    start_ns: int = 0,
) -> dict[str, int]:
    """Write a whole trajectory into an open :class:`~microwalk_ros.io.bag.BagWriter`."""
    from rclpy.serialization import serialize_message

    topics = simulator_topics(converter.n_legs)
    for tp in topics:
        bag.add_topic(tp.name, tp.type_name, tp.qos)
    ns = NAMESPACE
    next_marker = 0.0
    ev_i = 0
    events = traj.events
    if len(events):
        events = events[footfalls(events, footfall_gap_s(drive_frequency_hz))]
    for i in range(len(traj.t)):
        t = float(traj.t[i])
        tn = start_ns + int(round(t * 1e9))
        while ev_i < len(events) and events[ev_i, 0] <= t:
            bag.write(f"{ns}/contacts", serialize_message(converter.contact_event(events[ev_i])), tn)
            ev_i += 1
        bag.write("/clock", serialize_message(clock(t)), tn)
        odom, ps, ts = converter.body(t, traj.body_pose[i], traj.body_twist[i], traj.path[i])
        bag.write(f"{ns}/odom", serialize_message(odom), tn)
        bag.write(f"{ns}/pose", serialize_message(ps), tn)
        bag.write(f"{ns}/twist", serialize_message(ts), tn)
        bag.write(
            f"{ns}/feet/state", serialize_message(converter.feet(t, traj.feet[i], traj.contact[i], traj.impulse[i])), tn
        )
        for leg, tw in zip(converter.legs, converter.foot_twists(t, traj.feet[i]), strict=True):
            bag.write(f"{ns}/feet/{leg}/twist", serialize_message(tw), tn)
        if t >= next_marker:
            bag.write(f"{ns}/markers", serialize_message(converter.markers(t, traj.feet[i], traj.contact[i])), tn)
            next_marker = t + 1.0 / marker_rate_hz
    return bag.counts
