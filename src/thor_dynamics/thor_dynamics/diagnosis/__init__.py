"""Model-mismatch diagnosis (issue 6): locate where a model and a recording differ, name the
physics left out, model it, and show the fit improve. Pure Python (no rclpy).

Public API: :func:`diagnose` (recording -> :class:`Diagnosis`), :class:`Settings`,
:data:`LIBRARY` (the physics candidates), :class:`Diagnoser` (the engine, model-agnostic
in structure: a predictor, a flight, a candidate library), :func:`load_flight`,
:class:`DiagnosisInputError`. See docs/diagnosis.md.
"""
from .analysis import Diagnoser, Settings
from .candidates import IMU_BIAS, LIBRARY, Candidate
from .data import DiagnosisInputError, FlightData, load_flight
from .tool import MODELS, Diagnosis, diagnose, write_report

__all__ = ["Candidate", "Diagnoser", "Diagnosis", "DiagnosisInputError", "FlightData", "IMU_BIAS", "LIBRARY", "MODELS",
           "Settings", "diagnose", "load_flight", "write_report"]
