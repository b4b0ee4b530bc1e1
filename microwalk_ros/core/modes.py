"""Cantilever mode shapes and the effective masses of the paper's leg model (Eqs. 1-3).

Each leg is a clamped-free Euler-Bernoulli beam carrying its foot as a point mass at
the tip. Mode shapes are normalised to unit tip displacement, ``w_i(L) = 1``, so a
modal coordinate *is* that mode's contribution to the foot displacement (Eq. 5).

From a mode shape follow the three masses the model needs:

* ``modal_mass_kg`` -- ``rho A int w_i^2 dx + m_foot``: the paper's ``m_imp`` (Eq. 2);
  a tip impulse ``J`` changes the modal velocity by ``J / m_imp``.
* ``pulse_mass_kg`` -- the paper's ``m_pls`` (Eq. 3) for a force ``F`` spread uniformly
  over the beam: the modal acceleration is ``F / m_pls``.
* ``participation_mass_kg`` -- ``rho A int w_i dx + m_foot``: the linear momentum the
  leg carries per unit modal velocity. It couples the mode to the rigid body and is what
  makes the model conserve momentum (the leg's reaction on the body).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

_GRID = np.linspace(0.0, 1.0, 2001)


def _characteristic(beta: float, tip_mass_ratio: float) -> float:
    """Frequency equation of a clamped beam with a tip point mass (zero at eigenvalues)."""
    return (
        1.0
        + np.cos(beta) * np.cosh(beta)
        + tip_mass_ratio * beta * (np.cos(beta) * np.sinh(beta) - np.sin(beta) * np.cosh(beta))
    )


def eigenvalues(n_modes: int, tip_mass_ratio: float = 0.0) -> np.ndarray:
    """First ``n_modes`` roots ``beta_i L`` of the clamped-tip-mass frequency equation.

    ``omega_i = beta_i^2 sqrt(EI / (rho A L^4))``; for ``tip_mass_ratio = 0`` the first
    roots are 1.8751, 4.6941, 7.8548.
    """
    if n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes}")
    if tip_mass_ratio < 0:
        raise ValueError(f"tip_mass_ratio must be >= 0, got {tip_mass_ratio}")

    # Scale by cosh so the function stays O(1) at large beta; roots are unchanged.
    def scaled(b: float) -> float:
        return _characteristic(b, tip_mass_ratio) / np.cosh(b)

    roots = []
    grid = np.linspace(0.05, (n_modes + 1.5) * np.pi, 4000 * (n_modes + 1))
    values = np.array([scaled(b) for b in grid])
    for i in range(len(grid) - 1):
        if values[i] == 0.0 or values[i] * values[i + 1] < 0:
            roots.append(brentq(scaled, grid[i], grid[i + 1], xtol=1e-12))
            if len(roots) == n_modes:
                break
    return np.array(roots)


def mode_shape(beta: float, xi: np.ndarray) -> np.ndarray:
    """Mode shape ``w(x/L)`` of a clamped beam with a moment-free tip, with ``w(1) = 1``."""
    sigma = (np.cosh(beta) + np.cos(beta)) / (np.sinh(beta) + np.sin(beta))

    def raw(x: np.ndarray) -> np.ndarray:
        bx = beta * x
        return np.cosh(bx) - np.cos(bx) - sigma * (np.sinh(bx) - np.sin(bx))

    return raw(xi) / raw(np.array(1.0))


@dataclass(frozen=True)
class LegModes:
    """Per-mode masses and frequency ratios of one leg (tip-normalised mode shapes)."""

    beta: np.ndarray
    modal_mass_kg: np.ndarray
    pulse_mass_kg: np.ndarray
    participation_mass_kg: np.ndarray

    @property
    def frequency_ratio(self) -> np.ndarray:
        """``omega_i / omega_1``; with Table 3's first mode this sets the higher modes."""
        return (self.beta / self.beta[0]) ** 2


@lru_cache(maxsize=256)
def leg_modes(n_modes: int, beam_mass_kg: float, foot_mass_kg: float) -> LegModes:
    """Effective masses of the first ``n_modes`` modes of a leg (Eqs. 1-3); cached (pure)."""
    if beam_mass_kg <= 0:
        raise ValueError(f"beam_mass_kg must be > 0, got {beam_mass_kg}")
    if foot_mass_kg < 0:
        raise ValueError(f"foot_mass_kg must be >= 0, got {foot_mass_kg}")
    beta = eigenvalues(n_modes, foot_mass_kg / beam_mass_kg)
    modal, pulse, participation = [], [], []
    for b in beta:
        w = mode_shape(b, _GRID)
        int_w2 = np.trapezoid(w * w, _GRID)
        int_w = np.trapezoid(w, _GRID)
        m_imp = beam_mass_kg * int_w2 + foot_mass_kg  # Eq. 2 (w(L) = 1)
        modal.append(m_imp)
        # Eq. 3 with the foot in the modal mass: Q = (F/L) int w dx / m_imp = F / m_pls.
        # The sign of int w is kept: a uniform force drives some modes against the first.
        pulse.append(m_imp / int_w if int_w != 0 else np.inf)
        participation.append(beam_mass_kg * int_w + foot_mass_kg)
    return LegModes(
        beta=beta,
        modal_mass_kg=np.array(modal),
        pulse_mass_kg=np.array(pulse),
        participation_mass_kg=np.array(participation),
    )
