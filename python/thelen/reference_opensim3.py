"""A slow, literal NumPy transcription of OpenSim 3.x ``Thelen2003Muscle`` ("opensim3", "opensim3.0").

Source: ``docs/opensim3.md``. OpenSim 3.x computed the fiber, the tendon,
every curve and every clamp as OpenSim 4.6 does (``thelen.reference_opensim4``,
docs/opensim4.md), so this module holds only what differs, name for name
with ``crates/thelen/src/opensim3``:

* §2 the activation rules: 3.1-3.3's (:func:`activation_rate_31`, the 4.x
  rule at the excitation clamped to [a_min, 1]) and 3.0's
  (:func:`activation_rate_30`, a rescaled activation);
* §3 the series stiffness without OpenSim 4.5.1's guard (:func:`series_stiffness`);
* §4 the initialisation, ``computeInitialFiberEquilibrium`` and
  ``initMuscleState`` (:func:`opensim_equilibrium`), with its unclamped
  force-velocity inverse (:func:`force_velocity_3x`) and, where 3.x drew a
  random number, the C runtime's generator of its Windows builds seeded
  with 1 (:class:`MsvcRand`);
* :func:`evaluate` and :func:`derivatives`: ``reference_opensim4``'s with
  the two quantities above replaced.

Nothing here is optimised: it is meant to be read beside the document and
held to the Rust core by ``tests/test_reference_opensim3.py``. Parameters
are a plain dict of the 16 opensim4 fields (``reference_opensim4.DEFAULTS``).
"""

from __future__ import annotations

import math

import numpy as np

from . import reference_opensim4 as R4
from .reference_opensim4_curves import (_a, _p, active_force_length, active_force_length_slope, clamp_activation, cos,
                                        fiber_velocity_from_force, fiber_velocity_from_force_slope,
                                        minimum_fiber_length, parallelogram_height, passive_force_length,
                                        passive_force_length_slope, pennation_angle, sin, tendon_force_length,
                                        tendon_force_length_slope)
from .reference_opensim4_params import FIELDS, SIGNIFICANT_REAL

__all__ = [
    "FORMULATIONS", "OUTPUTS", "RULES", "clamped_excitation_31", "activation_rate_31", "activation_rate_30",
    "series_stiffness", "force_velocity_3x", "MsvcRand", "opensim_equilibrium", "equilibrium_opensim",
    "equilibrium_tolerance", "OPENSIM3_MAX_ITERATIONS", "OPENSIM3_MAX_FLOOR_HITS", "FV_MAX_ITERATIONS", "evaluate",
    "derivatives",
]

#: The two formulations of this module.
FORMULATIONS: tuple[str, ...] = ("opensim3", "opensim3.0")
#: The outputs of :func:`evaluate`: opensim4's (docs/opensim3.md §1).
OUTPUTS: tuple[str, ...] = R4.OUTPUTS


# ---------------------------------------------------------------------------
# docs/opensim3.md §2: the activation rules
# ---------------------------------------------------------------------------
def clamped_excitation_31(excitation, minimum_activation=0.01):
    """§2 (3.1-3.3): u_c = clamp(u, a_min, 1), the excitation 3.1-3.3 integrate."""
    u = _a(excitation)
    lo = _a(minimum_activation)
    return np.where(u < lo, lo, np.where(u > 1.0, 1.0, u))


def activation_rate_31(excitation, activation, activation_time_constant=0.015, deactivation_time_constant=0.05,
                       minimum_activation=0.01):
    """§2 (3.1-3.3, ``V31``): the 4.x rule (docs/opensim4.md §2) at u_c = clamp(u, a_min, 1)."""
    u_c = clamped_excitation_31(excitation, minimum_activation)
    return R4.activation_rate(u_c, activation, activation_time_constant, deactivation_time_constant, minimum_activation)


def activation_rate_30(excitation, activation, activation_time_constant=0.015, deactivation_time_constant=0.05,
                       minimum_activation=0.01):
    """§2 (3.0, ``V30``): (u_c - a_hat) / tau, u_c = clamp(u, 0, 1), a_hat = (a_bar - a_min)/(1 - a_min),
    tau = tau_a (0.5 + 1.5 a_hat) if u_c > a_hat else tau_d (0.5 + 1.5 a_hat) (multiplied, not divided)."""
    u = _a(excitation)
    u_c = np.where(u < 0.0, 0.0, np.where(u > 1.0, 1.0, u))  # u_c = clamp(u, 0, 1)
    amin = _a(minimum_activation)
    a_hat = (clamp_activation(activation, amin) - amin) / (1.0 - amin)  # the rescaled activation
    s = 0.5 + 1.5 * a_hat
    tau = np.where(u_c > a_hat, activation_time_constant * s, deactivation_time_constant * s)
    return (u_c - a_hat) / tau


#: The activation rule of each formulation.
RULES = {"opensim3": activation_rate_31, "opensim3.0": activation_rate_30}


def _rule(formulation):
    try:
        return RULES[formulation]
    except (KeyError, TypeError):
        raise ValueError(f"formulation must be 'opensim3' or 'opensim3.0', got {formulation!r}") from None


# ---------------------------------------------------------------------------
# docs/opensim3.md §3: the series stiffness
# ---------------------------------------------------------------------------
def series_stiffness(k_fiber_along, k_tendon):
    """§3 (C12): k_f k_T / (k_f + k_T) as 3.x computed it, without 4.5.1's guard; 0 where the sum is exactly 0."""
    kf = _a(k_fiber_along)
    kt = _a(k_tendon)
    s = kf + kt
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s == 0.0, 0.0, kf * kt / np.where(s == 0.0, 1.0, s))


# ---------------------------------------------------------------------------
# The muscle at one instant: opensim4's, with §2's rate and §3's stiffness
# ---------------------------------------------------------------------------
def evaluate(params, activation, fiber_length, mtu_length, excitation=None, mtu_speed=0.0, formulation="opensim3"):
    """Every quantity at one instant (order :data:`OUTPUTS`): ``reference_opensim4.evaluate``'s, with
    ``muscle_stiffness`` by :func:`series_stiffness` and ``activation_rate`` by the formulation's rule."""
    rule = _rule(formulation)
    out = R4.evaluate(params, activation, fiber_length, mtu_length, excitation=None, mtu_speed=mtu_speed)
    out["muscle_stiffness"] = series_stiffness(out["fiber_stiffness_along_tendon"], out["tendon_stiffness"])
    if excitation is not None:
        rate = rule(excitation, activation, _p(params, "activation_time_constant"),
                    _p(params, "deactivation_time_constant"), _p(params, "minimum_activation"))
        out["activation_rate"] = np.broadcast_to(rate, out["muscle_stiffness"].shape).copy()
    return out


def derivatives(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0, formulation="opensim3"):
    """The state derivatives (da/dt by the formulation's rule, dl/dt as opensim4's)."""
    out = evaluate(params, activation, fiber_length, mtu_length, excitation=excitation, mtu_speed=mtu_speed,
                   formulation=formulation)
    return out["activation_rate"], out["fiber_velocity"]


# ---------------------------------------------------------------------------
# docs/opensim3.md §4: computeInitialFiberEquilibrium and initMuscleState
# ---------------------------------------------------------------------------
OPENSIM3_MAX_ITERATIONS = 200  # §4: initMuscleState's cap
OPENSIM3_MAX_FLOOR_HITS = 10  # §4: the hits of l_min after which it stops
FV_MAX_ITERATIONS = 100  # §4: the force-velocity inverse's cap


def equilibrium_tolerance(max_isometric_force):
    """§4: tol = max(1e-8 F_max, 10 SignificantReal), in newtons (4.x's)."""
    return R4.equilibrium_tolerance(max_isometric_force)


class MsvcRand:
    """§4: the Microsoft C runtime's ``rand()`` (RAND_MAX 32767), as ``srand(1)`` leaves it:
    x <- 214013 x + 2531011 (mod 2^32), returning bits 16-30."""

    RAND_MAX = 32767

    def __init__(self) -> None:
        self.state = 1  # the C standard's initial seed
        self.draws = 0

    def next_value(self) -> int:
        """The next ``rand()``."""
        self.draws += 1
        self.state = (self.state * 214013 + 2531011) % (1 << 32)
        return (self.state >> 16) & 0x7FFF


def force_velocity_3x(norm_fiber_velocity, activation, active_force_length_value, af, flen, threshold, tolerance,
                      max_iterations):
    """§4 (3.x calcfvInv): Newton on F from F = a f_AL while |v(F) - v| >= tolerance (at most
    ``max_iterations`` steps, a step skipped where |v'| <= SignificantReal); F/(a f_AL), NOT clamped
    at 0, or None where it did not converge (the initialisation then uses 0)."""
    a = np.float64(activation)
    fal = np.float64(active_force_length_value)
    a_fal = a * fal
    f = a_fal
    err = math.inf
    it = 0
    with np.errstate(all="ignore"):
        while abs(err) >= tolerance and it < max_iterations:
            v = np.float64(fiber_velocity_from_force(f, a, fal, af, flen, threshold))
            dv = np.float64(fiber_velocity_from_force_slope(f, a, fal, af, flen, threshold))
            err = v - np.float64(norm_fiber_velocity)
            if abs(dv) > SIGNIFICANT_REAL:
                f = f - err / dv
            it += 1
        if abs(err) < tolerance:
            return float(f / a_fal)
    return None


def _opensim_equilibrium_one(p, activation, mtu_length, mtu_speed):
    """§4 for one muscle and one state (np.float64 arithmetic: IEEE division by 0 as in C++)."""
    f64 = np.float64
    ma = f64(clamp_activation(activation, p["minimum_activation"]))  # 3.x writes this back into the state
    ml, dml = f64(mtu_length), f64(mtu_speed)
    lts, l0, f_max = f64(p["tendon_slack_length"]), f64(p["optimal_fiber_length"]), f64(p["max_isometric_force"])
    a0, pm = p["pennation_angle_at_optimal"], p["maximum_pennation_angle"]
    e0t, e0m, kpe, gam = p["fmax_tendon_strain"], p["fmax_muscle_strain"], p["kshape_passive"], p["kshape_active"]
    af, flen, theta = p["af"], p["flen"], p["fv_linear_extrap_threshold"]
    h = f64(parallelogram_height(l0, a0))
    lmin = f64(minimum_fiber_length(l0, a0, pm))
    tol = equilibrium_tolerance(f_max)
    vmax_l0 = f64(p["max_contraction_velocity"]) * l0
    rand = MsvcRand()

    def pennation(lce):  # (sin, cos) of the pennation angle at lce
        phi = f64(pennation_angle(lce, l0, a0, pm))
        return f64(sin(phi)), f64(cos(phi))

    with np.errstate(all="ignore"):
        tl = f64(1.01) * lts  # the first guess: a tendon 1% longer than slack (calcFiberLength)
        lce = np.sqrt(h * h + (ml - tl) * (ml - tl)) if ml - tl >= lmin * f64(cos(pm)) else lmin
        sin_phi, cos_phi = pennation(lce)
        tl_n, lce_n = tl / lts, lce / l0
        dlce_n = dml * cos_phi / vmax_l0  # all of the speed in the fiber
        it, ctr, ferr = 0, 0, f64(1.0)
        fse = f64(0.0)
        while abs(ferr) > tol and it < OPENSIM3_MAX_ITERATIONS and ctr < OPENSIM3_MAX_FLOOR_HITS:
            fse = f64(tendon_force_length(tl_n - 1.0, e0t))
            fal = f64(active_force_length(lce_n, gam))
            fpe = f64(passive_force_length(lce_n, e0m, kpe))
            fv = force_velocity_3x(dlce_n, ma, fal, af, flen, theta, tol, FV_MAX_ITERATIONS)
            fv = f64(0.0 if fv is None else fv)  # 0 where the inverse failed
            fm = (ma * fal * fv + fpe) * f_max
            ferr = fm * cos_phi - fse * f_max
            dfal = f64(active_force_length_slope(lce_n, gam))
            dfpe = f64(passive_force_length_slope(lce_n, e0m, kpe))
            dfse = f64(tendon_force_length_slope(tl_n - 1.0, e0t))
            dfm = ((ma * fv) * dfal + dfpe) * f_max / l0
            h2, l2 = h * h, lce * lce
            dfmat_dlce = dfm * cos_phi + fm * h2 / (l2 * lce * np.sqrt(1.0 - h2 / l2))
            dfmat_dlce_at = dfmat_dlce * cos_phi
            dft_dtl = dfse * f_max / lts
            x = h / lce
            dphi_dlce = -h / (l2 * np.sqrt(1.0 - x * x))
            dft_dlce = dfse * (-cos_phi + lce * sin_phi * dphi_dlce) * f_max / lts
            if abs(ferr) > tol:
                d = dfmat_dlce - dft_dlce
                if abs(d) > SIGNIFICANT_REAL:
                    lce = lce - ferr / d  # a full Newton step
                else:  # a flat residual: 3.x's random jump
                    r = f64(rand.next_value()) / f64(MsvcRand.RAND_MAX)
                    lce = lce + 0.5 * l0 * (2.0 * r - 1.0)
                if lce < lmin:
                    ctr += 1
                    lce = lmin
                sin_phi, cos_phi = pennation(lce)
                tl = ml - lce * cos_phi
                lce_n, tl_n = lce / l0, tl / lts
                if abs(dfmat_dlce_at + dft_dtl) > SIGNIFICANT_REAL and tl > lts:  # the speed shared by stiffness
                    dtl = dfmat_dlce_at / (dfmat_dlce_at + dft_dtl) * dml
                else:
                    dtl = dml
                dlce_n = (dml - dtl) * cos_phi / vmax_l0
            it += 1

        def result(status, message, lce, tendon_force):
            return {"fiber_length": float(lce), "tendon_force": float(tendon_force), "iterations": it,
                    "status": status, "message": message, "solution_error": float(ferr), "random_steps": rand.draws}

        if abs(ferr) < tol:  # status 0
            return result("converged", "", lce, fse * f_max)
        if it < OPENSIM3_MAX_ITERATIONS:  # status 1: the fiber at l_min (3.x prints a message)
            _, cos_min = pennation(lmin)
            fse = f64(tendon_force_length((ml - lmin * cos_min) / lts - 1.0, e0t))
            return result("minimum_length", f"fiber at its minimum fiber length of {float(lmin)!r}", lmin, fse * f_max)
    # status 2: 3.x warns and goes on with the optimal fiber length and no force
    return result("failed", f"no equilibrium in {it} iterations: the optimal fiber length, force 0", l0, 0.0)


def opensim_equilibrium(params, activation, mtu_length, mtu_speed=0.0) -> dict:
    """OpenSim 3.0-3.3's ``computeInitialFiberEquilibrium`` (docs/opensim3.md §4), elementwise.

    Returns a dict as ``reference_opensim4.equilibrium_opensim``: ``fiber_length`` (m; l_min where 3.x
    stopped at the minimum length, l_opt where it failed), ``tendon_force`` (N; 0 where it failed),
    ``iterations``, ``status`` ("converged", "minimum_length", "failed": 3.x warned and went on),
    ``message``, ``solution_error``, ``random_steps`` (the draws of 3.x's random jump).
    Scalars for scalar inputs, else arrays.
    """
    arrays = [np.asarray(params[k], dtype=float) for k in FIELDS] + [
        np.asarray(x, dtype=float) for x in (activation, mtu_length, mtu_speed)
    ]
    shape = np.broadcast_shapes(*(x.shape for x in arrays))
    b = [np.broadcast_to(x, shape) for x in arrays]
    res = {"fiber_length": np.empty(shape), "tendon_force": np.empty(shape), "iterations": np.empty(shape, dtype=int),
           "status": np.empty(shape, dtype=object), "message": np.empty(shape, dtype=object),
           "solution_error": np.empty(shape), "random_steps": np.empty(shape, dtype=int)}
    n = len(FIELDS)
    for idx in np.ndindex(shape):
        p = {k: float(b[i][idx]) for i, k in enumerate(FIELDS)}
        r = _opensim_equilibrium_one(p, b[n][idx], b[n + 1][idx], b[n + 2][idx])
        for k in res:
            res[k][idx] = r[k]
    if shape == ():
        return {k: (v[()].item() if hasattr(v[()], "item") else v[()]) for k, v in res.items()}
    return res


#: ``reference_opensim4``'s name for it.
equilibrium_opensim = opensim_equilibrium
