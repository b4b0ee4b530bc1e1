"""The sim-to-real gap of a measurement set: where it lies, which effect explains it, on held-out data."""

from .diagnose import Settings, diagnose
from .measurements import MeasurementError, MeasurementSet, load, load_conditions

__all__ = ["MeasurementError", "MeasurementSet", "Settings", "diagnose", "load", "load_conditions"]
