"""thelen.jax.simulate (diffrax) against the Rust simulate, and its gradients.

The scenarios are the benchmarks' (benchmarks/bench_simulate.py part 1,
bench_opensim4.py part 2: the gait2392 soleus under excitation pulses and a
2 Hz sinusoidal length on a natural cubic spline), shortened to 0.3 s to keep
the suite quick. Gradients of the tendon force at several output times with
respect to parameters, the initial state and knot values of both inputs are
checked against central finite differences of the Rust simulate at rtol 1e-12,
and forward mode against reverse mode (to 1e-9), on a scenario that crosses the
model's kinks (the excitation steps switch activation and deactivation and the
fiber between shortening and lengthening).
"""

from __future__ import annotations

import numpy as np
import pytest

from jax_support import float64, jax, jnp  # noqa: F401 (float64: autouse)

pytest.importorskip("diffrax", reason="diffrax is not installed (the jax extra: pip install thelen[jax])")

import thelen
import thelen.jax as tj
from thelen import Signal

SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
T = 0.3
T_OUT = np.linspace(0.0, T, 61)
KNOTS = np.linspace(0.0, T, 16)
LMT_K = 0.30 + 0.01 * np.sin(4 * np.pi * KNOTS)
BREAKS = np.array([0.0, 0.05, 0.1, 0.17, 0.2, 0.26, T])
LEVELS = np.array([0.05, 0.8, 0.05, 1.0, 0.2, 0.6])


def scenario(formulation):
    p = thelen.MuscleParams(**SOLEUS) if formulation == "opensim2" else thelen.MuscleParams4(**SOLEUS)
    exc = Signal.steps(BREAKS, np.concatenate([LEVELS[:1], LEVELS]))
    mtu = Signal.cubic(KNOTS, LMT_K)
    return p, exc, mtu


@pytest.mark.parametrize("formulation", ["opensim2", "opensim4"])
def test_simulate_equals_core(formulation):
    p, exc, mtu = scenario(formulation)
    ref = thelen.simulate(p, T_OUT, exc, mtu, rtol=1e-12)
    got = tj.simulate(p, T_OUT, exc, mtu, rtol=1e-10)
    assert got.success and got.status == ["success"]
    assert tuple(got.keys()) == (tj.SIM_OUTPUTS if formulation == "opensim2" else tj.SIM_OUTPUTS_OPENSIM4)
    assert tuple(got.keys()) == (thelen.SIM_OUTPUTS if formulation == "opensim2" else thelen.SIM_OUTPUTS_OPENSIM4)
    lm = np.asarray(got.fiber_length)
    assert np.max(np.abs(lm - ref.fiber_length) / ref.fiber_length) < 1e-7
    assert np.max(np.abs(np.asarray(got.activation) - ref.activation) / np.maximum(ref.activation, 1e-2)) < 1e-7
    assert np.max(np.abs(np.asarray(got.tendon_force) - ref.tendon_force)) < 1e-7 * np.max(ref.tendon_force)
    np.testing.assert_array_equal(np.asarray(got.excitation), ref.excitation)
    np.testing.assert_allclose(np.asarray(got.mtu_speed), ref.mtu_speed, rtol=1e-12, atol=1e-14)
    assert int(got.n_steps) < 5000  # bounded work: the kinks cost rejected steps, not a crawl


def test_simulate_batch_is_vmapped_and_matches_one_by_one():
    p, exc, mtu = scenario("opensim2")
    ps = thelen.MuscleParams.stack([p, p.replace(optimal_fiber_length=0.055), p.replace(tendon_slack_length=0.245)])
    got = tj.simulate(ps, T_OUT, exc, mtu, rtol=1e-8)
    assert np.shape(got.tendon_force) == (3, T_OUT.size) and np.shape(got.n_steps) == (3,)
    one = tj.simulate(ps[1], T_OUT, exc, mtu, rtol=1e-8)
    assert np.max(np.abs(np.asarray(got.tendon_force[1]) - np.asarray(one.tendon_force))) < 1e-5 * np.max(np.asarray(one.tendon_force))  # each its own steps


def test_simulate_stiff_solver_agrees():
    p, exc, mtu = scenario("opensim2")
    ref = thelen.simulate(p, T_OUT, exc, mtu, rtol=1e-12)
    got = tj.simulate(p, T_OUT, exc, mtu, rtol=1e-9, solver="kvaerno5")
    assert np.max(np.abs(np.asarray(got.tendon_force) - ref.tendon_force)) < 1e-6 * np.max(ref.tendon_force)


def test_simulate_bad_arguments():
    p, exc, mtu = scenario("opensim2")
    with pytest.raises(ValueError, match="solver"):
        tj.simulate(p, T_OUT, exc, mtu, solver="euler")
    with pytest.raises(ValueError, match="rtol"):
        tj.simulate(p, T_OUT, exc, mtu, rtol=0.0)
    with pytest.raises(ValueError, match="t: output times"):
        tj.simulate(p, T_OUT[::-1], exc, mtu)
    with pytest.raises(ValueError, match="outputs"):
        tj.simulate(p, T_OUT, exc, mtu, outputs=["tendon_forse"])
    with pytest.raises(ValueError, match="checkpoints"):
        tj.simulate(p, T_OUT, exc, mtu, checkpoints=0)
    with pytest.raises(ValueError, match="checkpoints"):
        tj.simulate(p, T_OUT, exc, mtu, max_steps=10, checkpoints=11)


def test_simulate_reports_failure():
    p, exc, mtu = scenario("opensim2")
    with pytest.raises(thelen.SimulationError, match="max steps"):
        tj.simulate(p, T_OUT, exc, mtu, max_steps=5)
    r = tj.simulate(p, T_OUT, exc, mtu, max_steps=5, on_failure="return")
    assert not r.success and r.status[0].startswith("failed")
    assert np.isnan(np.asarray(r.tendon_force)[-1])


# ---------------------------------------------------------------------------
# gradients
# ---------------------------------------------------------------------------
PICK = np.array([1, 20, 40, 60])  # output times 0.005 (the initial state still matters), 0.1, 0.2, 0.3 s
FIELDS = ("optimal_fiber_length", "tendon_slack_length", "max_isometric_force")
JAX_RTOL = 1e-12
NAMES = FIELDS + ("initial_activation", "initial_fiber_length", "excitation level 4", "mtu_length knot 5")


def _theta0(p, exc, mtu):
    a0 = float(exc(0.0))
    l0 = float(thelen.equilibrium_fiber_length(p, a0, float(mtu(0.0))))
    return np.array([getattr(p, f) for f in FIELDS] + [a0 + 0.02, l0 * 1.01, LEVELS[4], LMT_K[5]])


def _jax_tendon_force(theta, mode="reverse"):
    p = tj.MuscleParams(**{**SOLEUS, **dict(zip(FIELDS, theta[:3]))})
    levels = jnp.asarray(LEVELS).at[4].set(theta[5])
    exc = tj.signal.Signal("steps", jnp.asarray(BREAKS), jnp.concatenate([levels[:1], levels]))
    mtu = tj.signal.Signal("cubic", jnp.asarray(KNOTS), jnp.asarray(LMT_K).at[5].set(theta[6]))
    r = tj.simulate(p, T_OUT, exc, mtu, theta[3], theta[4], rtol=JAX_RTOL, mode=mode, outputs=["tendon_force"], on_failure="return")
    return r.tendon_force[PICK]


def _core_tendon_force(theta):
    p = thelen.MuscleParams(**{**SOLEUS, **dict(zip(FIELDS, theta[:3]))})
    levels = LEVELS.copy()
    levels[4] = theta[5]
    lmt = LMT_K.copy()
    lmt[5] = theta[6]
    exc = Signal.steps(BREAKS, np.concatenate([levels[:1], levels]))
    r = thelen.simulate(p, T_OUT, exc, Signal.cubic(KNOTS, lmt), theta[3], theta[4], rtol=1e-12, outputs=["tendon_force"])
    return r.tendon_force[PICK]


@pytest.fixture(scope="module")
def reverse_jacobian():
    with jax.enable_x64(True):
        p, exc, mtu = scenario("opensim2")
        theta = _theta0(p, exc, mtu)
        return theta, np.asarray(jax.jit(jax.jacrev(_jax_tendon_force))(jnp.asarray(theta)))


def test_gradients_equal_finite_differences_of_the_core(reverse_jacobian):
    """Across the kinks of the benchmark scenario (test_the_gradient_scenario_crosses_kinks)."""
    theta, jac = reverse_jacobian
    assert np.isfinite(jac).all()
    for j, name in enumerate(NAMES):
        h = 1e-6 * abs(theta[j])
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        fd = (_core_tendon_force(tp) - _core_tendon_force(tm)) / (2 * h)
        scale = np.max(np.abs(fd))
        assert np.max(np.abs(jac[:, j] - fd)) <= 1e-5 * scale, (name, jac[:, j], fd)


def _kinks_crossed(r, p):
    """How often the Rust solution crosses the kinks of the inverse force-velocity (the fiber velocity
    changes sign: F^CE - Fa) and of the tendon's toe: the scenario must cross kinks to test them."""
    v = np.sign(r.fiber_velocity[1:])
    toe = np.sign(r.tendon_strain - 0.609 * p.fmax_tendon_strain)
    return int(np.sum(v[1:] != v[:-1])), int(np.sum(toe[1:] != toe[:-1]))


def test_the_gradient_scenario_crosses_kinks():
    p, exc, mtu = scenario("opensim2")
    r = thelen.simulate(p, T_OUT, exc, mtu, rtol=1e-12)
    velocity_sign_changes, toe_crossings = _kinks_crossed(r, p)
    assert velocity_sign_changes >= 3 and toe_crossings >= 2  # as sampled at the output times
    assert int(np.sum(r.stats["n_events"])) >= 5  # the kinks the core located as events


def _tendon_force_of(formulation, theta, mode, rtol=1e-10):
    """The tendon force at PICK of the benchmark scenario (either formulation) as a function of
    three parameters, the initial state and knot values of both inputs."""
    cls = tj.MuscleParams if formulation == "opensim2" else tj.MuscleParams4
    p = cls(**{**SOLEUS, **dict(zip(FIELDS, theta[:3]))})
    levels = jnp.asarray(LEVELS).at[4].set(theta[5])
    exc = tj.signal.Signal("steps", jnp.asarray(BREAKS), jnp.concatenate([levels[:1], levels]))
    mtu = tj.signal.Signal("cubic", jnp.asarray(KNOTS), jnp.asarray(LMT_K).at[5].set(theta[6]))
    r = tj.simulate(p, T_OUT, exc, mtu, theta[3], theta[4], rtol=rtol, mode=mode, outputs=["tendon_force"], on_failure="return")
    return r.tendon_force[PICK]


@pytest.mark.parametrize("formulation", ["opensim2", "opensim4"])
def test_forward_mode_equals_reverse_mode_across_kinks(formulation):
    """jvp (diffrax ForwardMode) against vjp (recursive checkpointing), to 1e-9, on the benchmark
    scenario, which crosses the model's kinks (test_the_gradient_scenario_crosses_kinks): every kink
    is a step end (thelen.jax.kinks), so both differentiate the same smooth pieces of the discrete
    solution; reverse mode keeps a checkpoint at every step (simulate's ``checkpoints``), so it
    replays exactly the forward pass's steps. (Measured: 2e-10 at worst.)"""
    p, exc, mtu = scenario(formulation)
    theta = jnp.asarray(_theta0(p, exc, mtu))
    jac = np.asarray(jax.jit(jax.jacrev(lambda x: _tendon_force_of(formulation, x, "reverse")))(theta))
    assert np.isfinite(jac).all()
    direction = jnp.linspace(1.0, 2.0, theta.size) * jnp.abs(theta) * 1e-2
    _, jvp = jax.jit(lambda x, v: jax.jvp(lambda y: _tendon_force_of(formulation, y, "forward"), (x,), (v,)))(theta, direction)
    # relative to the size of the terms summed (a directional derivative can cancel to a small value)
    size = np.abs(jac) @ np.abs(np.asarray(direction))
    assert np.all(np.abs(np.asarray(jvp) - jac @ np.asarray(direction)) <= 1e-9 * size), (np.asarray(jvp), jac @ np.asarray(direction))
    # and column by column (jacfwd), each to 1e-9 of its largest entry
    jf = np.asarray(jax.jit(jax.jacfwd(lambda x: _tendon_force_of(formulation, x, "forward")))(theta))
    assert np.all(np.max(np.abs(jf - jac), axis=0) <= 1e-9 * np.max(np.abs(jac), axis=0)), np.max(np.abs(jf - jac), axis=0)


def test_gradients_under_vmap_and_jit_both_modes():
    """A batch of two muscles, vmapped and jitted: reverse-mode gradients (grad of a sum) and
    forward-mode Jacobians are finite and agree (each muscle keeps its own steps and kinks)."""
    p, exc, mtu = scenario("opensim2")
    base = jnp.asarray(_theta0(p, exc, mtu))
    thetas = jnp.stack([base, base.at[0].multiply(1.05)])

    def loss(x, mode):
        return jnp.sum(_tendon_force_of("opensim2", x, mode, rtol=1e-8))

    g_rev = np.asarray(jax.jit(jax.vmap(jax.grad(lambda x: loss(x, "reverse"))))(thetas))
    g_fwd = np.asarray(jax.jit(jax.vmap(jax.jacfwd(lambda x: loss(x, "forward"))))(thetas))
    assert np.isfinite(g_rev).all() and np.isfinite(g_fwd).all()
    # at rtol 1e-8 (here) the two modes agree to ~4e-9, at 1e-10 to 1e-9 (the test above)
    assert np.all(np.abs(g_fwd - g_rev) <= 1e-7 * np.max(np.abs(g_rev), axis=1, keepdims=True))
    assert not np.allclose(g_rev[0], g_rev[1])  # two muscles, two answers
