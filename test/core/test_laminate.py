"""Laminate theory of a piezo-cantilever leg, against closed forms it must reduce to."""

import numpy as np
import pytest

from microwalk_ros.core.laminate import Laminate


def test_a_symmetric_bimorph_curves_by_three_halves_of_its_strain_over_its_half_thickness():
    h, d31 = 0.24e-3, 190e-12
    lam = Laminate(10e-3, np.full(2, 3e-3), np.full(2, h), np.full(2, 62e9), np.array([-d31, d31]))
    assert lam.curvature_per_volt() == pytest.approx(1.5 * (d31 / h) / h, rel=1e-12)
    assert lam.tip_deflection_per_volt() == pytest.approx(1.5 * d31 / h**2 * (10e-3) ** 2 / 2, rel=1e-12)


@pytest.mark.parametrize(("m", "n"), [(0.2, 0.05), (1.0, 1.0), (4.9, 0.06), (3.0, 20.0)])
def test_a_unimorph_curves_as_timoshenko_s_bimetal(m, n):
    """Timoshenko (1925): two bonded strips of equal width, thicknesses t1 = m t2, moduli E1 = n E2,
    free strains differing by e, curve by 6 e (1 + m)^2 / (h (3 (1 + m)^2 + (1 + m n)(m^2 + 1 / (m n))))."""
    t2, e2, d31 = 0.12e-3, 62e9, -190e-12
    t1, e1 = m * t2, n * e2
    lam = Laminate(9.4e-3, np.full(2, 1e-3), np.array([t1, t2]), np.array([e1, e2]), np.array([0.0, d31]))
    e = abs(d31) / t2
    h = t1 + t2
    expected = 6 * e * (1 + m) ** 2 / (h * (3 * (1 + m) ** 2 + (1 + m * n) * (m**2 + 1 / (m * n))))
    assert abs(lam.curvature_per_volt()) == pytest.approx(expected, rel=1e-10)


def test_an_unactuated_beam_joined_at_the_foot_shares_the_deflection_by_stiffness():
    args = (9.4e-3, np.array([2.2e-3, 0.95e-3]), np.array([0.59e-3, 0.12e-3]), np.array([3.5e9, 62e9]))
    alone = Laminate(*args, np.array([0.0, -190e-12])).tip_deflection_per_volt()
    joined = Laminate(*args, np.array([0.0, -190e-12]), passive_beams=1).tip_deflection_per_volt()
    assert 0.3 * alone < joined < alone  # the PLA beam alone is the softer of the two
    with pytest.raises(ValueError, match="piezoelectric"):
        Laminate(*args, np.zeros(2))
