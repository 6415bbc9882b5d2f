"""OpenSim 3.x's Thelen2003Muscle (the "opensim3" and "opensim3.0"
formulations, docs/opensim3.md): each difference from opensim4 against its
formula, everything else opensim4's bit for bit, the 3.1 rule as OpenSim 4.6
driven by the clamped excitation, and OpenSim's own ControllerExample
standard (tests/data/controller_example_os3/, made with 3.0's rule)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import thelen
from thelen.io import read_osim, read_sto

import opensim4_harness as H4

DATA = Path(__file__).parent / "data" / "controller_example_os3"
CLASSES = {"opensim3": thelen.MuscleParams3, "opensim3.0": thelen.MuscleParams30, "opensim4": thelen.MuscleParams4}
# the differing outputs (docs/opensim3.md §3)
DIFFERENT = {"activation_rate", "muscle_stiffness"}


def as_formulation(p: thelen.BaseParams, formulation: str) -> thelen.BaseParams:
    return CLASSES[formulation](**p.as_dict())


# ---------------------------------------------------------------------------
# §2: the activation rules, case by case
# ---------------------------------------------------------------------------
U = np.array([-0.3, 0.0, 0.004, 0.01, 0.0100001, 0.3, 0.5, 0.999, 1.0, 1.2])
A = np.array([-0.2, 0.0, 0.005, 0.01, 0.3, 0.5, 0.9, 1.0, 1.3])
TAU = dict(activation_time_constant=0.01, deactivation_time_constant=0.04)


def rates(formulation, u, a, **kw):
    p = CLASSES[formulation](**TAU, **kw)
    uu, aa = np.meshgrid(u, a, indexing="ij")
    return thelen.derivatives(p, uu, aa, 0.1, 0.3)[0], uu, aa


def test_opensim3_rate_is_opensim4s_at_the_clamped_excitation():
    """3.1-3.3: the 4.x ODE with u replaced by clamp(u, a_min, 1), bit for bit (§2)."""
    r3, uu, aa = rates("opensim3", U, A)
    p4 = thelen.MuscleParams4(**TAU)
    r4 = thelen.derivatives(p4, np.clip(uu, 0.01, 1.0), aa, 0.1, 0.3)[0]
    np.testing.assert_array_equal(r3, r4)
    # a state at a_min never falls; an excitation above 1 drives toward 1, not above
    assert (r3[:, A == 0.01] >= 0).all()
    assert r3[U == 1.2][0, A == 1.0] == 0.0


def test_opensim30_rate_is_the_rescaled_rule():
    """3.0: a_hat = (a_bar - a_min)/(1 - a_min), u_c = clamp(u, 0, 1),
    tau_d multiplied by (0.5 + 1.5 a_hat) (§2), against the formula."""
    for amin in (0.01, 0.05):
        r, uu, aa = rates("opensim3.0", U, A, minimum_activation=amin)
        ab = np.clip(aa, amin, 1.0)
        ahat = (ab - amin) / (1 - amin)
        uc = np.clip(uu, 0.0, 1.0)
        s = 0.5 + 1.5 * ahat
        tau = np.where(uc > ahat, 0.01 * s, 0.04 * s)
        np.testing.assert_allclose(r, (uc - ahat) / tau, rtol=1e-15, atol=0)


def test_opensim30_steady_state():
    """The 3.0 steady state a_min + (1 - a_min) u: 0.0199 at u = 0.01, 0.802 at 0.8."""
    p = thelen.MuscleParams30(**TAU)
    for u in (0.01, 0.3, 0.8):
        a = 0.01 + 0.99 * u
        assert abs(float(thelen.derivatives(p, u, a, 0.1, 0.3)[0])) < 1e-12
    assert math.isclose(0.01 + 0.99 * 0.01, 0.0199)


def test_opensim4_rate_unchanged():
    """4.x's rule uses the excitation as given: -0.12875/s at u = 0 below a_min (docs/opensim4.md §2)."""
    r, _, _ = rates("opensim4", np.array([0.0]), np.array([0.005, -0.05]))
    np.testing.assert_allclose(r, -0.12875, rtol=1e-14)


# ---------------------------------------------------------------------------
# §3: everything else is opensim4's
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("formulation", ["opensim3", "opensim3.0"])
def test_every_other_output_is_opensim4s_bit_for_bit(formulation):
    rng = np.random.default_rng(3)
    n = 3000
    P = H4.random_params4(rng, n)
    p4 = thelen.MuscleParams4(**P)
    p3 = CLASSES[formulation](**P)
    a = rng.uniform(-0.1, 1.1, n)
    lm = P["optimal_fiber_length"] * rng.uniform(0.3, 1.6, n)
    lmt = lm + P["tendon_slack_length"] * rng.uniform(0.99, 1.05, n)
    u = rng.uniform(-0.2, 1.2, n)
    v = rng.uniform(-1, 1, n)
    e4 = thelen.evaluate(p4, a, lm, lmt, excitation=u, mtu_speed=v)
    e3 = thelen.evaluate(p3, a, lm, lmt, excitation=u, mtu_speed=v)
    for q in thelen.OUTPUTS_OPENSIM4:
        if q not in DIFFERENT:
            np.testing.assert_array_equal(e3[q], e4[q], err_msg=q)
    # 3.x's series stiffness: k_fAT k_T / (k_fAT + k_T) without 4.5.1's guard (0 where the sum is 0)
    kf, kt = e3.fiber_stiffness_along_tendon, e3.tendon_stiffness
    s = kf + kt
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = np.where(s == 0, 0.0, kf * kt / s)
    np.testing.assert_array_equal(e3.muscle_stiffness, expected)
    guarded = (np.abs(kf * kt) > 0) & (np.abs(s) > thelen.params.SIGNIFICANT_REAL)
    np.testing.assert_allclose(e3.muscle_stiffness[guarded], e4.muscle_stiffness[guarded], rtol=1e-15)
    # the activation rates are the rules' (above)
    np.testing.assert_array_equal(e3.activation_rate, thelen.derivatives(p3, u, a, lm, lmt, v)[0])


def test_series_stiffness_without_the_guard():
    """Where |k_fAT + k_T| <= SignificantReal but not 0, 3.x divides; 4.5.1+ report 0 (§3)."""
    # the fiber clamp: both stiffnesses 0, so K = 0 in both
    p = thelen.MuscleParams3(pennation_angle_at_optimal=0.5)
    lmin = 0.1 * math.sin(0.5) / math.sin(p.maximum_pennation_angle)
    e = thelen.evaluate(p, 0.5, lmin * 0.9, 0.2, excitation=0.5, mtu_speed=0.0)
    assert float(e.fiber_clamped) == 1.0 and float(e.muscle_stiffness) == 0.0


# ---------------------------------------------------------------------------
# simulations: opensim3 is opensim4 at the clamped excitation; OpenSim 4.6 so driven
# ---------------------------------------------------------------------------
SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
UT, UV = [0.0, 0.1, 0.2, 0.35, 0.5], [0.0, 0.0, 1.2, 0.004, 0.6]


def test_simulate_opensim3_is_opensim4_at_the_clamped_excitation():
    t = np.linspace(0.0, 0.5, 201)
    knots = np.linspace(0.0, 0.5, 51)
    lmt = thelen.Signal.cubic(knots, 0.25 + 0.05 * math.cos(0.4363) + 0.002 + 0.03 * np.sin(2 * np.pi * 2 * knots))
    kw = dict(initial_activation=0.01, initial_fiber_length=0.05, rtol=1e-9)
    r3 = thelen.simulate(thelen.MuscleParams3(**SOLEUS), t, thelen.Signal.steps(UT, UV), lmt, **kw)
    r4 = thelen.simulate(thelen.MuscleParams4(**SOLEUS), t, thelen.Signal.steps(UT, np.clip(UV, 0.01, 1.0)), lmt, **kw)
    assert r3.success and r4.success
    for q in r3:
        if q not in ("excitation", "muscle_stiffness"):
            np.testing.assert_array_equal(r3[q], r4[q], err_msg=q)
    assert r3.activation.min() >= 0.01 and r3.activation.max() <= 1.0


@pytest.mark.skipif(not H4.AVAILABLE, reason="the opensim Python package (4.6) is not installed: no OpenSim to compare with")
def test_opensim3_is_opensim46_driven_by_the_clamped_excitation():
    """OpenSim 4.6 at accuracy 1e-10 fed clamp(u, a_min, 1) (docs/opensim3.md §2), 0.5 s: 1e-6 relative."""
    t_out = np.linspace(0.0, 0.5, 101)
    amp, omega, offset = 0.048, 2 * np.pi * 2, 0.25 + 0.05 * math.cos(0.4363) + 0.002
    knots = np.linspace(0.0, 0.5, 251)
    p3 = thelen.MuscleParams3(**SOLEUS)
    lmt = thelen.Signal.cubic(knots, offset + amp * np.sin(omega * knots))
    lm0 = float(thelen.equilibrium_fiber_length(p3, 0.01, float(lmt(0.0))))
    ours = thelen.simulate(p3, t_out, thelen.Signal.steps(UT, UV), lmt, initial_activation=0.01, initial_fiber_length=lm0, rtol=1e-11)
    clamped = list(np.clip(UV, 0.01, 1.0))
    # ControlLinear steps: node i+1 holds on (t_i, t_i+1]; OpenSim's PiecewiseConstantFunction holds node i on [t_i, t_i+1)
    theirs = H4.simulate4(thelen.MuscleParams4(**SOLEUS).as_dict(), t_out, ("steps", UT, clamped[1:] + clamped[-1:]),
                          ("sine", amp, omega, 0.0, offset), (0.01, lm0), accuracy=1e-10)
    np.testing.assert_allclose(ours.fiber_length, theirs["fiber_length"], rtol=1e-6)
    np.testing.assert_allclose(ours.tendon_force, theirs["tendon_force"], rtol=1e-6, atol=1e-6 * ours.tendon_force.max())
    np.testing.assert_allclose(ours.activation, theirs["activation"], rtol=1e-6, atol=1e-9)


def test_zero_excitation_stretches_give_each_releases_activation():
    """A tug-of-war-like drive: 0.4 for 0.2 s, 0 for 0.6 s, 0.3 for 0.2 s (§2):
    4.x's state falls at -0.12875/s below a_min, 3.1-3.3's is held at a_min,
    3.0's settles at a_min + (1 - a_min) u."""
    u = thelen.Signal.steps([0.0, 0.2, 0.8, 1.0], [0.4, 0.4, 0.0, 0.3])
    t = np.linspace(0.0, 1.0, 1001)
    runs = {f: thelen.simulate(CLASSES[f](**TAU), t, u, 0.3, initial_activation=0.01, initial_fiber_length=0.1, rtol=1e-10)
            for f in CLASSES}
    a = {f: r.activation for f, r in runs.items()}
    late = (t > 0.6) & (t <= 0.8)
    # 4.x: linear fall at (0 - a_min)(0.5 + 1.5 a_min)/tau_d; reported activation a_min
    slope = np.diff(a["opensim4"][late]) / np.diff(t[late])
    np.testing.assert_allclose(slope, -0.12875, rtol=1e-6)
    assert a["opensim4"][t <= 0.8].min() < -0.02
    np.testing.assert_array_equal(runs["opensim4"].clamped_activation[late], 0.01)
    # 3.1-3.3: never below a_min, approaching it (rate (0.5 + 1.5 a_min)/tau_d = 12.9/s) in the zero stretch
    assert a["opensim3"].min() >= 0.01
    assert 0 < a["opensim3"][t == 0.8][0] - 0.01 < 2e-4
    assert abs(a["opensim3"][t == 0.2][0] - 0.4) < 1e-6
    # 3.0: its own steady states
    assert abs(a["opensim3.0"][t == 0.2][0] - (0.01 + 0.99 * 0.4)) < 1e-6
    assert abs(a["opensim3.0"][t == 0.8][0] - 0.01) < 1e-5
    # re-excitation: 4.x's state first climbs back to a_min, so 1 ms later its activation is 3x behind
    i = np.flatnonzero(t > 0.8)[0]
    assert a["opensim4"][i - 1] < -0.03 and a["opensim4"][i] < a["opensim3"][i] / 2 < a["opensim3.0"][i] / 2


# ---------------------------------------------------------------------------
# §4: OpenSim 3.x's initialisation
# ---------------------------------------------------------------------------
def converged_opensim_length(p, a, lmt, vmt=0.0) -> float:
    """OpenSim's initialisation's fiber length, NaN where it did not converge (a warning or an error)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        try:
            lm = float(thelen.equilibrium_fiber_length(p, a, lmt, vmt, method="opensim"))
        except thelen.EquilibriumError:
            return math.nan
    return math.nan if caught else lm


def test_opensim_initialisation_agrees_with_4x_where_both_converge():
    """On 1,000 random states at rest (v_MT = 0) the converged lengths of 3.x
    and 4.x agree within the tolerance (§4); 3.x converges on almost all."""
    rng = np.random.default_rng(7)
    n = 1000
    P = H4.random_params4(rng, n)
    a = rng.uniform(0, 1, n)
    lmt = P["tendon_slack_length"] + P["optimal_fiber_length"] * rng.uniform(0.2, 1.8, n)
    got = {f: np.array([converged_opensim_length(CLASSES[f](**{k: v[i] for k, v in P.items()}), a[i], lmt[i]) for i in range(n)])
           for f in ("opensim3", "opensim4")}
    ok = np.isfinite(got["opensim3"]) & np.isfinite(got["opensim4"])
    assert ok.sum() > 0.97 * n
    assert (np.abs(got["opensim3"] - got["opensim4"])[ok] / P["optimal_fiber_length"][ok]).max() < 1e-7


def test_opensim_initialisation_failure_is_the_optimal_length_with_a_warning():
    """3.x warned and went on with l_o where 200 iterations did not converge
    (4.x throws): a state where 3.x's full Newton steps fail (found by a search)."""
    p = dict(optimal_fiber_length=0.2541867081312356, tendon_slack_length=0.14345218750913247, pennation_angle_at_optimal=0.0)
    args = (0.07927957854319856, 0.41823234536139176, -1.229368341246092)
    found = None
    for f in ("opensim3", "opensim3.0"):
        with pytest.warns(RuntimeWarning, match="set the optimal fiber length"):
            found = float(thelen.equilibrium_fiber_length(CLASSES[f](**p), *args, method="opensim"))
        assert found == p["optimal_fiber_length"]


def test_opensim_initialisation_at_the_minimum_length_warns():
    """A unit shorter than its tendon: 3.x stops after 10 hits of l_min and sets l_min, with a message (§4)."""
    p = thelen.MuscleParams3(pennation_angle_at_optimal=0.3)
    lmin = 0.1 * math.sin(0.3) / math.sin(p.maximum_pennation_angle)
    with pytest.warns(RuntimeWarning, match="minimum fiber length"):
        got = float(thelen.equilibrium_fiber_length(p, 0.5, 0.15, 0.0, method="opensim"))
    assert got == pytest.approx(lmin, rel=1e-15)


def test_opensim2_has_no_opensim_initialisation():
    with pytest.raises(ValueError, match="OpenSim 3.x or 4.x"):
        thelen.equilibrium_fiber_length(thelen.MuscleParams(), 0.5, 0.3, method="opensim")


# ---------------------------------------------------------------------------
# §6: OpenSim's ControllerExample standard
# ---------------------------------------------------------------------------
def block_lengths(states) -> list[np.ndarray]:
    """The two straight paths' lengths from the block's free-joint pose (docs/opensim3.md §6)."""
    q = {k: states.column("blockToGround_" + k) for k in
         ("xRotation", "yRotation", "zRotation", "xTranslation", "yTranslation", "zTranslation")}

    def rot(axis, x):
        c, s, o, z = np.cos(x), np.sin(x), np.ones_like(x), np.zeros_like(x)
        return {"x": [[o, z, z], [z, c, -s], [z, s, c]], "y": [[c, z, s], [z, o, z], [-s, z, c]],
                "z": [[c, -s, z], [s, c, z], [z, z, o]]}[axis]

    r = np.einsum("ijn,jkn->ikn", np.einsum("ijn,jkn->ikn", np.array(rot("x", q["xRotation"])), np.array(rot("y", q["yRotation"]))),
                  np.array(rot("z", q["zRotation"])))
    origin = np.array([q["xTranslation"], 0.05 + q["yTranslation"], q["zTranslation"]])
    out = []
    for ground, block in (((0, 0.05, -0.35), (0, 0, -0.05)), ((0, 0.05, 0.35), (0, 0, 0.05))):
        point = origin + np.einsum("ijn,j->in", r, np.array(block, dtype=float))
        out.append(np.linalg.norm(point - np.array(ground, dtype=float)[:, None], axis=0))
    return out


@pytest.fixture(scope="module")
def standard():
    states = read_sto(DATA / "std_tugOfWar_states.sto")
    controls = read_sto(DATA / "std_tugOfWar_controls.sto")
    model = read_osim(DATA / "tugOfWar_model_ThelenOnly.osim")
    runs = {}
    for f in CLASSES:
        m = read_osim(DATA / "tugOfWar_model_ThelenOnly.osim", formulation=f)
        for name, lmt in zip(("muscle1", "muscle2"), block_lengths(states)):
            r = thelen.simulate(m.muscles[name], states.time, thelen.Signal.linear(controls.time, controls.column(name)),
                                thelen.Signal.cubic(states.time, lmt), initial_activation=0.01, initial_fiber_length=0.2, rtol=1e-10)
            assert r.success
            runs[f, name] = (np.abs(r.activation - states.column(name + ".activation")).max(),
                             np.abs(r.fiber_length - states.column(name + ".fiber_length")).max(), r.activation.min(), r.stats)
    return model, runs


def test_standard_model_is_read_as_opensim3(standard):
    model, _ = standard
    assert {model.formulation[m][0] for m in ("muscle1", "muscle2")} == {"opensim3"}
    assert "cannot tell" in model.formulation["muscle1"][1]


def test_opensim30_reproduces_the_standard(standard):
    """3.0's rule: activation within 5e-7 and fiber length within 1e-7 m of the
    standard on all 3312 rows (it was generated at integration accuracy 1e-8)."""
    _, runs = standard
    for m in ("muscle1", "muscle2"):
        da, dl, amin, stats = runs["opensim3.0", m]
        assert da < 5e-7 and dl < 1e-7, (m, da, dl)
        assert amin >= 0.01 - 1e-12
        assert int(stats["n_fev"]) < 40_000  # work bounded


def test_other_rules_do_not_reproduce_the_standard(standard):
    _, runs = standard
    # 3.1-3.3: held at a_min like the standard, off elsewhere by up to 0.021
    assert 5e-3 < runs["opensim3", "muscle1"][0] < 2e-2 and 1e-2 < runs["opensim3", "muscle2"][0] < 3e-2
    assert runs["opensim3", "muscle1"][2] >= 0.01 - 1e-12
    # 4.x: muscle1's state falls to -0.10 where the standard holds 0.0100
    assert runs["opensim4", "muscle1"][0] > 0.1 and runs["opensim4", "muscle1"][2] < -0.1
