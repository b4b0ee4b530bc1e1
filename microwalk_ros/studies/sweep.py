"""Parameter sweeps with Monte Carlo leg variation, on all cores (the paper's Figs. 9-13)."""

from __future__ import annotations

import csv
import itertools
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from ..io.config import RobotConfig, surface
from .conditions import summary_of, variants
from .executor import DaskExecutor, LocalExecutor
from .experiment import Condition, Numerics, label, short_label

CATEGORICAL = ("surface", "gait")  # swept by name: V1,V2,... (Fig. 10's wood against metal)
SWEEPABLE = ("frequency", "amplitude", "payload_ratio", "offset", "duty", "cof", "cor", "vertical_over_forward")
SWEEPABLE += CATEGORICAL
_FIELD = {
    "vertical_over_forward": "vertical_over_forward",
    "surface": "surface",
    "gait": "gait",
    "frequency": "frequency_hz",
    "amplitude": "amplitude_v",
    "offset": "offset_v",
    "payload_ratio": "payload_ratio",
    "duty": "duty",
    "cof": "cof",
    "cor": "cor",
}
SCALAR_SUMMARIES = (
    "forward_velocity_mm_s",
    "vertical_velocity_mm_s",
    "heading_change_rad",
    "airborne_fraction",
    "body_z_first_peak_hz",
    "max_penetration_um",
)
LEG_SUMMARIES = ("foot_z_amplitude_um", "contact_duty", "impacts_per_cycle")
MAX_VALUES = 100_000  # values of one swept variable (a range's step too small is named, not allocated)
MAX_CONDITIONS = 1_000_000  # conditions of one sweep: days of simulation, but checked in seconds


def parse_range(spec: str) -> tuple[str, np.ndarray | list[str]]:
    """``name=start:stop:step`` (stop included) or ``name=v1,v2,...`` -> (name, values).

    ``surface`` and ``gait`` take names (``surface=wood,metal,lab.yaml:rubber``), each checked now.
    """
    if "=" not in spec:
        raise ValueError(
            f"--vary {spec!r}: expected NAME=START:STOP:STEP or NAME=V1,V2,...; NAME one of {', '.join(SWEEPABLE)}"
        )
    name, rng = spec.split("=", 1)
    name = name.strip()
    if name not in SWEEPABLE:
        raise ValueError(f"--vary {spec!r}: unknown variable {name!r}; allowed: {', '.join(SWEEPABLE)}")
    if name in CATEGORICAL:
        names = [v.strip() for v in rng.split(",") if v.strip()]
        if not names:
            raise ValueError(f"--vary {spec!r}: give {name} names as V1,V2,...")
        if name == "surface":  # (a gait is checked by the Condition it makes)
            for value in names:
                surface(value)  # ConfigError naming the known ones
        return name, names
    ranged = ":" in rng
    try:
        numbers = [float(p) for p in rng.split(":" if ranged else ",")]
        if not np.isfinite(numbers).all() or (ranged and len(numbers) != 3):
            raise ValueError
        if ranged:
            start, stop, step = numbers
            if not (step > 0 and stop >= start):
                raise ValueError
    except ValueError:
        raise ValueError(
            f"--vary {spec!r}: range must be START:STOP:STEP with STEP > 0 and STOP >= START, or a comma list, "
            "of finite numbers"
        ) from None
    if not ranged:
        return name, np.array(numbers)
    count = math.floor((stop - start) / step + 0.5) + 1  # before allocating them
    if count > MAX_VALUES:
        raise ValueError(f"--vary {spec!r}: {count:.3g} values; a sweep takes at most {MAX_VALUES} a variable")
    return name, np.arange(start, stop + 0.5 * step, step)


@dataclass(frozen=True)
class SweepRow:
    condition: Condition
    stats: dict[str, tuple[float, float]]  # summary -> (mean, std) over the variants


def grid(base: Condition, ranges: list[tuple[str, np.ndarray]]) -> list[Condition]:
    names = [n for n, _ in ranges]
    if len(set(names)) != len(names):
        raise ValueError(f"--vary names a variable twice: {names}")
    total = math.prod(len(vals) for _, vals in ranges)
    if total > MAX_CONDITIONS:
        raise ValueError(f"--vary makes {total:.3g} conditions; a sweep takes at most {MAX_CONDITIONS}")
    out = []
    for combo in itertools.product(*[vals for _, vals in ranges]):
        values = {_FIELD[n]: v if n in CATEGORICAL else float(v) for n, v in zip(names, combo, strict=True)}
        out.append(replace(base, **values))
    return out


def point(cond: Condition, names: list[str]) -> str:
    """Where ``cond`` lies on a sweep over ``names``: ``amplitude=45, surface=wood``."""
    values = [getattr(cond, _FIELD[n]) for n in names]
    return ", ".join(f"{n}={v if isinstance(v, str) else format(v, 'g')}" for n, v in zip(names, values, strict=True))


def _one(job):
    """One run's summary dict: ``(cfg, condition, numerics, robot, effects[, cache])``."""
    cfg, cond, num, robot, effects, *rest = job
    return summary_of(cfg, cond, num, robot, effects, cache=bool(rest and rest[0]))


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C; ``rows`` holds the conditions whose every variant had finished."""

    def __init__(self, rows: list[SweepRow], total: int) -> None:
        super().__init__(f"interrupted after {len(rows)} of {total} conditions")
        self.rows, self.total = rows, total


def run_sweep(
    cfg: RobotConfig,
    conditions: list[Condition],
    num: Numerics,
    n_mc: int,
    seed: int,
    workers: int | None = None,
    progress: bool = True,
    effects=(),
    runner: LocalExecutor | DaskExecutor | None = None,
    cache: bool = False,
) -> list[SweepRow]:
    """Simulate every condition on every Monte Carlo variant; mean and std per condition.

    The same variants (same seed) are used for every condition, as one set of fabricated
    robots would be measured under every condition. The runs go to ``runner`` (default:
    ``workers`` local processes; see :mod:`.executor`). Ctrl-C raises
    :class:`SweepInterrupted` with the conditions finished so far, so that a long sweep
    keeps what it has done. With ``cache`` a run the result cache holds is not simulated again.
    """
    robots = variants(cfg, n_mc, seed)
    jobs = [(cfg, c, num, r, list(effects), cache) for c in conditions for r in robots]
    runner = runner or LocalExecutor(workers)
    results: list[dict] = []
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: the local workers may be forked

        bar = tqdm(total=len(jobs), desc="sweep", unit="run")
    try:
        for r in runner.imap(_one, jobs):  # in job order
            results.append(r)
            if bar:
                bar.update()
    except KeyboardInterrupt:
        per = len(robots)
        raise SweepInterrupted(_rows(conditions[: len(results) // per], results, per), len(conditions)) from None
    finally:
        if bar:
            bar.close()
    return _rows(conditions, results, len(robots))


def _rows(conditions: list[Condition], results: list[dict], per: int) -> list[SweepRow]:
    """Mean and spread over each condition's ``per`` variants (``results`` in job order)."""
    rows = []
    for i, cond in enumerate(conditions):
        chunk = results[i * per : (i + 1) * per]
        stats = {}
        for key in SCALAR_SUMMARIES:
            vals = np.array([c[key] for c in chunk], dtype=float)
            stats[key] = (float(np.nanmean(vals)), float(np.nanstd(vals)))
        for key in LEG_SUMMARIES:
            vals = np.array([np.mean(c[key]) for c in chunk], dtype=float)
            stats[f"mean_{key}"] = (float(np.mean(vals)), float(np.std(vals)))
        rows.append(SweepRow(cond, stats))
    return rows


def write_csv(rows: list[SweepRow], path: Path) -> None:
    cond_fields = [f.name for f in fields(Condition)]
    stat_keys = list(rows[0].stats) if rows else []
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cond_fields + [f"{k}_{s}" for k in stat_keys for s in ("mean", "std")])
        for row in rows:
            vals = [getattr(row.condition, f) for f in cond_fields]
            w.writerow(["" if v is None else v for v in vals] + [x for k in stat_keys for x in row.stats[k]])


def plot(rows: list[SweepRow], varied: list[str], path: Path, title: str) -> None:
    """Forward speed against the first varied variable, one line (or marker set, by name) per value of the others."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_name = _FIELD[varied[0]]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    groups: dict = {}
    for row in rows:
        key = tuple((v, getattr(row.condition, _FIELD[v])) for v in varied[1:])
        groups.setdefault(key, []).append(row)
    for key, rs in groups.items():
        xs = [getattr(r.condition, x_name) for r in rs]
        m = [r.stats["forward_velocity_mm_s"][0] for r in rs]
        s = [r.stats["forward_velocity_mm_s"][1] for r in rs]
        name = ", ".join(short_label(_FIELD[k], v) for k, v in key) or "simulation"
        style = "none" if varied[0] in CATEGORICAL else "-"  # names on the axis: no line between them
        ax.errorbar(xs, m, yerr=s, marker="o", ms=3, capsize=3, ls=style, label=name)
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.set_xlabel(label(x_name))
    ax.set_ylabel("average forward velocity (mm/s)")
    ax.set_title(title)
    ax.legend(fontsize=8, title="error bars: +-1 SD over leg variants", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
