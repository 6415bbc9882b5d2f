"""docs/opensim4.md §7 for ``thelen.reference_opensim4``: OpenSim 4.6's ``computeInitialFiberEquilibrium``.

:func:`equilibrium_opensim`, elementwise, step by step as the document
numbers them (Newton with backtracking on the fiber length, the velocity
shared by stiffness, the force-velocity multiplier from calcfvInv). Part of
the slow, literal NumPy transcription of OpenSim 4.x ``Thelen2003Muscle``
(``thelen.reference_opensim4``, which re-exports every public name here).
"""

from __future__ import annotations

import math

import numpy as np

from .reference_opensim4_curves import (ForceVelocityInverseError, _dcos_dl, _fiber_stiffness, active_force_length,
                                        clamp_activation, cos, force_velocity_inverse, minimum_fiber_length,
                                        parallelogram_height, passive_force_length, pennation_angle, tendon_force_length,
                                        tendon_force_length_slope)
from .reference_opensim4_params import FIELDS, SIGNIFICANT_REAL, SQRT_EPS

# ---------------------------------------------------------------------------
# docs/opensim4.md §7: computeInitialFiberEquilibrium
# ---------------------------------------------------------------------------
EQUILIBRIUM_MAX_ITERATIONS = 20  # §7 step 2 (200 before May 2017)
FV_INVERSE_MAX_ITERATIONS = 100  # §7 step 4


def equilibrium_tolerance(max_isometric_force):
    """§7 step 2: tol = max(1e-8 F_max, 10 SignificantReal), in newtons."""
    return max(1e-8 * float(max_isometric_force), SIGNIFICANT_REAL * 10.0)


def _sign(x: float) -> float:
    """SimTK::sign: 1, -1, or 0 (also for NaN, unlike np.sign)."""
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def _equilibrium_one(p, activation, mtu_length, mtu_speed):
    """§7 for one muscle and one state: returns the result dict."""
    ma = float(clamp_activation(activation, p["minimum_activation"]))  # step 1: a_bar
    ml = float(mtu_length)
    dml = float(mtu_speed)
    tsl = p["tendon_slack_length"]
    ofl = p["optimal_fiber_length"]
    a0 = p["pennation_angle_at_optimal"]
    pm = p["maximum_pennation_angle"]
    fiso = p["max_isometric_force"]
    vmax = p["max_contraction_velocity"]
    af, flen, theta = p["af"], p["flen"], p["fv_linear_extrap_threshold"]
    vol = float(parallelogram_height(ofl, a0))
    lmin = float(minimum_fiber_length(ofl, a0, pm))
    tol = equilibrium_tolerance(fiso)  # step 2
    max_iter = EQUILIBRIUM_MAX_ITERATIONS
    S = {}  # the solver's variables, as in the document

    # step 3: initial guess, tendon at 1.01 l_s; f_V = 1
    tl = tsl * 1.01
    lce_at = ml - tl
    if lce_at >= lmin * float(cos(pm)):
        lce = math.sqrt(vol * vol + lce_at * lce_at)
    else:
        lce = lmin
    S.update(lce=lce, fv=1.0, Fm=0.0)

    def position():  # lengths and angles at S["lce"]
        lce = S["lce"]
        phi = float(pennation_angle(lce, ofl, a0, pm))
        cosphi = math.cos(phi)
        tl = ml - lce * cosphi
        S.update(phi=phi, cosphi=cosphi, tl=tl, lceN=lce / ofl, tlN=tl / tsl)

    def multipliers():
        S["fse"] = float(tendon_force_length(S["tlN"] - 1.0, p["fmax_tendon_strain"]))
        S["fal"] = float(active_force_length(S["lceN"], p["kshape_active"]))
        S["fpe"] = float(passive_force_length(S["lceN"], p["fmax_muscle_strain"], p["kshape_passive"]))

    def force_error():  # step 5: r = F_max (a f_AL f_V + f_PE) cos(phi) - F_max f_SE
        Fm = (ma * S["fal"] * S["fv"] + S["fpe"]) * fiso
        S.update(Fm=Fm, ferr=Fm * S["cosphi"] - S["fse"] * fiso)

    def partials():  # step 5: dF_MAT/dl, dF_T/dl (and the stiffnesses of step 4)
        lce, phi, cosphi = S["lce"], S["phi"], S["cosphi"]
        with np.errstate(all="ignore"):
            dFm = float(_fiber_stiffness(ma, S["fv"], lce / ofl, p))
            dFmAT = dFm * cosphi + S["Fm"] * float(_dcos_dl(lce, vol))  # uses the last F_M (0 at first)
            dfse = float(tendon_force_length_slope(S["tl"] / tsl - 1.0, p["fmax_tendon_strain"]))
            t = np.float64(vol) / np.float64(lce)
            dphi_dl = float(-np.float64(vol) / (np.float64(lce) * lce * np.sqrt(1.0 - t * t)))
        dtl_dl = -math.cos(phi) + lce * math.sin(phi) * dphi_dl
        S.update(dFmAT_dlce=dFmAT, dFmAT_dlceAT=dFmAT * cosphi, dFt_dtl=dfse * (fiso / tsl),
                 dFt_dlce=dfse * dtl_dl * (fiso / tsl))

    def velocity():  # step 4: share v_MT by stiffness, f_V from calcfvInv
        kf, kt = S["dFmAT_dlceAT"], S["dFt_dtl"]
        if abs(kf + kt) > SIGNIFICANT_REAL and S["tl"] > tsl:
            dtl = (kf / (kf + kt)) * dml
        else:
            dtl = dml
        dlce = (dml - dtl) * S["cosphi"]
        dlceN = dlce / (vmax * ofl)
        S["fv"] = force_velocity_inverse(ma, S["fal"], dlceN, tol, FV_INVERSE_MAX_ITERATIONS, af, flen, theta)

    def result(status, message, lce, fse, it):
        return {
            "fiber_length": lce,
            "tendon_force": fse * fiso if fse is not None else math.nan,
            "iterations": it,
            "status": status,
            "message": message,
            "solution_error": S.get("ferr", math.nan),
        }

    it = 0
    try:
        position()
        multipliers()
        partials()  # the first slope: F_M is still 0 here (a quirk OpenSim has)
        velocity()
        force_error()
        partials()
        ferr_prev, lce_prev = S["ferr"], S["lce"]
        # step 6: Newton with backtracking
        while abs(S["ferr"]) > tol and it < max_iter:
            slope = S["dFmAT_dlce"] - S["dFt_dlce"]
            h = 1.0
            while abs(S["ferr"]) >= abs(ferr_prev):
                with np.errstate(all="ignore"):
                    delta = float(np.float64(-h * ferr_prev) / np.float64(slope))
                if abs(delta) > SIGNIFICANT_REAL:
                    lce = lce_prev + delta
                else:  # stagnated: nudge from the other side, and stop the line search
                    lce = lce_prev - _sign(delta) * SQRT_EPS
                    h = 0.0
                if lce < lmin:
                    lce = lmin
                S["lce"] = lce
                position()
                multipliers()
                force_error()  # f_V held fixed in the line search
                if h <= SQRT_EPS:
                    break
                h = 0.5 * h
            ferr_prev, lce_prev = S["ferr"], S["lce"]
            partials()
            velocity()
            it += 1
    except ForceVelocityInverseError as exc:  # OpenSim rethrows it as MuscleCannotEquilibrate
        S["ferr"] = math.nan
        return result("failed", f"MuscleCannotEquilibrate: {exc}", math.nan, None, it)

    # step 7: outcome
    if abs(S["ferr"]) < tol:
        return result("converged", "", S["lce"], S["fse"], it)
    if S["lce"] <= lmin:
        S["lce"] = lmin
        position()
        fse = float(tendon_force_length(S["tlN"] - 1.0, p["fmax_tendon_strain"]))
        return result("minimum_length", f"fiber at its minimum fiber length of {lmin!r}", lmin, fse, it)
    return result(
        "failed",
        f"MuscleCannotEquilibrate: solution error {abs(S['ferr'])!r} exceeds tolerance of {tol!r} after {it} "
        f"iterations (limit {max_iter}); activation {ma!r}, fiber length {S['lce']!r}",
        math.nan, None, it,
    )


def equilibrium_opensim(params, activation, mtu_length, mtu_speed=0.0) -> dict:
    """OpenSim 4.6's ``computeInitialFiberEquilibrium`` (docs/opensim4.md §7), elementwise.

    Returns a dict: ``fiber_length`` (m; NaN where it failed; l_min in the
    warning case), ``tendon_force`` (N, the actuation OpenSim sets),
    ``iterations``, ``status`` ("converged", "minimum_length" where OpenSim
    logs its warning and sets l_min, "failed" where it throws
    MuscleCannotEquilibrate), ``message`` and ``solution_error`` (the final
    residual r, N; NaN where calcfvInv failed). Scalars for scalar inputs,
    else arrays (``status`` and ``message`` as object arrays).
    """
    keys = FIELDS
    arrays = [np.asarray(params[k], dtype=float) for k in keys] + [
        np.asarray(x, dtype=float) for x in (activation, mtu_length, mtu_speed)
    ]
    shape = np.broadcast_shapes(*(x.shape for x in arrays))
    b = [np.broadcast_to(x, shape) for x in arrays]
    res = {"fiber_length": np.empty(shape), "tendon_force": np.empty(shape), "iterations": np.empty(shape, dtype=int),
           "status": np.empty(shape, dtype=object), "message": np.empty(shape, dtype=object),
           "solution_error": np.empty(shape)}
    for idx in np.ndindex(shape):
        p = {k: float(b[i][idx]) for i, k in enumerate(keys)}
        n = len(keys)
        r = _equilibrium_one(p, b[n][idx], b[n + 1][idx], b[n + 2][idx])
        for k in res:
            res[k][idx] = r[k]
    if shape == ():
        return {k: (v[()].item() if hasattr(v[()], "item") else v[()]) for k, v in res.items()}
    return res
