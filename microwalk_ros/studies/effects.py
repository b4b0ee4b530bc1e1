"""Candidate unmodelled effects: model extensions with a few bounded parameters.

An effect is a class with a ``name``, a ``params`` table ``{name: (low, high, default,
unit, meaning)}`` and a method ``apply(experiment, values) -> Experiment`` that returns
the experiment (robot parameters, run parameters and drive condition) as the effect
changes it. The built-in effects below use exactly this interface; a user's effect is
the same kind of class in their own module, named as ``module:Class`` wherever effects
are accepted (``--effect my_module:MyEffect:param=value``, ``diagnose --effect``, robot
YAML ``effects:``).

The built-ins are the effects the paper names as missing from its model.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import replace

import numpy as np

from ..core.robot import GRAVITY_M_S2
from .experiment import Condition, Experiment, apply_all


def leg_resonance_hz(robot) -> float:
    """The legs' mean first-mode frequency (Hz): where frequency-dependent effects are referred to.

    Referring them to the robot's own resonance keeps one set of bounds for robots whose
    drives differ tenfold (the 80 mm robot near 150 Hz, the 30 mm one near 1.4 kHz).
    """
    return float(np.mean(np.sqrt(robot.first_mode_stiffness_per_mass)) / (2.0 * np.pi))


class Effect:
    """Base class: subclasses set ``name``, ``params`` and implement ``apply``."""

    name = "effect"
    params: dict[str, tuple[float, float, float, str, str]] = {}
    log_scale: frozenset[str] = frozenset()  # parameters whose bounds span decades: fitted in log space

    @property
    def spec(self) -> str:
        """How :func:`resolve` finds this effect: its built-in name or ``module:Class``."""
        return getattr(self, "_spec", None) or (
            self.name if self.name in BUILTIN else f"{type(self).__module__}:{type(self).__name__}"
        )

    @spec.setter
    def spec(self, value: str) -> None:
        self._spec = value

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        """The experiment as the effect changes it; by default, the amplitude times :meth:`amplitude_scale`."""
        scale = self.amplitude_scale(exp.condition, values)
        if scale is None:  # pragma: no cover - interface
            raise NotImplementedError(f"effect {self.name} defines neither apply nor amplitude_scale")
        return replace(exp, condition=replace(exp.condition, amplitude_v=exp.condition.amplitude_v * scale))

    def amplitude_scale(self, condition: Condition, values: dict[str, float]) -> float | None:
        """The factor on the drive amplitude if that is all the effect changes, else ``None``.

        An effect that only rescales the amplitude is, at each condition, the nominal model
        at another amplitude: diagnosis then searches its parameters on a table of speeds
        over amplitude instead of a simulation per trial. Such an effect needs no ``apply``.
        """
        return None

    def defaults(self) -> dict[str, float]:
        return {k: v[2] for k, v in self.params.items()}

    def bounds(self) -> list[tuple[float, float]]:
        return [(v[0], v[1]) for v in self.params.values()]

    def to_unit(self, theta) -> np.ndarray:
        """A parameter vector (``params`` order) in the unit cube the fits search.

        Linear in each parameter, or in its logarithm for those in ``log_scale``, so that
        a grid or a step in the cube is as fine at a ratio of 1 as at a ratio of 30.
        """
        out = np.empty(len(self.params))
        for i, (k, (lo, hi, *_)) in enumerate(self.params.items()):
            x = float(theta[i])
            if self._logarithmic(k):
                out[i] = np.log(x / lo) / np.log(hi / lo)
            else:
                out[i] = (x - lo) / (hi - lo)
        return np.clip(out, 0.0, 1.0)

    def from_unit(self, u) -> tuple[float, ...]:
        """The inverse of :meth:`to_unit`, clipped to the bounds."""
        out = []
        for i, (k, (lo, hi, *_)) in enumerate(self.params.items()):
            ui = min(1.0, max(0.0, float(u[i])))
            out.append(float(lo * (hi / lo) ** ui) if self._logarithmic(k) else float(lo + ui * (hi - lo)))
        return tuple(out)

    def _logarithmic(self, key: str) -> bool:
        if key not in self.log_scale:
            return False
        if not self.params[key][0] > 0:
            raise ValueError(f"effect {self.name}: {key} is fitted on a log scale and needs a lower bound > 0")
        return True

    def check(self, values: dict[str, float]) -> dict[str, float]:
        """Complete ``values`` with defaults and check the bounds; ValueError names the parameter."""
        out = self.defaults()
        for k, v in values.items():
            if k not in self.params:
                raise ValueError(f"effect {self.name}: unknown parameter {k!r}; allowed: {', '.join(self.params)}")
            lo, hi = self.params[k][:2]
            if not (lo <= float(v) <= hi):
                raise ValueError(f"effect {self.name}: {k} = {v} outside [{lo:g}, {hi:g}] {self.params[k][3]}")
            out[k] = float(v)
        return out


class ChassisMode(Effect):
    """A compliant chassis mode (the paper's ~180 Hz peak) moving the legs' bases.

    Near its frequency the mode's response ``h = 2 z / |1 - r^2 + 2 i z r|`` (1 at
    resonance, ``r`` the drive over the mode's frequency) changes the legs' drive by
    ``1 + g h``: a chassis moving with the legs adds to their amplitude (``g > 0``), one
    moving against them takes from it (``g < 0``). Uniform over the legs: it only rescales
    the drive.
    """

    name = "chassis_mode"
    params = {
        "frequency_hz": (100.0, 400.0, 180.0, "Hz", "chassis mode frequency"),
        "gain": (-0.9, 3.0, 0.0, "1", "amplitude added at the mode's peak, relative to the drive (< 0: removed)"),
        "damping_ratio": (0.03, 0.3, 0.1, "1", "chassis mode damping ratio"),
    }
    log_scale = frozenset({"damping_ratio"})  # a decade: the peak's width and height go as 1 / ratio

    def amplitude_scale(self, condition: Condition, values: dict[str, float]) -> float:
        r = condition.frequency_hz / values["frequency_hz"]
        z = values["damping_ratio"]
        h = 2 * z / math.sqrt((1 - r * r) ** 2 + (2 * z * r) ** 2)  # 1 at resonance
        return max(0.02, 1.0 + values["gain"] * h)


class PiezoNonlinearity(Effect):
    """Voltage-dependent actuator gain: g(V) = g0 (1 + alpha (V - V_cal)).

    ``V_cal`` is the voltage the gain was calibrated at (30 V for the 80 mm robot, the
    paper's 60 V peak-to-peak), where the nominal gain is right by construction.
    """

    name = "piezo_nonlinearity"
    reference_v = 30.0
    params = {"alpha_per_v": (-0.025, 0.025, 0.0, "1/V", "relative gain change per volt from the calibration voltage")}

    def amplitude_scale(self, condition: Condition, values: dict[str, float]) -> float:
        return max(0.05, 1.0 + values["alpha_per_v"] * (condition.amplitude_v - self.reference_v))


class FootAdhesion(Effect):
    """Adhesion at the foot (capillary or van der Waals): a pull-off force holds feet down.

    An attached foot separates only once its leg pulls harder than the pull-off force,
    and friction grows with it (``c_f (N + F_a)``). Its signature is voltage-dependent:
    at low drive the legs cannot unstick their feet and the speed collapses, while at
    high drive the force matters little. A capillary bridge on a ~1 mm foot holds about
    4 pi gamma R ~ 0.5 mN, hence the bounds. What makes a surface sticky also absorbs its
    impacts: ``restitution_kept`` scales the surface's coefficient of restitution.
    """

    name = "foot_adhesion"
    params = {
        "pulloff_force_mn": (0.0, 10.0, 0.0, "mN", "pull-off force per foot"),
        "restitution_kept": (0.2, 1.0, 1.0, "1", "the surface's coefficient of restitution kept"),
    }

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        s = exp.run.surface
        surf = replace(
            s,
            adhesion_force_n=s.adhesion_force_n + 1e-3 * values["pulloff_force_mn"],
            coefficient_of_restitution=s.coefficient_of_restitution * values["restitution_kept"],
        )
        return replace(exp, run=replace(exp.run, surface=surf))


class GroundCompliance(Effect):
    """A soft ground under each foot: a spring with a dashpot beside it, in series with the leg.

    The ground's stiffness ``k_g = r k`` with a viscous loss ``eta(f) = eta_0 f / f_0``
    (``f_0`` the legs' first resonance, :func:`leg_resonance_hz`)
    (a dashpot's loss grows with frequency) makes the leg's stiffness the series
    ``k k_g (1 + i eta) / (k + k_g (1 + i eta))``: its real part softens the leg, its
    imaginary part over the drive's angular frequency adds damping. Without loss the legs
    soften as ``r / (1 + r)``. (A leg stiffness drift downwards is the lossless case: the
    model cannot tell them apart.)
    """

    name = "ground_compliance"
    params = {
        "stiffness_ratio": (0.3, 50.0, 50.0, "1", "ground stiffness over leg stiffness"),
        "loss_at_resonance": (0.0, 1.0, 0.0, "1", "the ground's loss factor at the legs' resonance (viscous: ~ f)"),
    }
    log_scale = frozenset({"stiffness_ratio"})  # the legs soften as r / (1 + r): 0.3 to 3 matters most

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        robot, f = exp.robot, exp.condition.frequency_hz
        k = robot.first_mode_stiffness_per_mass
        loss = values["loss_at_resonance"] * f / leg_resonance_hz(robot)
        ground = values["stiffness_ratio"] * k * complex(1.0, loss)
        series = k * ground / (k + ground)
        added = np.imag(series) / (2.0 * np.pi * f)
        return replace(
            exp,
            robot=robot.with_legs(
                stiffness_scale=np.real(series) / k, damping_scale=1.0 + added / robot.first_mode_damping_per_mass
            ),
        )


class UnevenLoading(Effect):
    """Feet at different heights, in the three ways a rigid body's feet can differ.

    A rigid body rests the same on feet raised together, or along its length or width (it
    tilts); what changes which feet carry is the rest. For six legs that is three patterns:
    the middle feet against the ends (``middle``), one diagonal pair against the other
    (``twist``: front left and rear right up for a positive value) and one tripod against
    the other (``tripod``: legs 1, 3, 5 up). Heights are added to the config's foot
    clearances and measured from the lowest foot.
    """

    name = "uneven_loading"
    params = {
        "middle_height_change_um": (-400.0, 400.0, 0.0, "um", "change of the middle feet's height"),
        "twist_um": (-300.0, 300.0, 0.0, "um", "front left and rear right feet up, the other diagonal down"),
        "tripod_um": (-300.0, 300.0, 0.0, "um", "legs 1, 3, 5 up, legs 2, 4, 6 down"),
    }

    @staticmethod
    def patterns(n_legs: int) -> np.ndarray:
        """(3, legs): the middle, twist and tripod height patterns."""
        half = n_legs // 2
        pos = np.r_[np.arange(half), np.arange(half)[::-1]]  # 0 front .. half - 1 rear, both sides
        side = np.r_[np.ones(half), -np.ones(n_legs - half)]
        u = pos - 0.5 * (half - 1)
        middle = (np.abs(u) < 0.5 * (half - 1)).astype(float) if half > 2 else np.zeros(n_legs)
        twist = np.where(u < 0, side, -side) * (np.abs(u) > 0)  # front of one side with the rear of the other
        tripod = np.where(np.arange(n_legs) % 2 == 0, 0.5, -0.5)
        return np.array([middle, 0.5 * twist, tripod])

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        p = self.patterns(exp.robot.n_legs)
        change = np.array([values[k] for k in self.params]) @ p
        height = exp.robot.foot_clearance_m + 1e-6 * change
        return replace(exp, robot=replace(exp.robot, foot_clearance_m=height - height.min()))


class TetherDrag(Effect):
    """A power cord pulling the body backwards, relative to the robot's weight.

    A cord's pull scales with what it is made of, not the robot; in units of the robot's
    weight (with its payload) the same bounds suit a 30 mm robot and an 80 mm one. (The
    cord's hanging weight on the body is not fitted: a second parameter costs the directed
    test the power to see a tether the leg spread hides.)
    """

    name = "tether_drag"
    params = {"pull_per_weight": (0.0, 0.06, 0.0, "1", "rearward pull on the body over the robot's weight")}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        weight = (exp.robot.total_mass_kg + exp.run.payload_mass_kg) * GRAVITY_M_S2
        fwd, vert = exp.run.body_force_n
        return replace(exp, run=replace(exp.run, body_force_n=(fwd - values["pull_per_weight"] * weight, vert)))


class LegDamping(Effect):
    """Air or squeeze-film damping of the legs beyond the config's: ``b s (f / f_0)^n``.

    Squeeze films and acoustic radiation damp a vibrating leg more the faster it moves; the
    exponent lets the data say how fast that grows (0: a constant factor).
    """

    name = "leg_damping"
    params = {
        "scale_at_resonance": (0.5, 5.0, 1.0, "1", "leg damping over the config's at the legs' resonance"),
        "exponent": (-1.0, 3.0, 0.0, "1", "growth of that factor with the drive frequency"),
    }
    log_scale = frozenset({"scale_at_resonance"})

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        ratio = exp.condition.frequency_hz / leg_resonance_hz(exp.robot)
        scale = values["scale_at_resonance"] * ratio ** values["exponent"]
        return replace(exp, robot=exp.robot.with_legs(damping_scale=np.full(exp.robot.n_legs, scale)))


class LegStiffness(Effect):
    """The legs stiffer than the config's: their resonances shifted up together.

    A cold lab, a thicker bond layer, a cured adhesive: every leg's modes stiffen by one
    factor, and their frequencies rise by its square root. Softer legs are not this effect's:
    a soft ground without loss softens the legs alike, and from speeds alone the two are one,
    so a softening is named ``ground_compliance`` (its lossless case).
    """

    name = "leg_stiffness"
    params = {"scale": (1.0, 1.6, 1.0, "1", "the legs' stiffness over the config's (frequencies rise by its root)")}
    log_scale = frozenset({"scale"})

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        scale = np.full(exp.robot.n_legs, values["scale"])
        return replace(exp, robot=exp.robot.with_legs(stiffness_scale=scale))


class Combination(Effect):
    """Two (or more) effects at once; parameter ``"effect.param"`` belongs to that effect.

    Diagnosis tries a pair when it may explain a gap clearly better than either alone;
    ``parts`` splits fitted values back into the single effects (for model.yaml).
    """

    def __init__(self, effects: list[Effect]) -> None:
        if len(effects) < 2 or len({e.name for e in effects}) < len(effects):
            raise ValueError("a combination needs two or more different effects")
        self.effects = list(effects)
        self.name = "+".join(e.name for e in effects)
        self.params = {f"{e.name}.{k}": v for e in effects for k, v in e.params.items()}
        self.log_scale = frozenset(f"{e.name}.{k}" for e in effects for k in e.log_scale)
        self._spec = "+".join(e.spec for e in effects)

    def parts(self, values: dict[str, float]) -> list[tuple[Effect, dict[str, float]]]:
        return [(e, {k: values[f"{e.name}.{k}"] for k in e.params}) for e in self.effects]

    def amplitude_scale(self, condition: Condition, values: dict[str, float]) -> float | None:
        scale = 1.0
        for effect, own in self.parts(values):  # applied in turn: each sees the amplitude the last left
            s = effect.amplitude_scale(replace(condition, amplitude_v=condition.amplitude_v * scale), own)
            if s is None:
                return None
            scale *= s
        return scale

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        return apply_all(exp, self.parts(values))


class _LegDrawMean(Effect):
    """Not an unmodelled effect: the real robot's legs' mean of one leg parameter over the
    nominal, which its leg draw moves by about that parameter's spread over ``sqrt(n_legs)``;
    ``bound`` (from the config's variation) limits the scale to ``1 +- bound``."""

    scaled: str  # the RobotParams.with_legs keyword it scales
    meaning: str

    def __init__(self, bound: float = 0.5) -> None:
        if not 0.0 < bound < 1.0:
            raise ValueError(f"{self.name} bound must be in (0, 1), got {bound}")
        self.params = {"scale": (1.0 - bound, 1.0 + bound, 1.0, "1", self.meaning)}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        scale = np.full(exp.robot.n_legs, values["scale"])
        return replace(exp, robot=exp.robot.with_legs(**{self.scaled: scale}))


class RobotGain(_LegDrawMean):
    """The real robot's overall actuator gain over the nominal one.

    Effects with a stall boundary (adhesion) move with it, so diagnosis fits it beside the
    leading effect as a nuisance, judges it alone as a null, and reports it with the
    corrected model; never a verdict.
    """

    name = "robot_gain"
    scaled = "gain_scale"
    meaning = "overall actuator gain over the nominal"

    def amplitude_scale(self, condition: Condition, values: dict[str, float]) -> float | None:
        # the piezo force is gain x voltage: with no offset, a gain scale is an amplitude scale
        return values["scale"] if condition.offset_v == 0.0 else None


class RobotStiffness(_LegDrawMean):
    """The real robot's legs' mean stiffness over the nominal one: their resonances move
    together, as with ``leg_stiffness``, in either direction. Diagnosis judges it alone as a
    null: a stiffening the robot's own legs make is no effect."""

    name = "robot_stiffness"
    scaled = "stiffness_scale"
    meaning = "the legs' mean stiffness over the nominal"


BUILTIN: dict[str, type[Effect]] = {
    cls.name: cls
    for cls in (
        ChassisMode,
        PiezoNonlinearity,
        FootAdhesion,
        GroundCompliance,
        UnevenLoading,
        TetherDrag,
        LegDamping,
        LegStiffness,
    )
}


def resolve(spec: str) -> Effect:
    """An effect by built-in name or ``module:Class``; ValueError lists what exists."""
    if spec in BUILTIN:
        effect = BUILTIN[spec]()
        effect.spec = spec
        return effect
    if ":" in spec:
        module, _, cls_name = spec.partition(":")
        try:
            cls = getattr(importlib.import_module(module), cls_name)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"effect {spec!r}: cannot import ({exc})") from None
        if not (isinstance(cls, type) and issubclass(cls, Effect)):
            raise ValueError(f"effect {spec!r}: {cls_name} is not a microwalk_ros.studies.effects.Effect subclass")
        try:
            effect = cls()
        except Exception as exc:  # noqa: BLE001 - a user's class failing to construct is a user error
            raise ValueError(f"effect {spec!r}: {cls_name}() failed: {exc}") from None
        effect.spec = spec  # how to find it again (model.yaml, reports)
        return effect
    raise ValueError(f"unknown effect {spec!r}; built-in: {', '.join(BUILTIN)}, or module:Class")


def parse_effect(spec: str) -> tuple[Effect, dict[str, float]]:
    """``name:param=value,...`` or ``module:Class:param=value,...`` -> (effect, checked values)."""
    parts = spec.split(":")
    if parts[0] in BUILTIN:
        name, rest = parts[0], ":".join(parts[1:])
    elif len(parts) >= 2:
        name, rest = ":".join(parts[:2]), ":".join(parts[2:])
    else:
        name, rest = spec, ""
    effect = resolve(name)
    values = {}
    for item in filter(None, rest.split(",")):
        if "=" not in item:
            raise ValueError(f"effect {spec!r}: expected param=value, got {item!r}")
        k, v = item.split("=", 1)
        try:
            values[k.strip()] = float(v)
        except ValueError:
            raise ValueError(f"effect {spec!r}: {k} must be a number, got {v!r}") from None
    return effect, effect.check(values)


def from_config(specs) -> list[tuple[Effect, dict[str, float]]]:
    """Effects listed in a robot YAML (``effects: [{name: ..., params: {...}}]``)."""
    out = []
    for spec in specs:
        effect = resolve(spec["name"])
        out.append((effect, effect.check(spec.get("params", {}))))
    return out
