"""Forward simulation: accuracy in units of the tolerance against an
independent reference, the kinks as events, work bounds, batches, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import thelen
from refsolve import reference_solution

SOLEUS = thelen.MuscleParams(
    max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363
)
L0 = 0.05


def every_switch_scenario():
    """1 s that visits every piece of every curve: u = 0 (activation floor),
    full excitation, slack and stretched tendon, both force-velocity
    extrapolations, the passive curve's linear piece."""
    u = thelen.Signal.steps([0, 0.1, 0.25, 0.45, 0.6, 0.8, 1.0], [0, 0.0, 1.0, 0.0, 0.5, 1.0, 0.01])
    tt = np.linspace(0, 1, 41)
    lmt = thelen.Signal.cubic(tt, 0.25 + L0 * math.cos(0.4363) + 0.005 + 0.045 * np.sin(2 * np.pi * 1.5 * tt))
    return u, lmt


T = np.linspace(0.0, 1.0, 2001)


@pytest.fixture(scope="module")
def reference():
    u, lmt = every_switch_scenario()
    a0 = 0.0
    lm0 = float(thelen.equilibrium_fiber_length(SOLEUS, a0, float(lmt(0.0))))
    a, lm, _ = reference_solution(SOLEUS, T, u, lmt, a0, lm0)
    ev = thelen.evaluate(SOLEUS, np.clip(a, 0, 1), lm, lmt(T), excitation=u(T), mtu_speed=lmt.derivative(T))
    return a, lm, ev.tendon_force


def run(rtol, events=True):
    u, lmt = every_switch_scenario()
    return thelen.simulate(SOLEUS, T, u, lmt, initial_activation=0.0, rtol=rtol, events=events)


def errors(r, reference):
    a, lm, ft = reference
    return (
        np.abs(r.fiber_length - lm).max() / L0,
        np.abs(r.tendon_force - ft).max() / ft.max(),
        np.abs(r.activation - a).max(),
    )


def test_scenario_visits_every_branch():
    r = run(1e-10)
    fce = r.contractile_force / SOLEUS.max_isometric_force
    fa = np.maximum(r.activation, 1e-6) * r.active_force_length
    e, x = r.tendon_strain, r.norm_fiber_length
    for name, mask in {
        "Fce < 0": fce < 0,
        "0 <= Fce < Fa": (fce >= 0) & (fce < fa),
        "Fa <= Fce < 0.95 Fa Flen": (fce >= fa) & (fce < 0.95 * fa * 1.8),
        "Fce >= 0.95 Fa Flen": fce >= 0.95 * fa * 1.8,
        "tendon slack": e <= 0,
        "tendon toe": (e > 0) & (e <= 0.609 * 0.033),
        "tendon linear": e > 0.609 * 0.033,
        "passive linear": x > 1.6,
        "activation below 1e-6": r.activation < 1e-6,
    }.items():
        assert mask.sum() > 20, name
    assert int(r.stats["n_events"]) >= 10


def test_thelen_at_tight_tolerance_equals_reference(reference):
    dl, dft, da = errors(run(1e-12), reference)
    assert dl < 1e-10 and dft < 1e-9 and da < 1e-10


def test_accuracy_at_rtol_1e8_through_every_kink(reference):
    """The issue's bound: fiber length within 1e-7 l0 and tendon force within 1e-6 of its peak."""
    dl, dft, da = errors(run(1e-8), reference)
    assert dl < 1e-7, dl
    assert dft < 1e-6, dft
    assert da < 1e-7, da


def test_error_scales_with_tolerance(reference):
    errs = {rtol: errors(run(rtol), reference) for rtol in (1e-7, 1e-8, 1e-9, 1e-10)}
    for rtol, (dl, dft, da) in errs.items():
        # in units of the tolerance
        assert dl / rtol < 20 and dft / rtol < 200 and da / rtol < 20, (rtol, dl, dft, da)
    dls = [errs[r][0] for r in sorted(errs, reverse=True)]
    assert all(b < a for a, b in zip(dls, dls[1:])), dls


def test_events_are_what_keeps_the_error_scaling(reference):
    with_events = errors(run(1e-10), reference)
    without = errors(run(1e-10, events=False), reference)
    assert with_events[1] < without[1] / 5, (with_events, without)


def test_work_is_bounded():
    r = run(1e-8)
    # measured 2026-12: about 8,000 evaluations for this 1 s through every kink
    assert int(r.stats["n_fev"]) < 12_000, r.stats
    assert int(r.stats["n_rejected"]) < 0.1 * int(r.stats["n_accepted"])


def test_activation_follows_the_closed_form():
    """With steps, da/dt = (u - a)/tau on each piece: a = u + (a0 - u) exp(-t/tau)."""
    u = thelen.Signal.steps([0.0, 0.2, 0.5], [0.3, 0.3, 0.05])
    t = np.linspace(0, 0.5, 501)
    r = thelen.simulate(SOLEUS, t, u, 0.30, rtol=1e-10)
    a0 = 0.3
    exact = np.where(t <= 0.2, 0.3, 0.05 + (0.3 - 0.05) * np.exp(-(t - 0.2) / 0.04))
    assert r.activation[0] == a0
    np.testing.assert_allclose(r.activation, exact, atol=1e-9)


def test_default_initial_state_is_isometric():
    r = thelen.simulate(SOLEUS, [0.0, 0.01], 0.4, 0.30)
    assert r.activation[0] == 0.4
    assert abs(r.fiber_velocity[0]) < 1e-9 * 10 * L0
    assert r.fiber_length[0] == pytest.approx(float(thelen.equilibrium_fiber_length(SOLEUS, 0.4, 0.30)), rel=0, abs=0)


def test_batch_equals_single_solves_bit_for_bit():
    rng = np.random.default_rng(5)
    n = 40  # more than the core's 16 lanes: muscles are integrated in lockstep, lanes refilled
    f0 = 3549.0 * rng.uniform(0.8, 1.2, n)
    params = SOLEUS.replace(max_isometric_force=f0, optimal_fiber_length=0.05 * rng.uniform(0.9, 1.1, n))
    times = np.linspace(0, 0.5, 26)
    exc = thelen.Signal.steps(times, rng.uniform(0.01, 1.0, (n, times.size)))
    lmt = thelen.Signal.cubic(times, 0.295 + 0.01 * np.sin(2 * np.pi * times + rng.uniform(0, 6, (n, 1))))
    t = np.linspace(0, 0.5, 101)
    batch1 = thelen.simulate(params, t, exc, lmt, threads=1)
    batch2 = thelen.simulate(params, t, exc, lmt, threads=2)
    assert batch1.tendon_force.shape == (n, t.size)
    for k in ("activation", "fiber_length", "tendon_force", "fiber_velocity"):
        assert np.array_equal(batch1[k], batch2[k])
    for i in (0, 7, 23, 39):
        one = thelen.simulate(params[i], t, exc.row(i), lmt.row(i))
        for k in ("activation", "fiber_length", "tendon_force"):
            assert np.array_equal(one[k], batch1[k][i]), k


def test_fiber_never_below_muscle_width():
    w = 0.05 * math.sin(0.4363)
    # a fully active fiber against a slack tendon shortens toward alpha = pi/2
    t = np.linspace(0, 0.4, 401)
    lmt = thelen.Signal.linear([0.0, 0.2, 0.4], [0.28, 0.18, 0.26])
    r = thelen.simulate(SOLEUS, t, 1.0, lmt, rtol=1e-8)
    assert r.fiber_length.min() >= w
    assert r.pennation_angle.max() > 1.5
    assert np.isfinite(r.tendon_force).all()
    # started at the width (alpha = pi/2) with a taut tendon and the MTU
    # shortening, the rigid-tendon rule would shorten it further: it stays at w
    lmt = thelen.Signal.linear([0.0, 0.1], [0.26, 0.255])
    r = thelen.simulate(SOLEUS, np.linspace(0, 0.1, 11), 0.5, lmt, initial_fiber_length=w)
    assert r.fiber_length.min() >= w
    assert r.pennation_angle[0] == np.pi / 2 and r.fiber_velocity[0] == 0.0


# --- failures are reported -----------------------------------------------------
def test_too_many_steps_is_reported():
    u, lmt = every_switch_scenario()
    with pytest.raises(thelen.SimulationError, match="more than 50 steps") as info:
        thelen.simulate(SOLEUS, T, u, lmt, max_steps=50)
    res = info.value.result
    assert res.status[0] != "success" and np.isnan(res.fiber_length[-1])
    ret = thelen.simulate(SOLEUS, T, u, lmt, max_steps=50, on_failure="return")
    assert not ret.success and "more than 50 steps" in ret.status[0]


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(t=[0.0, 0.2, 0.1]), "strictly increasing"),
        (dict(t=[0.0, math.nan]), "finite"),
        (dict(t=[0.0]), "at least 2"),
        (dict(t=[0.0, 2.0]), "outside the signal's span"),
        (dict(rtol=0.0), "rtol"),
        (dict(rtol=1e-20), "rtol"),
        (dict(atol=-1.0), "atol"),
        (dict(excitation=1.5), "excitation: values must be in"),
        (dict(mtu_length=-0.3), "mtu_length: values must be"),
        (dict(excitation=thelen.Signal.constant([0.5] * 3), mtu_length=thelen.Signal.constant([0.3] * 2)), "disagree on the number"),
        (dict(excitation=np.full((3, 5), 0.5)), "expected a Signal"),
        (dict(initial_activation=2.0), "initial_activation"),
        (dict(initial_fiber_length=-0.05), "initial_fiber_length"),
        (dict(max_steps=0), "max_steps"),
    ],
)
def test_bad_input(kw, match):
    args = dict(t=[0.0, 0.5], excitation=0.5, mtu_length=thelen.Signal.linear([0.0, 1.0], [0.3, 0.31]))
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        thelen.simulate(SOLEUS, **args)


def test_signal_bad_times():
    with pytest.raises(ValueError, match="strictly increasing"):
        thelen.Signal.cubic([0.0, 0.0, 1.0], [1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        thelen.Signal.linear([0.0, math.inf], [1, 2])
    with pytest.raises(ValueError, match="shape"):
        thelen.Signal.steps([0.0, 1.0], [1, 2, 3])
