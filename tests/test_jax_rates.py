"""thelen.jax.opensim2.rates / opensim4.rates: the right-hand side a simulation integrates, with its
switching functions and its frozen branches (thelen.jax.simulation).

* ``side=None``: equal to ``derivatives`` (the branches follow the state) on the random states of
  tests/test_jax_model.py, every branch reached.
* ``side`` = the signs of the switching functions: the same values wherever no switching function is
  within roundoff of zero (each state lies on the side the branches are frozen to).
* frozen on the other side of every kink: the branches continued, finite, with finite gradients.
"""

from __future__ import annotations

import numpy as np
import pytest

from jax_support import float64, jax, jnp  # noqa: F401 (float64: autouse)

import thelen
import thelen.jax as tj
import opensim4_harness as H4
from states import random_params, random_states

N = 4000


def _cases(formulation):
    if formulation == "opensim2":
        rng = np.random.default_rng(20031)
        params = random_params(rng, N)
        a, lm, lmt, u, vmt = random_states(rng, params)
        return tj.as_jax(params), a, lm, lmt, u, vmt, tj.opensim2
    rng = np.random.default_rng(8)
    raw = H4.random_params4(rng, N)
    a, lm, lmt, u, vmt = H4.random_states4(rng, raw, N)
    ok = thelen.reference_opensim4.evaluate(raw, a, lm, lmt, excitation=u, mtu_speed=vmt)["tendon_length"] >= 0
    p = tj.as_jax(thelen.MuscleParams4(**raw))
    p = type(p)(*(jnp.asarray(v)[ok] for v in p))
    return p, a[ok], lm[ok], lmt[ok], u[ok], vmt[ok], tj.opensim4


@pytest.mark.parametrize("formulation", ["opensim2", "opensim4"])
def test_rates_equal_derivatives(formulation):
    p, a, lm, lmt, u, vmt, module = _cases(formulation)
    da, dl, g = jax.jit(module.rates)(p, u, a, lm, lmt, vmt)
    want_da, want_dl = jax.jit(module.derivatives)(p, u, a, lm, lmt, vmt)
    np.testing.assert_array_equal(np.asarray(da), np.asarray(want_da))
    if formulation == "opensim2":  # the simulation's floor: never shorter than the muscle width
        w = np.asarray(p.optimal_fiber_length * jnp.sin(p.pennation_angle_at_optimal))
        want_dl = np.where((lm <= w) & (np.asarray(want_dl) < 0), 0.0, want_dl)
    np.testing.assert_allclose(np.asarray(dl), np.asarray(want_dl), rtol=1e-12, atol=1e-300)  # roundoff: XLA fuses the two graphs differently
    assert np.shape(g) == (np.size(a), module.N_SWITCHES)


@pytest.mark.parametrize("formulation", ["opensim2", "opensim4"])
def test_frozen_on_the_state_side_changes_nothing(formulation):
    p, a, lm, lmt, u, vmt, module = _cases(formulation)
    _, _, g = jax.jit(module.rates)(p, u, a, lm, lmt, vmt)
    g = np.asarray(g)
    side = np.where(np.abs(g) > 1e-9, np.sign(g), 0.0)
    side = np.where(np.isfinite(g), side, 0.0)
    da0, dl0, _ = jax.jit(module.rates)(p, u, a, lm, lmt, vmt)
    da, dl, _ = jax.jit(jax.vmap(lambda p, u, a, lm, lmt, vmt, s: module.rates(p, u, a, lm, lmt, vmt, side=s)))(
        p, u, a, lm, lmt, vmt, jnp.asarray(side))
    np.testing.assert_array_equal(np.asarray(da), np.asarray(da0))
    np.testing.assert_array_equal(np.asarray(dl), np.asarray(dl0))


@pytest.mark.parametrize("formulation", ["opensim2", "opensim4"])
def test_frozen_past_the_kink_is_continuous_and_finite(formulation):
    """Each state's side of every kink flipped (the branches continued far past their kinks, as a
    step attempt far past one evaluates them): the values stay finite and so do their gradients."""
    p, a, lm, lmt, u, vmt, module = _cases(formulation)
    _, _, g = jax.jit(module.rates)(p, u, a, lm, lmt, vmt)
    g = np.asarray(g)
    side = np.where(np.isfinite(g), -np.where(g > 0, 1.0, -1.0), 0.0)

    def f(p, u, a, lm, lmt, vmt, s):
        da, dl, _ = module.rates(p, u, a, lm, lmt, vmt, side=s)
        return da + dl / p.optimal_fiber_length

    vals = jax.jit(jax.vmap(f))(p, u, a, lm, lmt, vmt, jnp.asarray(side))
    assert np.isfinite(np.asarray(vals)).all()
    grads = jax.jit(jax.vmap(jax.grad(f, argnums=(0, 2, 3))))(p, u, a, lm, lmt, vmt, jnp.asarray(side))
    for leaf in jax.tree_util.tree_leaves(grads):
        assert np.isfinite(np.asarray(leaf)).all()
