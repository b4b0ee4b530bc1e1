"""Actuator gains derived from the paper's stated free deflection, and static loads.

The paper gives no actuator gain, only that "the 80 mm prototype with 60 V input has a
vertical deflection of about 166 um near resonance". With the legs' modes known
(Table 3 and beam theory), the free foot response is linear in the gain, so the gain
follows from that one figure. The same steady-state response serves as the check.
"""

from __future__ import annotations

import numpy as np


def free_foot_amplitude(
    stiffness_per_mass: np.ndarray,
    damping_per_mass: np.ndarray,
    modal_gain: np.ndarray,
    frequency_hz: float,
    amplitude_v: float,
    duty: float = 0.5,
    harmonics: int = 49,
) -> float:
    """Steady-state half peak-to-peak foot displacement of a held leg, square-wave drive.

    ``modal_gain`` is each mode's acceleration per volt; the foot is the sum of the modes
    (Eq. 5), each responding to the square wave's Fourier series.
    """
    t = np.linspace(0.0, 1.0 / frequency_hz, 1001)
    omega = 2 * np.pi * frequency_hz
    n = np.arange(1, harmonics + 1)
    cn = 4 * amplitude_v / (n * np.pi) * np.sin(n * np.pi * duty)
    k = np.asarray(stiffness_per_mass)[:, None]
    b = np.asarray(damping_per_mass)[:, None]
    g = np.asarray(modal_gain)[:, None]
    h = (g / (k - (n * omega) ** 2 + 1j * b * n * omega)).sum(axis=0)  # foot per volt, per harmonic
    z = np.real((cn * h)[:, None] * np.exp(1j * (n * omega)[:, None] * (t[None, :] - duty / frequency_hz / 2))).sum(
        axis=0
    )
    return 0.5 * float(z.max() - z.min())


def resonant_amplitude(
    stiffness_per_mass: np.ndarray, damping_per_mass: np.ndarray, modal_gain: np.ndarray, amplitude_v: float
) -> tuple[float, float]:
    """Largest free amplitude over drive frequency near the first mode, and that frequency."""
    f1 = np.sqrt(stiffness_per_mass[0]) / (2 * np.pi)
    coarse = np.linspace(0.6 * f1, 1.4 * f1, 41)
    amps = np.array(
        [free_foot_amplitude(stiffness_per_mass, damping_per_mass, modal_gain, f, amplitude_v) for f in coarse]
    )
    i = int(np.argmax(amps))
    freqs = np.linspace(coarse[max(i - 1, 0)], coarse[min(i + 1, len(coarse) - 1)], 21)
    amps = np.array(
        [free_foot_amplitude(stiffness_per_mass, damping_per_mass, modal_gain, f, amplitude_v) for f in freqs]
    )
    i = int(np.argmax(amps))
    return float(amps[i]), float(freqs[i])


def gain_for_free_amplitude(
    stiffness_per_mass: np.ndarray,
    damping_per_mass: np.ndarray,
    relative_modal_gain: np.ndarray,
    target_amplitude_m: float,
    amplitude_v: float,
) -> float:
    """First-mode gain (m/s^2/V) giving ``target_amplitude_m`` near resonance, averaged over legs.

    ``stiffness_per_mass`` and ``damping_per_mass`` are ``(legs, modes)``; each leg is
    taken at its own resonance, as a frequency sweep of each leg would find it.
    """
    unit = [
        resonant_amplitude(k, b, relative_modal_gain, amplitude_v)[0]
        for k, b in zip(np.atleast_2d(stiffness_per_mass), np.atleast_2d(damping_per_mass), strict=True)
    ]
    return target_amplitude_m / float(np.mean(unit))
