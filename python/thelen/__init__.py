"""thelen: the Thelen 2003 muscle-tendon model, exact and fast.

The model is the one described in C. T. John, "Complete Description of the
Thelen2003Muscle Model" (the OpenSim 2.x ``Thelen2003Muscle``, still shipped
in OpenSim 4.x as ``Thelen2003Muscle_Deprecated``), after D. G. Thelen (2003),
J Biomech Eng 125:70-77.
"""

from __future__ import annotations

from .errors import EquilibriumError, FileFormatError, SimulationError, ThelenError, UnknownMuscleError
from .params import DEFAULTS, FIELDS, MuscleParams
from .signal import Signal
from . import curves, reference
from .model import OUTPUTS, Evaluation, derivatives, evaluate
from .simulation import SIM_OUTPUTS, SimulationResult, equilibrium_fiber_length, simulate

__all__ = [
    "MuscleParams",
    "FIELDS",
    "DEFAULTS",
    "Signal",
    "evaluate",
    "derivatives",
    "Evaluation",
    "OUTPUTS",
    "simulate",
    "SimulationResult",
    "SIM_OUTPUTS",
    "equilibrium_fiber_length",
    "curves",
    "reference",
    "ThelenError",
    "EquilibriumError",
    "SimulationError",
    "FileFormatError",
    "UnknownMuscleError",
]

__version__ = "0.1.0"
