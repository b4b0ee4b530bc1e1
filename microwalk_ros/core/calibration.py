"""Actuator gains derived from the paper's stated free deflection, and static loads.

The paper gives no actuator gain, only that "the 80 mm prototype with 60 V input has a
vertical deflection of about 166 um near resonance". With the legs' modes known
(Table 3 and beam theory), the free foot response is linear in the gain, so the gain
follows from that one figure. The same steady-state response serves as the check, and
identifies each leg's forward actuation from the free motion ratio of Fig. 12.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from .robot import (
    RobotParams,
    family_directions,
    forward_frequency_ratios,
    mode_axis_scales,
    mode_parameters,
    principal_axis_tilts,
)


def calibration_modes(robot: RobotParams) -> int:
    """Modes a calibration counts: the paper's two, or as many effective masses as the robot gives."""
    given = robot.effective_masses_kg
    return 2 if given is None else min(2, given.shape[1])


@lru_cache(maxsize=16)
def _square_wave_basis(duty: float, harmonics: int, samples: int = 1001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A unit square wave's harmonics ``n``, their amplitudes, and ``exp(2 pi i n tau)`` over one period.

    In the period's fraction ``tau`` the basis is the same at every frequency, so it is built
    once (the wave centred on its high half, as :func:`free_foot_amplitudes` samples it).
    """
    tau = np.linspace(0.0, 1.0, samples)
    n = np.arange(1, harmonics + 1)
    cn = 4 / (n * np.pi) * np.sin(n * np.pi * duty)
    basis = np.exp(2j * np.pi * n[:, None] * (tau[None, :] - duty / 2))
    for a in (n, cn, basis):
        a.setflags(write=False)  # shared by every call
    return n, cn, basis


def free_foot_amplitudes(
    stiffness_per_mass: np.ndarray,
    damping_per_mass: np.ndarray,
    modal_gain: np.ndarray,
    frequencies_hz: np.ndarray,
    amplitude_v: float,
    duty: float = 0.5,
    harmonics: int = 49,
) -> np.ndarray:
    """Steady-state half peak-to-peak foot displacement of a held leg at each square-wave frequency.

    ``modal_gain`` is each mode's acceleration per volt; the foot is the sum of the modes
    (Eq. 5), each responding to the square wave's Fourier series, sampled at 1001 instants
    of a period.
    """
    n, cn, basis = _square_wave_basis(float(duty), int(harmonics))
    w = 2 * np.pi * np.asarray(frequencies_hz, dtype=float)[:, None] * n[None, :]  # (frequencies, harmonics)
    k = np.asarray(stiffness_per_mass, dtype=float)[:, None, None]
    b = np.asarray(damping_per_mass, dtype=float)[:, None, None]
    g = np.asarray(modal_gain, dtype=float)[:, None, None]
    h = (g / (k - w**2 + 1j * b * w)).sum(axis=0)  # foot per volt, per frequency and harmonic
    z = np.real((amplitude_v * cn * h) @ basis)
    return 0.5 * (z.max(axis=1) - z.min(axis=1))


def free_foot_amplitude(
    stiffness_per_mass: np.ndarray,
    damping_per_mass: np.ndarray,
    modal_gain: np.ndarray,
    frequency_hz: float,
    amplitude_v: float,
    duty: float = 0.5,
    harmonics: int = 49,
) -> float:
    """Steady-state half peak-to-peak foot displacement of a held leg, square-wave drive (one frequency)."""
    return float(
        free_foot_amplitudes(
            stiffness_per_mass, damping_per_mass, modal_gain, np.array([frequency_hz]), amplitude_v, duty, harmonics
        )[0]
    )


def resonant_amplitude(
    stiffness_per_mass: np.ndarray, damping_per_mass: np.ndarray, modal_gain: np.ndarray, amplitude_v: float
) -> tuple[float, float]:
    """Largest free amplitude over drive frequency near the first mode, and that frequency."""
    f1 = np.sqrt(stiffness_per_mass[0]) / (2 * np.pi)
    coarse = np.linspace(0.6 * f1, 1.4 * f1, 41)
    amps = free_foot_amplitudes(stiffness_per_mass, damping_per_mass, modal_gain, coarse, amplitude_v)
    i = int(np.argmax(amps))
    freqs = np.linspace(coarse[max(i - 1, 0)], coarse[min(i + 1, len(coarse) - 1)], 21)
    amps = free_foot_amplitudes(stiffness_per_mass, damping_per_mass, modal_gain, freqs, amplitude_v)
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

    ``stiffness_per_mass`` and ``damping_per_mass`` are ``(legs, modes)``, the relative
    gain ``(modes,)`` or ``(legs, modes)``; each leg is taken at its own resonance, as a
    frequency sweep of each leg would find it.
    """
    k_legs, b_legs = np.atleast_2d(stiffness_per_mass), np.atleast_2d(damping_per_mass)
    gains = np.broadcast_to(relative_modal_gain, k_legs.shape)  # (modes,) for all legs, or (legs, modes)
    unit = [resonant_amplitude(k, b, g, amplitude_v)[0] for k, b, g in zip(k_legs, b_legs, gains, strict=True)]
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


def held_foot_columns(robot: RobotParams, n_modes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every mode coordinate of each held leg: ``(k, b, gain_y, gain_z)``, each ``(legs, 2 modes)``.

    The vertical family's modes first, then the forward family's; the gains are each
    coordinate's drive for a unit leg gain (the forward family's times the leg's
    ``forward_per_vertical``) times its direction's forward (y) and vertical (z) part, so
    the free foot along an axis is the sum of the coordinates' responses with that axis's
    gains (Eq. 5).
    """
    (kz, bz, gz), (ky, by, gy) = mode_families(robot, n_modes)
    d = family_directions(robot)  # (legs, family 0 forward / 1 vertical, y/z)
    fpv = robot.forward_per_vertical[:, None]
    k = np.concatenate([kz, ky], axis=1)
    b = np.concatenate([bz, by], axis=1)
    drive = np.concatenate([np.broadcast_to(gz, kz.shape), gy * fpv], axis=1)
    n = kz.shape[1]
    along_y = np.concatenate([np.repeat(d[:, 1, :1], n, axis=1), np.repeat(d[:, 0, :1], n, axis=1)], axis=1)
    along_z = np.concatenate([np.repeat(d[:, 1, 1:], n, axis=1), np.repeat(d[:, 0, 1:], n, axis=1)], axis=1)
    return k, b, drive * along_y, drive * along_z


def free_motion_ratio(robot: RobotParams, n_modes: int | None = None) -> np.ndarray:
    """(legs,): each held leg's free foot amplitude, vertical over forward, at its vertical resonance.

    Fig. 12's ratio ("the maximum free motion amplitude in z-direction over y-direction").
    Forward and vertical modes at different frequencies (``forward_frequency_ratio``) make
    it differ from the actuation ratio ``1 / forward_per_vertical``; turned principal axes
    (``principal_axis_tilt_rad``) mix both families into both axes.
    """
    k, b, gy, gz = held_foot_columns(robot, n_modes or calibration_modes(robot))
    return np.array([_leg_ratio(k[j], b[j], gy[j], gz[j]) for j in range(robot.n_legs)])


def _leg_ratio(k: np.ndarray, b: np.ndarray, gy: np.ndarray, gz: np.ndarray) -> float:
    """One held leg's free vertical over forward amplitude at its vertical resonance."""
    vertical, at_hz = resonant_amplitude(k, b, gz, 1.0)
    forward = free_foot_amplitude(k, b, gy, at_hz, 1.0)
    return vertical / forward if forward > 0 else np.inf


def free_vertical_amplitudes(robot: RobotParams, amplitude_v: float, n_modes: int | None = None) -> np.ndarray:
    """(legs,) m: each held leg's largest free vertical foot amplitude near its resonance."""
    k, b, _, gz = held_foot_columns(robot, n_modes or calibration_modes(robot))
    gain = robot.actuator_gain_m_s2_per_v
    return np.array([resonant_amplitude(k[j], b[j], gain[j] * gz[j], amplitude_v)[0] for j in range(robot.n_legs)])


def with_free_motion_ratio(
    robot: RobotParams, vertical_over_forward: float | np.ndarray, n_modes: int | None = None
) -> RobotParams:
    """A copy of ``robot`` whose legs' forward actuation gives the free ratio ``vertical_over_forward``.

    With each family along its own axis the free response is linear in the forward
    actuation, so one evaluation identifies it (keeping each leg's sign). A leg with turned
    principal axes moves vertically with its forward family too: its forward actuation is
    found by a root search and its gain rescaled to keep its free vertical amplitude, the
    fixed vertical motion of Fig. 12's sweep; a ratio no forward actuation gives is an error.
    """
    target = np.broadcast_to(np.asarray(vertical_over_forward, dtype=float), (robot.n_legs,))
    if not np.all(np.isfinite(target) & (target > 0)):
        raise ValueError(f"vertical_over_forward must be finite and > 0, got {target}")
    if not np.all(robot.forward_per_vertical != 0):
        raise ValueError("every leg needs a non-zero forward actuation to scale (forward_per_vertical)")
    now = free_motion_ratio(robot, n_modes)
    linear = replace(robot, forward_per_vertical=robot.forward_per_vertical * now / target)
    tilted = np.flatnonzero(principal_axis_tilts(robot))
    if not len(tilted):
        return linear
    fpv = np.array(linear.forward_per_vertical)
    k, b, gy, gz = held_foot_columns(linear, n_modes or calibration_modes(robot))
    n = k.shape[1] // 2  # the vertical family's columns, then the forward family's (scaled by the search)
    for j in tilted:

        def misfit(log_scale: float, j: int = j) -> float:
            scale = np.concatenate([np.ones(n), np.full(n, np.exp(log_scale))])
            return float(np.log(_leg_ratio(k[j], b[j], gy[j] * scale, gz[j] * scale) / target[j]))

        lo, hi = -np.log(1e3), np.log(1e3)
        if misfit(lo) * misfit(hi) > 0:
            raise ValueError(
                f"leg {j + 1}: no forward actuation within 1e-3..1e3 of the aligned leg's gives the free z/y "
                f"{target[j]:g} with principal axes turned by {np.degrees(principal_axis_tilts(robot)[j]):.3g} deg "
                f"(its vertical modes alone move the foot forward by {abs(np.tan(principal_axis_tilts(robot)[j])):.3g} "
                "of their rise, a quarter cycle out of phase with the forward ones near resonance)"
            )
        fpv[j] *= np.exp(brentq(misfit, lo, hi, xtol=1e-8))
    before = free_vertical_amplitudes(robot, 1.0, n_modes)
    out = replace(robot, forward_per_vertical=fpv)
    after = free_vertical_amplitudes(out, 1.0, n_modes)
    gain = np.array(out.actuator_gain_m_s2_per_v, dtype=float)
    gain[tilted] *= before[tilted] / after[tilted]
    return replace(out, actuator_gain_m_s2_per_v=gain)
