"""The mathematics of the curves: hand-computed values, continuity at every
breakpoint, monotonicity, and the inverse force-velocity against the forward
one. Each check runs on the core (thelen.curves) and the reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thelen import curves, reference

IMPLS = [pytest.param(curves, id="core"), pytest.param(reference, id="reference")]

AF, FLEN, XI = 0.3, 1.8, 0.05
V_C = 10 * (FLEN - 1) * (0.95 * FLEN - 1) / ((1 + 1 / AF) * FLEN)  # 0.7282051282051281


# --- hand-computed values, one per branch ------------------------------------
@pytest.mark.parametrize("m", IMPLS)
def test_active_force_length_values(m):
    assert m.active_force_length(1.0) == 1.0
    assert float(m.active_force_length(1.5)) == pytest.approx(0.6065306597126334, rel=1e-15)  # e^-0.5
    assert float(m.active_force_length(0.5)) == pytest.approx(0.6065306597126334, rel=1e-15)


@pytest.mark.parametrize("m", IMPLS)
def test_passive_force_length_values(m):
    assert float(m.passive_force_length(1.0)) == pytest.approx(0.01831563888873418, rel=1e-15)  # e^-4, exponential
    assert float(m.passive_force_length(1.6)) == pytest.approx(1.0, rel=1e-15)  # the switch: e^4 / e^4
    assert float(m.passive_force_length(1.7)) == pytest.approx(1 + (4 / 0.6) * 0.1, rel=1e-15)  # linear


@pytest.mark.parametrize("m", IMPLS)
def test_tendon_force_length_values(m):
    assert float(m.tendon_force_length(-0.02)) == pytest.approx(0.001 * 0.98, rel=1e-15)  # slack: floor term only
    assert float(m.tendon_force_length(0.0)) == pytest.approx(0.001, rel=1e-15)
    assert float(m.tendon_force_length(0.01)) == pytest.approx(0.06125380114823954, rel=1e-14)  # toe
    assert float(m.tendon_force_length(0.609 * 0.033)) == pytest.approx(0.333333 + 0.001 * (1 + 0.609 * 0.033), rel=1e-14)
    assert float(m.tendon_force_length(0.04)) == pytest.approx(1.3669165151515152, rel=1e-14)  # linear


@pytest.mark.parametrize("m", IMPLS)
def test_force_velocity_values(m):
    assert float(m.force_velocity(-2.0)) == pytest.approx(-1 / (1 + 1 / AF), rel=1e-15)  # v < -1
    assert float(m.force_velocity(-1.0)) == 0.0
    assert float(m.force_velocity(-0.5)) == pytest.approx(0.1875, rel=1e-15)  # -1 <= v < 0
    assert float(m.force_velocity(0.0)) == 1.0
    assert float(m.force_velocity(0.1)) == pytest.approx(1.416, rel=1e-15)  # 0 <= v < v_c
    assert float(m.force_velocity(V_C)) == pytest.approx(0.95 * FLEN, rel=1e-14)  # v >= v_c
    slope = FLEN / (20 * (FLEN - 1)) * (1 + 1 / AF) * FLEN / (10 * (FLEN - 1))
    assert float(m.force_velocity(V_C + 1.0)) == pytest.approx(0.95 * FLEN + slope, rel=1e-14)


@pytest.mark.parametrize("m", IMPLS)
def test_force_velocity_inverse_values(m):
    # a = 1, fl = 1: Fa = 1
    assert float(m.force_velocity_inverse(1.0, 1.0, 1.0)) == 0.0  # isometric
    assert float(m.force_velocity_inverse(0.0, 1.0, 1.0)) == pytest.approx(-1 / (1 + XI), rel=1e-15)
    assert float(m.force_velocity_inverse(0.5, 1.0, 1.0)) == pytest.approx(-0.5 / (1 + 0.5 / AF + XI), rel=1e-15)
    f = 1.2
    assert float(m.force_velocity_inverse(f, 1.0, 1.0)) == pytest.approx(
        (f - 1) / ((2 + 2 / AF) * (FLEN - f) / (FLEN - 1) + XI), rel=1e-15
    )
    # activation floor: a = 0 behaves as a = 1e-6
    assert float(m.force_velocity_inverse(0.3, 0.0, 0.7)) == float(m.force_velocity_inverse(0.3, 1e-6, 0.7))


# --- continuity ------------------------------------------------------------
ACTIVATIONS = np.concatenate([[0.0, 1e-7, 1e-6], np.linspace(0.01, 1.0, 40)])


@pytest.mark.parametrize("m", IMPLS)
@pytest.mark.parametrize("where", ["zero", "Fa", "0.95 Fa Flen"])
def test_force_velocity_inverse_is_continuous(m, where):
    fl = 0.9
    fa = np.maximum(ACTIVATIONS, 1e-6) * fl
    b = {"zero": 0.0 * fa, "Fa": fa, "0.95 Fa Flen": 0.95 * fa * FLEN}[where]
    d = 1e-12 * np.maximum(fa, 1e-9)
    left = m.force_velocity_inverse(b - d, ACTIVATIONS, fl)
    at = m.force_velocity_inverse(b, ACTIVATIONS, fl)
    right = m.force_velocity_inverse(b + d, ACTIVATIONS, fl)
    # a jump would be of the order of the damping (the literal seed's is ~0.05)
    assert np.abs(left - at).max() < 1e-8
    assert np.abs(right - at).max() < 1e-8


@pytest.mark.parametrize("m", IMPLS)
def test_tendon_and_passive_are_continuous_at_breakpoints(m):
    for e0 in (0.02, 0.033, 0.1):
        for b in (0.0, 0.609 * e0):
            lo, at, hi = (float(m.tendon_force_length(b + s, e0)) for s in (-1e-13, 0.0, 1e-13))
            assert abs(lo - at) < 1e-10 and abs(hi - at) < 1e-10
    for e0 in (0.4, 0.6, 0.8):
        for k in (2.0, 4.0, 6.0):
            b = 1 + e0
            lo, at, hi = (float(m.passive_force_length(b + s, e0, k)) for s in (-1e-13, 0.0, 1e-13))
            assert abs(lo - at) < 1e-10 and abs(hi - at) < 1e-10
            # the slopes join too (seed-reading: the linear piece has slope kPE / e0M)
            h = 1e-6
            left = (float(m.passive_force_length(b, e0, k)) - float(m.passive_force_length(b - h, e0, k))) / h
            right = (float(m.passive_force_length(b + h, e0, k)) - float(m.passive_force_length(b, e0, k))) / h
            assert right == pytest.approx(k / e0, rel=1e-6)
            assert left == pytest.approx(k / e0, rel=1e-5)


@pytest.mark.parametrize("m", IMPLS)
def test_force_velocity_is_continuous(m):
    for af in (0.1, 0.3, 0.5):
        for flen in (1.3, 1.8, 2.0):
            vc = 10 * (flen - 1) * (0.95 * flen - 1) / ((1 + 1 / af) * flen)
            for b in (-1.0, 0.0, vc):
                lo, hi = (float(m.force_velocity(b + s, af, flen)) for s in (-1e-12, 1e-12))
                assert abs(hi - lo) < 1e-9


# --- monotonicity ------------------------------------------------------------
@pytest.mark.parametrize("m", IMPLS)
def test_monotonicity(m):
    x = np.linspace(0.0, 1.0, 2001)
    assert (np.diff(m.active_force_length(x)) > 0).all()  # ascending limb
    x = np.linspace(1.0, 2.5, 2001)
    assert (np.diff(m.active_force_length(x)) < 0).all()  # descending limb
    x = np.linspace(0.2, 2.5, 4001)
    assert (np.diff(m.passive_force_length(x)) > 0).all()
    e = np.linspace(-0.1, 0.2, 4001)
    assert (np.diff(m.tendon_force_length(e)) > 0).all()
    v = np.linspace(-3.0, 3.0, 6001)
    assert (np.diff(m.force_velocity(v)) > 0).all()
    for a in (0.0, 0.01, 0.5, 1.0):
        f = np.linspace(-0.5, 2.5, 6001)
        assert (np.diff(m.force_velocity_inverse(f, a, 0.8)) > 0).all()


# --- the inverse undoes the forward relation (damping = 0) ---------------------
@pytest.mark.parametrize("m", IMPLS)
@pytest.mark.parametrize("a", [0.05, 0.5, 1.0])
def test_inverse_of_forward_returns_the_velocity(m, a):
    fl = 0.85
    fa = a * fl
    v = np.concatenate([np.linspace(-0.999, -1e-3, 300), np.linspace(1e-3, V_C * 0.999, 300)])
    fce = m.force_velocity(v) * fa  # F^CE = F_V(v) Fa
    back = m.force_velocity_inverse(fce, a, fl, damping=0.0)
    np.testing.assert_allclose(back, v, rtol=1e-12, atol=1e-14)
    # the extrapolated pieces are secants through points eps = 1e-6 apart (in
    # units of F0, not of Fa): they equal the forward lines to O(eps / Fa)
    v = np.concatenate([np.linspace(-3.0, -1.01, 50), np.linspace(V_C * 1.01, 3.0, 50)])
    back = m.force_velocity_inverse(m.force_velocity(v) * fa, a, fl, damping=0.0)
    np.testing.assert_allclose(back, v, rtol=2e-5 + 5e-6 / fa)


def test_curves_broadcast_and_reject_non_finite():
    out = curves.active_force_length(np.ones((3, 1)), np.array([0.4, 0.5]))
    assert out.shape == (3, 2)
    with pytest.raises(ValueError, match="norm_fiber_length"):
        curves.active_force_length([1.0, math.nan])
