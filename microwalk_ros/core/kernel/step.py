"""The step loop: one robot advanced ``n_steps`` time steps, recorded every ``record_every``.

One step of length ``dt`` does, in order: the free motion of the leg modes and the body
(:mod:`.free_motion`, Eqs. 4-6 and 9-12); a touchdown inside it splits it at the instant
(:mod:`.touchdown`) and the impact is resolved there; the contacts at its end
(:mod:`.contact`, Eqs. 7-8); then the world path and, every ``record_every`` steps, a sample.
"""

from __future__ import annotations

import math

import numba as nb

from .contact import contact_work, resolve_contacts
from .drive import leg_voltage
from .feet import feet_over_ground, foot_state
from .free_motion import free_motion, motion_work
from .layout import (
    F_HEIGHT,
    F_VY_GROUND,
    F_VY_REL,
    F_VZ_GROUND,
    F_VZ_REL,
    F_Y_REL,
    F_Z_REL,
    FASTMATH,
    P_HEADING,
    P_ODOM,
    P_X,
    P_Y,
    S_DT,
    S_FWD,
    S_GROUND,
    S_YAW,
    WAVE_SINE,
    WS_NEXT_T,
    Drive,
    Recording,
    StepData,
    StepModel,
)
from .linalg import copy_rows, copy_vector
from .touchdown import earliest_touchdown, locate_touchdown


@nb.njit(cache=True, fastmath=FASTMATH, nogil=True)  # nogil: a node's other threads run while it steps
def advance(n_steps: int, record_every: int, model: StepModel, drive: Drive, data: StepData, rec: Recording) -> int:
    """Advance one robot ``n_steps`` steps; record every ``record_every`` steps (0: never).

    A foot that lands inside a step (approaching faster than the resting threshold)
    splits the step at its touchdown instant, so impacts are resolved when they happen,
    not at the end of the step. ``data`` is updated in place; returns the number of
    samples written to ``rec`` (as many as fit).
    """
    n_body = model.a_eff_inv.shape[0]
    n_cols = model.mode_par.shape[1]
    n_legs = model.foot_jz.shape[0]
    motion = motion_work(n_legs, n_body, n_cols)
    contact = contact_work(model.delassus)
    return _steps(n_steps, record_every, model, drive, data, rec, motion, contact)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _track_path(dt, v, fwd, yaw, path, heading_cos, heading_sin):
    """The world path (x, y, heading, odometry) over a step from the forward speed and yaw rate."""
    vf = v[fwd] if fwd >= 0 else 0.0
    wz = v[yaw] if yaw >= 0 else 0.0
    if wz != 0.0:  # rotate the heading's cosine and sine by the step's small angle
        turn = dt * wz
        path[P_HEADING] += turn
        if abs(turn) < 1e-3:
            c_turn = 1.0 - 0.5 * turn * turn
            s_turn = turn * (1.0 - turn * turn / 6.0)
            heading_cos, heading_sin = (
                heading_cos * c_turn - heading_sin * s_turn,
                heading_sin * c_turn + heading_cos * s_turn,
            )
        else:
            heading_cos = math.cos(path[P_HEADING])
            heading_sin = math.sin(path[P_HEADING])
    path[P_X] += dt * vf * heading_cos
    path[P_Y] += dt * vf * heading_sin
    path[P_ODOM] += dt * vf
    return heading_cos, heading_sin


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _record_sample(r, t, x, v, model, n_modes, drive, data, rec, contact):
    """Sample ``r``: body pose and twist, path, feet, contacts, the impulses since the last sample, voltages."""
    n_body = model.a_eff_inv.shape[0]
    rec.t[r] = t
    for d in range(5):
        rec.body_pose[r, d] = 0.0
        rec.body_twist[r, d] = 0.0
    for d in range(n_body):
        rec.body_pose[r, model.dof_map[d]] = x[d]
        rec.body_twist[r, model.dof_map[d]] = v[d]
    for k in range(4):
        rec.path[r, k] = data.path[k]
    for j in range(model.foot_jz.shape[0]):
        h, yr, zr, vyr, vzr, vy, vz = foot_state(
            x, v, j, n_body, n_modes, model.foot_jz, model.foot_jy, model.clearance, model.mode_par
        )
        rec.feet[r, j, F_Y_REL] = yr
        rec.feet[r, j, F_Z_REL] = zr
        rec.feet[r, j, F_VY_REL] = vyr
        rec.feet[r, j, F_VZ_REL] = vzr
        rec.feet[r, j, F_HEIGHT] = h
        rec.feet[r, j, F_VY_GROUND] = vy
        rec.feet[r, j, F_VZ_GROUND] = vz
        rec.contact[r, j] = data.contact_state[j]
        rec.impulse[r, j, 0] = contact.imp_acc[j, 0]
        rec.impulse[r, j, 1] = contact.imp_acc[j, 1]
        contact.imp_acc[j, 0] = 0.0
        contact.imp_acc[j, 1] = 0.0
        rec.voltage[r, j] = leg_voltage(drive, j, t)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _one_step(t, dt, n_modes, ground, model, drive, data, rec, motion, contact, cur_x, cur_v, nxt_x, nxt_v, swapped):
    """One step from ``t``: free motion, split at each touchdown inside it, contacts at its end.

    The state moves between the two pairs of buffers (``cur`` now, ``nxt`` the end of a
    substep); returns them in their new roles and whether they are swapped from the start.
    """
    wave_state = data.wave_state
    n_legs = model.foot_jz.shape[0]
    t_end = t + dt
    remaining = dt
    splits = 0
    prop_from_start = False  # motion.prop holds the first part of this step: the rest composes
    while True:
        full = remaining == dt
        if ground and splits < n_legs:
            for j in range(n_legs):  # the waveforms' state moves only at an edge (never for a sine)
                next_edge = wave_state[j, WS_NEXT_T]
                if drive.kind[j] != WAVE_SINE and not (next_edge > t and next_edge >= t + remaining):
                    copy_rows(wave_state, motion.ws0)
                    break
        free_motion(remaining, full, prop_from_start, t, cur_x, cur_v, nxt_x, nxt_v, model, drive, wave_state, motion)
        if not ground:
            break
        # earliest touchdown of a foot that was in the air and is below ground now
        first, touch = earliest_touchdown(
            remaining, splits < n_legs, model, n_modes, data.contact_state, cur_x, cur_v, nxt_x, nxt_v, contact
        )
        prop_from_start = False
        if not (first < remaining - 1e-3 * dt and first > 1e-3 * dt):
            resolve_contacts(t_end, remaining, True, -1, nxt_x, nxt_v, model, n_modes, data, rec, contact)
            break
        first = locate_touchdown(
            first, touch, remaining, dt, t, cur_x, cur_v, nxt_x, nxt_v, model, n_modes, drive, wave_state, motion
        )  # fmt: skip
        prop_from_start = splits == 0
        t += first
        remaining -= first
        splits += 1
        feet_over_ground(model, n_modes, nxt_x, nxt_v, contact.foot_h, contact.foot_vy, contact.foot_vz)
        resolve_contacts(t, first, False, touch, nxt_x, nxt_v, model, n_modes, data, rec, contact)
        cur_x, cur_v, nxt_x, nxt_v = nxt_x, nxt_v, cur_x, cur_v
        swapped = not swapped
    return nxt_x, nxt_v, cur_x, cur_v, not swapped  # the end of the step is the state now


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def _steps(n_steps, record_every, model, drive, data, rec, motion, contact):
    """The step loop of :func:`advance`, which allocates its work arrays.

    Compiled without numba's reference counting (nothing is allocated here): with it,
    the array views and tuples of the inlined helpers cost an atomic increment and
    decrement each, about half the step time.
    """
    contact_state = data.contact_state
    in_contact = contact.in_contact
    path = data.path
    scalars = model.scalars
    dt = scalars[S_DT]
    n_legs = model.foot_jz.shape[0]
    n_modes = model.mode_par.shape[1] // (2 * n_legs)
    yaw = int(scalars[S_YAW])
    fwd = int(scalars[S_FWD])
    ground = scalars[S_GROUND] > 0.5
    heading_cos = math.cos(path[P_HEADING])
    heading_sin = math.sin(path[P_HEADING])
    n_rec = 0
    cur_x, cur_v, nxt_x, nxt_v = data.x, data.v, motion.x_buf, motion.v_buf  # the state now; the end of a (sub)step
    swapped = False
    for step in range(n_steps):
        t = data.time[0]
        t_end = t + dt
        for j in range(n_legs):
            in_contact[j] = False
        cur_x, cur_v, nxt_x, nxt_v, swapped = _one_step(
            t, dt, n_modes, ground, model, drive, data, rec, motion, contact, cur_x, cur_v, nxt_x, nxt_v, swapped
        )
        for j in range(n_legs):
            contact_state[j] = 1 if in_contact[j] else 0
        heading_cos, heading_sin = _track_path(dt, cur_v, fwd, yaw, path, heading_cos, heading_sin)
        data.time[0] = t_end
        if record_every > 0 and (step + 1) % record_every == 0:
            heading_cos = math.cos(path[P_HEADING])  # re-anchored: no drift from the rotations
            heading_sin = math.sin(path[P_HEADING])
            if n_rec < rec.t.shape[0]:
                _record_sample(n_rec, t_end, cur_x, cur_v, model, n_modes, drive, data, rec, contact)
                n_rec += 1
    if swapped:  # the last state is in the work buffers
        copy_vector(cur_x, data.x)
        copy_vector(cur_v, data.v)
    return n_rec
