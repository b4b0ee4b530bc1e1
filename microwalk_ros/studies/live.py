"""A live simulation's settings and how a simulation is built from them (the simulator node's model).

The node holds a :class:`SimulationSettings`; changing any of its fields at run time
rebuilds the simulation, and :func:`carry_over` keeps simulated time, the planar path and
the drive going across the rebuild (a change of ``time_step`` alone keeps the whole state:
:meth:`SimulationSettings.only_the_step_differs`). :func:`time_step_for` is the step a
drive runs at: the longest converged one for its frequency unless the settings fix one.
:func:`check` validates settings cheaply (the robot file, the effects parsed and applied,
the body DOFs, the step against the robot's nominal drive) without assembling the model,
which :func:`build` does; effects are parsed once per change, never per command.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import NamedTuple

from ..core.actuation import SineWave, SquareWave, Waveform, highest_frequency_hz, resolution_error
from ..core.robot import time_step_error
from ..core.simulation import Simulation
from ..io.bag import step_dividing
from ..io.config import RobotConfig, load_robot
from .conditions import experiment, variants
from .effects import parse_effect
from .experiment import Condition, Experiment, Numerics, apply_all

LIVE_DOFS = ("5dof", "3dof")  # a held body (no DOFs) has nothing to publish


@dataclass(frozen=True)
class SimulationSettings:
    """What defines a live simulation; changing any field rebuilds it."""

    effects: tuple  # effect specs, NAME:param=value,... or module:Class:param=value,...
    robot: str  # robot config name or YAML path
    surface: str  # a surface name, or FILE.yaml:NAME
    payload_ratio: float  # total mass over robot mass
    dofs: str  # body DOFs: 5dof or 3dof
    n_modes: int  # vibration modes per leg
    time_step: float  # s; 0: the longest converged step for the drive in force (time_step_for)
    seed: int  # leg variant seed; -1: the nominal legs
    initial_x: float  # m, world
    initial_y: float  # m, world
    initial_heading: float  # rad

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def only_the_step_differs(self, other: SimulationSettings) -> bool:
        """Whether ``other`` is these settings at another ``time_step``: the same model, restepped."""
        return self != other and replace(other, time_step=self.time_step) == self

    def places(self, other: SimulationSettings) -> bool:
        """Whether these settings put the robot somewhere other than ``other`` does."""
        return any(getattr(self, k) != getattr(other, k) for k in ("initial_x", "initial_y", "initial_heading"))


class Prepared(NamedTuple):
    """Settings checked: the robot config, the parsed effects and the experiment they make."""

    settings: SimulationSettings
    cfg: RobotConfig
    effects: list
    exp: Experiment


class Built(NamedTuple):
    """A simulation built from settings, at rest at the settings' initial pose."""

    sim: Simulation
    cfg: RobotConfig
    effects: list


def check(s: SimulationSettings) -> Prepared:
    """Validate settings without assembling the model; raises ValueError or ConfigError naming the field."""
    if s.dofs not in LIVE_DOFS:
        raise ValueError(f"dofs must be one of {', '.join(repr(d) for d in LIVE_DOFS)}, got {s.dofs!r}")
    problem = time_step_error(s.time_step) if s.time_step else None
    if problem:
        raise ValueError(
            f"time_step must be 0 (the converged step for the drive) or {problem.removeprefix('must be ')}"
        )
    cfg = load_robot(s.robot)
    problem = resolution_error(SquareWave, cfg.nominal_frequency_hz, reference_step(cfg, s))
    if problem:
        raise ValueError(f"time_step: the robot's nominal drive at {problem}")
    num = Numerics(dofs=s.dofs, n_modes=s.n_modes, time_step_s=s.time_step or None)
    params = variants(cfg, 1, s.seed)[0] if s.seed >= 0 else cfg.params
    effects = [parse_effect(e) for e in s.effects if e]
    exp = experiment(cfg, Condition(cfg.nominal_frequency_hz, 0.0, s.surface, s.payload_ratio), num, params, effects)
    return Prepared(s, cfg, effects, exp)


def build(s: SimulationSettings | Prepared) -> Built:
    """The simulation of ``s`` (checked first unless it is :class:`Prepared`), idle at its initial pose."""
    prepared = s if isinstance(s, Prepared) else check(s)
    settings, exp = prepared.settings, prepared.exp
    sim = Simulation(exp.robot, exp.run, [SquareWave(0.0, prepared.cfg.nominal_frequency_hz)] * exp.robot.n_legs)
    sim.path[:3] = (settings.initial_x, settings.initial_y, settings.initial_heading)
    return Built(sim, prepared.cfg, prepared.effects)


def reference_step(cfg: RobotConfig, settings: SimulationSettings) -> float:
    """The shortest step a live simulation of ``settings`` runs at: commands are checked against it."""
    return settings.time_step or cfg.time_step_s


def time_step_for(
    cfg: RobotConfig, settings: SimulationSettings, waves: list[Waveform], rates_hz: list[float]
) -> float:
    """The step ``waves`` run at live, publishing at ``rates_hz`` (the publish rate first).

    The settings' ``time_step`` if set. Otherwise periodic waves run at the robot's fast step
    for their highest frequency (the longest at which the speed is converged,
    :meth:`RobotConfig.fast_step_s`), no longer than the fastest topic's period and dividing
    the publish period exactly; voltage tables (arbitrary switching times) at the config's
    reference step.
    """
    if settings.time_step:
        return settings.time_step
    if not waves or not all(isinstance(w, (SquareWave, SineWave)) for w in waves):
        return cfg.time_step_s
    dt = min(cfg.fast_step_s(highest_frequency_hz(waves)), 1.0 / max(rates_hz))
    return step_dividing(dt, rates_hz[0])


def carry_over(new: Simulation, old: Simulation, placed: bool, time_step_s: float | None = None) -> str | None:
    """Continue ``old``'s run in the rebuilt ``new``: its time, its path (unless ``placed``) and its drive
    (at ``time_step_s``, by default ``new``'s step).

    The robot restarts at rest on its feet, since its coordinates are the new model's.
    Returns why the drive in force cannot run on the new model (then its legs idle), or None.
    """
    new.time[0] = old.t
    if not placed:
        new.path[:] = old.path
    if new.model.n_legs != old.model.n_legs:
        return f"the new model has {new.model.n_legs} legs, the drive {old.model.n_legs}"
    try:
        new.set_waveforms(old.waveforms, time_step_s=time_step_s)
    except ValueError as exc:
        return str(exc)
    return None


def through_effects(wave: SquareWave, sim: Simulation, settings: SimulationSettings, effects: list) -> SquareWave:
    """A commanded square wave as the drive-side effects (actuator gain, chassis resonance) make it."""
    if not effects or wave.amplitude_v == 0:
        return wave
    cond = Condition(wave.frequency_hz, wave.amplitude_v, settings.surface, settings.payload_ratio)
    out = apply_all(Experiment(sim.model.robot, sim.model.run, cond), effects).condition
    return replace(wave, amplitude_v=out.amplitude_v)
