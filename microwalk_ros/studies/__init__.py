"""Experiments on the model: conditions, sweeps, data sheets and the unmodelled-effect library."""

from .conditions import batch_speeds, compile_kernels, experiment, simulate, variants
from .datasheet import Datasheet, datasheet
from .effects import BUILTIN, Effect, parse_effect, resolve
from .experiment import Condition, Experiment, Numerics
from .run_plot import plot_run

__all__ = [
    "BUILTIN",
    "Condition",
    "Datasheet",
    "Effect",
    "Experiment",
    "Numerics",
    "batch_speeds",
    "compile_kernels",
    "datasheet",
    "experiment",
    "parse_effect",
    "plot_run",
    "resolve",
    "simulate",
    "variants",
]
