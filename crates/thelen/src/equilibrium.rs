//! Placeholder (replaced by the real solver): bisection for the isometric
//! fiber length between the muscle width and the fully slack tendon.
use crate::curves::{active_force_length, passive_force_length, tendon_force_length, EPSILON};
use crate::error::ThelenError;
use crate::muscle::{cos_pennation, Muscle};

pub fn equilibrium_fiber_length(m: &Muscle, activation: f64, mtu_length: f64) -> Result<f64, ThelenError> {
    let p = &m.p;
    if !(activation >= 0.0 && activation <= 1.0) {
        return Err(ThelenError::InvalidInput { field: "activation", value: activation, expected: "in [0, 1]" });
    }
    if !(mtu_length > 0.0 && mtu_length.is_finite()) {
        return Err(ThelenError::InvalidInput { field: "mtu_length", value: mtu_length, expected: "finite and > 0 m" });
    }
    let w = m.muscle_width;
    let r = |lm: f64| {
        let c = cos_pennation(lm, w);
        let e = (mtu_length - lm * c) / p.tendon_slack_length - 1.0;
        let x = lm / p.optimal_fiber_length;
        let fa = activation.max(EPSILON) * active_force_length(x, p.kshape_active);
        tendon_force_length(e, p.fmax_tendon_strain) - c * (fa + passive_force_length(x, p.fmax_muscle_strain, p.kshape_passive))
    };
    let (mut lo, mut hi) = (w.max(1e-6 * p.optimal_fiber_length), (mtu_length * mtu_length + w * w).sqrt());
    if r(lo) < 0.0 {
        return Err(ThelenError::NoEquilibrium { reason: "muscle-tendon too short".into() });
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if !(mid > lo && mid < hi) {
            break;
        }
        if r(mid) > 0.0 { lo = mid } else { hi = mid }
    }
    Ok(0.5 * (lo + hi))
}
