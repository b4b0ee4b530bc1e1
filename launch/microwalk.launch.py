"""Full ROS 2 installs: simulator, driver and recorder (ros2 launch microwalk_ros microwalk.launch.py)."""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    robot = LaunchConfiguration("robot")
    frequency = LaunchConfiguration("frequency")
    amplitude = LaunchConfiguration("amplitude")
    return LaunchDescription(
        [
            DeclareLaunchArgument("robot", default_value="proto_80mm"),
            DeclareLaunchArgument("frequency", default_value="130.0"),
            DeclareLaunchArgument("amplitude", default_value="30.0"),
            Node(package="microwalk_ros", executable="recorder", output="screen"),
            Node(package="microwalk_ros", executable="simulator", output="screen", parameters=[{"robot": robot}]),
            Node(
                package="microwalk_ros",
                executable="driver",
                output="screen",
                parameters=[{"frequency": frequency, "amplitude": amplitude}],
            ),
        ]
    )
