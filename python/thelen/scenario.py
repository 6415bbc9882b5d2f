"""A sweep's scenario: what every parameter set of ``thelen.sweep`` is simulated through.

:class:`Scenario` holds ``thelen.simulate``'s arguments other than the
parameters (the output times, the excitation, the muscle-tendon length, the
initial state, the tolerances), each shared by every set or given per set;
it checks itself against the sets before any work, gives each chunk its
arguments (:meth:`Scenario.part`) and a hash of itself for the store
(:meth:`Scenario.digest`). Picklable (Dask sends it to the workers).
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np

from ._broadcast import as_float
from .signal import Signal, as_signal
from .sweep_args import _bad

__all__ = ["Scenario"]


class Scenario:
    """What every parameter set of a sweep is simulated through.

    The arguments are those of ``thelen.simulate``: ``t`` (the output
    times), ``excitation`` and ``mtu_length`` (a ``Signal``, a constant, or
    samples on ``t``), ``initial_activation`` / ``initial_fiber_length``
    (default: the excitation at ``t[0]`` and the isometric equilibrium),
    ``rtol``, ``atol``, ``h_max``, ``max_steps``. Each is shared by all sets
    or given per set: a signal whose values carry a set axis (N rows), an
    initial value of shape (N,). Checked against the parameters when the
    sweep starts (before any work): the signals must cover ``t``, have 1 or
    N rows and lie in their ranges (``thelen.simulate``'s rules).
    """

    __slots__ = ("t", "excitation", "mtu_length", "initial_activation", "initial_fiber_length", "rtol", "atol", "h_max",
                 "max_steps")

    def __init__(self, t: Any, excitation: Any, mtu_length: Any, initial_activation: Any = None,
                 initial_fiber_length: Any = None, rtol: float = 1e-8, atol: float | None = None,
                 h_max: float | None = None, max_steps: int = 1_000_000) -> None:
        from .simulation import _check_t

        self.t = _check_t(t)
        self.excitation = as_signal(excitation, self.t, "excitation", kind="linear")
        self.mtu_length = as_signal(mtu_length, self.t, "mtu_length", kind="linear")
        self.initial_activation = None if initial_activation is None else self._initial("initial_activation", initial_activation)
        self.initial_fiber_length = None if initial_fiber_length is None else self._initial("initial_fiber_length", initial_fiber_length)
        if not (isinstance(rtol, (int, float)) and not isinstance(rtol, bool) and 1e-13 <= rtol <= 0.1):
            raise _bad("rtol", f"rtol must be a number in [1e-13, 0.1], got {rtol!r}")
        if atol is not None and not (isinstance(atol, (int, float)) and not isinstance(atol, bool) and math.isfinite(atol) and 0 < atol <= 0.1):
            raise _bad("atol", f"atol must be a number in (0, 0.1] or None, got {atol!r}")
        if h_max is not None and not (isinstance(h_max, (int, float)) and not isinstance(h_max, bool) and h_max > 0):
            raise _bad("h_max", f"h_max must be a number > 0 (s) or None, got {h_max!r}")
        if not (isinstance(max_steps, (int, np.integer)) and not isinstance(max_steps, bool) and 1 <= max_steps <= 2**63 - 1):
            raise _bad("max_steps", f"max_steps must be an integer in [1, 2**63 - 1], got {max_steps!r}")
        self.rtol, self.atol, self.h_max, self.max_steps = float(rtol), atol, h_max, int(max_steps)

    @staticmethod
    def _initial(name: str, x: Any) -> np.ndarray:
        arr = as_float(name, x)
        if arr.ndim > 1:
            raise _bad(name, f"{name}: expected a scalar or one value per set (N,), got shape {arr.shape}")
        bad = ~np.isfinite(arr)
        if name == "initial_fiber_length":
            bad |= ~(arr > 0)
        if bad.any():
            i = int(np.argmax(bad.reshape(-1)))
            raise _bad(name, f"{name} must be finite{' and > 0 m' if name == 'initial_fiber_length' else ''}, got "
                             f"{arr.reshape(-1)[i]!r}" + (f" at index {i}" if arr.ndim else ""))
        return arr

    def check(self, n: int, formulation: str) -> None:
        """Refuse a scenario that cannot run for n sets of this formulation (before any work)."""
        from .simulation import _EXCITATION_RANGE, _signal_arg

        lo, hi = _EXCITATION_RANGE[formulation]
        _signal_arg(self.excitation, "scenario.excitation", self.t, n, lo, hi)
        _signal_arg(self.mtu_length, "scenario.mtu_length", self.t, n, 1e-300, None)
        for name in ("initial_activation", "initial_fiber_length"):
            v = getattr(self, name)
            if v is not None and v.ndim == 1 and v.size not in (1, n):
                raise _bad(f"scenario.{name}", f"scenario.{name}: {v.size} values for {n} parameter sets")
        a = self.initial_activation
        if a is not None and formulation == "opensim2" and ((a < 0) | (a > 1)).any():
            i = int(np.argmax(((a < 0) | (a > 1)).reshape(-1)))
            raise _bad("scenario.initial_activation", f"scenario.initial_activation must be in [0, 1] for opensim2, got {a.reshape(-1)[i]!r}")

    def part(self, a: int, b: int) -> dict[str, Any]:
        """simulate()'s arguments for the sets a..b-1."""

        def sig(s: Signal) -> Signal:
            if s.n_muscles is None:
                return s
            return Signal(s.kind, s.times, s.values[a:b], s.coef[a:b])

        def init(v):
            return None if v is None else (v if v.ndim == 0 or v.size == 1 else v[a:b])

        return {"t": self.t, "excitation": sig(self.excitation), "mtu_length": sig(self.mtu_length),
                "initial_activation": init(self.initial_activation), "initial_fiber_length": init(self.initial_fiber_length),
                "rtol": self.rtol, "atol": self.atol, "h_max": self.h_max, "max_steps": self.max_steps}

    def digest(self) -> str:
        """A hash of everything that decides the results (recorded in a store)."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.t, dtype="<f8").tobytes())
        for s in (self.excitation, self.mtu_length):
            h.update(s.kind.encode())
            h.update(b"-" if s.times is None else np.ascontiguousarray(s.times, dtype="<f8").tobytes())
            h.update(np.ascontiguousarray(s.coef, dtype="<f8").tobytes())
            h.update(str(s.coef.shape).encode())
        for v in (self.initial_activation, self.initial_fiber_length):
            h.update(b"default" if v is None else np.ascontiguousarray(v, dtype="<f8").tobytes() + str(v.shape).encode())
        h.update(repr((self.rtol, self.atol, self.h_max, self.max_steps)).encode())
        return h.hexdigest()

    def __repr__(self) -> str:
        return (f"Scenario({self.t.size} times in [{self.t[0]:g}, {self.t[-1]:g}] s, excitation {self.excitation!r}, "
                f"mtu_length {self.mtu_length!r}, rtol={self.rtol:g})")
