"""Exceptions raised by thelen. All derive from ValueError (bad input) or
RuntimeError (a computation that could not be completed)."""

from __future__ import annotations

__all__ = ["ThelenError", "EquilibriumError", "SimulationError", "FileFormatError", "UnknownMuscleError", "NameMismatchError",
           "MissingExtraError"]


class ThelenError(Exception):
    """Base class of thelen's own exceptions."""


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


class NameMismatchError(FileFormatError):
    """An input lacks a column (or control, or key) for a muscle of the trial.

    The message names the input, the muscle and the labels tried, then the
    names on both sides; ``where`` (the input), ``muscles`` (the trial's)
    and ``available`` (the input's labels) hold them."""

    where: str = ""
    muscles: list = []
    available: list = []


class MissingExtraError(ThelenError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""
