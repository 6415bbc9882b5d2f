//! The OpenSim 3.x muscle at one instant (`docs/opensim3.md` §2-§3): every
//! quantity is `"opensim4"`'s ([`crate::opensim4::muscle`]), but the
//! activation rate, which follows the release's rule ([`Rule`]), and the
//! series stiffness, which 3.x computed without OpenSim 4.5.1's guard.
//!
//! Names, order and one-line comments follow `python/thelen/reference_opensim3.py`.

use std::fmt::Debug;

use crate::opensim4::curves::{activation_rate as activation_rate_4x, clamp_activation};
use crate::opensim4::muscle::{Outputs, OUTPUTS};
use crate::opensim4::Muscle as Muscle4;

/// One release's activation dynamics (`docs/opensim3.md` §2): the only
/// rule of the model that differs between OpenSim 3.0, 3.1-3.3 and 4.x.
pub trait Rule: Copy + Debug + PartialEq + Send + Sync + 'static {
    /// The formulation's name (`"opensim3"`, `"opensim3.0"`).
    const NAME: &'static str;
    /// da/dt (1/s) at excitation `u` (as given) and activation state `a`.
    fn activation_rate(u: f64, a: f64, tau_act: f64, tau_deact: f64, amin: f64) -> f64;
}

/// OpenSim 3.1, 3.2 and 3.3 (and the 4.0 development builds of file
/// Versions 30500-30512): the 4.x rule with the excitation clamped to
/// [a_min, 1] (`docs/opensim3.md` §2, Thelen 2003 eq. 1-2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct V31;

/// OpenSim 3.0: the rescaled activation a_hat = (a - a_min)/(1 - a_min)
/// against the excitation clamped to [0, 1], the deactivation time
/// constant multiplied by (0.5 + 1.5 a_hat) (`docs/opensim3.md` §2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct V30;

/// clamp(lo, x, hi), NaN-preserving as OpenSim's `clamp` (std::min/max) is not needed: the inputs are checked finite.
#[inline(always)]
fn clamp(lo: f64, x: f64, hi: f64) -> f64 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// u_c = clamp(a_min, u, 1), the excitation 3.1-3.3 integrate.
#[inline(always)]
pub fn clamped_excitation_31(u: f64, amin: f64) -> f64 {
    clamp(amin, u, 1.0)
}

impl Rule for V31 {
    const NAME: &'static str = "opensim3";
    #[inline(always)]
    fn activation_rate(u: f64, a: f64, tau_act: f64, tau_deact: f64, amin: f64) -> f64 {
        activation_rate_4x(clamped_excitation_31(u, amin), a, tau_act, tau_deact, amin)
        // the 4.x ODE at u_c
    }
}

impl Rule for V30 {
    const NAME: &'static str = "opensim3.0";
    #[inline(always)]
    fn activation_rate(u: f64, a: f64, tau_act: f64, tau_deact: f64, amin: f64) -> f64 {
        let u_c = clamp(0.0, u, 1.0); // u_c = clamp(0, u, 1)
        let a_hat = (clamp_activation(a, amin) - amin) / (1.0 - amin); // a_hat = (a_c - a_min)/(1 - a_min)
        let s = 0.5 + 1.5 * a_hat;
        let tau = if u_c > a_hat {
            tau_act * s
        } else {
            tau_deact * s
        }; // deactivation multiplied
        (u_c - a_hat) / tau
    }
}

/// Indices into `Outputs` this module rewrites.
pub(crate) const FIBER_STIFFNESS_ALONG_TENDON: usize = 26;
pub(crate) const TENDON_STIFFNESS: usize = 27;
pub(crate) const MUSCLE_STIFFNESS: usize = 28;
pub(crate) const ACTIVATION_RATE: usize = 38;
const _: () = {
    assert!(matches!(
        OUTPUTS[FIBER_STIFFNESS_ALONG_TENDON].as_bytes(),
        b"fiber_stiffness_along_tendon"
    ));
    assert!(matches!(
        OUTPUTS[TENDON_STIFFNESS].as_bytes(),
        b"tendon_stiffness"
    ));
    assert!(matches!(
        OUTPUTS[MUSCLE_STIFFNESS].as_bytes(),
        b"muscle_stiffness"
    ));
    assert!(matches!(
        OUTPUTS[ACTIVATION_RATE].as_bytes(),
        b"activation_rate"
    ));
};

/// The fiber and the tendon in series as 3.x computed it,
/// k_f k_T / (k_f + k_T), without 4.5.1's SignificantReal guard
/// (`docs/opensim3.md` §3, C12); where k_f + k_T is exactly 0 (both 0:
/// the fiber clamp, where 3.x computed 0/0 = NaN) it is 0, the value
/// OpenSim 4.5.1+ report there.
#[inline]
pub fn series_stiffness(k_fiber_along: f64, k_tendon: f64) -> f64 {
    let sum = k_fiber_along + k_tendon;
    if sum == 0.0 {
        0.0
    } else {
        k_fiber_along * k_tendon / sum
    }
}

/// Every quantity at one instant, in `OUTPUTS` order (`excitation` NaN: no
/// activation rate): `"opensim4"`'s, with rule `R`'s activation rate and
/// 3.x's series stiffness.
#[inline]
pub fn evaluate<R: Rule>(
    m: &Muscle4,
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    excitation: f64,
    mtu_speed: f64,
) -> Outputs {
    let mut o =
        crate::opensim4::evaluate(m, activation, fiber_length, mtu_length, f64::NAN, mtu_speed);
    o[MUSCLE_STIFFNESS] = series_stiffness(o[FIBER_STIFFNESS_ALONG_TENDON], o[TENDON_STIFFNESS]);
    o[ACTIVATION_RATE] = activation_rate::<R>(m, excitation, activation);
    o
}

/// The activation rate (1/s) of rule `R` (NaN when `excitation` is NaN).
#[inline(always)]
pub fn activation_rate<R: Rule>(m: &Muscle4, excitation: f64, activation: f64) -> f64 {
    let p = &m.p;
    if excitation.is_nan() {
        return f64::NAN;
    }
    R::activation_rate(
        excitation,
        activation,
        p.activation_time_constant,
        p.deactivation_time_constant,
        p.minimum_activation,
    )
}
