"""thelen: the Thelen 2003 muscle-tendon model, exact and fast.

The model is the one described in C. T. John, "Complete Description of the
Thelen2003Muscle Model" (the OpenSim 2.x ``Thelen2003Muscle``, still shipped
in OpenSim 4.x as ``Thelen2003Muscle_Deprecated``), after D. G. Thelen (2003),
J Biomech Eng 125:70-77.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

# Every name is loaded from its module when first used (PEP 562), so that ``import thelen`` (and
# ``thelen --help``) load neither numpy nor the core until a name needs them (docs/speed.md).
_WHERE = {
    **dict.fromkeys(("InputError", "EquilibriumError", "FileFormatError", "SimulationError", "SweepError", "ThelenError",
                     "UnknownMuscleError"), ".errors"),
    **dict.fromkeys(("DEFAULTS", "DEFAULTS_OPENSIM4", "FIELDS", "FIELDS_OPENSIM4", "FORMULATIONS", "BaseParams",
                     "MuscleParams", "MuscleParams3", "MuscleParams30", "MuscleParams4", "params_class"), ".params"),
    "Signal": ".signal",
    "MAX_THREADS": "._core",
    **dict.fromkeys(("OUTPUTS", "OUTPUTS_OPENSIM4", "Evaluation", "derivatives", "evaluate"), ".model"),
    **dict.fromkeys(("SIM_OUTPUTS", "SIM_OUTPUTS_OPENSIM4", "SimulationResult", "equilibrium_fiber_length", "simulate"),
                    ".simulation"),
    "Comparison": ".compare",
    "Muscles": ".muscles",
    "FitResult": ".fit",  # fit imports jax only when called (the jax extra)
    "Scenario": ".sweep",
}
#: Submodules that are attributes of the package.
_SUBMODULES = ("curves", "io", "reference", "sampling")
#: Functions named as their module: ``thelen.compare`` is the function (the module: ``from thelen.compare import ...``).
_FUNCTIONS = {"compare": ".compare", "fit": ".fit", "sweep": ".sweep"}

if TYPE_CHECKING:
    from . import curves, io, reference, sampling
    from ._core import MAX_THREADS
    from .compare import Comparison, compare
    from .errors import (EquilibriumError, FileFormatError, InputError, SimulationError, SweepError, ThelenError,
                         UnknownMuscleError)
    from .fit import FitResult, fit
    from .model import OUTPUTS, OUTPUTS_OPENSIM4, Evaluation, derivatives, evaluate
    from .muscles import Muscles
    from .params import (DEFAULTS, DEFAULTS_OPENSIM4, FIELDS, FIELDS_OPENSIM4, FORMULATIONS, BaseParams, MuscleParams,
                         MuscleParams3, MuscleParams30, MuscleParams4, params_class)
    from .signal import Signal
    from .simulation import SIM_OUTPUTS, SIM_OUTPUTS_OPENSIM4, SimulationResult, equilibrium_fiber_length, simulate
    from .sweep import Scenario, sweep


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name], __name__), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f".{name}", __name__)
    elif name == "__version__":
        from ._core import __version__ as value  # the crates' (Cargo.toml [workspace.package]), the wheel's too
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | {"__version__"})


class _Package(types.ModuleType):
    """The package's module type: ``compare``, ``fit`` and ``sweep`` are always the functions, also once
    the import system has set the attribute to the submodule of the same name (it does so when the
    submodule is first imported)."""


def _function(name: str, module: str) -> property:
    def get(self: types.ModuleType) -> Any:
        return getattr(importlib.import_module(module, __name__), name)

    def set_(self: types.ModuleType, value: Any) -> None:
        if not isinstance(value, types.ModuleType):
            raise AttributeError(f"thelen.{name} is the function {module[1:]}.{name}; it cannot be replaced")

    return property(get, set_)


for _name, _module in _FUNCTIONS.items():
    setattr(_Package, _name, _function(_name, _module))
sys.modules[__name__].__class__ = _Package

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
