"""thelen: the Thelen 2003 muscle-tendon model, exact and fast.

The model is the one described in C. T. John, "Complete Description of the
Thelen2003Muscle Model" (the OpenSim 2.x ``Thelen2003Muscle``, still shipped
in OpenSim 4.x as ``Thelen2003Muscle_Deprecated``), after D. G. Thelen (2003),
J Biomech Eng 125:70-77.
"""

from __future__ import annotations

from .errors import InputError, EquilibriumError, FileFormatError, SimulationError, SweepError, ThelenError, UnknownMuscleError
from .params import DEFAULTS, DEFAULTS_OPENSIM4, FIELDS, FIELDS_OPENSIM4, FORMULATIONS, BaseParams, MuscleParams, MuscleParams3, MuscleParams30, MuscleParams4, params_class
from .signal import Signal
from . import curves, io, reference
from ._core import MAX_THREADS
from .model import OUTPUTS, OUTPUTS_OPENSIM4, Evaluation, derivatives, evaluate
from .simulation import SIM_OUTPUTS, SIM_OUTPUTS_OPENSIM4, SimulationResult, equilibrium_fiber_length, simulate
from .compare import Comparison, compare
from .muscles import Muscles
from .fit import FitResult, fit  # imports jax only when called (the jax extra)
from . import sampling
from .sweep import Scenario, sweep  # the function thelen.sweep (the module: import thelen.sweep's names with from)

__all__ = [
    "MuscleParams",
    "MuscleParams4",
    "MuscleParams3",
    "MuscleParams30",
    "BaseParams",
    "params_class",
    "FORMULATIONS",
    "FIELDS",
    "DEFAULTS",
    "FIELDS_OPENSIM4",
    "DEFAULTS_OPENSIM4",
    "Signal",
    "evaluate",
    "derivatives",
    "Evaluation",
    "OUTPUTS",
    "OUTPUTS_OPENSIM4",
    "simulate",
    "SimulationResult",
    "SIM_OUTPUTS",
    "SIM_OUTPUTS_OPENSIM4",
    "equilibrium_fiber_length",
    "compare",
    "Comparison",
    "Muscles",
    "fit",
    "FitResult",
    "sweep",
    "Scenario",
    "sampling",
    "curves",
    "io",
    "reference",
    "MAX_THREADS",
    "ThelenError",
    "InputError",
    "EquilibriumError",
    "SimulationError",
    "FileFormatError",
    "UnknownMuscleError",
    "SweepError",
]

#: The version, written once: the crates' (Cargo.toml [workspace.package]), which maturin also gives the wheel.
from ._core import __version__ as __version__  # noqa: E402  (re-exported)
