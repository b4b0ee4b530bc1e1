"""Beam theory behind the leg model (Eqs. 1-3) and the exact modal propagator (Eqs. 4-6)."""

import numpy as np
import pytest
from scipy.linalg import expm

from microwalk_ros.core.modes import eigenvalues, leg_modes
from microwalk_ros.core.oscillator import propagator


def test_cantilever_eigenvalues_match_beam_theory():
    assert eigenvalues(3) == pytest.approx([1.87510, 4.69409, 7.85476], abs=1e-4)


def test_tip_mass_lowers_the_first_eigenvalue():
    assert eigenvalues(1, 0.5)[0] < eigenvalues(1, 0.0)[0]


def test_effective_mass_fractions_approach_the_leg_mass():
    # participation^2 / modal mass summed over modes -> the whole leg (61 %, 19 %, 6.5 %, ...)
    bare = leg_modes(6, 1.0, 0.0)
    fractions = bare.participation_mass_kg**2 / bare.modal_mass_kg
    assert fractions[:3] == pytest.approx([0.6131, 0.1883, 0.0647], abs=1e-3)
    with_foot = leg_modes(8, 1.0, 0.2)  # beam 1.0 + foot 0.2: partial sums rise towards 1.2
    partial = np.cumsum(with_foot.participation_mass_kg**2 / with_foot.modal_mass_kg)
    assert np.all(np.diff(partial) > 0)
    assert 0.9 * 1.2 < partial[-1] < 1.2


@pytest.mark.parametrize("k,b", [(752e3, 276.0), (4e7, 2e4), (1e4, 400.0)])
def test_propagator_equals_matrix_exponential(k, b):
    tau = 13e-6
    a = np.array([[0.0, 1.0, 0.0], [-k, -b, 1.0], [0.0, 0.0, 0.0]])
    e = expm(a * tau)
    p11, p12, p21, p22, g1, g2 = propagator(k, b, tau)
    assert [p11, p12, p21, p22] == pytest.approx([e[0, 0], e[0, 1], e[1, 0], e[1, 1]], rel=1e-9, abs=1e-15)
    assert [g1, g2] == pytest.approx([e[0, 2], e[1, 2]], rel=1e-9, abs=1e-18)
