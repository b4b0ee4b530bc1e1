"""Laminate (piezo-cantilever) theory: the static tip deflection a voltage gives a layered leg.

The paper's legs are "misaligned or asymmetric" piezoelectric cantilevers, whose uniform
deformation it takes from piezoelectric cantilever microactuator theory (its Refs. 25-26).
Plane sections of a beam of bonded layers, each free to strain by ``d31 V / t`` where it
is piezoelectric, curve uniformly: with the layers stacked through the thickness (layer
0 at the bottom), the mid-strain ``e0`` and curvature ``kappa`` that leave no net force
and moment solve

    [sum E A   sum E S] [e0   ]   [sum E A e_free]
    [sum E S   sum E I] [kappa] = [sum E S e_free]

with ``A = w t``, ``S = w t z``, ``I = w (t^3 / 12 + t z^2)`` of each layer about the
bottom face. The free tip of a cantilever actuated over its length ``L`` then deflects
``kappa L^2 / 2``. Beams joined at the foot without actuation (the 30 mm robot's double
leg) resist it in proportion to their bending stiffness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Laminate:
    """An actuated leg beam of bonded layers, SI units; per-layer arrays from the bottom layer up."""

    length_m: float  # actuated length (the leg's)
    width_m: np.ndarray
    thickness_m: np.ndarray
    modulus_pa: np.ndarray
    d31_m_per_v: np.ndarray  # 0 for a passive layer
    passive_beams: int = 0  # unactuated beams joined at the foot, each of the bottom layer alone

    def __post_init__(self) -> None:
        n = len(self.width_m)
        for name in ("thickness_m", "modulus_pa", "d31_m_per_v"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"laminate: {name} lists {len(getattr(self, name))} layers, width_m {n}")
        if not np.any(self.d31_m_per_v):
            raise ValueError("laminate: no layer is piezoelectric (every d31 is 0)")

    def _sections(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(self.thickness_m, dtype=float)
        z = np.cumsum(t) - 0.5 * t  # layer centroids above the bottom face
        w = np.asarray(self.width_m, dtype=float)
        return w * t, w * t * z, w * (t**3 / 12 + t * z**2), np.asarray(self.modulus_pa, dtype=float)

    def bending_stiffness_nm2(self) -> float:
        """``EI`` about the laminate's own neutral axis."""
        a, s, i, e = self._sections()
        return float(np.sum(e * i) - np.sum(e * s) ** 2 / np.sum(e * a))

    def curvature_per_volt(self) -> float:
        """Free curvature (1/m) per volt across every piezoelectric layer."""
        a, s, i, e = self._sections()
        free = np.asarray(self.d31_m_per_v, dtype=float) / np.asarray(self.thickness_m, dtype=float)
        system = np.array([[np.sum(e * a), np.sum(e * s)], [np.sum(e * s), np.sum(e * i)]])
        _, kappa = np.linalg.solve(system, [np.sum(e * a * free), np.sum(e * s * free)])
        return float(kappa)

    def tip_deflection_per_volt(self) -> float:
        """Static tip deflection (m/V) of the leg, with its passive beams joined at the foot."""
        alone = abs(self.curvature_per_volt()) * self.length_m**2 / 2
        own = self.bending_stiffness_nm2()
        passive = self.passive_beams * float(self.modulus_pa[0] * self.width_m[0] * self.thickness_m[0] ** 3 / 12)
        return alone * own / (own + passive)
