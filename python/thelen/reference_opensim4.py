"""A slow, literal NumPy transcription of OpenSim 4.x ``Thelen2003Muscle`` ("opensim4").

Source: ``docs/opensim4.md``, the OpenSim 3.x/4.x formulation of the Thelen
2003 muscle exactly as OpenSim 4.6 computes it (D. G. Thelen, J Biomech Eng
125:70-77, 2003, with OpenSim's changes: exact tendon constants, the
activation clamped inside the model, no damping, linear
extrapolations of the force-velocity inverse with analytic slopes, a minimum
fiber length and a unilateral fiber clamp). Each function below is one
equation or one numbered step of that document, in its order (§1 parameters,
§2 activation, §3 pennation, §4 tendon, §5 fiber force-length, §6
force-velocity, §7 initial equilibrium), so the two read side by side.
Nothing here is optimised: it is meant to be checked against the document by
eye and against OpenSim 4.6 by ``tests/test_reference_opensim4.py``.

The arithmetic follows OpenSim's order of operations where that is cheap to
do, and every transcendental function is the C library's (as in
``thelen.reference``), so most outputs agree with OpenSim bit for bit.

All curve functions take NumPy arrays (or scalars) and broadcast. Parameters
are a plain dict of the 16 fields of :data:`DEFAULTS` (scalars or arrays).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

# ---------------------------------------------------------------------------
# SimTK constants (double precision)
# ---------------------------------------------------------------------------
EPS = float(np.finfo(float).eps)  # SimTK::Eps = 2^-52
SQRT_EPS = math.sqrt(EPS)  # SimTK::SqrtEps = 1.49e-8
#: SimTK::SignificantReal = Eps^(7/8) = 2.0097183471152322e-14. Checked
#: against OpenSim 4.6 to the bit: a maximum pennation angle equal to this
#: value takes the "straight muscle" branch of the minimum fiber length (it is
#: not > SignificantReal) while the next double up does not, and a time
#: constant equal to it is accepted while the next double down is refused.
SIGNIFICANT_REAL = float(EPS**0.875)

# ---------------------------------------------------------------------------
# docs/opensim4.md §1: parameters, OpenSim 4.6 defaults, in the design order
# ---------------------------------------------------------------------------
DEFAULTS: dict[str, float] = {
    "max_isometric_force": 1000.0,  # F_max, N
    "optimal_fiber_length": 0.1,  # l_o, m
    "tendon_slack_length": 0.2,  # l_s, m
    "pennation_angle_at_optimal": 0.0,  # alpha_o, rad
    "activation_time_constant": 0.015,  # tau_a, s
    "deactivation_time_constant": 0.05,  # tau_d, s
    "max_contraction_velocity": 10.0,  # v_max, l_o/s
    "minimum_activation": 0.01,  # a_min
    "fmax_tendon_strain": 0.04,  # eps_0^T (FmaxTendonStrain)
    "fmax_muscle_strain": 0.6,  # eps_0^M (FmaxMuscleStrain)
    "kshape_active": 0.45,  # gamma (KshapeActive)
    "kshape_passive": 5.0,  # k_PE (KshapePassive)
    "af": 0.25,  # Af
    "flen": 1.4,  # Flen
    "fv_linear_extrap_threshold": 0.95,  # theta
    "maximum_pennation_angle": math.acos(0.1),  # phi_max = 84.26 deg
}
FIELDS: tuple[str, ...] = tuple(DEFAULTS)

#: OpenSim 4.6 property name of each field.
PROPERTY_NAMES: dict[str, str] = {
    "max_isometric_force": "max_isometric_force",
    "optimal_fiber_length": "optimal_fiber_length",
    "tendon_slack_length": "tendon_slack_length",
    "pennation_angle_at_optimal": "pennation_angle_at_optimal",
    "activation_time_constant": "activation_time_constant",
    "deactivation_time_constant": "deactivation_time_constant",
    "max_contraction_velocity": "max_contraction_velocity",
    "minimum_activation": "minimum_activation",
    "fmax_tendon_strain": "FmaxTendonStrain",
    "fmax_muscle_strain": "FmaxMuscleStrain",
    "kshape_active": "KshapeActive",
    "kshape_passive": "KshapePassive",
    "af": "Af",
    "flen": "Flen",
    "fv_linear_extrap_threshold": "fv_linear_extrap_threshold",
    "maximum_pennation_angle": "maximum_pennation_angle",
}

#: The outputs of :func:`evaluate`, in order (``activation_rate`` only with an excitation).
OUTPUTS: tuple[str, ...] = (
    "clamped_activation",
    "clamped_fiber_length",
    "norm_fiber_length",
    "fiber_length_along_tendon",
    "pennation_angle",
    "cos_pennation",
    "tendon_length",
    "tendon_strain",
    "norm_tendon_force",
    "tendon_force",
    "active_force_length",
    "passive_force_length",
    "force_velocity",
    "fiber_force",
    "active_fiber_force",
    "passive_fiber_force",
    "fiber_force_along_tendon",
    "active_fiber_force_along_tendon",
    "passive_fiber_force_along_tendon",
    "max_contraction_velocity",
    "norm_fiber_velocity",
    "fiber_velocity",
    "fiber_velocity_along_tendon",
    "pennation_angular_velocity",
    "tendon_velocity",
    "fiber_stiffness",
    "fiber_stiffness_along_tendon",
    "tendon_stiffness",
    "muscle_stiffness",
    "fiber_potential_energy",
    "tendon_potential_energy",
    "muscle_potential_energy",
    "fiber_active_power",
    "fiber_passive_power",
    "tendon_power",
    "muscle_power",
    "at_minimum_length",
    "fiber_clamped",
    "activation_rate",
)


def validate(params) -> None:
    """Raise ``ValueError`` (naming the field and the rule) unless ``params`` is a valid muscle.

    The rules OpenSim 4.6 enforces when the muscle is finalized (each checked
    against the wheel by the tests):

    * fmax_tendon_strain, fmax_muscle_strain, kshape_active, kshape_passive,
      af > 0 (``Thelen2003Muscle::extendFinalizeFromProperties``);
    * flen > 1, then fv_linear_extrap_threshold > 1/flen;
    * minimum_activation >= 0.01 (and min_control >= it, which the harness
      arranges), and < 1 (the activation model);
    * activation/deactivation time constants >= SignificantReal (OpenSim
      refuses anything below it; its message says "greater than zero");
    * optimal_fiber_length > 0, pennation_angle_at_optimal in [0, pi/2),
      maximum_pennation_angle in [0, pi/2] (the pennation model).

    On top of these, every field must be finite, and max_isometric_force,
    tendon_slack_length and max_contraction_velocity must be > 0: OpenSim
    4.6 accepts a zero or negative F_max, l_s or v_max and a NaN in several
    fields without complaint, but the model is meaningless there.
    Arrays are checked elementwise; the message names the first failing rule.
    """
    p = {k: np.asarray(params[k], dtype=float) for k in FIELDS}
    for k in FIELDS:
        if not np.all(np.isfinite(p[k])):
            raise ValueError(f"{k} must be finite")

    def need(ok, field, rule):
        if not np.all(ok):
            raise ValueError(f"{field} must be {rule}")

    for k in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "max_contraction_velocity"):
        need(p[k] > 0.0, k, "> 0")
    for k in ("fmax_tendon_strain", "fmax_muscle_strain", "kshape_active", "kshape_passive", "af"):
        need(p[k] > 0.0, k, "> 0")
    need(p["flen"] > 1.0, "flen", "> 1")
    need(p["fv_linear_extrap_threshold"] > 1.0 / p["flen"], "fv_linear_extrap_threshold", "> 1/flen")
    need(p["minimum_activation"] >= 0.01, "minimum_activation", ">= 0.01")
    need(p["minimum_activation"] < 1.0, "minimum_activation", "< 1")
    for k in ("activation_time_constant", "deactivation_time_constant"):
        need(p[k] >= SIGNIFICANT_REAL, k, f">= SignificantReal ({SIGNIFICANT_REAL!r})")
    a0 = p["pennation_angle_at_optimal"]
    need((a0 >= 0.0) & (a0 < math.pi / 2), "pennation_angle_at_optimal", "in [0, pi/2)")
    pm = p["maximum_pennation_angle"]
    need((pm >= 0.0) & (pm <= math.pi / 2), "maximum_pennation_angle", "in [0, pi/2]")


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
# docs/opensim4.md §3-§6: the muscle at one instant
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


def _series_stiffness(k_fiber, k_tendon):
    """§5: k_f k_T / (k_f + k_T), set to 0 when the product is 0 (or not a number) or the sum is tiny."""
    prod = k_fiber * k_tendon
    tot = k_fiber + k_tendon
    ok = (np.abs(prod) > 0.0) & (np.abs(tot) > SIGNIFICANT_REAL)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, prod / np.where(ok, tot, 1.0), 0.0)


def evaluate(params, activation, fiber_length, mtu_length, excitation=None, mtu_speed=0.0):
    """Every quantity of docs/opensim4.md at one instant, as a dict of arrays (order: :data:`OUTPUTS`).

    ``activation`` and ``fiber_length`` are the states (any finite value; the
    model clamps them), ``mtu_length`` and ``mtu_speed`` the path's length and
    lengthening speed, ``excitation`` the control (not clamped). Without an
    excitation ``activation_rate`` is absent (as in ``thelen.reference``).
    """
    f0 = _p(params, "max_isometric_force")
    l0 = _p(params, "optimal_fiber_length")
    lts = _p(params, "tendon_slack_length")
    a0 = _p(params, "pennation_angle_at_optimal")
    pm = _p(params, "maximum_pennation_angle")
    vmax = _p(params, "max_contraction_velocity")
    af, flen, theta = _p(params, "af"), _p(params, "flen"), _p(params, "fv_linear_extrap_threshold")
    a_state = _a(activation)
    l_state = _a(fiber_length)
    lmt = _a(mtu_length)
    vmt = _a(mtu_speed)

    # §2: the clamped activation, used everywhere below
    a = clamp_activation(a_state, _p(params, "minimum_activation"))
    # §3: the fiber-length state is clamped to l_min before anything else uses it
    h = parallelogram_height(l0, a0)
    lmin = minimum_fiber_length(l0, a0, pm)
    lm = np.maximum(lmin, l_state)
    norm_lm = lm / l0
    phi = pennation_angle(lm, l0, a0, pm)
    cos_phi = cos(phi)
    sin_phi = sin(phi)
    lt = lmt - lm * cos_phi  # §3: l_T = l_MT - l cos(phi)
    strain = lt / lts - 1.0  # §3: eps_T = l_T / l_s - 1
    # §4, §5: the multipliers
    fse = tendon_force_length(strain, _p(params, "fmax_tendon_strain"))
    fal = active_force_length(norm_lm, _p(params, "kshape_active"))
    fpe = passive_force_length(norm_lm, _p(params, "fmax_muscle_strain"), _p(params, "kshape_passive"))
    # §6: F = f_SE / cos(phi) - f_PE (= a_bar f_AL f_V), f_V = F / (a_bar f_AL), then v(F)
    afalfv = (fse / cos_phi) - fpe
    fv = afalfv / (a * fal)
    dlce_n = fiber_velocity_from_force(afalfv, a, fal, af, flen, theta)
    dlce = dlce_n * vmax * l0
    dphi = pennation_angular_velocity(lm, dlce, phi, a0)
    dlce_at = dlce * cos_phi - lm * sin_phi * dphi  # §3: v cos(phi) - l sin(phi) dphi/dt
    # §3: the unilateral fiber clamp: state l <= l_min and still shortening
    clamped = (l_state <= lmin) & (dlce_n <= 0.0)
    dlce = np.where(clamped, 0.0, dlce)
    dlce_at = np.where(clamped, 0.0, dlce_at)
    dlce_n = np.where(clamped, 0.0, dlce_n)
    dphi = np.where(clamped, 0.0, dphi)
    fv = np.where(clamped, 1.0, fv)
    dtl = vmt - dlce * cos_phi + lm * sin_phi * dphi  # §3: v_T = v_MT - v cos(phi) + l sin(phi) dphi/dt

    # §5: forces (0 fiber and active force under the clamp)
    active = np.where(clamped, 0.0, (a * fal * fv) * f0)
    fiber = np.where(clamped, 0.0, (a * fal * fv + fpe) * f0)
    passive = fpe * f0
    tendon = fse * f0
    # §5: stiffnesses (all 0 under the clamp)
    k_fiber = _fiber_stiffness(a, fv, norm_lm, params)
    with np.errstate(invalid="ignore"):  # 0 * inf at phi = 90 deg under the clamp, discarded below
        k_fiber_at = (k_fiber * cos_phi + fiber * _dcos_dl(lm, h)) * cos_phi
    k_tendon = tendon_force_length_slope(strain, _p(params, "fmax_tendon_strain")) * (f0 / lts)
    k_fiber = np.where(clamped, 0.0, k_fiber)
    k_fiber_at = np.where(clamped, 0.0, k_fiber_at)
    k_tendon = np.where(clamped, 0.0, k_tendon)
    k_muscle = _series_stiffness(k_fiber_at, k_tendon)
    # energies and powers as OpenSim 4.6 reports them (see fiber_potential_energy)
    pe_fiber = fiber_potential_energy(lm, _p(params, "fmax_muscle_strain"), _p(params, "kshape_passive"), f0, l0)
    pe_tendon = tendon_potential_energy(strain, _p(params, "fmax_tendon_strain"), f0, lts)

    out = {
        "clamped_activation": a,
        "clamped_fiber_length": lm,
        "norm_fiber_length": norm_lm,
        "fiber_length_along_tendon": lm * cos_phi,
        "pennation_angle": phi,
        "cos_pennation": cos_phi,
        "tendon_length": lt,
        "tendon_strain": strain,
        "norm_tendon_force": fse,
        "tendon_force": tendon,
        "active_force_length": fal,
        "passive_force_length": fpe,
        "force_velocity": fv,
        "fiber_force": fiber,
        "active_fiber_force": active,
        "passive_fiber_force": passive,
        "fiber_force_along_tendon": fiber * cos_phi,
        "active_fiber_force_along_tendon": active * cos_phi,
        "passive_fiber_force_along_tendon": passive * cos_phi,
        "max_contraction_velocity": vmax * l0,
        "norm_fiber_velocity": dlce_n,
        "fiber_velocity": dlce,
        "fiber_velocity_along_tendon": dlce_at,
        "pennation_angular_velocity": dphi,
        "tendon_velocity": dtl,
        "fiber_stiffness": k_fiber,
        "fiber_stiffness_along_tendon": k_fiber_at,
        "tendon_stiffness": k_tendon,
        "muscle_stiffness": k_muscle,
        "fiber_potential_energy": pe_fiber,
        "tendon_potential_energy": pe_tendon,
        "muscle_potential_energy": pe_fiber + pe_tendon,
        "fiber_active_power": -active * dlce,
        "fiber_passive_power": -passive * dlce,
        "tendon_power": -tendon * dtl,
        "muscle_power": -tendon * vmt,
        "at_minimum_length": np.where(l_state <= lmin, 1.0, 0.0),
        "fiber_clamped": np.where(clamped, 1.0, 0.0),
    }
    if excitation is not None:
        out["activation_rate"] = activation_rate(
            excitation, a_state, _p(params, "activation_time_constant"), _p(params, "deactivation_time_constant"),
            _p(params, "minimum_activation"),
        )
    shape = np.broadcast_shapes(*(np.shape(v) for v in out.values()))
    return {k: np.broadcast_to(v, shape).copy() for k, v in out.items()}


def derivatives(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0):
    """The state derivatives (da/dt, dl/dt) an integrator calls (§2 and §6, with the fiber clamp)."""
    out = evaluate(params, activation, fiber_length, mtu_length, excitation=excitation, mtu_speed=mtu_speed)
    return out["activation_rate"], out["fiber_velocity"]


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
