"""Measurement sets: what users fill from their experiments (format ``microwalk-measurements/1``).

A set is a directory with

* ``manifest.yaml``: ``format: microwalk-measurements/1``, ``robot:`` (config name or a
  path relative to the set), ``surface:`` (default for rows naming none; a shipped name,
  or ``FILE.yaml:NAME`` from a surfaces file relative to the set), ``description:``;
* ``conditions.csv``: one row per tested condition. Required columns: ``condition``
  (unique id), ``frequency_hz``, ``amplitude_v``, ``velocity_mm_s`` (measured mean forward
  speed). Optional: ``surface``, ``payload_ratio`` (1), ``offset_v`` (0), ``duty`` (0.5),
  ``gait`` (``tripod``, or ``in_phase``: every leg together), ``velocity_std_mm_s``,
  ``n_trials``, ``foot_z_amplitude_um``, ``body_z_peak_hz``, ``trace`` (path of a rosbag2
  MCAP bag of measured time series, relative to the set), ``source`` (free text: where
  the row's figures come from).

Unknown columns are kept and ignored with a warning; a malformed row fails with the
file, line and column named.
"""

from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..core.actuation import GAITS, MAX_VOLTAGE_V
from ..io.config import ConfigError, absolute_surface
from ..io.config import surface as known_surface
from ..studies.experiment import Condition

FORMAT = "microwalk-measurements/1"
REQUIRED = ("condition", "frequency_hz", "amplitude_v", "velocity_mm_s")
CONDITION_REQUIRED = ("frequency_hz", "amplitude_v")  # what a condition to simulate needs
MAX_SPEED_MM_S = 1e5  # 100 m/s: no legged microrobot walks so fast; a speed beyond it is in another unit
OPTIONAL = {
    "surface": None,
    "payload_ratio": 1.0,
    "offset_v": 0.0,
    "duty": 0.5,
    "gait": "tripod",
    "velocity_std_mm_s": None,
    "n_trials": None,
    "foot_z_amplitude_um": None,
    "body_z_peak_hz": None,
    "trace": None,
    "source": None,  # free text: where the row's figures come from (a lab book, a paper's figure)
}
NUMERIC = (
    "frequency_hz",
    "amplitude_v",
    "velocity_mm_s",
    "payload_ratio",
    "offset_v",
    "duty",
    "velocity_std_mm_s",
    "n_trials",
    "foot_z_amplitude_um",
    "body_z_peak_hz",
)


class MeasurementError(ValueError):
    """A measurement set is malformed; the message names file, line and column."""


@dataclass
class Row:
    id: str
    condition: Condition
    velocity_mm_s: float
    velocity_std_mm_s: float | None = None
    n_trials: int | None = None
    foot_z_amplitude_um: float | None = None
    body_z_peak_hz: float | None = None
    trace: Path | None = None
    source: str | None = None
    extra: dict = field(default_factory=dict)


@dataclass
class MeasurementSet:
    path: Path
    robot: str
    surface: str
    description: str
    rows: list[Row]

    def ids(self) -> list[str]:
        return [r.id for r in self.rows]


def load(path: str | Path) -> MeasurementSet:
    """Load and validate a measurement set directory."""
    path = Path(path)
    manifest = path / "manifest.yaml"
    if not manifest.exists():
        raise MeasurementError(f"{path}: not a measurement set (no manifest.yaml)")
    try:
        meta = yaml.safe_load(manifest.read_text()) or {}
    except yaml.YAMLError as exc:
        raise MeasurementError(f"{manifest}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if meta.get("format") != FORMAT:
        raise MeasurementError(f"{manifest}: format must be {FORMAT!r}, got {meta.get('format')!r}")
    robot = meta.get("robot")
    if not isinstance(robot, str) or not robot:
        raise MeasurementError(f"{manifest}: robot: a config name or a robot YAML path is required")
    if robot.endswith((".yaml", ".yml")) and not Path(robot).is_absolute():
        robot = str((path / robot).resolve())  # model.yaml names it; predict may run elsewhere
    surface = absolute_surface(str(meta.get("surface") or "wood"), path)  # a surfaces file: from the set
    try:
        known_surface(surface)
    except ConfigError as exc:
        raise MeasurementError(f"{manifest}: surface: {exc}") from None
    table = path / "conditions.csv"
    if not table.exists():
        raise MeasurementError(f"{path}: no conditions.csv")
    columns, numbered = _read_table(table, REQUIRED)
    unknown = [c for c in columns if c not in REQUIRED and c not in OPTIONAL]
    if unknown:
        warnings.warn(f"{table}: unknown column(s) kept and ignored: {', '.join(unknown)}", stacklevel=2)
    rows, seen = [], set()
    for line, raw in numbered:
        rows.append(_row(table, line, raw, surface, unknown, path))
        if rows[-1].id in seen:
            raise MeasurementError(f"{table}: line {line}: column condition: duplicate id {rows[-1].id!r}")
        seen.add(rows[-1].id)
    return MeasurementSet(path, robot, surface, str(meta.get("description", "")), rows)


def load_conditions(table: str | Path, surface: str = "wood") -> tuple[list[dict], list[Condition]]:
    """Read a CSV of conditions to simulate (``predict``): its rows as read, and their conditions.

    The condition columns are those of ``conditions.csv`` (``frequency_hz`` and
    ``amplitude_v`` required, the optional ones with the same defaults, ``surface`` falling
    back to ``surface``) and are validated the same way; every other column (a measured
    ``velocity_mm_s``, say) is kept as it is.
    """
    table = Path(table)
    if not table.is_file():
        raise MeasurementError(f"{table}: no such conditions file")
    _, numbered = _read_table(table, CONDITION_REQUIRED)
    rows, conds = [], []
    for line, raw in numbered:
        fail = _failure(table, line)
        conds.append(_condition(_numbers(raw, fail, CONDITION_REQUIRED), raw, fail, surface, table.parent))
        rows.append(raw)
    return rows, conds


def _read_table(table: Path, required: tuple[str, ...]) -> tuple[list[str], list[tuple[int, dict]]]:
    """A CSV's header and its rows numbered by file line, the required columns and at least one row checked."""
    with open(table, newline="") as fh:
        reader = csv.DictReader(fh)
        columns = list(reader.fieldnames or [])
        missing = [c for c in required if c not in columns]
        if missing:
            raise MeasurementError(f"{table}: line 1: missing required column(s) {', '.join(missing)}")
        numbered = list(enumerate(reader, start=2))
    if not numbered:
        raise MeasurementError(f"{table}: no condition rows")
    return columns, numbered


def _failure(table: Path, line: int):
    def fail(column: str, msg: str) -> MeasurementError:
        return MeasurementError(f"{table}: line {line}: column {column}: {msg}")

    return fail


def _numbers(raw: dict, fail, required: tuple[str, ...]) -> dict:
    """The numeric columns of a row (an empty optional one takes its default)."""
    values: dict = {}
    for col in NUMERIC:
        text = (raw.get(col) or "").strip()
        if not text:
            if col in required:
                raise fail(col, "required value is empty")
            values[col] = OPTIONAL.get(col)
            continue
        try:
            values[col] = float(text)
        except ValueError:
            raise fail(col, f"not a number: {text!r}") from None
        if not math.isfinite(values[col]):
            raise fail(col, f"must be finite, got {text!r}")
    return values


def _condition(values: dict, raw: dict, fail, surface: str, base: Path) -> Condition:
    """The condition a row describes, each column checked against what the model allows.

    A surface named from a surfaces file of the user's is read relative to ``base``.
    """
    if values["frequency_hz"] <= 0:
        raise fail("frequency_hz", f"must be > 0, got {values['frequency_hz']:g}")
    if values["amplitude_v"] < 0:
        raise fail("amplitude_v", f"must be >= 0, got {values['amplitude_v']:g}")
    if values["amplitude_v"] + abs(values["offset_v"]) > MAX_VOLTAGE_V:
        peak = values["amplitude_v"] + abs(values["offset_v"])
        raise fail("amplitude_v", f"amplitude_v + |offset_v| must be <= {MAX_VOLTAGE_V:g} V, got {peak:g} V")
    if values["payload_ratio"] < 1:
        raise fail("payload_ratio", f"must be >= 1 (total over robot mass), got {values['payload_ratio']:g}")
    if not 0 < values["duty"] < 1:
        raise fail("duty", f"must be in (0, 1), got {values['duty']:g}")
    gait = (raw.get("gait") or "").strip() or OPTIONAL["gait"]
    if gait not in GAITS:
        raise fail("gait", f"unknown gait {gait!r}; allowed: {', '.join(GAITS)}")
    named = absolute_surface((raw.get("surface") or "").strip(), base)
    if named:
        try:
            known_surface(named)
        except ConfigError as exc:  # names the known ones
            raise fail("surface", str(exc)) from None
    return Condition(
        values["frequency_hz"],
        values["amplitude_v"],
        named or surface,
        values["payload_ratio"],
        values["offset_v"],
        values["duty"],
        gait=gait,
    )


def _row(table: Path, line: int, raw: dict, surface: str, unknown: list[str], root: Path) -> Row:
    fail = _failure(table, line)
    values = _numbers(raw, fail, REQUIRED)
    cid = (raw.get("condition") or "").strip()
    if not cid:
        raise fail("condition", "required value is empty")
    cond = _condition(values, raw, fail, surface, root)
    if values["velocity_std_mm_s"] is not None and values["velocity_std_mm_s"] < 0:
        raise fail("velocity_std_mm_s", "must be >= 0")
    for col in ("velocity_mm_s", "velocity_std_mm_s"):
        if values[col] is not None and abs(values[col]) > MAX_SPEED_MM_S:
            raise fail(col, f"must be within {MAX_SPEED_MM_S:g} mm/s, got {values[col]:g} (in mm/s?)")
    trace = (raw.get("trace") or "").strip()
    return Row(
        id=cid,
        condition=cond,
        velocity_mm_s=values["velocity_mm_s"],
        velocity_std_mm_s=values["velocity_std_mm_s"],
        n_trials=int(values["n_trials"]) if values["n_trials"] is not None else None,
        foot_z_amplitude_um=values["foot_z_amplitude_um"],
        body_z_peak_hz=values["body_z_peak_hz"],
        trace=(root / trace) if trace else None,
        source=(raw.get("source") or "").strip() or None,
        extra={c: raw.get(c) for c in unknown},
    )


def speed_rows(conditions, speeds, trials_spread, n_trials: int, indices=None) -> list[dict]:
    """Rows of :func:`write` for mean speeds (mm/s) with their trials' spread, condition ``k`` named ``cKK``.

    ``conditions`` are :class:`~microwalk_ros.studies.experiment.Condition` objects; ``indices``
    the ones to write (default all).
    """
    return [
        {
            "condition": f"c{k:02d}",
            "frequency_hz": conditions[k].frequency_hz,
            "amplitude_v": conditions[k].amplitude_v,
            "velocity_mm_s": round(float(speeds[k]), 4),
            "velocity_std_mm_s": round(float(trials_spread[k]), 4),
            "n_trials": n_trials,
        }
        for k in (range(len(conditions)) if indices is None else indices)
    ]


def write(path: Path, robot: str, surface: str, description: str, rows: list[dict]) -> None:
    """Write a measurement set (used by the blind benchmark and the paper's own set)."""
    path.mkdir(parents=True, exist_ok=True)
    (path / "manifest.yaml").write_text(
        yaml.safe_dump(
            {"format": FORMAT, "robot": robot, "surface": surface, "description": description}, sort_keys=False
        )
    )
    cols = list(REQUIRED) + [c for c in OPTIONAL if any(c in r for r in rows)]
    with open(path / "conditions.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in cols})
