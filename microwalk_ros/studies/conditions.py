"""Running experiments: one condition simulated and summarised, variants, batches, compiling."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.actuation import SquareWave, resolution_error
from ..core.calibration import with_free_motion_ratio
from ..core.robot import RobotParams
from ..core.simulation import Simulation, Trajectory
from ..core.summary import Summary, summarize
from ..core.variation import leg_variants
from ..io.config import ConfigError, RobotConfig
from .effects import from_config
from .experiment import Condition, Experiment, Numerics, apply_all, drive, run_params, time_step


def experiment(cfg: RobotConfig, cond: Condition, num: Numerics, robot: RobotParams | None = None, effects=()):
    """The robot, run and drive of one condition, with the effects applied (in order).

    ``effects`` is a sequence of ``(effect, values)``; see :mod:`microwalk_ros.studies.effects`.
    """
    robot = robot or cfg.params
    if cond.vertical_over_forward is not None:  # Fig. 12: the same vertical motion, more or less forward
        robot = with_free_motion_ratio(robot, cond.vertical_over_forward)
    exp = Experiment(robot, run_params(cfg, cond, num), cond)
    return apply_all(exp, from_config(cfg.effects) + list(effects))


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


def summary_of(
    cfg: RobotConfig,
    cond: Condition,
    num: Numerics,
    robot: RobotParams | None = None,
    effects=(),
    cache: bool = False,
) -> dict:
    """:func:`simulate`'s summary as a dict; with ``cache``, read from or kept in the result cache."""
    if not cache:
        return simulate(cfg, cond, num, robot, effects=effects)[0].as_dict()
    from . import cache as results

    exp = experiment(cfg, cond, num, robot, effects)
    k = results.key("summary", exp, num.duration_s, num.transient_s)
    hit = results.get(k)
    if hit is not None:
        return hit
    out = simulate(cfg, cond, num, robot, effects=effects)[0].as_dict()
    results.put(k, out)
    return out


def variants(cfg: RobotConfig, n: int, seed: int) -> list[RobotParams]:
    """Monte Carlo leg variants of a config (``n = 0``: the nominal robot alone)."""
    if n <= 0:
        return [cfg.params]
    v = cfg.variation
    return leg_variants(cfg.params, n, seed, v.stiffness_rel_std, v.damping_rel_std, v.gain_rel_std)


def refused(cfg: RobotConfig, conditions: list[Condition], num: Numerics, effects=()) -> list[tuple[int, str]]:
    """The conditions the model refuses to run (a drive, surface or effect it rejects): ``(index, why)``.

    What a run would fail with in its worker, found before any is started (0.1 ms a condition).
    """
    out = []
    for i, c in enumerate(conditions):
        try:
            drive(c, experiment(cfg, c, num, None, effects).robot.n_legs)
        except (ValueError, ConfigError) as exc:
            out.append((i, str(exc)))
    return out


def unresolved(cfg: RobotConfig, conditions: list[Condition], num: Numerics) -> list[tuple[int, str]]:
    """The conditions whose drive the step each runs at cannot resolve: ``(index, why)`` for each."""
    out = []
    for i, c in enumerate(conditions):
        problem = resolution_error(SquareWave, c.frequency_hz, time_step(cfg, c, num))
        if problem:
            out.append((i, problem))
    return out


def batch_speeds(
    cfg: RobotConfig,
    conditions: list[Condition],
    num: Numerics,
    robots: list[RobotParams],
    effects=(),
    cache: bool = False,
) -> np.ndarray:
    """Forward speed (mm/s) of every condition on every robot, in one parallel batch.

    Returns ``(conditions, robots)``; the mean of the numerical derivative of the position
    after the transient, as :func:`simulate` measures it. With ``cache`` only the runs the
    result cache does not hold are simulated.
    """
    from ..core.batch import forward_speeds

    exps = [experiment(cfg, c, num, r, effects) for c in conditions for r in robots]  # each at its own step
    v = np.full(len(exps), np.nan)
    keys = []
    if cache:
        from . import cache as results

        keys = [results.key("speed", e, num.duration_s, num.transient_s) for e in exps]
        for i, k in enumerate(keys):
            hit = results.get(k)
            if hit is not None:
                v[i] = hit
    todo = [i for i in range(len(exps)) if np.isnan(v[i])]
    if todo:
        run = [exps[i] for i in todo]
        waves = [drive(e.condition, e.robot.n_legs) for e in run]
        v[todo] = forward_speeds([e.robot for e in run], [e.run for e in run], waves, num.duration_s, num.transient_s)
        if cache:
            for i in todo:
                results.put(keys[i], float(v[i]))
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
