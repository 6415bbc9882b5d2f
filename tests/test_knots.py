"""Input knots: a cubic spline solved in the core, its knots ending no step,
and a cost linear in the number of knots (issue: speed where users feel it).

The spline's literal transcription (the Thomas algorithm, as the equations
read) is kept here as the oracle of the core's `natural_cubic`.
"""

import numpy as np
import pytest

import thelen
from thelen.signal import _natural_cubic

SOLEUS = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05,
                             tendon_slack_length=0.25, pennation_angle_at_optimal=0.43633231)


def literal_natural_cubic(t, y):
    """Natural cubic spline coefficients (rows, K-1, 4): second derivatives m
    at the knots (zero at both ends) from the tridiagonal system
    h[i-1] m[i-1] + 2 (h[i-1] + h[i]) m[i] + h[i] m[i+1] = 6 (d[i] - d[i-1]),
    solved by the Thomas algorithm."""
    k, rows, h = t.size, y.shape[0], np.diff(t)
    m = np.zeros((rows, k))
    if k > 2:
        n = k - 2
        diag = 2.0 * (h[:-1] + h[1:])
        off = h[1:-1]
        rhs = 6.0 * ((y[:, 2:] - y[:, 1:-1]) / h[1:] - (y[:, 1:-1] - y[:, :-2]) / h[:-1])
        c, d = np.zeros(n), np.zeros((rows, n))
        c[0] = off[0] / diag[0] if n > 1 else 0.0
        d[:, 0] = rhs[:, 0] / diag[0]
        for i in range(1, n):
            den = diag[i] - off[i - 1] * c[i - 1]
            c[i] = off[i] / den if i < n - 1 else 0.0
            d[:, i] = (rhs[:, i] - off[i - 1] * d[:, i - 1]) / den
        m[:, n] = d[:, n - 1]
        for i in range(n - 2, -1, -1):
            m[:, i + 1] = d[:, i] - c[i] * m[:, i + 2]
    coef = np.empty((rows, k - 1, 4))
    coef[:, :, 0] = y[:, :-1]
    coef[:, :, 1] = (y[:, 1:] - y[:, :-1]) / h - h * (2.0 * m[:, :-1] + m[:, 1:]) / 6.0
    coef[:, :, 2] = m[:, :-1] / 2.0
    coef[:, :, 3] = (m[:, 1:] - m[:, :-1]) / (6.0 * h)
    return coef


@pytest.mark.parametrize("k", [2, 3, 4, 7, 50])
@pytest.mark.parametrize("rows", [1, 3])
def test_core_spline_equals_literal_transcription(k, rows):
    rng = np.random.default_rng(k * 10 + rows)
    t = np.cumsum(rng.uniform(0.01, 0.2, k))
    y = rng.normal(0.3, 0.01, (rows, k))
    np.testing.assert_array_equal(_natural_cubic(t, y), literal_natural_cubic(t, y))


def test_spline_is_natural_and_c2():
    t = np.array([0.0, 0.1, 0.25, 0.3, 0.7, 1.0])
    y = np.array([0.30, 0.31, 0.305, 0.29, 0.30, 0.31])
    s = thelen.Signal.cubic(t, y)
    c = s.coef[0]
    h = np.diff(t)
    second_left = 2 * c[:-1, 2] + 6 * c[:-1, 3] * h[:-1]  # end of piece i
    np.testing.assert_allclose(second_left, 2 * c[1:, 2], atol=1e-12)
    assert c[0, 2] == 0.0 and abs(2 * c[-1, 2] + 6 * c[-1, 3] * h[-1]) < 1e-12
    np.testing.assert_allclose(s(t), y, rtol=0, atol=1e-15)


def run(k, **kw):
    knots = np.linspace(0.0, 1.0, k)
    lmt = thelen.Signal.cubic(knots, 0.295 + 0.01 * np.sin(2 * np.pi * knots))
    u = thelen.Signal.steps([0.0, 0.2, 0.5, 1.0], [0.05, 0.05, 1.0, 0.05])
    return thelen.simulate(SOLEUS, np.linspace(0.0, 1.0, 101), u, lmt, **kw)


def test_cubic_knots_end_no_step_and_work_does_not_grow_with_knots():
    few, many = run(1_001), run(100_001)
    # the segments are the excitation's steps only (not the length's knots)
    assert int(few.stats["n_segments"]) == int(many.stats["n_segments"]) == 3
    # the same trajectory to roundoff: the work is the error control's, not the knots'
    assert abs(int(many.stats["n_fev"]) - int(few.stats["n_fev"])) <= 0.05 * int(few.stats["n_fev"])
    assert int(many.stats["n_fev"]) < 3_000  # forced knot ends took 700,053 here


@pytest.mark.parametrize("rtol", [1e-6, 1e-8, 1e-10])
def test_unforced_cubic_knots_keep_the_error_in_units_of_rtol(rtol):
    ref = run(2_001, rtol=1e-13)
    r = run(2_001, rtol=rtol)
    err = np.abs(r.fiber_length - ref.fiber_length).max() / SOLEUS.optimal_fiber_length
    err_f = np.abs(r.tendon_force - ref.tendon_force).max() / ref.tendon_force.max()
    # fiber length within a few rtol; the tendon force (stiff in the fiber length) within 30
    # rtol of its peak (measured 1.1 and 16 at 1e-6, 0.8 and 3.0 at 1e-8, 0.3 and 3.4 at 1e-10)
    assert err < 10 * rtol and err_f < 30 * rtol, (err / rtol, err_f / rtol)


def test_linear_knots_still_end_steps():
    knots = np.linspace(0.0, 1.0, 21)
    lmt = thelen.Signal.linear(knots, 0.295 + 0.01 * np.sin(2 * np.pi * knots))
    r = thelen.simulate(SOLEUS, np.linspace(0.0, 1.0, 11), 0.3, lmt)
    assert int(r.stats["n_segments"]) == 20
