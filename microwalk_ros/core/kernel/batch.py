"""Many robots stepped in parallel, without time series: forward speeds for sweeps and studies."""

from __future__ import annotations

import numba as nb
import numpy as np

from .layout import N_FOOT_REC, P_ODOM, Drive, Recording, StepData, StepModel
from .step import advance


@nb.njit(cache=True, parallel=True)
def advance_batch(
    n_steps: np.ndarray,
    model: StepModel,
    drive: Drive,
    data: StepData,
    odometry_marks: np.ndarray,
    mark_step: np.ndarray,
) -> None:
    """Advance a batch of robots in parallel; every field of ``model``, ``drive``, ``data`` has a leading batch axis.

    Robot ``b`` takes ``n_steps[b]`` steps of its own model's step (each model holds its
    propagators over its own step, so robots of one batch may step differently);
    ``odometry_marks[b]`` receives its forward odometry at step ``mark_step[b]`` (the end
    of the transient), so the mean speed after it follows.
    """
    n_batch = data.x.shape[0]
    n_legs = model.foot_jz.shape[1]
    for bi in nb.prange(n_batch):
        one_model = StepModel(
            model.mode_par[bi],
            model.mode_leg[bi],
            model.jac_t[bi],
            model.a_eff_inv[bi],
            model.body_mass[bi],
            model.qb_grav[bi],
            model.foot_jz[bi],
            model.foot_jy[bi],
            model.clearance[bi],
            model.contact_response[bi],
            model.delassus[bi],
            model.scalars[bi],
            model.dof_map[bi],
        )
        one_drive = Drive(drive.kind[bi], drive.par[bi], drive.table_t[bi], drive.table_v[bi], drive.table_n[bi])
        one_data = StepData(
            data.time[bi],
            data.x[bi],
            data.v[bi],
            data.path[bi],
            data.wave_state[bi],
            data.contact_state[bi],
            data.lam_warm[bi],
        )
        nothing = Recording(
            np.zeros(0),
            np.zeros((0, 5)),
            np.zeros((0, 5)),
            np.zeros((0, 4)),
            np.zeros((0, n_legs, N_FOOT_REC)),
            np.zeros((0, n_legs), dtype=np.int8),
            np.zeros((0, n_legs, 2)),
            np.zeros((0, n_legs)),
            np.zeros((1, 5)),
            np.zeros(1, dtype=np.int64),
        )
        for part in range(2):
            steps = mark_step[bi] if part == 0 else n_steps[bi] - mark_step[bi]
            advance(steps, 0, one_model, one_drive, one_data, nothing)
            if part == 0:
                odometry_marks[bi] = data.path[bi, P_ODOM]
