"""Actuation commands: their message layout, validation, and the drive they produce.

Three topics, all from the standard message packages:

``/microwalk/drive/square`` -- std_msgs/Float64MultiArray, a waveform *description*:
    ``data`` holds, for every leg in order, ``amplitude_v, offset_v, frequency_hz, duty,
    phase`` (length 5 x legs; ``layout.dim`` optional). The phase is a fraction of a
    period referenced to simulated time zero, so every edge falls at its exact simulated
    instant however late the message arrives. It replaces the drive from the next step.

``/microwalk/drive/segments`` -- trajectory_msgs/JointTrajectory, timestamped look-ahead:
    ``joint_names`` are leg names (``leg1``...), ``header.stamp`` the simulated start
    time, and point k holds each named leg's voltage (``positions``) from
    ``stamp + time_from_start[k]`` until the next point. Points replace that leg's drive
    from their first time on. Edge timing is exact; DDS jitter only has to stay below the
    look-ahead.

``/microwalk/drive/voltage`` -- sensor_msgs/JointState: ``name`` = legs, ``position`` =
    volts, held from ``header.stamp`` (zero: from now) until the next command.

A command is accepted whole or rejected whole with a reason (NaN or infinite values,
out-of-range voltages, wrong lengths, unknown legs, non-positive or unresolvable
frequencies, timestamps in the past beyond the tolerance or beyond the horizon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.actuation import SampledWave, SquareWave, Waveform, level, resolution_error

SQUARE_FIELDS = ("amplitude_v", "offset_v", "frequency_hz", "duty", "phase")
DEFAULT_MAX_VOLTAGE_V = 200.0  # the simulator's max_voltage default; the driver and the CLI hold the same


class CommandError(ValueError):
    """A command was rejected; the message says why."""


@dataclass(frozen=True)
class Limits:
    max_voltage_v: float = DEFAULT_MAX_VOLTAGE_V
    time_step_s: float | None = 1e-5  # None: the time step is not known here (no resolution check)
    stale_tolerance_s: float = 0.05  # segments may start this far in the simulated past
    horizon_s: float = 10.0  # ... and no further ahead than this


def _finite(values, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise CommandError(f"{what}: values must be finite (got NaN or infinity)")
    return arr


def _voltages(values, limits: Limits, what: str) -> np.ndarray:
    arr = _finite(values, what)
    if np.any(np.abs(arr) > limits.max_voltage_v):
        raise CommandError(f"{what}: |voltage| must be <= {limits.max_voltage_v:g} V, got {np.abs(arr).max():g} V")
    return arr


def _leg_indices(names, leg_names: list[str], what: str) -> list[int]:
    idx = []
    for n in names:
        if n not in leg_names:
            raise CommandError(f"{what}: unknown leg {n!r}; legs are {', '.join(leg_names)}")
        idx.append(leg_names.index(n))
    if len(set(idx)) != len(idx):
        raise CommandError(f"{what}: a leg is named twice")
    return idx


def parse_square(data, n_legs: int, limits: Limits) -> list[SquareWave]:
    """A Float64MultiArray's data -> one square wave per leg."""
    arr = _finite(data, "square")
    if arr.size != 5 * n_legs:
        raise CommandError(
            f"square: data must hold 5 values ({', '.join(SQUARE_FIELDS)}) x {n_legs} legs, got {arr.size}"
        )
    out = []
    for j, (amp, off, freq, duty, phase) in enumerate(arr.reshape(n_legs, 5)):
        check_square(amp, off, freq, duty, phase, limits, f"square: leg{j + 1}")
        out.append(SquareWave(float(amp), float(freq), float(off), float(duty), float(phase) % 1.0))
    return out


def check_square(
    amplitude: float,
    offset: float,
    frequency: float,
    duty: float,
    phase: float,
    limits: Limits,
    where: str,
    names: tuple[str, ...] = SQUARE_FIELDS,
) -> None:
    """The one check of a square-wave drive: the simulator's commands, the driver and the CLI.

    Raises :class:`CommandError` naming the field (``names``: how the caller calls them).
    """
    for name, value in zip(names, (amplitude, offset, frequency, duty, phase), strict=True):
        if not math.isfinite(value):
            raise CommandError(f"{where}: {name} must be finite, got {value}")
    a, o, f, d, _ = names
    if not frequency > 0:
        raise CommandError(f"{where}: {f} must be > 0, got {frequency:g}")
    problem = None if limits.time_step_s is None else resolution_error(SquareWave, frequency, limits.time_step_s)
    if problem:
        raise CommandError(f"{where}: {f} {problem}")
    if not 0 < duty < 1:
        raise CommandError(f"{where}: {d} must be in (0, 1), got {duty:g}")
    if amplitude < 0:
        raise CommandError(f"{where}: {a} must be >= 0, got {amplitude:g}")
    if abs(amplitude) + abs(offset) > limits.max_voltage_v:
        raise CommandError(
            f"{where}: {a} + |{o}| must be <= {limits.max_voltage_v:g} V, got {abs(amplitude) + abs(offset):g} V"
        )


def check_start(stamp_s: float, now_s: float, limits: Limits, what: str, span_s: float = 0.0) -> float:
    """A command's simulated start time: zero means now; stale or far-future ones are rejected.

    A command covering ``span_s`` seconds from its stamp is stale only when all of it lies
    further in the past than the tolerance (look-ahead segments that arrive late still
    drive the legs from now on).
    """
    if stamp_s == 0.0:
        return now_s
    if not math.isfinite(stamp_s):
        raise CommandError(f"{what}: timestamp must be finite")
    if stamp_s + span_s < now_s - limits.stale_tolerance_s:
        raise CommandError(
            f"{what}: stale timestamp {stamp_s:.6f} s"
            + (f" (its last point at {stamp_s + span_s:.6f} s)" if span_s else "")
            + f", simulated time is {now_s:.6f} s (tolerance {limits.stale_tolerance_s:g} s)"
        )
    if stamp_s > now_s + limits.horizon_s:
        raise CommandError(
            f"{what}: timestamp {stamp_s:.6f} s is more than {limits.horizon_s:g} s ahead of "
            f"simulated time {now_s:.6f} s"
        )
    return stamp_s


def from_now(times: np.ndarray, volts: np.ndarray, now_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The breakpoints still to come: those already past collapse into the value in force now."""
    past = np.flatnonzero(times <= now_s)
    if len(past) == 0:
        return times, volts
    k = past[-1]
    return np.concatenate([[now_s], times[k + 1 :]]), np.concatenate([[volts[k]], volts[k + 1 :]])


@dataclass
class LegTable:
    """One leg's piecewise-constant drive: breakpoints and the value before the first."""

    times: np.ndarray
    values: np.ndarray
    initial: float

    def replace_from(self, t0: float, times: np.ndarray, values: np.ndarray) -> None:
        keep = self.times < t0
        self.times = np.concatenate([self.times[keep], times])
        self.values = np.concatenate([self.values[keep], values])

    def prune(self, now_s: float) -> None:
        """Drop breakpoints already passed, keeping the value in force now."""
        passed = np.flatnonzero(self.times <= now_s)
        if len(passed) > 1:
            last = passed[-1]
            self.initial = float(self.values[last])
            self.times, self.values = self.times[last:], self.values[last:]

    def wave(self) -> SampledWave:
        return SampledWave(self.times.copy(), self.values.copy(), self.initial)


def table_from(wave: Waveform, now_s: float) -> LegTable:
    """A leg table continuing whatever the leg did until now (its value at ``now_s``)."""
    if isinstance(wave, SampledWave):
        return LegTable(np.asarray(wave.times_s, float), np.asarray(wave.values_v, float), wave.initial_v)
    return LegTable(np.zeros(0), np.zeros(0), level(wave, now_s))


def parse_segments(
    joint_names, start_s: float, offsets_s, positions, leg_names: list[str], limits: Limits, now_s: float | None = None
):
    """A JointTrajectory -> {leg index: (times, volts)}; every point within the horizon of ``now_s``."""
    legs = _leg_indices(joint_names, leg_names, "segments")
    if not legs:
        raise CommandError("segments: joint_names is empty")
    offsets = _finite(offsets_s, "segments: time_from_start")
    if len(offsets) == 0:
        raise CommandError("segments: no points")
    if np.any(np.diff(offsets) <= 0) or offsets[0] < 0:
        raise CommandError("segments: time_from_start must be >= 0 and strictly increasing")
    now = start_s if now_s is None else now_s
    if start_s + offsets[-1] > now + limits.horizon_s:
        raise CommandError(
            f"segments: the last point (time_from_start {offsets[-1]:g} s) lies more than "
            f"{limits.horizon_s:g} s ahead of simulated time {now:.6f} s"
        )
    if isinstance(positions, np.ndarray) and positions.ndim == 2 and positions.shape[1] == len(legs):
        table = positions
    else:
        for k, pos in enumerate(positions):
            if len(pos) != len(legs):
                raise CommandError(f"segments: point {k} has {len(pos)} positions for {len(legs)} joint_names")
        table = np.array([np.asarray(pos, dtype=float) for pos in positions]).reshape(-1, len(legs))
    if len(table) != len(offsets):
        raise CommandError(f"segments: {len(table)} points of positions for {len(offsets)} times")
    volts = _voltages(table, limits, "segments: positions")
    times = start_s + offsets
    return {leg: (times, volts[:, i]) for i, leg in enumerate(legs)}


def parse_voltage(names, positions, leg_names: list[str], limits: Limits) -> dict[int, float]:
    legs = _leg_indices(names, leg_names, "voltage")
    if len(positions) != len(legs):
        raise CommandError(f"voltage: {len(positions)} positions for {len(legs)} names")
    if not legs:
        raise CommandError("voltage: name is empty")
    volts = _voltages(positions, limits, "voltage")
    return dict(zip(legs, (float(v) for v in volts), strict=True))
