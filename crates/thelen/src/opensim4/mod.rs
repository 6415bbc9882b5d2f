//! The `"opensim4"` formulation: OpenSim 3.x/4.x `Thelen2003Muscle`, as
//! OpenSim 4.6 computes it (`docs/opensim4.md`): a sibling of the
//! `"opensim2"` model (`params`, `curves`, `muscle`, `lanes`,
//! `equilibrium` at the crate's top level), sharing the integrator, the
//! lockstep simulation and the batches through [`Formulation`].

pub mod curves;
pub mod equilibrium;
pub mod lanes;
pub mod muscle;
pub mod params;

pub use muscle::{evaluate, Muscle, Outputs, OUTPUTS};
pub use params::{MuscleParams, FIELDS};

use crate::error::ThelenError;
use crate::formulation::{check_finite, check_state_of, no_active_force, short_mtu, Formulation};

/// The outputs of `evaluate_light`, in its order, and their indices in `OUTPUTS`.
const LIGHT: [&str; 13] = [
    "clamped_activation",
    "clamped_fiber_length",
    "norm_fiber_length",
    "pennation_angle",
    "cos_pennation",
    "tendon_length",
    "tendon_strain",
    "norm_tendon_force",
    "tendon_force",
    "active_force_length",
    "passive_force_length",
    "norm_fiber_velocity",
    "fiber_velocity",
];
const LIGHT_INDEX: [usize; 13] = [0, 1, 2, 4, 5, 6, 7, 8, 9, 10, 11, 20, 21];
const _: () = {
    let mut i = 0;
    while i < LIGHT.len() {
        assert!(str_eq(LIGHT[i], OUTPUTS[LIGHT_INDEX[i]]));
        i += 1;
    }
};
const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// Indices into `Outputs` that the checks use.
const TENDON_LENGTH: usize = 6;
const FIBER_VELOCITY: usize = 21;
const ACTIVATION_RATE: usize = 38;
const FIBER_STIFFNESS_ALONG: usize = 26;
const MUSCLE_STIFFNESS: usize = 28;
const _: () = assert!(matches!(
    OUTPUTS[FIBER_STIFFNESS_ALONG].as_bytes(),
    b"fiber_stiffness_along_tendon"
));
const _: () = assert!(matches!(
    OUTPUTS[MUSCLE_STIFFNESS].as_bytes(),
    b"muscle_stiffness"
));
const _: () = assert!(matches!(
    OUTPUTS[ACTIVATION_RATE].as_bytes(),
    b"activation_rate"
));
const _: () = assert!(matches!(
    OUTPUTS[FIBER_VELOCITY].as_bytes(),
    b"fiber_velocity"
));

/// The evaluated state admits an answer: a tendon of length >= 0 and a
/// finite fiber velocity (the active force-length has not underflowed).
#[inline(always)]
fn in_domain(
    tendon_length: f64,
    fiber_velocity: f64,
    lm: f64,
    lmt: f64,
) -> Result<(), ThelenError> {
    if tendon_length < 0.0 {
        return Err(short_mtu(lmt));
    }
    if !fiber_velocity.is_finite() {
        return Err(no_active_force(lm));
    }
    Ok(())
}

/// Check one state: OpenSim 4.6's domain. Activation and excitation may
/// be any finite value (the activation is clamped to [a_min, 1] inside the
/// model, the excitation is used as given); a fiber length at or below
/// l_min is clamped.
#[inline(always)]
pub fn check_state(
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    excitation: Option<f64>,
    mtu_speed: f64,
) -> Result<(), ThelenError> {
    check_state_of(
        false,
        activation,
        fiber_length,
        mtu_length,
        excitation,
        mtu_speed,
    )
}

impl Formulation for Muscle {
    const NAME: &'static str = "opensim4";
    const FIELDS: &'static [&'static str] = &FIELDS;
    const OUTPUTS: &'static [&'static str] = &OUTPUTS;
    type Params = MuscleParams;
    type Lanes<const L: usize> = lanes::MuscleLanes<L>;

    #[inline(always)]
    fn params_from(value: impl Fn(usize) -> f64) -> MuscleParams {
        MuscleParams::from_array(&std::array::from_fn(value))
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
        &self.p
    }
    #[inline(always)]
    fn check_state(a: f64, lm: f64, lmt: f64, u: Option<f64>, vmt: f64) -> Result<(), ThelenError> {
        check_state(a, lm, lmt, u, vmt)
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
        let o = evaluate(self, a, lm, lmt, u, vmt);
        in_domain(o[TENDON_LENGTH], o[FIBER_VELOCITY], lm, lmt)?;
        out[..OUTPUTS.len()].copy_from_slice(&o);
        // every quantity finite; the activation rate is NaN by definition without an excitation, and the
        // stiffness along the tendon (so the muscle's) is not finite where the pennation reaches pi/2
        // (d cos(phi)/dl = h^2 / (l^3 sqrt(1 - h^2/l^2)) is infinite at l = h; OpenSim 4.6's too)
        let right_angle = || {
            let x = self.height / o[1]; // sin(phi) = h / l, 1 at pi/2
            !(1.0 - x * x > 0.0)
        };
        check_finite(&OUTPUTS, out, |k| {
            (k == ACTIVATION_RATE && u.is_nan())
                || ((k == FIBER_STIFFNESS_ALONG || k == MUSCLE_STIFFNESS) && right_angle())
        })
    }
    #[inline(always)]
    fn derivatives(
        &self,
        u: f64,
        a: f64,
        lm: f64,
        lmt: f64,
        _vmt: f64,
    ) -> Result<(f64, f64), ThelenError> {
        let k = muscle::fiber_kinetics(self, a, lm, lmt);
        let dl = muscle::fiber_velocity(self, &k);
        in_domain(k.tendon_length, dl, lm, lmt)?;
        let da = muscle::activation_rate(self, u, a);
        check_finite(&["activation_rate"], &[da], |_| false)?;
        Ok((da, dl))
    }
    const LIGHT: &'static [&'static str] = &LIGHT;
    /// The fiber velocity's chain alone (`muscle::fiber_kinetics`): no
    /// stiffnesses, energies or powers.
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
        check_state(a, lm, lmt, Some(u), vmt)?;
        let k = muscle::fiber_kinetics(self, a, lm, lmt);
        let v = muscle::fiber_velocity(self, &k);
        in_domain(k.tendon_length, v, lm, lmt)?;
        out[..OUTPUTS.len()].fill(f64::NAN);
        let p = &self.p;
        for (i, x) in [
            k.activation,
            k.fiber_length,
            k.norm_fiber_length,
            k.pennation_angle,
            k.cos_pennation,
            k.tendon_length,
            k.tendon_strain,
            k.fse,
            k.fse * p.max_isometric_force,
            k.fal,
            k.fpe,
            if k.clamped {
                0.0
            } else {
                k.norm_fiber_velocity
            },
            v,
        ]
        .into_iter()
        .enumerate()
        {
            out[LIGHT_INDEX[i]] = x;
        }
        // the computed quantities finite (the others are NaN: not asked for)
        match LIGHT_INDEX.iter().find(|&&k| !out[k].is_finite()) {
            None => Ok(()),
            Some(&k) => check_finite(&OUTPUTS[k..k + 1], &out[k..k + 1], |_| false),
        }
    }
    fn equilibrium(&self, a: f64, lmt: f64) -> Result<f64, ThelenError> {
        equilibrium::equilibrium_fiber_length(self, a, lmt).map(|e| e.fiber_length)
    }
    #[inline(always)]
    fn fiber_floor(&self) -> f64 {
        self.min_fiber_length
    }
}
