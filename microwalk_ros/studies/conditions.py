"""One simulated experiment: a robot, a surface and a drive, run and summarised."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core.actuation import GAITS, Waveform, square_gait
from ..core.robot import DofSet, RobotParams, RunParams
from ..core.simulation import Simulation, Trajectory
from ..core.summary import Summary, summarize
from ..core.variation import leg_variants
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
    vertical_over_forward: float | None = None  # override every leg's z/y actuation ratio (Fig. 12)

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
    "vertical_over_forward": "vertical / forward actuation ratio",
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
    time_step_s: float | None = None  # None: the robot config's
    n_modes: int = 2
    dofs: DofSet = "5dof"
    ground: bool = True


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
        time_step_s=num.time_step_s or cfg.time_step_s,
    )


def experiment(cfg: RobotConfig, cond: Condition, num: Numerics, robot: RobotParams | None = None, effects=()):
    """The robot, run and drive of one condition, with the effects applied (in order).

    ``effects`` is a sequence of ``(effect, values)``; see :mod:`microwalk_ros.studies.effects`.
    """
    from .effects import Experiment, apply_all, from_config

    robot = robot or cfg.params
    if cond.vertical_over_forward is not None:  # Fig. 12: the same vertical motion, more or less forward
        robot = replace(robot, forward_per_vertical=np.sign(robot.forward_per_vertical) / cond.vertical_over_forward)
    exp = Experiment(robot, run_params(cfg, cond, num), cond)
    return apply_all(exp, from_config(cfg.effects) + list(effects))


def drive(cond: Condition, n_legs: int) -> list[Waveform]:
    """The square waves a condition drives its legs with."""
    return square_gait(cond.gait, cond.amplitude_v, cond.frequency_hz, n_legs, cond.offset_v, cond.duty)


def simulate(
    cfg: RobotConfig,
    cond: Condition,
    num: Numerics,
    robot: RobotParams | None = None,
    sample_rate_hz: float | None = None,
    effects=(),
) -> tuple[Summary, Trajectory]:
    """Run one condition (on ``robot``, a variant of the config's, if given; with ``effects``)."""
    exp = experiment(cfg, cond, num, robot, effects)
    c = exp.condition
    sim = Simulation(exp.robot, exp.run, drive(c, exp.robot.n_legs))
    traj = sim.run(num.duration_s, sample_rate_hz)
    return summarize(traj, c.frequency_hz, num.transient_s), traj


def variants(cfg: RobotConfig, n: int, seed: int) -> list[RobotParams]:
    """Monte Carlo leg variants of a config (``n = 0``: the nominal robot alone)."""
    if n <= 0:
        return [cfg.params]
    v = cfg.variation
    return leg_variants(cfg.params, n, seed, v.stiffness_rel_std, v.damping_rel_std, v.gain_rel_std)


def batch_speeds(
    cfg: RobotConfig, conditions: list[Condition], num: Numerics, robots: list[RobotParams], effects=()
) -> np.ndarray:
    """Forward speed (mm/s) of every condition on every robot, in one parallel batch.

    Returns ``(conditions, robots)``; the mean of the numerical derivative of the position
    after the transient, as :func:`simulate` measures it.
    """
    from ..core.batch import forward_speeds

    exps = [experiment(cfg, c, num, r, effects) for c in conditions for r in robots]
    dt = exps[0].run.time_step_s
    waves = [drive(e.condition, e.robot.n_legs) for e in exps]
    v = forward_speeds(
        [e.robot for e in exps], [replace(e.run, time_step_s=dt) for e in exps], waves, num.duration_s, num.transient_s
    )
    return 1e3 * v.reshape(len(conditions), len(robots))


def compile_kernels(cfg: RobotConfig, batch: bool = False, slow_notice=None, after_s: float = 2.0) -> float:
    """Compile (or load from numba's cache) the kernels; returns the seconds it took.

    The single-robot kernel always (what ``simulate`` and the simulator node step), the
    parallel batch kernel of sweeps and diagnosis with ``batch``. Minutes the first time
    after an install (numba caches per source path), about a second after. ``slow_notice``
    is called once if it takes longer than ``after_s`` (to tell a user what is happening).
    """
    import threading

    timer = threading.Timer(after_s, slow_notice) if slow_notice else None
    if timer:
        timer.daemon = True
        timer.start()
    try:
        return _compile(cfg, batch)
    finally:
        if timer:
            timer.cancel()


def _compile(cfg: RobotConfig, batch: bool) -> float:
    import time

    t0 = time.perf_counter()
    cond = Condition(cfg.nominal_frequency_hz, 0.0)
    exp = experiment(cfg, cond, Numerics())
    Simulation(exp.robot, exp.run, drive(cond, exp.robot.n_legs)).compile()
    if batch:
        batch_speeds(cfg, [cond], replace(Numerics(), duration_s=4 * exp.run.time_step_s, transient_s=0.0), [exp.robot])
    return time.perf_counter() - t0
