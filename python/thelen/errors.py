"""Exceptions raised by thelen. All derive from ValueError (bad input) or
RuntimeError (a computation that could not be completed)."""

from __future__ import annotations

__all__ = ["ThelenError", "InputError", "EquilibriumError", "SimulationError", "FileFormatError", "UnknownMuscleError"]


class ThelenError(Exception):
    """Base class of thelen's own exceptions."""


class InputError(ThelenError, ValueError):
    """A parameter, state or input outside its valid range (``field``, ``value``, ``index`` say which)."""


class EquilibriumError(ThelenError, ValueError):
    """No isometric fiber length exists for the given activation and length."""


class SimulationError(ThelenError, RuntimeError):
    """An integration failed (step size underflow, too many steps, domain)."""


class FileFormatError(ThelenError, ValueError):
    """A file is missing, malformed, or lacks what was asked of it."""


class UnknownMuscleError(ThelenError, KeyError):
    """A muscle name that the model does not have."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""
