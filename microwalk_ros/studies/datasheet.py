"""A robot's data sheet: what the model derives from its config, to check a robot of one's own.

A config states masses, first-mode stiffness and damping, an actuator gain (or how to
derive it) and geometry; the model derives the rest. Before a robot is driven its user
wants to see those derived figures against what they measured: each leg's resonances
and damping ratios, the effective masses (Eqs. 1-3), the calibrated gain and the free
foot amplitude it gives (the paper's 166 um check), how far the legs sag under the
robot's weight and how many feet carry it (Fig. 11's four of six), and how many time
steps resolve a drive period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import kernel
from ..core.calibration import free_foot_amplitude, free_motion_ratio, held_foot_columns, resonant_amplitude
from ..core.robot import (
    GRAVITY_M_S2,
    RunParams,
    family_directions,
    forward_frequency_ratios,
    mode_axis_scales,
    mode_parameters,
    principal_axis_tilts,
)
from ..core.simulation import Simulation
from ..io.config import RobotConfig, surface

SETTLE_S = 0.5  # undriven, on the ground: long enough for the 80 mm robot's body to come to rest


@dataclass(frozen=True)
class Datasheet:
    """The derived figures of one robot (SI inside, the units of the names in :meth:`as_dict`)."""

    name: str
    n_legs: int
    total_mass_kg: float
    chassis_mass_kg: float
    leg_mass_kg: float
    mode_frequency_hz: np.ndarray  # (legs, modes): undamped, sqrt(k) / 2 pi
    forward_mode_frequency_hz: np.ndarray  # (legs, modes): the forward (y) bending family's
    damping_ratio: np.ndarray  # (legs, modes)
    higher_modes: str  # "measured" or "beam theory"
    modal_mass_kg: np.ndarray  # (modes,): m_imp, Eq. 2
    pulse_mass_kg: np.ndarray  # (modes,): m_pls, Eq. 3
    participation_mass_kg: np.ndarray  # (modes,)
    effective_masses: str  # "config" or "beam theory"
    actuator_gain_m_s2_per_v: np.ndarray  # (legs,)
    vertical_over_forward: np.ndarray  # (legs,): the free foot's, at each leg's resonance (Fig. 12)
    actuation_vertical_over_forward: np.ndarray  # (legs,): 1 / forward_per_vertical
    mode_axes: np.ndarray  # (2, modes): each mode's forward and vertical drive relative to the leg's
    principal_axis_tilt_rad: np.ndarray  # (legs,): the leg's bending axes turned from the body's y and z
    free_amplitude_m: np.ndarray  # (legs,): held leg, nominal drive
    resonant_amplitude_m: np.ndarray  # (legs,): held leg, nominal voltage at its own resonance
    resonant_frequency_hz: np.ndarray  # (legs,)
    load_deflection_m: np.ndarray  # (legs,): each foot pushed up against its leg by the ground, at rest
    feet_carrying: int  # feet in contact once the undriven robot rests
    nominal_frequency_hz: float
    nominal_amplitude_v: float
    time_step_s: float

    @property
    def steps_per_period(self) -> float:
        """Time steps per period of the nominal drive."""
        return 1.0 / (self.nominal_frequency_hz * self.time_step_s)

    def as_dict(self) -> dict:
        """JSON-ready, in the units people quote: g, Hz, um, m/s^2/V."""
        return {
            "robot": self.name,
            "legs": self.n_legs,
            "mass_g": {
                "total": 1e3 * self.total_mass_kg,
                "chassis": 1e3 * self.chassis_mass_kg,
                "leg": 1e3 * self.leg_mass_kg,
            },
            "modes": {
                "frequency_hz": self.mode_frequency_hz.tolist(),
                "forward_frequency_hz": self.forward_mode_frequency_hz.tolist(),
                "damping_ratio": self.damping_ratio.tolist(),
                "higher_modes": self.higher_modes,
            },
            "effective_masses_g": {
                "modal": (1e3 * self.modal_mass_kg).tolist(),
                "pulse": (1e3 * self.pulse_mass_kg).tolist(),
                "participation": (1e3 * self.participation_mass_kg).tolist(),
                "from": self.effective_masses,
            },
            "actuator": {
                "gain_m_s2_per_v": self.actuator_gain_m_s2_per_v.tolist(),
                "vertical_over_forward": self.vertical_over_forward.tolist(),
                "actuation_vertical_over_forward": self.actuation_vertical_over_forward.tolist(),
                "mode_axes_forward_vertical": self.mode_axes.tolist(),
                "principal_axis_tilt_deg": np.degrees(self.principal_axis_tilt_rad).tolist(),
            },
            "free_foot_amplitude_um": {
                "nominal_drive": (1e6 * self.free_amplitude_m).tolist(),
                "at_resonance": (1e6 * self.resonant_amplitude_m).tolist(),
                "resonance_hz": self.resonant_frequency_hz.tolist(),
            },
            "resting": {
                "load_deflection_um": (1e6 * self.load_deflection_m).tolist(),
                "feet_carrying": self.feet_carrying,
            },
            "nominal_drive": {"frequency_hz": self.nominal_frequency_hz, "amplitude_v": self.nominal_amplitude_v},
            "time_step_s": self.time_step_s,
            "steps_per_period": self.steps_per_period,
        }


def datasheet(cfg: RobotConfig, n_modes: int = 2, surface_name: str = "wood") -> Datasheet:
    """Derive the data sheet of ``cfg`` with ``n_modes`` modes per leg, resting on ``surface_name``."""
    robot = cfg.params
    _, _, masses = mode_parameters(robot, n_modes)
    k_all, b_all, _, along_z = held_foot_columns(robot, n_modes)  # the free amplitude is vertical
    k = k_all[:, :n_modes]  # the vertical family's
    free, peak, peak_hz = [], [], []
    for j in range(robot.n_legs):
        modal_gain = robot.actuator_gain_m_s2_per_v[j] * along_z[j]
        free.append(
            free_foot_amplitude(k_all[j], b_all[j], modal_gain, cfg.nominal_frequency_hz, cfg.nominal_amplitude_v)
        )
        amp, freq = resonant_amplitude(k_all[j], b_all[j], modal_gain, cfg.nominal_amplitude_v)
        peak.append(amp)
        peak_hz.append(freq)
    # resting on the ground undriven: how far the ground pushes each foot up against its leg
    run = RunParams(surface(surface_name), n_modes=n_modes, time_step_s=cfg.time_step_s)
    rest = Simulation(robot, run).run(SETTLE_S, sample_rate_hz=2000.0)
    tail = rest.t > rest.t[-1] - 0.05
    # each family hangs along its own direction; the foot drops by the vertical parts
    dz = family_directions(robot)[:, :, 1]  # (legs, forward / vertical family)
    p_over_m = masses.participation_mass_kg / masses.modal_mass_kg
    own_hang = -GRAVITY_M_S2 * (
        np.sum(p_over_m / k, axis=1) * dz[:, 1] ** 2 + np.sum(p_over_m / k_all[:, n_modes:], axis=1) * dz[:, 0] ** 2
    )
    load = rest.feet[tail, :, kernel.F_Z_REL].mean(axis=0) - own_hang
    return Datasheet(
        name=robot.name,
        n_legs=robot.n_legs,
        total_mass_kg=robot.total_mass_kg,
        chassis_mass_kg=robot.chassis_mass_kg,
        leg_mass_kg=robot.leg_mass_kg,
        mode_frequency_hz=np.sqrt(k) / (2 * np.pi),
        forward_mode_frequency_hz=np.sqrt(k) / (2 * np.pi) * forward_frequency_ratios(robot)[:, None],
        damping_ratio=b_all[:, :n_modes] / (2 * np.sqrt(k)),
        higher_modes="beam theory" if robot.higher_mode_stiffness_per_mass is None else "measured",
        modal_mass_kg=masses.modal_mass_kg,
        pulse_mass_kg=masses.pulse_mass_kg,
        participation_mass_kg=masses.participation_mass_kg,
        effective_masses="beam theory" if robot.effective_masses_kg is None else "config",
        actuator_gain_m_s2_per_v=np.asarray(robot.actuator_gain_m_s2_per_v, dtype=float),
        vertical_over_forward=free_motion_ratio(robot),
        actuation_vertical_over_forward=1.0 / np.abs(robot.forward_per_vertical),
        mode_axes=mode_axis_scales(robot, n_modes),
        principal_axis_tilt_rad=principal_axis_tilts(robot),
        free_amplitude_m=np.array(free),
        resonant_amplitude_m=np.array(peak),
        resonant_frequency_hz=np.array(peak_hz),
        load_deflection_m=load,
        feet_carrying=int(rest.contact[tail].any(axis=0).sum()),
        nominal_frequency_hz=cfg.nominal_frequency_hz,
        nominal_amplitude_v=cfg.nominal_amplitude_v,
        time_step_s=cfg.time_step_s,
    )
