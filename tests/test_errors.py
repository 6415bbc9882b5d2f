"""Typed errors: what went wrong arrives as attributes (field, index, value, t),
the same for errors of the Rust core (mapped once, in the PyO3 glue) and of
the Python checks; the messages and the builtin bases stay as they were."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import thelen
from thelen.errors import EquilibriumError, InputError, ParameterError, SimulationError, ThelenError

SOLEUS = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.4363)
UNPENNATED = thelen.MuscleParams()  # too short a muscle-tendon unit has no equilibrium without pennation


def test_a_bad_parameter_names_its_field_index_and_value():
    with pytest.raises(ParameterError, match=r"MuscleParams.flen must be > 1, got 1.0 at index \(1,\)") as info:
        thelen.MuscleParams(flen=np.array([1.8, 1.0, 2.0]))
    e = info.value
    assert isinstance(e, ValueError) and isinstance(e, InputError) and isinstance(e, ThelenError)
    assert (e.field, e.index, e.value, e.t, e.expected) == ("flen", (1,), 1.0, None, "> 1")
    with pytest.raises(ParameterError) as info:
        thelen.MuscleParams4(minimum_activation=0.001)
    assert (info.value.field, info.value.index, info.value.value) == ("minimum_activation", None, 0.001)
    with pytest.raises(ParameterError) as info:
        thelen.MuscleParams4(fv_linear_extrap_threshold=np.array([[0.95, 0.5]]))
    assert (info.value.field, info.value.index, info.value.value) == ("fv_linear_extrap_threshold", (0, 1), 0.5)


def test_a_state_out_of_domain_names_its_field_index_and_value():
    a = np.array([[0.5, 0.2], [1.5, 0.3]])
    with pytest.raises(InputError, match=r"activation must be in \[0, 1\], got 1.5 \(at index \(1, 0\)\)") as info:
        thelen.evaluate(SOLEUS, a, 0.05, 0.3)
    e = info.value
    assert isinstance(e, ValueError)
    assert (e.field, e.index, e.value, e.t, e.expected) == ("activation", (1, 0), 1.5, None, "in [0, 1]")
    # a scalar call has no index
    with pytest.raises(InputError) as info:
        thelen.derivatives(SOLEUS, 0.5, 0.5, -0.05, 0.3)
    assert (info.value.field, info.value.index, info.value.value) == ("fiber_length", None, -0.05)
    # a domain error found while evaluating (the tendon would be negative)
    with pytest.raises(InputError) as info:
        thelen.evaluate(SOLEUS, 0.5, np.array([0.05, 0.05, 0.5]), 0.3)
    assert (info.value.field, info.value.index, info.value.value) == ("mtu_length", (2,), 0.3)


def test_an_equilibrium_failure_says_where_and_why():
    with pytest.raises(EquilibriumError, match=r"no isometric fiber length.*too short.*\(at index \(1,\)\)") as info:
        thelen.equilibrium_fiber_length(UNPENNATED, 0.5, np.array([0.3, 0.01]))
    e = info.value
    assert isinstance(e, ValueError) and isinstance(e, ThelenError)
    assert e.index == (1,) and e.t is None and e.field is None and "too short" in e.reason
    # an input out of domain of the equilibrium is an InputError, not an EquilibriumError
    with pytest.raises(InputError) as info:
        thelen.equilibrium_fiber_length(SOLEUS, np.array([0.5, 2.0]), 0.3)
    assert (info.value.field, info.value.index, info.value.value) == ("activation", (1,), 2.0)


def test_opensim_equilibrium_failure_is_typed():
    p4 = thelen.MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                              pennation_angle_at_optimal=0.4363)
    with pytest.raises(InputError) as info:
        thelen.equilibrium_fiber_length(p4, 0.5, np.array([0.3, -1.0]), method="opensim")
    assert (info.value.field, info.value.index, info.value.value) == ("mtu_length", (1,), -1.0)


def test_a_simulation_failure_carries_its_time_and_muscle():
    t = np.linspace(0, 0.01, 6)
    lmt = thelen.Signal.linear([0, 0.01], [0.30, 0.05])  # shorter than the fiber can follow
    with pytest.raises(SimulationError, match="the muscle: integration failed at t =") as info:
        thelen.simulate(UNPENNATED, t, 0.5, lmt)
    e = info.value
    assert isinstance(e, RuntimeError) and isinstance(e, ThelenError)
    assert e.index is None  # one muscle
    assert 0.0 < e.t < 0.01 and f"t = {e.t!r} s" in str(e)
    assert e.field == "mtu_length" and e.value is not None and e.value < 0.3
    assert isinstance(e.__cause__, SimulationError) and e.__cause__.t == e.t
    assert e.result is not None and not e.result.success
    # in a set, index is the first failed muscle
    lmts = thelen.Signal.linear([0, 0.01], [[0.30, 0.30], [0.30, 0.05]])
    with pytest.raises(SimulationError, match="1 of 2 muscle") as info:
        thelen.simulate(UNPENNATED.stack([UNPENNATED, UNPENNATED]), t, 0.5, lmts, names=["ok", "short"])
    assert info.value.index == 1 and info.value.t == e.t and info.value.field == "mtu_length"


def test_too_many_steps_is_a_simulation_error_with_t():
    u = thelen.Signal.steps([0, 0.1, 0.2, 0.3], [0.05, 1.0, 0.05, 0.05])
    with pytest.raises(SimulationError, match="more than 5 steps") as info:
        thelen.simulate(SOLEUS, np.linspace(0, 0.3, 4), u, 0.3, max_steps=5)
    e = info.value
    assert e.t is not None and 0.0 <= e.t < 0.3 and e.field is None and "more than 5 steps" in e.reason


def test_a_failure_at_the_start_is_at_the_start_time():
    # no equilibrium for the initial fiber: the failure is at t[0]
    with pytest.raises(SimulationError, match="failed at the start, t = 0.0 s: no isometric fiber length") as info:
        thelen.simulate(UNPENNATED, np.linspace(0, 0.1, 3), 0.5, 0.01)
    e = info.value
    assert e.t == 0.0 and isinstance(e.__cause__, EquilibriumError)


def test_errors_pickle_with_their_attributes():
    with pytest.raises(InputError) as info:
        thelen.evaluate(SOLEUS, np.array([0.5, 1.5]), 0.05, 0.3)
    e = pickle.loads(pickle.dumps(info.value))
    assert type(e) is InputError and str(e) == str(info.value)
    assert (e.field, e.index, e.value, e.t) == ("activation", (1,), 1.5, None)


def test_the_cli_names_the_muscle_from_the_index(tmp_path):
    from thelen.io.align import name_index as _name_index  # what the CLI and load_trial use

    e = EquilibriumError("no isometric fiber length: too short (at index (1,))", index=(1,))
    assert _name_index(e, ["a", "b"]) == "muscle 'b': no isometric fiber length: too short (at index (1,))"
    assert _name_index(EquilibriumError("x"), ["a"]) == "x"


def test_the_python_checks_are_typed_too():
    t = np.array([0.0, 0.1, 0.1, 0.2])
    with pytest.raises(InputError, match="strictly increasing") as info:
        thelen.simulate(SOLEUS, t, 0.5, 0.3)
    assert (info.value.field, info.value.index, info.value.value) == ("t", (2,), 0.1)
    with pytest.raises(InputError) as info:
        thelen.simulate(SOLEUS.stack([SOLEUS, SOLEUS]), np.linspace(0, 0.1, 3), 0.5, 0.3, initial_activation=[0.5, 1.2])
    assert (info.value.field, info.value.index, info.value.value) == ("initial_activation", (1,), 1.2)
    with pytest.raises(InputError) as info:
        thelen.evaluate(SOLEUS, 0.5, 0.05, 0.3j)
    assert info.value.field == "mtu_length" and isinstance(info.value, ValueError)


# -- reliability (docs/reliability.md): typed errors naming the argument and its value -------------
@pytest.mark.parametrize("dt,words", [("0.001", r"dt: got '0.001' \(str\)"), (True, "dt: got the bool True"),
                                      (None, "dt: got None"), (1j, "dt: got 1j")])
def test_muscles_step_refuses_a_dt_that_is_no_number(dt, words):
    # was: a TypeError without the argument's name, and True taken as a 1 s step
    m = thelen.Muscles(UNPENNATED, activation=0.5, mtu_length=0.3)
    with pytest.raises(InputError, match=words) as info:
        m.step(dt, 0.5, 0.3)
    assert info.value.field == "dt" and m.time == 0.0
    with pytest.raises(InputError, match="excitation: got a bool"):
        m.step(0.001, True, 0.3)


def test_muscles_set_state_refuses_values_beyond_float64_and_bools():
    m = thelen.Muscles(UNPENNATED, activation=0.5, mtu_length=0.3)
    with pytest.raises(InputError, match="activation: an integer of 401 digits is beyond the float64 range") as info:
        m.set_state(activation=10**400)  # was: OverflowError
    assert info.value.field == "activation"
    with pytest.raises(InputError, match="fiber_length: got the bool value True"):
        m.set_state(fiber_length=True)
    with pytest.raises(InputError, match="time must be a finite number"):
        m.set_state(time=True)


def test_samplers_refuse_a_huge_n_before_any_draw():
    from thelen import sampling

    # was: NumPy's "Maximum allowed dimension exceeded"
    for sampler in (sampling.uniform, sampling.normal):
        with pytest.raises(MemoryError, match=r"n = an integer of 31 digits parameter sets: the result would take"):
            sampler(thelen.MuscleParams(), {"flen": 0.1}, 10**30, rng=1)
    with pytest.raises(InputError, match="n: the number of sets must be an integer >= 1"):
        sampling.uniform(thelen.MuscleParams(), {"flen": 0.1}, True)


def test_a_failure_is_dated_at_its_last_finite_output():
    t = np.linspace(0, 0.01, 6)
    lmt = thelen.Signal.linear([0, 0.01], [0.30, 0.05])
    r = thelen.simulate(UNPENNATED, t, 0.5, lmt, on_failure="return")
    ok = np.isfinite(r.activation)
    t_status = float(r.status[0].split("t = ")[1].split(" s")[0])
    assert not r.success and t_status == t[ok][-1]  # was: a time past the last finite output
    assert "after this last finite output" in r.status[0] or not (~ok).any()
