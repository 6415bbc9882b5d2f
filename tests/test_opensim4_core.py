"""The Rust core's opensim4 formulation against the literal NumPy
transcription (``thelen.reference_opensim4``, everywhere) and against
OpenSim 4.6's ``Thelen2003Muscle`` getters (where ``opensim`` installs):
every output, 1e-12 relative with the natural-scale floors of
``opensim4_harness.natural_scales``, on random states over OpenSim's whole
domain (excitations outside [0, 1], activation states below the minimum,
fibers at and below the minimum length, the fiber clamp)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import thelen
from thelen import reference_opensim4 as R

import opensim4_harness as H4

RTOL = 1e-12
FLAGS = ("at_minimum_length", "fiber_clamped")
N_MUSCLES, N_STATES = 60, 50


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(8)
    params = H4.random_params4(rng, N_MUSCLES)
    rows = []
    for i in range(N_MUSCLES):
        p = H4.param_set(params, i)
        a, lm, lmt, u, v = H4.random_states4(rng, p, N_STATES)
        rows.append((p, a, lm, lmt, u, v))
    return rows


def _core(p, a, lm, lmt, u, v):
    return thelen.evaluate(thelen.MuscleParams4(**p), a, lm, lmt, excitation=u, mtu_speed=v)


def _compare(got, want, p, v, what):
    floors = H4.natural_scales(p, v)
    for k in thelen.OUTPUTS_OPENSIM4:
        g, w = np.asarray(got[k]), np.asarray(want[k])
        if k in FLAGS:
            assert np.array_equal(g, w), (what, k)
            continue
        fin = np.isfinite(w)
        assert np.array_equal(fin, np.isfinite(g)), (what, k, g[fin != np.isfinite(g)], w[fin != np.isfinite(g)])
        bound = RTOL * np.maximum(np.abs(w[fin]), np.broadcast_to(floors[k], w.shape)[fin])
        bad = np.abs(g[fin] - w[fin]) > bound
        assert not bad.any(), f"{what} {k}: got {g[fin][bad][0]!r}, want {w[fin][bad][0]!r}"


def test_outputs_are_the_references():
    assert thelen.OUTPUTS_OPENSIM4 == R.OUTPUTS
    assert thelen.FIELDS_OPENSIM4 == R.FIELDS
    assert thelen.DEFAULTS_OPENSIM4 == R.DEFAULTS


def test_core_equals_reference(states):
    n = 0
    for p, a, lm, lmt, u, v in states:
        ok = R.evaluate(p, a, lm, lmt, excitation=u, mtu_speed=v)["tendon_length"] >= 0
        got = _core(p, a[ok], lm[ok], lmt[ok], u[ok], v[ok])
        want = R.evaluate(p, a[ok], lm[ok], lmt[ok], excitation=u[ok], mtu_speed=v[ok])
        _compare(got, want, p, v[ok], "reference")
        da, dl = thelen.derivatives(thelen.MuscleParams4(**p), u[ok], a[ok], lm[ok], lmt[ok], v[ok])
        assert np.array_equal(da, got["activation_rate"]) and np.array_equal(dl, got["fiber_velocity"])
        n += int(ok.sum())
    assert n >= 2500


@pytest.mark.skipif(not H4.AVAILABLE, reason="the opensim Python package (4.6) is not installed: no OpenSim to compare with")
def test_core_equals_opensim(states):
    m = None
    n = 0
    for p, a, lm, lmt, u, v in states[:40]:
        if m is None:
            m = H4.OsimMuscle4(p)
        else:
            m.set_params(p)
        want = m.evaluate_many(a, lm, lmt, u, v)
        ok = want["tendon_length"] >= 0
        got = _core(p, a[ok], lm[ok], lmt[ok], u[ok], v[ok])
        _compare(got, {k: np.asarray(w)[ok] for k, w in want.items()}, p, v[ok], "OpenSim")
        n += int(ok.sum())
    assert n >= 1500


def test_domain():
    """OpenSim 4.6's domain: any finite activation and excitation; a
    negative tendon length, a non-finite or non-positive fiber length are
    refused with the field named."""
    P = thelen.MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.4363)
    e = thelen.evaluate(P, -0.5, 0.01, 0.3, excitation=1.7)
    assert e.clamped_activation == 0.01 and e.at_minimum_length == 1.0
    assert e.clamped_fiber_length == pytest.approx(0.0212358950594744, rel=1e-14)
    for kw, field in [(dict(activation=np.nan), "activation"), (dict(fiber_length=0.0), "fiber_length"),
                      (dict(mtu_length=0.02), "mtu_length"), (dict(excitation=np.inf), "excitation")]:
        args = dict(activation=0.5, fiber_length=0.05, mtu_length=0.3, excitation=0.5) | kw
        with pytest.raises(ValueError, match=field):
            thelen.evaluate(P, **args)


def test_params_rules_and_no_mixing():
    with pytest.raises(ValueError, match="minimum_activation must be in"):
        thelen.MuscleParams4(minimum_activation=0.005)
    with pytest.raises(ValueError, match="fv_linear_extrap_threshold must be > 1/flen"):
        thelen.MuscleParams4(flen=1.2, fv_linear_extrap_threshold=0.8)
    with pytest.raises(ValueError, match="max_contraction_velocity instead"):
        thelen.MuscleParams4.from_dict({"vmax": 10.0})
    with pytest.raises(ValueError, match="a set of muscles is of one formulation"):
        thelen.MuscleParams4.stack([thelen.MuscleParams4(), thelen.MuscleParams()])
    assert thelen.MuscleParams4() != thelen.MuscleParams()
    assert thelen.params_class("opensim4") is thelen.MuscleParams4
    assert thelen.params_class("opensim3") is thelen.MuscleParams3 and thelen.params_class("opensim3.0") is thelen.MuscleParams30
    with pytest.raises(ValueError, match="formulation must be one of"):
        thelen.params_class("opensim5")


def _core_equilibrium(p, a, lmt, vmt):
    """The core's method='opensim' as (status, fiber_length)."""
    import warnings

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        try:
            lm = float(thelen.equilibrium_fiber_length(thelen.MuscleParams4(**p), a, lmt, vmt, method="opensim"))
        except thelen.EquilibriumError as e:
            # where OpenSim ends at a fiber length evaluate refuses (l_min = 0 of an unpennated muscle,
            # a negative tendon), thelen returns no length (docs/reliability.md)
            return ("outside_domain" if "outside the model's domain" in str(e) else "failed"), math.nan
    return ("minimum_length" if w else "converged"), lm


def _in_domain(p, a, lm, lmt):
    """Whether evaluate accepts the state (a fiber length > 0, a tendon length >= 0, every quantity finite)."""
    try:
        thelen.evaluate(thelen.MuscleParams4(**p), a, lm, lmt)
    except thelen.InputError:
        return False
    return True


def _equilibrium_cases():
    soleus = dict(R.DEFAULTS, max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                  pennation_angle_at_optimal=0.4363)
    cases = [(soleus, 0.5, lmt, v) for lmt in np.linspace(0.24, 0.40, 20) for v in np.linspace(-2.0, 2.0, 20)]
    rng = np.random.default_rng(7)
    params = H4.random_params4(rng, 20)
    for i in range(20):
        p = H4.param_set(params, i)
        lmin = float(R.minimum_fiber_length(p["optimal_fiber_length"], p["pennation_angle_at_optimal"], p["maximum_pennation_angle"]))
        lo = p["tendon_slack_length"] * 0.97 + lmin * math.cos(p["maximum_pennation_angle"])
        hi = p["tendon_slack_length"] * (1 + 2 * p["fmax_tendon_strain"]) + 1.6 * p["optimal_fiber_length"]
        vunit = p["max_contraction_velocity"] * p["optimal_fiber_length"]
        cases += [(p, a, lmt, v) for a, lmt, v in zip(rng.uniform(-0.05, 1.1, 8), rng.uniform(lo, hi, 8), rng.uniform(-1, 1, 8) * vunit)]
    return cases


def test_opensim_equilibrium_equals_reference():
    """method='opensim' is OpenSim 4.6's computeInitialFiberEquilibrium
    (reference_opensim4.equilibrium_opensim, itself checked against the
    wheel): the same status everywhere (failures included), the fiber length
    to 1e-10 where it converges, over the 400-state soleus sweep and 160
    random cases."""
    counts = {}
    for p, a, lmt, v in _equilibrium_cases():
        want = R.equilibrium_opensim(p, a, lmt, v)
        status, lm = _core_equilibrium(p, a, lmt, v)
        if status == "outside_domain":  # OpenSim's end is no state of the model: a zero fiber, or a negative tendon
            assert want["status"] != "failed" and not _in_domain(p, a, want["fiber_length"], lmt), (p, a, lmt, v, want)
            status = want["status"]
            counts["outside_domain"] = counts.get("outside_domain", 0) + 1
        assert status == want["status"], (p, a, lmt, v, status, want)
        if status != "failed" and not math.isnan(lm):
            assert abs(lm - want["fiber_length"]) <= 1e-10 * want["fiber_length"] or lm == want["fiber_length"], (lm, want)
        counts[status] = counts.get(status, 0) + 1
    assert counts.get("failed", 0) >= 3 and counts.get("minimum_length", 0) >= 10 and counts["converged"] >= 400, counts


@pytest.mark.skipif(not H4.AVAILABLE, reason="the opensim Python package (4.6) is not installed: no OpenSim to compare with")
def test_opensim_equilibrium_equals_opensim_on_the_soleus_sweep():
    cases = _equilibrium_cases()[:400]
    m = H4.OsimMuscle4(cases[0][0])
    for p, a, lmt, v in cases:
        o = m.equilibrium(a, lmt, v)
        status, lm = _core_equilibrium(p, a, lmt, v)
        assert status == o["status"], (lmt, v, status, o["status"])
        if status != "failed":
            assert abs(lm - o["fiber_length"]) <= 1e-10 * o["fiber_length"] or lm == o["fiber_length"]
