"""Exact discretisation of one leg mode, ``x'' + b x' + k x = f`` (Eqs. 4-6).

The paper writes each mode as the state-space block ``A = [[0, 1], [-k, -b]]`` with
``k`` and ``b`` normalised by effective mass, and discretises it. We discretise it
*exactly* for a force held constant over the interval (zero-order hold), so a mode is
propagated without integration error however stiff it is; the time step is then set by
contact timing alone, not by the highest mode frequency. That is what lets the model
run many times faster than real time at converged accuracy.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, fastmath=False)
def propagator(stiffness_per_mass: float, damping_per_mass: float, tau: float) -> tuple:
    """State transition and unit-force response of one mode over ``tau`` seconds.

    Returns ``(p11, p12, p21, p22, g1, g2)`` with
    ``[x, v](t + tau) = [[p11, p12], [p21, p22]] @ [x, v](t) + [g1, g2] * f`` for a
    modal force per unit mass ``f`` constant over the interval.
    """
    k = stiffness_per_mass
    b = damping_per_mass
    if tau <= 0.0:
        return 1.0, 0.0, 0.0, 1.0, 0.0, 0.0
    sigma = 0.5 * b  # decay rate zeta*omega
    disc = k - sigma * sigma
    e = math.exp(-sigma * tau)
    if disc > 1e-12 * k:
        wd = math.sqrt(disc)
        c = math.cos(wd * tau)
        s = math.sin(wd * tau) / wd  # sin(wd t)/wd
    elif disc < -1e-12 * k:
        wd = math.sqrt(-disc)
        c = math.cosh(wd * tau)
        s = math.sinh(wd * tau) / wd
    else:  # critically damped limit
        c = 1.0
        s = tau
    p11 = e * (c + sigma * s)
    p12 = e * s
    p21 = -k * e * s
    p22 = e * (c - sigma * s)
    g1 = (1.0 - p11) / k
    g2 = p12
    return p11, p12, p21, p22, g1, g2


def propagators(stiffness_per_mass: np.ndarray, damping_per_mass: np.ndarray, tau: float) -> np.ndarray:
    """Vectorised :func:`propagator`: an array of shape ``(..., 6)``."""
    k = np.asarray(stiffness_per_mass, dtype=float)
    b = np.asarray(damping_per_mass, dtype=float)
    out = np.empty(k.shape + (6,))
    for idx in np.ndindex(k.shape):
        out[idx] = propagator(float(k[idx]), float(b[idx]), float(tau))
    return out
