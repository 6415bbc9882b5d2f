"""thelen.Muscles, the co-simulation stepper: equal to simulate on the same
piecewise-linear inputs, exact copies and pickles, all-or-nothing failures."""

import copy
import pickle

import numpy as np
import pytest

import thelen

KW = dict(max_isometric_force=[3549.0, 1500.0, 800.0], optimal_fiber_length=[0.05, 0.1, 0.08],
          tendon_slack_length=[0.25, 0.2, 0.1], pennation_angle_at_optimal=[0.43633231, 0.1, 0.0])
SETS = {"opensim2": thelen.MuscleParams(**KW), "opensim4": thelen.MuscleParams4(**KW), "opensim3": thelen.MuscleParams3(**KW),
        "opensim3.0": thelen.MuscleParams30(**KW)}
ALL = ["opensim2", "opensim4", "opensim3", "opensim3.0"]
LMT0 = np.array([0.30, 0.30, 0.18])


def inputs(k=200, dt=1e-3, low=0.05):
    """Knot times, lengths (3, K+1) and excitations held on each step (3, K)."""
    t = np.arange(k + 1) * dt
    lmt = LMT0[:, None] + 0.01 * np.sin(2 * np.pi * 3 * t + np.array([0.0, 1.0, 2.0])[:, None])
    u = np.where((t[:-1] > 0.05) & (t[:-1] < 0.12), 0.9, low) * np.ones((3, 1))
    return t, lmt, u


@pytest.mark.parametrize("formulation", ALL)
def test_steps_equal_simulate_on_the_same_piecewise_linear_inputs(formulation):
    p = SETS[formulation]
    t, lmt, u = inputs(low=0.0 if formulation.startswith("opensim3") else 0.05)  # 3.x: below a_min, where the rules differ
    dt = t[1] - t[0]
    m = thelen.Muscles(p, activation=0.05, mtu_length=lmt[:, 0], rtol=1e-10, outputs=["tendon_force", "fiber_length"])
    l0 = m.fiber_length
    got = np.empty((2, 3, t.size - 1))
    fev = []
    for k in range(t.size - 1):
        speed = (lmt[:, k + 1] - lmt[:, k]) / dt
        got[:, :, k] = m.step(dt, u[:, k], lmt[:, k], speed)
        fev.append(m.last_stats["n_fev"])
    # the same inputs as signals: the length linear through the knots, the excitation as steps
    exc = thelen.Signal.steps(t, np.concatenate([u[:, :1], u], axis=1))
    r = thelen.simulate(p, t, exc, thelen.Signal.linear(t, lmt), initial_activation=0.05, initial_fiber_length=l0, rtol=1e-10)
    np.testing.assert_allclose(got[1], r.fiber_length[:, 1:], rtol=1e-9, atol=0)
    scale = np.abs(r.tendon_force).max(axis=1, keepdims=True)
    assert np.abs(got[0] - r.tendon_force[:, 1:]).max() / scale.max() < 1e-8
    np.testing.assert_allclose(m.time, t[-1], rtol=1e-12)
    # the work of simulate on the same knots (each a segment there too), step sizes carried over
    assert sum(fev) <= 1.02 * int(r.stats["n_fev"].sum()), (sum(fev), int(r.stats["n_fev"].sum()))


def test_outputs_into_out_without_allocation():
    m = thelen.Muscles(SETS["opensim4"], activation=0.1, mtu_length=LMT0, outputs=["tendon_force", "activation"])
    out = np.empty((2, 3))
    r = m.step(1e-3, 0.5, LMT0, 0.0, out=out)
    assert r is out and np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[1], m.activation)
    one = thelen.Muscles(SETS["opensim4"], activation=0.1, mtu_length=LMT0)
    o1 = np.empty(3)
    assert one.step(1e-3, 0.5, LMT0, 0.0, out=o1) is o1
    with pytest.raises(ValueError, match="out: expected a writeable, C-contiguous float64 array of shape"):
        one.step(1e-3, 0.5, LMT0, 0.0, out=np.empty(4))


@pytest.mark.parametrize("formulation", ALL)
def test_copy_and_pickle_continue_exactly(formulation):
    m = thelen.Muscles(SETS[formulation], activation=0.2, mtu_length=LMT0)
    for _ in range(10):
        m.step(1e-3, 0.8, LMT0, 0.01)
    c, d, q = m.copy(), copy.deepcopy(m), pickle.loads(pickle.dumps(m))
    a = [x.step(2e-3, 0.3, LMT0 + 0.001, -0.02) for x in (m, c, d, q)]
    for x in a[1:]:
        np.testing.assert_array_equal(x, a[0])
    assert q.time == m.time and np.array_equal(q.fiber_length, m.fiber_length)


def test_opensim3_steps_are_opensim4_at_the_clamped_excitation():
    """The stepper's "opensim3" at u is its "opensim4" at clamp(u, a_min, 1), bit for bit (the
    3.1-3.3 ODE is 4.x's at the clamped excitation, docs/opensim3.md), and "opensim3.0" differs."""
    t, lmt, u = inputs(k=60, low=0.0)
    u = u + np.array([[0.0], [0.5], [-0.2]])  # above 1, below 0
    dt = t[1] - t[0]
    m3 = thelen.Muscles(SETS["opensim3"], activation=0.05, mtu_length=lmt[:, 0], outputs=["tendon_force", "activation"])
    m4 = thelen.Muscles(SETS["opensim4"], activation=0.05, mtu_length=lmt[:, 0], outputs=["tendon_force", "activation"])
    m30 = thelen.Muscles(SETS["opensim3.0"], activation=0.05, mtu_length=lmt[:, 0], outputs=["tendon_force", "activation"])
    assert m3.formulation == "opensim3" and m30.formulation == "opensim3.0"
    for k in range(t.size - 1):
        speed = (lmt[:, k + 1] - lmt[:, k]) / dt
        g3 = m3.step(dt, u[:, k], lmt[:, k], speed)
        g4 = m4.step(dt, np.clip(u[:, k], 0.01, 1.0), lmt[:, k], speed)
        g30 = m30.step(dt, u[:, k], lmt[:, k], speed)
        assert np.array_equal(g3, g4), k
    assert m3.activation.min() >= 0.01 and not np.array_equal(g30, g3)


def test_reset_returns_to_the_equilibrium():
    p = SETS["opensim4"]
    m = thelen.Muscles(p, activation=0.3, mtu_length=LMT0, time=1.0)
    start = m.fiber_length
    np.testing.assert_array_equal(start, thelen.equilibrium_fiber_length(p, 0.3, LMT0))
    for _ in range(20):
        m.step(1e-3, 1.0, LMT0, 0.0)
    assert not np.allclose(m.fiber_length, start)
    m.reset()
    np.testing.assert_array_equal(m.fiber_length, start)
    assert m.time == 1.0
    m.reset(mtu_length=LMT0 + 0.01, activation=0.5, time=2.0)
    np.testing.assert_array_equal(m.fiber_length, thelen.equilibrium_fiber_length(p, 0.5, LMT0 + 0.01))


def test_one_muscle_and_scalars():
    soleus = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                                 pennation_angle_at_optimal=0.43633231)
    m = thelen.Muscles(soleus, mtu_length=0.3)
    f = m.step(1e-3, 0.5, 0.3, 0.0)
    assert f.shape == (1,) and f[0] > 0 and len(m) == 1
    f = m.step(1e-3, 1, 0.3, 0)  # ints go the slow way, the same meaning
    assert np.isfinite(f[0])


@pytest.mark.parametrize("formulation", ALL)
def test_mtu_speed_defaults_to_zero(formulation):
    """``step(dt, excitation, mtu_length)``: the length held over the step, as ``mtu_speed=0``."""
    m = thelen.Muscles(SETS[formulation], activation=0.05, mtu_length=LMT0, outputs=["tendon_force", "fiber_length"])
    c = m.copy()
    out = np.empty((2, 3))
    for _ in range(5):
        got = m.step(1e-3, 0.5, LMT0)
        want = c.step(1e-3, 0.5, LMT0, 0.0)
        assert np.array_equal(got, want)
    assert m.step(1e-3, 0.5, LMT0, out=out) is out
    assert np.array_equal(out, c.step(1e-3, 0.5, LMT0, 0.0))


def test_bad_input_is_refused_and_a_failure_changes_nothing():
    m = thelen.Muscles(SETS["opensim2"], activation=0.1, mtu_length=LMT0)
    for dt in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(thelen.InputError, match="dt must be finite and > 0") as e:
            m.step(dt, 0.5, LMT0, 0.0)
        assert e.value.field == "dt"
    with pytest.raises(ValueError, match="excitation must be one value, or one per muscle"):
        m.step(1e-3, np.full(4, 0.5), LMT0, 0.0)
    with pytest.raises(thelen.InputError, match="muscle 1: excitation must be in \\[0, 1\\]") as e:
        m.step(1e-3, np.array([0.5, 1.5, 0.5]), LMT0, 0.0)
    assert (e.value.index, e.value.field, e.value.value) == (1, "excitation", 1.5)
    with pytest.raises(thelen.InputError, match="mtu_length"):
        m.step(1e-3, 0.5, LMT0, np.array([0.0, 0.0, -1e3]))  # the unit would end at a negative length
    with pytest.raises(ValueError, match="fiber_length: expected a scalar or 3 values"):
        m.set_state(fiber_length=np.ones(2))
    before = (m.activation, m.fiber_length, m.time)
    short = LMT0.copy()
    short[2] = 0.01  # far shorter than the tendon alone: the tendon length would be negative
    with pytest.raises(thelen.SimulationError, match="muscle 2") as e:
        m.step(1e-3, 0.5, short, 0.0)
    assert e.value.index == 2
    after = (m.activation, m.fiber_length, m.time)
    for x, y in zip(before, after):
        np.testing.assert_array_equal(x, y)
    assert m.failure is not None
    with pytest.raises(thelen.SimulationError, match="a previous step failed"):
        m.step(1e-3, 0.5, LMT0, 0.0)
    with pytest.raises(ValueError, match="cannot pickle"):
        pickle.dumps(m)
    m.set_state()  # a fresh start from the unchanged state
    assert np.all(np.isfinite(m.step(1e-3, 0.5, LMT0, 0.0)))


def test_constructor_errors():
    p = SETS["opensim4"]
    with pytest.raises(ValueError, match="fiber_length: give the initial fiber length, or mtu_length"):
        thelen.Muscles(p)
    with pytest.raises(ValueError, match="outputs"):
        thelen.Muscles(p, mtu_length=LMT0, outputs=["nope"])
    with pytest.raises(ValueError, match="names"):
        thelen.Muscles(p, mtu_length=LMT0, names=["a"])
    with pytest.raises(thelen.InputError, match="fiber_length"):
        thelen.Muscles(p, fiber_length=[0.05, -1.0, 0.05])


def _stepped(p, lmt, u, dt, **kw):
    """Every step's outputs (steps, Q, N) and the final state of ``Muscles(p)`` under lengths (N, K+1), excitations (N, K)."""
    m = thelen.Muscles(p, activation=0.05, mtu_length=lmt[:, 0], outputs=["tendon_force", "fiber_length", "fiber_velocity"], **kw)
    speed = (lmt[:, 1:] - lmt[:, :-1]) / dt
    got = np.array([m.step(dt, np.ascontiguousarray(u[:, k]), np.ascontiguousarray(lmt[:, k]), np.ascontiguousarray(speed[:, k]))
                    for k in range(u.shape[1])])
    return got, m.activation, m.fiber_length, m._core.h_next


def _tiled(p, reps):
    n = int(np.broadcast_shapes(*(np.shape(v) for v in p._values.values()))[0])
    return type(p)(**{f: np.tile(np.broadcast_to(np.asarray(v, dtype=float), (n,)), reps) for f, v in p._values.items()})


@pytest.mark.parametrize("formulation", ALL)
def test_a_muscle_steps_to_the_same_bits_alone_in_any_batch_and_on_any_thread(formulation):
    """Each muscle's numbers depend on its own inputs only: stepped alone, in a set of
    12 (on 1 or 2 threads) or of 300 (the threaded default beyond 256), the same bits."""
    p = _tiled(SETS[formulation], 4)  # 12 muscles
    t, lmt3, u3 = inputs(k=40)
    dt = t[1] - t[0]
    rng = np.random.default_rng(1)
    lmt = np.tile(lmt3, (4, 1)) + 0.002 * rng.standard_normal((12, 1))
    u = np.clip(np.tile(u3, (4, 1)) + 0.1 * rng.uniform(size=(12, 1)), 0.0, 1.0)
    one = [type(p)(**{f: np.asarray(v)[i:i + 1] for f, v in p._values.items()}) for i in range(12)]
    alone = [_stepped(one[i], lmt[i:i + 1], u[i:i + 1], dt, rtol=1e-7) for i in range(12)]
    for threads in (1, 2, None):
        got, a, lm, h = _stepped(p, lmt, u, dt, rtol=1e-7, threads=threads)
        for i, (g1, a1, lm1, h1) in enumerate(alone):
            assert np.array_equal(got[:, :, i], g1[:, :, 0]), (threads, i)
            assert (a[i], lm[i], h[i]) == (a1[0], lm1[0], h1[0])
    big, a, lm, h = _stepped(_tiled(p, 25), np.tile(lmt, (25, 1)), np.tile(u, (25, 1)), dt, rtol=1e-7)
    for i in range(0, 300, 37):
        assert np.array_equal(big[:, :, i], alone[i % 12][0][:, :, 0]) and h[i] == alone[i % 12][3][0]


def test_a_failure_on_threads_names_the_first_muscle_and_changes_nothing():
    p = _tiled(SETS["opensim2"], 20)  # 60 muscles, 2 threads: both draw lanes
    lmt = np.tile(LMT0, 20)
    m = thelen.Muscles(p, activation=0.1, mtu_length=lmt, threads=2)
    m.step(1e-3, 0.5, lmt, 0.0)
    before = (m.activation, m.fiber_length, m.time, m._core.h_next)
    short = lmt.copy()
    short[[41, 44, 58]] = 0.01  # the tendon would be shorter than nothing
    with pytest.raises(thelen.SimulationError, match="muscle 41") as e:
        m.step(1e-3, 0.5, short, 0.0)
    assert e.value.index == 41
    for x, y in zip(before, (m.activation, m.fiber_length, m.time, m._core.h_next)):
        np.testing.assert_array_equal(x, y)


def test_strided_inputs_are_read_as_their_values():
    """A column of an (N, K) array, or a reversed view, steps as its contiguous copy (no NumPy round trip)."""
    p = SETS["opensim4"]
    t, lmt, u = inputs(k=5)
    a, b = (thelen.Muscles(p, activation=0.05, mtu_length=lmt[:, 0]) for _ in range(2))
    for k in range(5):
        got = a.step(1e-3, u[:, k], lmt[:, k], (lmt[::-1, k + 1] - lmt[::-1, k])[::-1] / 1e-3)
        want = b.step(1e-3, u[:, k].copy(), lmt[:, k].copy(), ((lmt[:, k + 1] - lmt[:, k]) / 1e-3).copy())
        assert not u[:, k].flags.c_contiguous and np.array_equal(got, want)
