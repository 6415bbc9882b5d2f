//! The `"opensim2"` formulation (OpenSim 2.x `Thelen2003Muscle`, 4.x
//! `Thelen2003Muscle_Deprecated`; `docs/model.md`) as the shared machinery
//! sees it: [`Formulation`] for [`Muscle`], over `params`, `muscle`,
//! `lanes` and `equilibrium`.

use crate::error::ThelenError;
use crate::formulation::{
    accepted_equilibrium, check_finite, check_state_of, no_active_force, short_mtu, Formulation,
    LaneKernel,
};
use crate::lanes::{MuscleLanes, Rates};
use crate::muscle::{self, Muscle, OUTPUTS};
use crate::params::{MuscleParams, FIELDS};

/// The evaluated quantities admit an answer: a tendon of length >= 0, a
/// finite fiber velocity and (where defined, off pennation pi/2) a finite
/// force-velocity multiplier (the active force-length does not underflow).
#[inline(always)]
fn in_domain(o: &muscle::Outputs, lm: f64, lmt: f64) -> Result<(), ThelenError> {
    if o.tendon_length < 0.0 {
        return Err(short_mtu(lmt));
    }
    if !o.fiber_velocity.is_finite() || (o.cos_pennation != 0.0 && !o.force_velocity.is_finite()) {
        return Err(no_active_force(lm));
    }
    Ok(())
}

/// Every output finite, except those undefined by definition: F^CE and
/// F_V at pennation pi/2 (`cos_pennation == 0`, docs/model.md §3), and the
/// activation rate when no excitation was given (`u` NaN).
#[inline(always)]
fn finite(o: &muscle::Outputs, u: f64, out: &[f64]) -> Result<(), ThelenError> {
    check_finite(&OUTPUTS, out, |k| match OUTPUTS[k] {
        "contractile_force" | "force_velocity" => o.cos_pennation == 0.0,
        "activation_rate" => u.is_nan(),
        _ => false,
    })
}

/// Check one state: the domain in which the equations of `docs/model.md` are defined.
#[inline(always)]
pub fn check_state(
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    excitation: Option<f64>,
    mtu_speed: f64,
) -> Result<(), ThelenError> {
    check_state_of(
        true,
        activation,
        fiber_length,
        mtu_length,
        excitation,
        mtu_speed,
    )
}

impl Formulation for Muscle {
    const NAME: &'static str = "opensim2";
    const FIELDS: &'static [&'static str] = &FIELDS;
    const OUTPUTS: &'static [&'static str] = &OUTPUTS;
    type Params = MuscleParams;
    type Lanes<const L: usize> = MuscleLanes<L>;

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
        let o = muscle::evaluate_muscle(self, a, lm, lmt, u, vmt);
        in_domain(&o, lm, lmt)?;
        out[..OUTPUTS.len()].copy_from_slice(&o.to_array());
        finite(&o, u, out)
    }
    #[inline(always)]
    fn evaluate_integrated(
        &self,
        a: f64,
        lm: f64,
        lmt: f64,
        u: f64,
        vmt: f64,
        out: &mut [f64],
    ) -> Result<(), ThelenError> {
        check_state(a, lm, lmt, Some(u), vmt)?;
        let mut o = muscle::evaluate_muscle(self, a, lm, lmt, u, vmt);
        in_domain(&o, lm, lmt)?;
        if o.cos_pennation == 0.0 && o.fiber_velocity < 0.0 {
            // as integrated: the fiber never shortens below the muscle width
            o.fiber_velocity = 0.0;
            o.norm_fiber_velocity = 0.0;
        }
        out[..OUTPUTS.len()].copy_from_slice(&o.to_array());
        finite(&o, u, out)
    }
    /// The activation of the opensim2 model stays in [0, 1] (its rate
    /// points inward at both ends for u in [0, 1]); the integrator's
    /// overshoot of it, within its tolerance, is not reported.
    #[inline(always)]
    fn reported_state(&self, y: [f64; 2]) -> [f64; 2] {
        [y[0].clamp(0.0, 1.0), y[1]]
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
        let p = &self.p;
        let da = muscle::activation_rate(
            u,
            a,
            p.activation_time_constant,
            p.deactivation_time_constant,
        );
        let k = muscle::fiber_kinetics(self, a, lm, lmt, vmt);
        let dl = k.fiber_velocity;
        if k.tendon_length < 0.0 {
            return Err(short_mtu(lmt));
        }
        // evaluate's domain (`in_domain`): the fiber velocity finite, and the
        // force-velocity multiplier F^CE / Fa where defined (off pennation pi/2)
        if !dl.is_finite()
            || (!k.contractile_force.is_nan()
                && !(k.contractile_force / k.active_force).is_finite())
        {
            return Err(no_active_force(lm));
        }
        check_finite(&["activation_rate"], &[da], |_| false)?;
        Ok((da, dl))
    }
    fn equilibrium(&self, a: f64, lmt: f64) -> Result<f64, ThelenError> {
        crate::equilibrium::equilibrium_fiber_length(self, a, lmt)
    }
    fn equilibrium_group(ms: &[Self], a: &[f64], l: &[f64], out: &mut [Result<f64, ThelenError>]) {
        // the interleaved, vectorized solver, LANES problems at a time
        use crate::equilibrium::{solve_group, Equilibrium, LANES};
        let none = || {
            Ok(Equilibrium {
                fiber_length: f64::NAN,
                evaluations: 0,
            })
        };
        let mut res: [Result<Equilibrium, ThelenError>; LANES] = std::array::from_fn(|_| none());
        let mut g = 0;
        while g < out.len() {
            let k = LANES.min(out.len() - g);
            let mk = if ms.len() == 1 { ms } else { &ms[g..g + k] };
            solve_group(mk, &a[g..g + k], &l[g..g + k], &mut res[..k]);
            for j in 0..k {
                let m = if ms.len() == 1 { &ms[0] } else { &ms[g + j] };
                out[g + j] = std::mem::replace(&mut res[j], none())
                    .and_then(|e| accepted_equilibrium(m, a[g + j], l[g + j], e.fiber_length));
            }
            g += k;
        }
    }
    #[inline(always)]
    fn fiber_floor(&self) -> f64 {
        self.muscle_width
    }
}

impl<const L: usize> LaneKernel<L, Muscle> for MuscleLanes<L> {
    #[inline(always)]
    fn set(&mut self, i: usize, m: &Muscle) {
        MuscleLanes::set(self, i, m)
    }
    #[inline(always)]
    fn benign_state(&self, i: usize) -> ([f64; 2], (f64, f64)) {
        MuscleLanes::benign_state(self, i)
    }
    #[inline(always)]
    fn rates(&self, u: &[f64; L], y: &[[f64; L]; 2], lmt: &[f64; L], vmt: &[f64; L]) -> Rates<L> {
        MuscleLanes::rates(self, u, y, lmt, vmt)
    }
}
