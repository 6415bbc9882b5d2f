"""What the JAX tests share: jax or a clear skip, float64 on for the test, the comparison bound."""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax", reason="jax is not installed (the jax extra: pip install thelen[jax])")
import jax.numpy as jnp  # noqa: E402, F401

EPS_MACHINE = float(np.finfo(float).eps)
FV_EPSILON = 1e-6  # docs/model.md §6: the extrapolation width


@pytest.fixture(autouse=True)
def float64():
    """Each JAX test runs with float64 on, locally (thelen.jax refuses to compute without it)."""
    with jax.enable_x64(True):
        yield


def extrapolation_rounding(params, ref, activation):
    """The rounding uncertainty of the two extrapolated rows of docs/model.md §6, in normalized velocity.

    The rows Fce < 0 and Fce >= 0.95 Fa Flen are straight lines whose slope
    the model defines as a difference quotient over a width of 1e-6 (of F,
    or of 0.95 Fa Flen): (v(F1) - v(F0)) / (F1 - F0). Rounding each of
    v(F0), v(F1) to the nearest double leaves the difference uncertain by
    about an ulp of v(F0) and so the slope by ulp / width: about 1e-10
    relative, in the Rust core as in any other implementation. JAX's exp
    differs from the C library's by an ulp for some arguments, which moves
    Fa by an ulp and re-rolls these roundings. Each of v(F0), v(F1) carries
    a few ulps (the second row's denominator Fa Flen - F cancels to a
    twentieth at F0 = 0.95 Fa Flen, so up to ~20 there), and F1 - F0 = 1e-6
    0.95 Fa Flen carries an ulp of F0 of its own: the bound is 64 ulps of
    (|v(F0)| + |slope| F0), times |F - F0| / (F1 - F0). It is zero on the
    other rows.
    """
    fce = ref["contractile_force"] / params.max_isometric_force
    a = np.maximum(np.asarray(activation, dtype=float), FV_EPSILON)
    fa = a * ref["active_force_length"]
    af, flen, damping = params.af, params.flen, params.damping
    with np.errstate(all="ignore"):
        v0_below = np.abs(-fa / (fa + damping))
        slope_below = np.abs((fa + damping + fa / af) / ((fa + FV_EPSILON / af + damping) * (fa + damping)))
        below = 64 * EPS_MACHINE * (v0_below + slope_below * FV_EPSILON) * np.abs(fce) / FV_EPSILON
        g0 = 0.95 * fa * flen
        v0_above = np.abs((g0 - fa) / ((2.0 + 2.0 / af) * (fa * flen - g0) / (flen - 1.0) + damping))
        width = FV_EPSILON * fa * flen
        g1 = g0 + width
        v1_above = np.abs((g1 - fa) / ((2.0 + 2.0 / af) * (fa * flen - g1) / (flen - 1.0) + damping))
        slope_above = np.abs(v1_above - v0_above) / width
        above = 64 * EPS_MACHINE * (v0_above + slope_above * g0) * np.abs(fce - g0) / width
    bound = np.where(fce < 0, below, np.where(fce >= g0, above, 0.0))
    return np.where(np.isnan(fce), 0.0, bound)
