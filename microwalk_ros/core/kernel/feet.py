"""Where each foot is and how it moves (Eqs. 13-16): the body's motion plus its leg's modes."""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, inline="always")
def foot_state(x, v, j, n_body, n_modes, foot_jz, foot_jy, clearance):
    """Height above ground, relative and absolute velocities of foot j (Eqs. 13-16).

    Returns ``(height, y_rel, z_rel, vy_rel, vz_rel, vy, vz)``: relative to the body (the
    sum of the leg's modes along each axis) and over the ground.
    """
    h = clearance[j]
    vz_b = 0.0
    vy_b = 0.0
    for d in range(n_body):
        h += foot_jz[j, d] * x[d]
        vz_b += foot_jz[j, d] * v[d]
        vy_b += foot_jy[j, d] * v[d]
    base_y = n_body + (2 * j) * n_modes
    base_z = n_body + (2 * j + 1) * n_modes
    zr = 0.0
    yr = 0.0
    vzr = 0.0
    vyr = 0.0
    for i in range(n_modes):
        yr += x[base_y + i]
        zr += x[base_z + i]
        vyr += v[base_y + i]
        vzr += v[base_z + i]
    return h + zr, yr, zr, vyr, vzr, vy_b + vyr, vz_b + vzr


@nb.njit(cache=True, inline="always")
def feet_over_ground(model, n_modes, x, v, foot_h, foot_vy, foot_vz):
    """Every foot's height and velocity over the ground, into ``foot_h``, ``foot_vy``, ``foot_vz``."""
    n_body = model.a_eff_inv.shape[0]
    for j in range(model.foot_jz.shape[0]):
        h, _, _, _, _, vy, vz = foot_state(x, v, j, n_body, n_modes, model.foot_jz, model.foot_jy, model.clearance)
        foot_h[j] = h
        foot_vy[j] = vy
        foot_vz[j] = vz
