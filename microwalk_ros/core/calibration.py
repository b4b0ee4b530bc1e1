"""Actuator gains derived from the paper's stated free deflection, and static loads.

The paper gives no actuator gain, only that "the 80 mm prototype with 60 V input has a
vertical deflection of about 166 um near resonance". With the legs' modes known
(Table 3 and beam theory), the free foot response is linear in the gain, so the gain
follows from that one figure. The same steady-state response serves as the check, and
identifies each leg's forward actuation from the free motion ratio of Fig. 12.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .robot import RobotParams, forward_frequency_ratios, mode_axis_scales, mode_parameters


def calibration_modes(robot: RobotParams) -> int:
    """Modes a calibration counts: the paper's two, or as many effective masses as the robot gives."""
    given = robot.effective_masses_kg
    return 2 if given is None else min(2, given.shape[1])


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


def mode_families(robot: RobotParams, n_modes: int) -> tuple[tuple, tuple]:
    """Per-leg ``(k, b, relative gain)`` of the vertical and of the forward mode family.

    ``k`` and ``b`` are ``(legs, modes)`` per mass; the relative gain, ``(modes,)``, is each
    mode's drive for a unit leg gain (Eq. 3, against the first mode, times its axis scale);
    the forward family's is still to be multiplied by the leg's ``forward_per_vertical``.
    """
    k, b, shapes = mode_parameters(robot, n_modes)
    pulse = shapes.pulse_mass_kg[0] / shapes.pulse_mass_kg  # Eq. 3, each mode against the first
    axes = mode_axis_scales(robot, n_modes)
    r = forward_frequency_ratios(robot)[:, None]
    return (k, b, pulse * axes[1]), (k * r**2, b * r, pulse * axes[0])


def free_motion_ratio(robot: RobotParams, n_modes: int | None = None) -> np.ndarray:
    """(legs,): each held leg's free foot amplitude, vertical over forward, at its vertical resonance.

    Fig. 12's ratio ("the maximum free motion amplitude in z-direction over y-direction").
    Forward and vertical modes at different frequencies (``forward_frequency_ratio``) make
    it differ from the actuation ratio ``1 / forward_per_vertical``.
    """
    (kz, bz, gz), (ky, by, gy) = mode_families(robot, n_modes or calibration_modes(robot))
    out = np.empty(robot.n_legs)
    for j in range(robot.n_legs):
        vertical, at_hz = resonant_amplitude(kz[j], bz[j], gz, 1.0)
        forward = free_foot_amplitude(ky[j], by[j], gy * robot.forward_per_vertical[j], at_hz, 1.0)
        out[j] = vertical / forward if forward > 0 else np.inf
    return out


def with_free_motion_ratio(
    robot: RobotParams, vertical_over_forward: float | np.ndarray, n_modes: int | None = None
) -> RobotParams:
    """A copy of ``robot`` whose legs' forward actuation gives the free ratio ``vertical_over_forward``.

    The free response is linear in the forward actuation, so one evaluation identifies it
    (keeping each leg's sign).
    """
    target = np.broadcast_to(np.asarray(vertical_over_forward, dtype=float), (robot.n_legs,))
    if not np.all(np.isfinite(target) & (target > 0)):
        raise ValueError(f"vertical_over_forward must be finite and > 0, got {target}")
    if not np.all(robot.forward_per_vertical != 0):
        raise ValueError("every leg needs a non-zero forward actuation to scale (forward_per_vertical)")
    now = free_motion_ratio(robot, n_modes)
    return replace(robot, forward_per_vertical=robot.forward_per_vertical * now / target)
