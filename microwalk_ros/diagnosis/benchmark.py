"""Blind benchmark: measurement sets from robots with a hidden effect, diagnosed without the label.

Each set simulates one Monte Carlo variant of the robot (leg-to-leg variation) with a
hidden effect drawn at random (each built-in one, and none) at a random strength within
its bounds, adds measurement noise, and writes the set in the measurement-set format. The
answers go to ``answers.json`` in the benchmark directory, which ``diagnose`` never reads.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io.config import load_robot
from ..studies.conditions import batch_speeds, variants
from ..studies.effects import BUILTIN
from ..studies.executor import DaskExecutor, LocalExecutor
from ..studies.experiment import Condition, Numerics
from . import measurements
from .diagnose import DiagnosisSettings, diagnose

# Hidden strengths: strong enough to be seen, within each effect's bounds.
STRENGTHS = {
    "chassis_mode": {"frequency_hz": (150.0, 170.0), "gain": (1.2, 2.5), "damping_ratio": (0.05, 0.12)},
    "piezo_nonlinearity": {"alpha_per_v": (-0.02, -0.012)},
    "foot_adhesion": {"pulloff_force_mn": (3.0, 8.0)},
    "ground_compliance": {"stiffness_ratio": (1.0, 3.0)},
    "uneven_loading": {"middle_height_change_um": (-150.0, -110.0)},
    "tether_drag": {"force_mn": (0.6, 1.2)},
}


def condition_grid(n: int) -> list[Condition]:
    """Frequency x voltage grids like the paper's experiments (80 mm robot)."""
    if n >= 30:
        freqs, volts = (100, 110, 120, 130, 140), (20, 25, 30, 35, 40, 45)
    else:
        freqs, volts = (100, 115, 130, 145), (20, 30, 40)
    return [Condition(float(f), float(v)) for f in freqs for v in volts]


def generate(
    out: Path,
    n_sets: int,
    seed: int,
    n_conditions: int = 30,
    robot: str = "proto_80mm",
    noise_rel: float = 0.06,
    labels: list[str] | None = None,
) -> list[dict]:
    """Write ``n_sets`` sets cycling through ``labels`` (default: every built-in effect, then none;
    a label ``"a+b"`` hides a pair)."""
    if n_sets < 1:
        raise ValueError(f"n_sets must be >= 1, got {n_sets}")
    rng = np.random.default_rng(seed)
    cfg = load_robot(robot)
    labels = labels or list(STRENGTHS) + ["none"]
    answers = []
    conds = condition_grid(n_conditions)
    num = Numerics(duration_s=2.0, transient_s=0.5)
    for i in range(n_sets):
        label = labels[i % len(labels)]
        values = {}
        effects = []
        if label != "none":  # one effect, or a pair written "a+b"
            for part in label.split("+"):
                effect = BUILTIN[part]()
                drawn = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in STRENGTHS[part].items()}
                effects.append((effect, effect.check(drawn)))
                values.update({(f"{part}.{k}" if "+" in label else k): v for k, v in drawn.items()})
        robot_variant = variants(cfg, 1, seed * 1000 + i)[0]
        true = batch_speeds(cfg, conds, num, [robot_variant], effects)[:, 0]
        std = noise_rel * np.abs(true) + 0.05
        measured = true + rng.standard_normal(len(true)) * std
        name = f"set{i:02d}"
        rows = [
            {
                "condition": f"c{k:02d}",
                "frequency_hz": c.frequency_hz,
                "amplitude_v": c.amplitude_v,
                "velocity_mm_s": round(float(m), 4),
                "velocity_std_mm_s": round(float(s), 4),
                "n_trials": 3,
            }
            for k, (c, m, s) in enumerate(zip(conds, measured, std, strict=True))
        ]
        measurements.write(out / name, robot, "wood", "blind benchmark set (label withheld)", rows)
        answers.append({"set": name, "effect": label, "params": values})
    (out / "answers.json").write_text(json.dumps(answers, indent=2))
    return answers


def score(answers: list[dict], reports: dict[str, dict]) -> dict:
    """Share named correctly, share located correctly, held-out shrink, false alarms."""
    correct, located, shrinks, false_alarms, n_none = 0, 0, [], 0, 0
    per_set = []
    for a in answers:
        rep = reports[a["set"]]
        said = rep["verdict"]["effect"]
        ok = said == a["effect"]
        correct += ok
        if a["effect"] == "none":
            n_none += 1
            false_alarms += said != "none"
        else:
            shrinks.append(rep["verdict"]["heldout_shrink"] if ok else 0.0)
            located += bool(rep["gap"]["significant"])
        per_set.append({"set": a["set"], "truth": a["effect"], "verdict": said, "seconds": rep["seconds"]})
    n_effect = len(answers) - n_none
    return {
        "sets": len(answers),
        "named_correctly": correct / len(answers),
        "gap_located": located / n_effect if n_effect else 1.0,
        "median_heldout_shrink": float(np.median(shrinks)) if shrinks else 0.0,
        "false_alarms": false_alarms,
        "sets_without_effect": n_none,
        "max_seconds_per_set": max(p["seconds"] for p in per_set),
        "per_set": per_set,
    }


def _diagnose_set(job: tuple[str, DiagnosisSettings]) -> dict:
    """One set's diagnosis, in whichever process the executor runs it."""
    path, settings = job
    return diagnose(measurements.load(Path(path)), settings=settings)


def run(
    out: Path,
    n_sets: int,
    seed: int,
    n_conditions: int = 30,
    settings: DiagnosisSettings | None = None,
    progress=None,
    labels: list[str] | None = None,
    runner: LocalExecutor | DaskExecutor | None = None,
) -> dict:
    """Generate the sets, diagnose each on ``runner`` (default: in this process), and score the verdicts.

    The sets are independent: on a Dask cluster they are diagnosed side by side (each
    diagnosis runs its batches on its worker's cores), and the reports are the ones an
    in-process run writes, number for number. Not on forked local processes: generating the
    sets starts numba's thread pool, which a forked child cannot use.
    """
    out.mkdir(parents=True, exist_ok=True)
    answers = generate(out, n_sets, seed, n_conditions, labels=labels)
    settings = settings or DiagnosisSettings()
    runner = runner or LocalExecutor(1)
    jobs = [(str(out / a["set"]), settings) for a in answers]
    reports = {}
    for a, report in zip(answers, runner.imap(_diagnose_set, jobs), strict=True):
        if progress:
            progress(f"{a['set']}: {report['verdict']['effect']} ({report['seconds']:.0f} s)")
        reports[a["set"]] = report
        (out / a["set"] / "report.json").write_text(json.dumps(report, indent=2))
    result = score(answers, reports)
    (out / "score.json").write_text(json.dumps(result, indent=2))
    return result
