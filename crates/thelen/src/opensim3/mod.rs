//! The OpenSim 3.x formulations, `"opensim3"` (OpenSim 3.1, 3.2 and 3.3)
//! and `"opensim3.0"` (OpenSim 3.0), `docs/opensim3.md`: **variants of
//! `"opensim4"`** ([`crate::opensim4`]). 3.x computed the fiber, the tendon,
//! every curve and every clamp as 4.x does; what differs is the activation
//! rule ([`Rule`]: [`V31`], [`V30`]), the series stiffness without 4.5.1's
//! guard ([`muscle::series_stiffness`]) and OpenSim's own initialisation
//! ([`equilibrium::opensim_equilibrium`]). So this folder holds only those:
//! the parameters are opensim4's ([`crate::opensim4::params`]), the
//! muscle's constants wrap opensim4's ([`Muscle`]), and the lanes are
//! opensim4's with the rule's activation ([`lanes::MuscleLanes`]).

pub mod equilibrium;
pub mod lanes;
pub mod muscle;

pub use muscle::{Rule, V30, V31};

use std::marker::PhantomData;

use crate::error::ThelenError;
use crate::formulation::{check_finite, Formulation};
use crate::opensim4::equilibrium::{OpenSimEquilibrium, OpenSimInit};
use crate::opensim4::{MuscleParams, FIELDS, OUTPUTS};

/// An OpenSim 3.x muscle's constants under rule `R`: opensim4's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Muscle<R> {
    /// The constants `"opensim4"` computes from the same parameters.
    pub m: crate::opensim4::Muscle,
    rule: PhantomData<R>,
}

impl<R> Muscle<R> {
    /// The constants of `p` (assumed valid).
    pub fn new(p: &MuscleParams) -> Self {
        Muscle {
            m: crate::opensim4::Muscle::new(p),
            rule: PhantomData,
        }
    }
}

/// `"opensim3"`: OpenSim 3.1-3.3's `Thelen2003Muscle`.
pub type Muscle31 = Muscle<V31>;
/// `"opensim3.0"`: OpenSim 3.0's `Thelen2003Muscle`.
pub type Muscle30 = Muscle<V30>;

impl<R: lanes::RuleLanes + Default> Formulation for Muscle<R> {
    const NAME: &'static str = R::NAME;
    const FIELDS: &'static [&'static str] = &FIELDS;
    const OUTPUTS: &'static [&'static str] = &OUTPUTS;
    type Params = MuscleParams;
    type Lanes<const L: usize> = lanes::MuscleLanes<L, R>;

    #[inline(always)]
    fn params_from(value: impl Fn(usize) -> f64) -> MuscleParams {
        <crate::opensim4::Muscle as Formulation>::params_from(value)
    }
    fn validate(p: &MuscleParams) -> Result<(), ThelenError> {
        p.validate()
    }
    #[inline(always)]
    fn new(p: &MuscleParams) -> Self {
        Muscle::new(p)
    }
    #[inline(always)]
    fn params(&self) -> &MuscleParams {
        &self.m.p
    }
    #[inline(always)]
    fn check_state(a: f64, lm: f64, lmt: f64, u: Option<f64>, vmt: f64) -> Result<(), ThelenError> {
        crate::opensim4::check_state(a, lm, lmt, u, vmt)
    }
    #[inline(always)]
    fn evaluate(
        &self,
        a: f64,
        lm: f64,
        lmt: f64,
        u: f64,
        vmt: f64,
        out: &mut [f64],
    ) -> Result<(), ThelenError> {
        // the domain checks are opensim4's (the same fiber), then 3.x's outputs
        self.m.evaluate(a, lm, lmt, f64::NAN, vmt, out)?;
        let o = muscle::evaluate::<R>(&self.m, a, lm, lmt, u, vmt);
        // the two outputs 3.x computes otherwise: finite as the rest (the stiffness may be
        // infinite only where opensim4's is, at a pennation of pi/2)
        let k = muscle::MUSCLE_STIFFNESS;
        let stiffness_ok = o[k].is_finite() || !out[k].is_finite();
        out[..OUTPUTS.len()].copy_from_slice(&o);
        let r = muscle::ACTIVATION_RATE;
        check_finite(&OUTPUTS, out, |q| {
            (q == r && u.is_nan()) || (q == k && stiffness_ok) || (q != r && q != k)
        })
    }
    #[inline(always)]
    fn derivatives(
        &self,
        u: f64,
        a: f64,
        lm: f64,
        lmt: f64,
        vmt: f64,
    ) -> Result<(f64, f64), ThelenError> {
        let (_, dl) = self.m.derivatives(u, a, lm, lmt, vmt)?;
        let da = muscle::activation_rate::<R>(&self.m, u, a);
        check_finite(&["activation_rate"], &[da], |_| false)?;
        Ok((da, dl))
    }
    const LIGHT: &'static [&'static str] = <crate::opensim4::Muscle as Formulation>::LIGHT;
    #[inline(always)]
    fn evaluate_light(
        &self,
        a: f64,
        lm: f64,
        lmt: f64,
        u: f64,
        vmt: f64,
        out: &mut [f64],
    ) -> Result<(), ThelenError> {
        self.m.evaluate_light(a, lm, lmt, u, vmt, out) // no activation rate or stiffness among them
    }
    fn equilibrium(&self, a: f64, lmt: f64) -> Result<f64, ThelenError> {
        self.m.equilibrium(a, lmt)
    }
    #[inline(always)]
    fn fiber_floor(&self) -> f64 {
        self.m.fiber_floor()
    }
}

impl<R: lanes::RuleLanes + Default> OpenSimInit for Muscle<R> {
    const OPENSIM: &'static str = "OpenSim 3.x";
    const FAILURE_IS_ERROR: bool = false;
    fn opensim_equilibrium(
        &self,
        activation: f64,
        mtu_length: f64,
        mtu_speed: f64,
    ) -> OpenSimEquilibrium {
        equilibrium::opensim_equilibrium(&self.m, activation, mtu_length, mtu_speed)
    }
}
