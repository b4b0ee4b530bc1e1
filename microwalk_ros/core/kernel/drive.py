"""The drive (Eq. 1's voltage per leg): square, sine and piecewise-constant waveforms.

:func:`voltage` is the one definition of a waveform's level; the command parser and the
driver node read levels through it too, so an edge instant means the same everywhere.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .layout import (
    FASTMATH,
    W_AMP,
    W_DUTY,
    W_FREQ,
    W_OFFSET,
    W_PHASE,
    WAVE_SINE,
    WAVE_SQUARE,
    WAVE_TABLE,
    WS_NEXT_T,
    WS_NEXT_V,
    WS_NOW,
)


@nb.njit(cache=True)
def voltage(kind: int, par: np.ndarray, table_t: np.ndarray, table_v: np.ndarray, n_table: int, t: float) -> float:
    """Voltage of one leg at time ``t`` (right-continuous at square-wave edges).

    A square wave's level is the one before its next switching instant, from the same
    arithmetic that finds that instant (:func:`next_switch`): read from the phase
    fraction instead, the level at an edge instant rounds to the level before the edge
    for some edges, and a step starting there loses the edge for half a period.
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
def leg_voltage(drive, j, t):
    """:func:`voltage` of leg ``j`` of a :class:`~.layout.Drive`."""
    return voltage(drive.kind[j], drive.par[j], drive.table_t[j], drive.table_v[j], drive.table_n[j], t)


@nb.njit(cache=True, inline="always")
def leg_next_switch(drive, j, t):
    """:func:`next_switch` of leg ``j`` of a :class:`~.layout.Drive`."""
    return next_switch(drive.kind[j], drive.par[j], drive.table_t[j], drive.table_v[j], drive.table_n[j], t)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def held_voltages(drive, wave_state, t, tau, u_old, n_edge, edges, edge_du):
    """Each leg's voltage held over ``[t, t + tau]`` and the switching edges inside it.

    A sine is held at the interval's midpoint (an error second order in ``tau``); a square
    wave or table is exact: its level at ``t`` and, per edge, the instant and the jump
    (``edges``, ``edge_du``, ``n_edge`` per leg). ``wave_state`` caches each leg's level
    and next edge, so a step without an edge evaluates no waveform.
    """
    n_legs = drive.kind.shape[0]
    max_edges = edges.shape[1]
    t1 = t + tau
    for j in range(n_legs):
        n_edge[j] = 0
        if drive.kind[j] == WAVE_SINE:  # smooth waveform: midpoint hold, O(tau^2)
            u_old[j] = leg_voltage(drive, j, t + 0.5 * tau)
            continue
        if not (wave_state[j, WS_NEXT_T] > t):  # stale: re-read the waveform at t
            wave_state[j, WS_NOW] = leg_voltage(drive, j, t)
            te, after = leg_next_switch(drive, j, t)
            wave_state[j, WS_NEXT_T] = te
            wave_state[j, WS_NEXT_V] = after
        u_old[j] = wave_state[j, WS_NOW]
        while wave_state[j, WS_NEXT_T] < t1:
            te = wave_state[j, WS_NEXT_T]
            after = wave_state[j, WS_NEXT_V]
            e = n_edge[j]
            if e < max_edges:
                edges[j, e] = te
                edge_du[j, e] = after - wave_state[j, WS_NOW]
                n_edge[j] = e + 1
            wave_state[j, WS_NOW] = after
            te_next, after_next = leg_next_switch(drive, j, te)
            wave_state[j, WS_NEXT_T] = te_next
            wave_state[j, WS_NEXT_V] = after_next
