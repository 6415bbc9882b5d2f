"""Initial equilibrium: isometric, everywhere a root exists, the documented rule, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import thelen
from thelen import reference as R

SOLEUS = thelen.MuscleParams(
    max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363
)


def residual(p, a, lm, lmt):
    e = R.evaluate(p, a, lm, lmt)
    return e["norm_tendon_force"] - e["cos_pennation"] * (np.maximum(a, 1e-6) * e["active_force_length"] + e["passive_force_length"])


@pytest.mark.parametrize("alpha0", [0.0, 0.4363])
def test_sweep_is_isometric_wherever_a_root_exists(alpha0):
    p = SOLEUS.replace(pennation_angle_at_optimal=alpha0)
    a = np.concatenate([[0.0, 1e-7, 1e-6], np.linspace(0.01, 1.0, 12)])[:, None]
    # from below slack (the fiber short and the tendon slack) to a well stretched tendon
    lmt = np.linspace(0.25 + 0.3 * 0.05, 0.25 * 1.1 + 1.6 * 0.05, 40)[None, :]
    lm = thelen.equilibrium_fiber_length(p, a, lmt)
    assert lm.shape == (15, 40) and np.isfinite(lm).all()
    v = thelen.evaluate(p, np.broadcast_to(a, lm.shape), lm, np.broadcast_to(lmt, lm.shape)).fiber_velocity
    assert np.abs(v).max() < 1e-9 * p.vmax * p.optimal_fiber_length


def test_pennated_muscle_always_has_a_root_even_below_slack():
    lmt = np.linspace(0.12, 0.25, 30)  # shorter than the tendon's slack length
    lm = thelen.equilibrium_fiber_length(SOLEUS, 0.7, lmt)
    w = 0.05 * math.sin(0.4363)
    assert (lm > w).all()


def test_no_root_raises_with_the_reason():
    p = SOLEUS.replace(pennation_angle_at_optimal=0.0)
    # unpennated and the MTU shorter than the tendon: the fiber pulls harder than the slack tendon
    with pytest.raises(thelen.EquilibriumError, match="no isometric fiber length.*too short"):
        thelen.equilibrium_fiber_length(p, 0.5, 0.2)
    with pytest.raises(thelen.EquilibriumError, match=r"at index \(1,\)"):
        thelen.equilibrium_fiber_length(p, 0.5, [0.3, 0.2])


def test_rule_picks_the_stable_root_in_the_basin_of_the_optimal_length():
    """A muscle with three isometric lengths: a weak passive curve, a compliant tendon, low activation."""
    p = thelen.MuscleParams(
        max_isometric_force=1000.0, optimal_fiber_length=0.1, tendon_slack_length=0.2, pennation_angle_at_optimal=0.2,
        fmax_tendon_strain=0.5, fmax_muscle_strain=6.0, kshape_passive=12.0,
    )
    a = 0.02
    w = 0.1 * math.sin(0.2)
    for lmt in np.linspace(0.25, 0.45, 41):
        lm = np.linspace(w * 1.0001, math.sqrt(lmt**2 + w**2) * 0.9999, 200_001)
        r = residual(p, a, lm, lmt)
        stable = lm[1:][(r[:-1] > 0) & (r[1:] <= 0)]
        if len(stable) < 2:
            continue
        got = float(thelen.equilibrium_fiber_length(p, a, lmt))
        # the fiber released at l0 relaxes to the nearest stable root in the direction r(l0) points
        r0 = float(residual(p, a, 0.1, lmt))
        expect = stable[stable <= 0.1].max() if r0 < 0 else stable[stable >= 0.1].min()
        assert got == pytest.approx(expect, abs=2e-6), (lmt, stable, got)
        break
    else:
        pytest.fail("no three-root case found")


@pytest.mark.parametrize("kw,match", [(dict(activation=1.5), "activation"), (dict(activation=math.nan), "activation"), (dict(mtu_length=-0.3), "mtu_length"), (dict(mtu_length=0.0), "mtu_length")])
def test_bad_input_names_the_field(kw, match):
    args = dict(activation=0.5, mtu_length=0.3)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        thelen.equilibrium_fiber_length(SOLEUS, **args)


def test_signal_semantics():
    s = thelen.Signal.steps([0.0, 1.0, 2.0], [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    np.testing.assert_array_equal(s([0.0, 0.5, 1.0, 1.5, 2.0]), [[1, 2, 2, 3, 3], [4, 5, 5, 6, 6]])
    from scipy.interpolate import CubicSpline

    knots = np.sort(np.random.default_rng(1).uniform(0, 1, 13))
    y = np.sin(5 * knots)
    c = thelen.Signal.cubic(knots, y)
    natural = CubicSpline(knots, y, bc_type="natural")
    tt = np.linspace(knots[0], knots[-1], 1001)
    np.testing.assert_allclose(c(tt), natural(tt), rtol=0, atol=1e-13)
    np.testing.assert_allclose(c.derivative(tt), natural(tt, 1), rtol=0, atol=1e-11)
    lin = thelen.Signal.linear([0.0, 2.0], [1.0, 3.0])
    assert float(lin(0.5)) == 1.5 and float(lin.derivative(0.5)) == 1.0
    with pytest.raises(ValueError, match="outside the signal's span"):
        lin(2.5)
