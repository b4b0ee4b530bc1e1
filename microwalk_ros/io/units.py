"""Unit conversion at the config boundary: everything inside is SI."""

from __future__ import annotations

TO_SI = {
    "1": 1.0,
    "kg": 1.0,
    "g": 1e-3,
    "mg": 1e-6,
    "ug": 1e-9,
    "m": 1.0,
    "mm": 1e-3,
    "um": 1e-6,
    "nm": 1e-9,
    "s": 1.0,
    "ms": 1e-3,
    "us": 1e-6,
    "Hz": 1.0,
    "kHz": 1e3,
    "V": 1.0,
    "kN/m/kg": 1e3,  # Table 3: normalised stiffness; 1 kN/m/kg = 1e3 1/s^2
    "1/s^2": 1.0,
    "Ns/m/kg": 1.0,  # Table 3: normalised damping, 1/s
    "1/s": 1.0,
    "kg/m": 1.0,
    "kg/m^3": 1.0,
    "g/cm^3": 1e3,
    "m/s^2/V": 1.0,
    "Pa": 1.0,
    "GPa": 1e9,
    "m/V": 1.0,
    "pm/V": 1e-12,
    "rad": 1.0,
    "deg": 0.017453292519943295,  # pi / 180
}


def to_si(value: float, unit: str, field: str) -> float:
    """Convert ``value`` in ``unit`` to SI; unknown units name the field."""
    try:
        return value * TO_SI[unit]
    except KeyError:
        raise ValueError(f"{field}: unknown unit {unit!r}; allowed: {', '.join(TO_SI)}") from None
