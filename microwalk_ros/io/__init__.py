"""Configs (robot and surfaces YAML, units, validation) and rosbag2 MCAP bags."""

from .bag import BagError, BagInfo, BagWriter, Qos, info, read_messages, repair
from .config import ConfigError, RobotConfig, load_robot, robot_names, surface

__all__ = [
    "BagError",
    "BagInfo",
    "BagWriter",
    "ConfigError",
    "Qos",
    "RobotConfig",
    "info",
    "load_robot",
    "read_messages",
    "repair",
    "robot_names",
    "surface",
]
