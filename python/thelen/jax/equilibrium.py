"""The isometric fiber length in JAX, with its exact derivative by the implicit function theorem.

The rule is the core's (``crates/thelen/src/equilibrium.rs``,
``crates/thelen/src/opensim4/equilibrium.rs``; docs/model.md §8): the root of
the isometric residual r(l) (``opensim2.isometric_residual`` /
``opensim4.isometric_residual``; ``"opensim3"`` and ``"opensim3.0"``, whose
fiber is opensim4's, take opensim4's: their params are ``MuscleParams4``
subclasses) that is the stable equilibrium in whose basin
the optimal fiber length lies. With x0 = clamp(l_o, lo, hi):

* r(x0) <= 0: the root in [lo, x0] (r is strictly decreasing there, so it is
  unique). For opensim4, if r(l_min) <= 0 the fiber rests at l_min (the fiber
  clamp); for an unpennated opensim2 muscle whose residual is negative at lo
  there is no equilibrium and the result is NaN (``thelen.equilibrium_fiber_length``
  raises ``EquilibriumError`` there; its unpennated fallback scan is not
  reproduced).
* r(x0) > 0: the first + to - sign change right of x0, found by a scan in
  steps of 0.05 l_o (the core's resolution, ``SCAN_STEP``).

The bracket is refined by bisection to a few ulp (a fixed number of halvings,
so it runs under ``jit`` and ``vmap``). The derivative of the root l*(theta)
with respect to anything the residual depends on (parameters, activation,
muscle-tendon length) is dl*/dtheta = -(dr/dtheta)/(dr/dl), formed by adding
the Newton correction -r/(dr/dl) whose value is subtracted out again: the
value is the bisection's, the first derivative exact (second derivatives are
not provided).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import opensim2, opensim4
from ._params import MuscleParams4

__all__ = ["equilibrium_fiber_length"]

SCAN_STEP = 0.05  # optimal fiber lengths, as the core
BISECTIONS = 80  # [lo, hi] of up to ~1e3 l_o halved to below an ulp of l


def _bounds(p, activation, mtu_length):
    """The search interval [lo, hi] and whether the formulation clamps the fiber at lo."""
    l0 = p.optimal_fiber_length
    lmt = mtu_length
    if isinstance(p, MuscleParams4):
        lmin = opensim4.minimum_fiber_length(l0, p.pennation_angle_at_optimal, p.maximum_pennation_angle)
        lo = jnp.where(lmin > 1e-6 * l0, lmin, 1e-6 * l0)
        h = opensim4.parallelogram_height(l0, p.pennation_angle_at_optimal)
        l_hi = jnp.sqrt(lmt * lmt + h * h)
        cos_hi = jnp.cos(opensim4.pennation_angle(l_hi, l0, p.pennation_angle_at_optimal, p.maximum_pennation_angle))
        hi = jnp.where(cos_hi * l_hi <= lmt, l_hi, lmt / jnp.cos(p.maximum_pennation_angle))
        return lo, hi, lmin
    w = l0 * jnp.sin(p.pennation_angle_at_optimal)
    lo = jnp.where(w > 1e-6 * l0, w, 1e-6 * l0)
    hi = jnp.sqrt(lmt * lmt + w * w)
    return lo, hi, None


def _solve(p, activation, mtu_length):
    """The root by scan and bisection (no derivative information)."""
    residual = opensim4.isometric_residual if isinstance(p, MuscleParams4) else opensim2.isometric_residual
    r = lambda l: residual(p, activation, l, mtu_length)  # noqa: E731
    lo, hi, lmin = _bounds(p, activation, mtu_length)
    l0 = p.optimal_fiber_length
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in (lo, hi, l0, activation, mtu_length)))
    lo, hi, l0 = (jnp.broadcast_to(x, shape) for x in (lo, hi, l0))
    x0 = jnp.where(l0 < lo, lo, jnp.where(l0 > hi, hi, l0))
    r0 = r(x0)
    step = SCAN_STEP * l0

    # r(x0) > 0: scan right for the first sign change (a, b] with r(a) > 0 >= r(b)
    def cond(s):
        a, b, rb, k = s
        return jnp.any((rb > 0.0) & (a < hi))

    def body(s):
        a, b, rb, k = s
        go = (rb > 0.0) & (a < hi)
        nb = jnp.where(b + step > hi, hi, b + step)
        nrb = r(nb)
        return jnp.where(go, b, a), jnp.where(go, nb, b), jnp.where(go, nrb, rb), k + 1

    a_scan, b_scan, _, _ = jax.lax.while_loop(cond, body, (x0, x0, r0, 0))
    right = r0 > 0.0
    a = jnp.where(right, a_scan, lo)  # r(a) >= 0 side
    b = jnp.where(right, b_scan, x0)  # r(b) <= 0 side

    def bisect(_, ab):
        a, b = ab
        m = 0.5 * (a + b)
        rm = r(m)
        return jnp.where(rm > 0.0, m, a), jnp.where(rm > 0.0, b, m)

    a, b = jax.lax.fori_loop(0, BISECTIONS, bisect, (a, b))
    root = jnp.where(r0 == 0.0, x0, 0.5 * (a + b))
    r_lo = r(lo)
    if lmin is not None:
        # opensim4: no positive residual down to l_min: the fiber clamp holds it there
        return jnp.where(~right & (r_lo <= 0.0), jnp.broadcast_to(lmin, shape), root), ~right & (r_lo <= 0.0)
    none = ~right & (r_lo < 0.0)  # opensim2: no isometric length in the optimal length's basin
    return jnp.where(none, jnp.nan, root), jnp.zeros(shape, dtype=bool)


def equilibrium_fiber_length(params, activation, mtu_length, mtu_speed=0.0):
    """The isometric fiber length (m) of ``params`` (a JAX pytree) at ``activation`` and ``mtu_length``.

    Differentiable (first order) with respect to all three; ``mtu_speed`` is
    not used (as in ``thelen.equilibrium_fiber_length``'s exact method).
    NaN where no equilibrium exists (opensim2 only; see the module docstring).
    """
    p = params
    a = jnp.asarray(activation, dtype=jnp.float64)
    lmt = jnp.asarray(mtu_length, dtype=jnp.float64)
    p_c, a_c, lmt_c = jax.lax.stop_gradient((p, a, lmt))
    root, at_min = _solve(p_c, a_c, lmt_c)
    residual = opensim4.isometric_residual if isinstance(p, MuscleParams4) else opensim2.isometric_residual
    safe_root = jnp.where(jnp.isnan(root), p_c.optimal_fiber_length, root)
    _, slope = jax.jvp(lambda l: residual(p_c, a_c, l, lmt_c), (safe_root,), (jnp.ones_like(safe_root),))
    slope = jax.lax.stop_gradient(slope)
    ok = slope != 0.0
    corr = -residual(p, a, safe_root, lmt) / jnp.where(ok, slope, 1.0)
    corr = jnp.where(ok, corr, 0.0)
    smooth = root + (corr - jax.lax.stop_gradient(corr))
    if isinstance(p, MuscleParams4):
        lmin = opensim4.minimum_fiber_length(p.optimal_fiber_length, p.pennation_angle_at_optimal, p.maximum_pennation_angle)
        return jnp.where(at_min, jnp.broadcast_to(lmin, root.shape), smooth)
    return smooth
