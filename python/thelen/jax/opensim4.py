"""The ``"opensim4"`` muscle at one instant in JAX: docs/opensim4.md §2-§6.

The same equations, in the same order and with the same operations, as
``thelen.reference_opensim4`` (the literal NumPy oracle, section by section
of docs/opensim4.md) and ``crates/thelen/src/opensim4/muscle.rs``. As in
``thelen.jax.opensim2`` only the piecewise forms differ: a branch that
``jnp.where`` discards is evaluated at a safe argument chosen under the same
condition, and clamps are written as selections (``jnp.maximum`` would give
half a derivative to each side at a tie), so a gradient is never NaN in the
valid domain and is the selected branch's at a breakpoint.

Kinks (docs/opensim4.md): the activation clamp at a = a_min and a = 1; the
effective time constant at u = a_bar; the fiber-length clamp at l = l_min
and the pennation cap at phi = phi_max; the tendon at eps = 0 and
eps = eps_toe; the passive curve at l/l_o = 1; the force-velocity inverse
at F = 0, A and theta Flen A; the fiber clamp (l <= l_min and shortening).
"""

from __future__ import annotations

from collections import OrderedDict

import math

import jax
import jax.numpy as jnp

from ..reference_opensim4 import EPS, FTOE, KTOE, SIGNIFICANT_REAL

__all__ = ["OUTPUTS", "evaluate", "derivatives", "isometric_residual", "minimum_fiber_length"]

#: The quantities of ``evaluate``, in the core's order (``thelen.OUTPUTS_OPENSIM4``).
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

E3 = math.exp(3.0)  # §4: e^3


def _safe_div(num, den):
    """num / den where den != 0; inf (of num's sign, NaN for 0/0) elsewhere, with a finite gradient."""
    ok = den != 0.0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), jax.lax.stop_gradient(num * jnp.inf))


# §2 ---------------------------------------------------------------------------
def clamp_activation(activation, minimum_activation):
    """§2: a_bar = clamp(a, a_min, 1)."""
    a = activation
    return jnp.where(a > 1.0, 1.0, jnp.where(a < minimum_activation, minimum_activation, a))


def activation_rate(excitation, activation, activation_time_constant, deactivation_time_constant, minimum_activation):
    """§2 (Thelen 2003 eqs. 1-2): (u - a_bar) / tau, tau = tau_a (0.5 + 1.5 a_bar) if u > a_bar else tau_d / (0.5 + 1.5 a_bar)."""
    u = excitation
    ab = clamp_activation(activation, minimum_activation)
    tau = jnp.where(u > ab, activation_time_constant * (0.5 + 1.5 * ab), deactivation_time_constant / (0.5 + 1.5 * ab))
    return (u - ab) / tau


# §3 ---------------------------------------------------------------------------
def parallelogram_height(optimal_fiber_length, pennation_angle_at_optimal):
    """§3: h = l_o sin(alpha_o)."""
    return optimal_fiber_length * jnp.sin(pennation_angle_at_optimal)


def minimum_fiber_length(optimal_fiber_length, pennation_angle_at_optimal, maximum_pennation_angle):
    """§3: l_min = h / sin(phi_max) if phi_max > SignificantReal, else 0.01 l_o."""
    pm = maximum_pennation_angle
    h = parallelogram_height(optimal_fiber_length, pennation_angle_at_optimal)
    big = pm > SIGNIFICANT_REAL
    return jnp.where(big, h / jnp.sin(jnp.where(big, pm, 1.0)), optimal_fiber_length * 0.01)


def pennation_angle(clamped_fiber_length, optimal_fiber_length, pennation_angle_at_optimal, maximum_pennation_angle):
    """§3: 0 if alpha_o <= eps; asin(h/l) if l > l_min and h/l < sin(phi_max); phi_max otherwise."""
    lm = clamped_fiber_length
    a0 = pennation_angle_at_optimal
    pm = maximum_pennation_angle
    h = parallelogram_height(optimal_fiber_length, a0)
    lmin = minimum_fiber_length(optimal_fiber_length, a0, pm)
    sin_phi = _safe_div(h, lm)
    inside = (lm > lmin) & (sin_phi < jnp.sin(pm))
    phi = jnp.where(inside, jnp.arcsin(jnp.where(inside, sin_phi, 0.0)), pm)
    return jnp.where(a0 > EPS, phi, 0.0)


# §4 ---------------------------------------------------------------------------
def tendon_toe_strain(fmax_tendon_strain):
    """§4: eps_toe = 99 eps_0^T e^3 / (166 e^3 - 67)."""
    return (99.0 * fmax_tendon_strain * E3) / (166.0 * E3 - 67.0)


def tendon_linear_stiffness(fmax_tendon_strain):
    """§4: k_lin = 0.67 / (eps_0^T - eps_toe)."""
    e0 = fmax_tendon_strain
    return (67.0 / 100.0) * 1.0 / (e0 - tendon_toe_strain(e0))


def tendon_force_length(tendon_strain, fmax_tendon_strain):
    """§4: f_SE(eps): linear above eps_toe, the exponential toe in (0, eps_toe], 0 at and below slack."""
    x = tendon_strain
    e_toe = tendon_toe_strain(fmax_tendon_strain)
    k_lin = tendon_linear_stiffness(fmax_tendon_strain)
    is_lin = x > e_toe
    is_toe = (x > 0.0) & ~is_lin
    xt = jnp.where(is_toe, x, 0.0)  # safe
    linear = k_lin * (x - e_toe) + FTOE
    toe = (FTOE / (jnp.exp(KTOE) - 1.0)) * (jnp.exp(KTOE * xt / e_toe) - 1.0)
    return jnp.where(is_lin, linear, jnp.where(is_toe, toe, 0.0))


def tendon_force_length_slope(tendon_strain, fmax_tendon_strain):
    """§4: df_SE/deps."""
    x = tendon_strain
    e_toe = tendon_toe_strain(fmax_tendon_strain)
    k_lin = tendon_linear_stiffness(fmax_tendon_strain)
    is_lin = x > e_toe
    is_toe = (x > 0.0) & ~is_lin
    xt = jnp.where(is_toe, x, 0.0)
    toe = (FTOE / (jnp.exp(KTOE) - 1.0)) * (KTOE / e_toe) * jnp.exp(KTOE * xt / e_toe)
    return jnp.where(is_lin, k_lin + 0.0 * x, jnp.where(is_toe, toe, 0.0))


def tendon_potential_energy(tendon_strain, fmax_tendon_strain, max_isometric_force, tendon_slack_length):
    """docs/opensim4.md §9: F_max l_s times the integral of f_SE from 0 to eps (as thelen.reference_opensim4)."""
    x = tendon_strain
    e_toe = tendon_toe_strain(fmax_tendon_strain)
    k_lin = tendon_linear_stiffness(fmax_tendon_strain)
    c = FTOE / (jnp.exp(KTOE) - 1.0)

    def toe(e):
        y = KTOE * e / e_toe
        return c * (e_toe / KTOE) * (jnp.expm1(y) - y)

    is_lin = x > e_toe
    is_toe = (x > 0.0) & ~is_lin
    d = x - e_toe
    above = toe(e_toe) + 0.5 * k_lin * d * d + FTOE * d
    pe = jnp.where(is_lin, above, jnp.where(is_toe, toe(jnp.where(is_toe, x, 0.0)), 0.0))
    return max_isometric_force * tendon_slack_length * pe


# §5 ---------------------------------------------------------------------------
def active_force_length(norm_fiber_length, kshape_active):
    """§5: f_AL = exp(-(l - 1)^2 / gamma)."""
    x = norm_fiber_length
    return jnp.exp(-((x - 1.0) * (x - 1.0)) / kshape_active)


def active_force_length_slope(norm_fiber_length, kshape_active):
    """§5: -2 (l - 1)/gamma exp(-(l - 1)^2 / gamma)."""
    t = norm_fiber_length - 1.0
    g = 1.0 / kshape_active
    return -2.0 * t * g * jnp.exp(-(t * t) * g)


def passive_force_length(norm_fiber_length, fmax_muscle_strain, kshape_passive):
    """§5: (exp(k (l - 1)/eps_0^M) - 1)/(exp(k) - 1) for l > 1, else 0."""
    x = norm_fiber_length
    k = kshape_passive
    f = (jnp.exp(k * (x - 1.0) / fmax_muscle_strain) - 1.0) / (jnp.exp(k) - 1.0)
    return jnp.where(x > 1.0, f, 0.0)


def passive_force_length_slope(norm_fiber_length, fmax_muscle_strain, kshape_passive):
    """§5: (k/eps_0^M) exp(k (l - 1)/eps_0^M)/(exp(k) - 1) for l > 1, else 0."""
    x = norm_fiber_length
    t1 = 1.0 / fmax_muscle_strain
    k = kshape_passive
    d = k * t1 * jnp.exp(k * (x - 1.0) * t1) / (jnp.exp(k) - 1.0)
    return jnp.where(x > 1.0, d, 0.0)


def fiber_potential_energy(x, fmax_muscle_strain, kshape_passive, max_isometric_force, optimal_fiber_length):
    """docs/opensim4.md §9: as OpenSim 4.6 reports it (the fiber length in metres where the normalized belongs)."""
    e0 = fmax_muscle_strain
    k = kshape_passive
    above = x > 1.0
    xs = jnp.where(above, x, 1.0)  # safe
    y = (k / e0) * (xs - 1.0)
    pe = (1.0 / (jnp.exp(k) - 1.0)) * (e0 / k) * (jnp.expm1(y) - y)
    return jnp.where(above, max_isometric_force * optimal_fiber_length * pe, 0.0)


# §6 ---------------------------------------------------------------------------
def _b_and_slope(f, afl, af, flen, concentric):
    """§6 (Thelen 2003 eq. 7): b(F) and db/dF, concentric or eccentric row."""
    b_c = afl + f / af
    db_c = 1.0 / af + 0.0 * f
    b_e = ((2.0 + 2.0 / af) * (afl * flen - f)) / (flen - 1.0)
    db_e = ((2.0 + 2.0 / af) * (-1.0)) / (flen - 1.0) + 0.0 * f
    return jnp.where(concentric, b_c, b_e), jnp.where(concentric, db_c, db_e)


def fiber_velocity_from_force(active_force, clamped_activation, active_force_length_value, af, flen,
                              fv_linear_extrap_threshold):
    """§6 (calcdlceN): g (F - A)/b(F) inside (0, theta Flen A); outside, the line through the anchor with its slope."""
    f = active_force
    a = clamped_activation
    theta = fv_linear_extrap_threshold
    afl = a * active_force_length_value
    g = 0.25 + 0.75 * a
    asy_e = afl * flen  # eccentric asymptote
    inside = (f > 0.0) & (f < asy_e * theta)
    fi = jnp.where(inside, f, afl)  # safe: b vanishes at F = Flen A
    b, _ = _b_and_slope(fi, afl, af, flen, fi <= afl)
    curve = g * (fi - afl) / b
    f0 = jnp.where(f <= 0.0, 0.0, theta * asy_e)  # anchor of the extrapolation
    b0, db0 = _b_and_slope(f0, afl, af, flen, f <= 0.0)
    v0 = _safe_div(g * (f0 - afl), b0)
    slope = _safe_div(g * 1.0, b0) - _safe_div(g * (f0 - afl), b0 * b0) * db0
    line = v0 + slope * (f - f0)
    return jnp.where(inside, curve, line)


def _dcos_dl(fiber_length, height):
    """§5: d cos(phi)/dl = h^2 / (l^3 sqrt(1 - h^2/l^2))."""
    l = fiber_length
    h2 = height * height
    l2 = l * l
    arg = 1.0 - h2 / l2
    pos = arg > 0.0
    return _safe_div(h2, l2 * l * jnp.where(pos, jnp.sqrt(jnp.where(pos, arg, 1.0)), jnp.where(arg == 0.0, 0.0, jnp.nan)))


def _series_stiffness(k_fiber, k_tendon):
    """§5: k_f k_T / (k_f + k_T), 0 when the product is 0 (or not a number) or the sum is tiny."""
    prod = k_fiber * k_tendon
    tot = k_fiber + k_tendon
    ok = (jnp.abs(prod) > 0.0) & (jnp.abs(tot) > SIGNIFICANT_REAL)
    return jnp.where(ok, prod / jnp.where(ok, tot, 1.0), 0.0)


def evaluate(params, activation, fiber_length, mtu_length, excitation=None, mtu_speed=0.0):
    """Every quantity of docs/opensim4.md at one instant, as an OrderedDict in ``OUTPUTS`` order (a pytree that keeps its order under ``jit``).

    ``params`` is a ``thelen.jax.MuscleParams4``; no domain checks (see ``thelen.jax.evaluate``).
    """
    p = params
    f0 = p.max_isometric_force
    l0 = p.optimal_fiber_length
    lts = p.tendon_slack_length
    a0 = p.pennation_angle_at_optimal
    pm = p.maximum_pennation_angle
    vmax = p.max_contraction_velocity
    af, flen, theta = p.af, p.flen, p.fv_linear_extrap_threshold
    a_state = jnp.asarray(activation, dtype=jnp.float64)
    l_state = jnp.asarray(fiber_length, dtype=jnp.float64)
    lmt = jnp.asarray(mtu_length, dtype=jnp.float64)
    vmt = jnp.asarray(mtu_speed, dtype=jnp.float64)

    a = clamp_activation(a_state, p.minimum_activation)  # §2
    h = parallelogram_height(l0, a0)  # §3
    lmin = minimum_fiber_length(l0, a0, pm)
    lm = jnp.where(l_state < lmin, lmin, l_state)  # the fiber-length state clamped to l_min
    norm_lm = lm / l0
    phi = pennation_angle(lm, l0, a0, pm)
    cos_phi = jnp.cos(phi)
    sin_phi = jnp.sin(phi)
    lt = lmt - lm * cos_phi  # §3: l_T = l_MT - l cos(phi)
    strain = lt / lts - 1.0
    fse = tendon_force_length(strain, p.fmax_tendon_strain)  # §4, §5: the multipliers
    fal = active_force_length(norm_lm, p.kshape_active)
    fpe = passive_force_length(norm_lm, p.fmax_muscle_strain, p.kshape_passive)
    afalfv = _safe_div(fse, cos_phi) - fpe  # §6: F = f_SE / cos(phi) - f_PE
    fv = _safe_div(afalfv, a * fal)
    dlce_n = fiber_velocity_from_force(afalfv, a, fal, af, flen, theta)
    dlce = dlce_n * vmax * l0
    dphi = jnp.where(a0 > EPS, -(_safe_div(dlce, lm)) * jnp.tan(phi), 0.0)  # §3: -(v/l) tan(phi)
    dlce_at = dlce * cos_phi - lm * sin_phi * dphi
    clamped = (l_state <= lmin) & (dlce_n <= 0.0)  # §3: the unilateral fiber clamp
    dlce = jnp.where(clamped, 0.0, dlce)
    dlce_at = jnp.where(clamped, 0.0, dlce_at)
    dlce_n = jnp.where(clamped, 0.0, dlce_n)
    dphi = jnp.where(clamped, 0.0, dphi)
    fv = jnp.where(clamped, 1.0, fv)
    dtl = vmt - dlce * cos_phi + lm * sin_phi * dphi  # §3: v_T

    active = jnp.where(clamped, 0.0, (a * fal * fv) * f0)  # §5: forces
    fiber = jnp.where(clamped, 0.0, (a * fal * fv + fpe) * f0)
    passive = fpe * f0
    tendon = fse * f0
    d_fal = active_force_length_slope(norm_lm, p.kshape_active)  # §5: stiffnesses
    d_fpe = passive_force_length_slope(norm_lm, p.fmax_muscle_strain, p.kshape_passive)
    k_fiber = ((a * fv) * d_fal + d_fpe) * f0 * (1.0 / l0)
    dcos = jnp.where(clamped, 0.0, _dcos_dl(lm, h))  # infinite at phi = 90 deg under the clamp, discarded below
    k_fiber_at = (k_fiber * cos_phi + fiber * dcos) * cos_phi
    k_tendon = tendon_force_length_slope(strain, p.fmax_tendon_strain) * (f0 / lts)
    k_fiber = jnp.where(clamped, 0.0, k_fiber)
    k_fiber_at = jnp.where(clamped, 0.0, k_fiber_at)
    k_tendon = jnp.where(clamped, 0.0, k_tendon)
    k_muscle = _series_stiffness(k_fiber_at, k_tendon)
    pe_fiber = fiber_potential_energy(lm, p.fmax_muscle_strain, p.kshape_passive, f0, l0)
    pe_tendon = tendon_potential_energy(strain, p.fmax_tendon_strain, f0, lts)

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
        "at_minimum_length": jnp.where(l_state <= lmin, 1.0, 0.0),
        "fiber_clamped": jnp.where(clamped, 1.0, 0.0),
    }
    if excitation is not None:
        out["activation_rate"] = activation_rate(
            jnp.asarray(excitation, dtype=jnp.float64), a_state, p.activation_time_constant,
            p.deactivation_time_constant, p.minimum_activation,
        )
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in out.values()))
    return OrderedDict((k, jnp.broadcast_to(v, shape)) for k, v in out.items())


def derivatives(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0):
    """The state derivatives (da/dt, dl/dt) with the fiber clamp (§2, §6)."""
    out = evaluate(params, activation, fiber_length, mtu_length, excitation=excitation, mtu_speed=mtu_speed)
    return out["activation_rate"], out["fiber_velocity"]


def isometric_residual(params, activation, fiber_length, mtu_length):
    """r(l) = f_SE - cos(phi) (a_bar f_AL + f_PE) at l clamped to l_min (crates/thelen/src/opensim4/equilibrium.rs)."""
    p = params
    a = clamp_activation(activation, p.minimum_activation)
    lmin = minimum_fiber_length(p.optimal_fiber_length, p.pennation_angle_at_optimal, p.maximum_pennation_angle)
    l = jnp.where(fiber_length < lmin, lmin, fiber_length)
    cos_phi = jnp.cos(pennation_angle(l, p.optimal_fiber_length, p.pennation_angle_at_optimal, p.maximum_pennation_angle))
    e = (mtu_length - l * cos_phi) / p.tendon_slack_length - 1.0
    xn = l / p.optimal_fiber_length
    fse = tendon_force_length(e, p.fmax_tendon_strain)
    fal = active_force_length(xn, p.kshape_active)
    fpe = passive_force_length(xn, p.fmax_muscle_strain, p.kshape_passive)
    return fse - cos_phi * (a * fal + fpe)


# ---------------------------------------------------------------------------
# The right-hand side of a simulation with its switching functions
# ---------------------------------------------------------------------------
#: The model's kinks as zeros of switching functions, in the core's order (``crates/thelen/src/opensim4/lanes.rs``):
#: F - A, F, F - theta Flen A, eps/eps0T, eps/eps_toe - 1, l/l_o - 1, u - a_bar, a/a_min - 1, a - 1, l/l_min - 1.
N_SWITCHES = 10


def _pick(side, k, natural):
    """The branch condition "g_k > 0": natural where ``side`` is None or side[k] == 0, else frozen."""
    if side is None:
        return natural
    return jnp.where(side[k] == 0.0, natural, side[k] > 0.0)


def rates(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0, side=None):
    """(da/dt, dl/dt, g): the state derivatives as ``derivatives`` (the fiber clamp included) and the
    switching functions g (N_SWITCHES,); ``side`` freezes the branches as in ``opensim2.rates`` (the
    fiber clamp l <= l_min and shortening, a discontinuity rather than a kink, stays natural)."""
    p = params
    l0 = p.optimal_fiber_length
    pm = p.maximum_pennation_angle
    a0 = p.pennation_angle_at_optimal
    af, flen, theta = p.af, p.flen, p.fv_linear_extrap_threshold
    u = jnp.asarray(excitation, dtype=jnp.float64)
    a_state = jnp.asarray(activation, dtype=jnp.float64)
    l_state = jnp.asarray(fiber_length, dtype=jnp.float64)
    lmt = jnp.asarray(mtu_length, dtype=jnp.float64)
    frozen = side is not None

    # §2: the activation clamp (kinks 7, 8)
    amin = p.minimum_activation
    a = jnp.where(_pick(side, 8, a_state > 1.0), 1.0, jnp.where(~_pick(side, 7, ~(a_state < amin)), amin, a_state))
    # §3: the fiber-length clamp (kink 9) and the pennation
    lmin = minimum_fiber_length(l0, a0, pm)
    below_min = ~_pick(side, 9, ~(l_state < lmin))
    lm = jnp.where(below_min, lmin, l_state)
    norm_lm = lm / l0
    phi = pennation_angle(lm, l0, a0, pm)
    cos_phi = jnp.cos(phi)
    strain = (lmt - lm * cos_phi) / p.tendon_slack_length - 1.0
    # §4: the tendon (kinks 3, 4)
    x = strain
    e_toe = tendon_toe_strain(p.fmax_tendon_strain)
    is_lin = _pick(side, 4, x > e_toe)
    is_toe = _pick(side, 3, x > 0.0) & ~is_lin
    xt = jnp.where(is_toe, jnp.minimum(x, 3.0 * e_toe) if frozen else x, 0.0)
    fse = jnp.where(is_lin, tendon_linear_stiffness(p.fmax_tendon_strain) * (x - e_toe) + FTOE,
                    jnp.where(is_toe, (FTOE / (jnp.exp(KTOE) - 1.0)) * (jnp.exp(KTOE * xt / e_toe) - 1.0), 0.0))
    # §5: the force-length curves (kink 5)
    fal = active_force_length(norm_lm, p.kshape_active)
    above_one = _pick(side, 5, norm_lm > 1.0)
    xp = jnp.minimum(norm_lm, 1.0 + 3.0 * p.fmax_muscle_strain) if frozen else norm_lm
    fpe = jnp.where(above_one, (jnp.exp(p.kshape_passive * (xp - 1.0) / p.fmax_muscle_strain) - 1.0) / (jnp.exp(p.kshape_passive) - 1.0), 0.0)
    force = _safe_div(fse, cos_phi) - fpe
    # §6: the inverse force-velocity (kinks 0, 1, 2)
    afl = a * fal
    g = 0.25 + 0.75 * a
    asy_e = afl * flen
    positive = _pick(side, 1, force > 0.0)
    under = ~_pick(side, 2, ~(force < asy_e * theta))
    inside = positive & under
    if frozen:  # continued past the kink, bounded short of the rows' poles
        fi = jnp.clip(force, -0.5 * af * afl, 0.5 * (1.0 + theta) * asy_e)
    else:
        fi = force
    fi = jnp.where(inside, fi, afl)  # safe: b vanishes at F = Flen A
    concentric = ~_pick(side, 0, fi - afl > 0.0) if frozen else fi <= afl
    b, _ = _b_and_slope(fi, afl, af, flen, concentric)
    curve = g * (fi - afl) / b
    f0 = jnp.where(~positive, 0.0, theta * asy_e)  # the anchor of the extrapolation
    b0, db0 = _b_and_slope(f0, afl, af, flen, ~positive)
    v0 = _safe_div(g * (f0 - afl), b0)
    slope = _safe_div(g * 1.0, b0) - _safe_div(g * (f0 - afl), b0 * b0) * db0
    dlce_n = jnp.where(inside, curve, v0 + slope * (force - f0))
    clamped = (l_state <= lmin) & (dlce_n <= 0.0)  # §3: the unilateral fiber clamp
    dl = jnp.where(clamped, 0.0, dlce_n * p.max_contraction_velocity * l0)
    # §2: the activation rate (kink 6)
    ua = u - a
    act = _pick(side, 6, ua > 0.0) if frozen else u > a
    s = 0.5 + 1.5 * a
    tau = jnp.where(act, p.activation_time_constant * s, p.deactivation_time_constant / s)
    da = ua / tau
    gs = jnp.stack([
        force - afl,
        force,
        force - asy_e * theta,
        strain / p.fmax_tendon_strain,
        strain / e_toe - 1.0,
        norm_lm - 1.0,
        ua,
        a_state / amin - 1.0,
        a_state - 1.0,
        _safe_div(l_state, lmin) - 1.0,
    ], axis=-1)
    return da, dl, gs
