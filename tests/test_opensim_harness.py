"""Checks of the OpenSim harness, and of ``thelen.reference`` against OpenSim.

Everything that needs OpenSim is skipped cleanly when ``opensim`` is not
importable (``pytest.importorskip``); the import test of the harness itself
runs everywhere.

Tolerances. States are compared to ``1e-10`` relative with an absolute floor
of ``1e-10`` times each quantity's scale (F0 for forces, Vmax*l0 for fiber
velocities, 1/tau_act for activation rates). The two linear extrapolations of
the inverse force-velocity relation are secants over a width of ``eps = 1e-6``
(times Fa*Flen above), so *both* implementations carry a rounding error there
of about ``u * |fv| / |fv1 - fv0|`` relative in the slope -- up to ~1e-10
when the activation is floored (Fa ~ 1e-6). For those two branches only, the
tolerance adds that first-order rounding bound (computed per state from the
seed formulas, see ``_secant_rounding_bound``); the test reports how often and
by how much the plain 1e-10 criterion alone is exceeded, and checks that
everything else meets it.
"""

from __future__ import annotations

import subprocess
import sys
import os

import numpy as np

import thelen
import pytest

import opensim_harness as H

HERE = os.path.dirname(os.path.abspath(__file__))
PYTHON_DIR = os.path.join(os.path.dirname(HERE), "python")


def test_harness_imports_without_opensim():
    """The module imports with ``opensim`` blocked and says so in ``AVAILABLE``."""
    code = (
        "import sys; sys.modules['opensim'] = None\n"
        "import opensim_harness as H\n"
        "assert H.AVAILABLE is False, H.AVAILABLE\n"
        "try:\n    H.OsimMuscle()\nexcept H.OpenSimUnavailable:\n    print('ok')\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PYTHON_DIR, HERE]))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


osim = pytest.importorskip("opensim", reason="OpenSim 4.6 Python bindings are not installed")

from thelen import FIELDS, MuscleParams  # noqa: E402
from thelen import reference as R  # noqa: E402

U = np.finfo(float).eps / 2  # unit roundoff
EPS = R.EPSILON

from states import RANGES  # noqa: E402  (the random parameter ranges of the core-vs-reference tests)


def _random_params(rng):
    return {k: float(rng.uniform(*RANGES[k])) for k in FIELDS}


def _random_states(rng, p, n):
    """n states: activation 0 / <1e-6 / 1 / uniform; lM/l0 in [0.4, 1.8] above the width; eT in [-0.02, 0.08]."""
    kind = rng.integers(0, 6, n)
    a = rng.uniform(0.0, 1.0, n)
    a = np.where(kind == 0, 0.0, np.where(kind == 1, 10.0 ** rng.uniform(-10, -6, n), np.where(kind == 2, 1.0, a)))
    l0 = p["optimal_fiber_length"]
    w = l0 * np.sin(p["pennation_angle_at_optimal"])
    lo = max(0.4, 1.001 * w / l0)
    lm = rng.uniform(lo, 1.8, n) * l0
    cos = np.sqrt(1.0 - (w / lm) ** 2)
    e_t = rng.uniform(-0.02, 0.08, n)
    lmt = lm * cos + p["tendon_slack_length"] * (1.0 + e_t)
    u = rng.uniform(0.0, 1.0, n)
    u = np.where(rng.integers(0, 5, n) == 0, a, u)  # u == a: the activation-rate switch
    v = rng.uniform(-0.5, 0.5, n)  # only used at the singular pennation
    return a, lm, lmt, u, v


def _secant_rounding_bound(p, a, fl, fce):
    """First-order rounding bound (units of Vmax) of the two secant extrapolations; 0 elsewhere."""
    af, flen, xi = p["af"], p["flen"], p["damping"]
    fa = np.maximum(a, EPS) * fl

    def shortening(f):
        return (f - fa) / (fa + f / af + xi)

    def lengthening(f):
        return (f - fa) / ((2.0 + 2.0 / af) * (fa * flen - f) / (flen - 1.0) + xi)

    fv0, fv1 = shortening(0.0), shortening(EPS)
    below = 8 * U * (np.abs(fv0) + np.abs(fv1)) / np.abs(fv1 - fv0) * np.abs((fv1 - fv0) / EPS * fce)
    g0, g1 = 0.95 * fa * flen, (0.95 + EPS) * fa * flen
    gv0, gv1 = lengthening(g0), lengthening(g1)
    rel_slope = 8 * U * ((np.abs(gv0) + np.abs(gv1)) / np.abs(gv1 - gv0) + np.abs(g0) / np.abs(g1 - g0))
    above = rel_slope * np.abs((gv1 - gv0) / (g1 - g0) * (fce - g0))
    return np.where(fce < 0.0, below, np.where(fce >= 0.95 * fa * flen, above, 0.0))


@pytest.fixture(scope="module")
def muscle():
    return H.OsimMuscle()


def test_model_geometry_and_properties(muscle):
    """Path length equals the coordinate exactly; all 15 properties are what was set."""
    rng = np.random.default_rng(7)
    p = _random_params(rng)
    assert muscle.set_params(p) is True
    assert muscle.set_params(dict(p)) is False  # no re-init when unchanged
    got = muscle.opensim_properties()
    assert got == p
    for q in np.concatenate([rng.uniform(0.001, 2.0, 200), [0.3, 1e-3, 1.7]]):
        assert muscle.path_length(q) == q


def test_excitation_reaches_muscle(muscle):
    """activation_rate is (u - a)/tau_act for u >= a and (u - a)/tau_deact below, exactly as OpenSim's."""
    p = H._params_dict({"activation_time_constant": 0.013, "deactivation_time_constant": 0.057})
    muscle.set_params(p)
    for a, u in [(0.2, 0.9), (0.9, 0.2), (0.5, 0.5), (0.0, 1.0), (1.0, 0.0), (0.3, 0.30001)]:
        r = muscle.evaluate(a, 0.1, 0.305, u)
        tau = 0.013 if u >= a else 0.057
        assert r["activation_rate"] == pytest.approx((u - a) / tau, rel=1e-14, abs=1e-14)


def test_random_states_match_reference(muscle):
    """400 random muscles x 12 random states: OpenSim == thelen.reference to 1e-10, every region visited."""
    rng = np.random.default_rng(20030101)
    n_sets, n_states = 400, 12
    regions_fv = np.zeros(4, int)  # Fce < 0, [0, Fa), [Fa, 0.95 Fa Flen), above
    regions_t = np.zeros(3, int)  # slack, toe, linear
    act = np.zeros(4, int)  # a == 0, 0 < a < 1e-6, 1e-6 <= a < 1, a == 1
    worst = {}  # (quantity, region) -> (max relative difference, plain-criterion ratio)
    plain_exceed = 0
    total = 0
    for _ in range(n_sets):
        p = _random_params(rng)
        muscle.set_params(p)
        a, lm, lmt, u, v = _random_states(rng, p, n_states)
        o = muscle.evaluate_many(a, lm, lmt, u, v)
        r = R.evaluate(p, a, lm, lmt, excitation=u, mtu_speed=v)
        core = thelen.evaluate(thelen.MuscleParams(**p), a, lm, lmt, excitation=u, mtu_speed=v)  # the Rust core
        assert not np.any(r["cos_pennation"] == 0.0)
        fa = np.maximum(a, EPS) * r["active_force_length"]
        fce = r["contractile_force"] / p["max_isometric_force"]
        reg_fv = np.where(fce < 0, 0, np.where(fce < fa, 1, np.where(fce < 0.95 * fa * p["flen"], 2, 3)))
        e_t, e0 = r["tendon_strain"], p["fmax_tendon_strain"]
        reg_t = np.where(e_t <= 0, 0, np.where(e_t <= 0.609 * e0, 1, 2))
        regions_fv += np.bincount(reg_fv, minlength=4)
        regions_t += np.bincount(reg_t, minlength=3)
        act += np.bincount(np.where(a == 0, 0, np.where(a < EPS, 1, np.where(a < 1, 2, 3))), minlength=4)
        total += n_states

        vscale = p["vmax"] * p["optimal_fiber_length"]
        scales = {
            "tendon_force": p["max_isometric_force"],
            "fiber_velocity": vscale,
            "activation_rate": 1.0 / p["activation_time_constant"],
        }
        vmax = r["max_contraction_velocity"]
        extra = {"fiber_velocity": _secant_rounding_bound(p, a, r["active_force_length"], fce) * vmax}
        for k, scale in scales.items():
            d = np.abs(o[k] - r[k])
            plain = 1e-10 * np.abs(r[k]) + 1e-10 * scale
            tol = plain + extra.get(k, 0.0)
            d_core = np.abs(o[k] - core[k])
            assert (d_core <= tol).all(), f"{k}: OpenSim {o[k][d_core > tol]} vs core {core[k][d_core > tol]}"
            bad = d > tol
            assert not bad.any(), (
                f"{k}: OpenSim {o[k][bad]} vs reference {r[k][bad]} (region fv {reg_fv[bad]}, tendon {reg_t[bad]}, "
                f"a {a[bad]}) params {p}"
            )
            if k == "fiber_velocity":
                plain_exceed += int(np.sum(d > plain))
                # outside the two secant branches the plain criterion must hold
                assert np.all((d <= plain) | (reg_fv == 0) | (reg_fv == 3))
            rel = d / np.maximum(np.abs(r[k]), 1e-300)
            for reg in range(4):
                sel = reg_fv == reg
                if sel.any():
                    key = (k, "fv%d" % reg)
                    prev = worst.get(key, (0.0, 0.0))
                    worst[key] = (max(prev[0], rel[sel].max()), max(prev[1], (d[sel] / plain[sel]).max()))
            for reg in range(3):
                sel = reg_t == reg
                if sel.any():
                    key = (k, "tendon%d" % reg)
                    prev = worst.get(key, (0.0, 0.0))
                    worst[key] = (max(prev[0], rel[sel].max()), max(prev[1], (d[sel] / plain[sel]).max()))

    print(f"\n{total} states; fv regions {regions_fv.tolist()}, tendon regions {regions_t.tolist()}, activations {act.tolist()}")
    print(f"fiber velocities beyond the plain 1e-10 criterion (secant branches only): {plain_exceed}")
    for key in sorted(worst):
        print("worst %-16s %-8s rel %.2e  diff/plain-tol %.3f" % (key[0], key[1], *worst[key]))
    assert total >= 2000
    assert np.all(regions_fv >= 50), regions_fv
    assert np.all(regions_t >= 50), regions_t
    assert np.all(act >= 50), act


def _opensim_singular_velocity(p, lmt, v):
    """OpenSim's rigid-tendon fallback at cos(alpha) = 0 (Thelen2003Muscle_Deprecated::computeActuation).

    It computes ``h = lMT/l0 - lTs`` (a normalized length minus a length in
    metres: the mixed units), ``l_new = sqrt(h^2 + w^2) / l0`` with
    ``w = l0 sin(alpha0)`` in metres, ``cos_new = cos(asin(sin(alpha0)/l_new))``
    and returns the fiber velocity ``v_MT / cos_new`` -- instead of the
    seed-reading's ``v_MT``.
    """
    l0, lts, a0 = p["optimal_fiber_length"], p["tendon_slack_length"], p["pennation_angle_at_optimal"]
    h = lmt / l0 - lts
    w = l0 * np.sin(a0)
    l_new = np.sqrt(h * h + w * w) / l0
    return v / np.cos(np.arcsin(np.sin(a0) / l_new))


def test_singular_pennation_documented(muscle):
    """Fiber shorter than the muscle width: tendon force agrees, fiber velocity is OpenSim's mixed-unit fallback.

    Excluded from the 1e-10 comparison (module docstring of the harness).
    Measured: the tendon force equals the reference's; with ``v_MT = 0`` both
    give 0; otherwise OpenSim returns ``v_MT / cos_new`` (a few 1e-4 to
    1e-2 relative above the seed-reading's ``v_MT``, depending on the
    parameters), reproduced here to 1e-12 by ``_opensim_singular_velocity``.
    Exactly at ``lM == w`` OpenSim's cos(alpha) is a rounding residue
    (~1e-8), not zero, so it takes the regular branch with an enormous F^CE;
    the reference calls that point singular. Not asserted beyond finiteness.
    """
    rng = np.random.default_rng(11)
    rel_gap = []
    for _ in range(20):
        p = _random_params(rng)
        p["pennation_angle_at_optimal"] = float(rng.uniform(0.2, 0.5))
        muscle.set_params(p)
        l0 = p["optimal_fiber_length"]
        w = l0 * np.sin(p["pennation_angle_at_optimal"])
        lm = w * rng.uniform(0.5, 0.999, 5)
        lmt = p["tendon_slack_length"] * (1.0 + rng.uniform(-0.01, 0.06, 5))  # cos = 0: lT = lMT
        v = rng.uniform(-0.3, 0.3, 5)
        a = rng.uniform(0, 1, 5)
        o = muscle.evaluate_many(a, lm, lmt, a, v)
        r = R.evaluate(p, a, lm, lmt, excitation=a, mtu_speed=v)
        assert np.all(r["cos_pennation"] == 0.0)
        np.testing.assert_allclose(o["tendon_force"], r["tendon_force"], rtol=1e-12)
        np.testing.assert_allclose(o["fiber_velocity"], _opensim_singular_velocity(p, lmt, v), rtol=1e-12)
        rel_gap.extend(np.abs(o["fiber_velocity"] / r["fiber_velocity"] - 1.0))
        # exactly at the width: finite, regular branch in OpenSim
        e = muscle.evaluate(0.5, w, p["tendon_slack_length"] * 1.01, 0.5, 0.1)
        assert all(np.isfinite(x) for x in e.values())
    print("\nsingular pennation: OpenSim / seed-reading fiber velocity - 1 in [%.2e, %.2e]" % (min(rel_gap), max(rel_gap)))
    o = muscle.evaluate(0.5, 0.5 * w, p["tendon_slack_length"], 0.5, 0.0)
    assert o["fiber_velocity"] == 0.0


def test_piecewise_constant_semantics():
    """``("steps", t, u)``: u[i] on [t[i], t[i+1]), u[0] before, u[-1] after (right-continuous)."""
    f = H.excitation_function(("steps", [0.0, 0.1, 0.2], [0.2, 1.0, 0.3]))
    val = lambda x: f.calcValue(osim.Vector(1, x))  # noqa: E731
    assert [val(x) for x in (-1.0, 0.0, 0.05, 0.0999999, 0.1, 0.15, 0.2, 0.5)] == [0.2, 0.2, 0.2, 0.2, 1.0, 1.0, 0.3, 0.3]
    g = H.excitation_function(("pulse", 0.1, 0.3, 0.8, 0.05))
    assert [g.calcValue(osim.Vector(1, x)) for x in (0.0, 0.1, 0.2999, 0.3, 1.0)] == [0.05, 0.8, 0.8, 0.05, 0.05]


# ---------------------------------------------------------------------------
# Forward simulation vs solve_ivp on the reference
# ---------------------------------------------------------------------------
def _reference_trajectory(p, t_out, u_of_t, mtu, a0, lm0, breaks=()):
    """DOP853 (rtol 1e-12) on thelen.reference.derivatives, restarted at each excitation break."""
    from scipy.integrate import solve_ivp

    _, amp, omega, phase, offset = mtu
    lmt = lambda t: amp * np.sin(omega * t + phase) + offset  # noqa: E731
    vmt = lambda t: amp * omega * np.cos(omega * t + phase)  # noqa: E731

    def rhs(t, y):
        # DOP853's first trial steps can probe absurd states; np.where in the
        # reference then overflows in a discarded branch: harmless, silenced
        with np.errstate(over="ignore"):
            da, dl = R.derivatives(p, u_of_t(t), y[0], y[1], lmt(t), vmt(t))
        return [float(da), float(dl)]

    edges = [0.0] + [b for b in breaks if 0 < b < t_out[-1]] + [float(t_out[-1])]
    y = [a0, lm0]
    ys = np.empty((len(t_out), 2))
    for t_a, t_b in zip(edges[:-1], edges[1:]):
        sel = (t_out >= t_a) & (t_out <= t_b)
        t_eval = np.union1d(t_out[sel], [t_b])  # always end on the break, to restart from it
        sol = solve_ivp(rhs, (t_a, t_b), y, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t_eval)
        assert sol.success
        ys[sel] = sol.y.T[np.isin(t_eval, t_out[sel])]
        y = sol.y[:, -1]
    out = R.evaluate(p, ys[:, 0], ys[:, 1], lmt(t_out))
    return ys[:, 0], ys[:, 1], out["tendon_force"], lmt(t_out)


CASES = {
    "constant": (0.6, lambda t: 0.6, ()),
    "linear": (("linear", [0.0, 0.4], [0.05, 0.9]), lambda t: float(np.interp(t, [0.0, 0.4], [0.05, 0.9])), (0.4,)),
    "pulse": (("pulse", 0.1, 0.25, 0.9, 0.1), lambda t: 0.9 if 0.1 <= t < 0.25 else 0.1, (0.1, 0.25)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_simulate_matches_solve_ivp(case):
    """Sine muscle-tendon length, three excitations: OpenSim Manager vs DOP853 on the reference, to ~1e-7."""
    spec, u_of_t, breaks = CASES[case]
    p = H._params_dict(
        MuscleParams(
            max_isometric_force=1500.0, optimal_fiber_length=0.08, tendon_slack_length=0.22, pennation_angle_at_optimal=0.3
        ).as_dict()
    )
    w = p["optimal_fiber_length"] * np.sin(p["pennation_angle_at_optimal"])
    lm0 = 0.09
    l_mt0 = lm0 * np.sqrt(1 - (w / lm0) ** 2) + p["tendon_slack_length"] * 1.01
    mtu = ("sine", 0.015, 2 * np.pi * 2.0, 0.3, l_mt0 - 0.015 * np.sin(0.3))  # lMT(0) = l_mt0
    t_out = np.linspace(0.0, 0.5, 51)
    sim = H.simulate(p, t_out, spec, mtu, 0.3, lm0, accuracy=1e-10)
    a_ref, lm_ref, f_ref, lmt_ref = _reference_trajectory(p, t_out, u_of_t, mtu, 0.3, lm0, breaks)
    np.testing.assert_array_equal(sim["t"], t_out)
    # prescribed length is the function, to the projection (constraint) tolerance 1e-12
    np.testing.assert_allclose(sim["mtu_length"], lmt_ref, rtol=0, atol=1e-11)
    np.testing.assert_allclose(sim["excitation"], [u_of_t(t) for t in t_out], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sim["activation"], a_ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(sim["fiber_length"], lm_ref, rtol=1e-7, atol=0)
    np.testing.assert_allclose(sim["tendon_force"], f_ref, rtol=1e-7, atol=1e-7 * p["max_isometric_force"])
    err_l = np.max(np.abs(sim["fiber_length"] / lm_ref - 1))
    err_f = np.max(np.abs(sim["tendon_force"] - f_ref) / np.maximum(np.abs(f_ref), 1.0))
    print(f"\n{case}: max rel fiber length {err_l:.1e}, tendon force {err_f:.1e}, steps {sim['steps_taken']}, wall {sim['wall_time'] * 1e3:.1f} ms")


def test_simulate_one_second_timing():
    """1 s of one muscle at accuracy 1e-8 (the reference figure): runs, reports the wall time and steps."""
    t_out = np.linspace(0.0, 1.0, 101)
    sim = H.simulate({}, t_out, ("linear", [0.0, 1.0], [0.1, 0.9]), ("sine", 0.01, 4 * np.pi, 0.0, 0.305), 0.1, 0.1, accuracy=1e-8)
    assert np.all(np.isfinite(sim["fiber_length"]))
    assert sim["steps_taken"] is not None and sim["steps_taken"] > 0
    print(f"\n1 s at 1e-8: wall {sim['wall_time'] * 1e3:.1f} ms, build {sim['build_time'] * 1e3:.1f} ms, steps {sim['steps_taken']}/{sim['steps_attempted']}")


def test_equilibrium():
    """OpenSim's equilibrateMuscles: near-isometric by the reference's measure, at OpenSim's 0.01 N tolerance.

    ``computeIsometricForce`` stops when |tendon force - fiber force| <= 0.01 N
    (absolute, ``ERROR_LIMIT``), so the check is on force balance, not 1e-10.
    """
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = _random_params(rng)
        act = float(rng.uniform(0.05, 1.0))
        l0, lts = p["optimal_fiber_length"], p["tendon_slack_length"]
        lmt = lts * (1 + 0.5 * p["fmax_tendon_strain"]) + l0 * np.cos(p["pennation_angle_at_optimal"])
        eq = H.equilibrium(p, act, lmt, repeat=3)
        r = R.evaluate(p, act, eq["fiber_length"], lmt)
        fiber_along_tendon = p["max_isometric_force"] * (act * r["active_force_length"] + r["passive_force_length"]) * r["cos_pennation"]
        assert abs(r["tendon_force"] - fiber_along_tendon) <= 0.02  # OpenSim's ERROR_LIMIT 0.01 N, with slack
        assert eq["tendon_force"] == pytest.approx(float(r["tendon_force"]), rel=1e-10)
        assert eq["time_per_call"] < 0.01


def test_time_per_state(muscle):
    """Per-state evaluation cost from Python (reported; loosely bounded)."""
    muscle.set_params(None)
    us = muscle.time_per_state(n=2000, repeat=3)
    print(f"\nOpenSim per-state evaluate from Python: {us:.1f} us/state")
    assert us < 1000


def test_simulate_converges_to_reference():
    """The Manager's error falls with its accuracy (1e-8 -> 1e-12): the residual ~1e-7 above is integration error.

    Measured (pulse case, RK-Merson): tendon force 1.3e-5 at 1e-8, 1.1e-7 at
    1e-10, 1.2e-8 at 1e-12 relative -- the tendon stiffness amplifies the
    fiber-length error (2.4e-7, 1.9e-9, 2.0e-10) about 50-fold.
    """
    spec, u_of_t, breaks = CASES["pulse"]
    p = H._params_dict({"optimal_fiber_length": 0.08, "tendon_slack_length": 0.22, "pennation_angle_at_optimal": 0.3})
    mtu = ("sine", 0.015, 2 * np.pi * 2.0, 0.3, 0.31)
    t_out = np.linspace(0.0, 0.5, 26)
    a_ref, lm_ref, f_ref, _ = _reference_trajectory(p, t_out, u_of_t, mtu, 0.3, 0.09, breaks)
    errs = []
    for acc in (1e-8, 1e-12):
        sim = H.simulate(p, t_out, spec, mtu, 0.3, 0.09, accuracy=acc, count_steps=False)
        errs.append(np.max(np.abs(sim["fiber_length"] / lm_ref - 1)))
    assert errs[1] < 1e-9 and errs[1] < errs[0] / 100, errs
