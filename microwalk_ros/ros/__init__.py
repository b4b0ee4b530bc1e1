"""The ROS 2 shells: simulator, square-wave driver, MCAP recorder and player (``bringup`` starts them).

The nodes import rclpy; the command parsing (:mod:`.commands`) and the trajectory CDR codec
(:mod:`.trajectory_cdr`) do not. Names are imported on first use, so that importing the
command parser does not need ROS.
"""

from __future__ import annotations

import importlib

_HOMES = {
    "SimulatorNode": "simulator_node",
    "DriverNode": "driver_node",
    "RecorderNode": "recorder_node",
    "PlayerNode": "player_node",
    "CommandError": "commands",
    "Limits": "commands",
    "check_square": "commands",
    "parse_square": "commands",
    "parse_segments": "commands",
    "parse_voltage": "commands",
}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = importlib.import_module(f".{_HOMES[name]}", __name__)
    return getattr(module, name)
