"""docs/opensim4.md §2-§6 for ``thelen.reference_opensim4``: the curves, one function an equation.

§2 activation dynamics, §3 pennation, §4 tendon force-strain, §5 fiber
force-length (and the fiber's stiffness), §6 force-velocity and its
inverse, in the document's order, with the C library's transcendental
functions they are computed with (as OpenSim computes them). All curve
functions take NumPy arrays (or scalars) and broadcast. Part of the slow,
literal NumPy transcription of OpenSim 4.x ``Thelen2003Muscle``
(``thelen.reference_opensim4``, which re-exports every public name here).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .reference_opensim4_params import DEFAULTS, EPS, SIGNIFICANT_REAL


# Elementwise C-library functions (as in thelen.reference: NumPy's own SIMD
# transcendental functions may differ from the C library's by an ulp, and
# OpenSim calls the C library).
def _exp1(x: float) -> float:
    try:
        return math.exp(x)
    except OverflowError:  # np.where evaluates every branch; the C library returns inf
        return math.inf


def _safe(f):
    def g(x: float) -> float:
        try:
            return f(x)
        except ValueError:  # outside the domain: C returns NaN; np.where discards it
            return math.nan

    return g


def _expm11(x: float) -> float:
    try:
        return math.expm1(x)
    except OverflowError:
        return math.inf


_SCALAR: dict[object, Callable[[float], float]] = {}


def _vectorize(f):
    v = np.frompyfunc(f, 1, 1)
    _SCALAR[v] = f
    return v


_vexp = _vectorize(_exp1)
_vexpm1 = _vectorize(_expm11)
_vsin = _vectorize(_safe(math.sin))
_vcos = _vectorize(_safe(math.cos))
_vtan = _vectorize(_safe(math.tan))
_vasin = _vectorize(_safe(math.asin))


def _f(v, x):
    if np.ndim(x) == 0:  # a scalar: the same C function, without the ufunc machinery
        return np.float64(_SCALAR[v](float(x)))
    with np.errstate(over="ignore", invalid="ignore"):
        return np.asarray(v(np.asarray(x, dtype=float)), dtype=float)


def exp(x):
    return _f(_vexp, x)


def expm1(x):
    return _f(_vexpm1, x)


def sin(x):
    return _f(_vsin, x)


def cos(x):
    return _f(_vcos, x)


def tan(x):
    return _f(_vtan, x)


def arcsin(x):
    return _f(_vasin, x)


def _a(x):
    return np.asarray(x, dtype=float)


# ---------------------------------------------------------------------------
# docs/opensim4.md §2: activation dynamics (MuscleFirstOrderActivationDynamicModel)
# ---------------------------------------------------------------------------
def clamp_activation(activation, minimum_activation=0.01):
    """§2: a_bar = clamp(a, a_min, 1). Used everywhere the activation enters."""
    return np.minimum(1.0, np.maximum(_a(minimum_activation), _a(activation)))


def effective_time_constant(excitation, clamped_activation, activation_time_constant=0.015,
                            deactivation_time_constant=0.05):
    """§2 (Thelen 2003 eq. 2): tau = tau_a (0.5 + 1.5 a_bar) if u > a_bar, else tau_d / (0.5 + 1.5 a_bar)."""
    u = _a(excitation)
    ab = _a(clamped_activation)
    return np.where(u > ab, activation_time_constant * (0.5 + 1.5 * ab), deactivation_time_constant / (0.5 + 1.5 * ab))


def activation_rate(excitation, activation, activation_time_constant=0.015, deactivation_time_constant=0.05,
                    minimum_activation=0.01):
    """§2 (Thelen 2003 eq. 1): da/dt = (u - a_bar) / tau(u, a_bar); the excitation u is NOT clamped, the activation is."""
    u = _a(excitation)
    ab = clamp_activation(activation, minimum_activation)
    tau = effective_time_constant(u, ab, activation_time_constant, deactivation_time_constant)
    return (u - ab) / tau


# ---------------------------------------------------------------------------
# docs/opensim4.md §3: pennation (MuscleFixedWidthPennationModel)
# ---------------------------------------------------------------------------
def parallelogram_height(optimal_fiber_length, pennation_angle_at_optimal):
    """§3: h = l_o sin(alpha_o), the constant muscle width."""
    return _a(optimal_fiber_length) * sin(pennation_angle_at_optimal)


def minimum_fiber_length(optimal_fiber_length, pennation_angle_at_optimal, maximum_pennation_angle=DEFAULTS["maximum_pennation_angle"]):
    """§3: l_min = h / sin(phi_max) if phi_max > SignificantReal, else 0.01 l_o.

    For an unpennated muscle (alpha_o = 0, h = 0) this is 0 in OpenSim 4.6,
    so neither the length clamp nor the fiber clamp ever acts on a positive
    fiber length.
    """
    l0 = _a(optimal_fiber_length)
    pm = _a(maximum_pennation_angle)
    h = parallelogram_height(l0, pennation_angle_at_optimal)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(pm > SIGNIFICANT_REAL, h / sin(pm), l0 * 0.01)


def pennation_angle(clamped_fiber_length, optimal_fiber_length, pennation_angle_at_optimal,
                    maximum_pennation_angle=DEFAULTS["maximum_pennation_angle"]):
    """§3: phi = 0 if alpha_o <= eps; asin(h/l) if l > l_min and h/l < sin(phi_max); phi_max otherwise."""
    lm = _a(clamped_fiber_length)
    a0 = _a(pennation_angle_at_optimal)
    pm = _a(maximum_pennation_angle)
    h = parallelogram_height(optimal_fiber_length, a0)
    lmin = minimum_fiber_length(optimal_fiber_length, a0, pm)
    with np.errstate(divide="ignore", invalid="ignore"):
        sin_phi = h / lm
    inside = (lm > lmin) & (sin_phi < sin(pm))
    phi = np.where(inside, arcsin(np.where(inside, sin_phi, 0.0)), pm)
    return np.where(a0 > EPS, phi, 0.0)


def pennation_angular_velocity(clamped_fiber_length, fiber_velocity, pennation_angle, pennation_angle_at_optimal):
    """§3: dphi/dt = -(v / l) tan(phi) (0 for an unpennated muscle, alpha_o <= eps)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        dphi = -(_a(fiber_velocity) / _a(clamped_fiber_length)) * tan(pennation_angle)
    return np.where(_a(pennation_angle_at_optimal) > EPS, dphi, 0.0)


# ---------------------------------------------------------------------------
# docs/opensim4.md §4: tendon force-strain (calcfse)
# ---------------------------------------------------------------------------
KTOE = 3.0  # §4: k_toe
FTOE = 33.0 / 100.0  # §4: F_toe = 0.33
E3 = math.exp(3.0)  # §4: e^3


def tendon_toe_strain(fmax_tendon_strain=0.04):
    """§4: eps_toe = 99 eps_0^T e^3 / (166 e^3 - 67) = 0.6086155379 eps_0^T (Thelen 2003 rounds to 0.609)."""
    return (99.0 * _a(fmax_tendon_strain) * E3) / (166.0 * E3 - 67.0)


def tendon_linear_stiffness(fmax_tendon_strain=0.04):
    """§4: k_lin = 0.67 / (eps_0^T - eps_toe) = 1.7118717395 / eps_0^T (Thelen 2003 rounds to 1.712)."""
    e0 = _a(fmax_tendon_strain)
    return (67.0 / 100.0) * 1.0 / (e0 - tendon_toe_strain(e0))


def tendon_force_length(tendon_strain, fmax_tendon_strain=0.04):
    """§4 (Thelen 2003 eq. 5 with the exact constants): f_SE(eps), 0 at and below slack, no offset."""
    x = _a(tendon_strain)
    e_toe = tendon_toe_strain(fmax_tendon_strain)
    k_lin = tendon_linear_stiffness(fmax_tendon_strain)
    linear = k_lin * (x - e_toe) + FTOE  # eps > eps_toe
    toe = (FTOE / (exp(KTOE) - 1.0)) * (exp(KTOE * x / e_toe) - 1.0)  # 0 < eps <= eps_toe
    return np.where(x > e_toe, linear, np.where(x > 0.0, toe, 0.0))


def tendon_force_length_slope(tendon_strain, fmax_tendon_strain=0.04):
    """§4: df_SE/deps (k_lin above the toe, the exponential's slope in it, 0 when slack)."""
    x = _a(tendon_strain)
    e_toe = tendon_toe_strain(fmax_tendon_strain)
    k_lin = tendon_linear_stiffness(fmax_tendon_strain)
    toe = (FTOE / (exp(KTOE) - 1.0)) * (KTOE / e_toe) * exp(KTOE * x / e_toe)
    return np.where(x > e_toe, k_lin + 0.0 * x, np.where(x > 0.0, toe, 0.0))


def tendon_potential_energy(tendon_strain, fmax_tendon_strain, max_isometric_force, tendon_slack_length):
    """Energy stored in the tendon, J: F_max l_s times the integral of f_SE from 0 to eps.

    docs/opensim4.md §9: OpenSim 4.6 reports it (getTendonPotentialEnergy)
    from the closed-form integral of §4's curve, evaluated as a difference of
    antiderivatives of size F_max l_s; here in the direct form
    C [(eps_toe/k_toe)(exp(k_toe eps/eps_toe) - 1) - eps] in the toe and
    toe(eps_toe) + k_lin (eps - eps_toe)^2 / 2 + F_toe (eps - eps_toe) above.
    """
    x = _a(tendon_strain)
    e_toe = tendon_toe_strain(fmax_tendon_strain)
    k_lin = tendon_linear_stiffness(fmax_tendon_strain)
    c = FTOE / (exp(KTOE) - 1.0)

    def toe(e):
        x = KTOE * e / e_toe
        return c * (e_toe / KTOE) * (expm1(x) - x)

    d = x - e_toe
    above = toe(e_toe) + 0.5 * k_lin * d * d + FTOE * d
    pe = np.where(x > e_toe, above, np.where(x > 0.0, toe(x), 0.0))
    return _a(max_isometric_force) * _a(tendon_slack_length) * pe


# ---------------------------------------------------------------------------
# docs/opensim4.md §5: fiber force-length curves
# ---------------------------------------------------------------------------
def active_force_length(norm_fiber_length, kshape_active=0.45):
    """§5 (Thelen 2003 eq. 4): f_AL = exp(-(l - 1)^2 / gamma), always > 0."""
    x = _a(norm_fiber_length)
    return exp(-((x - 1.0) * (x - 1.0)) / kshape_active)


def active_force_length_slope(norm_fiber_length, kshape_active=0.45):
    """§5: df_AL/dl = -2 (l - 1)/gamma exp(-(l - 1)^2 / gamma)."""
    t = _a(norm_fiber_length) - 1.0
    g = 1.0 / _a(kshape_active)
    return -2.0 * t * g * exp(-(t * t) * g)


def passive_force_length(norm_fiber_length, fmax_muscle_strain=0.6, kshape_passive=5.0):
    """§5 (Thelen 2003 eq. 3): (exp(k_PE (l - 1)/eps_0^M) - 1)/(exp(k_PE) - 1) for l > 1, else 0.

    Exponential for every l > 1: no linear continuation.
    """
    x = _a(norm_fiber_length)
    e0 = _a(fmax_muscle_strain)
    k = _a(kshape_passive)
    f = (exp(k * (x - 1.0) / e0) - 1.0) / (exp(k) - 1.0)
    return np.where(x > 1.0, f, 0.0)


def passive_force_length_slope(norm_fiber_length, fmax_muscle_strain=0.6, kshape_passive=5.0):
    """§5: df_PE/dl = (k_PE/eps_0^M) exp(k_PE (l - 1)/eps_0^M)/(exp(k_PE) - 1) for l > 1, else 0."""
    x = _a(norm_fiber_length)
    t1 = 1.0 / _a(fmax_muscle_strain)
    k = _a(kshape_passive)
    d = k * t1 * exp(k * (x - 1.0) * t1) / (exp(k) - 1.0)
    return np.where(x > 1.0, d, 0.0)


def fiber_potential_energy(x, fmax_muscle_strain, kshape_passive, max_isometric_force, optimal_fiber_length):
    """Energy OpenSim 4.6 reports as stored in the passive fiber (getFiberPotentialEnergy), J.

    docs/opensim4.md §9. It is F_max l_o times the integral of §5's f_PE
    from 1 to ``x``: (1/(e^k - 1)) (eps_0^M/k) (expm1(y) - y), y = k (x - 1)/eps_0^M,
    for x > 1, else 0. OpenSim 4.6 passes the fiber length *in metres* as
    ``x`` (where the normalized length belongs), so for every fiber shorter
    than 1 m its value is exactly 0; :func:`evaluate` reproduces that.
    """
    x = _a(x)
    e0 = _a(fmax_muscle_strain)
    k = _a(kshape_passive)
    y = (k / e0) * (x - 1.0)
    pe = (1.0 / (exp(k) - 1.0)) * (e0 / k) * (expm1(y) - y)
    return np.where(x > 1.0, _a(max_isometric_force) * _a(optimal_fiber_length) * pe, 0.0)


# ---------------------------------------------------------------------------
# docs/opensim4.md §6: force-velocity, the fiber velocity from the force
# ---------------------------------------------------------------------------
def _b_and_slope(f, afl, af, flen, concentric):
    """§6 (Thelen 2003 eq. 7): b(F) and db/dF, concentric or eccentric row."""
    b_c = afl + f / af
    db_c = 1.0 / af + 0.0 * f
    b_e = ((2.0 + 2.0 / af) * (afl * flen - f)) / (flen - 1.0)
    db_e = ((2.0 + 2.0 / af) * (-1.0)) / (flen - 1.0) + 0.0 * f
    return np.where(concentric, b_c, b_e), np.where(concentric, db_c, db_e)


def fiber_velocity_from_force(active_force, clamped_activation, active_force_length_value, af=0.25, flen=1.4,
                              fv_linear_extrap_threshold=0.95):
    """§6 (calcdlceN): the normalized fiber velocity v(F) for F = a_bar f_AL f_V, in units of v_max l_o.

    A = a_bar f_AL, g = 0.25 + 0.75 a_bar. For 0 < F < theta Flen A:
    v = g (F - A) / b(F) (Thelen 2003 eqs. 6 and 7, no damping). Otherwise a
    straight line through the anchor F0 (0, or theta Flen A) with the
    analytic slope v'(F0) = g/b - g (F0 - A) b'/b^2.
    """
    f = _a(active_force)
    a = _a(clamped_activation)
    afl = a * _a(active_force_length_value)
    g = 0.25 + 0.75 * a
    asy_e = afl * flen  # eccentric asymptote
    inside = (f > 0.0) & (f < asy_e * fv_linear_extrap_threshold)
    with np.errstate(divide="ignore", invalid="ignore"):
        b, _ = _b_and_slope(f, afl, af, flen, f <= afl)
        curve = g * (f - afl) / b
        f0 = np.where(f <= 0.0, 0.0, fv_linear_extrap_threshold * asy_e)  # anchor of the extrapolation
        b0, db0 = _b_and_slope(f0, afl, af, flen, f <= 0.0)
        v0 = g * (f0 - afl) / b0
        slope = g * 1.0 / b0 - (g * (f0 - afl) / (b0 * b0)) * db0
        line = v0 + slope * (f - f0)
    return np.where(inside, curve, line)


def fiber_velocity_from_force_slope(active_force, clamped_activation, active_force_length_value, af=0.25, flen=1.4,
                                    fv_linear_extrap_threshold=0.95):
    """§6 (calcDdlceDaFalFv): dv/dF, analytic, the anchor's slope outside (0, theta Flen A)."""
    f = _a(active_force)
    a = _a(clamped_activation)
    afl = a * _a(active_force_length_value)
    g = 0.25 + 0.75 * a
    asy_e = afl * flen
    inside = (f > 0.0) & (f < asy_e * fv_linear_extrap_threshold)
    fx = np.where(inside, f, np.where(f <= 0.0, 0.0, fv_linear_extrap_threshold * asy_e))
    conc = np.where(inside, f <= afl, f <= 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        b, db = _b_and_slope(fx, afl, af, flen, conc)
        return g * 1.0 / b - (g * (fx - afl) / (b * b)) * db


class ForceVelocityInverseError(RuntimeError):
    """§6: calcfvInv's "Solver for force-velocity multiplier failed to converge"."""


def force_velocity_inverse(clamped_activation, active_force_length_value, norm_fiber_velocity, tolerance,
                           max_iterations=100, af=0.25, flen=1.4, fv_linear_extrap_threshold=0.95):
    """§6 (calcfvInv): f_V from a normalized velocity by Newton on F, one scalar at a time.

    Start at F = a_bar f_AL (f_V = 1); repeat while |v(F) - v_target| >=
    tolerance and fewer than ``max_iterations`` steps: F -= (v(F) - v_target)
    / v'(F) (skipped when |v'| <= SignificantReal). Returns max(0, F/(a_bar
    f_AL)); raises :class:`ForceVelocityInverseError` if it did not converge.
    """
    a = float(clamped_activation)
    fal = float(active_force_length_value)
    target = float(norm_fiber_velocity)
    err = 1.0
    it = 0
    f = np.float64(1.0 * a * fal)  # F = f_V a f_AL with f_V = 1
    with np.errstate(all="ignore"):
        while abs(err) >= tolerance and it < max_iterations:
            v1 = float(fiber_velocity_from_force(f, a, fal, af, flen, fv_linear_extrap_threshold))
            err = v1 - target
            d = float(fiber_velocity_from_force_slope(f, a, fal, af, flen, fv_linear_extrap_threshold))
            if abs(d) > SIGNIFICANT_REAL:
                f = f + np.float64(-err) / np.float64(d)
            it += 1
        if abs(err) < tolerance:
            return max(0.0, float(f / np.float64(a * fal)))
    raise ForceVelocityInverseError("Solver for force-velocity multiplier failed to converge.")


# ---------------------------------------------------------------------------
# docs/opensim4.md §5: the fiber's stiffness (the muscle at one instant and §7 take it)
# ---------------------------------------------------------------------------
def _p(params, name):
    return np.asarray(params[name], dtype=float)


def _fiber_stiffness(clamped_activation, force_velocity, norm_fiber_length, params):
    """§5: dF_M/dl = F_max/l_o (a_bar f_V f_AL' + f_PE')."""
    d_fal = active_force_length_slope(norm_fiber_length, _p(params, "kshape_active"))
    d_fpe = passive_force_length_slope(norm_fiber_length, _p(params, "fmax_muscle_strain"), _p(params, "kshape_passive"))
    return ((clamped_activation * force_velocity) * d_fal + d_fpe) * _p(params, "max_isometric_force") * (
        1.0 / _p(params, "optimal_fiber_length")
    )


def _dcos_dl(fiber_length, height):
    """§5: d cos(phi)/dl = h^2 / (l^3 sqrt(1 - h^2/l^2))."""
    lm = _a(fiber_length)
    h2 = height * height
    l2 = lm * lm
    with np.errstate(divide="ignore", invalid="ignore"):
        return h2 / (l2 * lm * np.sqrt(1.0 - h2 / l2))
