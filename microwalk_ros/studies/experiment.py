"""What one run is: its condition, its numerics, and the experiment they make with a robot.

A :class:`Condition` is the drive and the ground (a row of a sweep or of a measurement);
:class:`Numerics` how it is simulated; an :class:`Experiment` the robot, run and condition
that the unmodelled effects (:mod:`.effects`) transform, in order, by :func:`apply_all`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from ..core.actuation import GAITS, Waveform, square_gait
from ..core.robot import DofSet, RobotParams, RunParams
from ..io.config import RobotConfig, surface


@dataclass(frozen=True)
class Condition:
    """Actuation and environment of one run; what a row of a sweep or a measurement is."""

    frequency_hz: float
    amplitude_v: float
    surface: str = "wood"
    payload_ratio: float = 1.0
    offset_v: float = 0.0
    duty: float = 0.5
    cof: float | None = None  # override the surface's coefficient of friction
    cor: float | None = None  # override its coefficient of restitution
    gait: str = "tripod"  # leg phasing, a key of actuation.GAITS
    vertical_over_forward: float | None = None  # override every leg's free foot z/y ratio (Fig. 12)

    def __post_init__(self) -> None:
        if self.gait not in GAITS:
            raise ValueError(f"unknown gait {self.gait!r}; allowed: {', '.join(GAITS)}")
        if not self.frequency_hz > 0:
            raise ValueError(f"frequency must be > 0 Hz, got {self.frequency_hz}")
        if self.amplitude_v < 0:
            raise ValueError(f"amplitude must be >= 0 V, got {self.amplitude_v}")
        if self.payload_ratio < 1.0:
            raise ValueError(f"payload_ratio must be >= 1 (total over robot mass), got {self.payload_ratio}")
        if self.vertical_over_forward is not None and not self.vertical_over_forward > 0:
            raise ValueError(f"vertical_over_forward must be > 0, got {self.vertical_over_forward}")


# how plots and tables name a Condition's fields: the quantity and its unit
LABELS = {
    "frequency_hz": "drive frequency (Hz)",
    "amplitude_v": "drive amplitude (V)",
    "surface": "surface",
    "payload_ratio": "total mass / robot mass",
    "offset_v": "drive offset (V)",
    "duty": "duty cycle",
    "cof": "coefficient of friction",
    "cor": "coefficient of restitution",
    "gait": "gait",
    "vertical_over_forward": "free foot vertical / forward amplitude",
}


def label(field: str) -> str:
    """``frequency_hz`` -> ``drive frequency (Hz)``; an unknown field as it is."""
    return LABELS.get(field, field)


def short_label(field: str, value) -> str:
    """``amplitude_v``, 20 -> ``20 V``; ``cof``, 0.3 -> ``CoF 0.3`` (legend entries)."""
    text = value if isinstance(value, str) else format(value, "g")
    unit = {"frequency_hz": " Hz", "amplitude_v": " V", "offset_v": " V offset"}.get(field)
    if unit:
        return f"{text}{unit}"
    return f"{LABELS.get(field, field).split(' (')[0]} {text}"


@dataclass(frozen=True)
class Numerics:
    """How a condition is simulated."""

    duration_s: float = 3.0
    transient_s: float = 0.5
    time_step_s: float | None = None  # None: the robot config's (``time_step``, or with ``fast`` its fast step)
    n_modes: int = 2
    dofs: DofSet = "5dof"
    ground: bool = True
    fast: bool = False  # with no time_step_s: the longest step converged for each condition's drive
    step_factor: float = 1.0  # the chosen step times this (coarse runs whose error is corrected elsewhere)


def time_step(cfg: RobotConfig, cond: Condition, num: Numerics) -> float:
    """The step a condition runs at: the one asked for, else the config's fast one for its drive or its
    reference; times ``step_factor``."""
    if num.time_step_s:
        base = num.time_step_s
    else:
        base = cfg.fast_step_s(cond.frequency_hz) if num.fast else cfg.time_step_s
    return base * num.step_factor


def run_params(cfg: RobotConfig, cond: Condition, num: Numerics) -> RunParams:
    s = surface(cond.surface)
    if cond.cof is not None or cond.cor is not None:
        s = replace(
            s,
            coefficient_of_friction=s.coefficient_of_friction if cond.cof is None else cond.cof,
            coefficient_of_restitution=s.coefficient_of_restitution if cond.cor is None else cond.cor,
        )
    return RunParams(
        surface=s,
        payload_mass_kg=(cond.payload_ratio - 1.0) * cfg.params.total_mass_kg,
        dofs=num.dofs,
        ground=num.ground,
        n_modes=num.n_modes,
        time_step_s=time_step(cfg, cond, num),
    )


@dataclass(frozen=True)
class Experiment:
    """Everything one simulated run depends on: what effects modify."""

    robot: RobotParams
    run: RunParams
    condition: Condition


def drive(cond: Condition, n_legs: int) -> list[Waveform]:
    """The square waves a condition drives its legs with."""
    return square_gait(cond.gait, cond.amplitude_v, cond.frequency_hz, n_legs, cond.offset_v, cond.duty)


def apply_all(exp: Experiment, effects: Sequence[tuple[Any, dict[str, float]]]) -> Experiment:
    """``exp`` as each ``(effect, values)`` changes it, in order (an effect: :class:`.effects.Effect`).

    Parameters ``values`` leaves out take the effect's defaults.
    """
    for effect, values in effects:
        defaults = effect.defaults() if hasattr(effect, "defaults") else {}
        exp = effect.apply(exp, {**defaults, **values})
    return exp
