"""Numeric arguments of the public functions: real numbers only.

``real_array(name, value)`` is ``np.asarray(value, dtype=float64)`` for what
is plainly a real number or an array of them (Python and NumPy floats, ints,
bools, and objects with ``__float__``), and a ValueError naming the argument,
the value and what was expected for everything else, where NumPy would
guess:

* None (NumPy makes it NaN, or an object array);
* complex values (NumPy keeps the real part and only warns);
* masked arrays (NumPy uses the values under the mask); fill or drop them
  first, e.g. ``a.filled(np.nan)`` or ``a.compressed()``;
* strings (NumPy parses ``"0.5"``, and digits of any script);
* integers beyond the float64 range (``10**400``: NumPy raises OverflowError).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InputError

__all__ = ["real_array", "refuse_bool", "shown_value"]

_REAL_KINDS = "fiub"  # float, signed and unsigned int, bool
_FLOAT_MAX = float(np.finfo(np.float64).max)


def shown_value(value: Any, limit: int = 60) -> str:
    """A short repr of a value for a message."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**20:
        return f"an integer of {len(str(abs(value)))} digits"
    try:
        text = repr(value)
    except Exception:  # a repr that fails is not worth a second error
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def refuse_bool(name: str, value: Any) -> None:
    """An InputError where ``value`` is a bool (or an array of them) and a number is meant (``True`` is no 1 s step)."""
    if isinstance(value, (bool, np.bool_)) or (isinstance(value, np.ndarray) and value.dtype.kind == "b"):
        raise _bad(name, f"got the bool value {shown_value(value)}", "a real number, not a bool")


def _bad(name: str, what: str, expected: str) -> InputError:
    # field: the argument, or the parameter of "MuscleParams.flen"
    return InputError(f"{name}: {what}; expected {expected}", field=name.rsplit(".", 1)[-1], expected=expected)


def real_array(name: str, value: Any, expected: str = "a real number or an array of real numbers") -> np.ndarray:
    """``value`` as a float64 array, refusing what is not plainly real (see the module docstring)."""
    if type(value) is np.ndarray:
        if value.dtype == np.float64:
            return value
        arr = value
    elif type(value) is float or (type(value) is int and -(2**1000) < value < 2**1000):
        return np.asarray(value, dtype=np.float64)
    elif value is None:
        raise _bad(name, "got None", expected)
    elif isinstance(value, np.ma.MaskedArray):
        masked = int(np.ma.count_masked(value))
        raise _bad(
            name,
            f"got a masked array ({masked} of {value.size} values masked), whose masked values would be used",
            f"{expected}; fill or drop the masked values first (a.filled(x), a.compressed())",
        )
    elif isinstance(value, (str, bytes, bytearray)):
        raise _bad(name, f"not a number or array of numbers ({type(value).__name__} {shown_value(value)})", expected)
    else:
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise _bad(name, f"not a number or array of numbers ({shown_value(value)}: {exc})", expected) from None
    kind = arr.dtype.kind
    if kind in _REAL_KINDS:
        try:
            with np.errstate(over="raise"):
                return arr.astype(np.float64, copy=False)
        except FloatingPointError:  # longdouble beyond the float64 range
            raise _bad(name, f"a value is beyond the float64 range (about {_FLOAT_MAX:.3g})", expected) from None
    if kind == "c":
        nz = np.flatnonzero(np.imag(arr))
        if nz.size:
            where = f" {shown_value(arr.reshape(-1)[nz[0]].item())}" + (f" at index {_index(arr, nz[0])}" if arr.ndim else "")
        else:
            where = f" ({arr.dtype}, imaginary parts zero)"
        raise _bad(name, f"got complex values{where}, whose imaginary part would be dropped", f"{expected} (pass x.real explicitly)")
    if kind != "O":
        what = "strings" if kind in "USV" else str(arr.dtype)
        raise _bad(name, f"not a number or array of numbers ({what}: {shown_value(value)})", expected)
    flat = arr.reshape(-1)
    for i, x in enumerate(flat):
        where = f" at index {_index(arr, i)}" if arr.ndim else ""
        if x is None:
            raise _bad(name, f"holds None{where}", expected)
        if isinstance(x, (complex, np.complexfloating)):
            raise _bad(name, f"holds the complex value {shown_value(x)}{where}", f"{expected} (pass x.real explicitly)")
        if isinstance(x, (str, bytes)):
            raise _bad(name, f"holds the string {shown_value(x)}{where}", expected)
        if isinstance(x, np.ma.core.MaskedConstant):
            raise _bad(name, f"holds a masked value{where}", expected)
        if isinstance(x, int) and not isinstance(x, bool) and abs(x) > _FLOAT_MAX:
            raise _bad(name, f"{shown_value(x)}{where} is beyond the float64 range (about {_FLOAT_MAX:.3g})", expected)
    try:
        return arr.astype(np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise _bad(name, f"not a number or array of numbers ({shown_value(value)}: {exc})", expected) from None


def _index(arr: np.ndarray, flat: int) -> tuple[int, ...] | int:
    idx = tuple(int(i) for i in np.unravel_index(int(flat), arr.shape))
    return idx[0] if len(idx) == 1 else idx
