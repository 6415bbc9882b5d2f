"""Input signals as JAX pytrees: the piecewise polynomials of ``thelen.Signal``.

A :class:`Signal` holds its kind (static), its knot times and its knot
values (leaves: gradients flow to the values, e.g. the levels of an
excitation or the samples of a muscle-tendon length); the polynomial
coefficients are computed from them in JAX, with the same formulas as
``thelen.Signal`` (linear interpolation, the natural cubic spline, OpenSim's
``use_steps`` steps where node i+1's value holds on (t_i, t_i+1]).
:func:`as_signal` converts a ``thelen.Signal``. ``breakpoints`` are the
knots an integrator must step onto (``simulation`` gives them to diffrax as
jump times).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import signal as _np_signal

__all__ = ["Signal", "as_signal"]


@jax.tree_util.register_pytree_node_class
class Signal:
    """kind in ``"constant"``, ``"linear"``, ``"cubic"``, ``"steps"``; ``times`` (K,) (None for a constant);
    ``values`` (K,) (a constant: a scalar). One muscle's signal (``simulate`` vmaps over muscles)."""

    def __init__(self, kind: str, times: Any, values: Any, coefficients: Any = None) -> None:
        self.kind = kind
        self.times = times
        self.values = values
        self.coefficients = coefficients  # the pieces' coefficients, once computed (``prepared``)

    def tree_flatten(self):
        return (self.times, self.values, self.coefficients), self.kind

    @classmethod
    def tree_unflatten(cls, kind, children):
        return cls(kind, *children)

    def prepared(self) -> "Signal":
        """The same signal with its pieces' coefficients computed once (an integrator evaluates it at
        every stage; without this each evaluation solves the cubic spline again)."""
        if self.kind == "constant" or self.coefficients is not None:
            return self
        return Signal(self.kind, self.times, self.values, self.coef())

    @property
    def breakpoints(self):
        return None if self.times is None else self.times

    def coef(self):
        """(K-1, 4) coefficients c0 + c1 s + c2 s^2 + c3 s^3, s = t - times[i], as ``thelen.Signal.coef``."""
        t, y = self.times, self.values
        h = t[1:] - t[:-1]
        z = jnp.zeros_like(h)
        if self.kind == "linear":
            return jnp.stack([y[:-1], (y[1:] - y[:-1]) / h, z, z], axis=-1)
        if self.kind == "steps":
            return jnp.stack([y[1:], z, z, z], axis=-1)
        # natural cubic spline: second derivatives m, zero at both ends
        k = t.shape[0]
        if k > 2:
            diag = 2.0 * (h[:-1] + h[1:])
            rhs = 6.0 * ((y[2:] - y[1:-1]) / h[1:] - (y[1:-1] - y[:-2]) / h[:-1])
            a = jnp.diag(diag) + jnp.diag(h[1:-1], 1) + jnp.diag(h[1:-1], -1)
            inner = jnp.linalg.solve(a, rhs)
            m = jnp.concatenate([jnp.zeros(1), inner, jnp.zeros(1)])
        else:
            m = jnp.zeros(k)
        c1 = (y[1:] - y[:-1]) / h - h * (2.0 * m[:-1] + m[1:]) / 6.0
        return jnp.stack([y[:-1], c1, m[:-1] / 2.0, (m[1:] - m[:-1]) / (6.0 * h)], axis=-1)

    def _coef(self):
        return self.coef() if self.coefficients is None else self.coefficients

    def _piece(self, t):
        # a few hundred knots: compare with all of them (no loop in the graph, cheaper to trace and
        # compile than the default binary search, which is left for long signals)
        method = "compare_all" if self.times.shape[0] <= 256 else "scan"
        k = jnp.clip(jnp.searchsorted(self.times, t, side="left", method=method) - 1, 0, self.times.shape[0] - 2)
        return k, t - self.times[k]

    def value_and_derivative(self, t):
        """(value, derivative) at t, as ``self(t), self.derivative(t)`` with one look-up of the piece."""
        if self.kind == "constant":
            return self(t), self.derivative(t)
        k, s = self._piece(t)
        c = self._coef()[k]
        v = c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3]))
        if self.kind == "steps":
            v = jnp.where(t == self.times[0], self.values[0], v)
        return v, c[..., 1] + s * (2.0 * c[..., 2] + s * 3.0 * c[..., 3])

    def __call__(self, t):
        """The value at t (t in the span; piece (t_i, t_i+1] as ``thelen.Signal``)."""
        if self.kind == "constant":
            return jnp.broadcast_to(self.values, jnp.shape(t)) + 0.0 * t
        k, s = self._piece(t)
        c = self._coef()[k]
        v = c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3]))
        if self.kind == "steps":
            v = jnp.where(t == self.times[0], self.values[0], v)
        return v

    def derivative(self, t):
        """The time derivative at t (the left one at a knot)."""
        if self.kind == "constant":
            return 0.0 * t
        k, s = self._piece(t)
        c = self._coef()[k]
        return c[..., 1] + s * (2.0 * c[..., 2] + s * 3.0 * c[..., 3])


def as_signal(sig: Any, t: Any = None, name: str = "signal") -> tuple[Signal, int | None]:
    """A JAX Signal (values with a leading muscle axis when the signal has one) from a
    ``thelen.Signal``, a JAX ``Signal``, a constant, or samples on ``t`` (linear);
    returns (signal, number of muscles or None)."""
    if isinstance(sig, Signal):
        n = None if jnp.ndim(sig.values) == (0 if sig.kind == "constant" else 1) else int(jnp.shape(sig.values)[0])
        return sig, n
    if not isinstance(sig, _np_signal.Signal):
        if isinstance(sig, jax.core.Tracer) or isinstance(sig, jax.Array):
            v = sig
            if jnp.ndim(v) >= 1 and t is not None and jnp.shape(v)[-1] == np.shape(t)[0]:
                return Signal("linear", jnp.asarray(t, dtype=jnp.float64), v), (int(v.shape[0]) if v.ndim == 2 else None)
            return Signal("constant", None, v), (int(v.shape[0]) if jnp.ndim(v) == 1 else None)
        sig = _np_signal.as_signal(sig, None if t is None else np.asarray(t), name, kind="linear")
    n = sig.n_muscles
    if sig.kind == "constant":
        return Signal("constant", None, jnp.asarray(sig.values, dtype=jnp.float64)), n
    return Signal(sig.kind, jnp.asarray(sig.times, dtype=jnp.float64), jnp.asarray(sig.values, dtype=jnp.float64)), n
