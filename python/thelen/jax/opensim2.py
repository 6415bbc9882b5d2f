"""The ``"opensim2"`` muscle at one instant in JAX: docs/model.md §2-§7.

The same equations, in the same order, as ``thelen.reference`` (the literal
NumPy oracle) and ``crates/thelen/src/muscle.rs``; what differs is only how
each piecewise curve is written: every branch that ``jnp.where`` discards is
evaluated at a *safe* argument (substituted under the same condition that
selects the branch), so that no discarded branch produces an inf or NaN whose
gradient would poison the selected one (0 * inf = NaN in reverse mode). At a
breakpoint itself the derivative is the one of the branch the model selects
there (docs/model.md fixes which side is closed), so it is finite and
one-sided, never NaN.

Kinks (where a derivative jumps; docs/model.md): the tendon at eT = 0 and
eT = 0.609 eps0T; the passive curve at lM/l0 = 1 + eps0M; the inverse
force-velocity at F^CE = 0, Fa and 0.95 Fa Flen; the activation floor at
a = 1e-6; Vmax at a = 1; the activation rate at u = a.
"""

from __future__ import annotations

from collections import OrderedDict

import jax.numpy as jnp

from ..reference import EPSILON, EXTRAP, FTOE, KLIN_NUMERATOR, KTOE, SINGULAR_FORCE, TENDON_FLOOR, TOE_STRAIN_FRACTION

__all__ = [
    "OUTPUTS",
    "active_force_length",
    "passive_force_length",
    "tendon_force_length",
    "force_velocity_inverse",
    "pennation",
    "max_contraction_velocity",
    "activation_rate",
    "evaluate",
    "derivatives",
    "isometric_residual",
]

#: The quantities of ``evaluate``, in the core's order (``thelen.OUTPUTS``).
OUTPUTS: tuple[str, ...] = (
    "norm_fiber_length",
    "pennation_angle",
    "cos_pennation",
    "tendon_length",
    "tendon_strain",
    "norm_tendon_force",
    "tendon_force",
    "active_force_length",
    "passive_force_length",
    "active_fiber_force",
    "passive_fiber_force",
    "contractile_force",
    "force_velocity",
    "max_contraction_velocity",
    "norm_fiber_velocity",
    "fiber_velocity",
    "activation_rate",
)


# ---------------------------------------------------------------------------
# Curves (docs/model.md), normalized
# ---------------------------------------------------------------------------
def active_force_length(norm_fiber_length, kshape_active):
    """fl(lM) = exp(-(lM - 1)^2 / gamma): smooth everywhere."""
    x = norm_fiber_length
    return jnp.exp(-((x - 1.0) ** 2) / kshape_active)


def passive_force_length(norm_fiber_length, fmax_muscle_strain, kshape_passive):
    """F^PE(lM): exponential up to 1 + eps_0^M (closed), affine above (docs/model.md)."""
    x = norm_fiber_length
    e0 = fmax_muscle_strain
    k = kshape_passive
    is_linear = x > 1.0 + e0
    linear = 1.0 + (k / e0) * (x - (1.0 + e0))
    xe = jnp.where(is_linear, 1.0 + e0, x)  # safe: exp(k (x - 1)/e0) overflows for long fibers
    exponential = jnp.exp(k * (xe - 1.0) / e0) / jnp.exp(k)
    return jnp.where(is_linear, linear, exponential)


def tendon_force_length(tendon_strain, fmax_tendon_strain):
    """F^T(eT) = 0.001 (1 + eT) + {linear above eps_toe, exponential toe in (0, eps_toe], 0 at and below 0}."""
    e = tendon_strain
    e_toe = TOE_STRAIN_FRACTION * fmax_tendon_strain
    k_lin = KLIN_NUMERATOR / fmax_tendon_strain
    is_linear = e > e_toe
    is_toe = (e > 0.0) & ~is_linear
    linear = k_lin * (e - e_toe) + FTOE
    et = jnp.where(is_toe, e, 0.0)  # safe: the toe's exponential of a long tendon overflows
    toe = FTOE * (jnp.exp(KTOE * et / e_toe) - 1.0) / (jnp.exp(KTOE) - 1.0)
    f = jnp.where(is_linear, linear, jnp.where(is_toe, toe, 0.0))
    return f + TENDON_FLOOR * (1.0 + e)


def force_velocity_inverse(contractile_force, activation, active_force_length, af, flen, damping):
    """docs/model.md §6: the normalized fiber velocity from F^CE and Fa = max(a, eps) fl.

    Rows: 0 <= Fce < Fa; Fa <= Fce < 0.95 Fa Flen; Fce < 0 (a line through the
    first row at 0 and eps); Fce >= 0.95 Fa Flen (a line through the second
    row at F0 = 0.95 Fa Flen and F1 = (0.95 + eps) Fa Flen).
    """
    fce = contractile_force
    a = jnp.where(activation < EPSILON, EPSILON, activation)  # don't allow zero activation
    fa = a * active_force_length

    def shortening(f):  # first row: 0 <= F < Fa
        return (f - fa) / (fa + f / af + damping)

    def lengthening(f):  # second row: Fa <= F < 0.95 Fa Flen
        return (f - fa) / ((2.0 + 2.0 / af) * (fa * flen - f) / (flen - 1.0) + damping)

    # Fce < 0: the straight line through the first row's values at F = 0 and F = eps
    f0 = 0.0
    fv0 = shortening(f0)
    f1 = EPSILON
    fv1 = shortening(f1)
    below = fv0 + (fce - f0) / ((f1 - f0) / (fv1 - fv0))
    # Fce >= 0.95 Fa Flen: the straight line through the second row at F0 and F1
    g0 = EXTRAP * fa * flen
    gv0 = lengthening(g0)
    g1 = (EXTRAP + EPSILON) * fa * flen
    gv1 = lengthening(g1)
    above = gv0 + ((gv1 - gv0) / (g1 - g0)) * (fce - g0)
    is_short = (fce >= 0.0) & (fce < fa)
    is_long = (fce >= fa) & (fce < EXTRAP * fa * flen)
    short = shortening(jnp.where(is_short, fce, 0.0))  # safe: a negative F can zero the denominator
    long = lengthening(jnp.where(is_long, fce, fa))  # safe: the denominator vanishes at F = Fa Flen
    return jnp.where(fce < fa, jnp.where(fce < 0.0, below, short), jnp.where(fce < EXTRAP * fa * flen, long, above))


# ---------------------------------------------------------------------------
# The muscle (docs/model.md §2-§7)
# ---------------------------------------------------------------------------
def pennation(fiber_length, optimal_fiber_length, pennation_angle_at_optimal):
    """alpha = asin(w / lM), w = l0 sin(alpha0); 0 if w/lM <= 0, pi/2 if w/lM >= 1. Returns (alpha, cos alpha)."""
    lm = fiber_length
    w = optimal_fiber_length * jnp.sin(pennation_angle_at_optimal)  # muscle width, constant
    zero = lm == 0.0
    x = jnp.where(zero, 0.0, w / jnp.where(zero, 1.0, lm))
    inside = (x > 0.0) & (x < 1.0)
    xs = jnp.where(inside, x, 0.0)  # safe: asin and sqrt(1 - x^2) have infinite slopes at x = 1
    alpha = jnp.where(x <= 0.0, 0.0, jnp.where(x >= 1.0, jnp.pi / 2, jnp.arcsin(xs)))
    cos_alpha = jnp.where(x <= 0.0, 1.0, jnp.where(x >= 1.0, 0.0, jnp.sqrt(1.0 - xs * xs)))
    return alpha, cos_alpha


def max_contraction_velocity(activation, optimal_fiber_length, vmax, vmax0):
    """Vmax = (Vmax0 + a (Vmax - Vmax0)) l0 for a < 1, Vmax l0 from a = 1 on."""
    a = activation
    return jnp.where(a < 1.0, vmax0 + a * (vmax - vmax0), vmax) * optimal_fiber_length


def activation_rate(excitation, activation, activation_time_constant, deactivation_time_constant):
    """da/dt = (u - a) / tau_act if u >= a, else (u - a) / tau_deact."""
    u, a = excitation, activation
    return jnp.where(u >= a, (u - a) / activation_time_constant, (u - a) / deactivation_time_constant)


def evaluate(params, activation, fiber_length, mtu_length, excitation=None, mtu_speed=0.0):
    """Every quantity of docs/model.md at one instant, as an OrderedDict in ``OUTPUTS`` order (a pytree that keeps its order under ``jit``).

    ``params`` is a ``thelen.jax.MuscleParams`` (pytree); the states broadcast
    against its fields. ``activation_rate`` only with an excitation. No
    domain checks here (the arguments may be tracers): see ``thelen.jax.evaluate``.
    """
    p = params
    l0 = p.optimal_fiber_length
    f0 = p.max_isometric_force
    a = jnp.asarray(activation, dtype=jnp.float64)
    lm = jnp.asarray(fiber_length, dtype=jnp.float64)
    lmt = jnp.asarray(mtu_length, dtype=jnp.float64)
    vmt = jnp.asarray(mtu_speed, dtype=jnp.float64)

    norm_fiber_length = lm / l0  # lM / l0
    alpha, cos_alpha = pennation(lm, l0, p.pennation_angle_at_optimal)
    tendon_length = lmt - lm * cos_alpha  # lT = lMT - lM cos(alpha)
    tendon_strain = tendon_length / p.tendon_slack_length - 1.0  # eT = (lT - lTs) / lTs
    fse = tendon_force_length(tendon_strain, p.fmax_tendon_strain)  # F^T / F0
    fl = active_force_length(norm_fiber_length, p.kshape_active)
    fpe = passive_force_length(norm_fiber_length, p.fmax_muscle_strain, p.kshape_passive)
    vmax = max_contraction_velocity(a, l0, p.vmax, p.vmax0)

    singular = cos_alpha == 0.0  # alpha = pi/2: F^CE is undefined (NaN), by definition
    fce_regular = fse / jnp.where(singular, 1.0, cos_alpha) - fpe  # F^CE = F^T / cos(alpha) - F^PE
    fa_floor = jnp.where(a < EPSILON, EPSILON, a) * fl
    fv_regular = fce_regular / fa_floor  # F_V = F^CE / Fa
    v_norm = force_velocity_inverse(fce_regular, a, fl, p.af, p.flen, p.damping)
    # at alpha = pi/2 the fiber is still if the tendon force is negligible, else it follows the MTU speed
    v_singular = jnp.where(fse < SINGULAR_FORCE, 0.0, vmt)
    fce = jnp.where(singular, jnp.nan, fce_regular)
    fv = jnp.where(singular, jnp.nan, fv_regular)
    fiber_velocity = jnp.where(singular, v_singular, v_norm * vmax)
    norm_fiber_velocity = jnp.where(singular, v_singular / vmax, v_norm)

    out = {
        "norm_fiber_length": norm_fiber_length,
        "pennation_angle": alpha,
        "cos_pennation": cos_alpha,
        "tendon_length": tendon_length,
        "tendon_strain": tendon_strain,
        "norm_tendon_force": fse,
        "tendon_force": f0 * fse,
        "active_force_length": fl,
        "passive_force_length": fpe,
        "active_fiber_force": f0 * a * fl,
        "passive_fiber_force": f0 * fpe,
        "contractile_force": f0 * fce,
        "force_velocity": fv,
        "max_contraction_velocity": vmax,
        "norm_fiber_velocity": norm_fiber_velocity,
        "fiber_velocity": fiber_velocity,
    }
    if excitation is not None:
        out["activation_rate"] = activation_rate(
            jnp.asarray(excitation, dtype=jnp.float64), a, p.activation_time_constant, p.deactivation_time_constant
        )
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in out.values()))
    return OrderedDict((k, jnp.broadcast_to(v, shape)) for k, v in out.items())


def derivatives(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0):
    """The state derivatives (da/dt, dlM/dt), the right-hand side an integrator calls."""
    p = params
    a = jnp.asarray(activation, dtype=jnp.float64)
    lm = jnp.asarray(fiber_length, dtype=jnp.float64)
    out = evaluate(p, a, lm, mtu_length, excitation=excitation, mtu_speed=mtu_speed)
    return out["activation_rate"], out["fiber_velocity"]


def isometric_residual(params, activation, fiber_length, mtu_length):
    """docs/model.md §8: r(lM) = F^T(eT(lM)) - cos(alpha) (Fa + F^PE), Fa = max(a, 1e-6) fl; zero at the
    isometric fiber length (as ``crates/thelen/src/equilibrium.rs`` writes it)."""
    p = params
    lm = fiber_length
    _, cos_alpha = pennation(lm, p.optimal_fiber_length, p.pennation_angle_at_optimal)
    strain = (mtu_length - lm * cos_alpha) / p.tendon_slack_length - 1.0
    fse = tendon_force_length(strain, p.fmax_tendon_strain)
    x = lm / p.optimal_fiber_length
    fa = jnp.where(activation < EPSILON, EPSILON, activation) * active_force_length(x, p.kshape_active)
    fpe = passive_force_length(x, p.fmax_muscle_strain, p.kshape_passive)
    return fse - cos_alpha * (fa + fpe)


# ---------------------------------------------------------------------------
# The right-hand side of a simulation with its switching functions
# ---------------------------------------------------------------------------
#: The model's kinks as zeros of switching functions, in the core's order (``simulate::switches_of``,
#: ``crates/thelen/src/simulate.rs``): F^CE - Fa, F^CE, F^CE - 0.95 Fa Flen, eT/eps0T, eT/eps_toe - 1,
#: lM/l0 - (1 + eps0M), u - a, a/1e-6 - 1, a - 1, w/lM - 1 (NaN for an unpennated muscle).
N_SWITCHES = 10


def _pick(side, k, natural):
    """The branch condition "g_k > 0" of a kink: the natural one (from the state) where ``side`` is
    None or side[k] == 0, else the frozen one (side[k] > 0)."""
    if side is None:
        return natural
    return jnp.where(side[k] == 0.0, natural, side[k] > 0.0)


def rates(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0, side=None):
    """(da/dt, dlM/dt, g): the state derivatives as ``derivatives`` (with the simulation's floor: the
    fiber never shortens below the muscle width), and the switching functions g (N_SWITCHES,).

    ``side`` (None or N_SWITCHES values in {-1, 0, +1}) freezes the branches: where side[k] != 0 each
    piecewise formula whose kink is g_k = 0 takes the branch of that side whatever the state, continued
    analytically a little past its kink (its arguments bounded so that a step attempt far past it stays
    finite). A simulation freezes them for the length of each step (``thelen.jax.simulation``), so that
    every stage of a step sees one smooth branch. With ``side=None`` the branches follow the state and
    the values equal ``derivatives`` (tested)."""
    p = params
    l0 = p.optimal_fiber_length
    u = jnp.asarray(excitation, dtype=jnp.float64)
    a = jnp.asarray(activation, dtype=jnp.float64)
    lm = jnp.asarray(fiber_length, dtype=jnp.float64)
    lmt = jnp.asarray(mtu_length, dtype=jnp.float64)
    vmt = jnp.asarray(mtu_speed, dtype=jnp.float64)
    frozen = side is not None

    xn = lm / l0
    # pennation (the kink at w/lM = 1 keeps its natural selection: there the fiber follows the MTU)
    w = l0 * jnp.sin(p.pennation_angle_at_optimal)
    zero = lm == 0.0
    x = jnp.where(zero, 0.0, w / jnp.where(zero, 1.0, lm))
    inside = (x > 0.0) & (x < 1.0)
    xs = jnp.where(inside, x, 0.0)
    cos_alpha = jnp.where(x <= 0.0, 1.0, jnp.where(x >= 1.0, 0.0, jnp.sqrt(1.0 - xs * xs)))
    e = (lmt - lm * cos_alpha) / p.tendon_slack_length - 1.0
    # tendon (kinks 3, 4)
    e_toe = TOE_STRAIN_FRACTION * p.fmax_tendon_strain
    is_linear = _pick(side, 4, e > e_toe)
    is_toe = _pick(side, 3, e > 0.0) & ~is_linear
    et = jnp.where(is_toe, jnp.minimum(e, 3.0 * e_toe) if frozen else e, 0.0)
    toe = FTOE * (jnp.exp(KTOE * et / e_toe) - 1.0) / (jnp.exp(KTOE) - 1.0)
    fse = jnp.where(is_linear, (KLIN_NUMERATOR / p.fmax_tendon_strain) * (e - e_toe) + FTOE, jnp.where(is_toe, toe, 0.0))
    fse = fse + TENDON_FLOOR * (1.0 + e)
    # active and passive force-length (kink 5)
    fl = active_force_length(xn, p.kshape_active)
    e0, kp = p.fmax_muscle_strain, p.kshape_passive
    p_linear = _pick(side, 5, xn > 1.0 + e0)
    xe = jnp.where(p_linear, 1.0 + e0, jnp.minimum(xn, 1.0 + 3.0 * e0) if frozen else xn)
    fpe = jnp.where(p_linear, 1.0 + (kp / e0) * (xn - (1.0 + e0)), jnp.exp(kp * (xe - 1.0) / e0) / jnp.exp(kp))
    # inverse force-velocity (kinks 0, 1, 2; the activation floor, kink 7)
    singular = cos_alpha == 0.0
    fce = fse / jnp.where(singular, 1.0, cos_alpha) - fpe
    floor = _pick(side, 7, ~(a < EPSILON)) if frozen else ~(a < EPSILON)
    af_a = jnp.where(floor, jnp.maximum(a, 0.5 * EPSILON) if frozen else a, EPSILON)
    fa = af_a * fl
    af, flen, d = p.af, p.flen, p.damping
    g0 = EXTRAP * fa * flen

    def shortening(f):
        return (f - fa) / (fa + f / af + d)

    def lengthening(f):
        return (f - fa) / ((2.0 + 2.0 / af) * (fa * flen - f) / (flen - 1.0) + d)

    fv0, fv1 = shortening(0.0), shortening(EPSILON)
    below = fv0 + fce / (EPSILON / (fv1 - fv0))
    gv0 = lengthening(g0)
    g1 = (EXTRAP + EPSILON) * fa * flen
    above = gv0 + ((lengthening(g1) - gv0) / (g1 - g0)) * (fce - g0)
    lt_fa = ~_pick(side, 0, fce - fa >= 0.0)
    neg = ~_pick(side, 1, fce >= 0.0)
    lt_g0 = ~_pick(side, 2, fce - g0 >= 0.0)
    is_short = ~neg & lt_fa
    is_long = ~lt_fa & lt_g0
    if frozen:  # continued past the kink, bounded short of the rows' poles
        fs = jnp.clip(fce, -0.5 * af * (fa + d), fa + 0.5 * (fa * flen - fa))
        fls = jnp.clip(fce, 0.5 * fa, fa * (1.0 + 0.99 * (flen - 1.0)))
    else:
        fs, fls = fce, fce
    short = shortening(jnp.where(is_short, fs, 0.0))
    long = lengthening(jnp.where(is_long, fls, fa))
    v_norm = jnp.where(lt_fa, jnp.where(neg, below, short), jnp.where(lt_g0, long, above))
    # Vmax (kink 8)
    below_one = ~_pick(side, 8, a >= 1.0) if frozen else a < 1.0
    vmax = jnp.where(below_one, p.vmax0 + a * (p.vmax - p.vmax0), p.vmax) * l0
    v = jnp.where(singular, jnp.where(fse < SINGULAR_FORCE, 0.0, vmt), v_norm * vmax)
    dl = jnp.where((lm <= w) & (v < 0.0), 0.0, v)  # the fiber never shortens below the muscle width
    # activation (kink 6)
    ua = u - a
    act = _pick(side, 6, ua >= 0.0) if frozen else u >= a
    da = jnp.where(act, ua / p.activation_time_constant, ua / p.deactivation_time_constant)
    fce_k = jnp.where(singular, jnp.nan, fce)
    g = jnp.stack([
        fce_k - fa,
        fce_k,
        fce_k - g0,
        e / p.fmax_tendon_strain,
        e / e_toe - 1.0,
        xn - (1.0 + e0),
        ua,
        a / EPSILON - 1.0,
        a - 1.0,
        jnp.where(w > 0.0, w / jnp.where(zero, 1.0, lm) - 1.0, jnp.nan),
    ], axis=-1)
    return da, dl, g
