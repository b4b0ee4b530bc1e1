"""Predictions of a corrected model (``model.yaml`` from ``diagnose``) or a plain robot on conditions of one's own."""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.config import load_robot, surface
from ..studies.conditions import batch_speeds, unresolved, variants
from ..studies.experiment import Numerics, time_step
from .measurements import MeasurementError, load_conditions
from .report import CorrectedModel, load_model

PREDICT_NUMERICS = Numerics(duration_s=2.0, transient_s=0.5, fast=True)  # each drive's converged step


@dataclass
class Prediction:
    """Each condition's predicted forward speed: the mean and spread over leg variants."""

    model: CorrectedModel
    surface: str  # where a row names none
    rows: list[dict]  # the conditions file's rows as read
    mean_mm_s: np.ndarray
    std_mm_s: np.ndarray
    time_steps_s: list[float]  # the step each condition ran at

    def write_csv(self, path: Path) -> None:
        """The conditions file's columns, then ``predicted_velocity_mm_s`` and ``predicted_velocity_std_mm_s``."""
        columns = [c for c in self.rows[0] if c is not None]  # a None key holds a row's surplus fields
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(columns + ["predicted_velocity_mm_s", "predicted_velocity_std_mm_s"])
            for r, m, sd in zip(self.rows, self.mean_mm_s, self.std_mm_s, strict=True):
                w.writerow([r.get(c) or "" for c in columns] + [f"{m:.4f}", f"{sd:.4f}"])


def corrected_model(name_or_path: str | Path) -> CorrectedModel:
    """A ``model.yaml``, or a robot config name or robot YAML (then without effects, on wood)."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and path.is_file() and "microwalk-model/" in path.read_text():
        return load_model(path)
    return CorrectedModel(str(name_or_path), [], "wood")


def predict(
    model: CorrectedModel,
    conditions: str | Path,
    default_surface: str | None = None,
    mc: int = 16,
    seed: int = 0,
    num: Numerics = PREDICT_NUMERICS,
    before_simulating: Callable[[], None] | None = None,
) -> Prediction:
    """Simulate every condition of a conditions CSV on ``mc`` leg variants of the model's robot, with its effects.

    Everything is validated first (the surface, the robot, the conditions file); then
    ``before_simulating`` runs (the CLI checks its output file and loads the kernels there).
    """
    where = default_surface or model.surface
    surface(where)  # unknown: ConfigError naming the known ones
    cfg = load_robot(model.robot)
    rows, conds = load_conditions(conditions, where)
    bad = unresolved(cfg, conds, num)
    if bad:
        i, why = bad[0]
        raise MeasurementError(f"{conditions}: row {i + 1}: frequency_hz {why}")
    if before_simulating is not None:
        before_simulating()
    v = batch_speeds(cfg, conds, num, variants(cfg, mc, seed), model.effects)
    steps = [time_step(cfg, c, num) for c in conds]
    return Prediction(model, where, rows, v.mean(axis=1), v.std(axis=1, ddof=1), steps)
