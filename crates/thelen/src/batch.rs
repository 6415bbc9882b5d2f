//! Many independent muscles or states at once, in parallel with rayon.
//!
//! Inputs are columns: a slice of length 1 (one value shared by all) or of
//! length `n` (one value per entry), so that a scalar parameter is never
//! copied `n` times. Outputs are written in place; the work is split into
//! chunks whose results do not depend on the thread count.

use rayon::prelude::*;

use crate::error::ThelenError;
use crate::muscle::{self, OUTPUTS};
use crate::params::MuscleParams;

/// Entries per parallel task.
pub const CHUNK: usize = 2048;

/// A column of length 1 (broadcast) or `n`.
#[derive(Clone, Copy, Debug)]
pub struct Column<'a>(pub &'a [f64]);

impl<'a> Column<'a> {
    #[inline(always)]
    pub fn at(&self, i: usize) -> f64 {
        if self.0.len() == 1 {
            self.0[0]
        } else {
            self.0[i]
        }
    }
    /// Whether the column fits `n` entries.
    pub fn fits(&self, n: usize) -> bool {
        self.0.len() == 1 || self.0.len() == n
    }
}

/// The 15 parameter columns, in `params::FIELDS` order.
#[derive(Clone, Copy, Debug)]
pub struct ParamColumns<'a>(pub [Column<'a>; 15]);

impl<'a> ParamColumns<'a> {
    #[inline(always)]
    pub fn at(&self, i: usize) -> MuscleParams {
        let c = &self.0;
        MuscleParams {
            max_isometric_force: c[0].at(i),
            optimal_fiber_length: c[1].at(i),
            tendon_slack_length: c[2].at(i),
            pennation_angle_at_optimal: c[3].at(i),
            activation_time_constant: c[4].at(i),
            deactivation_time_constant: c[5].at(i),
            vmax: c[6].at(i),
            vmax0: c[7].at(i),
            fmax_tendon_strain: c[8].at(i),
            fmax_muscle_strain: c[9].at(i),
            kshape_active: c[10].at(i),
            kshape_passive: c[11].at(i),
            damping: c[12].at(i),
            af: c[13].at(i),
            flen: c[14].at(i),
        }
    }
    /// True when every parameter is a single shared value.
    pub fn is_uniform(&self) -> bool {
        self.0.iter().all(|c| c.0.len() == 1)
    }
}

/// The state columns of an evaluation. `excitation` is None when not given.
#[derive(Clone, Copy, Debug)]
pub struct StateColumns<'a> {
    pub activation: Column<'a>,
    pub fiber_length: Column<'a>,
    pub mtu_length: Column<'a>,
    pub excitation: Option<Column<'a>>,
    pub mtu_speed: Column<'a>,
}

fn bad(field: &'static str, value: f64, expected: &'static str) -> ThelenError {
    ThelenError::InvalidInput { field, value, expected }
}

fn short_mtu(mtu_length: f64) -> ThelenError {
    bad("mtu_length", mtu_length, "at least the fiber's projection lM cos(alpha) (tendon length >= 0)")
}

/// Check one state: the domain in which the seed's equations are defined.
#[inline(always)]
pub fn check_state(
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    excitation: Option<f64>,
    mtu_speed: f64,
) -> Result<(), ThelenError> {
    if !(activation >= 0.0 && activation <= 1.0) {
        return Err(bad("activation", activation, "in [0, 1]"));
    }
    if !(fiber_length > 0.0 && fiber_length.is_finite()) {
        return Err(bad("fiber_length", fiber_length, "finite and > 0 m"));
    }
    if !(mtu_length > 0.0 && mtu_length.is_finite()) {
        return Err(bad("mtu_length", mtu_length, "finite and > 0 m"));
    }
    if let Some(u) = excitation {
        if !(u >= 0.0 && u <= 1.0) {
            return Err(bad("excitation", u, "in [0, 1]"));
        }
    }
    if !mtu_speed.is_finite() {
        return Err(bad("mtu_speed", mtu_speed, "finite"));
    }
    Ok(())
}

/// A raw pointer that may cross threads: each task writes a disjoint range.
#[derive(Clone, Copy)]
struct Out(*mut f64);
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

/// Run `body(start, end)` over [0, n) in chunks, in parallel; the first error
/// (by index) wins, so the result does not depend on the thread count.
fn run_chunks<F>(n: usize, body: F) -> Result<(), (usize, ThelenError)>
where
    F: Fn(usize, usize) -> Result<(), (usize, ThelenError)> + Sync,
{
    let nchunks = n.div_ceil(CHUNK);
    let errors: Vec<(usize, ThelenError)> = (0..nchunks)
        .into_par_iter()
        .filter_map(|c| body(c * CHUNK, ((c + 1) * CHUNK).min(n)).err())
        .collect();
    match errors.into_iter().min_by_key(|e| e.0) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Evaluate `n` states: `out[k]` receives the `OUTPUTS[k]` quantity (each of length `n`).
///
/// Returns the first invalid state's index and error.
pub fn evaluate_many(
    params: &ParamColumns,
    states: &StateColumns,
    n: usize,
    out: &mut [&mut [f64]; 17],
) -> Result<(), (usize, ThelenError)> {
    assert!(out.iter().all(|o| o.len() == n));
    let ptrs: Vec<Out> = out.iter_mut().map(|o| Out(o.as_mut_ptr())).collect();
    run_chunks(n, |start, end| {
        let ptrs = &ptrs;
        for i in start..end {
            let a = states.activation.at(i);
            let lm = states.fiber_length.at(i);
            let lmt = states.mtu_length.at(i);
            let u = states.excitation.map(|c| c.at(i));
            let vmt = states.mtu_speed.at(i);
            check_state(a, lm, lmt, u, vmt).map_err(|e| (i, e))?;
            let p = params.at(i);
            let o = muscle::evaluate(&p, a, lm, lmt, u.unwrap_or(f64::NAN), vmt);
            if o.tendon_length < 0.0 {
                return Err((i, short_mtu(lmt)));
            }
            if !o.fiber_velocity.is_finite() {
                return Err((i, bad("fiber_length", lm, "within the range where the active force-length is > 0")));
            }
            let vals = o.to_array();
            for k in 0..OUTPUTS.len() {
                // SAFETY: index i < n belongs to this chunk only.
                unsafe { *ptrs[k].0.add(i) = vals[k] };
            }
        }
        Ok(())
    })
}

/// The state derivatives of `n` states into `activation_rate` and `fiber_velocity`.
pub fn derivatives_many(
    params: &ParamColumns,
    states: &StateColumns,
    n: usize,
    activation_rate: &mut [f64],
    fiber_velocity: &mut [f64],
) -> Result<(), (usize, ThelenError)> {
    assert!(activation_rate.len() == n && fiber_velocity.len() == n);
    let excitation = states.excitation.expect("derivatives need an excitation");
    let pa = Out(activation_rate.as_mut_ptr());
    let pv = Out(fiber_velocity.as_mut_ptr());
    let uniform = params.is_uniform();
    let m0 = muscle::Muscle::new(&params.at(0));
    run_chunks(n, |start, end| {
        let (pa, pv) = (pa, pv);
        for i in start..end {
            let a = states.activation.at(i);
            let lm = states.fiber_length.at(i);
            let lmt = states.mtu_length.at(i);
            let u = excitation.at(i);
            let vmt = states.mtu_speed.at(i);
            check_state(a, lm, lmt, Some(u), vmt).map_err(|e| (i, e))?;
            let m = if uniform { m0 } else { muscle::Muscle::new(&params.at(i)) };
            let da = muscle::activation_rate(u, a, m.p.activation_time_constant, m.p.deactivation_time_constant);
            let (dl, tendon_length) = muscle::fiber_velocity_and_tendon_length(&m, a, lm, lmt, vmt);
            if tendon_length < 0.0 {
                return Err((i, short_mtu(lmt)));
            }
            if !dl.is_finite() {
                return Err((i, bad("fiber_length", lm, "within the range where the active force-length is > 0")));
            }
            // SAFETY: index i < n belongs to this chunk only.
            unsafe {
                *pa.0.add(i) = da;
                *pv.0.add(i) = dl;
            }
        }
        Ok(())
    })
}
