"""Experiments on the model: conditions, sweeps, data sheets, the unmodelled-effect library,
the paper's checks, identification and the paper's figures."""

from .conditions import batch_speeds, compile_kernels, experiment, simulate, variants
from .datasheet import Datasheet, datasheet
from .effects import BUILTIN, Effect, parse_effect, resolve
from .executor import DaskExecutor, LocalExecutor, choose_executor
from .experiment import Condition, Experiment, Numerics
from .facts import CHECKS, Check, Outcome, evaluate
from .figures import make_figures
from .identify import Identification, Parameter, identify
from .run_plot import plot_run
from .sensitivity import run_sensitivity

__all__ = [
    "BUILTIN",
    "CHECKS",
    "Check",
    "Condition",
    "DaskExecutor",
    "Datasheet",
    "Effect",
    "Experiment",
    "Identification",
    "LocalExecutor",
    "Numerics",
    "Outcome",
    "Parameter",
    "batch_speeds",
    "compile_kernels",
    "datasheet",
    "evaluate",
    "choose_executor",
    "experiment",
    "identify",
    "make_figures",
    "parse_effect",
    "plot_run",
    "resolve",
    "run_sensitivity",
    "simulate",
    "variants",
]
