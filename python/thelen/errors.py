"""Exceptions raised by thelen. All derive from ValueError (bad input) or
RuntimeError (a computation that could not be completed), and from
:class:`ThelenError`.

Every thelen exception carries what went wrong as attributes, None where
they do not apply, so that code reacting to an error never parses its
message:

``field``
    The parameter or input at fault (``"flen"``, ``"activation"``,
    ``"mtu_length"``, ...).
``index``
    Where, in the broadcast shape of the call: a tuple of ints (NumPy's
    index of the element) for arrays, None for scalars. For a
    :class:`SimulationError` the muscle's position in the set (an int),
    None for a single muscle.
``value``
    The offending value (a float).
``t``
    The time, s (simulations).
``expected``
    What the value must be (the words after "must be" in the message).
``reason``
    Why an equilibrium or an integration failed.

The errors of the Rust core (``crates/thelen/src/error.rs``, the
``ThelenError`` enum) are turned into these classes in one place, by the
PyO3 glue (``crates/thelen-py/src/lib.rs``, ``error_object``):
``InvalidParam`` is :class:`ParameterError`, ``InvalidInput``
:class:`InputError`, ``NoEquilibrium`` :class:`EquilibriumError`,
``Integration`` :class:`SimulationError`; a cancelled call is
KeyboardInterrupt.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ThelenError",
    "InputError",
    "ParameterError",
    "EquilibriumError",
    "SimulationError",
    "FileFormatError",
    "UnknownMuscleError",
    "NameMismatchError",
    "MissingExtraError",
    "SweepError",
]


class ThelenError(Exception):
    """Base class of thelen's own exceptions (see the module docstring for the attributes)."""

    field: str | None
    index: tuple[int, ...] | int | None
    value: float | None
    t: float | None
    expected: str | None
    reason: str | None

    def __init__(
        self,
        *args: Any,
        field: str | None = None,
        index: tuple[int, ...] | int | None = None,
        value: float | None = None,
        t: float | None = None,
        expected: str | None = None,
        reason: str | None = None,
    ) -> None:
        super().__init__(*args)
        self.field = field
        self.index = index
        self.value = value
        self.t = t
        self.expected = expected
        self.reason = reason

    def _located(self, shape: tuple[int, ...]) -> "ThelenError":
        """This error of the core, whose ``index`` is a flat position in a call
        of ``shape``: ``index`` as NumPy's index in ``shape`` (None for a
        scalar call) and the message ending in " (at index (i, ...))"."""
        flat = self.index
        if isinstance(flat, int):
            if shape:
                import numpy as np

                self.index = tuple(int(i) for i in np.unravel_index(flat, shape))
                self.args = (f"{self.args[0] if self.args else ''} (at index {self.index})",)
            else:
                self.index = None
        return self


class InputError(ThelenError, ValueError):
    """An input (a state, a signal, an argument) outside its domain: ``field``
    names it, ``value`` is the value, ``index`` where it is."""


class ParameterError(InputError):
    """A muscle parameter outside its valid range: ``field`` is the
    parameter's name (``"flen"``), ``value`` its value, ``index`` the muscle."""


class EquilibriumError(ThelenError, ValueError):
    """No isometric fiber length exists for the given activation and length
    (``index``: which state; ``reason``: why)."""


class SimulationError(ThelenError, RuntimeError):
    """An integration failed (step size underflow, too many steps, domain).

    ``index`` is the first failed muscle (None for a single muscle), ``t``
    the time it failed at (the start time for a failure before the first
    step); ``field`` and ``value`` name the quantity that left its domain,
    where one did; ``reason`` is the integrator's. ``result`` (set by
    ``thelen.simulate``) is the partial result; ``__cause__`` the first
    failed muscle's own error.
    """

    result: Any = None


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


class SweepError(ThelenError, ValueError):
    """A sweep's store that cannot be used: unreadable, or belonging to a different sweep."""
