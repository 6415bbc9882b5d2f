//! The curves of the `"opensim4"` formulation (`docs/opensim4.md` §2-§6),
//! normalized, each with its slope where the model uses one.
//!
//! Names, order and one-line comments follow
//! `python/thelen/reference_opensim4.py`.

/// §4: k_toe, exponential shape factor of the tendon toe region
pub const KTOE: f64 = 3.0;
/// §4: normalized tendon force at the end of the toe region
pub const FTOE: f64 = 0.33;
/// §4: exp(k_toe) - 1
pub const EXP_KTOE_1: f64 = 19.085_536_923_187_668;

/// §4: eps_toe = 99 eps_0^T e^3 / (166 e^3 - 67) (Thelen 2003's 0.609 eps_0^T, unrounded).
#[inline]
pub fn toe_strain(fmax_tendon_strain: f64) -> f64 {
    let e3 = 3.0f64.exp();
    (99.0 * fmax_tendon_strain * e3) / (166.0 * e3 - 67.0)
}

/// §4: k_lin = 0.67 / (eps_0^T - eps_toe), so that the curve is C1 and f_SE(eps_0^T) = 1.
#[inline]
pub fn linear_stiffness(fmax_tendon_strain: f64) -> f64 {
    0.67 / (fmax_tendon_strain - toe_strain(fmax_tendon_strain))
}

/// §4 (Thelen 2003 eq. 5): f_SE(eps) = 0 for eps <= 0, the exponential toe, linear above eps_toe.
#[inline(always)]
pub fn tendon_force_length(tendon_strain: f64, fmax_tendon_strain: f64) -> f64 {
    tendon_force_length_with(
        tendon_strain,
        toe_strain(fmax_tendon_strain),
        linear_stiffness(fmax_tendon_strain),
    )
}

/// `tendon_force_length` with eps_toe and k_lin computed once per muscle.
#[inline(always)]
pub fn tendon_force_length_with(tendon_strain: f64, e_toe: f64, k_lin: f64) -> f64 {
    let x = tendon_strain;
    if x > e_toe {
        k_lin * (x - e_toe) + FTOE // eps > eps_toe
    } else if x > 0.0 {
        (FTOE / EXP_KTOE_1) * ((KTOE * x / e_toe).exp() - 1.0) // 0 < eps <= eps_toe
    } else {
        0.0 // eps <= 0: slack
    }
}

/// §4: d f_SE / d eps.
#[inline(always)]
pub fn tendon_force_length_slope_with(tendon_strain: f64, e_toe: f64, k_lin: f64) -> f64 {
    let x = tendon_strain;
    if x > e_toe {
        k_lin
    } else if x > 0.0 {
        (FTOE / EXP_KTOE_1) * (KTOE / e_toe) * (KTOE * x / e_toe).exp()
    } else {
        0.0
    }
}

/// §5 (Thelen 2003 eq. 4): f_AL(l) = exp(-(l - 1)^2 / gamma), always > 0.
#[inline(always)]
pub fn active_force_length(norm_fiber_length: f64, kshape_active: f64) -> f64 {
    let x = (norm_fiber_length - 1.0) * (norm_fiber_length - 1.0);
    (-x / kshape_active).exp()
}

/// §5: d f_AL / d l.
#[inline(always)]
pub fn active_force_length_slope(norm_fiber_length: f64, kshape_active: f64) -> f64 {
    let t1 = norm_fiber_length - 1.0;
    let t2 = 1.0 / kshape_active;
    -2.0 * t1 * t2 * (-(t1 * t1) * t2).exp()
}

/// §5 (Thelen 2003 eq. 3; 0 below l = 1): f_PE(l) = (exp(k_PE (l - 1) / eps_0^M) - 1) / (exp(k_PE) - 1) for l > 1, else 0.
#[inline(always)]
pub fn passive_force_length(
    norm_fiber_length: f64,
    fmax_muscle_strain: f64,
    kshape_passive: f64,
) -> f64 {
    passive_force_length_with(
        norm_fiber_length,
        fmax_muscle_strain,
        kshape_passive,
        kshape_passive.exp(),
    )
}

/// `passive_force_length` with exp(k_PE) computed once per muscle.
#[inline(always)]
pub fn passive_force_length_with(
    norm_fiber_length: f64,
    fmax_muscle_strain: f64,
    kshape_passive: f64,
    exp_kpe: f64,
) -> f64 {
    if norm_fiber_length > 1.0 {
        ((kshape_passive * (norm_fiber_length - 1.0) / fmax_muscle_strain).exp() - 1.0)
            / (exp_kpe - 1.0)
    } else {
        0.0
    }
}

/// §5: d f_PE / d l.
#[inline(always)]
pub fn passive_force_length_slope_with(
    norm_fiber_length: f64,
    fmax_muscle_strain: f64,
    kshape_passive: f64,
    exp_kpe: f64,
) -> f64 {
    if norm_fiber_length > 1.0 {
        let t1 = 1.0 / fmax_muscle_strain;
        kshape_passive * t1 * (kshape_passive * (norm_fiber_length - 1.0) * t1).exp()
            / (exp_kpe - 1.0)
    } else {
        0.0
    }
}

/// §2: tau(u, a) = tau_a (0.5 + 1.5 a) if u > a, else tau_d / (0.5 + 1.5 a);
/// da/dt = (u - a) / tau with a clamped to [a_min, 1] and u as given.
#[inline(always)]
pub fn activation_rate(
    excitation: f64,
    activation: f64,
    activation_time_constant: f64,
    deactivation_time_constant: f64,
    minimum_activation: f64,
) -> f64 {
    let a = clamp_activation(activation, minimum_activation);
    let tau = if excitation > a {
        activation_time_constant * (0.5 + 1.5 * a)
    } else {
        deactivation_time_constant / (0.5 + 1.5 * a)
    };
    (excitation - a) / tau
}

/// §2: clamp(a, a_min, 1).
#[inline(always)]
pub fn clamp_activation(activation: f64, minimum_activation: f64) -> f64 {
    if activation < minimum_activation {
        minimum_activation
    } else if activation > 1.0 {
        1.0
    } else {
        activation
    }
}

/// §6 (Thelen 2003 eqs. 6-7 without damping): the normalized fiber velocity
/// (in v_max l_o) at the velocity-dependent active force `F` (in F_max),
/// with A = a f_AL and g = 0.25 + 0.75 a, linear with the analytic slope
/// outside (0, theta F_len A). Returns (velocity, slope d velocity / d F).
#[inline(always)]
pub fn force_velocity_inverse(
    force: f64,
    activation: f64,
    active_force_length: f64,
    af: f64,
    flen: f64,
    threshold: f64,
) -> (f64, f64) {
    let a_fal = activation * active_force_length; // A
    let g = 0.25 + 0.75 * activation;
    let f_high = threshold * flen * a_fal;
    // the branch's value and slope at F
    let at = |f: f64| -> (f64, f64) {
        let (b, db) = if f <= a_fal {
            (a_fal + f / af, 1.0 / af) // concentric
        } else {
            let c = (2.0 + 2.0 / af) / (flen - 1.0);
            (c * (a_fal * flen - f), -c) // eccentric
        };
        (g * (f - a_fal) / b, g / b - g * (f - a_fal) * db / (b * b))
    };
    if force > 0.0 && force < f_high {
        at(force)
    } else {
        let f0 = if force <= 0.0 { 0.0 } else { f_high };
        let (v0, dv0) = at(f0);
        (v0 + dv0 * (force - f0), dv0)
    }
}

/// §6 `calcfvInv`: the force-velocity multiplier f_V at normalized fiber
/// velocity `v`, by Newton's method on F from F = A (at most
/// `max_iterations`, until |v(F) - v| < `tolerance`); max(0, F / A), or
/// None where it does not converge.
pub fn force_velocity(
    norm_fiber_velocity: f64,
    activation: f64,
    active_force_length: f64,
    af: f64,
    flen: f64,
    threshold: f64,
    tolerance: f64,
    max_iterations: u32,
) -> Option<f64> {
    force_velocity_unclamped(
        norm_fiber_velocity,
        activation,
        active_force_length,
        af,
        flen,
        threshold,
        tolerance,
        max_iterations,
    )
    .map(|fv| fv.max(0.0))
}

/// [`force_velocity`] without the clamp at 0: F / A where the Newton
/// iteration converges (OpenSim 3.x's `calcfvInv`, `docs/opensim3.md` §4).
#[allow(clippy::too_many_arguments)]
pub fn force_velocity_unclamped(
    norm_fiber_velocity: f64,
    activation: f64,
    active_force_length: f64,
    af: f64,
    flen: f64,
    threshold: f64,
    tolerance: f64,
    max_iterations: u32,
) -> Option<f64> {
    let a_fal = activation * active_force_length;
    let mut f = a_fal;
    let mut err = f64::INFINITY;
    let mut iter = 0;
    while err.abs() >= tolerance && iter < max_iterations {
        let (v, dv) =
            force_velocity_inverse(f, activation, active_force_length, af, flen, threshold);
        err = v - norm_fiber_velocity;
        if dv.abs() > super::params::SIGNIFICANT_REAL {
            f -= err / dv;
        }
        iter += 1;
    }
    if err.abs() < tolerance {
        Some(f / a_fal)
    } else {
        None
    }
}
