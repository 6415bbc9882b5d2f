"""Arguments of the public functions: clear ValueErrors naming the argument, the
value and what was expected, instead of a KeyError, an OverflowError, NumPy's
"truth value is ambiguous", a silently dropped imaginary part or masked values
used as if they were data; the curves' constants; signals whose knots are too
close together for double precision."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

import thelen
from thelen import MuscleParams, MuscleParams4, Signal, curves
from thelen.io import StoTable

P = MuscleParams()
T = np.linspace(0.0, 0.1, 3)


# -- item 7: clear typed errors --------------------------------------------------------------------
def test_a_missing_state_names_the_argument():
    with pytest.raises(ValueError, match=r"^activation: got None; expected a number or array of activations in \[0, 1\]"):
        thelen.evaluate(P, None, 0.1, 0.3)
    with pytest.raises(ValueError, match=r"^fiber_length: got None"):
        thelen.evaluate(P, 0.5, None, 0.3)
    with pytest.raises(ValueError, match=r"^excitation: got None"):
        thelen.derivatives(P, None, 0.5, 0.1, 0.3)
    with pytest.raises(ValueError, match=r"^mtu_speed: got None"):
        thelen.evaluate(P, 0.5, 0.1, 0.3, mtu_speed=None)
    assert "activation_rate" not in thelen.evaluate(P, 0.5, 0.1, 0.3, excitation=None)  # None: not given


@pytest.mark.parametrize("where", ["activation", "fiber_length", "mtu_length", "excitation"])
def test_an_integer_beyond_float64_is_a_value_error(where):
    args = dict(activation=0.5, fiber_length=0.1, mtu_length=0.3, excitation=0.5)
    args[where] = 10**400
    with pytest.raises(ValueError, match=rf"^{where}: an integer of 401 digits is beyond the float64 range"):
        thelen.evaluate(P, **args)
    args[where] = [0.5, 10**400]
    with pytest.raises(ValueError, match=rf"^{where}: an integer of 401 digits at index 1"):
        thelen.evaluate(P, **args)


def test_huge_integers_elsewhere():
    with pytest.raises(ValueError, match="initial_activation: an integer of 401 digits"):
        thelen.simulate(P, T, 0.5, 0.3, initial_activation=10**400)
    with pytest.raises(ValueError, match="excitation: an integer of 401 digits"):
        thelen.simulate(P, T, 10**400, 0.3)
    with pytest.raises(ValueError, match="MuscleParams.max_isometric_force: an integer of 401 digits"):
        MuscleParams(max_isometric_force=10**400)
    with pytest.raises(ValueError, match="Signal.constant: values: an integer of 401 digits"):
        Signal.constant(10**400)
    with pytest.raises(ValueError, match="activation: an integer of 401 digits"):
        thelen.equilibrium_fiber_length(P, 10**400, 0.3)
    assert thelen.evaluate(P, 1, 0.1, 2**0 - 0.7).shape == ()  # plain ints still work


def test_max_steps_and_events_are_checked():
    with pytest.raises(ValueError, match=r"max_steps must be an integer in \[1, 2\*\*63 - 1\], got 18446744073709551616"):
        thelen.simulate(P, T, 0.5, 0.3, max_steps=2**64)
    with pytest.raises(ValueError, match="max_steps must be an integer"):
        thelen.simulate(P, T, 0.5, 0.3, max_steps=True)
    with pytest.raises(ValueError, match=r"events must be True or False, got array\(\[1, 2\]\) \(ndarray\)"):
        thelen.simulate(P, T, 0.5, 0.3, events=np.array([1, 2]))
    with pytest.raises(ValueError, match="h_max must be a number"):
        thelen.simulate(P, T, 0.5, 0.3, h_max="0.1")
    r = thelen.simulate(P, T, 0.5, 0.3, max_steps=np.int64(10_000), events=np.bool_(False))
    assert r.success


# -- complex and masked input: refused everywhere -----------------------------------------------------
ENTRIES = {
    "evaluate": lambda x: thelen.evaluate(P, x, 0.1, 0.3),
    "derivatives": lambda x: thelen.derivatives(P, 0.5, 0.5, x, 0.3),
    "equilibrium_fiber_length": lambda x: thelen.equilibrium_fiber_length(P, 0.5, x),
    "simulate t": lambda x: thelen.simulate(P, x, 0.5, 0.3),
    "simulate initial": lambda x: thelen.simulate(P, T, 0.5, 0.3, initial_fiber_length=x),
    "MuscleParams": lambda x: MuscleParams(optimal_fiber_length=x),
    "MuscleParams4": lambda x: MuscleParams4(optimal_fiber_length=x),
    "curves": lambda x: curves.active_force_length(x),
    "curves constant": lambda x: curves.passive_force_length(1.0, x),
    "Signal.linear times": lambda x: Signal.linear(x, [0.3, 0.3, 0.3]),
    "Signal.cubic values": lambda x: Signal.cubic([0.0, 0.05, 0.1], x),
    "Signal.steps values": lambda x: Signal.steps([0.0, 0.05, 0.1], x),
    "Signal.constant": lambda x: Signal.constant(x),
    "Signal call": lambda x: Signal.linear([0.0, 1.0], [0.0, 1.0])(x),
    "StoTable": lambda x: StoTable([0.0, 0.05, 0.1], np.reshape(x, (3, 1)) if np.ndim(x) else x, ["a"]),
}


def _samples(entry):
    base = np.array([0.0, 0.05, 0.1]) if entry in ("simulate t", "Signal.linear times", "StoTable", "Signal call") else np.array([0.1, 0.12, 0.14])
    return base


@pytest.mark.parametrize("entry", list(ENTRIES))
def test_complex_input_is_refused(entry):
    x = _samples(entry).astype(complex)
    x[1] += 1e-3j
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning: an error, before NumPy would drop the imaginary part
        with pytest.raises(ValueError, match="complex"):
            ENTRIES[entry](x)
        with pytest.raises(ValueError, match="complex"):
            ENTRIES[entry](x.astype(object) if entry != "Signal.constant" else complex(0.1, 1e-3))


@pytest.mark.parametrize("entry", list(ENTRIES))
def test_masked_arrays_are_refused(entry):
    x = np.ma.masked_array(_samples(entry), mask=[False, True, False])
    with pytest.raises(ValueError, match=r"masked array \(1 of 3 values masked\)"):
        ENTRIES[entry](x)


def test_strings_are_not_numbers():
    with pytest.raises(ValueError, match=r"activation: not a number or array of numbers \(str '0.5'\)"):
        thelen.evaluate(P, "0.5", 0.1, 0.3)
    with pytest.raises(ValueError, match="strings"):
        thelen.evaluate(P, ["0.5"], 0.1, 0.3)


# -- item 8: the curves check their constants ---------------------------------------------------------
@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: curves.active_force_length(1.0, 0.0), r"active_force_length: kshape_active must be > 0, got 0.0"),
        (lambda: curves.tendon_force_length(0.01, -0.033), r"tendon_force_length: fmax_tendon_strain must be > 0, got -0.033"),
        (lambda: curves.passive_force_length(1.0, 0.0), r"passive_force_length: fmax_muscle_strain must be > 0"),
        (lambda: curves.passive_force_length(1.0, 0.6, -4.0), r"passive_force_length: kshape_passive must be in \(0, 709.78"),
        (lambda: curves.force_velocity(0.1, af=0.0), r"force_velocity: af must be > 0"),
        (lambda: curves.force_velocity(0.1, flen=1.0), r"force_velocity: flen must be > 1, got 1.0"),
        (lambda: curves.force_velocity_inverse(0.5, 1.0, damping=-0.1), r"force_velocity_inverse: damping must be >= 0"),
        (lambda: curves.force_velocity_inverse(0.5, 1.5), r"force_velocity_inverse: activation must be in \[0, 1\], got 1.5"),
        (lambda: curves.force_velocity_inverse(0.5, 1.0, -0.1), r"force_velocity_inverse: active_force_length must be in \[0, 1\]"),
        (lambda: curves.active_force_length(1.0, [0.5, math.nan]), r"active_force_length: kshape_active must be finite, got nan at index \(1,\)"),
        (lambda: curves.tendon_force_length(math.inf), r"tendon_force_length: tendon_strain must be finite"),
    ],
)
def test_curves_refuse_bad_constants(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_curves_still_take_arrays_of_constants():
    out = curves.active_force_length(1.5, np.array([0.25, 0.5, 1.0]))
    np.testing.assert_allclose(out, np.exp(-0.25 / np.array([0.25, 0.5, 1.0])), rtol=1e-15)


# -- item 8: force_velocity of a fiber so long that Fa underflows -----------------------------------------
def test_force_velocity_is_never_infinite():
    """evaluate(P, .5, 3.0, 3.2).force_velocity was -inf: fl = exp(-29^2 / 0.5) underflows
    to 0 and F^CE / Fa divides by it. Such a state is refused, as the opensim4 core does."""
    with pytest.raises(ValueError, match=r"^fiber_length must be short enough for the active force-length .* got 3\.0"):
        thelen.evaluate(P, 0.5, 3.0, 3.2)
    with pytest.raises(ValueError, match=r"fiber_length must be short enough .* got 2\.0 \(at index \(1,\)\)"):
        thelen.evaluate(P, 0.5, np.array([0.1, 2.0]), 2.2)  # a subnormal fl: F^CE / Fa overflows
    with pytest.raises(ValueError, match="active force-length"):
        thelen.evaluate(MuscleParams4(), 0.5, 3.0, 3.2)
    e = thelen.evaluate(P, 0.5, 1.9, 2.1)  # long, but Fa is a normal number
    assert np.isfinite(e.force_velocity)
    # at pennation pi/2 force_velocity stays NaN by definition
    p = MuscleParams(pennation_angle_at_optimal=1.0)
    w = float(p.optimal_fiber_length * np.sin(1.0))
    assert np.isnan(thelen.evaluate(p, 0.5, w, 0.3).force_velocity)


# -- item 8: signals whose knots are too close together ----------------------------------------------------
def test_linear_signal_with_subnormal_spacing_is_refused():
    """Signal.linear([0, 5e-324], [0, 1])(0) was NaN: the slope 1/5e-324 overflows."""
    with pytest.raises(ValueError, match=r"Signal.linear: the polynomial on \[times\[0\], times\[1\]\] = \[0.0, 5e-324\] overflows"):
        Signal.linear([0.0, 5e-324], [0.0, 1.0])
    s = Signal.linear([0.0, 1e-300], [0.0, 1.0])  # tiny but finite slope: exact
    assert float(s(0.0)) == 0.0 and float(s(1e-300)) == pytest.approx(1.0, rel=1e-15)
    assert float(s(5e-301)) == pytest.approx(0.5, rel=1e-15)


def test_cubic_with_ill_conditioned_spacing_is_refused():
    """Signal.cubic([0, 1e-15, 1e-5, .2, .4], ...) missed a knot value: its second derivatives,
    ~1e20, cancel far beyond double precision. Refused, naming the piece and the error."""
    with pytest.raises(ValueError, match=r"Signal.cubic: knots too close together for double precision: the piece on \[times\[1\], times\[2\]\]"):
        Signal.cubic([0.0, 1e-15, 1e-5, 0.2, 0.4], [0.0, 1.0, 0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="smallest spacing is 1e-15 s of a span of 0.4 s"):
        Signal.cubic([0.0, 1e-15, 1e-5, 0.2, 0.4], [0.3, 0.31, 0.3, 0.31, 0.3])


def test_every_accepted_signal_meets_its_knots():
    rng = np.random.default_rng(3)
    for _ in range(200):
        t = np.cumsum(rng.uniform(1e-3, 1.0, 12))
        y = rng.normal(0.3, 0.05, (3, 12))
        for make in (Signal.linear, Signal.cubic):
            s = make(t, y)
            np.testing.assert_allclose(s(t), y, rtol=0, atol=1e-12)


def test_huge_values_give_a_clear_error_not_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="Signal.cubic: the polynomial .* overflows"):
            Signal.cubic([0.0, 0.5, 1.0], [0.3, 1e308, 0.3])
        with pytest.raises(ValueError, match=r"Signal.cubic: the span times\[-1\] - times\[0\] = 1e\+308 - -1e\+308 overflows"):
            Signal.cubic([-1e308, 1e308], [0.3, 0.3])
        Signal.linear([0.0, 1.0], [-1e308, 0.0])  # a finite slope: fine


# -- found by the property tests -------------------------------------------------------------------------------
def test_force_velocity_inverse_needs_a_positive_active_force():
    """force_velocity_inverse(0, 0, 0) was NaN (its extrapolations are secants 1e-6 Fa wide: 0/0 at Fa = 0)."""
    with pytest.raises(ValueError, match=r"force_velocity_inverse: active_force_length must make Fa = .* >= 1e-300"):
        curves.force_velocity_inverse(0.0, 0.0, 0.0, af=1.0, flen=2.0, damping=1.0)
    with pytest.raises(ValueError, match="got active_force_length 1e-310 with activation 0.5"):
        curves.force_velocity_inverse([0.0, 1.0], 0.5, [0.5, 1e-310])
    assert np.isfinite(curves.force_velocity_inverse(0.0, 0.0, 1e-290))


def test_kshape_passive_beyond_exp_overflow_is_refused():
    """passive_force_length(585, 584, 710) was NaN: exp(710) is infinite, and inf / inf."""
    with pytest.raises(ValueError, match=r"MuscleParams.kshape_passive must be in \(0, 709.78"):
        MuscleParams(kshape_passive=710.0)
    with pytest.raises(ValueError, match=r"passive_force_length: kshape_passive must be in \(0, 709.78"):
        curves.passive_force_length(585.0, 584.0, 710.0)
    assert np.isfinite(curves.passive_force_length(1.0, 0.6, 709.0))


# -- reliability at the edges of scale (docs/reliability.md) --------------------------------------
@pytest.mark.parametrize("cls,field,value,words", [
    (MuscleParams4, "optimal_fiber_length", 5e-324, "a normal double"),  # was: the equilibrium never returned
    (MuscleParams, "tendon_slack_length", 1e-310, "a normal double"),
    (MuscleParams, "activation_time_constant", 5e-324, "a normal double"),  # was: activation_rate = inf
    (MuscleParams4, "fmax_tendon_strain", 1e-12, ">= 1e-9"),  # was: a hang at mtu_length=1e300
    (MuscleParams, "fmax_muscle_strain", 1e-15, ">= 1e-9"),
    (MuscleParams4, "kshape_passive", 1e-17, ">= 1e-8"),  # was: accepted, then every state an "active" underflow
    (MuscleParams, "kshape_passive", 1e-17, ">= 1e-8"),
])
def test_parameters_the_curves_cannot_be_computed_with_are_refused(cls, field, value, words):
    with pytest.raises(thelen.errors.ParameterError, match=re.escape(f"{cls.__name__}.{field} must be {words}")) as info:
        cls(**{field: value})
    assert info.value.field == field and info.value.value == value
    # the core refuses them too, with the same words (they come from its table)
    assert words in thelen.params.FIELD_INFO_OPENSIM4[field].floor_expected or words.startswith("a normal")


def test_the_floors_keep_every_default_and_ordinary_value():
    for cls in (MuscleParams, MuscleParams4):
        cls(fmax_tendon_strain=1e-9, fmax_muscle_strain=1e-9, kshape_passive=1e-8, pennation_angle_at_optimal=0.0)


@pytest.mark.parametrize("params,lmt", [
    (MuscleParams4(), 1e300), (MuscleParams(), 1e300), (MuscleParams4(optimal_fiber_length=1e-300), 0.3),
    (MuscleParams(optimal_fiber_length=1e-300), 0.3), (MuscleParams4(kshape_active=1e-6), 0.35),
])
def test_the_exact_equilibrium_ends_in_a_result_inside_the_domain_or_an_error(params, lmt):
    # was: a hang for opensim4 (the scan stepped 0.05 l0 at a time to 1e300 m), or a fiber length evaluate refused
    try:
        lm = thelen.equilibrium_fiber_length(params, 0.5, lmt)
    except thelen.EquilibriumError as e:
        assert "no isometric fiber length" in str(e)
    else:
        out = thelen.evaluate(params, 0.5, lm, lmt)
        assert all(np.isfinite(out[k]).all() for k in out)


def test_opensim_initialisation_outside_the_domain_is_an_equilibrium_error():
    # was: 0.0 m for an unpennated muscle (with only a warning), and 73,260 m for a 0.17 m unit
    with pytest.raises(thelen.EquilibriumError, match="outside the model's domain"):
        thelen.equilibrium_fiber_length(MuscleParams4(), 0.5, 0.17, method="opensim")


def test_a_non_finite_quantity_is_no_success():
    # was: success=True with tendon_force = inf
    r = thelen.simulate(MuscleParams(max_isometric_force=1e308), np.linspace(0, 0.1, 11), 1.0, 0.4, on_failure="return")
    assert not r.success and "tendon_force" in r.status[0]
    with pytest.raises(thelen.InputError, match="tendon_force must be finite") as info:
        thelen.evaluate(MuscleParams(max_isometric_force=1e308), 1.0, 0.1, 0.4)
    assert info.value.field == "tendon_force"
    with pytest.raises(thelen.InputError, match="tendon_force must be finite"):
        thelen.evaluate(MuscleParams4(max_isometric_force=1e308), 1.0, 0.1, 0.4)
    # a result that is a success is finite throughout
    ok = thelen.simulate(P, np.linspace(0, 0.1, 11), 1.0, 0.3)
    assert ok.success and all(np.isfinite(ok[k]).all() for k in ok)


def test_derivatives_refuse_what_evaluate_refuses():
    # was: (10.0, -1731.2) for a state evaluate refuses (the active force-length underflows at 20 l0)
    with pytest.raises(thelen.InputError, match="active force-length") as ev:
        thelen.evaluate(P, 0.4, 2.0, 2.2, excitation=0.5)
    with pytest.raises(thelen.InputError, match="active force-length") as de:
        thelen.derivatives(P, 0.5, 0.4, 2.0, 2.2)
    assert (ev.value.field, ev.value.value) == (de.value.field, de.value.value) == ("fiber_length", 2.0)
