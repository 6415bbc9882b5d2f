"""thelen.jax at one instant: evaluate, derivatives and equilibrium_fiber_length of both
formulations against the Rust core, and gradients that are never NaN in the valid domain,
breakpoints included.

The exactness design is the core's (tests/test_core_vs_reference.py,
tests/test_opensim4_core.py): random muscles and states that reach every branch
(tests/states.py, tests/opensim4_harness.py), every output within 1e-12 relative
with the natural-scale floors. One addition, for opensim2's two extrapolated
rows of the inverse force-velocity: see ``jax_support.extrapolation_rounding``.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from jax_support import extrapolation_rounding, float64, jax, jnp  # noqa: F401 (float64: autouse)

import thelen
import thelen.jax as tj
import opensim4_harness as H4
from states import random_params, random_states, scales

RTOL = 1e-12
N = 20_000
FLAGS = ("at_minimum_length", "fiber_clamped")


@pytest.fixture(scope="module")
def case2():
    rng = np.random.default_rng(20031)
    params = random_params(rng, N)
    a, lm, lmt, u, vmt = random_states(rng, params)
    return params, a, lm, lmt, u, vmt


@pytest.fixture(scope="module")
def case4():
    rng = np.random.default_rng(8)
    raw = H4.random_params4(rng, 4000)
    a, lm, lmt, u, vmt = H4.random_states4(rng, raw, 4000)
    params = thelen.MuscleParams4(**raw)
    ok = thelen.reference_opensim4.evaluate(raw, a, lm, lmt, excitation=u, mtu_speed=vmt)["tendon_length"] >= 0
    return raw, params, a[ok], lm[ok], lmt[ok], u[ok], vmt[ok], ok


def _assert_close(got, want, floor, extra=0.0, what=""):
    g, w = np.asarray(got), np.asarray(want)
    fin = np.isfinite(w)
    assert np.array_equal(fin, np.isfinite(g)), f"{what}: finite in one implementation only"
    g0, w0 = np.where(fin, g, 0.0), np.where(fin, w, 0.0)
    tol = RTOL * np.maximum(np.abs(w0), np.broadcast_to(floor, w.shape)) + np.where(fin, extra, 0.0)
    err = np.abs(g0 - w0)
    i = int(np.argmax(err - tol))
    assert (err <= tol).all(), f"{what}: jax {g.flat[i]!r} vs core {w.flat[i]!r} at {i}"


def test_import_thelen_does_not_import_jax():
    code = "import sys, thelen; thelen.simulate; assert 'jax' not in sys.modules and 'diffrax' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_without_jax_one_line_error():
    code = (
        "import sys; sys.modules['jax'] = None\n"
        "try:\n    import thelen.jax\nexcept ImportError as e:\n    print(e)\nelse:\n    raise SystemExit('imported')"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert out.strip() == "thelen.jax needs the jax extra: pip install thelen[jax]"


def test_float64_is_required_not_switched_on():
    with jax.enable_x64(False):
        with pytest.raises(tj.Float64Error, match="jax_enable_x64"):
            tj.evaluate(thelen.MuscleParams(), 0.5, 0.1, 0.3)
        assert not jax.config.jax_enable_x64


def test_outputs_are_the_cores():
    assert tj.OUTPUTS == thelen.OUTPUTS
    assert tj.OUTPUTS_OPENSIM4 == thelen.OUTPUTS_OPENSIM4
    assert tj.MuscleParams._fields == thelen.FIELDS and tj.MuscleParams4._fields == thelen.FIELDS_OPENSIM4


def test_params_convert_both_ways():
    p = thelen.MuscleParams(optimal_fiber_length=[0.05, 0.07], tendon_slack_length=0.3)
    q = tj.as_jax(p)
    assert q.optimal_fiber_length.dtype == jnp.float64 and q.tendon_slack_length.shape == (2,)
    assert q.to_numpy() == p
    assert tj.as_jax(thelen.MuscleParams4()).to_numpy() == thelen.MuscleParams4()
    assert len(jax.tree_util.tree_leaves(q)) == len(thelen.FIELDS)
    with pytest.raises(ValueError, match="flen"):
        q._replace(flen=jnp.ones(2)).to_numpy()


def test_opensim2_evaluate_equals_core(case2):
    """Every output within 1e-12 of its natural scale (the core's design), where F^CE is the
    input of force_velocity and of the velocities its natural-scale error is carried through:
    force_velocity = F^CE / Fa gets the floor 1 / Fa (F^CE's floor is F0), the normalized
    velocity the floor |dv/dF^CE| (from jax.jvp), plus the extrapolations' rounding (jax_support)."""
    params, a, lm, lmt, u, vmt = case2
    core = thelen.evaluate(params, a, lm, lmt, excitation=u, mtu_speed=vmt)
    pj = tj.as_jax(params)
    got = jax.jit(tj.opensim2.evaluate)(pj, a, lm, lmt, u, vmt)
    assert tuple(got) == thelen.OUTPUTS
    sc = scales(params, core.as_dict())
    rounding = extrapolation_rounding(params, core.as_dict(), a)
    fa = np.maximum(a, 1e-6) * core["active_force_length"]
    fce = np.nan_to_num(core["contractile_force"] / params.max_isometric_force)
    fvi = lambda f: tj.opensim2.force_velocity_inverse(f, a, core["active_force_length"], pj.af, pj.flen, pj.damping)  # noqa: E731
    _, dv_df = jax.jvp(fvi, (jnp.asarray(fce),), (jnp.ones_like(fce),))
    dv_df = np.abs(np.asarray(dv_df))
    sc["force_velocity"] = np.maximum(1.0, 1.0 / fa)
    sc["norm_fiber_velocity"] = np.maximum(1.0, dv_df)
    sc["fiber_velocity"] = core["max_contraction_velocity"] * np.maximum(1.0, dv_df)
    for k in thelen.OUTPUTS:
        extra = {"norm_fiber_velocity": rounding, "fiber_velocity": rounding * core["max_contraction_velocity"]}.get(k, 0.0)
        _assert_close(got[k], core[k], sc[k], extra, k)
    # the public function checks concrete input and gives the same numbers
    pub = tj.evaluate(params[:50], a[:50], lm[:50], lmt[:50], excitation=u[:50], mtu_speed=vmt[:50])
    for k in thelen.OUTPUTS:
        extra = {"norm_fiber_velocity": rounding, "fiber_velocity": rounding * core["max_contraction_velocity"]}.get(k, np.zeros(1))
        _assert_close(pub[k], got[k][:50], sc[k][:50] if np.ndim(sc[k]) else sc[k], extra=np.broadcast_to(extra, a.shape)[:50], what=k)


def test_opensim2_derivatives_equal_evaluate(case2):
    params, a, lm, lmt, u, vmt = case2
    p = tj.as_jax(params)
    da, dl = tj.opensim2.derivatives(p, u, a, lm, lmt, vmt)  # op by op: the same operations
    out = tj.opensim2.evaluate(p, a, lm, lmt, u, vmt)
    np.testing.assert_array_equal(np.asarray(da), np.asarray(out["activation_rate"]))
    np.testing.assert_array_equal(np.asarray(dl), np.asarray(out["fiber_velocity"]))


def test_opensim4_evaluate_equals_core(case4):
    raw, params, a, lm, lmt, u, vmt, ok = case4
    core = thelen.evaluate(params[ok], a, lm, lmt, excitation=u, mtu_speed=vmt)
    got = jax.jit(tj.opensim4.evaluate)(tj.as_jax(params[ok]), a, lm, lmt, u, vmt)
    assert tuple(got) == thelen.OUTPUTS_OPENSIM4
    floors = H4.natural_scales({k: v[ok] for k, v in raw.items()}, vmt)
    # the stiffnesses jump at tendon strain 0 (the toe's slope at 0+ is not 0): a state on the
    # jump itself (random_states4 puts 3% there) may be rounded to either side; compared elsewhere
    on_jump = np.abs(core["tendon_strain"]) < 1e-14
    for k in thelen.OUTPUTS_OPENSIM4:
        if k in FLAGS:
            np.testing.assert_array_equal(np.asarray(got[k]), core[k], err_msg=k)
        elif k in ("tendon_stiffness", "muscle_stiffness"):
            _assert_close(np.asarray(got[k])[~on_jump], core[k][~on_jump], np.broadcast_to(floors[k], on_jump.shape)[~on_jump], 0.0, k)
        else:
            _assert_close(got[k], core[k], floors[k], 0.0, k)
    da, dl = tj.derivatives(params[ok][:20], u[:20], a[:20], lm[:20], lmt[:20], vmt[:20])
    eager = tj.opensim4.evaluate(tj.as_jax(params[ok][:20]), a[:20], lm[:20], lmt[:20], u[:20], vmt[:20])
    np.testing.assert_array_equal(np.asarray(da), np.asarray(eager["activation_rate"]))
    np.testing.assert_array_equal(np.asarray(dl), np.asarray(eager["fiber_velocity"]))


def test_concrete_bad_input_is_refused_like_the_core():
    with pytest.raises(ValueError, match="fiber_length"):
        tj.evaluate(thelen.MuscleParams(), 0.5, -0.1, 0.3)
    with pytest.raises(ValueError, match="activation"):
        tj.derivatives(thelen.MuscleParams(), 0.5, float("nan"), 0.1, 0.3)
    with pytest.raises(TypeError, match="params"):
        tj.evaluate("soleus", 0.5, 0.1, 0.3)


# ---------------------------------------------------------------------------
# gradients: every output with respect to every parameter and state, per element
# ---------------------------------------------------------------------------
def _assert_no_nan_gradient(module, params, a, lm, lmt, u, vmt, names, valid):
    """Every partial derivative of every output by every parameter and state is finite wherever the
    output is: one forward pass with a tangent of ones on every input (a NaN or inf partial of any
    output makes that output's tangent non-finite) and one reverse pass with a cotangent of ones on
    every output, where all outputs are finite (a zero cotangent times an infinite partial of a
    non-finite output would be NaN by construction, not a NaN gradient of the model)."""
    n = np.shape(a)[0]
    cls = type(params)
    cols = [jnp.broadcast_to(jnp.asarray(v, dtype=jnp.float64), (n,)) for v in params] + [jnp.asarray(x, dtype=jnp.float64) for x in (a, lm, lmt, u, vmt)]
    x = jnp.stack(cols, axis=1)  # (n, fields + 5); every row is one state
    nf = len(cls._fields)

    def f(x):
        p = cls(*(x[:, i] for i in range(nf)))
        out = module.evaluate(p, x[:, nf], x[:, nf + 1], x[:, nf + 2], x[:, nf + 3], x[:, nf + 4])
        return jnp.stack([out[k] for k in module.OUTPUTS], axis=1)  # (n, outputs)

    vals, tangent = jax.jit(lambda x: jax.jvp(f, (x,), (jnp.ones_like(x),)))(x)
    vals, tangent = np.asarray(vals), np.asarray(tangent)
    all_finite = np.isfinite(vals).all(axis=1)
    seed = jnp.asarray(np.where(all_finite[:, None], 1.0, 0.0) * np.ones_like(vals))
    cot = np.asarray(jax.jit(lambda x, s: jax.vjp(f, x)[1](s)[0])(x, seed))  # (n, inputs)
    bad = valid & all_finite & ~np.isfinite(cot).all(axis=1)
    assert not bad.any(), f"reverse mode: non-finite gradient at {int(bad.sum())} states, first {int(np.argmax(bad))}"
    inputs = list(cls._fields) + ["activation", "fiber_length", "mtu_length", "excitation", "mtu_speed"]
    for j, k in enumerate(module.OUTPUTS):
        if k not in names:
            continue
        bad = valid & np.isfinite(vals[:, j]) & ~np.isfinite(tangent[:, j])
        assert not bad.any(), f"forward mode: d {k} / d (one of {inputs}) non-finite at {int(bad.sum())} states, first {int(np.argmax(bad))}"


def test_opensim2_gradients_finite_on_random_states(case2):
    params, a, lm, lmt, u, vmt = case2
    n = 1000
    p = tj.as_jax(params[:n])
    core = thelen.evaluate(params[:n], a[:n], lm[:n], lmt[:n])
    valid = core["cos_pennation"] > 0  # alpha = pi/2 is the model's singular edge (F^CE undefined)
    _assert_no_nan_gradient(tj.opensim2, p, a[:n], lm[:n], lmt[:n], u[:n], vmt[:n], thelen.OUTPUTS, valid)


def test_opensim4_gradients_finite_on_random_states(case4):
    raw, params, a, lm, lmt, u, vmt, ok = case4
    n = 2000
    p = tj.as_jax(params[ok][:n])
    valid = np.ones(n, dtype=bool)
    _assert_no_nan_gradient(tj.opensim4, p, a[:n], lm[:n], lmt[:n], u[:n], vmt[:n], thelen.OUTPUTS_OPENSIM4, valid)


def _curve_gradient_finite(f, *args):
    vals = jax.grad(lambda *x: f(*x), argnums=tuple(range(len(args))))(*(jnp.float64(x) for x in args))
    assert all(np.isfinite(float(v)) for v in vals), (f.__name__, args, vals)


def test_opensim2_gradients_finite_at_every_breakpoint():
    m = tj.opensim2
    e0t = 0.033
    for e in (0.0, 0.609 * e0t, -0.01, 1.0):  # slack edge, end of the toe, slack, a very long tendon
        _curve_gradient_finite(m.tendon_force_length, e, e0t)
    for x in (1.6, 0.5, 30.0):  # 1 + eps0M (the passive kink), and far on either side
        _curve_gradient_finite(m.passive_force_length, x, 0.6, 4.0)
    a, fl, af, flen, d = 0.4, 0.8, 0.3, 1.8, 0.05
    fa = a * fl
    for fce in (0.0, fa, 0.95 * fa * flen, -0.3, 2.0, fa * flen):  # the three kinks, both lines, the pole of row 2
        _curve_gradient_finite(m.force_velocity_inverse, fce, a, fl, af, flen, d)
        _curve_gradient_finite(m.force_velocity_inverse, fce, a, fl, af, flen, 0.0)  # no damping
    for a in (0.0, 1e-6, 1.0):  # the activation floor, Vmax's switch
        _curve_gradient_finite(m.force_velocity_inverse, 0.1, a, fl, af, flen, d)
        _curve_gradient_finite(m.max_contraction_velocity, a, 0.1, 10.0, 5.0)
    _curve_gradient_finite(m.activation_rate, 0.3, 0.3, 0.01, 0.04)  # u = a
    for lm in (0.1, 0.05):  # unpennated (x = 0) and pennated
        _curve_gradient_finite(lambda lm, l0, a0: m.pennation(lm, l0, a0)[1], lm, 0.1, 0.0)
        _curve_gradient_finite(lambda lm, l0, a0: m.pennation(lm, l0, a0)[0], lm, 0.1, 0.3)
    # through evaluate: a state exactly at slack strain 0 and the passive kink, unpennated
    p = tj.MuscleParams(pennation_angle_at_optimal=0.0)
    lm = (1.0 + 0.6) * 0.1
    _assert_no_nan_gradient(m, p, jnp.array([0.0, 1.0, 0.5]), jnp.full(3, lm), jnp.full(3, lm + 0.2), jnp.array([0.0, 1.0, 0.5]),
                            jnp.zeros(3), thelen.OUTPUTS, np.ones(3, bool))


def test_opensim4_gradients_finite_at_every_breakpoint():
    m = tj.opensim4
    e0 = 0.04
    for e in (0.0, float(m.tendon_toe_strain(e0)), -0.01, 2.0):
        _curve_gradient_finite(m.tendon_force_length, e, e0)
        _curve_gradient_finite(m.tendon_force_length_slope, e, e0)
        _curve_gradient_finite(lambda e, e0: m.tendon_potential_energy(e, e0, 1000.0, 0.2), e, e0)
    for x in (1.0, 0.5, 2.5):
        _curve_gradient_finite(m.passive_force_length, x, 0.6, 5.0)
        _curve_gradient_finite(lambda x: m.fiber_potential_energy(x, 0.6, 5.0, 1000.0, 0.1), x)
    a, fal, af, flen, th = 0.4, 0.8, 0.25, 1.4, 0.95
    afl = a * fal
    for f in (0.0, afl, th * afl * flen, -0.2, 2.0, afl * flen):
        _curve_gradient_finite(m.fiber_velocity_from_force, f, a, fal, af, flen, th)
    for act in (0.01, 1.0, -0.5, 1.5):  # the activation clamp's edges and beyond
        _curve_gradient_finite(m.clamp_activation, act, 0.01)
        _curve_gradient_finite(m.activation_rate, 0.3, act, 0.015, 0.05, 0.01)
    _curve_gradient_finite(m.activation_rate, 0.3, 0.3, 0.015, 0.05, 0.01)  # u = a_bar
    # through evaluate: the fiber exactly at l_min (clamped and not), phi_max, slack tendon
    p = tj.MuscleParams4(pennation_angle_at_optimal=0.3)
    lmin = float(m.minimum_fiber_length(p.optimal_fiber_length, p.pennation_angle_at_optimal, p.maximum_pennation_angle))
    lm = jnp.array([lmin, lmin, 0.5 * lmin, 0.1])
    lmt = jnp.array([0.2 + lmin * 0.1, 0.3, 0.19, 0.3])
    _assert_no_nan_gradient(m, p, jnp.array([0.01, 1.0, 0.5, 0.3]), lm, lmt, jnp.array([0.01, 1.0, 0.2, 0.3]),
                            jnp.array([-0.1, 0.1, 0.0, 0.0]), thelen.OUTPUTS_OPENSIM4, np.ones(4, bool))


def test_gradients_match_finite_differences_of_the_core(case2):
    """A few smooth states: jax.jacfwd of tendon_force and fiber_velocity vs central differences of the core."""
    params, a, lm, lmt, u, vmt = case2
    core = thelen.evaluate(params, a, lm, lmt)
    fce = core["contractile_force"] / params.max_isometric_force
    fa = np.maximum(a, 1e-6) * core["active_force_length"]
    inside = (fce > 0.05 * fa) & (fce < 0.9 * fa) & (core["tendon_strain"] > 0.04) & (a > 0.05) & (a < 0.95)
    idx = np.flatnonzero(inside)[:8]
    for i in idx:
        pi = params[int(i)]

        def f(lm_, pi=pi, i=i):
            return tj.opensim2.evaluate(tj.as_jax(pi), a[i], lm_, lmt[i])["fiber_velocity"]

        g = float(jax.grad(f)(jnp.float64(lm[i])))
        h = 1e-7 * lm[i]  # high curvature: F^CE is a difference of two large forces
        fd = (thelen.evaluate(pi, a[i], lm[i] + h, lmt[i]).fiber_velocity - thelen.evaluate(pi, a[i], lm[i] - h, lmt[i]).fiber_velocity) / (2 * h)
        assert abs(g - fd) <= 1e-5 * abs(fd), (i, g, fd)


# ---------------------------------------------------------------------------
# equilibrium_fiber_length
# ---------------------------------------------------------------------------
def _equilibrium_states(rng, params, n):
    l0, lts = params.optimal_fiber_length, params.tendon_slack_length
    a = rng.uniform(0.0, 1.0, n)
    lmt = lts * rng.uniform(1.0, 1.08, n) + l0 * rng.uniform(0.5, 1.5, n)
    return a, lmt


@pytest.mark.parametrize("formulation", ["opensim2", "opensim4"])
def test_equilibrium_equals_core(formulation):
    rng = np.random.default_rng(5)
    n = 3000
    if formulation == "opensim2":
        params = random_params(rng, n)
    else:
        params = thelen.MuscleParams4(**H4.random_params4(rng, n))
    a, lmt = _equilibrium_states(rng, params, n)
    core = thelen.equilibrium_fiber_length(params, a, lmt)
    got = np.asarray(jax.jit(tj.equilibrium.equilibrium_fiber_length)(tj.as_jax(params), a, lmt))
    rel = np.abs(got - core) / core
    assert rel.max() <= 1e-12, (rel.max(), int(np.argmax(rel)))
    pub = tj.equilibrium_fiber_length(params[:10], a[:10], lmt[:10])
    np.testing.assert_array_equal(np.asarray(pub), got[:10])


@pytest.mark.parametrize("formulation", ["opensim2", "opensim4"])
def test_equilibrium_gradient_equals_finite_differences(formulation):
    rng = np.random.default_rng(6)
    n = 6
    params = random_params(rng, n) if formulation == "opensim2" else thelen.MuscleParams4(**H4.random_params4(rng, n))
    a, lmt = _equilibrium_states(rng, params, n)
    fields = ("optimal_fiber_length", "tendon_slack_length", "fmax_tendon_strain", "max_isometric_force")
    for i in range(n):
        pi = params[i]
        pj = tj.as_jax(pi)

        def f(pj, a, lmt):
            return tj.equilibrium.equilibrium_fiber_length(pj, a, lmt)

        gp, ga, gl = jax.grad(f, argnums=(0, 1, 2))(pj, jnp.float64(a[i]), jnp.float64(lmt[i]))
        for name, g in [("activation", ga), ("mtu_length", gl)] + [(k, getattr(gp, k)) for k in fields]:
            if name == "activation":
                h = 1e-6
                fd = (thelen.equilibrium_fiber_length(pi, a[i] + h, lmt[i]) - thelen.equilibrium_fiber_length(pi, a[i] - h, lmt[i])) / (2 * h)
            elif name == "mtu_length":
                h = 1e-7 * lmt[i]
                fd = (thelen.equilibrium_fiber_length(pi, a[i], lmt[i] + h) - thelen.equilibrium_fiber_length(pi, a[i], lmt[i] - h)) / (2 * h)
            else:
                v = getattr(pi, name)
                h = 1e-6 * v
                fd = (thelen.equilibrium_fiber_length(pi.replace(**{name: v + h}), a[i], lmt[i])
                      - thelen.equilibrium_fiber_length(pi.replace(**{name: v - h}), a[i], lmt[i])) / (2 * h)
            assert abs(float(g) - float(fd)) <= 1e-5 * max(abs(float(fd)), 1e-8), (formulation, i, name, float(g), float(fd))
