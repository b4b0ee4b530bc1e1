"""Motion without contact (Eqs. 4-6 and 9-12): the leg modes and the body over an interval.

The modes are propagated exactly over the interval for the actuation force held constant;
a square-wave edge inside it adds the exact response to the force jump from the edge on
(so edges are not rounded to the step). The body and the legs are one mechanical system
whose mass matrix couples the body coordinates to the modal coordinates through each
mode's participation mass: the body's generalized momentum changes by external forces only
(gravity, air damping ``c_d v_z |v_z|``, contact); internal forces (leg springs, dampers,
piezo) move momentum between legs and body and never create it, which is what keeps a
robot on frictionless ground from walking. The body acceleration over the interval is
solved implicitly together with the modes (over the configured step, a constant matrix).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from ..oscillator import propagator
from .drive import held_voltages
from .layout import (
    FASTMATH,
    MP_B,
    MP_G1,
    MP_G2,
    MP_GAIN,
    MP_GRAV,
    MP_K,
    MP_P,
    MP_P_OVER_M,
    MP_PHI11,
    MP_PHI12,
    MP_PHI21,
    MP_PHI22,
    S_DRAG,
    S_VERT,
)
from .linalg import solve_small


class MotionWork(NamedTuple):
    """Work arrays of the free motion and the step loop (allocated once per :func:`~.step.advance`)."""

    u_old: np.ndarray  # (legs,): each leg's voltage held over the interval
    n_edge: np.ndarray  # (legs,) int64: switching edges inside the interval
    edges: np.ndarray  # (legs, 8): their instants
    edge_du: np.ndarray  # (legs, 8): their voltage jumps
    xs: np.ndarray  # (2 columns,): the modes' free motion; from ``columns`` on their unit force responses
    vs: np.ndarray  # (2 columns,)
    rhs: np.ndarray  # (body DOFs,): the body's generalized impulse
    acc: np.ndarray  # (body DOFs,): its acceleration over the interval
    a_eff: np.ndarray  # (body DOFs, body DOFs): its matrix over part of a step
    col: np.ndarray  # (columns,): a value per mode coordinate
    prop: np.ndarray  # (6, columns): propagators over part of a step
    x_buf: np.ndarray  # (coordinates,): the state at the end of a (sub)step
    v_buf: np.ndarray  # (coordinates,)
    ws0: np.ndarray  # (legs, 3): the drive's state at the start of a step that may be split


@nb.njit(cache=True)
def motion_work(n_legs: int, n_body: int, n_cols: int) -> MotionWork:
    """Zeroed :class:`MotionWork` for a robot of these sizes."""
    n_gen = n_body + n_cols
    return MotionWork(
        np.zeros(n_legs),
        np.zeros(n_legs, dtype=np.int64),
        np.zeros((n_legs, 8)),
        np.zeros((n_legs, 8)),
        np.zeros(2 * n_cols),
        np.zeros(2 * n_cols),
        np.zeros(n_body),
        np.zeros(n_body),
        np.zeros((n_body, n_body)),
        np.zeros(n_cols),
        np.zeros((6, n_cols)),
        np.zeros(n_gen),
        np.zeros(n_gen),
        np.zeros((n_legs, 3)),
    )


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _modes_full_step(mode_par, u_col, x, v, xs, vs, n_body):
    """Every mode over one configured step for the held force (Eqs. 4-6), from the cached propagators.

    Every parameter is read from the one ``mode_par`` array and the voltage per column
    (gathered by the caller), so the loop vectorises; inlined (as a call, its argument
    passing costs more than it saves).
    """
    for c in range(mode_par.shape[1]):
        f = mode_par[MP_GAIN, c] * u_col[c] + mode_par[MP_GRAV, c]
        q = x[n_body + c]
        qd = v[n_body + c]
        xs[c] = mode_par[MP_PHI11, c] * q + mode_par[MP_PHI12, c] * qd + mode_par[MP_G1, c] * f
        vs[c] = mode_par[MP_PHI21, c] * q + mode_par[MP_PHI22, c] * qd + mode_par[MP_G2, c] * f


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _modes_part_step(tau, compose, mode_par, mode_leg, u_old, x, v, xs, vs, prop, n_body):
    """Every mode over part of a step for the held force (Eqs. 4-6).

    The propagators over ``tau`` are computed and stored in ``prop`` or, with ``compose``,
    derived from ``prop`` as the rest of a step whose first part ``prop`` holds (no
    transcendental function evaluated). The unit force responses are kept in ``xs``, ``vs``
    from column ``n_cols`` on, for the body's coupling.
    """
    n_cols = mode_par.shape[1]
    for c in range(n_cols):
        g = n_body + c
        f = mode_par[MP_GAIN, c] * u_old[mode_leg[c]] + mode_par[MP_GRAV, c]
        if compose:
            # the rest of a step whose first part (stored in prop) began at the step start:
            # Phi(dt - t1) = Phi(dt) Phi(t1)^-1 and Gamma(dt - t1) = Gamma(dt) - Phi(dt - t1) Gamma(t1)
            a, b, cc, d = prop[0, c], prop[1, c], prop[2, c], prop[3, c]
            det = a * d - b * cc
            i11, i12, i21, i22 = d / det, -b / det, -cc / det, a / det
            f11, f12 = mode_par[MP_PHI11, c], mode_par[MP_PHI12, c]
            f21, f22 = mode_par[MP_PHI21, c], mode_par[MP_PHI22, c]
            p11 = f11 * i11 + f12 * i21
            p12 = f11 * i12 + f12 * i22
            p21 = f21 * i11 + f22 * i21
            p22 = f21 * i12 + f22 * i22
            g1 = mode_par[MP_G1, c] - (p11 * prop[4, c] + p12 * prop[5, c])
            g2 = mode_par[MP_G2, c] - (p21 * prop[4, c] + p22 * prop[5, c])
        else:
            p11, p12, p21, p22, g1, g2 = propagator(mode_par[MP_K, c], mode_par[MP_B, c], tau)
            prop[0, c], prop[1, c], prop[2, c], prop[3, c], prop[4, c], prop[5, c] = p11, p12, p21, p22, g1, g2
        q = x[g]
        qd = v[g]
        xs[c] = p11 * q + p12 * qd + g1 * f
        vs[c] = p21 * q + p22 * qd + g2 * f
        xs[c + n_cols] = g1
        vs[c + n_cols] = g2


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _edge_responses(mode_par, n_legs, t1, n_edge, edges, edge_du, xs, vs):
    """Add, per switching edge inside the interval, the modes' exact response to its force jump from its instant."""
    per_leg = mode_par.shape[1] // n_legs
    for j in range(n_legs):
        for e in range(n_edge[j]):
            for c in range(j * per_leg, (j + 1) * per_leg):
                gain = mode_par[MP_GAIN, c]
                _, _, _, _, e1, e2 = propagator(mode_par[MP_K, c], mode_par[MP_B, c], t1 - edges[j, e])
                xs[c] += e1 * gain * edge_du[j, e]
                vs[c] += e2 * gain * edge_du[j, e]


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _body_force(tau, mode_par, jac_t, qb_grav, vert, drag, v, vs, col, rhs):
    """Generalized impulse on the body over ``tau``: gravity, air drag and the modes' reaction.

    The body's generalized momentum changes by external forces only (Eqs. 9-12); what the
    modes gain over the interval (their free motion ``vs``) the body loses through their
    participation masses.
    """
    n_body = jac_t.shape[0]
    n_cols = jac_t.shape[1]
    for c in range(n_cols):
        col[c] = mode_par[MP_P, c] * (vs[c] - v[n_body + c])
    for d in range(n_body):
        s = tau * qb_grav[d]
        for c in range(n_cols):
            s -= jac_t[d, c] * col[c]
        rhs[d] = s
    if vert >= 0:
        vz = v[vert]
        rhs[vert] -= tau * drag * vz * abs(vz)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _body_motion(tau, mode_par, jac_t, g1, g2, acc, x, v, xs, vs, x_out, v_out, col):
    """The body under ``acc`` held over ``tau``, and the modes' response to it (unit force responses ``g1``, ``g2``)."""
    n_body = jac_t.shape[0]
    n_cols = jac_t.shape[1]
    for d in range(n_body):  # exact for the acceleration held over the interval
        x_out[d] = x[d] + tau * (v[d] + 0.5 * tau * acc[d])
        v_out[d] = v[d] + tau * acc[d]
    for c in range(n_cols):
        col[c] = 0.0
    for d in range(n_body):
        a = acc[d]
        for c in range(n_cols):
            col[c] += jac_t[d, c] * a
    for c in range(n_cols):
        ja = col[c] * mode_par[MP_P_OVER_M, c]
        x_out[n_body + c] = xs[c] - g1[c] * ja
        v_out[n_body + c] = vs[c] - g2[c] * ja


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _body_full_step(mode_par, jac_t, a_eff_inv, qb_grav, tau, vert, drag, x, v, xs, vs, x_out, v_out, col, rhs, acc):
    """The body over the configured step (Eqs. 9-12), from its cached matrix ``a_eff_inv``.

    Column by column over the modes' body Jacobian transposed (``jac_t``, body coordinate
    by column): every loop over the columns is contiguous and vectorises. Inlined: as a
    function of its own it would be called with some 100 scalar arguments.
    """
    n_body = jac_t.shape[0]
    _body_force(tau, mode_par, jac_t, qb_grav, vert, drag, v, vs, col, rhs)
    for d in range(n_body):
        s = 0.0
        for e in range(n_body):
            s += a_eff_inv[d, e] * rhs[e]
        acc[d] = s
    _body_motion(tau, mode_par, jac_t, mode_par[MP_G1], mode_par[MP_G2], acc, x, v, xs, vs, x_out, v_out, col)


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def _body_split_step(
    mode_par, jac_t, body_mass, qb_grav, tau, vert, drag, x, v, xs, vs, x_out, v_out, col, rhs, acc, a_eff
):
    """The body over part of a step: its matrix assembled for ``tau`` and solved.

    The modes' unit force responses over ``tau`` are in ``xs``, ``vs`` from column
    ``n_cols`` on (written by :func:`_modes_part_step`).
    """
    n_body = jac_t.shape[0]
    n_cols = jac_t.shape[1]
    _body_force(tau, mode_par, jac_t, qb_grav, vert, drag, v, vs, col, rhs)
    for c in range(n_cols):
        col[c] = mode_par[MP_P, c] * mode_par[MP_P_OVER_M, c] * vs[c + n_cols]
    for d in range(n_body):
        for e in range(n_body):
            s = body_mass[d, e] * tau
            for c in range(n_cols):
                s -= col[c] * jac_t[d, c] * jac_t[e, c]
            a_eff[d, e] = s
    solve_small(a_eff, rhs, acc)
    _body_motion(tau, mode_par, jac_t, xs[n_cols:], vs[n_cols:], acc, x, v, xs, vs, x_out, v_out, col)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def free_motion(tau, full_step, compose, t, x, v, x_out, v_out, model, drive, wave_state, work):
    """Motion without contact over ``tau`` seconds from ``t`` (Eqs. 4-6 and 9-12).

    Reads the state ``x``, ``v`` and writes the state at ``t + tau`` to ``x_out``, ``v_out``,
    so that a step found to contain a touchdown is recomputed from an untouched start.

    ``full_step``: ``tau`` is the configured time step, whose propagators and body matrix
    are cached in ``mode_par`` and ``a_eff_inv``. Otherwise they are computed for ``tau``
    (``compose``: as the rest of a step whose first part ``work.prop`` holds).
    ``model`` is a :class:`~.layout.StepModel`, ``drive`` a :class:`~.layout.Drive`,
    ``work`` a :class:`MotionWork`.
    """
    mode_par = model.mode_par
    jac_t = model.jac_t
    a_eff_inv = model.a_eff_inv
    xs = work.xs
    vs = work.vs
    col = work.col
    u_old = work.u_old
    n_body = a_eff_inv.shape[0]
    n_cols = mode_par.shape[1]
    n_legs = drive.kind.shape[0]
    vert = int(model.scalars[S_VERT])
    drag = model.scalars[S_DRAG]
    held_voltages(drive, wave_state, t, tau, u_old, work.n_edge, work.edges, work.edge_du)
    # leg modes, exact over the interval for the held force (Eqs. 4-6)
    if full_step:
        for c in range(n_cols):
            col[c] = u_old[model.mode_leg[c]]
        _modes_full_step(mode_par, col, x, v, xs, vs, n_body)
    else:
        _modes_part_step(tau, compose, mode_par, model.mode_leg, u_old, x, v, xs, vs, work.prop, n_body)
    _edge_responses(mode_par, n_legs, t + tau, work.n_edge, work.edges, work.edge_du, xs, vs)
    # body: generalized momentum changes by external forces only (Eqs. 9-12)
    if n_body == 0:
        for c in range(n_cols):
            x_out[c] = xs[c]
            v_out[c] = vs[c]
        return
    if full_step:
        _body_full_step(
            mode_par,
            jac_t,
            a_eff_inv,
            model.qb_grav,
            tau,
            vert,
            drag,
            x,
            v,
            xs,
            vs,
            x_out,
            v_out,
            col,
            work.rhs,
            work.acc,
        )
    else:
        _body_split_step(
            mode_par,
            jac_t,
            model.body_mass,
            model.qb_grav,
            tau,
            vert,
            drag,
            x,
            v,
            xs,
            vs,
            x_out,
            v_out,
            col,
            work.rhs,
            work.acc,
            work.a_eff,
        )
