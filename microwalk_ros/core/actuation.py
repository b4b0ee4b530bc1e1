"""Per-leg voltage waveforms: square, sine and sampled (piecewise-constant) waves.

Square waves and sampled tables switch at exact instants; the kernel applies each
switching edge at its own time inside a step. The default gait is the paper's tripod:
legs 1, 3, 5 in phase, legs 2, 4, 6 half a period out of phase, generalised to 2n legs
as alternating legs along each side and across the body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernel

MAX_VOLTAGE_V = 1000.0  # no piezo strip of this kind survives more; a guard against typos


@dataclass(frozen=True)
class SquareWave:
    """``offset +- amplitude``, high for the first ``duty`` of each period after ``phase``."""

    amplitude_v: float
    frequency_hz: float
    offset_v: float = 0.0
    duty: float = 0.5
    phase: float = 0.0  # fraction of a period

    def __post_init__(self) -> None:
        _check_finite(self, ("amplitude_v", "frequency_hz", "offset_v", "duty", "phase"))
        if self.frequency_hz <= 0:
            raise ValueError(f"frequency_hz must be > 0, got {self.frequency_hz}")
        if not 0.0 < self.duty < 1.0:
            raise ValueError(f"duty must be in (0, 1), got {self.duty}")
        if abs(self.amplitude_v) + abs(self.offset_v) > MAX_VOLTAGE_V:
            raise ValueError(f"|amplitude_v| + |offset_v| must be <= {MAX_VOLTAGE_V} V")


@dataclass(frozen=True)
class SineWave:
    """``offset + amplitude sin(2 pi (f t - phase))``."""

    amplitude_v: float
    frequency_hz: float
    offset_v: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self, ("amplitude_v", "frequency_hz", "offset_v", "phase"))
        if self.frequency_hz <= 0:
            raise ValueError(f"frequency_hz must be > 0, got {self.frequency_hz}")
        if abs(self.amplitude_v) + abs(self.offset_v) > MAX_VOLTAGE_V:
            raise ValueError(f"|amplitude_v| + |offset_v| must be <= {MAX_VOLTAGE_V} V")


@dataclass(frozen=True)
class SampledWave:
    """Piecewise-constant voltage: ``values_v[k]`` from ``times_s[k]`` until the next time.

    Before the first time the voltage is ``initial_v``.
    """

    times_s: np.ndarray
    values_v: np.ndarray
    initial_v: float = 0.0

    def __post_init__(self) -> None:
        t = np.asarray(self.times_s, dtype=float)
        u = np.asarray(self.values_v, dtype=float)
        if t.ndim != 1 or t.shape != u.shape:
            raise ValueError(f"times_s and values_v must be 1-D of equal length, got {t.shape} and {u.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u))):
            raise ValueError("times_s and values_v must be finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("times_s must be strictly increasing")
        if np.any(np.abs(u) > MAX_VOLTAGE_V):
            raise ValueError(f"values_v must be within +-{MAX_VOLTAGE_V} V")


Waveform = SquareWave | SineWave | SampledWave


def _check_finite(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")


def tripod_phases(n_legs: int) -> np.ndarray:
    """Phase (fraction of a period) of each leg in the alternating tripod gait."""
    if n_legs < 2 or n_legs % 2:
        raise ValueError(f"the tripod gait needs an even number of legs >= 2, got {n_legs}")
    return np.array([0.0 if j % 2 == 0 else 0.5 for j in range(n_legs)])


def in_phase_phases(n_legs: int) -> np.ndarray:
    """Every leg driven together (a hopping gait, which walks backwards below resonance)."""
    if n_legs < 1:
        raise ValueError(f"need at least one leg, got {n_legs}")
    return np.zeros(n_legs)


GAITS = {"tripod": tripod_phases, "in_phase": in_phase_phases}  # gait name -> phase of each leg


def square_gait(
    gait: str, amplitude_v: float, frequency_hz: float, n_legs: int = 6, offset_v: float = 0.0, duty: float = 0.5
) -> list[Waveform]:
    """One square wave per leg, phased as the named gait (:data:`GAITS`) prescribes."""
    if gait not in GAITS:
        raise ValueError(f"unknown gait {gait!r}; allowed: {', '.join(GAITS)}")
    return [SquareWave(amplitude_v, frequency_hz, offset_v, duty, float(p)) for p in GAITS[gait](n_legs)]


def tripod(
    amplitude_v: float, frequency_hz: float, n_legs: int = 6, offset_v: float = 0.0, duty: float = 0.5
) -> list[Waveform]:
    """The paper's tripod square-wave drive: legs 1, 3, 5 against 2, 4, 6."""
    return square_gait("tripod", amplitude_v, frequency_hz, n_legs, offset_v, duty)


def pack(waves: list[Waveform], n_legs: int) -> kernel.Drive:
    """Pack one waveform per leg into the kernel's :class:`~microwalk_ros.core.kernel.Drive`."""
    if len(waves) != n_legs:
        raise ValueError(f"need one waveform per leg: {n_legs} legs, got {len(waves)} waveforms")
    n_table = max([len(w.times_s) for w in waves if isinstance(w, SampledWave)] + [1])
    out = kernel.Drive(
        kind=np.zeros(n_legs, dtype=np.int64),
        par=np.zeros((n_legs, kernel.N_WAVE_PAR)),
        table_t=np.zeros((n_legs, n_table)),
        table_v=np.zeros((n_legs, n_table)),
        table_n=np.zeros(n_legs, dtype=np.int64),
    )
    for j, w in enumerate(waves):
        if isinstance(w, SquareWave):
            out.kind[j] = kernel.WAVE_SQUARE
            out.par[j] = (w.amplitude_v, w.offset_v, w.frequency_hz, w.duty, w.phase)
        elif isinstance(w, SineWave):
            out.kind[j] = kernel.WAVE_SINE
            out.par[j] = (w.amplitude_v, w.offset_v, w.frequency_hz, 0.5, w.phase)
        elif isinstance(w, SampledWave):
            out.kind[j] = kernel.WAVE_TABLE
            out.par[j, kernel.W_OFFSET] = w.initial_v
            n = len(w.times_s)
            out.table_t[j, :n] = w.times_s
            out.table_v[j, :n] = w.values_v
            out.table_n[j] = n
        else:
            raise TypeError(f"unknown waveform type {type(w).__name__}")
    return out


STEPS_PER_PERIOD = {"SquareWave": 4, "SineWave": 20}  # square edges are exact; a sine is held per step


def max_frequency_hz(wave: Waveform | type, time_step_s: float) -> float:
    """Highest frequency a time step resolves for this kind of waveform.

    Square-wave edges act at their exact instants, so four steps a period suffice (each
    step sees at most one edge); a sine is held at its midpoint value over a step and
    needs twenty.
    """
    name = wave.__name__ if isinstance(wave, type) else type(wave).__name__
    return 1.0 / (STEPS_PER_PERIOD.get(name, 4) * time_step_s)


def resolution_error(wave: Waveform | type, frequency_hz: float, time_step_s: float) -> str | None:
    """Why ``time_step_s`` cannot resolve this kind of drive at ``frequency_hz``, or None if it can.

    The one drive check: every caller puts its own field name before the message.
    """
    limit = max_frequency_hz(wave, time_step_s)
    if not frequency_hz > limit * (1 + 1e-9):
        return None
    name = wave.__name__ if isinstance(wave, type) else type(wave).__name__
    return (
        f"{frequency_hz:g} Hz cannot be resolved with time step {time_step_s:g} s: allowed up to {limit:g} Hz "
        f"({STEPS_PER_PERIOD.get(name, 4)} steps per {name} period)"
    )


def drive_error(waves: list[Waveform], time_step_s: float) -> str | None:
    """Why ``time_step_s`` cannot resolve one of a leg set's waveforms, or None if it resolves them all."""
    for w in waves:
        problem = resolution_error(w, getattr(w, "frequency_hz", 0.0), time_step_s)
        if problem:
            return f"frequency {problem}"
    return None


def level(wave: Waveform, t: float) -> float:
    """A waveform's voltage at ``t``: the kernel's own evaluation (right-continuous at edges)."""
    p = pack([wave], 1)
    return float(kernel.voltage(int(p.kind[0]), p.par[0], p.table_t[0], p.table_v[0], int(p.table_n[0]), t))


def levels(wave: SquareWave, times: np.ndarray) -> np.ndarray:
    """A square wave's voltage at each of ``times``, as :func:`level` gives it."""
    p = pack([wave], 1)
    return np.array([kernel.voltage(int(p.kind[0]), p.par[0], p.table_t[0], p.table_v[0], 0, float(t)) for t in times])


def highest_frequency_hz(waves: list[Waveform]) -> float:
    """Highest drive frequency, for checking the time step resolves it."""
    f = [w.frequency_hz for w in waves if isinstance(w, (SquareWave, SineWave))]
    return max(f) if f else 0.0
