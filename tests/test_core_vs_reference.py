"""The Rust core against the literal NumPy reference, on random states
covering every branch of every curve, and at the edges."""

from __future__ import annotations

import numpy as np
import pytest

import thelen
from thelen import reference
from states import random_params, random_states, scales

N = 120_000
RTOL = 1e-13
FLOOR = 1e-13  # relative to each quantity's natural scale


def assert_match(core: dict, ref: dict, params, rtol=RTOL, floor=FLOOR):
    sc = scales(params, ref)
    for k, r in ref.items():
        c = np.asarray(core[k])
        r = np.asarray(r)
        both_nan = np.isnan(c) & np.isnan(r)
        assert not (np.isnan(c) ^ np.isnan(r)).any(), f"{k}: NaN in one implementation only"
        tol = rtol * np.maximum(np.where(both_nan, 0.0, np.abs(r)), floor / rtol * np.broadcast_to(sc[k], r.shape))
        err = np.where(both_nan, 0.0, np.abs(c - r))
        worst = int(np.argmax(err - tol))
        assert (err <= tol).all(), f"{k}: core {c.flat[worst]!r} vs reference {r.flat[worst]!r} at {worst}"


@pytest.fixture(scope="module")
def random_case():
    rng = np.random.default_rng(20031)
    params = random_params(rng, N)
    a, lm, lmt, u, vmt = random_states(rng, params)
    ref = reference.evaluate(params, a, lm, lmt, excitation=u, mtu_speed=vmt)
    keep = ref["tendon_length"] >= 0  # the core rejects a negative tendon length
    return params, a, lm, lmt, u, vmt, ref, keep


def test_random_states_every_quantity(random_case):
    params, a, lm, lmt, u, vmt, ref, keep = random_case
    assert keep.all()
    core = thelen.evaluate(params, a, lm, lmt, excitation=u, mtu_speed=vmt)
    assert_match(core, ref, params)


def test_random_states_cover_every_branch(random_case):
    params, a, lm, lmt, u, vmt, ref, keep = random_case
    fce = ref["contractile_force"] / params.max_isometric_force
    fa = np.maximum(a, 1e-6) * ref["active_force_length"]
    e = ref["tendon_strain"]
    e_toe = 0.609 * params.fmax_tendon_strain
    x = ref["norm_fiber_length"]
    branches = {
        "fv: Fce < 0": fce < 0,
        "fv: 0 <= Fce < Fa": (fce >= 0) & (fce < fa),
        "fv: Fa <= Fce < 0.95 Fa Flen": (fce >= fa) & (fce < 0.95 * fa * params.flen),
        "fv: Fce >= 0.95 Fa Flen": fce >= 0.95 * fa * params.flen,
        "fv: singular pennation": np.isnan(fce),
        "tendon: slack": e <= 0,
        "tendon: toe": (e > 0) & (e <= e_toe),
        "tendon: linear": e > e_toe,
        "passive: exponential": x <= 1 + params.fmax_muscle_strain,
        "passive: linear": x > 1 + params.fmax_muscle_strain,
        "activation: rising": u >= a,
        "activation: falling": u < a,
        "activation: below floor": a < 1e-6,
        "vmax: a >= 1": a >= 1,
        "pennation: zero": params.pennation_angle_at_optimal == 0,
    }
    for name, mask in branches.items():
        assert mask.sum() >= 50, f"{name}: only {mask.sum()} states"


def test_derivatives_equal_evaluate(random_case):
    params, a, lm, lmt, u, vmt, ref, keep = random_case
    da, dl = thelen.derivatives(params, u, a, lm, lmt, vmt)
    rda, rdl = reference.derivatives(params, u, a, lm, lmt, vmt)
    assert_match({"activation_rate": da, "fiber_velocity": dl}, {"activation_rate": rda, "fiber_velocity": rdl}, params)


def test_thread_count_does_not_change_results(random_case):
    params, a, lm, lmt, u, vmt, ref, keep = random_case
    one = thelen.derivatives(params, u, a, lm, lmt, vmt, threads=1)
    two = thelen.derivatives(params, u, a, lm, lmt, vmt, threads=2)
    assert np.array_equal(one[1], two[1]) and np.array_equal(one[0], two[0])


def _edge_states(p: thelen.MuscleParams):
    """States on every breakpoint: activation 0 and 1, each curve's switch, pi/2."""
    l0, lts = p.optimal_fiber_length, p.tendon_slack_length
    w = l0 * np.sin(p.pennation_angle_at_optimal)
    rows = []
    for a in (0.0, 1e-6, 0.5, 1.0):
        for x in (w / l0, w / l0 * (1 + 1e-15), 0.5, 1.0, 1.0 + p.fmax_muscle_strain, 1.7):
            lm = x * l0
            if lm == 0.0:
                continue
            cos_a = np.sqrt(max(0.0, 1 - (w / lm) ** 2)) if lm > w else 0.0
            for e in (-0.01, 0.0, 0.609 * p.fmax_tendon_strain, 0.05):
                rows.append((a, lm, lts * (1 + e) + lm * cos_a))
    a, lm, lmt = (np.array(c) for c in zip(*rows))
    return a, lm, lmt


@pytest.mark.parametrize("alpha0", [0.0, 0.3])
def test_edges(alpha0):
    p = thelen.MuscleParams(max_isometric_force=1500.0, optimal_fiber_length=0.08, tendon_slack_length=0.3, pennation_angle_at_optimal=alpha0)
    a, lm, lmt = _edge_states(p)
    for u in (0.0, 1.0):
        for vmt in (0.0, -0.2, 0.3):
            ref = reference.evaluate(p, a, lm, lmt, excitation=u, mtu_speed=vmt)
            core = thelen.evaluate(p, a, lm, lmt, excitation=u, mtu_speed=vmt)
            assert_match(core, ref, p)


def test_inverse_force_velocity_on_its_breakpoints():
    a = np.linspace(0.0, 1.0, 101)
    fl = 0.8
    fa = np.maximum(a, 1e-6) * fl
    for f in (np.zeros_like(a), fa, 0.95 * fa * 1.8, -0.1 * np.ones_like(a), 2.0 * fa):
        core = thelen.curves.force_velocity_inverse(f, a, fl)
        ref = reference.force_velocity_inverse(f, a, fl)
        np.testing.assert_allclose(core, ref, rtol=1e-13, atol=1e-13)


def test_singular_pennation_rule():
    p = thelen.MuscleParams(optimal_fiber_length=0.1, tendon_slack_length=0.2, pennation_angle_at_optimal=0.4)
    w = 0.1 * np.sin(0.4)
    # fiber shorter than the width: alpha = pi/2, taut tendon -> follows the MTU speed
    e = thelen.evaluate(p, 0.5, 0.9 * w, 0.2 * 1.02, excitation=0.5, mtu_speed=-0.25)
    assert float(e.pennation_angle) == pytest.approx(np.pi / 2)
    assert float(e.cos_pennation) == 0.0
    assert float(e.fiber_velocity) == -0.25
    assert np.isnan(e.contractile_force) and np.isnan(e.force_velocity)
    # tendon force negligible (tendon at zero length is impossible; strain -1 + tiny)
    tiny = thelen.evaluate(p, 0.5, 0.9 * w, 1e-9, excitation=0.5, mtu_speed=-0.25)
    assert float(tiny.norm_tendon_force) < 1.5e-8
    assert float(tiny.fiber_velocity) == 0.0
