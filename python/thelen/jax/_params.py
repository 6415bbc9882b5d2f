"""Muscle parameters as JAX pytrees, one NamedTuple per formulation.

``thelen.MuscleParams`` / ``thelen.MuscleParams4`` (and its OpenSim 3.x
variants ``MuscleParams3``, ``MuscleParams30``) validate their fields with
NumPy and keep read-only arrays, so they cannot carry tracers. The JAX twin
has its own classes, NamedTuples of the same fields in the core's order
(``thelen.FIELDS`` / ``thelen.FIELDS_OPENSIM4``): a NamedTuple is a pytree
out of the box, so ``jax.jit``, ``jax.vmap``, ``jax.grad`` and ``jax.jacfwd``
see every field as a leaf. Convert both ways with :func:`as_jax` and
:meth:`MuscleParams.to_numpy` (which validates, as the NumPy classes do).
As in ``thelen.params``, :class:`MuscleParams3` (``"opensim3"``) and
:class:`MuscleParams30` (``"opensim3.0"``) are subclasses of
:class:`MuscleParams4` with its fields: ``isinstance(p, MuscleParams4)``
means "the opensim4 family" (one fiber, one equilibrium), and the
activation rule follows ``p.formulation``.
The JAX classes do not validate (a field may be a tracer); build them from a
validated ``thelen.MuscleParams`` when the values come from a user.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from .. import params as _np_params

__all__ = ["MuscleParams", "MuscleParams4", "MuscleParams3", "MuscleParams30", "as_jax", "formulation_of"]


class MuscleParams(NamedTuple):
    """The ``"opensim2"`` parameters (docs/model.md §1) as a pytree; fields as in ``thelen.MuscleParams``."""

    max_isometric_force: Any = _np_params.DEFAULTS["max_isometric_force"]
    optimal_fiber_length: Any = _np_params.DEFAULTS["optimal_fiber_length"]
    tendon_slack_length: Any = _np_params.DEFAULTS["tendon_slack_length"]
    pennation_angle_at_optimal: Any = _np_params.DEFAULTS["pennation_angle_at_optimal"]
    activation_time_constant: Any = _np_params.DEFAULTS["activation_time_constant"]
    deactivation_time_constant: Any = _np_params.DEFAULTS["deactivation_time_constant"]
    vmax: Any = _np_params.DEFAULTS["vmax"]
    vmax0: Any = _np_params.DEFAULTS["vmax0"]
    fmax_tendon_strain: Any = _np_params.DEFAULTS["fmax_tendon_strain"]
    fmax_muscle_strain: Any = _np_params.DEFAULTS["fmax_muscle_strain"]
    kshape_active: Any = _np_params.DEFAULTS["kshape_active"]
    kshape_passive: Any = _np_params.DEFAULTS["kshape_passive"]
    damping: Any = _np_params.DEFAULTS["damping"]
    af: Any = _np_params.DEFAULTS["af"]
    flen: Any = _np_params.DEFAULTS["flen"]

    @property
    def formulation(self) -> str:
        return "opensim2"

    def to_numpy(self) -> _np_params.MuscleParams:
        """The validated ``thelen.MuscleParams`` of the same values (ValueError naming a bad field)."""
        return _np_params.MuscleParams(**{k: np.asarray(v, dtype=float) for k, v in self._asdict().items()})


class MuscleParams4(NamedTuple):
    """The ``"opensim4"`` parameters (docs/opensim4.md §1) as a pytree; fields as in ``thelen.MuscleParams4``."""

    max_isometric_force: Any = _np_params.DEFAULTS_OPENSIM4["max_isometric_force"]
    optimal_fiber_length: Any = _np_params.DEFAULTS_OPENSIM4["optimal_fiber_length"]
    tendon_slack_length: Any = _np_params.DEFAULTS_OPENSIM4["tendon_slack_length"]
    pennation_angle_at_optimal: Any = _np_params.DEFAULTS_OPENSIM4["pennation_angle_at_optimal"]
    activation_time_constant: Any = _np_params.DEFAULTS_OPENSIM4["activation_time_constant"]
    deactivation_time_constant: Any = _np_params.DEFAULTS_OPENSIM4["deactivation_time_constant"]
    max_contraction_velocity: Any = _np_params.DEFAULTS_OPENSIM4["max_contraction_velocity"]
    minimum_activation: Any = _np_params.DEFAULTS_OPENSIM4["minimum_activation"]
    fmax_tendon_strain: Any = _np_params.DEFAULTS_OPENSIM4["fmax_tendon_strain"]
    fmax_muscle_strain: Any = _np_params.DEFAULTS_OPENSIM4["fmax_muscle_strain"]
    kshape_active: Any = _np_params.DEFAULTS_OPENSIM4["kshape_active"]
    kshape_passive: Any = _np_params.DEFAULTS_OPENSIM4["kshape_passive"]
    af: Any = _np_params.DEFAULTS_OPENSIM4["af"]
    flen: Any = _np_params.DEFAULTS_OPENSIM4["flen"]
    fv_linear_extrap_threshold: Any = _np_params.DEFAULTS_OPENSIM4["fv_linear_extrap_threshold"]
    maximum_pennation_angle: Any = _np_params.DEFAULTS_OPENSIM4["maximum_pennation_angle"]

    @property
    def formulation(self) -> str:
        return "opensim4"

    def to_numpy(self) -> _np_params.MuscleParams4:
        """The validated ``thelen.MuscleParams4`` (``MuscleParams3``, ``MuscleParams30``) of the same values
        (ValueError naming a bad field)."""
        cls = _np_params.FORMULATIONS[self.formulation]
        return cls(**{k: np.asarray(v, dtype=float) for k, v in self._asdict().items()})  # type: ignore[return-value]


class MuscleParams3(MuscleParams4):
    """The ``"opensim3"`` parameters (OpenSim 3.1-3.3, docs/opensim3.md) as a pytree: opensim4's fields."""

    __slots__ = ()

    @property
    def formulation(self) -> str:
        return "opensim3"


class MuscleParams30(MuscleParams4):
    """The ``"opensim3.0"`` parameters (OpenSim 3.0, docs/opensim3.md) as a pytree: opensim4's fields."""

    __slots__ = ()

    @property
    def formulation(self) -> str:
        return "opensim3.0"


assert MuscleParams._fields == _np_params.FIELDS
assert MuscleParams4._fields == _np_params.FIELDS_OPENSIM4

_JAX_CLASS = {"opensim2": MuscleParams, "opensim3": MuscleParams3, "opensim3.0": MuscleParams30, "opensim4": MuscleParams4}


def as_jax(params: Any) -> MuscleParams | MuscleParams4:
    """A JAX pytree of parameters from a ``thelen.MuscleParams``/``MuscleParams4`` (float64 arrays,
    broadcast to the params' shape), or the argument itself if it already is one."""
    if isinstance(params, (MuscleParams, MuscleParams4)):
        return params
    if isinstance(params, _np_params.BaseParams):
        cls = _JAX_CLASS[params.formulation]
        return cls(**{k: jnp.asarray(v, dtype=jnp.float64) for k, v in params.arrays().items()})
    if isinstance(params, dict):
        return as_jax(_np_params.MuscleParams.from_dict(params))
    raise TypeError(
        "params must be a thelen.jax.MuscleParams / MuscleParams4 / MuscleParams3 / MuscleParams30 or a "
        "thelen.MuscleParams / MuscleParams4 / MuscleParams3 / MuscleParams30, "
        f"got {type(params).__name__}"
    )


def formulation_of(params: Any) -> str:
    return as_jax(params).formulation
