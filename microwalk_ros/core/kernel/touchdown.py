"""Touchdown inside a step: a foot that crosses the ground splits the step at the instant it lands.

The instant is found from both ends of the interval (a cubic through the foot's heights
and velocities there, :func:`hermite_root`), then refined by Newton on the exact free
motion (:func:`locate_touchdown`), so that the impact takes the foot's velocity at that
instant and impacts are resolved when they happen, not at the end of the step.
"""

from __future__ import annotations

import numba as nb

from .feet import foot_state
from .free_motion import free_motion
from .layout import FASTMATH, S_VREST
from .linalg import copy_rows

# Newton corrections of a touchdown's instant on the exact free motion, and the height from
# the ground at which it counts as found
TOUCHDOWN_ITERATIONS = 4
TOUCHDOWN_TOLERANCE_M = 1e-9


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def bracketed_newton(s, g, slope, lo, hi):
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


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def hermite_root(g0, d0, g1, d1):
    """Where on [0, 1] the cubic through ``g0 > 0`` (slope ``d0``) and ``g1 <= 0`` (slope ``d1``) reaches 0.

    A foot's height over an interval, from its heights and velocities at the two ends: the
    first estimate of a touchdown inside it. The end's velocity alone, extrapolated back,
    misses the instant wherever the leg springs decelerate the foot sharply (as the 30 mm
    robot's do as they land). Safeguarded Newton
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
        better, lo, hi = bracketed_newton(s, g, slope, lo, hi)
        if abs(better - s) < 1e-9:
            return better
        s = better
    return s


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def earliest_touchdown(remaining, search, model, n_modes, contact_state, x0, v0, x1, v1, work):
    """The earliest instant (from the interval's start) a foot in the air crossed the ground, and its leg.

    ``x0``, ``v0`` and ``x1``, ``v1`` are the states at the ends of an interval of
    ``remaining`` seconds, which bracket the instant. Writes every foot's height and
    velocities at the end to ``work.foot_h``, ``foot_vy``, ``foot_vz``. Returns
    ``(remaining, -1)`` without one, or when ``search`` is False (a step already split once
    per leg).
    """
    n_body = model.a_eff_inv.shape[0]
    foot_jz, foot_jy, clearance, mode_par = model.foot_jz, model.foot_jy, model.clearance, model.mode_par
    v_rest = model.scalars[S_VREST]
    first = remaining
    touch = -1
    for j in range(foot_jz.shape[0]):
        h, _, _, _, _, vy, vz = foot_state(x1, v1, j, n_body, n_modes, foot_jz, foot_jy, clearance, mode_par)
        work.foot_h[j] = h
        work.foot_vy[j] = vy
        work.foot_vz[j] = vz
        if search and contact_state[j] == 0 and h < 0.0:
            h0, _, _, _, _, _, vz0 = foot_state(x0, v0, j, n_body, n_modes, foot_jz, foot_jy, clearance, mode_par)
            if h0 > 0.0 and (vz < -v_rest or vz0 < -v_rest):
                tc = remaining * hermite_root(h0, vz0 * remaining, h, vz * remaining)
                if tc < first:
                    first = tc
                    touch = j
    return first, touch


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def locate_touchdown(first, touch, remaining, dt, t, x0, v0, x1, v1, model, n_modes, drive, wave_state, motion):
    """Refine the touchdown of foot ``touch`` near ``first`` by Newton on the exact free motion.

    Leaves the free motion from ``x0``, ``v0`` over the refined interval in ``x1``, ``v1``
    (the drive's state restored from ``motion.ws0`` before each evaluation) and returns it.
    """
    n_body = model.a_eff_inv.shape[0]
    copy_rows(motion.ws0, wave_state)
    free_motion(first, False, False, t, x0, v0, x1, v1, model, drive, wave_state, motion)
    lo = 0.0
    hi = remaining
    for _ in range(TOUCHDOWN_ITERATIONS):  # kept in the bracket
        h, _, _, _, _, _, vz = foot_state(
            x1, v1, touch, n_body, n_modes, model.foot_jz, model.foot_jy, model.clearance, model.mode_par
        )
        if abs(h) <= TOUCHDOWN_TOLERANCE_M:
            break
        better, lo, hi = bracketed_newton(first, h, vz, lo, hi)
        if not (better > 1e-3 * dt and better < remaining - 1e-3 * dt):
            break
        first = better
        copy_rows(motion.ws0, wave_state)
        free_motion(first, False, False, t, x0, v0, x1, v1, model, drive, wave_state, motion)
    return first
