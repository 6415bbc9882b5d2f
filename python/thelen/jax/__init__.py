"""thelen.jax: a differentiable JAX twin of the model (the ``jax`` extra).

``evaluate``, ``derivatives``, ``equilibrium_fiber_length`` and ``simulate``
for every formulation (``"opensim2"``, ``"opensim3"``, ``"opensim3.0"``,
``"opensim4"``), as pure JAX functions with the names, arguments and
result fields of the NumPy/Rust API (``thelen.evaluate`` ...): they work
under ``jax.jit``, ``jax.vmap``, ``jax.grad``, ``jax.jacfwd`` over
parameters, states, initial states and input values. Parameters are the
pytrees :class:`MuscleParams` / :class:`MuscleParams4` (NamedTuples of the
same fields; :class:`MuscleParams3` and :class:`MuscleParams30`, OpenSim
3.x's, are MuscleParams4 with their own activation rule, see
``thelen.jax.opensim3``); :func:`as_jax` converts a ``thelen.MuscleParams``
and ``.to_numpy()`` converts back. Results are dicts of arrays (pytrees) in the
order of ``thelen.OUTPUTS`` / ``OUTPUTS_OPENSIM4``.

float64 is required and not switched on behind your back: see
``thelen.jax._checks`` (a call with ``jax_enable_x64`` off raises
``Float64Error`` saying how to turn it on).

One transcription or two (a decision): the equations live twice, in
``thelen.reference`` / ``thelen.reference_opensim4`` (NumPy, the literal
oracles) and here. One array-API-generic copy was considered and rejected:
the oracles call the C library's exp/sin/asin element by element (NumPy's
SIMD versions differ by an ulp, which the inverse force-velocity's
extrapolation amplifies a million-fold) and write each curve as plain
``np.where`` over every branch, which is the clearest literal reading but
gives NaN gradients (a discarded branch's inf times a zero cotangent); the
JAX copy must evaluate each discarded branch at a safe argument instead,
and express clamps as selections. Both would have to be compromised to
share one text. The two are held together by tests: ``thelen.jax.evaluate``
equals the Rust ``evaluate`` (itself held to the oracles) to 1e-12 relative
on the random states of the core's tests (``tests/test_jax_model.py``).
"""

from __future__ import annotations

try:
    import jax as _jax  # noqa: F401
    import jax.numpy as _jnp  # noqa: F401
except ImportError:  # pragma: no cover - exercised only without the extra
    raise ImportError("thelen.jax needs the jax extra: pip install thelen[jax]") from None

from typing import Any

import numpy as np

from . import _checks, equilibrium as _equilibrium, opensim2, opensim4
from ._checks import Float64Error
from ._formulations import MODULES as _MODULE
from ._params import MuscleParams, MuscleParams3, MuscleParams4, MuscleParams30, as_jax
from .signal import Signal

__all__ = [
    "MuscleParams",
    "MuscleParams4",
    "MuscleParams3",
    "MuscleParams30",
    "as_jax",
    "evaluate",
    "derivatives",
    "equilibrium_fiber_length",
    "simulate",
    "SimulationResult",
    "SIM_OUTPUTS",
    "SIM_OUTPUTS_OPENSIM4",
    "Signal",
    "OUTPUTS",
    "OUTPUTS_OPENSIM4",
    "Float64Error",
]

OUTPUTS = opensim2.OUTPUTS
OUTPUTS_OPENSIM4 = opensim4.OUTPUTS


def _np(x):
    return None if x is None else np.asarray(x, dtype=float)


def evaluate(params: Any, activation: Any, fiber_length: Any, mtu_length: Any, excitation: Any = None,
             mtu_speed: Any = 0.0) -> dict:
    """The model at one instant (as ``thelen.evaluate``): a dict of JAX arrays in ``OUTPUTS`` order.

    Concrete arguments are checked as ``thelen.evaluate`` checks them
    (ValueError naming the argument); traced ones are not (see ``_checks``).
    """
    _checks.require_x64()
    p = as_jax(params)
    if _checks.is_concrete(p, activation, fiber_length, mtu_length, excitation, mtu_speed):
        from ..model import evaluate as _evaluate_np

        _evaluate_np(p.to_numpy(), _np(activation), _np(fiber_length), _np(mtu_length), _np(excitation), _np(mtu_speed))
    return _MODULE[p.formulation].evaluate(p, activation, fiber_length, mtu_length, excitation, mtu_speed)


def derivatives(params: Any, excitation: Any, activation: Any, fiber_length: Any, mtu_length: Any,
                mtu_speed: Any = 0.0):
    """``(activation_rate, fiber_velocity)`` (as ``thelen.derivatives``)."""
    _checks.require_x64()
    p = as_jax(params)
    if _checks.is_concrete(p, excitation, activation, fiber_length, mtu_length, mtu_speed):
        from ..model import derivatives as _derivatives_np

        _derivatives_np(p.to_numpy(), _np(excitation), _np(activation), _np(fiber_length), _np(mtu_length), _np(mtu_speed))
    return _MODULE[p.formulation].derivatives(p, excitation, activation, fiber_length, mtu_length, mtu_speed)


def equilibrium_fiber_length(params: Any, activation: Any, mtu_length: Any, mtu_speed: Any = 0.0):
    """The isometric fiber length (m), thelen's rule (as ``thelen.equilibrium_fiber_length``,
    ``method="exact"``); see ``thelen.jax.equilibrium``. Concrete arguments are checked, and
    ``EquilibriumError`` is raised where none exists, as the NumPy API does."""
    _checks.require_x64()
    p = as_jax(params)
    if _checks.is_concrete(p, activation, mtu_length):
        from ..simulation import equilibrium_fiber_length as _eq_np

        _eq_np(p.to_numpy(), _np(activation), _np(mtu_length))
    return _equilibrium.equilibrium_fiber_length(p, activation, mtu_length, mtu_speed)


def __getattr__(name: str):
    # simulate needs diffrax: imported on first use
    if name in ("simulate", "SimulationResult", "SIM_OUTPUTS", "SIM_OUTPUTS_OPENSIM4", "SOLVERS"):
        from . import simulation as _sim

        return getattr(_sim, name)
    raise AttributeError(f"module 'thelen.jax' has no attribute {name!r}")
