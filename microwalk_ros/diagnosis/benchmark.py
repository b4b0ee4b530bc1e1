"""Blind benchmarks: measurement sets from robots with a hidden effect, diagnosed without the label.

Each set simulates one Monte Carlo variant of the robot (leg-to-leg variation) with a
hidden effect at a random strength, adds measurement noise, and writes the set in the
measurement-set format. The answers go to ``answers.json`` in the benchmark directory,
which ``diagnose`` never reads. Two kinds:

* ``same``: the hidden effects are the library's own (each built-in one, and none), the
  noise given as its true spread: how well diagnosis recovers the forms it fits.
* ``other``: the hidden effects are :mod:`.other_forms` -- the mechanisms in forms of their
  own and two the library lacks -- on sets like the paper's experiments (14 conditions, a
  spread estimated from 3-5 trials of 8-14 % noise), and four more conditions of each set
  withheld from diagnosis: the corrected model is scored on predicting them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io.config import load_robot
from ..studies.conditions import batch_speeds, variants
from ..studies.effects import BUILTIN, resolve
from ..studies.executor import DaskExecutor, LocalExecutor
from ..studies.experiment import Condition, Numerics
from . import measurements, other_forms
from .diagnose import DiagnosisSettings, diagnose

SAME_FORM_TRIALS = 3  # trials behind each same-form row: its error is their spread over sqrt(3)
# Hidden strengths: strong enough to be seen, within each effect's bounds.
STRENGTHS = {
    "chassis_mode": {"frequency_hz": (150.0, 170.0), "gain": (1.2, 2.5), "damping_ratio": (0.05, 0.12)},
    "piezo_nonlinearity": {"alpha_per_v": (-0.02, -0.012)},
    "foot_adhesion": {"pulloff_force_mn": (3.0, 8.0)},
    "ground_compliance": {"stiffness_ratio": (1.0, 3.0)},
    "uneven_loading": {"middle_height_change_um": (-150.0, -110.0)},
    "tether_drag": {"pull_per_weight": (0.014, 0.028)},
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
        std = noise_rel * np.abs(true) + 0.05  # the error of each measured mean
        measured = true + rng.standard_normal(len(true)) * std
        name = f"set{i:02d}"
        rows = measurements.speed_rows(conds, measured, std * np.sqrt(SAME_FORM_TRIALS), SAME_FORM_TRIALS)
        measurements.write(out / name, robot, "wood", "blind benchmark set (label withheld)", rows)
        answers.append({"set": name, "effect": label, "params": values})
    (out / "answers.json").write_text(json.dumps(answers, indent=2))
    return answers


OTHER_FREQUENCIES_HZ = (100.0, 110.0, 120.0, 130.0, 140.0, 150.0)
OTHER_AMPLITUDES_V = (20.0, 30.0, 40.0)
OTHER_VISIBLE = 14  # conditions a set gives diagnose; the rest of the grid is withheld
TRUTH_NUMERICS = Numerics(duration_s=2.0, transient_s=0.5)
PREDICTION_VARIANTS = 16  # leg variants the withheld conditions are predicted on


def _trials(rng: np.random.Generator, true: np.ndarray, n_trials: int, noise_rel: float) -> tuple:
    """The mean and sample spread of ``n_trials`` noisy measurements of each speed."""
    runs = true[:, None] + rng.standard_normal((len(true), n_trials)) * (noise_rel * np.abs(true) + 0.05)[:, None]
    return runs.mean(axis=1), runs.std(axis=1, ddof=1)


def generate_other_forms(out: Path, n_sets: int, seed: int, robot: str = "proto_80mm") -> list[dict]:
    """Write ``n_sets`` sets cycling through :func:`.other_forms.forms`; the answers keep the
    withheld conditions and their measurements."""
    if n_sets < 1:
        raise ValueError(f"n_sets must be >= 1, got {n_sets}")
    rng = np.random.default_rng(seed)
    cfg = load_robot(robot)
    grid = [Condition(f, v) for f in OTHER_FREQUENCIES_HZ for v in OTHER_AMPLITUDES_V]
    cycle = other_forms.forms()
    answers = []
    for i in range(n_sets):
        form = cycle[i % len(cycle)]
        values = form.draw(rng) if form is not None else {}
        effects = [(form, values)] if form is not None else []
        robot_variant = variants(cfg, 1, seed * 1000 + i)[0]
        true = batch_speeds(cfg, grid, TRUTH_NUMERICS, [robot_variant], effects)[:, 0]
        n_trials, noise_rel = int(rng.integers(3, 6)), float(rng.uniform(0.08, 0.14))
        mean, std = _trials(rng, true, n_trials, noise_rel)
        order = rng.permutation(len(grid))
        visible, withheld = np.sort(order[:OTHER_VISIBLE]), np.sort(order[OTHER_VISIBLE:])
        name = f"set{i:02d}"
        rows = measurements.speed_rows(grid, mean, std, n_trials, visible)
        measurements.write(out / name, robot, "wood", "blind benchmark set (label withheld)", rows)
        answers.append(
            {
                "set": name,
                "effect": form.name if form is not None else "none",
                "expected": form.expected if form is not None else "none",
                "params": values,
                "noise_rel": noise_rel,
                "n_trials": n_trials,
                "withheld": [
                    {
                        "frequency_hz": grid[k].frequency_hz,
                        "amplitude_v": grid[k].amplitude_v,
                        "velocity_mm_s": float(mean[k]),
                    }
                    for k in withheld
                ],
            }
        )
    (out / "answers.json").write_text(json.dumps(answers, indent=2))
    return answers


def withheld_shrink(answer: dict, report: dict, robot: str = "proto_80mm") -> dict:
    """How much closer the corrected model comes than the nominal one to the withheld measurements.

    Both predict on the same leg variants (the mean over them); a verdict without effects
    predicts as the nominal model (shrink 0).
    """
    cfg = load_robot(robot)
    conds = [Condition(w["frequency_hz"], w["amplitude_v"]) for w in answer["withheld"]]
    measured = np.array([w["velocity_mm_s"] for w in answer["withheld"]])
    robots = variants(cfg, PREDICTION_VARIANTS, 0)
    nominal = batch_speeds(cfg, conds, TRUTH_NUMERICS, robots).mean(axis=1)
    parts = [(resolve(e["name"]), e["params"]) for e in report["verdict"].get("effects", [])]
    corrected = batch_speeds(cfg, conds, TRUTH_NUMERICS, robots, parts).mean(axis=1) if parts else nominal
    before = float(np.sqrt(np.mean((measured - nominal) ** 2)))
    after = float(np.sqrt(np.mean((measured - corrected) ** 2)))
    return {"rmse_nominal_mm_s": before, "rmse_corrected_mm_s": after, "shrink": 1 - after / before if before else 0.0}


def score_other_forms(answers: list[dict], reports: dict[str, dict]) -> dict:
    """Share right (the library's effect of the mechanism, ``unexplained`` outside it, ``none``
    without an effect), withheld-condition shrink over the sets whose mechanism the library
    holds, false alarms."""
    right, shrinks, false_alarms, n_none = 0, [], 0, 0
    per_set = []
    for a in answers:
        rep = reports[a["set"]]
        said = rep["verdict"]["effect"]
        ok = said == a["expected"]
        right += ok
        w = withheld_shrink(a, rep)
        if a["expected"] == "none":
            n_none += 1
            false_alarms += said != "none"
        elif a["expected"] != other_forms.UNEXPLAINED:
            shrinks.append(w["shrink"])
        per_set.append(
            {
                "set": a["set"],
                "truth": a["effect"],
                "expected": a["expected"],
                "verdict": said,
                "right": ok,
                "withheld_shrink": w["shrink"],
                "heldout_shrink": rep["verdict"]["heldout_shrink"],
                "gap_p_value": rep["gap"]["p_value"],
                "seconds": rep["seconds"],
            }
        )
    return {
        "kind": "other",
        "sets": len(answers),
        "right": right / len(answers),
        "median_withheld_shrink": float(np.median(shrinks)) if shrinks else 0.0,
        "false_alarms": false_alarms,
        "sets_without_effect": n_none,
        "max_seconds_per_set": max(p["seconds"] for p in per_set),
        "per_set": per_set,
    }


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
        "kind": "same",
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
    kind: str = "same",
) -> dict:
    """Generate the sets (``kind``: ``same`` or ``other``, see the module), diagnose each on
    ``runner`` (default: in this process), and score the verdicts.

    The sets are independent: on a Dask cluster they are diagnosed side by side (each
    diagnosis runs its batches on its worker's cores), and the reports are the ones an
    in-process run writes, number for number. Not on forked local processes: generating the
    sets starts numba's thread pool, which a forked child cannot use.
    """
    if kind not in ("same", "other"):
        raise ValueError(f"benchmark kind must be 'same' or 'other', got {kind!r}")
    out.mkdir(parents=True, exist_ok=True)
    if kind == "same":
        answers = generate(out, n_sets, seed, n_conditions, labels=labels)
    else:
        answers = generate_other_forms(out, n_sets, seed)
    settings = settings or DiagnosisSettings()
    runner = runner or LocalExecutor(1)
    jobs = [(str(out / a["set"]), settings) for a in answers]
    reports = {}
    for a, report in zip(answers, runner.imap(_diagnose_set, jobs), strict=True):
        if progress:
            progress(f"{a['set']}: {report['verdict']['effect']} ({report['seconds']:.0f} s)")
        reports[a["set"]] = report
        (out / a["set"] / "report.json").write_text(json.dumps(report, indent=2))
    result = score(answers, reports) if kind == "same" else score_other_forms(answers, reports)
    (out / "score.json").write_text(json.dumps(result, indent=2))
    return result
