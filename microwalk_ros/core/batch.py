"""Many robots at once: Monte Carlo variants stepped in parallel on all cores.

Each robot keeps its own matrices (leg variation changes the modal propagators), so the
batch is a parallel loop over robots in compiled code (numba ``prange``), not a matrix
product; it returns the mean forward speed of each robot after the transient.

A study runs the same robot under many drives (a fit evaluates each effect's robot at
every condition of a set), so assembled models are kept by content: assembling one costs
about 2 ms, its key (a digest of the pickled robot and run) some 30 us.
"""

from __future__ import annotations

import hashlib
import pickle
import threading
from collections import OrderedDict

import numpy as np

from . import kernel
from .actuation import Waveform, drive_error, pack
from .robot import Model, RobotParams, RunParams, assemble

MODELS_KEPT = 512  # assembled models kept (a few kB each), the least recently used dropped
_models: OrderedDict[bytes, Model] = OrderedDict()
_models_lock = threading.Lock()


def assembled(robot: RobotParams, run: RunParams) -> Model:
    """``assemble(robot, run)``, kept by content: equal robots and runs share one model (read, never written)."""
    try:
        key = hashlib.blake2b(pickle.dumps((robot, run), protocol=pickle.HIGHEST_PROTOCOL), digest_size=16).digest()
    except (pickle.PicklingError, TypeError, AttributeError):  # (a field that does not pickle: not kept)
        return assemble(robot, run)
    with _models_lock:
        model = _models.get(key)
        if model is not None:
            _models.move_to_end(key)
            return model
    model = assemble(robot, run)
    with _models_lock:
        _models[key] = model
        while len(_models) > MODELS_KEPT:
            _models.popitem(last=False)
    return model


def forward_speeds(
    robots: list[RobotParams],
    run: RunParams | list[RunParams],
    waves: list[list[Waveform]],
    duration_s: float,
    transient_s: float,
) -> np.ndarray:
    """Mean forward speed (m/s) of each robot over ``(transient_s, duration_s]``.

    ``run`` is one for all or one per robot; all must share leg count, modes and DOF set
    (array shapes). Each robot steps at its own run's time step.
    """
    if len(robots) != len(waves):
        raise ValueError(f"need one drive per robot: {len(robots)} robots, {len(waves)} drives")
    if not 0 <= transient_s < duration_s:
        raise ValueError(f"need 0 <= transient_s < duration_s, got {transient_s} and {duration_s}")
    runs = run if isinstance(run, list) else [run] * len(robots)
    if len(runs) != len(robots):
        raise ValueError(f"need one run per robot: {len(robots)} robots, {len(runs)} runs")
    for i, (drive, rp) in enumerate(zip(waves, runs, strict=True)):  # as Simulation.set_waveforms checks
        problem = drive_error(drive, rp.time_step_s)
        if problem:
            raise ValueError(f"robot {i}: {problem}")
    models = [assembled(r, rp) for r, rp in zip(robots, runs, strict=True)]
    packed = [pack(w, m.n_legs) for w, m in zip(waves, models, strict=True)]
    shapes = {(m.n_coordinates, m.n_legs) for m in models}
    if len(shapes) != 1:
        raise ValueError("all robots in a batch need the same number of legs, modes and body DOFs")
    n_table = max(p.table_t.shape[1] for p in packed)

    def stack(name: str, source) -> np.ndarray:
        return np.ascontiguousarray(np.stack([getattr(s, name) for s in source]))

    def tables(name: str) -> np.ndarray:
        out = np.zeros((len(packed), models[0].n_legs, n_table))
        for i, p in enumerate(packed):
            arr = getattr(p, name)
            out[i, :, : arr.shape[1]] = arr
        return out

    n = len(models)
    n_gen, n_legs = models[0].n_coordinates, models[0].n_legs
    dt = np.array([r.time_step_s for r in runs])
    n_steps = np.rint(duration_s / dt).astype(np.int64)
    mark = np.rint(transient_s / dt).astype(np.int64)
    marks = np.zeros(n)
    path = np.zeros((n, 4))
    step_models = [m.step_model for m in models]
    model = kernel.StepModel(*(np.ascontiguousarray(np.stack(field)) for field in zip(*step_models, strict=True)))
    drive = kernel.Drive(
        kind=stack("kind", packed),
        par=stack("par", packed),
        table_t=tables("table_t"),
        table_v=tables("table_v"),
        table_n=stack("table_n", packed),
    )
    data = kernel.StepData(
        time=np.zeros((n, 1)),
        x=np.zeros((n, n_gen)),
        v=np.zeros((n, n_gen)),
        path=path,
        wave_state=np.full((n, n_legs, 3), -np.inf),
        contact_state=np.zeros((n, n_legs), dtype=np.int8),
        lam_warm=np.zeros((n, 2 * n_legs)),
    )
    kernel.advance_batch(n_steps, model, drive, data, marks, mark)
    return (path[:, kernel.P_ODOM] - marks) / ((n_steps - mark) * dt)
