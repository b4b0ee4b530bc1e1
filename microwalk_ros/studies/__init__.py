"""Experiments on the model: conditions, sweeps, data sheets and the unmodelled-effect library."""

from .conditions import batch_speeds, compile_kernels, experiment, simulate, variants
from .datasheet import Datasheet, datasheet
from .effects import BUILTIN, Effect, parse_effect, resolve
from .executor import DaskExecutor, LocalExecutor, choose_executor
from .experiment import Condition, Experiment, Numerics
from .run_plot import plot_run
from .sensitivity import run_sensitivity

__all__ = [
    "BUILTIN",
    "Condition",
    "DaskExecutor",
    "Datasheet",
    "Effect",
    "Experiment",
    "LocalExecutor",
    "Numerics",
    "batch_speeds",
    "compile_kernels",
    "datasheet",
    "choose_executor",
    "experiment",
    "parse_effect",
    "plot_run",
    "resolve",
    "run_sensitivity",
    "simulate",
    "variants",
]
