"""The model: numpy and numba only, no ROS. Constant description, mutable state, one step."""

from . import kernel
from .actuation import SampledWave, SineWave, SquareWave, square_gait, tripod
from .laminate import Laminate
from .robot import Model, RobotParams, RunParams, Surface, assemble
from .simulation import Simulation, Trajectory
from .summary import Summary, summarize

__all__ = [
    "Laminate",
    "Model",
    "RobotParams",
    "RunParams",
    "SampledWave",
    "Simulation",
    "SineWave",
    "SquareWave",
    "Summary",
    "Surface",
    "Trajectory",
    "assemble",
    "kernel",
    "square_gait",
    "summarize",
    "tripod",
]
