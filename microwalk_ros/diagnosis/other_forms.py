"""Hidden effects for the other-form benchmark, written apart from the library diagnosis fits.

Each form is a physical mechanism in a parameterisation of its own, not one of
:mod:`microwalk_ros.studies.effects` at other values: per-leg where the library is uniform,
frequency-dependent where it is constant, relative to the robot's weight or legs where it
is in absolute units, and two mechanisms the library has no effect for at all. A form
says which verdict a right diagnosis gives (``expected``: the library effect of the same
mechanism, or ``unexplained``) and draws its strength from ``ranges``.

A form has the effect interface that simulation needs (``name``, ``apply(experiment,
values)``), so it runs through :func:`microwalk_ros.studies.conditions.batch_speeds` like any
effect; diagnosis never sees it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.robot import GRAVITY_M_S2
from ..studies.experiment import Experiment

UNEXPLAINED = "unexplained"


class OtherForm:
    """Base: ``name``, ``expected`` verdict, ``ranges`` {parameter: (low, high)}, ``apply``."""

    name = "form"
    expected = UNEXPLAINED
    ranges: dict[str, tuple[float, float]] = {}

    @property
    def spec(self) -> str:  # the result cache keys on the experiment, this only names it
        return f"{type(self).__module__}:{type(self).__name__}"

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self.ranges.items()}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:  # pragma: no cover - interface
        raise NotImplementedError


def _weight_n(exp: Experiment) -> float:
    return (exp.robot.total_mass_kg + exp.run.payload_mass_kg) * GRAVITY_M_S2


class ChassisResonance(OtherForm):
    """A chassis mode moving each leg's base with its own weight and the mode's phase.

    Leg ``j``'s drive is ``|1 + w_j m H(f)|`` of its own, with ``H = r^2 / (1 - r^2 + 2 i z r)``
    the base motion of a resonance over its excitation: it adds below the mode and removes
    above it. ``pattern`` 0: the front and rear legs against the middle ones (``w`` 1, -0.6);
    1: the left side against the right (1, 0.3).
    """

    name = "chassis_resonance"
    expected = "chassis_mode"
    ranges = {"frequency_hz": (145.0, 170.0), "mass_ratio": (0.25, 0.45), "damping_ratio": (0.05, 0.1)}

    def __init__(self, pattern: int = 0) -> None:
        self.pattern = pattern
        self.name = f"chassis_resonance_{('ends', 'sides')[pattern]}"

    def weights(self, n_legs: int) -> np.ndarray:
        w = np.ones(n_legs)
        if self.pattern == 0:
            mid = (n_legs // 2) // 2
            w[[mid, n_legs - 1 - mid]] = -0.6
        else:
            w[n_legs // 2 :] = 0.3
        return w

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        r = exp.condition.frequency_hz / values["frequency_hz"]
        h = r * r / complex(1.0 - r * r, 2.0 * values["damping_ratio"] * r)
        scale = np.abs(1.0 + self.weights(exp.robot.n_legs) * values["mass_ratio"] * h)
        return replace(exp, robot=exp.robot.with_legs(gain_scale=np.maximum(scale, 0.02)))


class SaturatingPiezo(OtherForm):
    """A piezo whose strain saturates: drive ``V_s tanh(V / V_s)``, the gain right at 30 V."""

    name = "saturating_piezo"
    expected = "piezo_nonlinearity"
    ranges = {"saturation_v": (28.0, 45.0)}
    calibration_v = 30.0

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        vs, v = values["saturation_v"], exp.condition.amplitude_v
        gain = np.tanh(v / vs) / (v / vs) / (np.tanh(self.calibration_v / vs) / (self.calibration_v / vs))
        return replace(exp, condition=replace(exp.condition, amplitude_v=v * float(gain)))


class StickySurface(OtherForm):
    """A wetted surface: a pull-off force per foot relative to the robot's weight, and the
    impacts' restitution lost to the liquid."""

    name = "sticky_surface"
    expected = "foot_adhesion"
    ranges = {"pulloff_per_weight": (0.07, 0.16), "restitution_kept": (0.3, 0.7)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        s = exp.run.surface
        surf = replace(
            s,
            adhesion_force_n=s.adhesion_force_n + values["pulloff_per_weight"] * _weight_n(exp),
            coefficient_of_restitution=s.coefficient_of_restitution * values["restitution_kept"],
        )
        return replace(exp, run=replace(exp.run, surface=surf))


class ViscoelasticGround(OtherForm):
    """A soft, lossy ground under each foot: complex stiffness ``k_g (1 + i eta)`` in series with the leg.

    The series stiffness's real part softens the leg; its imaginary part over the drive's
    angular frequency adds damping: a loss that grows as the drive slows.
    """

    name = "viscoelastic_ground"
    expected = "ground_compliance"
    ranges = {"stiffness_ratio": (0.8, 2.0), "loss_factor": (0.2, 0.6)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        robot = exp.robot
        k = robot.first_mode_stiffness_per_mass
        kg = values["stiffness_ratio"] * k * complex(1.0, values["loss_factor"])
        series = k * kg / (k + kg)
        omega = 2 * np.pi * exp.condition.frequency_hz
        added = np.imag(series) / omega
        return replace(
            exp,
            robot=robot.with_legs(
                stiffness_scale=np.real(series) / k,
                damping_scale=1.0 + added / robot.first_mode_damping_per_mass,
            ),
        )


class DiagonalFeet(OtherForm):
    """Two diagonal feet (front left, rear right) raised above the rest by ``height_um``."""

    name = "diagonal_feet"
    expected = "uneven_loading"
    ranges = {"height_um": (90.0, 160.0)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        n = exp.robot.n_legs
        height = exp.robot.foot_clearance_m.copy()
        height[[0, n // 2]] += 1e-6 * values["height_um"]  # leg 1 and the right side's rear leg
        return replace(exp, robot=replace(exp.robot, foot_clearance_m=height - height.min()))


class HangingCord(OtherForm):
    """A power cord leaving the rear: a rearward pull and its hanging weight on the body,
    both relative to the robot's weight."""

    name = "hanging_cord"
    expected = "tether_drag"
    ranges = {"pull_per_weight": (0.015, 0.03), "weight_per_weight": (0.05, 0.15)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        w = _weight_n(exp)
        fwd, vert = exp.run.body_force_n
        force = (fwd - values["pull_per_weight"] * w, vert - values["weight_per_weight"] * w)
        return replace(exp, run=replace(exp.run, body_force_n=force))


class SqueezeFilm(OtherForm):
    """Air squeezed between leg and chassis: leg damping ``b (1 + q sqrt(f / 100 Hz))``."""

    name = "squeeze_film"
    expected = "leg_damping"
    ranges = {"q": (1.2, 2.5)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        scale = 1.0 + values["q"] * np.sqrt(exp.condition.frequency_hz / 100.0)
        return replace(exp, robot=exp.robot.with_legs(damping_scale=np.full(exp.robot.n_legs, scale)))


class StiffeningLegs(OtherForm):
    """Legs stiffened and weighed down by a thicker bond layer.

    The layer stiffens each leg by ``1 + a`` and adds ``b`` of its modal mass: per unit
    mass, the stiffness goes as ``(1 + a) / (1 + b)`` and the damping and the actuator's
    force as ``1 / (1 + b)``. The resonances shift up and the legs drive a little less.
    """

    name = "stiffening_legs"
    expected = "leg_stiffness"
    ranges = {"stiffness_added": (0.3, 0.5), "mass_added": (0.05, 0.15)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        n, heavier = exp.robot.n_legs, 1.0 + values["mass_added"]
        return replace(
            exp,
            robot=exp.robot.with_legs(
                stiffness_scale=np.full(n, (1.0 + values["stiffness_added"]) / heavier),
                damping_scale=np.full(n, 1.0 / heavier),
                gain_scale=np.full(n, 1.0 / heavier),
            ),
        )


class SlipperySurface(OtherForm):
    """A dusty or lubricated surface: the friction coefficient a fraction of the config's.

    No library effect changes friction alone (adhesion raises it with its pull-off force).
    """

    name = "slippery_surface"
    expected = UNEXPLAINED
    ranges = {"friction_kept": (0.25, 0.5)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        s = exp.run.surface
        surf = replace(s, coefficient_of_friction=s.coefficient_of_friction * values["friction_kept"])
        return replace(exp, run=replace(exp.run, surface=surf))


class WeakLeg(OtherForm):
    """One cracked actuator (the rear right leg's) driving at a fraction of its gain.

    A leg that carries the robot: the middle legs hardly touch the ground of the unloaded
    80 mm robot, and one of theirs this weak slows it by less than its legs' spread.
    """

    name = "weak_leg"
    expected = UNEXPLAINED
    ranges = {"gain_kept": (0.1, 0.35)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        scale = np.ones(exp.robot.n_legs)
        scale[exp.robot.n_legs // 2] = values["gain_kept"]  # the right rear leg: the right side runs rear to front
        return replace(exp, robot=exp.robot.with_legs(gain_scale=scale))


def forms() -> list[OtherForm | None]:
    """The benchmark's cycle: every form, and ``None`` (no effect) twice."""
    return [
        ChassisResonance(0),
        SaturatingPiezo(),
        StickySurface(),
        None,
        ViscoelasticGround(),
        DiagonalFeet(),
        HangingCord(),
        ChassisResonance(1),
        SqueezeFilm(),
        StiffeningLegs(),
        WeakLeg(),
        SlipperySurface(),
        None,
    ]
