"""The lean call path of ``thelen.simulate`` (issue 11): a trivial call hands
the core one array of parameters and plain floats, makes a bounded number of
calls, and gives the bits of the general path; the checks at the edges of
its fast paths are those of the general path."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

import thelen
from thelen import simulation
from thelen.errors import InputError, SimulationError

SOLEUS = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.43633231)
SOLEUS4 = thelen.MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                               pennation_angle_at_optimal=0.43633231)
T2 = np.array([0.0, 1e-3])


def same_bits(a, b):
    assert list(a.keys()) == list(b.keys())
    for k in a.keys():
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes(), k
    for k in a.stats.keys():
        x, y = np.asarray(a.stats[k]), np.asarray(b.stats[k])
        assert x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes(), k
    assert a.status == b.status


class Recorder:
    """Stands in for thelen._core in thelen.simulation, recording the arguments of simulate."""

    def __init__(self, core):
        self._core = core
        self.args = None

    def simulate(self, *args):
        self.args = args
        return self._core.simulate(*args)

    def __getattr__(self, name):
        return getattr(self._core, name)


@pytest.mark.parametrize("params", [SOLEUS, SOLEUS4], ids=["opensim2", "opensim4"])
def test_trivial_call_hands_the_core_lean_forms(params, monkeypatch):
    rec = Recorder(simulation._core)
    monkeypatch.setattr(simulation, "_core", rec)
    thelen.simulate(params, T2, 0.5, 0.3)
    (formulation, p, n, t, exc, mtu, a0, l0, rtol, atol, atol_l, h_max, max_steps, events, threads, wanted) = rec.args
    assert formulation == params.formulation and n == 1 and t is T2
    assert type(p) is np.ndarray and p.shape == (len(params.FIELDS),)
    assert p.tolist() == [float(getattr(params, k)) for k in params.FIELDS]
    assert (exc, mtu) == (0.5, 0.3) and type(exc) is float and type(mtu) is float
    assert math.isnan(a0) and math.isnan(l0)  # the default start
    assert (rtol, atol, atol_l, h_max, max_steps, events, threads, wanted) == (1e-8, 1e-10, 1e-10 * 0.05, math.inf, 1_000_000, True, None, None)


def test_trivial_call_makes_few_calls():
    """A work bound of the lean path: the Python functions and builtins one trivial call runs
    (21 today; 70 before the lean path of issue 11)."""
    thelen.simulate(SOLEUS, T2, 0.5, 0.3)  # (the parameters' packed form is cached from here on)
    calls = []

    def profile(frame, event, arg):
        if event in ("call", "c_call"):
            calls.append((event, frame.f_code.co_name if event == "call" else getattr(arg, "__name__", repr(arg))))

    sys.setprofile(profile)
    try:
        thelen.simulate(SOLEUS, T2, 0.5, 0.3)
    finally:
        sys.setprofile(None)
    calls = calls[:-1]  # (setprofile itself)
    assert len(calls) <= 25, calls
    assert sum(1 for e, name in calls if e == "c_call" and name == "simulate") == 1


@pytest.mark.parametrize("params", [SOLEUS, SOLEUS4], ids=["opensim2", "opensim4"])
def test_lean_forms_give_the_bits_of_the_general_path(params):
    t = np.linspace(0.0, 0.3, 31)
    lean = thelen.simulate(params, t, 0.5, 0.3)
    one = params.replace(**{k: [float(getattr(params, k))] for k in params.FIELDS})  # a set of 1: the columns' path
    for general in (
        thelen.simulate(params, t, thelen.Signal.constant(0.5), thelen.Signal.constant(0.3)),
        thelen.simulate(params, t, np.float64(0.5), np.float64(0.3)),
        thelen.simulate(params, t, 0.5, 0.3, initial_activation=np.array(0.5)),
        thelen.simulate(params, t, 0.5, 0.3, rtol=1e-8, atol=1e-10, h_max=None, max_steps=np.int64(1_000_000)),
    ):
        same_bits(lean, general)
    as_set = thelen.simulate(one, t, 0.5, 0.3)
    for k in lean.keys():
        assert as_set[k].shape == (1, t.size) and as_set[k][0].tobytes() == lean[k].tobytes(), k
    # the same start given as floats or arrays
    a0, l0 = 0.2, float(lean.fiber_length[0])
    same_bits(thelen.simulate(params, t, 0.5, 0.3, initial_activation=a0, initial_fiber_length=l0),
              thelen.simulate(params, t, 0.5, 0.3, initial_activation=np.array([a0]), initial_fiber_length=np.array([l0])))


def test_stats_and_arrays():
    r = thelen.simulate(SOLEUS, T2, 0.5, 0.3)
    assert r.success and r.status == ["success"]
    for k in ("n_accepted", "n_rejected", "n_fev", "n_events", "n_segments"):
        assert r.stats[k].dtype == np.int64 and r.stats[k].shape == ()
    assert int(r.stats["n_fev"]) > 0 and r.tendon_force.flags.writeable and r.tendon_force.shape == (2,)
    n3 = SOLEUS.replace(max_isometric_force=[3549.0, 1000.0, 500.0])
    r3 = thelen.simulate(n3, T2, 0.5, 0.3)
    assert r3.stats["n_fev"].shape == (3,) and r3.stats["n_fev"].dtype == np.int64 and r3.tendon_force.shape == (3, 2)
    assert r3.status == ["success"] * 3


def test_one_muscle_failing_among_constants():
    """The status of a set where one muscle fails (its statuses and the raised error as before)."""
    p = thelen.MuscleParams(max_isometric_force=[3549.0, 1000.0, 500.0], optimal_fiber_length=[0.05, 0.1, 0.08],
                            tendon_slack_length=[0.25, 0.2, 0.3])
    t = np.linspace(0.0, 0.1, 5)
    r = thelen.simulate(p, t, 0.4, 0.3, on_failure="return")
    assert r.status[:2] == ["success", "success"] and r.status[2].startswith("failed at the start, t = 0.0 s: ")
    assert not r.success and np.isnan(r.fiber_length[2]).all() and np.isfinite(r.fiber_length[:2]).all()
    with pytest.raises(SimulationError) as e:
        thelen.simulate(p, t, 0.4, 0.3, names=["a", "b", "c"])
    assert e.value.index == 2 and "c: failed at the start" in str(e.value) and e.value.result.status == r.status


@pytest.mark.parametrize("u", [0.0, 1.0, 1])
def test_excitation_at_the_ends_of_its_range(u):
    r = thelen.simulate(SOLEUS, T2, u, 0.3)
    assert r.success and r.excitation.tolist() == [float(u)] * 2


@pytest.mark.parametrize("u", [1.0000000000000002, -5e-324, 2])
def test_excitation_just_outside_its_range(u):
    with pytest.raises(InputError) as e:
        thelen.simulate(SOLEUS, T2, u, 0.3)
    assert e.value.field == "excitation" and e.value.value == float(u)


@pytest.mark.parametrize("params", [SOLEUS, SOLEUS4], ids=["opensim2", "opensim4"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", ["excitation", "mtu_length"])
def test_non_finite_constants(params, value, name):
    args = {"excitation": 0.5, "mtu_length": 0.3, name: value}
    with pytest.raises(ValueError, match=f"^{name}: "):
        thelen.simulate(params, T2, args["excitation"], args["mtu_length"])


@pytest.mark.parametrize("lmt", [0.0, -0.3, 5e-324])
def test_mtu_length_not_positive(lmt):
    with pytest.raises(InputError) as e:
        thelen.simulate(SOLEUS, T2, 0.5, lmt)
    assert e.value.field == "mtu_length"


@pytest.mark.parametrize("size", [3, simulation._SMALL_T, simulation._SMALL_T + 1, 50])
def test_output_times_checked_small_and_large(size):
    """The output times' checks (plain Python for a few times, NumPy's for more) refuse the same."""
    t = np.linspace(0.0, 1e-3, size)
    assert thelen.simulate(SOLEUS, t, 0.5, 0.3).success
    bad = t.copy()
    bad[1] = np.nan
    with pytest.raises(InputError) as e:
        thelen.simulate(SOLEUS, bad, 0.5, 0.3)
    assert (e.value.field, e.value.index, e.value.expected) == ("t", (1,), "finite")
    bad = t.copy()
    bad[-1] = bad[-2]
    with pytest.raises(InputError) as e:
        thelen.simulate(SOLEUS, bad, 0.5, 0.3)
    assert (e.value.field, e.value.index, e.value.expected) == ("t", (size - 1,), "strictly increasing")
    bad = t.copy()
    bad[-1] = np.inf
    with pytest.raises(InputError) as e:
        thelen.simulate(SOLEUS, bad, 0.5, 0.3)
    assert (e.value.field, e.value.index) == ("t", (size - 1,))


def test_output_times_signed_zeros_and_other_layouts():
    with pytest.raises(InputError) as e:
        thelen.simulate(SOLEUS, np.array([-0.0, 0.0]), 0.5, 0.3)
    assert e.value.expected == "strictly increasing"
    ref = thelen.simulate(SOLEUS, T2, 0.5, 0.3)
    for t in (np.linspace(0.0, 1e-3, 3)[::2], T2.astype(">f8"), T2.astype(np.float32).astype(np.float64), [0.0, 1e-3]):
        same_bits(thelen.simulate(SOLEUS, t, 0.5, 0.3), ref)


def test_options_beside_the_defaults_are_checked():
    """The defaults are checked inline; everything else goes through check_options, as before."""
    for kw, match in (({"rtol": 1e-14}, "rtol"), ({"rtol": np.nan}, "rtol"), ({"rtol": True}, "rtol"), ({"max_steps": 1_000_000.0}, "max_steps"),
                      ({"max_steps": 0}, "max_steps"), ({"events": 1}, "events"), ({"events": np.True_}, None),
                      ({"h_max": 0.0}, "h_max"), ({"atol": -1.0}, "atol")):
        if match is None:
            assert thelen.simulate(SOLEUS, T2, 0.5, 0.3, **kw).success
        else:
            with pytest.raises(ValueError, match=f"^{match} "):
                thelen.simulate(SOLEUS, T2, 0.5, 0.3, **kw)
