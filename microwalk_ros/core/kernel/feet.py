"""Where each foot is and how it moves (Eqs. 13-16): the body's motion plus its leg's modes."""

from __future__ import annotations

import numba as nb

from .layout import MP_DIR_Y, MP_DIR_Z


@nb.njit(cache=True, inline="always")
def foot_state(x, v, j, n_body, n_modes, foot_jz, foot_jy, clearance, mode_par):
    """Height above ground, relative and absolute velocities of foot j (Eqs. 13-16).

    Returns ``(height, y_rel, z_rel, vy_rel, vz_rel, vy, vz)``: relative to the body (the
    leg's modes, each along its family's direction, ``MP_DIR_Y`` and ``MP_DIR_Z``) and
    over the ground.
    """
    h = clearance[j]
    vz_b = 0.0
    vy_b = 0.0
    for d in range(n_body):
        h += foot_jz[j, d] * x[d]
        vz_b += foot_jz[j, d] * v[d]
        vy_b += foot_jy[j, d] * v[d]
    col_y = (2 * j) * n_modes  # the leg's forward family's first column, then its vertical family's
    col_z = (2 * j + 1) * n_modes
    zr = 0.0
    yr = 0.0
    vzr = 0.0
    vyr = 0.0
    if mode_par[MP_DIR_Z, col_y] == 0.0 and mode_par[MP_DIR_Y, col_z] == 0.0:
        # principal axes along y and z (a family's modes share its direction): each family
        # moves the foot along its own axis, and the height needs the vertical modes alone
        for i in range(n_modes):
            yr += x[n_body + col_y + i]
            zr += x[n_body + col_z + i]
            vyr += v[n_body + col_y + i]
            vzr += v[n_body + col_z + i]
    else:
        for c in range(col_y, col_y + 2 * n_modes):
            q = x[n_body + c]
            w = v[n_body + c]
            yr += mode_par[MP_DIR_Y, c] * q
            zr += mode_par[MP_DIR_Z, c] * q
            vyr += mode_par[MP_DIR_Y, c] * w
            vzr += mode_par[MP_DIR_Z, c] * w
    return h + zr, yr, zr, vyr, vzr, vy_b + vyr, vz_b + vzr


@nb.njit(cache=True, inline="always")
def feet_over_ground(model, n_modes, x, v, foot_h, foot_vy, foot_vz):
    """Every foot's height and velocity over the ground, into ``foot_h``, ``foot_vy``, ``foot_vz``."""
    n_body = model.a_eff_inv.shape[0]
    for j in range(model.foot_jz.shape[0]):
        h, _, _, _, _, vy, vz = foot_state(
            x, v, j, n_body, n_modes, model.foot_jz, model.foot_jy, model.clearance, model.mode_par
        )
        foot_h[j] = h
        foot_vy[j] = vy
        foot_vz[j] = vz
