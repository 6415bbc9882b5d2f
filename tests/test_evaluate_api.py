"""evaluate / derivatives: shapes, the result object, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import thelen

P = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)


def test_scalar_evaluation_has_every_quantity():
    e = thelen.evaluate(P, activation=0.5, fiber_length=0.05, mtu_length=0.30, excitation=0.6)
    for k in thelen.OUTPUTS:
        assert k in e and np.shape(e[k]) == ()
        assert math.isfinite(float(getattr(e, k)))
    assert "tendon_force" in repr(e)
    assert float(e.tendon_force) == pytest.approx(3549.0 * float(e.norm_tendon_force), rel=1e-15)


def test_activation_rate_needs_excitation():
    e = thelen.evaluate(P, 0.5, 0.05, 0.30)
    assert "activation_rate" not in e
    with pytest.raises(AttributeError, match="needs an excitation"):
        _ = e.activation_rate


def test_shapes_broadcast():
    e = thelen.evaluate(P, np.linspace(0, 1, 5)[:, None], np.linspace(0.04, 0.06, 3), 0.30)
    assert e.shape == (5, 3) and e.fiber_velocity.shape == (5, 3)
    da, dl = thelen.derivatives(P, 0.3, np.linspace(0, 1, 5)[:, None], np.linspace(0.04, 0.06, 3), 0.30)
    np.testing.assert_array_equal(dl, e.fiber_velocity)
    assert thelen.evaluate(P, np.zeros(0), 0.05, 0.3).tendon_force.shape == (0,)


@pytest.mark.parametrize(
    "kw,field",
    [
        (dict(activation=math.nan), "activation"),
        (dict(activation=1.5), "activation"),
        (dict(activation=-0.1), "activation"),
        (dict(fiber_length=-0.05), "fiber_length"),
        (dict(fiber_length=0.0), "fiber_length"),
        (dict(fiber_length=math.inf), "fiber_length"),
        (dict(mtu_length=math.nan), "mtu_length"),
        (dict(mtu_length=-0.3), "mtu_length"),
        (dict(mtu_length=0.01), "mtu_length"),  # shorter than the fiber's projection
        (dict(excitation=2.0), "excitation"),
        (dict(mtu_speed=math.nan), "mtu_speed"),
    ],
)
def test_bad_state_names_the_field(kw, field):
    state = dict(activation=0.5, fiber_length=0.05, mtu_length=0.30, excitation=0.5, mtu_speed=0.0)
    state.update(kw)
    with pytest.raises(ValueError, match=rf"^{field}"):
        thelen.evaluate(P, **state)
    with pytest.raises(ValueError, match=rf"^{field}"):
        thelen.derivatives(P, state["excitation"], state["activation"], state["fiber_length"], state["mtu_length"], state["mtu_speed"])


def test_bad_state_in_an_array_names_the_index():
    a = np.full((2, 3), 0.5)
    a[1, 2] = math.nan
    with pytest.raises(ValueError, match=r"activation must be in \[0, 1\], got NaN \(at index \(1, 2\)\)"):
        thelen.evaluate(P, a, 0.05, 0.30)


def test_bad_types_and_shapes():
    with pytest.raises(ValueError, match="activation: not a number"):
        thelen.evaluate(P, "half", 0.05, 0.30)
    with pytest.raises(ValueError, match="do not broadcast"):
        thelen.evaluate(P, np.zeros(3), np.full(4, 0.05), 0.30)
    with pytest.raises(TypeError, match="MuscleParams"):
        thelen.evaluate(42, 0.5, 0.05, 0.30)


def test_an_impossibly_large_result_is_refused_before_any_work():
    big = np.broadcast_to(0.5, (200_000, 200_000))  # 4e10 states: a view, no memory
    with pytest.raises(MemoryError, match="GiB"):
        thelen.evaluate(P, big, 0.05, 0.30)
    with pytest.raises(MemoryError, match="GiB"):
        thelen.simulate(P.replace(max_isometric_force=np.full(1000, 3549.0)), np.linspace(0, 1, 1_000_000), 0.5, 0.30)
