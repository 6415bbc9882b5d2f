"""``thelen.reference_opensim4`` against OpenSim 4.6's ``Thelen2003Muscle`` (``tests/opensim4_harness.py``).

What needs OpenSim is skipped with a reason when ``opensim`` is not
importable; the harness's import without OpenSim, the samplers and
``validate()``'s own rules are checked everywhere.

Tolerances. Every output of ``reference_opensim4.evaluate`` must equal
OpenSim's getter to 1e-12 relative, i.e. ``|ref - osim| <= 1e-12 *
max(|osim|, floor)``, with an absolute floor of the quantity's natural scale
(see :func:`_floors`): F_max for forces, l_o or l_s for lengths, v_max l_o
for fiber velocities and v_max l_o + |v_MT| for the tendon velocity, F_max/l_o
and F_max/l_s for stiffnesses, F_max l_s (l_o) for the tendon (fiber)
energy, F_max (v_max l_o + |v_MT|) for powers, 1/tau_a for the activation
rate, 1 for dimensionless quantities. The floor only matters where a
quantity passes through 0 by cancellation of terms of that size: F =
f_SE/cos(phi) - f_PE, v_T = v_MT - v cos(phi) + l sin(phi) dphi/dt, a_bar f_V
f_AL' + f_PE', and the potential energies, which OpenSim evaluates as a
difference of antiderivatives of size F_max l_s (its value at a barely
stretched tendon is then a rounding error of order 1e-16 F_max l_s, where
the reference's direct form gives a tiny positive number). The 0/1 flags
must be equal. The equilibrium must give OpenSim's status everywhere and its
fiber length to 1e-10 relative where it converges.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from thelen import reference_opensim4 as R

import opensim4_harness as H4

HERE = os.path.dirname(os.path.abspath(__file__))
PYTHON_DIR = os.path.join(os.path.dirname(HERE), "python")

needs_opensim = pytest.mark.skipif(
    not H4.AVAILABLE, reason="the opensim Python package (4.6) is not installed: no OpenSim to compare with"
)

SR = R.SIGNIFICANT_REAL
RTOL = 1e-12
SOLEUS = dict(R.DEFAULTS, max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
              pennation_angle_at_optimal=0.4363)


# ---------------------------------------------------------------------------
# Without OpenSim
# ---------------------------------------------------------------------------
def test_harness4_imports_without_opensim():
    """The 4.x harness imports with ``opensim`` blocked, says so, and its samplers still work."""
    code = (
        "import sys; sys.modules['opensim'] = None\n"
        "import numpy as np\n"
        "import opensim4_harness as H4\n"
        "assert H4.AVAILABLE is False, H4.AVAILABLE\n"
        "p = H4.random_params4(np.random.default_rng(0), 3)\n"
        "assert len(H4.random_states4(np.random.default_rng(0), p, 3)) == 5\n"
        "try:\n    H4.OsimMuscle4()\nexcept H4.OpenSimUnavailable:\n    print('ok')\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PYTHON_DIR, HERE]))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_defaults_order_and_names():
    assert R.FIELDS == tuple(H4.PROPERTY_NAMES) == tuple(R.PROPERTY_NAMES)
    assert R.PROPERTY_NAMES == H4.PROPERTY_NAMES
    assert R.DEFAULTS["maximum_pennation_angle"] == math.acos(0.1)
    R.validate(R.DEFAULTS)


def test_random_params4_are_valid():
    p = H4.random_params4(np.random.default_rng(3), 500)
    R.validate(p)
    for i in range(0, 500, 50):
        R.validate(H4.param_set(p, i))
    assert np.any(p["pennation_angle_at_optimal"] == 0.0) and np.any(p["minimum_activation"] == 0.01)
    a, lm, lmt, u, v = H4.random_states4(np.random.default_rng(4), p, 500)
    assert np.all(lm > 0) and np.all(lmt > 0) and a.min() < 0 and a.max() > 1 and u.min() < 0 and u.max() > 1


#: (field, an invalid value, the words of the rule in the message); the first
#: group is what OpenSim 4.6 refuses when finalizing the muscle.
OPENSIM_RULES = [
    ("fmax_tendon_strain", 0.0, "> 0"),
    ("fmax_muscle_strain", -0.1, "> 0"),
    ("kshape_active", 0.0, "> 0"),
    ("kshape_passive", 0.0, "> 0"),
    ("af", 0.0, "> 0"),
    ("flen", 1.0, "> 1"),
    ("fv_linear_extrap_threshold", 1.0 / 1.4, "> 1/flen"),
    ("minimum_activation", 0.0099, ">= 0.01"),
    ("minimum_activation", 1.0, "< 1"),
    ("activation_time_constant", math.nextafter(SR, 0.0), ">= SignificantReal"),
    ("deactivation_time_constant", 0.0, ">= SignificantReal"),
    ("optimal_fiber_length", 0.0, "> 0"),
    ("pennation_angle_at_optimal", -0.1, "in [0, pi/2)"),
    ("pennation_angle_at_optimal", math.pi / 2, "in [0, pi/2)"),
    ("maximum_pennation_angle", -0.1, "in [0, pi/2]"),
    ("maximum_pennation_angle", math.pi / 2 + 1e-9, "in [0, pi/2]"),
]
#: Rules of the project that OpenSim 4.6 does not enforce (it accepts these values).
PROJECT_RULES = [
    ("max_isometric_force", 0.0, "> 0"),
    ("max_isometric_force", -1.0, "> 0"),
    ("tendon_slack_length", 0.0, "> 0"),
    ("max_contraction_velocity", 0.0, "> 0"),
    ("optimal_fiber_length", math.inf, "finite"),
    ("minimum_activation", math.nan, "finite"),
]
#: Boundary values that are valid for both.
VALID_EDGES = [
    ("minimum_activation", 0.01),
    ("activation_time_constant", SR),
    ("deactivation_time_constant", SR),
    ("maximum_pennation_angle", math.pi / 2),
    ("maximum_pennation_angle", 0.0),
    ("fv_linear_extrap_threshold", math.nextafter(1.0 / 1.4, 1.0)),
    ("flen", 1.5),
]


@pytest.mark.parametrize("field,value,rule", OPENSIM_RULES + PROJECT_RULES)
def test_validate_refuses(field, value, rule):
    p = dict(R.DEFAULTS, **{field: value})
    with pytest.raises(ValueError) as exc:
        R.validate(p)
    assert field in str(exc.value) and rule in str(exc.value)
    arrays = {k: np.full(3, v) for k, v in p.items()}  # elementwise on arrays too
    arrays[field] = np.array([R.DEFAULTS[field], value, R.DEFAULTS[field]])
    with pytest.raises(ValueError, match=field):
        R.validate(arrays)


@pytest.mark.parametrize("field,value", VALID_EDGES)
def test_validate_accepts_edges(field, value):
    R.validate(dict(R.DEFAULTS, **{field: value}))


# ---------------------------------------------------------------------------
# OpenSim's rules, defaults and constants
# ---------------------------------------------------------------------------
@needs_opensim
@pytest.mark.parametrize("field,value,rule", OPENSIM_RULES)
def test_opensim_refuses_the_same(field, value, rule):
    with pytest.raises(RuntimeError):  # OpenSim's exceptions arrive through SWIG as RuntimeError
        H4.OsimMuscle4(dict(R.DEFAULTS, **{field: value}))


@needs_opensim
@pytest.mark.parametrize("field,value", VALID_EDGES + [(f, v) for f, v, _ in PROJECT_RULES[:4]])
def test_opensim_accepts(field, value):
    """OpenSim accepts the valid edges, and also the values only the project refuses."""
    m = H4.OsimMuscle4(dict(R.DEFAULTS, **{field: value}))
    assert m.opensim_properties()[field] == value


@needs_opensim
def test_defaults_are_opensims():
    assert H4.opensim_defaults() == R.DEFAULTS


@needs_opensim
def test_significant_real_is_simtks():
    """SimTK::SignificantReal = eps^(7/8) = 2.0097183471152322e-14, to the bit.

    (1) A maximum pennation angle equal to it is not "> SignificantReal" (l_min
    = 0.01 l_o) while the next double up is; (2) time constants equal to it
    are accepted, the next double down refused; (3) the equilibrium tolerance
    max(1e-8 F_max, 10 SignificantReal) OpenSim prints for a 2e-5 N muscle.
    """
    assert SR == 2.0097183471152322e-14 == np.finfo(float).eps ** 0.875
    at = H4.OsimMuscle4(dict(R.DEFAULTS, pennation_angle_at_optimal=0.3, maximum_pennation_angle=SR))
    up = H4.OsimMuscle4(dict(R.DEFAULTS, pennation_angle_at_optimal=0.3, maximum_pennation_angle=math.nextafter(SR, 1)))
    assert at.minimum_fiber_length() == 0.01 * R.DEFAULTS["optimal_fiber_length"]
    assert up.minimum_fiber_length() == R.DEFAULTS["optimal_fiber_length"] * math.sin(0.3) / math.sin(math.nextafter(SR, 1))
    for p in (at.params, up.params):
        assert R.minimum_fiber_length(p["optimal_fiber_length"], 0.3, p["maximum_pennation_angle"]) == \
            H4.OsimMuscle4(p).minimum_fiber_length()
    tiny = dict(SOLEUS, max_isometric_force=2e-5)
    assert R.equilibrium_tolerance(2e-5) == 10 * SR
    o = H4.OsimMuscle4(tiny).equilibrium(0.5, 0.33263157894736844, 2.0)  # a failure of the soleus sweep
    r = R.equilibrium_opensim(tiny, 0.5, 0.33263157894736844, 2.0)
    assert o["status"] == r["status"] == "failed"
    assert re.search(r"tolerance of 2\.00972e-13\b", o["message"]), o["message"]


@needs_opensim
def test_minimum_fiber_length():
    """getMinimumFiberLength equals h / sin(phi_max) bit for bit, and is exactly 0 when alpha_o = 0."""
    rng = np.random.default_rng(11)
    p = H4.random_params4(rng, 30)
    p["pennation_angle_at_optimal"][:3] = 0.0
    for i in range(30):
        q = H4.param_set(p, i)
        m = H4.OsimMuscle4(q)
        ref = R.minimum_fiber_length(q["optimal_fiber_length"], q["pennation_angle_at_optimal"], q["maximum_pennation_angle"])
        assert m.minimum_fiber_length() == float(ref)
        if q["pennation_angle_at_optimal"] == 0.0:
            assert m.minimum_fiber_length() == 0.0
            # the state is never clamped: a short fiber is reported as it is, and shortens on
            out = m.evaluate(0.5, 1e-4 * q["optimal_fiber_length"], q["tendon_slack_length"], 0.5, -0.1)
            assert out["clamped_fiber_length"] == 1e-4 * q["optimal_fiber_length"]
            assert out["fiber_clamped"] == 0.0 and out["fiber_velocity"] < 0


# ---------------------------------------------------------------------------
# Pointwise: every output against its getter
# ---------------------------------------------------------------------------
N_MUSCLES, N_STATES = 45, 50  # 2,250 states


_floors = H4.natural_scales  # the absolute floor (natural scale) of each output, per state


FLAGS = ("at_minimum_length", "fiber_clamped")


@pytest.fixture(scope="module")
def pointwise():
    """Reference and OpenSim at N_MUSCLES x N_STATES random states, concatenated."""
    rng = np.random.default_rng(20261214)
    params = H4.random_params4(rng, N_MUSCLES)
    refs, osims, states, floors, musc = [], [], [], [], []
    m = None
    for i in range(N_MUSCLES):
        p = H4.param_set(params, i)
        R.validate(p)
        if m is None:
            m = H4.OsimMuscle4(p)
        else:
            m.set_params(p)
        a, lm, lmt, u, v = H4.random_states4(rng, p, N_STATES)
        refs.append(R.evaluate(p, a, lm, lmt, excitation=u, mtu_speed=v))
        osims.append(m.evaluate_many(a, lm, lmt, u, v))
        states.append(np.stack([a, lm, lmt, u, v]))
        floors.append(_floors(p, v))
        musc.append({k: np.full(N_STATES, val) for k, val in p.items()})
    cat = lambda rows: {k: np.concatenate([np.broadcast_to(r[k], (N_STATES,)) for r in rows]) for k in rows[0]}
    return cat(refs), cat(osims), np.concatenate(states, axis=1), cat(floors), cat(musc)


def _rel(ref, osim):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ref == osim, 0.0, np.abs(ref - osim) / np.abs(osim))


@needs_opensim
def test_every_output_equals_its_getter(pointwise):
    ref, osim, _, floor, _ = pointwise
    n = ref["tendon_force"].size
    assert n >= 2000
    assert list(ref) == list(R.OUTPUTS)  # all outputs, in the documented order
    lines = []
    for k in R.OUTPUTS:
        r, o = ref[k], osim[k]
        if k in FLAGS:
            assert np.array_equal(r, o), k
            continue
        # phi_max = pi/2 at l = l_min (pennation 90 deg, cos = 6e-17): OpenSim's
        # d cos/dl is infinite there, and so are the reference's, identically
        fin = np.isfinite(o)
        assert np.array_equal(fin, np.isfinite(r)) and np.array_equal(r[~fin], o[~fin], equal_nan=True), k
        assert fin.mean() > 0.98, k
        r, o, fl = r[fin], o[fin], floor[k][fin] if np.ndim(floor[k]) else floor[k]
        bound = RTOL * np.maximum(np.abs(o), fl)
        bad = np.abs(r - o) > bound
        rel = _rel(r, o)
        above = np.abs(o) >= fl  # where the relative criterion, not the floor, applies
        worst = rel[above].max() if above.any() else 0.0
        small = np.abs(o) > 1e-3 * fl
        worst_small = rel[small].max() if small.any() else 0.0
        lines.append(f"{k:34s} worst rel {worst:.2e} (|osim| > 1e-3 floor: {worst_small:.2e})  "
                     f"worst |d|/bound {np.max(np.abs(r - o) / bound):.2e}  bit-equal {np.mean(r == o):.3f}  "
                     f"non-finite {np.sum(~fin)}")
        assert not bad.any(), f"{k}: {bad.sum()} of {n} states off, e.g. ref {r[bad][0]!r} osim {o[bad][0]!r}"
    print(f"\nreference_opensim4 vs OpenSim 4.6 ({n} states):\n" + "\n".join(lines))


@needs_opensim
def test_state_derivatives(pointwise):
    """activation_rate and fiber_velocity equal getStateVariableDerivativeValue; the control arrives unclamped."""
    ref, osim, st, floor, _ = pointwise
    u = st[3]
    assert np.array_equal(osim["excitation"], u)
    assert np.all(np.abs(ref["activation_rate"] - osim["activation_rate"]) <= RTOL * np.maximum(
        np.abs(osim["activation_rate"]), floor["activation_rate"]))
    assert np.all(np.abs(ref["fiber_velocity"] - osim["fiber_length_derivative"]) <= RTOL * np.maximum(
        np.abs(osim["fiber_length_derivative"]), floor["fiber_velocity"]))
    assert np.array_equal(osim["fiber_velocity"], osim["fiber_length_derivative"])
    da, dl = R.derivatives(SOLEUS, 0.7, 0.3, 0.05, 0.31, 0.1)
    e = R.evaluate(SOLEUS, 0.3, 0.05, 0.31, excitation=0.7, mtu_speed=0.1)
    assert da == e["activation_rate"] and dl == e["fiber_velocity"]


@needs_opensim
def test_every_branch_is_covered(pointwise):
    ref, osim, st, _, musc = pointwise
    a_state, l_state, _, u, _ = st
    F = ref["norm_tendon_force"] / ref["cos_pennation"] - ref["passive_force_length"]
    A = ref["clamped_activation"] * ref["active_force_length"]
    thr = musc["fv_linear_extrap_threshold"] * musc["flen"] * A
    e_toe = R.tendon_toe_strain(musc["fmax_tendon_strain"])
    eps = ref["tendon_strain"]
    lmin = R.minimum_fiber_length(musc["optimal_fiber_length"], musc["pennation_angle_at_optimal"],
                                  musc["maximum_pennation_angle"])
    clamp = ref["fiber_clamped"] == 1.0
    free = ~clamp
    counts = {
        "concentric 0 < F <= A": free & (F > 0) & (F <= A),
        "eccentric A < F < theta Flen A": free & (F > A) & (F < thr),
        "extrapolation F <= 0": free & (F <= 0),
        "extrapolation F >= theta Flen A": free & (F >= thr),
        "tendon slack": eps <= 0,
        "tendon toe": (eps > 0) & (eps <= e_toe),
        "tendon linear": eps > e_toe,
        "passive on (l/l_o > 1)": ref["norm_fiber_length"] > 1,
        "passive off": ref["norm_fiber_length"] <= 1,
        "activation state < a_min": a_state < musc["minimum_activation"],
        "activation state < 0": a_state < 0,
        "activation state > 1": a_state > 1,
        "excitation < 0": u < 0,
        "excitation > 1": u > 1,
        "excitation = a_bar": u == ref["clamped_activation"],
        "l = l_min": (l_state == lmin) & (lmin > 0),
        "l < l_min": l_state < lmin,
        "fiber clamp on": clamp,
        "at l_min, lengthening (no clamp)": (ref["at_minimum_length"] == 1) & free,
        "unpennated": musc["pennation_angle_at_optimal"] == 0,
        "phi = phi_max": ref["pennation_angle"] == musc["maximum_pennation_angle"],
    }
    # getFiberLength is the clamped length; the state is left as it was set
    assert np.array_equal(osim["clamped_fiber_length"], np.maximum(l_state, lmin))
    assert np.array_equal(osim["fiber_length_state"], l_state)
    summary = {k: int(v.sum()) for k, v in counts.items()}
    print("\nbranch coverage:", summary)
    for k, c in summary.items():
        assert c >= 10, f"only {c} states in branch {k!r}"
    assert np.array_equal(osim["fiber_clamped"], ref["fiber_clamped"])


@needs_opensim
def test_excitation_reaches_the_muscle_unclamped():
    m = H4.OsimMuscle4(SOLEUS)
    for u, a in [(1.3, 0.5), (-0.2, 0.5), (1.1, 0.5), (0.0, 0.005)]:
        o = m.evaluate(a, 0.05, 0.31, u, 0.0)
        ab = max(0.01, min(1.0, a))
        tau = 0.015 * (0.5 + 1.5 * ab) if u > ab else 0.05 / (0.5 + 1.5 * ab)
        assert o["excitation"] == u
        assert o["activation_rate"] == pytest.approx((u - ab) / tau, rel=1e-15)
        assert o["activation_rate"] == float(R.activation_rate(u, a, 0.015, 0.05, 0.01))
    # docs/opensim4.md §2's examples, with its time constants 10 ms and 40 ms
    m.set_params(dict(SOLEUS, activation_time_constant=0.010, deactivation_time_constant=0.040))
    assert m.evaluate(0.5, 0.05, 0.31, 1.1)["activation_rate"] == pytest.approx(48.0, rel=1e-14)
    assert m.evaluate(0.005, 0.05, 0.31, 0.0)["activation_rate"] == pytest.approx(-0.01 * 0.515 / 0.040, rel=1e-14)
    assert m.evaluate(0.005, 0.05, 0.31, 0.0)["clamped_activation"] == 0.01


@needs_opensim
def test_energies_and_powers():
    """What OpenSim 4.6 reports as energies and powers (and the reference reproduces).

    The fiber's potential energy is evaluated at the fiber length in metres
    taken as a normalized length: 0 for any fiber shorter than 1 m, and for
    a 1.2 m fiber of l_o = 0.8 m the integral up to "1.2 l_o" instead of 1.5 l_o.
    """
    m = H4.OsimMuscle4(SOLEUS)
    o = m.evaluate(0.5, 0.07, 0.33, 0.5, 0.1)  # l/l_o = 1.4: a stretched passive element, 0.07 m
    assert o["passive_fiber_force"] > 0 and o["fiber_potential_energy"] == 0.0
    assert o["tendon_potential_energy"] > 0 and o["muscle_potential_energy"] == o["tendon_potential_energy"]
    assert o["fiber_active_power"] == pytest.approx(-o["active_fiber_force"] * o["fiber_velocity"], rel=1e-15)
    assert o["fiber_passive_power"] == pytest.approx(-o["passive_fiber_force"] * o["fiber_velocity"], rel=1e-15)
    assert o["tendon_power"] == pytest.approx(-o["tendon_force"] * o["tendon_velocity"], rel=1e-15)
    assert o["muscle_power"] == pytest.approx(-o["tendon_force"] * 0.1, rel=1e-15)
    long = dict(R.DEFAULTS, optimal_fiber_length=0.8, tendon_slack_length=0.2)
    o = H4.OsimMuscle4(long).evaluate(0.5, 1.2, 1.41, 0.5, 0.0)
    metres = R.fiber_potential_energy(1.2, 0.6, 5.0, 1000.0, 0.8)  # x = 1.2 (the length in m)
    normalized = R.fiber_potential_energy(1.5, 0.6, 5.0, 1000.0, 0.8)  # x = l/l_o = 1.5
    assert o["fiber_potential_energy"] == pytest.approx(float(metres), rel=1e-12)
    assert float(metres) < 0.5 * float(normalized)


# ---------------------------------------------------------------------------
# computeInitialFiberEquilibrium
# ---------------------------------------------------------------------------
def _compare_equilibria(m, p, cases):
    statuses = []
    for a, lmt, vmt in cases:
        o = m.equilibrium(a, lmt, vmt)
        r = R.equilibrium_opensim(p, a, lmt, vmt)
        assert o["status"] == r["status"], (a, lmt, vmt, o, r)
        if o["status"] == "converged":
            assert abs(r["fiber_length"] - o["fiber_length"]) <= 1e-10 * o["fiber_length"], (a, lmt, vmt)
            assert abs(r["tendon_force"] - o["tendon_force"]) <= 1e-10 * max(o["tendon_force"], p["max_isometric_force"])
        elif o["status"] == "minimum_length":
            assert r["fiber_length"] == o["fiber_length"] == o["minimum_fiber_length"]
            assert abs(r["tendon_force"] - o["tendon_force"]) <= 1e-10 * max(o["tendon_force"], p["max_isometric_force"])
        else:
            assert "MuscleCannotEquilibrate" in r["message"] and math.isnan(r["fiber_length"])
            m_err = re.search(r"Solution error (\S+) exceeds", o["message"])
            if m_err:  # the same residual after the same 20 iterations
                assert r["iterations"] == 20
                assert float(r["solution_error"].__abs__()) == pytest.approx(float(m_err.group(1)), rel=1e-5)
        statuses.append(o["status"])
    return statuses


@needs_opensim
def test_equilibrium_soleus_sweep():
    """l_MT 0.24-0.40 m x v_MT -2..2 m/s, a = 0.5: the same statuses, the same fiber lengths."""
    m = H4.OsimMuscle4(SOLEUS)
    cases = [(0.5, lmt, v) for lmt in np.linspace(0.24, 0.40, 20) for v in np.linspace(-2.0, 2.0, 20)]
    statuses = _compare_equilibria(m, SOLEUS, cases)
    count = {s: statuses.count(s) for s in ("converged", "minimum_length", "failed")}
    print("\nsoleus sweep:", count)
    assert count["failed"] >= 1 and count["minimum_length"] >= 1 and count["converged"] >= 300


@needs_opensim
def test_equilibrium_random_muscles():
    rng = np.random.default_rng(7)
    params = H4.random_params4(rng, 25)
    statuses = []
    for i in range(25):
        p = H4.param_set(params, i)
        m = H4.OsimMuscle4(p)
        lmin = float(R.minimum_fiber_length(p["optimal_fiber_length"], p["pennation_angle_at_optimal"],
                                            p["maximum_pennation_angle"]))
        lo = p["tendon_slack_length"] * 0.97 + lmin * math.cos(p["maximum_pennation_angle"])
        hi = p["tendon_slack_length"] * (1 + 2 * p["fmax_tendon_strain"]) + 1.6 * p["optimal_fiber_length"]
        cases = [(a, lmt, v) for a, lmt, v in zip(rng.uniform(-0.05, 1.1, 8), rng.uniform(lo, hi, 8),
                                                  rng.uniform(-1, 1, 8) * p["max_contraction_velocity"] * p["optimal_fiber_length"])]
        statuses += _compare_equilibria(m, p, cases)
    print("\nrandom muscles:", {s: statuses.count(s) for s in set(statuses)})
    assert statuses.count("converged") >= 100


# ---------------------------------------------------------------------------
# The simulation entry point
# ---------------------------------------------------------------------------
@needs_opensim
def test_simulate4_runs_and_agrees_pointwise():
    """simulate4 starts from OpenSim's equilibrium (= equilibrium_opensim) and its states give the reference's forces."""
    t = np.linspace(0.0, 0.2, 11)
    r = H4.simulate4(SOLEUS, t, ("pulse", 0.05, 0.15, 1.2, 0.01), ("sine", 0.02, 6.0, 0.0, 0.31), (0.05, None), 1e-8)
    assert np.array_equal(r["t"], t) and r["wall_time"] > 0
    eq = R.equilibrium_opensim(SOLEUS, 0.05, 0.31, 0.12)
    assert r["fiber_length"][0] == pytest.approx(eq["fiber_length"], rel=1e-10)
    assert r["excitation"].max() == 1.2 and r["activation"].max() > 1.0  # unclamped control, state above 1
    e = R.evaluate(SOLEUS, r["activation"], r["fiber_length"], r["mtu_length"])
    assert np.allclose(e["tendon_force"], r["tendon_force"], rtol=1e-12, atol=1e-12 * SOLEUS["max_isometric_force"])
