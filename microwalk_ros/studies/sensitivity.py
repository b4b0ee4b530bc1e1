"""Global sensitivity: Sobol indices of a robot's summaries over chosen parameter ranges.

The paper varies one parameter at a time (Fig. 13: friction, restitution). A designer
asks which parameters matter and how they interact: Sobol's first-order index S1 is the
share of a summary's variance one parameter explains alone, the total index ST its share
with every interaction it takes part in. SALib draws the Saltelli samples (a scrambled
Sobol sequence, ``N (D + 2)`` runs for ``D`` parameters) and estimates both with bootstrap
confidence intervals; the runs go to an executor (:mod:`.executor`), here or on a cluster.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..core.actuation import MAX_VOLTAGE_V
from ..core.robot import RobotParams
from ..io.config import RobotConfig
from .executor import DaskExecutor, LocalExecutor
from .experiment import Condition, Numerics
from .sweep import SCALAR_SUMMARIES, _one


@dataclass(frozen=True)
class Parameter:
    """A quantity a study varies: what it means, its unit, and what it changes."""

    meaning: str
    unit: str
    on: str  # "robot" (a scale of the robot's own values) or "condition" (the drive or ground's value)


PARAMETERS = {
    "stiffness": Parameter("every leg mode's stiffness, relative to the robot's", "1", "robot"),
    "damping": Parameter("every leg mode's damping, relative to the robot's", "1", "robot"),
    "gain": Parameter("every leg's actuator gain, relative to the robot's", "1", "robot"),
    "clearance": Parameter("every foot's fabrication clearance, relative to the robot's", "1", "robot"),
    "drag": Parameter("air drag coefficient c_d (Eq. 12)", "kg/m", "robot"),
    "cof": Parameter("coefficient of friction", "1", "condition"),
    "cor": Parameter("coefficient of restitution", "1", "condition"),
    "frequency": Parameter("drive frequency", "Hz", "condition"),
    "amplitude": Parameter("drive amplitude", "V", "condition"),
    "payload_ratio": Parameter("total mass over robot mass", "1", "condition"),
}
# without --param: about twice the prototypes' leg spreads, and friction and restitution around Table 4's
DEFAULT_RANGES = {
    "stiffness": (0.9, 1.1),
    "damping": (0.8, 1.2),
    "gain": (0.8, 1.2),
    "cof": (0.1, 0.6),
    "cor": (0.3, 0.9),
}
MAX_SCALE = 100.0  # a scale of the robot's own values beyond this is another robot, not a sensitivity
# (air drag: 1 kg/m is 7700 times the 30 mm robot's c_d, enough to hold any of these robots still)
CEILINGS = {
    "amplitude": MAX_VOLTAGE_V,
    "payload_ratio": 100.0,
    "drag": 1.0,
}  # (a frequency is checked against the step)
_CONDITION_FIELD = {
    "cof": "cof",
    "cor": "cor",
    "frequency": "frequency_hz",
    "amplitude": "amplitude_v",
    "payload_ratio": "payload_ratio",
}


def parse_parameter(spec: str) -> tuple[str, tuple[float, float]]:
    """``NAME=LOW:HIGH`` -> (name, (low, high)); the name one of :data:`PARAMETERS`."""
    name, _, rng = spec.partition("=")
    name = name.strip()
    if name not in PARAMETERS:
        raise ValueError(f"--param {spec!r}: unknown parameter {name!r}; allowed: {', '.join(PARAMETERS)}")
    try:
        low, high = (float(x) for x in rng.split(":"))
    except ValueError:
        raise ValueError(f"--param {spec!r}: expected {name}=LOW:HIGH") from None
    if not (math.isfinite(low) and math.isfinite(high) and high > low):
        raise ValueError(f"--param {spec!r}: LOW and HIGH must be finite with HIGH > LOW")
    floor, strict = {"frequency": (0.0, True), "payload_ratio": (1.0, False), "stiffness": (0.0, True)}.get(
        name, (0.0, False)
    )
    if low < floor or (strict and low == floor):
        raise ValueError(f"--param {spec!r}: {name} must be {'>' if strict else '>='} {floor:g}")
    ceiling = CEILINGS.get(name, MAX_SCALE if PARAMETERS[name].unit == "1" and PARAMETERS[name].on == "robot" else None)
    if ceiling is not None and high > ceiling:
        raise ValueError(f"--param {spec!r}: {name} must be <= {ceiling:g} ({PARAMETERS[name].meaning})")
    if name == "cor" and high > 1.0:
        raise ValueError(f"--param {spec!r}: a coefficient of restitution lies in [0, 1]")
    return name, (low, high)


def apply(robot: RobotParams, cond: Condition, values: dict[str, float]) -> tuple[RobotParams, Condition]:
    """The robot and condition with one sample's parameter values."""
    n = robot.n_legs
    robot = robot.with_legs(
        stiffness_scale=np.full(n, values.get("stiffness", 1.0)),
        damping_scale=np.full(n, values.get("damping", 1.0)),
        gain_scale=np.full(n, values.get("gain", 1.0)),
    )
    if "clearance" in values:
        robot = replace(robot, foot_clearance_m=robot.foot_clearance_m * values["clearance"])
    if "drag" in values:
        robot = replace(robot, drag_coefficient_kg_m=values["drag"])
    changes = {_CONDITION_FIELD[k]: v for k, v in values.items() if k in _CONDITION_FIELD}
    return robot, replace(cond, **changes)


@dataclass(frozen=True)
class Indices:
    """One summary's Sobol indices per parameter, with 95 % confidence half-widths."""

    output: str
    parameters: list[str]
    s1: np.ndarray
    s1_conf: np.ndarray
    st: np.ndarray
    st_conf: np.ndarray


@dataclass(frozen=True)
class Study:
    parameters: list[str]
    bounds: list[tuple[float, float]]
    samples: np.ndarray  # (runs, parameters)
    outputs: dict[str, np.ndarray]  # summary -> (runs,)
    indices: list[Indices]  # the summaries that vary


def run_sensitivity(
    cfg: RobotConfig,
    base: Condition,
    num: Numerics,
    ranges: dict[str, tuple[float, float]],
    n_base: int = 64,
    seed: int = 0,
    runner: LocalExecutor | DaskExecutor | None = None,
    effects=(),
    progress: bool = True,
    cache: bool = False,
) -> Study:
    """Sobol indices of every scalar summary over ``ranges``, from ``n_base`` (a power of 2) base samples."""
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import sobol as sobol_sample

    if n_base < 2 or n_base & (n_base - 1):
        raise ValueError(f"--samples must be a power of 2 (>= 2), got {n_base}")
    if not ranges:
        raise ValueError("give at least one --param NAME=LOW:HIGH")
    names = list(ranges)
    problem = {"num_vars": len(names), "names": names, "bounds": [list(ranges[n]) for n in names]}
    samples = sobol_sample.sample(problem, n_base, calc_second_order=False, scramble=True, seed=seed)
    jobs = []
    for row in samples:
        robot, cond = apply(cfg.params, base, dict(zip(names, (float(v) for v in row), strict=True)))
        jobs.append((cfg, cond, num, robot, list(effects), cache))
    runner = runner or LocalExecutor()
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: the local workers may be forked

        bar = tqdm(total=len(jobs), desc="sensitivity", unit="run")
    results = []
    try:
        for r in runner.imap(_one, jobs):
            results.append(r)
            if bar:
                bar.update()
    finally:
        if bar:
            bar.close()
    outputs = {k: np.array([r[k] for r in results], dtype=float) for k in SCALAR_SUMMARIES}
    indices = []
    for key, y in outputs.items():
        if not np.all(np.isfinite(y)) or np.ptp(y) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
            continue  # constant (or undefined) over the samples: no variance to share
        res = sobol_analyze.analyze(problem, y, calc_second_order=False, seed=seed)
        indices.append(
            Indices(key, names, *(np.asarray(res[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")))
        )
    return Study(names, [ranges[n] for n in names], samples, outputs, indices)


def write_csv(study: Study, out: Path) -> None:
    """``sensitivity.csv`` (indices) and ``samples.csv`` (every run's parameters and summaries)."""
    with open(out / "sensitivity.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["output", "parameter", "low", "high", "S1", "S1_conf95", "ST", "ST_conf95"])
        for ind in study.indices:
            for k, name in enumerate(ind.parameters):
                low, high = study.bounds[k]
                w.writerow([ind.output, name, low, high, ind.s1[k], ind.s1_conf[k], ind.st[k], ind.st_conf[k]])
    with open(out / "samples.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(study.parameters + list(study.outputs))
        for i, row in enumerate(study.samples):
            w.writerow([*row, *(study.outputs[k][i] for k in study.outputs)])


def plot(study: Study, path: Path, title: str, output: str = "forward_velocity_mm_s") -> None:
    """Bars of S1 and ST per parameter for ``output``, with their 95 % confidence intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ind = next((i for i in study.indices if i.output == output), None)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    if ind is None:
        ax.text(0.5, 0.5, f"{output} did not vary over the samples", ha="center", va="center")
    else:
        x = np.arange(len(ind.parameters))
        ax.bar(x - 0.2, ind.s1, 0.4, yerr=ind.s1_conf, capsize=3, label="first order S1 (alone)")
        ax.bar(x + 0.2, ind.st, 0.4, yerr=ind.st_conf, capsize=3, label="total ST (with interactions)")
        ax.set_xticks(x, ind.parameters)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.legend(fontsize=8, title="error bars: 95 % confidence (bootstrap)", title_fontsize=7)
    ax.set_xlabel("parameter (ranges in sensitivity.csv)")
    ax.set_ylabel(f"Sobol index: share of the variance of {output.removesuffix('_mm_s').replace('_', ' ')}")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
