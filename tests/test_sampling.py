"""thelen.sampling: uniform, normal and Latin hypercube parameter sets around a base muscle; bad spreads refused."""

from __future__ import annotations

import numpy as np
import pytest

import thelen
from thelen import sampling

SOLEUS = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.43633231)
SOLEUS4 = thelen.MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                               pennation_angle_at_optimal=0.43633231)


@pytest.mark.parametrize("spec", ["±10%", "+-10%", "10%", 0.1, " ±10 % "])
def test_relative_spreads_are_the_same_interval(spec):
    assert sampling.parse_spread("flen", spec) == ("relative", pytest.approx(0.1), 0.0)


@pytest.mark.parametrize("spec", ["0.04:0.06", (0.04, 0.06), [0.04, 0.06]])
def test_absolute_spreads(spec):
    assert sampling.parse_spread("optimal_fiber_length", spec) == ("absolute", 0.04, 0.06)


@pytest.mark.parametrize("spec", ["ten", "10", "-10%", "1:2:3", None, (1,), (1, "a"), float("nan"), True, "nan:1"])
def test_malformed_spreads_are_refused_naming_the_field(spec):
    with pytest.raises(ValueError, match="spread of flen"):
        sampling.parse_spread("flen", spec)


def test_uniform_is_reproducible_in_bounds_and_keeps_other_fields():
    a = sampling.uniform(SOLEUS, {"optimal_fiber_length": "±10%", "tendon_slack_length": (0.24, 0.26)}, 500, rng=7)
    b = sampling.uniform(SOLEUS, {"tendon_slack_length": (0.24, 0.26), "optimal_fiber_length": "±10%"}, 500, rng=7)
    assert a == b  # the field order of the spread does not matter
    assert type(a) is thelen.MuscleParams and a.shape == (500,)
    lo = a.optimal_fiber_length
    assert lo.min() >= 0.045 and lo.max() <= 0.055 and lo.max() - lo.min() > 0.009
    assert a.tendon_slack_length.min() >= 0.24 and a.tendon_slack_length.max() <= 0.26
    assert a.max_isometric_force == 3549.0 and a.flen == 1.8  # not varied: the base value, shared
    assert (a.arrays()["flen"] == 1.8).all()
    c = sampling.uniform(SOLEUS, {"optimal_fiber_length": "±10%", "tendon_slack_length": (0.24, 0.26)}, 500, rng=8)
    assert not np.array_equal(a.optimal_fiber_length, c.optimal_fiber_length)
    g = sampling.uniform(SOLEUS, {"optimal_fiber_length": 0.1}, 5, rng=np.random.default_rng(7))
    assert g.shape == (5,)


def test_latin_hypercube_puts_one_set_in_each_stratum():
    n = 64
    p = sampling.latin_hypercube(SOLEUS4, {"optimal_fiber_length": "±10%", "max_isometric_force": "3000:4000"}, n, rng=3)
    assert type(p) is thelen.MuscleParams4
    for field, lo, hi in (("optimal_fiber_length", 0.045, 0.055), ("max_isometric_force", 3000.0, 4000.0)):
        u = (np.asarray(getattr(p, field)) - lo) / (hi - lo)
        strata = np.floor(u * n).astype(int)
        assert sorted(strata) == list(range(n)), field
    assert p == sampling.latin_hypercube(SOLEUS4, {"optimal_fiber_length": "±10%", "max_isometric_force": "3000:4000"}, n, rng=3)


def test_normal_relative_and_absolute():
    p = sampling.normal(SOLEUS, {"optimal_fiber_length": 0.05, "max_isometric_force": (3000.0, 100.0)}, 4000, rng=1)
    lo = np.asarray(p.optimal_fiber_length)
    assert abs(lo.mean() - 0.05) < 0.0002 and abs(lo.std() - 0.0025) < 0.0002
    f = np.asarray(p.max_isometric_force)
    assert abs(f.mean() - 3000.0) < 10 and abs(f.std() - 100.0) < 10


def test_unknown_field_is_refused():
    with pytest.raises(ValueError, match="vmax"):
        sampling.uniform(SOLEUS4, {"vmax": "±10%"}, 10, rng=0)
    with pytest.raises(ValueError, match="no field"):
        sampling.uniform(SOLEUS, {"optimal_length": "±10%"}, 10, rng=0)


def test_interval_with_invalid_ends_is_refused_before_sampling():
    with pytest.raises(ValueError, match="spread of optimal_fiber_length: the low end -0.025"):
        sampling.uniform(SOLEUS, {"optimal_fiber_length": "±150%"}, 10, rng=0)
    with pytest.raises(ValueError, match="spread of flen: the low end 0.9"):
        sampling.latin_hypercube(SOLEUS, {"flen": "0.9:2"}, 10, rng=0)
    with pytest.raises(ValueError, match="low bound"):
        sampling.uniform(SOLEUS, {"flen": "2:1.5"}, 10, rng=0)


def test_invalid_normal_draw_names_the_field_and_set():
    with pytest.raises(ValueError, match=r"invalid one: MuscleParams.tendon_slack_length must be > 0, got -[0-9.e-]+ in set \(\d+,\)"):
        sampling.normal(SOLEUS, {"tendon_slack_length": 1.0}, 200, rng=0)


def test_opensim4_rule_between_fields_is_checked():
    # fv_linear_extrap_threshold must exceed 1/flen: flen near 1.01 with the default threshold 0.95 breaks it
    with pytest.raises(ValueError, match="fv_linear_extrap_threshold"):
        sampling.uniform(SOLEUS4, {"flen": "1.01:1.5"}, 50, rng=0)


@pytest.mark.parametrize("kw, match", [
    ({"n": 0}, "n: the number of sets"),
    ({"n": 2.5}, "n: the number of sets"),
    ({"rng": -1}, "rng"),
    ({"rng": "a"}, "rng"),
    ({"spread": {}}, "spread"),
    ({"spread": "optimal_fiber_length"}, "spread"),
    ({"base": SOLEUS.replace(optimal_fiber_length=np.array([0.05, 0.06]))}, "base: expected one muscle"),
    ({"base": {"optimal_fiber_length": 0.05}}, "base"),
])
def test_bad_arguments(kw, match):
    args = {"base": SOLEUS, "spread": {"optimal_fiber_length": 0.1}, "n": 10, "rng": 0, **kw}
    with pytest.raises(ValueError, match=match):
        sampling.uniform(**args)
