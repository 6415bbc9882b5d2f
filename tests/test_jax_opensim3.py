"""thelen.jax for OpenSim 3.x's formulations, ``"opensim3"`` (3.1-3.3) and ``"opensim3.0"``:
their parameter pytrees, evaluate/derivatives/rates against the Rust core (1e-12, as
tests/test_jax_model.py holds opensim4), the equilibrium, simulate against the Rust simulate
(the tolerances of tests/test_jax_simulate.py) on a scenario whose excitation sits below a_min and
goes above 1, and thelen.fit, which must take each formulation's own activation rule.
"""

from __future__ import annotations

import numpy as np
import pytest

from jax_support import float64, jax, jnp  # noqa: F401 (float64: autouse)

import thelen
import thelen.jax as tj
from thelen import Signal

import opensim4_harness as H4

RTOL = 1e-12
FLAGS = ("at_minimum_length", "fiber_clamped")
NP_CLASS = {"opensim3": thelen.MuscleParams3, "opensim3.0": thelen.MuscleParams30}
JAX_CLASS = {"opensim3": tj.MuscleParams3, "opensim3.0": tj.MuscleParams30}
SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
T = 0.3
T_OUT = np.linspace(0.0, T, 61)
KNOTS = np.linspace(0.0, T, 16)
LMT_K = 0.30 + 0.01 * np.sin(4 * np.pi * KNOTS)
# 0 for the first 0.1 s (3.1-3.3 hold the state, 4.x's falls below a_min), then above 1 and below 0
BREAKS = np.array([0.0, 0.1, 0.15, 0.2, 0.24, 0.27, T])
LEVELS = np.array([0.0, 0.8, 1.3, -0.1, 0.6, 0.0])


@pytest.fixture(scope="module")
def case():
    rng = np.random.default_rng(8)
    raw = H4.random_params4(rng, 3000)
    a, lm, lmt, u, vmt = H4.random_states4(rng, raw, 3000)
    ok = thelen.reference_opensim4.evaluate(raw, a, lm, lmt, excitation=u, mtu_speed=vmt)["tendon_length"] >= 0
    return {k: v[ok] for k, v in raw.items()}, a[ok], lm[ok], lmt[ok], u[ok], vmt[ok]


def _assert_close(got, want, floor, what):
    g, w = np.asarray(got), np.asarray(want)
    fin = np.isfinite(w)
    assert np.array_equal(fin, np.isfinite(g)), f"{what}: finite in one implementation only"
    g0, w0 = np.where(fin, g, 0.0), np.where(fin, w, 0.0)
    tol = RTOL * np.maximum(np.abs(w0), np.broadcast_to(floor, w.shape))
    err = np.abs(g0 - w0)
    i = int(np.argmax(err - tol))
    assert (err <= tol).all(), f"{what}: jax {g.flat[i]!r} vs core {w.flat[i]!r} at {i}"


@pytest.mark.parametrize("formulation", ["opensim3", "opensim3.0"])
def test_params_convert_both_ways(formulation):
    p = NP_CLASS[formulation](optimal_fiber_length=[0.05, 0.07], minimum_activation=0.02)
    q = tj.as_jax(p)
    assert type(q) is JAX_CLASS[formulation] and q.formulation == formulation
    assert isinstance(q, tj.MuscleParams4)  # the opensim4 family: one fiber, one equilibrium
    assert q.to_numpy() == p and type(q.to_numpy()) is NP_CLASS[formulation]
    assert type(q._replace(flen=jnp.float64(1.5))) is JAX_CLASS[formulation]
    # a pytree that keeps its class through flatten/unflatten (jit, vmap)
    leaves, tree = jax.tree_util.tree_flatten(q)
    assert len(leaves) == len(thelen.FIELDS_OPENSIM4) and type(jax.tree_util.tree_unflatten(tree, leaves)) is JAX_CLASS[formulation]
    assert jax.jit(lambda x: x)(q).formulation == formulation


@pytest.mark.parametrize("formulation", ["opensim3", "opensim3.0"])
def test_evaluate_equals_core(case, formulation):
    """Every output within 1e-12 of its natural scale (tests/test_jax_model.py's opensim4 check),
    excitations below a_min and above 1 included; the public functions give the same numbers."""
    raw, a, lm, lmt, u, vmt = case
    params = NP_CLASS[formulation](**raw)
    core = thelen.evaluate(params, a, lm, lmt, excitation=u, mtu_speed=vmt)
    got = jax.jit(tj.opensim3.evaluate)(tj.as_jax(params), a, lm, lmt, u, vmt)
    assert tuple(got) == thelen.OUTPUTS_OPENSIM4
    floors = H4.natural_scales(raw, vmt)
    on_jump = np.abs(core["tendon_strain"]) < 1e-14  # the stiffnesses' jump at slack (as test_jax_model)
    for k in thelen.OUTPUTS_OPENSIM4:
        if k in FLAGS:
            np.testing.assert_array_equal(np.asarray(got[k]), core[k], err_msg=k)
        elif k in ("tendon_stiffness", "muscle_stiffness"):
            _assert_close(np.asarray(got[k])[~on_jump], core[k][~on_jump], np.broadcast_to(floors[k], on_jump.shape)[~on_jump], k)
        else:
            _assert_close(got[k], core[k], floors[k], k)
    assert (u < raw["minimum_activation"]).sum() > 100 and (u > 1).sum() > 100
    pub = tj.evaluate(params[:40], a[:40], lm[:40], lmt[:40], excitation=u[:40], mtu_speed=vmt[:40])
    da, dl = tj.derivatives(params[:40], u[:40], a[:40], lm[:40], lmt[:40], vmt[:40])
    np.testing.assert_array_equal(np.asarray(da), np.asarray(pub["activation_rate"]))
    np.testing.assert_array_equal(np.asarray(dl), np.asarray(pub["fiber_velocity"]))
    _assert_close(da, core["activation_rate"][:40], 1.0 / raw["activation_time_constant"][:40], "derivatives")


@pytest.mark.parametrize("formulation", ["opensim3", "opensim3.0"])
def test_rates_and_switching_functions(case, formulation):
    """rates: the derivatives as evaluate's; opensim3 is opensim4.rates at the clamped excitation
    (the same operations), and 3.0's switching function 6 is u_c - a_hat; a frozen side that is the
    state's own gives the natural branch."""
    raw, a, lm, lmt, u, vmt = case
    p = tj.as_jax(NP_CLASS[formulation](**raw))
    da, dl, g = jax.jit(tj.opensim3.rates)(p, u, a, lm, lmt, vmt)
    out = tj.opensim3.evaluate(p, a, lm, lmt, u, vmt)
    _assert_close(da, out["activation_rate"], 1.0 / raw["activation_time_constant"], "da")
    _assert_close(dl, out["fiber_velocity"], raw["max_contraction_velocity"] * raw["optimal_fiber_length"], "dl")
    amin = raw["minimum_activation"]
    if formulation == "opensim3":
        want = jax.jit(tj.opensim4.rates)(tj.MuscleParams4(*p), np.clip(u, amin, 1.0), a, lm, lmt, vmt)
        for x, y in zip((da, dl, g), want):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    else:
        a_hat = (np.clip(a, amin, 1.0) - amin) / (1.0 - amin)
        np.testing.assert_allclose(np.asarray(g)[:, 6], np.clip(u, 0.0, 1.0) - a_hat, rtol=0, atol=1e-15)
        assert np.all((np.asarray(da) > 0) == (np.asarray(g)[:, 6] > 0))
    g = np.asarray(g)
    side = np.where(np.abs(g) > 1e-10, np.sign(g), 0.0)  # thelen.jax.kinks.sides
    off = np.all(side != 0, axis=1)
    p_off = type(p)(*(x[off] for x in p))
    fda, fdl, _ = jax.jit(tj.opensim3.rates)(p_off, u[off], a[off], lm[off], lmt[off], vmt[off], side=side[off].T)  # side[k]: switch k of every state
    _assert_close(fda, np.asarray(da)[off], 1.0 / raw["activation_time_constant"][off], "frozen da")


def test_equilibrium_equals_core():
    """thelen's isometric equilibrium depends on the fiber alone: opensim4's, to 1e-12 (one
    formulation: the rule does not enter)."""
    rng = np.random.default_rng(5)
    params = thelen.MuscleParams30(**H4.random_params4(rng, 500))
    a = rng.uniform(0.0, 1.0, 500)
    lmt = params.tendon_slack_length * rng.uniform(1.0, 1.08, 500) + params.optimal_fiber_length * rng.uniform(0.5, 1.5, 500)
    core = thelen.equilibrium_fiber_length(params, a, lmt)
    got = np.asarray(tj.equilibrium_fiber_length(params, a, lmt))
    assert np.max(np.abs(got - core) / core) <= 1e-12


def _scenario(formulation):
    exc = Signal.steps(BREAKS, np.concatenate([LEVELS[:1], LEVELS]))
    return NP_CLASS[formulation](**SOLEUS), exc, Signal.cubic(KNOTS, LMT_K)


@pytest.mark.parametrize("formulation", ["opensim3", "opensim3.0"])
def test_simulate_equals_core(formulation):
    """The Rust simulate at rtol 1e-12 against the twin at 1e-10, test_jax_simulate's bounds; the
    activation is each formulation's (3.1-3.3 hold the state where 4.x's falls)."""
    p, exc, mtu = _scenario(formulation)
    ref = thelen.simulate(p, T_OUT, exc, mtu, rtol=1e-12)
    got = tj.simulate(p, T_OUT, exc, mtu, rtol=1e-10)
    assert got.success and tuple(got.keys()) == tuple(thelen.SIM_OUTPUTS_OPENSIM4)
    assert np.max(np.abs(np.asarray(got.fiber_length) - ref.fiber_length) / ref.fiber_length) < 1e-7
    assert np.max(np.abs(np.asarray(got.activation) - ref.activation) / np.maximum(ref.activation, 1e-2)) < 1e-7
    assert np.max(np.abs(np.asarray(got.tendon_force) - ref.tendon_force)) < 1e-7 * np.max(ref.tendon_force)
    assert int(got.n_steps) < 5000
    four = thelen.simulate(thelen.MuscleParams4(**SOLEUS), T_OUT, exc, mtu, rtol=1e-12)
    first = T_OUT < 0.1
    # from the excitation at t[0], 0: 3.1-3.3's rate is (u_c - a_bar)/tau = (a_min - a_min)/tau, 3.0's
    # (u_c - a_hat)/tau = (0 - 0)/tau: the state rests; 4.x's falls at (0 - a_min)/tau per second
    np.testing.assert_array_equal(ref.activation[first], 0.0)
    assert np.max(np.abs(np.asarray(got.activation)[first])) < 1e-12
    assert four.activation[first][-1] < -0.009
    assert np.max(np.abs(ref.activation - four.activation)) > 0.01


def test_fit_uses_the_formulations_rule():
    """thelen.fit on opensim3.0: the time constants recovered from the activation trace of the Rust
    simulate (noise free), which only 3.0's own rule reproduces."""
    p, exc, mtu = _scenario("opensim3.0")
    truth = thelen.simulate(p, T_OUT, exc, mtu, rtol=1e-12)
    start = p.replace(activation_time_constant=0.018, deactivation_time_constant=0.045)
    r = thelen.fit(start, T_OUT, exc, mtu, measured={"activation": truth.activation},
                   free=["activation_time_constant", "deactivation_time_constant"], rtol=1e-10)
    assert r.success, r.message
    assert type(r.params) is thelen.MuscleParams30
    for k in ("activation_time_constant", "deactivation_time_constant"):
        assert abs(r.values[k] - getattr(p, k)) <= 1e-6 * getattr(p, k), (k, r.values[k])
