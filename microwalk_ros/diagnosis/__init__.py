"""The sim-to-real gap of a measurement set: where it lies, which effect explains it, on held-out data."""

from .diagnose import DiagnosisSettings, diagnose
from .measurements import MeasurementError, MeasurementSet, load, load_conditions
from .predict import Prediction, corrected_model, predict
from .report import CorrectedModel, load_model

__all__ = [
    "CorrectedModel",
    "DiagnosisSettings",
    "MeasurementError",
    "MeasurementSet",
    "Prediction",
    "corrected_model",
    "diagnose",
    "load",
    "load_conditions",
    "load_model",
    "predict",
]
