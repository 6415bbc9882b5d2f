"""MuscleParams: defaults, validation naming the field and value, sets."""

from __future__ import annotations

import math

import numpy as np
import pytest

import thelen
from thelen import FIELDS, MuscleParams

BAD = {
    "max_isometric_force": [0.0, -1.0],
    "optimal_fiber_length": [0.0, -0.1],
    "tendon_slack_length": [0.0, -0.2],
    "pennation_angle_at_optimal": [-0.1, math.pi / 2, 2.0],
    "activation_time_constant": [0.0],
    "deactivation_time_constant": [-0.04],
    "vmax": [0.0],
    "vmax0": [-5.0],
    "fmax_tendon_strain": [0.0],
    "fmax_muscle_strain": [0.0],
    "kshape_active": [0.0],
    "kshape_passive": [-4.0],
    "damping": [-0.05],
    "af": [0.0],
    "flen": [1.0, 0.5],
}


def test_defaults_are_the_seeds_constants():
    p = MuscleParams()
    assert (p.activation_time_constant, p.deactivation_time_constant) == (0.01, 0.04)
    assert (p.vmax, p.vmax0) == (10.0, 5.0)
    assert (p.fmax_tendon_strain, p.fmax_muscle_strain) == (0.033, 0.6)
    assert (p.kshape_active, p.kshape_passive, p.damping, p.af, p.flen) == (0.5, 4.0, 0.05, 0.3, 1.8)
    assert p.shape == () and p.size == 1


@pytest.mark.parametrize("field,value", [(f, v) for f, vs in BAD.items() for v in vs])
def test_invalid_value_names_field_and_value(field, value):
    with pytest.raises(ValueError, match=rf"MuscleParams\.{field} must be .*got {value!r}"):
        MuscleParams(**{field: value})


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_rejected(field, value):
    with pytest.raises(ValueError, match=rf"MuscleParams\.{field} must be finite"):
        MuscleParams(**{field: value})


def test_array_fields_make_a_set_and_name_the_index():
    p = MuscleParams(max_isometric_force=[100.0, 200.0, 300.0], optimal_fiber_length=0.05)
    assert p.shape == (3,) and len(p) == 3
    assert p[1].max_isometric_force == 200.0 and p[1].optimal_fiber_length == 0.05
    with pytest.raises(ValueError, match=r"optimal_fiber_length must be > 0, got -1.0 at index \(1,\)"):
        MuscleParams(optimal_fiber_length=[0.1, -1.0])
    with pytest.raises(ValueError, match="do not broadcast"):
        MuscleParams(max_isometric_force=[1.0, 2.0], optimal_fiber_length=[0.1, 0.2, 0.3])


def test_stack_replace_roundtrip():
    a, b = MuscleParams(max_isometric_force=1.0), MuscleParams(max_isometric_force=2.0)
    s = MuscleParams.stack([a, b])
    assert s.shape == (2,) and list(s)[1] == b
    assert a.replace(flen=1.5).flen == 1.5
    with pytest.raises(ValueError, match="no field"):
        a.replace(Flen=1.5)
    with pytest.raises(AttributeError):
        a.flen = 2.0
    assert MuscleParams.from_dict(a.as_dict()) == a
    with pytest.raises(ValueError, match="not a number"):
        MuscleParams(max_isometric_force="lots")


def test_params_broadcast_against_states():
    p = MuscleParams(max_isometric_force=np.array([1000.0, 2000.0]))
    e = thelen.evaluate(p, activation=np.full((4, 1), 0.5), fiber_length=0.1, mtu_length=0.3)
    assert e.tendon_force.shape == (4, 2)
    np.testing.assert_allclose(e.tendon_force[:, 1], 2 * e.tendon_force[:, 0], rtol=1e-15)
