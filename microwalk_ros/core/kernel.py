"""Compiled time stepping of the robot: leg modes, rigid body and foot contact.

One step of length ``dt`` does, in order:

1. **Leg modes** (Eqs. 4-6): every mode is propagated exactly over the step for the
   actuation force held constant; a square-wave edge inside the step adds the exact
   response to the force jump from the edge time on (so edges are not rounded to dt).
2. **Body** (Eqs. 9-12): the body and the legs are one mechanical system whose mass
   matrix couples the body coordinates to the modal coordinates through each mode's
   participation mass. The body's generalized momentum changes by external forces only
   (gravity, air damping ``c_d v_z |v_z|``, contact); internal forces (leg springs,
   dampers, piezo) move momentum between legs and body and never create it. That is
   what keeps a robot on frictionless ground from walking. The body acceleration over
   the step is solved implicitly together with the modes (a constant 5x5 matrix).
3. **Contact** (Eqs. 7-8): a foot landing inside a step splits it at its touchdown,
   found from both ends of the interval (a cubic through their heights and velocities,
   then Newton on the exact free motion), so that the impact takes the foot's velocity
   at that instant. Feet below ground, or touching and approaching it, get
   impulses solved over all contacts at once: Newton restitution on the normal velocity
   (Eq. 7) and a Coulomb impulse bounded by ``c_f`` times the normal impulse on the
   tangential velocity (Eq. 8, which this reduces to for equal effective masses). The
   solve is exact, by active sets (each foot pressed and stuck, sliding, or apart; the
   inverses of recent statuses' systems kept), with projected Gauss-Seidel as its fallback
   and for adhesion. Impacts (a foot landing) slower than the resting threshold are
   plastic, and a foot resting since the interval began takes no restitution at all (its
   approach is what its contact force would have stopped within the step), so resting
   contact neither chatters nor loops (no Zeno); a position projection that moves no
   velocity removes penetration beyond the slop. A resting foot's force acts over the
   whole step, through the leg modes' dampers and springs as well: its impulse is applied
   through the response to a force held over the step (``HELD``), an impact's through
   ``M^-1`` (``IMPACT``); with ``M^-1`` alone the dampers' share was missed, an error
   first order in the step. Over part of a step (split at a touchdown) a resting foot's
   impulse goes through the two in proportion to the part (``MIXED``: they agree to first
   order in the interval), and so in any solve where resting feet and an impact meet.
   With a pull-off force ``F_a`` (foot adhesion, 0 in the paper's model) an attached foot
   also resists separation, by a tensile impulse of at most ``F_a dt``, and friction is
   bounded by ``c_f (N + F_a)`` (adhesion-controlled friction, DMT). While it holds, the
   foot's rise within the step is projected back (its height, not its velocity), so
   that the grip does not depend on the time step.

Coordinates: body DOFs first (a subset of forward, vertical, pitch, roll, yaw; small
angles, so the mass matrix is constant), then the modes of leg j, axis a (0 = forward y,
1 = vertical z), mode i at ``n_body + (2 j + a) n_modes + i``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .oscillator import propagator

# Rows of mode_par (one column per mode coordinate)
MP_K, MP_B, MP_GAIN, MP_GRAV, MP_P_OVER_M, MP_P = 0, 1, 2, 3, 4, 5
MP_PHI11, MP_PHI12, MP_PHI21, MP_PHI22, MP_G1, MP_G2 = 6, 7, 8, 9, 10, 11
N_MODE_PAR = 12

# Entries of scalars
S_DT, S_G, S_DRAG, S_CR, S_CF, S_VREST, S_SLOP, S_GROUND, S_VERT, S_YAW, S_FWD, S_ADHESION = range(12)
N_SCALARS = 12

# Waveform kinds and wave_par columns
WAVE_SQUARE, WAVE_SINE, WAVE_TABLE = 0, 1, 2
W_AMP, W_OFFSET, W_FREQ, W_DUTY, W_PHASE = 0, 1, 2, 3, 4
N_WAVE_PAR = 5

# Foot record columns
F_Y_REL, F_Z_REL, F_VY_REL, F_VZ_REL, F_HEIGHT, F_VY_GROUND, F_VZ_GROUND = range(7)
N_FOOT_REC = 7

# Path state: world x, world y, heading, forward odometry
P_X, P_Y, P_HEADING, P_ODOM = 0, 1, 2, 3

# Which contact response a solve uses (the leading axis of contact_response and delassus):
# an impact's (an impulse at an instant) or a force's held over the configured step; and
# (contact_response only) the position change a held force makes
IMPACT, HELD, HELD_POSITION = 0, 1, 2
# A solve whose impulses act over part of the step (a split at a touchdown), or that mixes
# impacts and held forces: its operator is assembled for that solve alone, never kept
MIXED = -1

PGS_ITERATIONS = 30
PGS_TOLERANCE = 1e-7  # m/s

# A touchdown inside a step: Newton corrections of its instant on the exact free motion, and
# the height from the ground at which it counts as found
TOUCHDOWN_ITERATIONS = 4
TOUCHDOWN_TOLERANCE_M = 1e-9

# A foot's status in the exact contact solve: pressed and stuck, or pressed and sliding
# with the friction impulse at +c_f or -c_f times the normal one
ST_OFF, ST_STICK, ST_SLIDE_POS, ST_SLIDE_NEG, ST_APART = -1, 0, 1, 2, 3  # APART: active, no impulse
EXACT_ATTEMPTS = 4  # active-set corrections before the contact solve falls back to Gauss-Seidel
EXACT_SLOTS = 32  # systems kept (inverted), one per status of the feet and kind of solve (a gait cycles through a few)
# (one more slot holds a mixed solve's system, factored for that solve and not kept)
EXACT_LAST_STATUS = 9  # index in exact_workspace: each foot's status in the last solve (the next guess)


@nb.njit(cache=True)
def voltage(kind: int, par: np.ndarray, table_t: np.ndarray, table_v: np.ndarray, n_table: int, t: float) -> float:
    """Voltage of one leg at time ``t`` (right-continuous at square-wave edges).

    A square wave's level is the one before its next switching instant, from the same
    arithmetic that finds that instant (:func:`next_switch`): read from the phase
    fraction instead, the level at an edge instant rounded to the level before the edge
    for one edge in 25, and a step starting there lost the edge for half a period.
    """
    if kind == WAVE_SQUARE:
        if par[W_FREQ] <= 0.0:
            return par[W_OFFSET]
        _, after = next_switch(kind, par, table_t, table_v, n_table, t)
        return 2.0 * par[W_OFFSET] - after  # the level before the next edge
    if kind == WAVE_SINE:
        return par[W_OFFSET] + par[W_AMP] * math.sin(2.0 * math.pi * (par[W_FREQ] * t - par[W_PHASE]))
    # piecewise-constant table: value of the last breakpoint at or before t
    if n_table == 0 or t < table_t[0]:
        return par[W_OFFSET]
    lo = np.searchsorted(table_t[:n_table], t, side="right") - 1
    return table_v[lo]


@nb.njit(cache=True)
def next_switch(kind: int, par: np.ndarray, table_t: np.ndarray, table_v: np.ndarray, n_table: int, t: float) -> tuple:
    """First switching instant strictly after ``t`` and the voltage from then on.

    Smooth (sine) waveforms have no switching instants: ``(inf, nan)``.
    """
    if kind == WAVE_SQUARE:
        f = par[W_FREQ]
        if f <= 0.0:
            return math.inf, par[W_OFFSET]
        base = math.floor(t * f - par[W_PHASE])
        best = math.inf
        value = 0.0
        for c in range(3):
            for e in range(2):
                frac = 0.0 if e == 0 else par[W_DUTY]
                te = (base + c + frac + par[W_PHASE]) / f
                if te > t and te < best:
                    best = te
                    value = par[W_OFFSET] + (par[W_AMP] if e == 0 else -par[W_AMP])
        return best, value
    if kind == WAVE_TABLE and n_table > 0:
        k = np.searchsorted(table_t[:n_table], t, side="right")
        if k < n_table:
            return table_t[k], table_v[k]
    return math.inf, math.nan


@nb.njit(cache=True, inline="always")
def _foot_state(x, v, j, n_body, n_modes, foot_jz, foot_jy, clearance):
    """Height above ground, relative and absolute velocities of foot j (Eqs. 13-16)."""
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


@nb.njit(cache=True, fastmath=True, inline="always")
def _bracketed_newton(s, g, slope, lo, hi):
    """One Newton step for the root of a height ``g`` falling through zero, kept in its bracket.

    The bracket ``[lo, hi]`` (``g > 0`` at ``lo``, ``<= 0`` at ``hi``) first takes ``s``; a
    step that leaves it (a flat or rising height: ``slope >= 0``) is a bisection instead.
    Returns the next estimate and the bracket.
    """
    if g > 0.0:
        lo = s
    else:
        hi = s
    better = s - g / slope if slope < 0.0 else -1.0
    if not (better > lo and better < hi):
        better = 0.5 * (lo + hi)
    return better, lo, hi


@nb.njit(cache=True, fastmath=True, inline="always")
def _hermite_root(g0, d0, g1, d1):
    """Where on [0, 1] the cubic through ``g0 > 0`` (slope ``d0``) and ``g1 <= 0`` (slope ``d1``) reaches 0.

    A foot's height over an interval, from its heights and velocities at the two ends: the
    first estimate of a touchdown inside it. The end's velocity alone, extrapolated back,
    misses the instant wherever the leg springs decelerate the foot sharply (the 30 mm
    robot's feet land at 0.1-0.2 m/s, decelerated at some 3000 m/s^2). Safeguarded Newton
    from the secant's root, kept inside the bracket.
    """
    lo = 0.0
    hi = 1.0
    s = g0 / (g0 - g1)
    for _ in range(16):
        s2 = s * s
        g = (2.0 * s2 * s - 3.0 * s2 + 1.0) * g0 + (s2 * s - 2.0 * s2 + s) * d0
        g += (3.0 * s2 - 2.0 * s2 * s) * g1 + (s2 * s - s2) * d1
        slope = (6.0 * s2 - 6.0 * s) * (g0 - g1) + (3.0 * s2 - 4.0 * s + 1.0) * d0 + (3.0 * s2 - 2.0 * s) * d1
        better, lo, hi = _bracketed_newton(s, g, slope, lo, hi)
        if abs(better - s) < 1e-9:
            return better
        s = better
    return s


@nb.njit(cache=True, inline="always")
def _greater(a, b):
    """``max(a, b)`` for floats, inlined (numba compiles the builtin to a function call)."""
    return a if a > b else b


@nb.njit(cache=True, inline="always")
def _lesser(a, b):
    """``min(a, b)`` for floats, inlined."""
    return a if a < b else b


@nb.njit(cache=True, inline="always")
def _copy(src, dst):
    """``dst[:] = src`` as a loop (a slice assignment needs numba's reference counting)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@nb.njit(cache=True, inline="always")
def _copy_rows(src, dst):
    """``dst[:, :] = src`` as a loop, for the same reason as :func:`_copy`."""
    for i in range(src.shape[0]):
        for k in range(src.shape[1]):
            dst[i, k] = src[i, k]


@nb.njit(cache=True, fastmath=True)
def _solve_small(a, b, out):
    """Solve ``a out = b`` in place for a small symmetric positive definite ``a`` (Cholesky)."""
    n = a.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = math.sqrt(s) if i == j else s / a[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * out[k]
        out[i] = s / a[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= a[k, i] * out[k]
        out[i] = s / a[i, i]


@nb.njit(cache=True, fastmath=True, inline="always")
def _modes_full_step(mode_par, u_col, x, v, xs, vs, n_body):
    """Every mode over one configured step for the held force (Eqs. 4-6), from the cached propagators.

    Every parameter is read from the one ``mode_par`` array and the voltage per column
    (gathered by the caller), so the loop vectorises; inlined (since the body step became
    its own function, the call's argument passing cost more than it saved).
    """
    for c in range(mode_par.shape[1]):
        f = mode_par[MP_GAIN, c] * u_col[c] + mode_par[MP_GRAV, c]
        q = x[n_body + c]
        qd = v[n_body + c]
        xs[c] = mode_par[MP_PHI11, c] * q + mode_par[MP_PHI12, c] * qd + mode_par[MP_G1, c] * f
        vs[c] = mode_par[MP_PHI21, c] * q + mode_par[MP_PHI22, c] * qd + mode_par[MP_G2, c] * f


@nb.njit(cache=True, fastmath=True, inline="always")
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


@nb.njit(cache=True, fastmath=True, inline="always")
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


@nb.njit(cache=True, fastmath=True, inline="always")
def _body_full_step(mode_par, jac_t, a_eff_inv, qb_grav, tau, vert, drag, x, v, xs, vs, x_out, v_out, col, rhs, acc):
    """The body over the configured step (Eqs. 9-12), from its cached matrix ``a_eff_inv``.

    Column by column over the modes' body Jacobian transposed (``jac_t``, body coordinate
    by column): every loop over the columns is contiguous and vectorises (the loops grouped
    by (leg, axis) would take a quarter of a step). Inlined: a function of its own would be
    called with some 100 scalar arguments.
    """
    n_body = jac_t.shape[0]
    _body_force(tau, mode_par, jac_t, qb_grav, vert, drag, v, vs, col, rhs)
    for d in range(n_body):
        s = 0.0
        for e in range(n_body):
            s += a_eff_inv[d, e] * rhs[e]
        acc[d] = s
    _body_motion(tau, mode_par, jac_t, mode_par[MP_G1], mode_par[MP_G2], acc, x, v, xs, vs, x_out, v_out, col)


@nb.njit(cache=True, fastmath=True, error_model="numpy", _nrt=False)
def _body_split_step(mode_par, jac_t, body_mass, qb_grav, tau, vert, drag, x, v, xs, vs, x_out, v_out, work):
    """The body over part of a step: its matrix assembled for ``tau`` and solved.

    The modes' unit force responses over ``tau`` are in ``xs``, ``vs`` from column
    ``n_cols`` on (written by the caller with the free motion).
    """
    col, rhs, acc, a_eff = work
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
    _solve_small(a_eff, rhs, acc)
    _body_motion(tau, mode_par, jac_t, xs[n_cols:], vs[n_cols:], acc, x, v, xs, vs, x_out, v_out, col)


@nb.njit(cache=True, fastmath=True, inline="always")
def _free_motion(tau, full_step, compose, prop, t, x, v, x_out, v_out, dynamics, drive, scratch):
    """Motion without contact over ``tau`` seconds from ``t`` (Eqs. 4-6 and 9-12).

    Reads the state ``x``, ``v`` and writes the state at ``t + tau`` to ``x_out``, ``v_out``,
    so that a step found to contain a touchdown is recomputed from an untouched start.

    ``full_step``: ``tau`` is the configured time step, whose propagators and body matrix
    are cached in ``mode_par`` and ``a_eff_inv``. Otherwise the propagators for ``tau`` are
    computed and stored in ``prop``, or, with ``compose``, derived from ``prop`` as the rest
    of a step whose first part ``prop`` holds (no transcendental function evaluated).
    ``dynamics``, ``drive`` and ``scratch`` are the tuples :func:`advance` bundles.
    """
    mode_par, mode_leg, jac_t, a_eff_inv, body_mass, qb_grav, scalars = dynamics
    wave_kind, wave_par, table_t, table_v, table_n, wave_state = drive
    u_old, n_edge, edges, edge_du, xs, vs, rhs, acc, a_eff, col = scratch
    n_body = a_eff_inv.shape[0]
    n_cols = mode_par.shape[1]
    n_legs = wave_kind.shape[0]
    max_edges = edges.shape[1]
    vert = int(scalars[S_VERT])
    drag = scalars[S_DRAG]
    t1 = t + tau
    # actuation: held value over the interval, plus the switching edges inside it
    for j in range(n_legs):
        n_edge[j] = 0
        if wave_kind[j] == WAVE_SINE:  # smooth waveform: midpoint hold, O(tau^2)
            u_old[j] = voltage(wave_kind[j], wave_par[j], table_t[j], table_v[j], table_n[j], t + 0.5 * tau)
            continue
        if not (wave_state[j, 1] > t):  # stale: re-read the waveform at t
            wave_state[j, 0] = voltage(wave_kind[j], wave_par[j], table_t[j], table_v[j], table_n[j], t)
            te, after = next_switch(wave_kind[j], wave_par[j], table_t[j], table_v[j], table_n[j], t)
            wave_state[j, 1] = te
            wave_state[j, 2] = after
        u_old[j] = wave_state[j, 0]
        while wave_state[j, 1] < t1:
            te = wave_state[j, 1]
            after = wave_state[j, 2]
            e = n_edge[j]
            if e < max_edges:
                edges[j, e] = te
                edge_du[j, e] = after - wave_state[j, 0]
                n_edge[j] = e + 1
            wave_state[j, 0] = after
            te_next, after_next = next_switch(wave_kind[j], wave_par[j], table_t[j], table_v[j], table_n[j], te)
            wave_state[j, 1] = te_next
            wave_state[j, 2] = after_next
    # leg modes, exact over the interval for the held force (Eqs. 4-6)
    if full_step:
        for c in range(n_cols):
            col[c] = u_old[mode_leg[c]]
        _modes_full_step(mode_par, col, x, v, xs, vs, n_body)
    else:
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
            xs[c + n_cols] = g1  # keep this interval's unit responses for the coupling below
            vs[c + n_cols] = g2
    # switching edges inside the interval: the exact response to each force jump from its instant
    per_leg = n_cols // n_legs
    for j in range(n_legs):
        for e in range(n_edge[j]):
            for c in range(j * per_leg, (j + 1) * per_leg):
                gain = mode_par[MP_GAIN, c]
                _, _, _, _, e1, e2 = propagator(mode_par[MP_K, c], mode_par[MP_B, c], t1 - edges[j, e])
                xs[c] += e1 * gain * edge_du[j, e]
                vs[c] += e2 * gain * edge_du[j, e]
    # body: generalized momentum changes by external forces only (Eqs. 9-12)
    if n_body == 0:
        for c in range(n_cols):
            x_out[c] = xs[c]
            v_out[c] = vs[c]
        return
    if full_step:
        _body_full_step(mode_par, jac_t, a_eff_inv, qb_grav, tau, vert, drag, x, v, xs, vs, x_out, v_out, col, rhs, acc)
    else:
        _body_split_step(
            mode_par, jac_t, body_mass, qb_grav, tau, vert, drag, x, v, xs, vs, x_out, v_out, (col, rhs, acc, a_eff)
        )


@nb.njit(cache=True, fastmath=True, inline="always")
def _lu_factor(a, m, piv):
    """LU factorization with partial pivoting of ``a[:m, :m]`` in place; False if singular."""
    for col in range(m):
        p = col
        best = abs(a[col, col])
        for r in range(col + 1, m):
            if abs(a[r, col]) > best:
                best = abs(a[r, col])
                p = r
        if not best > 0.0:
            return False
        piv[col] = p
        if p != col:
            for c in range(m):
                a[col, c], a[p, c] = a[p, c], a[col, c]
        inv = 1.0 / a[col, col]
        for r in range(col + 1, m):
            f = a[r, col] * inv
            a[r, col] = f
            for c in range(col + 1, m):
                a[r, c] -= f * a[col, c]
    return True


@nb.njit(cache=True, fastmath=True, inline="always")
def _lu_solve(a, m, piv, b):
    """Solve ``a x = b`` in place from :func:`_lu_factor`'s factors."""
    for i in range(m):
        p = piv[i]
        if p != i:
            b[i], b[p] = b[p], b[i]
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * b[k]
        b[i] = s
    for i in range(m - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, m):
            s -= a[i, k] * b[k]
        b[i] = s / a[i, i]


@nb.njit(cache=True)
def exact_workspace(n_legs: int) -> tuple:
    """The arrays :func:`_exact_contacts` keeps between solves: the feet's statuses and the kept inverses."""
    return (
        np.zeros(n_legs, dtype=np.int8),  # status of each foot in the solve at hand
        np.zeros((EXACT_SLOTS + 1, n_legs), dtype=np.int8),  # the status each slot was factored for
        np.full(EXACT_SLOTS + 1, -1, dtype=np.int64),  # its hash (-1: empty; always so for the last, mixed one)
        np.zeros(1, dtype=np.int64),  # the slot to fill next (the oldest)
        np.zeros((EXACT_SLOTS + 1, 2 * n_legs, 2 * n_legs)),  # the inverse of each slot's system
        np.zeros((2 * n_legs, 2 * n_legs)),  # a system being inverted: its LU factors
        np.zeros((EXACT_SLOTS + 1, 2 * n_legs), dtype=np.int64),  # the contact row of each unknown
        np.zeros(EXACT_SLOTS + 1, dtype=np.int64),  # the number of unknowns
        np.zeros((3, 2 * n_legs)),  # right-hand side, solution, a column of the inverse
        np.full(n_legs, ST_OFF, dtype=np.int8),  # each foot's status in the last solve: the next guess
        np.zeros(2 * n_legs, dtype=np.int64),  # assembly: the row a sliding foot's friction is on
        np.zeros(2 * n_legs),  # assembly: its share of the normal impulse
        np.zeros(2 * n_legs, dtype=np.int64),  # the pivots of the system being inverted
    )


@nb.njit(cache=True, fastmath=True, inline="always")
def _exact_contacts(n_active, active_list, vfeet, target, delassus, cf, inv_diag, lam, exact, kind):
    """The contact impulses (Eqs. 7-8) solved exactly by active sets; False to leave them to Gauss-Seidel.

    ``delassus[k, i]`` is the velocity change of contact row ``i`` per unit impulse on row
    ``k`` (symmetric for an impact's or a held force's operator; not for a ``MIXED`` one).

    Each active foot's status is guessed as it was in the last solve (a new one pressed and
    stuck): a pressed foot's normal row reaches its target (restitution or rest), a stuck
    foot's tangential row rest, a sliding foot's friction impulse is +-c_f times its normal
    one, and a foot apart takes no impulse. That is a linear system in the Delassus matrix.
    The status changes a few times a cycle and returns to a few patterns, so the
    inverses of the last ``EXACT_SLOTS`` statuses' systems are kept, and a step mostly costs
    one small matrix product instead of Gauss-Seidel sweeps (3.8 feet, 3 sweeps at 130 Hz)
    or two triangular solves, whose back substitution is a chain of dependent divisions.
    The solution stands if it is what the status assumed: no foot pulled, every stuck foot
    inside its friction cone, every sliding foot's friction opposing its slip, no foot apart
    approaching. Otherwise every foot that broke its status takes the other one and the
    system is solved again, ``EXACT_ATTEMPTS`` times at most. A ``MIXED`` solve's system is
    factored into the last slot for that solve alone and solved by its factors.
    """
    status, slot_status, slot_key, slot_next, slot_inv, lu, slot_unknown, slot_m = exact[:8]
    vectors, last, carried, coef, piv = exact[8:]
    rhs, solution, column = vectors[0], vectors[1], vectors[2]
    n_legs = status.shape[0]
    n_rows = 2 * n_legs
    n_slots = slot_key.shape[0] - 1  # the kept ones; the last is the mixed solves'
    keep = kind != MIXED
    for j in range(n_legs):
        status[j] = ST_OFF
    pressed = ST_STICK if cf > 0.0 else ST_SLIDE_POS  # without friction nothing sticks: no tangential impulse
    for a in range(n_active):
        j = active_list[a]
        status[j] = last[j] if last[j] != ST_OFF and last[j] != ST_STICK else pressed
    for _ in range(EXACT_ATTEMPTS):
        key = 0
        for j in range(n_legs):  # a hash of the status (wraps around for many legs; slots compare in full)
            key = key * 5 + (status[j] + 1)
        key = 2 * key + kind  # an impact's system and a held force's differ
        slot = -1 if keep else n_slots
        for q in range(n_slots if keep else 0):
            if slot_key[q] == key:
                same = True
                for j in range(n_legs):
                    if slot_status[q, j] != status[j]:
                        same = False
                if same:
                    slot = q
                    break
        if slot < 0 or not keep:  # a status not seen lately: assemble its system and factor it into the oldest slot
            if keep:
                slot = slot_next[0]
                slot_next[0] = (slot + 1) % n_slots
                slot_key[slot] = -1
            unknown = slot_unknown[slot]
            m = 0
            for a in range(n_active):  # the unknowns: each pressed foot's normal impulse, a stuck one's friction
                j = active_list[a]
                if status[j] != ST_APART:
                    unknown[m] = 2 * j
                    m += 1
                    if status[j] == ST_STICK:
                        unknown[m] = 2 * j + 1
                        m += 1
            for c in range(m):  # a sliding foot's normal impulse carries its friction, +-c_f of it
                k = unknown[c]
                st = status[k // 2]
                sliding = k % 2 == 0 and st != ST_STICK
                carried[c] = k + 1 if sliding else k
                coef[c] = (cf if st == ST_SLIDE_POS else -cf) if sliding else 0.0
            for c in range(m):
                d_col = delassus[unknown[c]]
                d_carried = delassus[carried[c]]
                for r in range(m):
                    lu[r, c] = d_col[unknown[r]] + coef[c] * d_carried[unknown[r]]
            if not _lu_factor(lu, m, piv):
                return False
            slot_m[slot] = m
            if keep:
                inverse = slot_inv[slot]
                for c in range(m):  # kept as its inverse: a solve is then one product, no chain of divisions
                    for r in range(m):
                        column[r] = 1.0 if r == c else 0.0
                    _lu_solve(lu, m, piv, column)
                    for r in range(m):
                        inverse[r, c] = column[r]
                for j in range(n_legs):
                    slot_status[slot, j] = status[j]
                slot_key[slot] = key
        m = slot_m[slot]
        unknown = slot_unknown[slot]
        inverse = slot_inv[slot]
        for r in range(m):
            row = unknown[r]
            rhs[r] = (target[row // 2] if row % 2 == 0 else 0.0) - vfeet[row]
        if keep:
            for r in range(m):
                total = 0.0
                for c in range(m):
                    total += inverse[r, c] * rhs[c]
                solution[r] = total
        else:
            for r in range(m):
                solution[r] = rhs[r]
            _lu_solve(lu, m, piv, solution)
        for a in range(n_active):
            j = active_list[a]
            lam[2 * j] = 0.0
            lam[2 * j + 1] = 0.0
        for r in range(m):
            lam[unknown[r]] = solution[r]
        for a in range(n_active):
            j = active_list[a]
            st = status[j]
            if st == ST_SLIDE_POS or st == ST_SLIDE_NEG:
                lam[2 * j + 1] = (1.0 if st == ST_SLIDE_POS else -1.0) * cf * lam[2 * j]
        broken = False
        for a in range(n_active):
            j = active_list[a]
            kn = 2 * j
            kt = kn + 1
            st = status[j]
            if st == ST_APART:  # no impulse: it must not approach faster than its target allows
                v_n = vfeet[kn]
                for i in range(n_rows):  # inactive rows hold zero impulse
                    v_n += delassus[i, kn] * lam[i]
                if v_n < target[j] - PGS_TOLERANCE:
                    status[j] = pressed
                    broken = True
            elif lam[kn] * delassus[kn, kn] < -PGS_TOLERANCE:  # the ground would pull
                status[j] = ST_APART
                broken = True
            elif st == ST_STICK:
                if abs(lam[kt]) > cf * lam[kn] + PGS_TOLERANCE * inv_diag[kt]:  # outside the friction cone
                    status[j] = ST_SLIDE_POS if lam[kt] > 0.0 else ST_SLIDE_NEG
                    broken = True
            elif cf > 0.0:  # (without friction a slip of either sign is consistent)
                v_t = vfeet[kt]
                for i in range(n_rows):
                    v_t += delassus[i, kt] * lam[i]
                if (1.0 if st == ST_SLIDE_POS else -1.0) * v_t > PGS_TOLERANCE:  # friction would drive the slip
                    status[j] = ST_STICK
                    broken = True
        if not broken:
            return True
    for a in range(n_active):  # what the rejected solves left
        j = active_list[a]
        lam[2 * j] = 0.0
        lam[2 * j + 1] = 0.0
    return False


@nb.njit(cache=True, fastmath=True, inline="always")
def _gauss_seidel(n_active, active_list, contact_state, lam_warm, lam, vfeet, target, delassus, inv_diag, cf, pull_off):
    """Projected Gauss-Seidel over the active feet's rows (Eqs. 7-8), warm-started.

    ``lam`` is zero on entry; a foot resting since the last solve starts from the impulse it
    had then. ``delassus`` is impulse by row, as :func:`_exact_contacts` takes it.
    """
    n_rows = vfeet.shape[0]
    for a in range(n_active):
        j = active_list[a]
        if contact_state[j] == 1 and target[j] == 0.0:
            for k in range(2 * j, 2 * j + 2):
                lk = lam_warm[k]
                if lk != 0.0:
                    lam[k] = lk
                    row = delassus[k]  # impulse k's effect on every row
                    for i in range(n_rows):  # all rows (contiguous); inactive rows go unread
                        vfeet[i] += row[i] * lk
    for _ in range(PGS_ITERATIONS):
        change = 0.0
        for a in range(n_active):
            j = active_list[a]
            kn = 2 * j
            kt = kn + 1
            # the normal row, then the tangential one with the normal change seen through the
            # foot's own 2x2 block: both in registers, and one update of the other rows after
            # them (the same Gauss-Seidel sequence, without a store and reload between the two)
            dl_n = (target[j] - vfeet[kn]) * inv_diag[kn]
            new = _greater(-pull_off, lam[kn] + dl_n)
            dl_n = new - lam[kn]
            lam[kn] = new
            dl_t = -(vfeet[kt] + delassus[kn, kt] * dl_n) * inv_diag[kt]  # row kt's change by impulse kn
            bound = cf * (new + pull_off)
            new = _lesser(bound, _greater(-bound, lam[kt] + dl_t))
            dl_t = new - lam[kt]
            lam[kt] = new
            if dl_n != 0.0 or dl_t != 0.0:
                row_n = delassus[kn]
                row_t = delassus[kt]
                for i in range(n_rows):
                    vfeet[i] += row_n[i] * dl_n + row_t[i] * dl_t
                change = _greater(change, _greater(abs(dl_n * row_n[kn]), abs(dl_t * row_t[kt])))
        if change < PGS_TOLERANCE:
            break


@nb.njit(cache=True, fastmath=True, inline="always")
def _resolve_contacts(t_now, dt, late, touch_leg, x, v, geometry, record, work):
    """Contact impulses at ``t_now`` (Eqs. 7-8); ``late``: penetrations happened inside the step.

    ``dt`` is the interval the impulses act over (for the adhesion bound and late timing).

    ``touch_leg`` (or -1) is a foot known to be touching down now, whatever the small
    error of its interpolated touchdown time leaves of its height.

    A foot resting since the interval began took its force over the interval: over a whole
    step its impulse acts through the held response; over part of one (the step split at a
    touchdown) through the impact's response and the held one's in proportion to the part
    (both agree to first order in the interval, so the damper's ``b dt / 2`` is kept), in a
    ``MIXED`` solve, as when resting feet and an impact meet in one solve.

    With ``late``, a foot found below ground is taken to have touched down ``h / v_z``
    ago, and moves on with its new velocity for that time (first-order impact timing).
    ``geometry``, ``record`` and ``work`` are the tuples :func:`advance` bundles.
    """
    foot_jz, foot_jy, clearance, contact_response, delassus, scalars, n_modes = geometry
    contact_state, in_contact, imp_acc, events, event_count, lam_warm = record
    lam, vfeet, target, v_before, tau, active, active_list, foot_h, foot_vy, foot_vz, inv_diags, exact = work[:12]
    mixed_operator, mixed_inv_diag, held_share = work[12:]
    n_legs = foot_jz.shape[0]
    n_body = foot_jz.shape[1]
    n_gen = x.shape[0]
    cr = scalars[S_CR]
    cf = scalars[S_CF]
    v_rest = scalars[S_VREST]
    slop = scalars[S_SLOP]
    pull_off = scalars[S_ADHESION] * dt  # largest tensile impulse an attached foot takes
    n_active = 0
    share = dt / scalars[S_DT]  # of a whole step's held force, what a resting foot's impulse is
    held = share == 1.0  # a full step's forces: held, unless a foot lands
    resting = False
    for j in range(n_legs):
        h = foot_h[j]
        vy = foot_vy[j]
        vz = foot_vz[j]
        active[j] = h < 0.0 or (h < slop and vz < 0.0) or (j == touch_leg and vz < 0.0)
        if pull_off > 0.0 and contact_state[j] == 1 and h < slop + _greater(vz, 0.0) * dt:
            # attached: separating takes the pull-off force. The foot rose by about
            # v_z dt / 2 during the step, before the impulse could hold it; that rise
            # alone (it grows as dt^2) must not count as separation
            active[j] = True
        lam[2 * j] = 0.0
        lam[2 * j + 1] = 0.0
        if not active[j]:
            lam_warm[2 * j] = 0.0
            lam_warm[2 * j + 1] = 0.0
            vfeet[2 * j] = 0.0  # the dense row updates below touch it; keep it bounded
            vfeet[2 * j + 1] = 0.0
        if active[j]:
            active_list[n_active] = j
            n_active += 1
            vfeet[2 * j] = vz
            vfeet[2 * j + 1] = vy
            v_before[j] = vz
            # restitution for an impact: a foot landing now, or late. A foot in contact since
            # the interval began approaches by what its held force would have stopped (a dt),
            # no impact: plastic, whatever the step
            impact = contact_state[j] == 0 or j == touch_leg
            target[j] = -cr * vz if impact and vz < -v_rest else 0.0
            tau[j] = _lesser(dt, h / vz) if (late and h < 0.0 and vz < 0.0) else 0.0
            if impact or target[j] != 0.0:
                held = False
                held_share[j] = 0.0
            else:
                resting = True
                held_share[j] = share
    if n_active == 0:
        return
    kind = HELD if held else (MIXED if resting else IMPACT)
    response = contact_response[HELD if held else IMPACT]
    moved = contact_response[HELD_POSITION]
    if kind == MIXED:  # each foot's impulse by its own response: by rows, impulse by impulse
        n_rows = mixed_operator.shape[0]
        for a in range(n_active):
            j = active_list[a]
            w = held_share[j]
            for k in range(2 * j, 2 * j + 2):
                by_impact = delassus[IMPACT, k]
                by_held = delassus[HELD, k]
                row = mixed_operator[k]
                for i in range(n_rows):
                    row[i] = by_impact[i] + w * (by_held[i] - by_impact[i])
                mixed_inv_diag[k] = 1.0 / row[k]
        operator = mixed_operator
        inv_diag = mixed_inv_diag
    else:
        operator = delassus[kind]
        inv_diag = inv_diags[kind]
    if pull_off > 0.0 or not _exact_contacts(
        n_active, active_list, vfeet, target, operator, cf, inv_diag, lam, exact, kind
    ):
        _gauss_seidel(
            n_active, active_list, contact_state, lam_warm, lam, vfeet, target, operator, inv_diag, cf, pull_off
        )
    last = exact[EXACT_LAST_STATUS]
    for j in range(n_legs):
        last[j] = ST_OFF
    for a in range(n_active):  # each foot's status, the next solve's guess
        j = active_list[a]
        l_n = lam[2 * j]
        l_t = lam[2 * j + 1]
        if not l_n > 0.0:
            last[j] = ST_APART
        elif abs(l_t) >= cf * l_n * (1.0 - 1e-9) and cf > 0.0:
            last[j] = ST_SLIDE_POS if l_t > 0.0 else ST_SLIDE_NEG
        else:
            last[j] = ST_STICK
    for a in range(n_active):
        j = active_list[a]
        kn = 2 * j
        l_n = lam[kn]
        l_t = lam[kn + 1]
        lam_warm[kn] = l_n
        lam_warm[kn + 1] = l_t
        row_n = response[kn]
        row_t = response[kn + 1]
        # how long an impulse has moved positions: a late impact since it happened (the
        # normal one of a resting foot so too, which puts the foot back on the ground).
        # Friction held over the step moves them by its own response (about dt / 2 times
        # the velocity's; with exactly that, a robot held by friction crept); on a foot in
        # contact through a split step's interval it acted all along, as a constant force
        # would, by half the interval (without this a stuck foot crept by a dt^2 / 2 a step)
        x_n = l_n * tau[j]
        w = held_share[j]  # (1 for every foot of a HELD solve, 0 for every foot of an IMPACT one)
        if w == 1.0:
            at_t = moved[kn + 1]
            x_t = l_t
        else:
            at_t = row_t
            x_t = l_t * (0.5 * dt if contact_state[j] == 1 else tau[j])
        if kind == MIXED and w != 0.0:  # (an impact's rows are the impact's alone)
            held_n = contact_response[HELD, kn]
            held_t = contact_response[HELD, kn + 1]
            for g in range(n_gen):
                v[g] += (row_n[g] + w * (held_n[g] - row_n[g])) * l_n + (row_t[g] + w * (held_t[g] - row_t[g])) * l_t
                x[g] += row_n[g] * x_n + at_t[g] * x_t
        else:
            for g in range(n_gen):  # both rows in one pass
                v[g] += row_n[g] * l_n + row_t[g] * l_t
                x[g] += row_n[g] * x_n + at_t[g] * x_t
    # position projection (moves no velocity): remove penetration past the slop, and an
    # attached foot's rise within the step where adhesion holds it
    for _ in range(4):
        worst = 0.0
        for a in range(n_active):
            j = active_list[a]
            h, _, _, _, _, _, _ = _foot_state(x, v, j, n_body, n_modes, foot_jz, foot_jy, clearance)
            held = pull_off > 0.0 and contact_state[j] == 1 and lam[2 * j] > -pull_off
            if h < -slop or (held and h > slop):
                mu = ((-slop if h < 0.0 else slop) - h) / delassus[IMPACT, 2 * j, 2 * j]
                row = contact_response[IMPACT, 2 * j]
                for g in range(n_gen):
                    x[g] += row[g] * mu
                worst = _greater(worst, abs(h) - slop)
        if worst < 0.01 * slop:
            break
    for a in range(n_active):
        j = active_list[a]
        if lam[2 * j] > 0.0 or (lam[2 * j] < 0.0 and lam[2 * j] > -pull_off):  # pressed, or held by adhesion
            in_contact[j] = True
            imp_acc[j, 0] += lam[2 * j]
            imp_acc[j, 1] += lam[2 * j + 1]
            if contact_state[j] == 0 and event_count[0] < events.shape[0]:
                ev = event_count[0]
                events[ev, 0] = t_now - tau[j]
                events[ev, 1] = j
                events[ev, 2] = v_before[j]
                events[ev, 3] = lam[2 * j]
                events[ev, 4] = lam[2 * j + 1]
                event_count[0] += 1
            contact_state[j] = 1


@nb.njit(cache=True, fastmath=True, nogil=True)  # nogil: a node's other threads run while it steps
def advance(
    n_steps,
    record_every,
    t_state,
    x,
    v,
    path,
    mode_par,
    mode_leg,
    mode_jac,
    a_eff_inv,
    body_mass,
    qb_grav,
    foot_jz,
    foot_jy,
    clearance,
    contact_response,
    delassus,
    scalars,
    wave_kind,
    wave_par,
    table_t,
    table_v,
    table_n,
    wave_state,
    rec_t,
    rec_body_x,
    rec_body_v,
    rec_path,
    rec_foot,
    rec_contact,
    rec_impulse,
    rec_voltage,
    events,
    event_count,
    dof_map,
    contact_state,
    lam_warm,
):
    """Advance one robot ``n_steps`` steps; record every ``record_every`` steps.

    A foot that lands inside a step (approaching faster than the resting threshold)
    splits the step at its touchdown instant, so impacts are resolved when they happen,
    not at the end of the step. Returns the number of samples written. ``t_state[0]``
    (time), ``x``, ``v``, ``path``, ``wave_state`` (per leg: voltage now, next switching
    time, voltage after it; a next time of -inf forces a re-read) and ``contact_state``
    are updated in place.
    """
    n_body = a_eff_inv.shape[0]
    n_cols = mode_par.shape[1]
    n_legs = foot_jz.shape[0]
    n_modes = n_cols // (2 * n_legs)
    n_gen = x.shape[0]
    u_old = np.zeros(n_legs)
    n_edge = np.zeros(n_legs, dtype=np.int64)
    edges = np.zeros((n_legs, 8))
    edge_du = np.zeros((n_legs, 8))
    xs = np.zeros(2 * n_cols)
    vs = np.zeros(2 * n_cols)
    rhs = np.zeros(n_body)
    acc = np.zeros(n_body)
    lam = np.zeros(2 * n_legs)
    vfeet = np.zeros(2 * n_legs)
    target = np.zeros(n_legs)
    v_before = np.zeros(n_legs)
    tau = np.zeros(n_legs)
    active = np.zeros(n_legs, dtype=np.bool_)
    active_list = np.zeros(n_legs, dtype=np.int64)
    in_contact = np.zeros(n_legs, dtype=np.bool_)
    imp_acc = np.zeros((n_legs, 2))
    foot_h = np.zeros(n_legs)
    foot_vy = np.zeros(n_legs)
    foot_vz = np.zeros(n_legs)
    prop = np.zeros((6, n_cols))
    a_eff = np.zeros((n_body, n_body))
    x_buf = np.zeros(n_gen)
    v_buf = np.zeros(n_gen)
    ws0 = np.zeros(wave_state.shape)
    jac_t = np.ascontiguousarray(mode_jac.T)  # body coordinate by column: contiguous over the columns
    dynamics = (mode_par, mode_leg, jac_t, a_eff_inv, body_mass, qb_grav, scalars)
    drive = (wave_kind, wave_par, table_t, table_v, table_n, wave_state)
    col = np.zeros(n_cols)
    scratch = (u_old, n_edge, edges, edge_du, xs, vs, rhs, acc, a_eff, col)
    geometry = (foot_jz, foot_jy, clearance, contact_response, delassus, scalars, n_modes)
    record = (contact_state, in_contact, imp_acc, events, event_count, lam_warm)
    # the Delassus matrices are constant: their diagonals inverted once, not per step
    inv_diag = np.empty((delassus.shape[0], 2 * n_legs))
    for kind in range(delassus.shape[0]):
        for k in range(2 * n_legs):
            inv_diag[kind, k] = 1.0 / delassus[kind, k, k]
    exact = exact_workspace(n_legs)
    mixed = (np.zeros((2 * n_legs, 2 * n_legs)), np.ones(2 * n_legs), np.zeros(n_legs))
    work = (lam, vfeet, target, v_before, tau, active, active_list, foot_h, foot_vy, foot_vz, inv_diag, exact) + mixed
    recording = (rec_t, rec_body_x, rec_body_v, rec_path, rec_foot, rec_contact, rec_impulse, rec_voltage, dof_map)
    buffers = (x_buf, v_buf, ws0, prop)
    return _steps(
        n_steps, record_every, t_state, x, v, path, buffers, dynamics, drive, scratch, geometry, record, work, recording
    )


@nb.njit(cache=True, fastmath=True, error_model="numpy", _nrt=False)
def _steps(
    n_steps, record_every, t_state, x, v, path, buffers, dynamics, drive, scratch, geometry, record, work, recording
):
    """The step loop of :func:`advance`, which allocates its work arrays and bundles them.

    Compiled without numba's reference counting (nothing is allocated here): with it,
    the array views and tuples of the inlined helpers cost an atomic increment and
    decrement each, about half the step time.
    """
    x_buf, v_buf, ws0, prop = buffers
    mode_par, mode_leg, jac_t, a_eff_inv, body_mass, qb_grav, scalars = dynamics
    wave_kind, wave_par, table_t, table_v, table_n, wave_state = drive
    foot_jz, foot_jy, clearance, contact_response, delassus, _, n_modes = geometry
    contact_state, in_contact, imp_acc, events, event_count, lam_warm = record
    foot_h, foot_vy, foot_vz = work[7], work[8], work[9]
    rec_t, rec_body_x, rec_body_v, rec_path, rec_foot, rec_contact, rec_impulse, rec_voltage, dof_map = recording
    dt = scalars[S_DT]
    n_body = a_eff_inv.shape[0]
    n_legs = foot_jz.shape[0]
    yaw = int(scalars[S_YAW])
    fwd = int(scalars[S_FWD])
    ground = scalars[S_GROUND] > 0.5
    v_rest = scalars[S_VREST]
    heading_cos = math.cos(path[P_HEADING])
    heading_sin = math.sin(path[P_HEADING])
    n_rec = 0
    cur_x, cur_v, nxt_x, nxt_v = x, v, x_buf, v_buf  # the state now; the end of a (sub)step
    swapped = False
    for step in range(n_steps):
        t = t_state[0]
        t_end = t + dt
        for j in range(n_legs):
            in_contact[j] = False
        remaining = dt
        splits = 0
        prop_from_start = False  # prop holds the first part of this step: the rest composes
        while True:
            full = remaining == dt
            if ground and splits < n_legs:
                for j in range(n_legs):  # the waveforms' state moves only at an edge (never for a sine)
                    if wave_kind[j] != WAVE_SINE and not (wave_state[j, 1] > t and wave_state[j, 1] >= t + remaining):
                        _copy_rows(wave_state, ws0)
                        break
            _free_motion(
                remaining, full, prop_from_start, prop, t, cur_x, cur_v, nxt_x, nxt_v, dynamics, drive, scratch
            )
            if not ground:
                break
            # earliest touchdown of a foot that was in the air and is below ground now: it
            # crossed the ground inside the interval, whose ends bracket the instant
            first = remaining
            touch = -1
            for j in range(n_legs):
                h, _, _, _, _, vy, vz = _foot_state(nxt_x, nxt_v, j, n_body, n_modes, foot_jz, foot_jy, clearance)
                foot_h[j] = h
                foot_vy[j] = vy
                foot_vz[j] = vz
                if splits < n_legs and contact_state[j] == 0 and h < 0.0:
                    h0, _, _, _, _, _, vz0 = _foot_state(cur_x, cur_v, j, n_body, n_modes, foot_jz, foot_jy, clearance)
                    if h0 > 0.0 and (vz < -v_rest or vz0 < -v_rest):
                        tc = remaining * _hermite_root(h0, vz0 * remaining, h, vz * remaining)
                        if tc < first:
                            first = tc
                            touch = j
            prop_from_start = False
            if first < remaining - 1e-3 * dt and first > 1e-3 * dt:
                _copy_rows(ws0, wave_state)
                _free_motion(first, False, False, prop, t, cur_x, cur_v, nxt_x, nxt_v, dynamics, drive, scratch)
                lo = 0.0
                hi = remaining
                for _ in range(TOUCHDOWN_ITERATIONS):  # Newton on the exact free motion, kept in the bracket
                    h, _, _, _, _, _, vz = _foot_state(
                        nxt_x, nxt_v, touch, n_body, n_modes, foot_jz, foot_jy, clearance
                    )
                    if abs(h) <= TOUCHDOWN_TOLERANCE_M:
                        break
                    better, lo, hi = _bracketed_newton(first, h, vz, lo, hi)
                    if not (better > 1e-3 * dt and better < remaining - 1e-3 * dt):
                        break
                    first = better
                    _copy_rows(ws0, wave_state)
                    _free_motion(first, False, False, prop, t, cur_x, cur_v, nxt_x, nxt_v, dynamics, drive, scratch)
                prop_from_start = splits == 0
                t += first
                remaining -= first
                splits += 1
                for j in range(n_legs):
                    h, _, _, _, _, vy, vz = _foot_state(nxt_x, nxt_v, j, n_body, n_modes, foot_jz, foot_jy, clearance)
                    foot_h[j] = h
                    foot_vy[j] = vy
                    foot_vz[j] = vz
                _resolve_contacts(t, first, False, touch, nxt_x, nxt_v, geometry, record, work)
                cur_x, cur_v, nxt_x, nxt_v = nxt_x, nxt_v, cur_x, cur_v
                swapped = not swapped
                continue
            _resolve_contacts(t_end, remaining, True, -1, nxt_x, nxt_v, geometry, record, work)
            break
        cur_x, cur_v, nxt_x, nxt_v = nxt_x, nxt_v, cur_x, cur_v
        swapped = not swapped
        for j in range(n_legs):
            contact_state[j] = 1 if in_contact[j] else 0
        # ---- world path (x, y, heading) from forward speed and yaw rate
        vf = cur_v[fwd] if fwd >= 0 else 0.0
        wz = cur_v[yaw] if yaw >= 0 else 0.0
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
        t_state[0] = t_end
        # ---- record
        if record_every > 0 and (step + 1) % record_every == 0:
            heading_cos = math.cos(path[P_HEADING])  # re-anchored: no drift from the rotations
            heading_sin = math.sin(path[P_HEADING])
            r = n_rec
            if r < rec_t.shape[0]:
                rec_t[r] = t_end
                for d in range(5):
                    rec_body_x[r, d] = 0.0
                    rec_body_v[r, d] = 0.0
                for d in range(n_body):
                    rec_body_x[r, dof_map[d]] = cur_x[d]
                    rec_body_v[r, dof_map[d]] = cur_v[d]
                for k in range(4):
                    rec_path[r, k] = path[k]
                for j in range(n_legs):
                    h, yr, zr, vyr, vzr, vy, vz = _foot_state(
                        cur_x, cur_v, j, n_body, n_modes, foot_jz, foot_jy, clearance
                    )
                    rec_foot[r, j, F_Y_REL] = yr
                    rec_foot[r, j, F_Z_REL] = zr
                    rec_foot[r, j, F_VY_REL] = vyr
                    rec_foot[r, j, F_VZ_REL] = vzr
                    rec_foot[r, j, F_HEIGHT] = h
                    rec_foot[r, j, F_VY_GROUND] = vy
                    rec_foot[r, j, F_VZ_GROUND] = vz
                    rec_contact[r, j] = contact_state[j]
                    rec_impulse[r, j, 0] = imp_acc[j, 0]
                    rec_impulse[r, j, 1] = imp_acc[j, 1]
                    imp_acc[j, 0] = 0.0
                    imp_acc[j, 1] = 0.0
                    rec_voltage[r, j] = voltage(wave_kind[j], wave_par[j], table_t[j], table_v[j], table_n[j], t_end)
                n_rec += 1
    if swapped:  # the last state is in the scratch buffers
        _copy(cur_x, x)
        _copy(cur_v, v)
    return n_rec


@nb.njit(cache=True, parallel=True)
def advance_batch(
    n_steps,
    t_state,
    x,
    v,
    path,
    mode_par,
    mode_leg,
    mode_jac,
    a_eff_inv,
    body_mass,
    qb_grav,
    foot_jz,
    foot_jy,
    clearance,
    contact_response,
    delassus,
    scalars,
    wave_kind,
    wave_par,
    table_t,
    table_v,
    table_n,
    wave_state,
    dof_map,
    contact_state,
    lam_warm,
    odometry_marks,
    mark_step,
):
    """Advance a batch of robots (leading axis) in parallel without time series.

    ``odometry_marks[b]`` receives the forward odometry of robot ``b`` at step
    ``mark_step`` (the end of the transient), so the mean speed after it follows.
    """
    n_batch = x.shape[0]
    n_legs = foot_jz.shape[1]
    for bi in nb.prange(n_batch):
        rec_t = np.zeros(0)
        rec5 = np.zeros((0, 5))
        rec4 = np.zeros((0, 4))
        recf = np.zeros((0, n_legs, N_FOOT_REC))
        recc = np.zeros((0, n_legs), dtype=np.int8)
        reci = np.zeros((0, n_legs, 2))
        recv = np.zeros((0, n_legs))
        ev = np.zeros((1, 5))
        evc = np.zeros(1, dtype=np.int64)
        for part in range(2):
            steps = mark_step if part == 0 else n_steps - mark_step
            advance(
                steps,
                0,
                t_state[bi],
                x[bi],
                v[bi],
                path[bi],
                mode_par[bi],
                mode_leg[bi],
                mode_jac[bi],
                a_eff_inv[bi],
                body_mass[bi],
                qb_grav[bi],
                foot_jz[bi],
                foot_jy[bi],
                clearance[bi],
                contact_response[bi],
                delassus[bi],
                scalars[bi],
                wave_kind[bi],
                wave_par[bi],
                table_t[bi],
                table_v[bi],
                table_n[bi],
                wave_state[bi],
                rec_t,
                rec5,
                rec5,
                rec4,
                recf,
                recc,
                reci,
                recv,
                ev,
                evc,
                dof_map[bi],
                contact_state[bi],
                lam_warm[bi],
            )
            if part == 0:
                odometry_marks[bi] = path[bi, P_ODOM]
