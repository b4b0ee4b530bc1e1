"""Robot and surface configs: YAML under ``config/``, validated once, here.

Every parameter in a robot YAML is ``{value, unit, source}``. Loading converts to SI,
checks ranges and lengths, derives what the paper does not state (the actuator gain
from the stated free deflection), and fails with :class:`ConfigError` naming the field.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from ..core.calibration import calibration_modes, gain_for_free_amplitude, held_foot_columns, with_free_motion_ratio
from ..core.laminate import Laminate
from ..core.robot import MIN_TIME_STEP_S, RobotParams, Surface
from .units import to_si

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"
ROBOT_FORMAT = "microwalk-robot/1"
SURFACES_FORMAT = "microwalk-surfaces/1"
QUANTITY_KEYS = ("value", "unit", "source", "spread", "bounds")
# the fields of a robot YAML, by section (README, "Your own robot")
ROBOT_FIELDS = {
    section: tuple(keys.split())
    for section, keys in {
        "": "format name description mass chassis legs actuator air_drag variation nominal_drive time_step "
        "fast_time_step effects",
        "fast_time_step": "longest steps_per_period source",
        "mass": "total leg_beam foot",
        "chassis": "size",
        "legs": "pairs lateral forward depth first_mode_stiffness first_mode_damping higher_modes foot_clearance "
        "effective_masses mode_axes forward_frequency_ratio principal_axis_tilt beam",
        "legs.beam": "length width thickness density",
        "legs.higher_modes": "frequency frequency_ratio stiffness damping_ratio damping source",
        "legs.mode_axes": "forward vertical source",
        "legs.effective_masses": "modal pulse participation source",
        "actuator": "gain calibration scaled_from laminate vertical_over_forward forward_sign",
        "actuator.laminate": "length width thickness modulus d31 passive_beams",
        "actuator.calibration": "free_vertical_amplitude amplitude",
        "actuator.scaled_from": "robot factor",
        "variation": "stiffness_rel_std damping_rel_std gain_rel_std",
        "nominal_drive": "frequency amplitude",
    }.items()
}
SURFACE_FIELDS = ("cof", "cor", "adhesion_mn", "cof_pm", "cor_pm", "source")


class ConfigError(ValueError):
    """A config is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class Variation:
    """Relative standard deviations of per-leg parameters for Monte Carlo runs."""

    stiffness_rel_std: float = 0.0
    damping_rel_std: float = 0.0
    gain_rel_std: float = 0.0


@dataclass(frozen=True)
class RobotConfig:
    """A loaded robot: its parameters and the run defaults its config states."""

    params: RobotParams
    variation: Variation
    nominal_frequency_hz: float
    nominal_amplitude_v: float
    time_step_s: float
    path: Path
    effects: tuple = field(default=())  # ({'name': ..., 'params': {...}}, ...): unmodelled effects added
    # the step studies run at by default: the longest the speed is converged at, and no longer
    # than a drive period over ``fast_steps_per_period``; None: time_step_s
    fast_time_step_s: float | None = None
    fast_steps_per_period: float | None = None
    derivation: tuple[str, ...] = ()  # how loading derived the masses, gain and forward actuation (microwalk robot)

    def fast_step_s(self, frequency_hz: float) -> float:
        """The longest converged step for a drive at ``frequency_hz``: ``fast_time_step`` or a
        period over ``steps_per_period``, whichever is shorter, rounded down to two significant
        figures, and never shorter than ``time_step_s`` (which it is without a fast step)."""
        if self.fast_time_step_s is None:
            return self.time_step_s
        dt = min(self.fast_time_step_s, 1.0 / (self.fast_steps_per_period * frequency_hz))
        scale = 10.0 ** (math.floor(math.log10(dt)) - 1)
        return max(self.time_step_s, math.floor(dt / scale * (1 + 1e-9)) * scale)


@lru_cache(maxsize=1)
def config_dir() -> Path:
    """Where the shipped configs are: next to the package in a source tree or installed share.

    Found once per process (every robot and surface load asks; a miss is not kept)."""
    candidates = [
        CONFIG_DIR,
        Path(__file__).resolve().parents[2] / "config",  # a source tree
        Path(sys.prefix) / "share" / "microwalk_ros" / "config",  # pip install (setup.py's data_files)
    ]
    for c in candidates:  # before the ament index, whose lookup is slow
        if (c / "robots").is_dir():
            return c
    try:
        from ament_index_python.packages import get_package_share_directory  # optional, ROS installs

        share = Path(get_package_share_directory("microwalk_ros")) / "config"
    except Exception:  # noqa: BLE001 - not installed as a ROS package
        share = None
    if share is not None:
        if (share / "robots").is_dir():
            return share
        candidates.append(share)
    raise ConfigError(f"no config directory found (looked in {', '.join(str(c) for c in candidates)})")


def robot_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "robots").glob("*.yaml"))


def _bounds(node: _Reader, value: object) -> tuple[float, float]:
    """An entry's physical bounds (``{value: [low, high], source}``, in the entry's unit), its value within them.

    What ``microwalk identify`` may search for a parameter the paper does not state.
    """
    if not isinstance(node.data, dict) or "value" not in node.data or "source" not in node.data:
        raise node.fail("must be a mapping {value: [low, high], source: why}, in the entry's unit")
    node.only("value", "source")
    try:
        low, high = (float(v) for v in node.data["value"])
    except (TypeError, ValueError):
        raise node.fail(f"value must be [low, high], got {node.data['value']!r}") from None
    if not (np.isfinite(low) and np.isfinite(high) and low < high):
        raise node.fail(f"value must be finite with low < high, got {node.data['value']!r}")
    try:
        inside = np.all((low <= np.asarray(value, dtype=float)) & (np.asarray(value, dtype=float) <= high))
    except (TypeError, ValueError):
        inside = True  # the entry's own check names a malformed value
    if not inside:
        raise node.fail(f"the entry's value {value!r} lies outside its bounds [{low:g}, {high:g}]")
    return low, high


class _Reader:
    """Walks a YAML mapping and reports errors with the dotted field path."""

    def __init__(self, data: object, where: str, path: str = "") -> None:
        self.data, self.where, self.path = data, where, path

    def fail(self, msg: str) -> ConfigError:
        return ConfigError(f"{self.where}: {self.path or '<top>'}: {msg}")

    def child(self, key: str, required: bool = True) -> _Reader | None:
        if not isinstance(self.data, dict):
            raise self.fail("must be a mapping")
        name = f"{self.path}.{key}" if self.path else key
        if key not in self.data:
            if required:
                raise ConfigError(f"{self.where}: {name}: missing")
            return None
        return _Reader(self.data[key], self.where, name)

    def only(self, *allowed: str) -> None:
        """Refuse keys this mapping does not know: a misspelt optional field would otherwise go unread."""
        if not isinstance(self.data, dict):
            raise self.fail("must be a mapping")
        unknown = [str(k) for k in self.data if k not in allowed]
        if unknown:
            raise self.fail(f"unknown field {unknown[0]!r}; allowed: {', '.join(allowed)}")

    def _entry(self, key: str, required: bool) -> tuple[_Reader | None, object, float]:
        """A ``{value, unit, source}`` entry: its reader, raw value and the unit's SI factor."""
        node = self.child(key, required)
        if node is None:
            return None, None, 1.0
        if not isinstance(node.data, dict):
            raise node.fail("must be a mapping with 'value', 'unit' and 'source'")
        node.only(*QUANTITY_KEYS)
        if "value" not in node.data or "unit" not in node.data:
            raise node.fail("must be a mapping with 'value', 'unit' and 'source'")
        try:
            factor = to_si(1.0, str(node.data["unit"]), node.path)
        except ValueError as exc:  # an unknown unit: the message names the field, add the file
            raise ConfigError(f"{self.where}: {exc}") from None
        if "bounds" in node.data:
            _bounds(node.child("bounds"), node.data["value"])
        return node, node.data["value"], factor

    @staticmethod
    def _checked(node: _Reader, raw: object, si: np.ndarray, minimum, exclusive, maximum) -> None:
        if not np.all(np.isfinite(si)):
            raise node.fail("value must be finite")
        bad = np.zeros(si.shape, dtype=bool)
        allowed = []
        if minimum is not None:
            bad |= (si <= minimum) if exclusive else (si < minimum)
            allowed.append(f"{'>' if exclusive else '>='} {minimum:g}")
        if maximum is not None:
            bad |= si > maximum
            allowed.append(f"<= {maximum:g}")
        if np.any(bad):
            raise node.fail(f"value {raw!r} out of range: must be {' and '.join(allowed)} (SI)")

    def quantity(
        self,
        key: str,
        *,
        minimum: float | None = None,
        exclusive: bool = False,
        maximum: float | None = None,
        length: int | None = None,
        per: str = "leg",
        required: bool = True,
    ):
        """A ``{value, unit}`` entry in SI: a float, or with ``length`` an array (one number, or one per ``per``)."""
        node, raw, factor = self._entry(key, required)
        if node is None:
            return None
        try:
            arr = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise node.fail(f"value must be a number or a list of numbers, got {raw!r}") from None
        if length is not None:
            if arr.ndim == 0:
                arr = np.full(length, float(arr))
            elif arr.shape != (length,):
                raise node.fail(f"value must have {length} entries (one per {per}), got {arr.size}")
        elif arr.ndim != 0:
            raise node.fail(f"value must be a single number, got {raw!r}")
        si = factor * arr
        self._checked(node, raw, si, minimum, exclusive, maximum)
        return float(si) if length is None else si

    def series(self, key: str, per: str, *, minimum: float | None, exclusive: bool = True) -> np.ndarray:
        """An entry in SI given for each of a list of items (beam layers, modes): one number, or a list."""
        node, raw, factor = self._entry(key, True)
        try:
            arr = np.atleast_1d(np.asarray(raw, dtype=float))
        except (TypeError, ValueError):
            arr = np.empty((0, 0))
        if arr.ndim != 1 or arr.size == 0:
            raise node.fail(f"value must be a number or a list of numbers (one per {per}), got {raw!r}")
        self._checked(node, raw, factor * arr, minimum, exclusive, None)
        return factor * arr

    def per_mode(self, key: str, n_legs: int, *, minimum: float, exclusive: bool = True) -> np.ndarray:
        """A per-mode entry in SI, (legs, modes): ``value`` lists the modes, each one number or one per leg."""
        node, raw, factor = self._entry(key, True)
        modes = raw if isinstance(raw, list) else [raw]
        if not modes:
            raise node.fail("value must list at least one mode")
        out = np.empty((n_legs, len(modes)))
        for i, mode in enumerate(modes):
            try:
                arr = np.asarray(mode, dtype=float)
            except (TypeError, ValueError):
                arr = np.empty((0, 0))
            if arr.ndim == 0:
                arr = np.full(n_legs, float(arr))
            if arr.shape != (n_legs,):
                raise node.fail(
                    f"value[{i}] must be a number or {n_legs} numbers (one per leg), got {mode!r}; "
                    "value lists the modes"
                )
            out[:, i] = factor * arr
        self._checked(node, raw, out, minimum, exclusive, None)
        return out


def _load_yaml(path: Path) -> dict:
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, not a YAML file")
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}: not valid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a YAML mapping")
    return data


def resolve_robot_path(name_or_path: str | Path) -> Path:
    """A robot config's file: the path given, or the shipped config of that name."""
    text = str(name_or_path)
    if not text.strip():
        raise ConfigError(f"robot: a config name ({', '.join(robot_names())}) or a robot YAML's path, got {text!r}")
    p = Path(name_or_path)
    candidate = config_dir() / "robots" / f"{text}.yaml"
    try:
        if p.suffix in (".yaml", ".yml") or p.exists():
            return p
        found = candidate.exists()
    except OSError:  # a name too long for a path
        found = False
    if not found:
        shown = repr(text) if len(text) <= 80 else f"{text[:60]!r}... ({len(text)} characters)"
        raise ConfigError(f"unknown robot {shown}; known: {', '.join(robot_names())}, or a path to a robot YAML")
    return candidate


@lru_cache(maxsize=32)
def _load_robot_cached(path: str, version: tuple[int, int]) -> RobotConfig:
    return _parse_robot(Path(path))


def load_robot(name_or_path: str | Path) -> RobotConfig:
    """Load a robot config by name (``proto_80mm``) or by path.

    Read again when the file changes (its modification time and size are part of the
    cache key), so a robot being tuned is never served from an older read.
    """
    path = resolve_robot_path(name_or_path).resolve()
    return _load_robot_cached(str(path), _version(path, "file"))


def _version(path: Path, what: str) -> tuple[int, int]:
    """What tells one state of a config file from the next: its modification time and size."""
    try:
        stat = path.stat()
    except OSError:
        raise ConfigError(f"{path}: no such {what}") from None
    return stat.st_mtime_ns, stat.st_size


def _parse_robot(path: Path) -> RobotConfig:
    data = _load_yaml(path)
    r = _Reader(data, str(path))
    fmt = data.get("format")
    if fmt != ROBOT_FORMAT:
        raise r.fail(f"format must be {ROBOT_FORMAT!r}, got {fmt!r}")
    r.only(*ROBOT_FIELDS[""])
    for section in ("mass", "chassis", "legs", "actuator", "variation", "nominal_drive"):
        if section in data:
            r.child(section).only(*ROBOT_FIELDS[section])
    name = str(data.get("name") or path.stem)
    mass, legs = r.child("mass"), r.child("legs")
    total = mass.quantity("total", minimum=0, exclusive=True)
    beam = _beam_mass(mass, legs.child("beam", required=False))
    foot = mass.quantity("foot", minimum=0)
    pairs_node = legs.child("pairs")
    pairs = pairs_node.data
    if not isinstance(pairs, int) or pairs < 1:
        raise pairs_node.fail(f"must be a whole number >= 1, got {pairs!r}")
    n_legs = 2 * pairs
    chassis_mass = total - n_legs * (beam + foot)
    if chassis_mass <= 0:
        raise mass.fail(
            f"legs ({n_legs} x {(beam + foot) * 1e3:g} g) weigh more than the total {total * 1e3:g} g; "
            "leg_beam + foot must be below total / legs"
        )
    size = r.child("chassis").quantity("size", minimum=0, exclusive=True, length=3)
    lateral = legs.quantity("lateral", minimum=0, exclusive=True, length=pairs, per="pair")
    forward = legs.quantity("forward", length=pairs, per="pair")
    depth = legs.quantity("depth", minimum=0)
    # Leg numbering (core.robot): left side front to rear, then right side rear to front.
    feet = np.zeros((n_legs, 3))
    for p in range(pairs):
        feet[p] = (-lateral[p], forward[p], -depth)
        feet[n_legs - 1 - p] = (lateral[p], forward[p], -depth)
    k1 = legs.quantity("first_mode_stiffness", minimum=0, exclusive=True, length=n_legs)
    b1 = legs.quantity("first_mode_damping", minimum=0, exclusive=True, length=n_legs)
    clearance = legs.quantity("foot_clearance", minimum=0, maximum=0.01, length=n_legs)
    higher_k, higher_b = _higher_modes(legs.child("higher_modes", required=False), n_legs, k1)
    masses = _effective_masses(legs.child("effective_masses", required=False), beam + foot)
    axes = _mode_axes(legs.child("mode_axes", required=False))
    # forward over vertical bending frequencies (every mode); absent: 1, one axis
    forward_ratio = legs.quantity(
        "forward_frequency_ratio", minimum=0, exclusive=True, maximum=100, length=n_legs, required=False
    )
    # the leg's principal bending axes turned from the body's y and z (an oblique section)
    tilt = legs.quantity("principal_axis_tilt", minimum=-1.4, maximum=1.4, length=n_legs, required=False)
    act = r.child("actuator")
    # the free foot's vertical over forward amplitude (Fig. 12), measured per leg
    ratio = act.quantity("vertical_over_forward", minimum=0, exclusive=True, length=n_legs)
    sign_node = act.child("forward_sign")
    sign = sign_node.data.get("value") if isinstance(sign_node.data, dict) else None
    if sign not in (-1, 1):
        raise sign_node.fail(f"value must be -1 or 1, got {sign!r}")
    drag = r.quantity("air_drag", minimum=0)

    params = RobotParams(
        name=name,
        chassis_mass_kg=chassis_mass,
        chassis_size_m=tuple(size),
        leg_beam_mass_kg=beam,
        foot_mass_kg=foot,
        foot_position_m=feet,
        first_mode_stiffness_per_mass=k1,
        first_mode_damping_per_mass=b1,
        actuator_gain_m_s2_per_v=np.ones(n_legs),
        forward_per_vertical=np.full(n_legs, float(sign)),
        foot_clearance_m=clearance,
        drag_coefficient_kg_m=drag,
        higher_mode_stiffness_per_mass=higher_k,
        higher_mode_damping_per_mass=higher_b,
        effective_masses_kg=masses,
        mode_axes=axes,
        forward_frequency_ratio=forward_ratio,
        principal_axis_tilt_rad=tilt,
    )
    # identified: the forward actuation that gives the free ratio (the actuation ratio itself
    # where forward and vertical bend alike). The ratio does not depend on the gain; the
    # gain, with turned axes, on the forward actuation (its family moves the foot vertically
    # too): the ratio first, then the gain
    params = with_free_motion_ratio(params, ratio)
    gain, gain_how = _actuator_gain(act, params)
    params = RobotParams(**{**params.__dict__, "actuator_gain_m_s2_per_v": np.full(n_legs, gain)})
    layered = "beam" in legs.data
    derivation = (
        f"leg beam {beam * 1e3:.4g} g ({'rho A L over its layers, legs.beam' if layered else 'mass.leg_beam'}); "
        f"chassis {chassis_mass * 1e3:.4g} g (the total less {n_legs} legs of beam and foot)",
        f"actuator gain {gain:.4g} m/s^2/V: {gain_how}",
        f"forward actuation: actuation z/y {_per_leg(1 / np.abs(params.forward_per_vertical))} for the free z/y "
        f"{_per_leg(ratio)} at each leg's resonance (actuator.vertical_over_forward)",
    )

    var = r.child("variation", required=False)
    variation = Variation()
    if var is not None:
        variation = Variation(
            stiffness_rel_std=var.quantity("stiffness_rel_std", minimum=0, maximum=0.5),
            damping_rel_std=var.quantity("damping_rel_std", minimum=0, maximum=0.5),
            gain_rel_std=var.quantity("gain_rel_std", minimum=0, maximum=0.5),
        )
    effects = []
    node = r.child("effects", required=False)
    if node is not None:
        if not isinstance(node.data, list):
            raise node.fail("must be a list of {name: ..., params: {...}}")
        for i, item in enumerate(node.data):
            if not isinstance(item, dict) or not isinstance(item.get("name"), str):
                raise ConfigError(f"{path}: effects[{i}]: needs a 'name' (built-in effect or module:Class)")
            params = item.get("params", {}) or {}
            if not isinstance(params, dict) or not all(isinstance(v, (int, float)) for v in params.values()):
                raise ConfigError(f"{path}: effects[{i}].params: must map parameter names to numbers")
            effects.append({"name": item["name"], "params": {k: float(v) for k, v in params.items()}})
    drive = r.child("nominal_drive")
    time_step = r.quantity("time_step", minimum=MIN_TIME_STEP_S, maximum=1e-3)
    fast_step, fast_per_period = None, None
    fast = r.child("fast_time_step", required=False)
    if fast is not None:
        fast.only(*ROBOT_FIELDS["fast_time_step"])
        fast_step = fast.quantity("longest", minimum=time_step, maximum=1e-3)
        fast_per_period = fast.quantity("steps_per_period", minimum=4)
    return RobotConfig(
        params=params,
        variation=variation,
        nominal_frequency_hz=drive.quantity("frequency", minimum=0, exclusive=True),
        nominal_amplitude_v=drive.quantity("amplitude", minimum=0),
        time_step_s=time_step,
        path=path,
        effects=tuple(effects),
        fast_time_step_s=fast_step,
        fast_steps_per_period=fast_per_period,
        derivation=derivation,
    )


def _per_leg(values: np.ndarray) -> str:
    if np.allclose(values, values[0], rtol=1e-9):
        return f"{values[0]:.3g} (every leg)"
    return ", ".join(f"{v:.3g}" for v in values)


def _beam_mass(mass: _Reader, geometry: _Reader | None) -> float:
    """One leg beam's mass: given (``mass.leg_beam``), or ``rho A L`` of its layers (``legs.beam``).

    The mode shapes' effective masses (Eqs. 1-3) scale with ``rho A L``; a layered beam
    (a frame with its piezo strip) adds ``width x thickness x density`` over its layers.
    """
    if (geometry is None) == ("leg_beam" not in mass.data):
        raise mass.fail("needs exactly one of 'leg_beam' (a mass) or legs.beam (length, width, thickness, density)")
    if geometry is None:
        return mass.quantity("leg_beam", minimum=0, exclusive=True)
    geometry.only(*ROBOT_FIELDS["legs.beam"])
    length = geometry.quantity("length", minimum=0, exclusive=True)
    layers = {key: geometry.series(key, "layer", minimum=0.0) for key in ("width", "thickness", "density")}
    counts = {key: values.size for key, values in layers.items()}
    n_layers = max(counts.values())
    for key, count in counts.items():
        if count not in (1, n_layers):
            raise geometry.child(key).fail(f"value lists {count} layers, another field {n_layers}: give one per layer")
    return float(length * np.sum(layers["width"] * layers["thickness"] * layers["density"]))


def _higher_modes(node: _Reader | None, n_legs: int, first_k: np.ndarray) -> tuple:
    """Measured higher modes (2, 3, ...): stiffness and damping per mass, (legs, modes) each.

    ``{value: beam_theory}`` (or no entry): none given, every higher mode from beam theory.
    Otherwise ``frequency`` (the undamped natural frequency, ``sqrt(k) / 2 pi``, where a
    free leg's response peaks for light damping), ``frequency_ratio`` (to the leg's first
    mode, as a derivation gives it) or ``stiffness`` (per mass, as Table 3),
    and optionally ``damping_ratio`` or ``damping`` (per mass), for the same modes.
    """
    if node is None or (isinstance(node.data, dict) and node.data.get("value") == "beam_theory"):
        if node is not None:
            node.only("value", "source")
        return None, None
    node.only(*ROBOT_FIELDS["legs.higher_modes"])
    given = [key for key in ("frequency", "frequency_ratio", "stiffness") if key in node.data]
    if len(given) != 1:
        raise node.fail("needs one of 'frequency', 'frequency_ratio' or 'stiffness' (or value: beam_theory)")
    if given[0] == "frequency":
        stiffness = (2.0 * np.pi * node.per_mode("frequency", n_legs, minimum=0.0)) ** 2
    elif given[0] == "frequency_ratio":  # to each leg's first mode (a width-bending mode: width / thickness)
        stiffness = first_k[:, None] * node.per_mode("frequency_ratio", n_legs, minimum=0.0) ** 2
    else:
        stiffness = node.per_mode("stiffness", n_legs, minimum=0.0)
    below = np.diff(np.column_stack([first_k, stiffness]), axis=1) <= 0.0
    if below.any():
        leg, mode = np.argwhere(below)[0]
        raise node.child(given[0]).fail(
            f"mode {mode + 2} of leg {leg + 1} must lie above mode {mode + 1} (modes in ascending frequency)"
        )
    damped = [key for key in ("damping_ratio", "damping") if key in node.data]
    if len(damped) > 1:
        raise node.fail("give 'damping_ratio' or 'damping', not both")
    if not damped:
        return stiffness, None
    values = node.per_mode(damped[0], n_legs, minimum=0.0)
    if values.shape != stiffness.shape:
        raise node.child(damped[0]).fail(
            f"value lists {values.shape[1]} modes, {given[0]} {stiffness.shape[1]}: give one per higher mode"
        )
    damping = 2.0 * values * np.sqrt(stiffness) if damped[0] == "damping_ratio" else values
    return stiffness, damping


def _effective_masses(node: _Reader | None, leg_mass_kg: float) -> np.ndarray | None:
    """The leg modes' effective masses as the config gives them, (3, modes): modal, pulse, participation.

    The modes' momentum shares ``participation^2 / modal`` add up to less than the leg's
    mass (the rest is in the modes not simulated); a set that claims more has no positive
    definite mass matrix, whatever the model does with it.
    """
    if node is None:
        return None
    node.only(*ROBOT_FIELDS["legs.effective_masses"])
    modal = node.series("modal", "mode", minimum=0.0)
    pulse = node.series("pulse", "mode", minimum=None)  # signed: a uniform force drives some modes backwards
    participation = node.series("participation", "mode", minimum=None)
    for key, values in (("pulse", pulse), ("participation", participation)):
        if values.shape != modal.shape:
            raise node.child(key).fail(f"value lists {values.size} modes, modal {modal.size}: give one per mode")
        if not np.all(values != 0.0):
            raise node.child(key).fail("value must be non-zero for every mode")
    share = float(np.sum(participation**2 / modal))
    if share >= leg_mass_kg:
        raise node.fail(
            f"the modes carry participation^2 / modal = {share * 1e3:.4g} g of momentum, not less than the "
            f"leg's mass ({leg_mass_kg * 1e3:.4g} g, mass.leg_beam + mass.foot)"
        )
    return np.array([modal, pulse, participation])


def _mode_axes(node: _Reader | None) -> np.ndarray | None:
    """Each mode's forward and vertical actuation relative to the leg's, (2, modes); None: one axis."""
    if node is None:
        return None
    node.only(*ROBOT_FIELDS["legs.mode_axes"])
    forward = node.series("forward", "mode", minimum=None)
    vertical = node.series("vertical", "mode", minimum=None)
    if forward.shape != vertical.shape:
        raise node.child("vertical").fail(
            f"value lists {vertical.size} modes, forward {forward.size}: give one of each per mode"
        )
    return np.array([forward, vertical])


def _actuator_gain(act: _Reader, params: RobotParams) -> tuple[float, str]:
    """First-mode actuator gain (given, calibrated to a free amplitude, from laminate theory, or scaled), and how."""
    ways = [key for key in ("gain", "calibration", "laminate", "scaled_from") if key in act.data]
    if len(ways) != 1:
        raise act.fail(
            f"needs exactly one of 'gain', 'calibration', 'laminate' or 'scaled_from', got {', '.join(ways) or 'none'}"
        )
    if ways[0] == "gain":
        return act.quantity("gain", minimum=0, exclusive=True), "given (actuator.gain)"
    # every mode coordinate's drive along z per unit leg gain (both families, with turned axes)
    k, b, _, relative = held_foot_columns(params, calibration_modes(params))
    if ways[0] == "calibration":
        cal = act.child("calibration")
        cal.only(*ROBOT_FIELDS["actuator.calibration"])
        target = cal.quantity("free_vertical_amplitude", minimum=0, exclusive=True)
        volts = cal.quantity("amplitude", minimum=0, exclusive=True)
        gain = gain_for_free_amplitude(k, b, relative, target, volts)
        return gain, f"calibrated to a {target * 1e6:.4g} um free amplitude at {volts:g} V near resonance"
    if ways[0] == "laminate":
        lam = _laminate(act.child("laminate"))
        static = lam.tip_deflection_per_volt()
        # the gain whose modes, summed, deflect the held foot statically by what laminate theory says
        how = (
            f"laminate theory: free curvature {abs(lam.curvature_per_volt()):.4g} 1/m/V, EI "
            f"{lam.bending_stiffness_nm2():.4g} N m^2, {lam.passive_beams} passive beam(s): static tip "
            f"{static * 1e6:.4g} um/V"
        )
        return float(np.mean(static / np.sum(relative / k, axis=1))), how
    scaled = act.child("scaled_from")
    scaled.only(*ROBOT_FIELDS["actuator.scaled_from"])
    robot_node = scaled.child("robot")
    robot_node.only("value", "source")
    other = load_robot(str(robot_node.child("value").data)).params
    factor = scaled.quantity("factor", minimum=0, exclusive=True)
    # static first-mode deflection per volt of the reference robot, scaled by geometry
    static_per_volt = float(np.mean(other.actuator_gain_m_s2_per_v / other.first_mode_stiffness_per_mass))
    how = f"{other.name}'s static first-mode deflection per volt ({static_per_volt * 1e6:.4g} um/V) times {factor:g}"
    return float(np.mean(params.first_mode_stiffness_per_mass)) * static_per_volt * factor, how


def _laminate(node: _Reader) -> Laminate:
    """``actuator.laminate``: the actuated leg beam's layers from the bottom up (core.laminate)."""
    node.only(*ROBOT_FIELDS["actuator.laminate"])
    layers = {
        key: node.series(key, "layer", minimum=None if key == "d31" else 0.0)
        for key in ("width", "thickness", "modulus", "d31")
    }
    n = max(v.size for v in layers.values())
    for key, values in layers.items():
        if values.size not in (1, n):
            raise node.child(key).fail(f"value lists {values.size} layers, another field {n}: give one per layer")
        layers[key] = np.broadcast_to(values, (n,)).copy()
    passive = node.child("passive_beams", required=False)
    beams = 0 if passive is None else passive.data.get("value") if isinstance(passive.data, dict) else None
    if not isinstance(beams, int) or beams < 0:
        raise passive.fail(f"value must be a whole number >= 0, got {beams!r}")
    try:
        return Laminate(
            node.quantity("length", minimum=0, exclusive=True),
            layers["width"],
            layers["thickness"],
            layers["modulus"],
            layers["d31"],
            beams,
        )
    except ValueError as exc:
        raise node.fail(str(exc).removeprefix("laminate: ")) from None


def load_surfaces(path: str | Path | None = None) -> dict[str, Surface]:
    """Surfaces by name from a surfaces file (default: the shipped Table 4 one), validated.

    Read again when the file changes (as :func:`load_robot`), so a running simulator
    picks up an edited file of the user's.
    """
    p = Path(path).resolve() if path else config_dir() / "surfaces.yaml"
    return _load_surfaces_cached(str(p), _version(p, "surfaces file"))


@lru_cache(maxsize=16)
def _load_surfaces_cached(path: str, version: tuple[int, int]) -> dict[str, Surface]:
    p = Path(path)
    data = _load_yaml(p)
    r = _Reader(data, str(p))
    if data.get("format") != SURFACES_FORMAT:
        raise r.fail(f"format must be {SURFACES_FORMAT!r}, got {data.get('format')!r}")
    r.only("format", "surfaces")
    entries = r.child("surfaces")
    if not isinstance(entries.data, dict) or not entries.data:
        raise entries.fail("must map surface names to {cof, cor, source}")
    out = {}
    for name in entries.data:
        entry = entries.child(str(name))
        entry.only(*SURFACE_FIELDS)
        values = {}
        for key, meaning in (("cof", "friction"), ("cor", "restitution"), ("adhesion_mn", None)):
            raw = entry.data.get(key, 0.0 if meaning is None else None)
            if raw is None:
                raise entry.fail(f"needs '{key}' (coefficient of {meaning})")
            if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not np.isfinite(raw):
                raise entry.fail(f"{key} must be a finite number, got {raw!r}")
            values[key] = float(raw)
        try:
            out[str(name)] = Surface(str(name), values["cor"], values["cof"], 1e-3 * values["adhesion_mn"])
        except ValueError as exc:  # the range checks of Surface itself
            raise entry.fail(str(exc)) from None
    return out


def surface(spec: str) -> Surface:
    """A surface by name: ``NAME`` from the shipped surfaces, or ``FILE.yaml:NAME`` from the user's file.

    ``ConfigError`` naming the known ones otherwise.
    """
    file, name = _surface_file(spec)
    known = load_surfaces(file)
    where = f" in {file}" if file else ""
    if name not in known:
        raise ConfigError(
            f"unknown surface {name!r}{where}; known: {', '.join(sorted(known))}"
            + ("" if where else ", or FILE.yaml:NAME from a surfaces file of your own")
        )
    return known[name]


def absolute_surface(spec: str, base: Path) -> str:
    """``spec`` with the surfaces file it names (if any) made absolute from ``base``."""
    file, name = _surface_file(spec)
    if file and not Path(file).is_absolute():
        return f"{(base / file).resolve()}:{name}"
    return str(spec)


def _surface_file(spec: str) -> tuple[str | None, str]:
    """``FILE.yaml:NAME`` -> (FILE.yaml, NAME); a plain name -> (None, NAME)."""
    file, sep, name = str(spec).rpartition(":")
    if sep and file.endswith((".yaml", ".yml")):
        return file, name
    return None, str(spec)
