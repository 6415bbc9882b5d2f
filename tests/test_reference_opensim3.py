"""``thelen.reference_opensim3`` (the literal oracle of docs/opensim3.md) against the Rust core's
``"opensim3"`` and ``"opensim3.0"``, and against OpenSim 4.6 where 3.x and 4.x agree.

Tolerances as ``tests/test_opensim4_core.py``: every output to 1e-12 relative with the natural-scale
floors of ``opensim4_harness.natural_scales``, the 0/1 flags equal. The initialisation
(``method="opensim"``) must give the core's status and iteration count everywhere and its fiber length to
1e-12 relative (of l_o where it is l_min = 0), over cases where 3.x converges, stops at l_min, fails
after 200 iterations and takes its random step.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import thelen
from thelen import _core
from thelen import reference_opensim3 as R3
from thelen import reference_opensim4 as R4

import opensim4_harness as H4

RTOL = 1e-12
FLAGS = ("at_minimum_length", "fiber_clamped")
CLASSES = {"opensim3": thelen.MuscleParams3, "opensim3.0": thelen.MuscleParams30}
SOLEUS = dict(R4.DEFAULTS, max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
              pennation_angle_at_optimal=0.4363)
STATUS = {0: "converged", 1: "minimum_length", 2: "failed", 3: "outside_domain"}


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(33)
    params = H4.random_params4(rng, 50)
    rows = []
    for i in range(50):
        p = H4.param_set(params, i)
        a, lm, lmt, u, v = H4.random_states4(rng, p, 50)
        ok = R4.evaluate(p, a, lm, lmt, mtu_speed=v)["tendon_length"] >= 0  # the domain
        rows.append((p, a[ok], lm[ok], lmt[ok], u[ok], v[ok]))
    return rows


def _compare(got, want, p, v, what):
    floors = H4.natural_scales(p, v)
    for k in R3.OUTPUTS:
        g, w = np.asarray(got[k]), np.asarray(want[k])
        if k in FLAGS:
            assert np.array_equal(g, w), (what, k)
            continue
        fin = np.isfinite(w)
        assert np.array_equal(fin, np.isfinite(g)), (what, k)
        bound = RTOL * np.maximum(np.abs(w[fin]), np.broadcast_to(floors[k], w.shape)[fin])
        bad = np.abs(g[fin] - w[fin]) > bound
        assert not bad.any(), f"{what} {k}: got {g[fin][bad][0]!r}, want {w[fin][bad][0]!r}"


def test_names():
    assert R3.OUTPUTS == thelen.OUTPUTS_OPENSIM4 == thelen.model.OUTPUTS_OF["opensim3"] == thelen.model.OUTPUTS_OF["opensim3.0"]
    assert set(R3.RULES) == set(CLASSES) == set(R3.FORMULATIONS)
    with pytest.raises(ValueError, match="formulation must be"):
        R3.evaluate(SOLEUS, 0.5, 0.05, 0.3, formulation="opensim4")


@pytest.mark.parametrize("formulation", ["opensim3", "opensim3.0"])
def test_core_equals_reference(states, formulation):
    """thelen.evaluate and thelen.derivatives are the reference, excitations below a_min and above 1 included."""
    cls = CLASSES[formulation]
    n = below = above = 0
    for p, a, lm, lmt, u, v in states:
        want = R3.evaluate(p, a, lm, lmt, excitation=u, mtu_speed=v, formulation=formulation)
        got = thelen.evaluate(cls(**p), a, lm, lmt, excitation=u, mtu_speed=v)
        _compare(got, want, p, v, formulation)
        da, dl = thelen.derivatives(cls(**p), u, a, lm, lmt, v)
        assert np.array_equal(da, got["activation_rate"]) and np.array_equal(dl, got["fiber_velocity"])
        rda, rdl = R3.derivatives(p, u, a, lm, lmt, v, formulation=formulation)
        assert np.array_equal(rda, want["activation_rate"]) and np.array_equal(rdl, want["fiber_velocity"])
        n += a.size
        below += int((u < p["minimum_activation"]).sum())
        above += int((u > 1).sum())
    assert n >= 2000 and below >= 100 and above >= 100, (n, below, above)


def test_rule_31_is_the_4x_rule_at_the_clamped_excitation(states):
    """3.1-3.3 integrate the 4.x ODE at u_c = clamp(u, a_min, 1) (docs/opensim3.md §2): the same bits;
    every other output is opensim4's (the muscle stiffness within its guard's reach)."""
    for p, a, lm, lmt, u, v in states[:20]:
        amin = p["minimum_activation"]
        u_c = np.clip(u, amin, 1.0)
        r31 = R3.activation_rate_31(u, a, p["activation_time_constant"], p["deactivation_time_constant"], amin)
        r4 = R4.activation_rate(u_c, a, p["activation_time_constant"], p["deactivation_time_constant"], amin)
        assert np.array_equal(r31, r4)
        got = thelen.evaluate(thelen.MuscleParams3(**p), a, lm, lmt, excitation=u, mtu_speed=v)
        four = thelen.evaluate(thelen.MuscleParams4(**p), a, lm, lmt, excitation=u_c, mtu_speed=v)
        for k in R3.OUTPUTS:
            if k != "muscle_stiffness":
                assert np.array_equal(np.asarray(got[k]), np.asarray(four[k]), equal_nan=True), k
        _compare(got, four, p, v, "opensim4 at u_c")


@pytest.mark.skipif(not H4.AVAILABLE, reason="the opensim Python package (4.6) is not installed: no OpenSim to compare with")
def test_opensim3_is_opensim46_driven_by_the_clamped_excitation(states):
    """What docs/opensim3.md does not list as different equals OpenSim 4.6: "opensim3" at u is the
    4.6 wheel at clamp(u, a_min, 1), every output, to 1e-12."""
    m = None
    n = 0
    for p, a, lm, lmt, u, v in states[:15]:
        if m is None:
            m = H4.OsimMuscle4(p)
        else:
            m.set_params(p)
        u_c = np.clip(u, p["minimum_activation"], 1.0)
        want = m.evaluate_many(a, lm, lmt, u_c, v)
        got = thelen.evaluate(thelen.MuscleParams3(**p), a, lm, lmt, excitation=u, mtu_speed=v)
        _compare(got, want, p, v, "OpenSim 4.6 at u_c")
        n += a.size
    assert n >= 500


def test_rule_30():
    """3.0: a_hat = (a_bar - a_min)/(1 - a_min) against u_c = clamp(u, 0, 1); tau_d multiplied by
    (0.5 + 1.5 a_hat); the steady state a_min + (1 - a_min) u_c (0.0199 at u = 0.01)."""
    ta, td, amin = 0.015, 0.05, 0.01
    for u in (-0.3, 0.0, 0.01, 0.3, 0.77, 1.0, 1.4):
        u_c = min(max(u, 0.0), 1.0)
        a_ss = amin + (1 - amin) * u_c
        assert abs(float(R3.activation_rate_30(u, a_ss, ta, td, amin))) < 1e-13
        if a_ss < 1:
            assert R3.activation_rate_30(u, a_ss + 1e-3, ta, td, amin) < 0
        if a_ss > amin:
            assert R3.activation_rate_30(u, a_ss - 1e-3, ta, td, amin) > 0
    a = amin + (1 - amin) * 0.5  # a_hat = 0.5
    assert R3.activation_rate_30(0.0, a, ta, td, amin) == pytest.approx(-0.5 / (td * 1.25), rel=1e-14)
    assert R3.activation_rate_30(1.0, a, ta, td, amin) == pytest.approx(0.5 / (ta * 1.25), rel=1e-14)
    # 3.1-3.3 hold a_min at u = 0; 4.x falls below it
    assert R3.activation_rate_31(0.0, amin, ta, td, amin) == 0.0
    assert R4.activation_rate(0.0, amin, ta, td, amin) < 0


def test_msvc_rand():
    r = R3.MsvcRand()
    assert [r.next_value() for _ in range(5)] == [41, 18467, 6334, 26500, 19169]
    assert r.draws == 5 and R3.MsvcRand.RAND_MAX == 32767


def test_series_stiffness():
    assert R3.series_stiffness(3.0, 6.0) == 2.0
    assert R3.series_stiffness(0.0, 0.0) == 0.0 and R3.series_stiffness(-1.0, 1.0) == 0.0
    assert R3.series_stiffness(1e-20, 1e-20) == 5e-21  # 4.5.1+ report 0 for so small a sum
    assert float(R4._series_stiffness(1e-20, 1e-20)) == 0.0


def test_force_velocity_3x():
    """3.x's inverse is 4.x's without the clamp at 0 (negative past -g), None where it fails."""
    for a in (0.05, 0.5, 1.0):
        g = 0.25 + 0.75 * a
        for v in (-0.9 * g, -0.2, 0.0, 0.3):
            want = R4.force_velocity_inverse(a, 0.8, v, 1e-10, 100)
            assert R3.force_velocity_3x(v, a, 0.8, 0.25, 1.4, 0.95, 1e-10, 100) == want
        assert R3.force_velocity_3x(-1.3 * g, a, 0.8, 0.25, 1.4, 0.95, 1e-10, 100) < 0.0
        assert R4.force_velocity_inverse(a, 0.8, -1.3 * g, 1e-10, 100) == 0.0
    assert R3.force_velocity_3x(-0.5, 0.5, 0.8, 0.25, 1.4, 0.95, 1e-10, 1) is None


def _equilibrium_cases():
    cases = [(SOLEUS, 0.5, lmt, v) for lmt in np.linspace(0.22, 0.40, 16) for v in np.linspace(-2.0, 2.0, 16)]
    rng = np.random.default_rng(7)
    params = H4.random_params4(rng, 60)
    for i in range(60):
        p = H4.param_set(params, i)
        lmin = float(R4.minimum_fiber_length(p["optimal_fiber_length"], p["pennation_angle_at_optimal"],
                                             p["maximum_pennation_angle"]))
        lo = p["tendon_slack_length"] * 0.97 + lmin * math.cos(p["maximum_pennation_angle"])
        hi = p["tendon_slack_length"] * (1 + 2 * p["fmax_tendon_strain"]) + 1.6 * p["optimal_fiber_length"]
        vunit = p["max_contraction_velocity"] * p["optimal_fiber_length"]
        cases += [(p, a, lmt, v) for a, lmt, v in
                  zip(rng.uniform(-0.05, 1.1, 8), rng.uniform(lo, hi, 8), rng.uniform(-2, 2, 8) * vunit)]
    return cases


@pytest.fixture(scope="module")
def equilibria():
    """The cases and the reference's result for each (computed once: the reference is slow)."""
    return [(c, R3.opensim_equilibrium(*c)) for c in _equilibrium_cases()]


def _core_equilibrium(formulation, p, a, lmt, v):
    cols = [np.full(1, float(p[k])) for k in thelen.FIELDS_OPENSIM4]
    out, status, iterations = _core.equilibrium_opensim(formulation, cols, np.full(1, float(a)), np.full(1, float(lmt)),
                                                        np.full(1, float(v)), 1, None)
    return float(out[0]), STATUS[int(status[0])], int(iterations[0])


def test_opensim_equilibrium_equals_reference(equilibria):
    """3.x's initialisation (the same for 3.0 and 3.1-3.3): the core's status, iteration count and
    fiber length are the reference's, where 3.x converges, stops at l_min, fails (l_opt) and jumps at random."""
    counts: dict[str, int] = {}
    random = 0
    for (p, a, lmt, v), want in equilibria:
        scale = max(want["fiber_length"], p["optimal_fiber_length"])
        for f in ("opensim3", "opensim3.0"):
            lm, status, it = _core_equilibrium(f, p, a, lmt, v)
            if status == "outside_domain":  # 3.x ended where evaluate refuses the state (l_min = 0 unpennated, ...)
                assert want["status"] in ("minimum_length", "failed") and it == want["iterations"] and math.isnan(lm)
                with pytest.raises(thelen.ThelenError):
                    thelen.evaluate(CLASSES[f](**p), a, want["fiber_length"], lmt)
                continue
            assert (status, it) == (want["status"], want["iterations"]), (f, p, a, lmt, v, want)
            assert abs(lm - want["fiber_length"]) <= RTOL * scale, (lm, want)
        if want["status"] == "failed":
            assert want["fiber_length"] == p["optimal_fiber_length"] and want["tendon_force"] == 0.0
            assert want["iterations"] == R3.OPENSIM3_MAX_ITERATIONS
        counts[want["status"]] = counts.get(want["status"], 0) + 1
        random += want["random_steps"] > 0
    assert counts["converged"] >= 300 and counts["minimum_length"] >= 30 and counts["failed"] >= 10, counts
    assert random >= 3, random


def test_public_equilibrium_warns_as_3x(equilibria):
    """thelen.equilibrium_fiber_length(method="opensim") on MuscleParams3/30: the reference's fiber
    lengths, a RuntimeWarning where 3.x stopped at l_min or failed (l_opt), and the activation clamped."""
    sweep = equilibria[:256]  # the soleus sweep
    lmt = np.array([c[2] for c, _ in sweep])
    v = np.array([c[3] for c, _ in sweep])
    want = {k: np.array([r[k] for _, r in sweep]) for k in ("fiber_length", "status")}
    for cls in CLASSES.values():
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            got = thelen.equilibrium_fiber_length(cls(**SOLEUS), 0.5, lmt, v, method="opensim")
        assert np.all(np.abs(got - want["fiber_length"]) <= RTOL * want["fiber_length"])
        kinds = set(want["status"])
        assert "minimum_length" in kinds
        assert any("minimum fiber length" in str(x.message) for x in w)
        if "failed" in kinds:
            assert any("optimal fiber length" in str(x.message) for x in w)
    # a failing state alone: the optimal fiber length, with a warning (not an error)
    failing = [c for c, r in equilibria if r["status"] == "failed"][0]
    p, a, lm_t, sp = failing
    with pytest.warns(RuntimeWarning, match="optimal fiber length"):
        got = thelen.equilibrium_fiber_length(thelen.MuscleParams3(**p), a, lm_t, sp, method="opensim")
    assert float(got) == p["optimal_fiber_length"]
    # the activation is used clamped to [a_min, 1]
    lo = thelen.equilibrium_fiber_length(thelen.MuscleParams30(**SOLEUS), -0.3, 0.3, method="opensim")
    at = thelen.equilibrium_fiber_length(thelen.MuscleParams30(**SOLEUS), 0.01, 0.3, method="opensim")
    assert float(lo) == float(at) == R3.opensim_equilibrium(SOLEUS, -0.3, 0.3)["fiber_length"]
