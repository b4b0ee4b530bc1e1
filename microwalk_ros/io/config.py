"""Robot and surface configs: YAML under ``config/``, validated once, here.

Every parameter in a robot YAML is ``{value, unit, source}``. Loading converts to SI,
checks ranges and lengths, derives what the paper does not state (the actuator gain
from the stated free deflection), and fails with :class:`ConfigError` naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from ..core.calibration import gain_for_free_amplitude
from ..core.modes import leg_modes
from ..core.robot import RobotParams, Surface, mode_parameters
from .units import to_si

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"
ROBOT_FORMAT = "microwalk-robot/1"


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


def config_dir() -> Path:
    """Where the shipped configs are: next to the package in a source tree or installed share."""
    candidates = [CONFIG_DIR, Path(__file__).resolve().parents[2] / "config"]
    try:
        from ament_index_python.packages import get_package_share_directory  # optional, ROS installs

        candidates.append(Path(get_package_share_directory("microwalk_ros")) / "config")
    except Exception:  # noqa: BLE001 - not installed as a ROS package
        pass
    for c in candidates:
        if (c / "robots").is_dir():
            return c
    raise ConfigError(f"no config directory found (looked in {', '.join(str(c) for c in candidates)})")


def robot_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "robots").glob("*.yaml"))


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

    def quantity(
        self,
        key: str,
        *,
        minimum: float | None = None,
        exclusive: bool = False,
        maximum: float | None = None,
        length: int | None = None,
        required: bool = True,
    ):
        """A ``{value, unit}`` entry in SI: a float, or an array when ``length`` is set."""
        node = self.child(key, required)
        if node is None:
            return None
        if not isinstance(node.data, dict) or "value" not in node.data:
            raise node.fail("must be a mapping with 'value', 'unit' and 'source'")
        unit = str(node.data.get("unit", "1"))
        raw = node.data["value"]
        try:
            arr = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise node.fail(f"value must be a number or a list of numbers, got {raw!r}") from None
        if length is not None:
            if arr.ndim == 0:
                arr = np.full(length, float(arr))
            elif arr.shape != (length,):
                raise node.fail(f"value must have {length} entries (one per leg), got {arr.size}")
        elif arr.ndim != 0:
            raise node.fail(f"value must be a single number, got {raw!r}")
        if not np.all(np.isfinite(arr)):
            raise node.fail("value must be finite")
        try:
            si = to_si(1.0, unit, node.path) * arr
        except ValueError as exc:  # an unknown unit: the message names the field, add the file
            raise ConfigError(f"{self.where}: {exc}") from None
        bad = np.zeros(arr.shape, dtype=bool)
        allowed = []
        if minimum is not None:
            bad |= (si <= minimum) if exclusive else (si < minimum)
            allowed.append(f"{'>' if exclusive else '>='} {minimum:g}")
        if maximum is not None:
            bad |= si > maximum
            allowed.append(f"<= {maximum:g}")
        if np.any(bad):
            raise node.fail(f"value {raw!r} out of range: must be {' and '.join(allowed)} (SI)")
        return float(si) if length is None else si


def _load_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a YAML mapping")
    return data


def resolve_robot_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    candidate = config_dir() / "robots" / f"{name_or_path}.yaml"
    if not candidate.exists():
        raise ConfigError(
            f"unknown robot {str(name_or_path)!r}; known: {', '.join(robot_names())}, or a path to a robot YAML"
        )
    return candidate


@lru_cache(maxsize=32)
def _load_robot_cached(path: str) -> RobotConfig:
    return _parse_robot(Path(path))


def load_robot(name_or_path: str | Path) -> RobotConfig:
    """Load a robot config by name (``proto_80mm``) or by path."""
    return _load_robot_cached(str(resolve_robot_path(name_or_path).resolve()))


def _parse_robot(path: Path) -> RobotConfig:
    data = _load_yaml(path)
    r = _Reader(data, str(path))
    fmt = data.get("format")
    if fmt != ROBOT_FORMAT:
        raise r.fail(f"format must be {ROBOT_FORMAT!r}, got {fmt!r}")
    name = str(data.get("name") or path.stem)
    mass = r.child("mass")
    total = mass.quantity("total", minimum=0, exclusive=True)
    beam = mass.quantity("leg_beam", minimum=0, exclusive=True)
    foot = mass.quantity("foot", minimum=0)
    legs = r.child("legs")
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
    lateral = legs.quantity("lateral", minimum=0, exclusive=True)
    forward = legs.quantity("forward", length=pairs)
    depth = legs.quantity("depth", minimum=0)
    # Leg numbering (core.robot): left side front to rear, then right side rear to front.
    feet = np.zeros((n_legs, 3))
    for p in range(pairs):
        feet[p] = (-lateral, forward[p], -depth)
        feet[n_legs - 1 - p] = (lateral, forward[p], -depth)
    k1 = legs.quantity("first_mode_stiffness", minimum=0, exclusive=True, length=n_legs)
    b1 = legs.quantity("first_mode_damping", minimum=0, exclusive=True, length=n_legs)
    clearance = legs.quantity("foot_clearance", minimum=0, maximum=0.01, length=n_legs)
    act = r.child("actuator")
    ratio = act.quantity("vertical_over_forward", minimum=0, exclusive=True)
    sign_node = act.child("forward_sign")
    sign = sign_node.data.get("value") if isinstance(sign_node.data, dict) else None
    if sign not in (-1, 1):
        raise sign_node.fail(f"value must be -1 or 1, got {sign!r}")
    drag = r.quantity("air_drag", minimum=0)
    forward_per_vertical = np.full(n_legs, sign / ratio)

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
        forward_per_vertical=forward_per_vertical,
        foot_clearance_m=clearance,
        drag_coefficient_kg_m=drag,
    )
    gain = _actuator_gain(act, params)
    params = RobotParams(**{**params.__dict__, "actuator_gain_m_s2_per_v": np.full(n_legs, gain)})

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
    return RobotConfig(
        params=params,
        variation=variation,
        nominal_frequency_hz=drive.quantity("frequency", minimum=0, exclusive=True),
        nominal_amplitude_v=drive.quantity("amplitude", minimum=0),
        time_step_s=r.quantity("time_step", minimum=0, exclusive=True, maximum=1e-3),
        path=path,
        effects=tuple(effects),
    )


def _actuator_gain(act: _Reader, params: RobotParams) -> float:
    """First-mode actuator gain: given, calibrated to a free amplitude, or scaled."""
    if act.child("gain", required=False) is not None:
        return act.quantity("gain", minimum=0, exclusive=True)
    k, b, _ = mode_parameters(params, 2)
    shapes = leg_modes(2, params.leg_beam_mass_kg, params.foot_mass_kg)
    relative = shapes.pulse_mass_kg[0] / shapes.pulse_mass_kg
    cal = act.child("calibration", required=False)
    if cal is not None:
        target = cal.quantity("free_vertical_amplitude", minimum=0, exclusive=True)
        volts = cal.quantity("amplitude", minimum=0, exclusive=True)
        return gain_for_free_amplitude(k, b, relative, target, volts)
    scaled = act.child("scaled_from", required=False)
    if scaled is None:
        raise act.fail("needs one of 'gain', 'calibration' or 'scaled_from'")
    robot_node = scaled.child("robot").child("value")
    other = load_robot(str(robot_node.data)).params
    factor = scaled.quantity("factor", minimum=0, exclusive=True)
    # static first-mode deflection per volt of the reference robot, scaled by geometry
    static_per_volt = float(np.mean(other.actuator_gain_m_s2_per_v / other.first_mode_stiffness_per_mass))
    return float(np.mean(params.first_mode_stiffness_per_mass)) * static_per_volt * factor


@lru_cache(maxsize=8)
def load_surfaces(path: str | None = None) -> dict[str, Surface]:
    """Surfaces by name (Table 4 and any the user adds to ``config/surfaces.yaml``)."""
    p = Path(path) if path else config_dir() / "surfaces.yaml"
    data = _load_yaml(p)
    out = {}
    for name, entry in (data.get("surfaces") or {}).items():
        try:
            out[name] = Surface(
                name, float(entry["cor"]), float(entry["cof"]), 1e-3 * float(entry.get("adhesion_mn", 0.0))
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"{p}: surfaces.{name}: needs numeric 'cof' and 'cor', optional 'adhesion_mn' >= 0 ({exc})"
            ) from None
    return out


def surface(name: str) -> Surface:
    """A named surface; ``ValueError`` listing the known ones otherwise."""
    known = load_surfaces()
    if name not in known:
        raise ConfigError(f"unknown surface {name!r}; known: {', '.join(sorted(known))}")
    return known[name]
