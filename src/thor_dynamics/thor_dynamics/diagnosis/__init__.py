"""Model-mismatch diagnosis: locate where a model and a recording (simulated or real) differ,
name the physics left out, model it, and show the fit improve. Pure Python (no rclpy).

Stages, each a module: :mod:`.flight` (a recording on a grid, with whatever sensors it has),
:mod:`.predictors` (the model under test behind a small protocol; THOR's model is one
implementation, a lumped Sec. 2.4 model serves any other monocopter), :mod:`.setup` and
:mod:`.estimation` (the equation error, AR-whitened, Cramér-Rao bounds), :mod:`.library`
(candidates as data), :mod:`.selection` (evidence and verdict levels), :mod:`.output_error`
(rollouts), :mod:`.report`. :func:`diagnose` runs them all. docs/diagnosis.md.
"""
from .flight import DiagnosisInputError, Flight, FlightSettings, load
from .library import LIBRARY, Candidate
from .selection import Settings
from .tool import MODELS, Diagnosis, diagnose

__all__ = ["Candidate", "Diagnosis", "DiagnosisInputError", "Flight", "FlightSettings", "LIBRARY", "MODELS",
           "Settings", "diagnose", "load"]
