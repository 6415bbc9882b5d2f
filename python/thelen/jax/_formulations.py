"""The JAX module of each formulation: where the activation rule matters, the twin dispatches on
``params.formulation`` through :func:`module_of` (``isinstance(p, MuscleParams4)`` is true for the
whole opensim4 family, OpenSim 3.x's variants included, and says only that the fiber is opensim4's)."""

from __future__ import annotations

from types import ModuleType
from typing import Any

from . import opensim2, opensim3, opensim4

__all__ = ["MODULES", "module_of"]

#: The module computing each formulation's muscle (``evaluate``, ``derivatives``, ``rates``, ``isometric_residual``).
MODULES: dict[str, ModuleType] = {"opensim2": opensim2, "opensim3": opensim3, "opensim3.0": opensim3, "opensim4": opensim4}


def module_of(params: Any) -> ModuleType:
    """The module of ``params``' formulation (a ``thelen.jax`` parameter pytree)."""
    return MODULES[params.formulation]
