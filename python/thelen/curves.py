"""The normalized curves of the Thelen 2003 model (seed, Figure 1), vectorised.

Each function broadcasts its arguments with NumPy's rules and runs in the
Rust core; ``thelen.reference`` has the same functions in plain NumPy.
Defaults are the seed's constants.
"""

from __future__ import annotations

from typing import Any

import math

import numpy as np

from . import _core
from ._broadcast import as_float, broadcast_shape, column

__all__ = [
    "active_force_length",
    "passive_force_length",
    "tendon_force_length",
    "force_velocity",
    "force_velocity_inverse",
]


def _apply(fn, **named: Any) -> np.ndarray:
    arrays = {k: as_float(k, v) for k, v in named.items()}
    for k, v in arrays.items():
        if not np.isfinite(v).all():
            raise ValueError(f"{k} must be finite")
    shape = broadcast_shape(arrays)
    n = math.prod(shape)
    if n == 0:
        return np.empty(shape)
    return fn(*(column(v, shape) for v in arrays.values()), n).reshape(shape)


def active_force_length(norm_fiber_length: Any, kshape_active: Any = 0.5) -> np.ndarray:
    """Seed: fl = exp(-(lM/l0 - 1)^2 / gamma), the Gaussian active force-length."""
    return _apply(_core.active_force_length, norm_fiber_length=norm_fiber_length, kshape_active=kshape_active)


def passive_force_length(norm_fiber_length: Any, fmax_muscle_strain: Any = 0.6, kshape_passive: Any = 4.0) -> np.ndarray:
    """Seed: F^PE/F0 = exp(kPE (lM/l0 - 1)/eps0M) / exp(kPE), affine above 1 + eps0M."""
    return _apply(
        _core.passive_force_length,
        norm_fiber_length=norm_fiber_length,
        fmax_muscle_strain=fmax_muscle_strain,
        kshape_passive=kshape_passive,
    )


def tendon_force_length(tendon_strain: Any, fmax_tendon_strain: Any = 0.033) -> np.ndarray:
    """Seed: F^T/F0 = 0.001 (1 + eT) + {klin (eT - etoe) + Ftoe; Ftoe (e^(ktoe eT/etoe) - 1)/(e^ktoe - 1); 0}."""
    return _apply(_core.tendon_force_length, tendon_strain=tendon_strain, fmax_tendon_strain=fmax_tendon_strain)


def force_velocity(norm_fiber_velocity: Any, af: Any = 0.3, flen: Any = 1.8) -> np.ndarray:
    """Seed: the original force-velocity F_V(v), v = fiber velocity / Vmax (four pieces)."""
    return _apply(_core.force_velocity, norm_fiber_velocity=norm_fiber_velocity, af=af, flen=flen)


def force_velocity_inverse(
    contractile_force: Any,
    activation: Any,
    active_force_length: Any = 1.0,
    af: Any = 0.3,
    flen: Any = 1.8,
    damping: Any = 0.05,
) -> np.ndarray:
    """Seed, as implemented: the normalized fiber velocity (units of Vmax).

    ``contractile_force`` is F^CE/F0, ``activation`` is floored at 1e-6,
    Fa = activation * active_force_length. Damping in every denominator,
    straight-line extrapolation below F^CE = 0 and above 0.95 Fa Flen
    (``shared/spec/seed-reading.md``).
    """
    return _apply(
        _core.force_velocity_inverse,
        contractile_force=contractile_force,
        activation=activation,
        active_force_length=active_force_length,
        af=af,
        flen=flen,
        damping=damping,
    )
