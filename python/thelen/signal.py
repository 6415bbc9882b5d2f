"""Input signals: excitations and muscle-tendon lengths over time.

Every signal is stored as a piecewise polynomial of degree <= 3 on its knots
(the same representation the Rust core integrates with), so that the value,
the derivative and the breakpoints the integrator must step onto are exact.

* ``Signal.constant(v)``: one value for all time.
* ``Signal.linear(times, values)``: piecewise linear interpolation.
* ``Signal.cubic(times, values)``: the natural cubic spline (second
  derivative zero at both ends) through the samples; C2 inside the span.
  Used for muscle-tendon lengths: its derivative is the ``mtu_speed``.
  Its knots end no integration step (the spline is C2 there); those of
  linear and step signals do.
* ``Signal.steps(times, values)``: OpenSim ``ControlLinear`` with
  ``use_steps=true``: node ``i+1``'s value holds on ``(t_i, t_i+1]``, and
  node 0's value at ``t_0``.

Values may carry a leading muscle axis: shape ``(N, K)`` for N muscles that
share the K times. A signal is defined on ``[times[0], times[-1]]`` only;
evaluating it outside raises ``ValueError`` (a constant is defined
everywhere).
"""

from __future__ import annotations

from typing import Any

import math

import numpy as np

from . import _core
from ._numeric import real_array

__all__ = ["Signal", "as_signal"]

_KINDS = ("constant", "linear", "cubic", "steps")


def _plain(x: Any) -> bool:
    """A Python float or int within the float64 range (the fast paths)."""
    return type(x) is float or (type(x) is int and -(2**1000) < x < 2**1000)


def _times(times: Any, name: str) -> np.ndarray:
    t = real_array(f"{name}: times", times, "a 1-D array of real, strictly increasing times (s)")
    if t.ndim != 1:
        raise ValueError(f"{name}: times must be 1-D, got shape {t.shape}")
    if t.size < 2:
        raise ValueError(f"{name}: needs at least 2 samples, got {t.size}")
    t = np.ascontiguousarray(t)
    code, i = _core.check_times(t)  # one pass in the core: finite, strictly increasing, a finite span
    if code == 1:
        raise ValueError(f"{name}: times must be finite, got {float(t[i])!r} at index {i}")
    if code == 2:
        raise ValueError(
            f"{name}: times must be strictly increasing, but times[{i + 1}]={float(t[i + 1])!r} <= times[{i}]={float(t[i])!r}"
        )
    if code == 3:
        raise ValueError(
            f"{name}: the span times[-1] - times[0] = {float(t[-1])!r} - {float(t[0])!r} overflows; expected times "
            "whose differences are finite"
        )
    return t


def _values(values: Any, k: int | None, name: str) -> np.ndarray:
    expected = "real, finite values: shape (K,) or (N, K) for K times" if k is not None else "a real, finite value, or (N,) per muscle"
    v = real_array(f"{name}: values", values, expected)
    if k is not None:
        if v.ndim not in (1, 2) or v.shape[-1] != k:
            raise ValueError(f"{name}: values must have shape (K,) or (N, K) with K={k} times, got {v.shape}")
    v = np.ascontiguousarray(v) if v.ndim else v
    j = _core.first_non_finite(v.reshape(-1))
    if j >= 0:
        idx = tuple(int(i) for i in np.unravel_index(j, v.shape))
        raise ValueError(f"{name}: values must be finite, got {float(v[idx])!r} at index {idx}")
    return v


#: A signal's pieces must give back its knot values to this fraction of the largest |value| (of its row).
KNOT_TOLERANCE = 1e-9


def _check_pieces(name: str, t: np.ndarray, y: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """Refuse coefficients that are not finite, or pieces that miss the knot at their right end.

    Each piece is evaluated as the core evaluates it (Horner's rule in s = t - t_i); at
    s = t_i+1 - t_i it must give values[i+1] to KNOT_TOLERANCE of the largest |value|. It
    does not when knots are too close together for their values (a linear slope that
    overflows, ``[0, 5e-324]``) or, for a cubic, too unevenly spaced (``[0, 1e-15, 1e-5, ...]``:
    the second derivatives, about 1e20 there, cancel to far worse than double precision).
    """
    code, r, i, end, err, scale = _core.check_pieces(t, np.ascontiguousarray(y).reshape(-1), np.ascontiguousarray(coef).reshape(-1),
                                                     y.shape[0], KNOT_TOLERANCE)  # one pass in the core
    if code == 1:
        raise ValueError(
            f"{name}: the polynomial on [times[{i}], times[{i + 1}]] = [{float(t[i])!r}, {float(t[i + 1])!r}] overflows "
            f"(spacing {float(t[i + 1] - t[i]):.3g} s, largest |value| {float(np.abs(y[r]).max()):.3g}"
            + (f", muscle {r}" if y.shape[0] > 1 else "")
            + "); expected values and knot spacings whose slopes are finite: merge or drop close knots, rescale huge values"
        )
    if code == 2:
        hmin = float((t[1:] - t[:-1]).min())
        raise ValueError(
            f"{name}: knots too close together for double precision: the piece on [times[{i}], times[{i + 1}]] = "
            f"[{float(t[i])!r}, {float(t[i + 1])!r}] gives {end:.17g} at its end instead of values[{i + 1}] = "
            f"{float(y[r, i + 1]):.17g} (error {err:.3g}, more than {KNOT_TOLERANCE:g} of the largest "
            f"|value| {scale:.3g}" + (f", muscle {r}" if y.shape[0] > 1 else "") + "); "
            f"the smallest spacing is {hmin:.3g} s of a span of {float(t[-1] - t[0]):.3g} s: merge or drop the close knots"
        )
    return coef


def _natural_cubic(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Coefficients (rows, K-1, 4) of the natural cubic spline through (t, y).

    The second derivatives at the knots (zero at both ends) solve a
    tridiagonal system, by the Thomas algorithm in the core
    (``thelen::signal::natural_cubic``, O(K) per row).
    """
    k, rows = t.size, y.shape[0]
    flat = _core.natural_cubic(np.ascontiguousarray(t, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64).reshape(-1), rows)
    return flat.reshape(rows, k - 1, 4)


class Signal:
    """A scalar (or per-muscle) function of time: see the module docstring.

    >>> u = Signal.steps([0.0, 0.1, 0.2], [0.1, 0.5, 1.0])
    >>> [float(u(t)) for t in (0.0, 0.05, 0.1, 0.1000001, 0.2)]
    [0.1, 0.5, 0.5, 1.0, 1.0]
    >>> lmt = Signal.cubic([0.0, 1.0, 2.0], [0.30, 0.32, 0.30])
    >>> round(float(lmt.derivative(1.0)), 12)
    0.0
    """

    __slots__ = ("kind", "times", "values", "coef", "_packed")

    def __init__(self, kind: str, times: np.ndarray | None, values: np.ndarray, coef: np.ndarray) -> None:
        if kind not in _KINDS:
            raise ValueError(f"Signal kind must be one of {_KINDS}, got {kind!r}")
        self.kind = kind
        self.times = times
        self.values = values
        self.coef = coef  # (rows, pieces, 4): c0 + c1 s + c2 s^2 + c3 s^3, s = t - times[piece]
        self._packed: tuple[tuple[str, float, float | None], tuple[Any, ...]] | None = None  # the arrays handed to the core, made once (thelen.simulation)

    # -- constructors ---------------------------------------------------------
    @classmethod
    def constant(cls, value: Any) -> "Signal":
        if _plain(value) and math.isfinite(value):  # the common case, without NumPy's checks
            coef = np.zeros((1, 1, 4))
            coef[0, 0, 0] = value
            return cls("constant", None, np.array(float(value)), coef)
        v = _values(value, None, "Signal.constant")
        if v.ndim > 1:
            raise ValueError(f"Signal.constant: value must be a scalar or (N,) per muscle, got shape {v.shape}")
        rows = v.reshape(-1)
        coef = np.zeros((rows.size, 1, 4))
        coef[:, 0, 0] = rows
        return cls("constant", None, v, coef)

    @classmethod
    def linear(cls, times: Any, values: Any) -> "Signal":
        t = _times(times, "Signal.linear")
        v = _values(values, t.size, "Signal.linear")
        y = np.atleast_2d(v)
        coef = np.zeros((y.shape[0], t.size - 1, 4))
        coef[:, :, 0] = y[:, :-1]
        with np.errstate(all="ignore"):  # overflow: refused by _check_pieces
            coef[:, :, 1] = np.diff(y, axis=1) / np.diff(t)
        return cls("linear", t, v, _check_pieces("Signal.linear", t, y, coef))

    @classmethod
    def cubic(cls, times: Any, values: Any) -> "Signal":
        t = _times(times, "Signal.cubic")
        v = _values(values, t.size, "Signal.cubic")
        y = np.atleast_2d(v)
        with np.errstate(all="ignore"):  # overflow: refused by _check_pieces
            coef = _natural_cubic(t, y)
        return cls("cubic", t, v, _check_pieces("Signal.cubic", t, y, coef))

    @classmethod
    def steps(cls, times: Any, values: Any) -> "Signal":
        t = _times(times, "Signal.steps")
        v = _values(values, t.size, "Signal.steps")
        y = np.atleast_2d(v)
        coef = np.zeros((y.shape[0], t.size - 1, 4))
        coef[:, :, 0] = y[:, 1:]  # piece i is (t_i, t_i+1]: node i+1's value
        return cls("steps", t, v, coef)

    # -- properties -------------------------------------------------------------
    @property
    def n_muscles(self) -> int | None:
        """N when the values carry a muscle axis, else None (shared by all)."""
        if self.kind == "constant":
            return None if self.values.ndim == 0 else int(self.values.shape[0])
        return None if self.values.ndim == 1 else int(self.values.shape[0])

    @property
    def span(self) -> tuple[float, float]:
        """The closed time interval on which the signal is defined."""
        if self.times is None:
            return (-np.inf, np.inf)
        return (float(self.times[0]), float(self.times[-1]))

    @property
    def breakpoints(self) -> np.ndarray:
        """Knot times where the signal (steps) or a derivative (linear, cubic) may jump."""
        if self.times is None:
            return np.empty(0)
        return self.times

    def row(self, i: int) -> "Signal":
        """The signal of muscle i (itself when the values carry no muscle axis)."""
        if self.n_muscles is None:
            return self
        if self.kind == "constant":
            return Signal("constant", None, self.values[i], self.coef[i : i + 1])
        return Signal(self.kind, self.times, self.values[i], self.coef[i : i + 1])

    # -- evaluation ---------------------------------------------------------------
    def _piece(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.times is None:
            return np.zeros(t.shape, dtype=np.intp), t * 0.0
        lo, hi = self.span
        bad = ~np.isfinite(t) | (t < lo) | (t > hi)
        if bad.any():
            tb = t[bad].flat[0]
            raise ValueError(f"time {float(tb)!r} is outside the signal's span [{lo!r}, {hi!r}]")
        k = np.clip(np.searchsorted(self.times, t, side="left") - 1, 0, self.times.size - 2)
        return k, t - self.times[k]

    def _eval(self, t: Any, deriv: bool) -> np.ndarray:
        t = real_array("t", t, "a real time or an array of real times (s)")
        k, s = self._piece(t)
        c = self.coef[:, k, :]  # (rows, *t.shape, 4)
        if deriv:
            out = c[..., 1] + s * (2.0 * c[..., 2] + s * 3.0 * c[..., 3])
        else:
            out = c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3]))
            if self.kind == "steps" and self.times is not None:  # node 0's value holds at t_0 itself
                out = np.where(t == self.times[0], np.atleast_2d(self.values)[:, :1].reshape((-1,) + (1,) * t.ndim), out)
        if self.n_muscles is None:
            return out[0]
        return out  # (N, *t.shape)

    def __call__(self, t: Any) -> np.ndarray:
        """Value at time(s) t; shape t.shape, or (N, *t.shape) with a muscle axis."""
        return self._eval(t, False)

    def derivative(self, t: Any) -> np.ndarray:
        """Time derivative at t (the left derivative at a knot)."""
        return self._eval(t, True)

    def __repr__(self) -> str:
        if self.kind == "constant" or self.times is None:  # (only a constant has no times)
            return f"Signal.constant({self.values.tolist()!r})"
        shape = self.values.shape
        return f"Signal.{self.kind}(times=[{float(self.times[0])!r} .. {float(self.times[-1])!r}], values shape {shape})"


def as_signal(x: Any, t: np.ndarray | None = None, name: str = "signal", kind: str = "linear") -> Signal:
    """A Signal from a Signal, a scalar / per-muscle constant, or samples on ``t``."""
    if isinstance(x, Signal):
        return x
    if _plain(x) and math.isfinite(x):
        return Signal.constant(x)
    arr = real_array(name, x, "a Signal, a real number, or an array of real numbers")
    if t is not None and arr.ndim >= 1 and arr.shape[-1] == np.asarray(t).size and np.asarray(t).size > 1:
        try:
            return getattr(Signal, kind)(t, arr)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    if arr.ndim <= 1:
        try:
            return Signal.constant(arr)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    raise ValueError(f"{name}: expected a Signal, a scalar, or samples on the output times; got shape {arr.shape}")
