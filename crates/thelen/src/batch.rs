//! Many independent muscles or states at once, in parallel with rayon.
//!
//! Inputs are columns: a slice of length 1 (one value shared by all) or of
//! length `n` (one value per entry), so that a scalar parameter is never
//! copied `n` times. Outputs are written in place; the work is split into
//! chunks whose results do not depend on the thread count.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::error::ThelenError;
use crate::formulation::{accepted_equilibrium, Formulation, MAX_OUTPUTS};
use crate::simulate;

/// Entries per parallel task.
pub const CHUNK: usize = 2048;

/// A flag the caller may set, from any thread, to stop a batch: the work
/// checks it between chunks (and a simulation between step attempts) and
/// then ends with [`ThelenError::Interrupted`].
pub type Cancel = std::sync::atomic::AtomicBool;

/// A flag nobody sets (for callers that never cancel).
pub static NEVER: Cancel = Cancel::new(false);

#[inline(always)]
pub(crate) fn cancelled(c: &Cancel) -> bool {
    c.load(std::sync::atomic::Ordering::Relaxed)
}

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

/// The parameter columns of a formulation, in its `FIELDS` order.
#[derive(Clone, Copy, Debug)]
pub struct ParamColumns<'a>(pub &'a [Column<'a>]);

impl<'a> ParamColumns<'a> {
    /// The parameters of entry `i` (`M::FIELDS.len()` columns).
    #[inline(always)]
    pub fn at<M: Formulation>(&self, i: usize) -> M::Params {
        let c = self.0;
        M::params_from(|k| c[k].at(i))
    }
    /// The per-muscle constants of entry `i`, reusing `cache` when entry
    /// `i` has the same parameters as the previous one (a set of muscles
    /// broadcast over time repeats each muscle's parameters in a run).
    #[inline(always)]
    pub fn muscle_at<M: Formulation>(&self, i: usize, cache: &mut Option<M>) -> M {
        let p = self.at::<M>(i);
        match cache {
            Some(m) if *m.params() == p => *m,
            _ => {
                let m = M::new(&p);
                *cache = Some(m);
                m
            }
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

/// A raw pointer that may cross threads: each task writes a disjoint range.
#[derive(Clone, Copy)]
struct Out(*mut f64);
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

/// Run `body(start, end)` over [0, n) in chunks, in parallel; the first error
/// (by index) wins, so the result does not depend on the thread count.
fn run_chunks<F>(n: usize, cancel: &Cancel, body: F) -> Result<(), (usize, ThelenError)>
where
    F: Fn(usize, usize) -> Result<(), (usize, ThelenError)> + Sync,
{
    let body = |start: usize, end: usize| {
        if cancelled(cancel) {
            return Err((start, ThelenError::Interrupted));
        }
        body(start, end)
    };
    let nchunks = n.div_ceil(CHUNK);
    if nchunks <= 1 {
        // one chunk: run it here, without waking the thread pool
        return body(0, n);
    }
    let errors: Vec<(usize, ThelenError)> = (0..nchunks)
        .into_par_iter()
        .filter_map(|c| body(c * CHUNK, ((c + 1) * CHUNK).min(n)).err())
        .collect();
    match errors.into_iter().min_by_key(|e| e.0) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Evaluate `n` states: `out[k]` receives the `M::OUTPUTS[k]` quantity (each of length `n`).
///
/// Returns the first invalid state's index and error.
pub fn evaluate_many<M: Formulation>(
    params: &ParamColumns,
    states: &StateColumns,
    n: usize,
    out: &mut [&mut [f64]],
    cancel: &Cancel,
) -> Result<(), (usize, ThelenError)> {
    let nq = M::OUTPUTS.len();
    assert!(out.len() == nq && out.iter().all(|o| o.len() == n));
    let ptrs: Vec<Out> = out.iter_mut().map(|o| Out(o.as_mut_ptr())).collect();
    let uniform = params.is_uniform();
    let m0 = M::new(&params.at::<M>(0));
    run_chunks(n, cancel, |start, end| {
        let ptrs = &ptrs;
        let mut cache = None;
        let mut vals = [0.0; MAX_OUTPUTS];
        for i in start..end {
            let a = states.activation.at(i);
            let lm = states.fiber_length.at(i);
            let lmt = states.mtu_length.at(i);
            let u = states.excitation.map(|c| c.at(i));
            let vmt = states.mtu_speed.at(i);
            M::check_state(a, lm, lmt, u, vmt).map_err(|e| (i, e))?;
            let m = if uniform {
                m0
            } else {
                params.muscle_at::<M>(i, &mut cache)
            };
            m.evaluate(a, lm, lmt, u.unwrap_or(f64::NAN), vmt, &mut vals)
                .map_err(|e| (i, e))?;
            for k in 0..nq {
                // SAFETY: index i < n belongs to this chunk only.
                unsafe { *ptrs[k].0.add(i) = vals[k] };
            }
        }
        Ok(())
    })
}

/// The state derivatives of `n` states into `activation_rate` and `fiber_velocity`.
pub fn derivatives_many<M: Formulation>(
    params: &ParamColumns,
    states: &StateColumns,
    n: usize,
    activation_rate: &mut [f64],
    fiber_velocity: &mut [f64],
    cancel: &Cancel,
) -> Result<(), (usize, ThelenError)> {
    assert!(activation_rate.len() == n && fiber_velocity.len() == n);
    let excitation = states.excitation.expect("derivatives need an excitation");
    let pa = Out(activation_rate.as_mut_ptr());
    let pv = Out(fiber_velocity.as_mut_ptr());
    let uniform = params.is_uniform();
    let m0 = M::new(&params.at::<M>(0));
    run_chunks(n, cancel, |start, end| {
        let (pa, pv) = (pa, pv);
        let mut cache = None;
        for i in start..end {
            let a = states.activation.at(i);
            let lm = states.fiber_length.at(i);
            let lmt = states.mtu_length.at(i);
            let u = excitation.at(i);
            let vmt = states.mtu_speed.at(i);
            M::check_state(a, lm, lmt, Some(u), vmt).map_err(|e| (i, e))?;
            let m = if uniform {
                m0
            } else {
                params.muscle_at::<M>(i, &mut cache)
            };
            let (da, dl) = m.derivatives(u, a, lm, lmt, vmt).map_err(|e| (i, e))?;
            // SAFETY: index i < n belongs to this chunk only.
            unsafe {
                *pa.0.add(i) = da;
                *pv.0.add(i) = dl;
            }
        }
        Ok(())
    })
}

/// One muscle of a batch simulation: its parameters, inputs and initial
/// state (NaN activation: the excitation at the start; NaN fiber length:
/// the isometric equilibrium at the start).
#[derive(Clone, Copy, Debug)]
pub struct Job<'a, M: Formulation> {
    /// The muscle's constants (`Formulation::new` of its parameters).
    pub muscle: M,
    pub inputs: simulate::Inputs<'a>,
    pub initial: [f64; 2],
    pub options: simulate::Options,
}

/// What a batch simulation writes per muscle and output time before the
/// `OUTPUTS` quantities: the states, then the inputs.
pub const SIM_STATES_AND_INPUTS: [&str; 5] = [
    "activation",
    "fiber_length",
    "excitation",
    "mtu_length",
    "mtu_speed",
];

/// Number of quantities a batch simulation of formulation `M` writes.
pub fn sim_quantities<M: Formulation>() -> usize {
    SIM_STATES_AND_INPUTS.len() + M::OUTPUTS.len()
}

/// The names of the quantities a batch simulation of formulation `M` writes, in order.
pub fn sim_outputs<M: Formulation>() -> Vec<&'static str> {
    SIM_STATES_AND_INPUTS
        .iter()
        .chain(M::OUTPUTS.iter())
        .copied()
        .collect()
}

/// The start state of a job: the given one, or activation = excitation at
/// the start and the equilibrium fiber length.
pub fn initial_state<M: Formulation>(job: &Job<M>, t0: f64) -> Result<[f64; 2], ThelenError> {
    let a = if job.initial[0].is_nan() {
        job.inputs.excitation.value(t0)
    } else {
        job.initial[0]
    };
    let lm = if job.initial[1].is_nan() {
        job.muscle
            .checked_equilibrium(a, job.inputs.mtu_length.value(t0))?
    } else {
        job.initial[1]
    };
    Ok([a, lm])
}

/// The most muscles [`simulate_many`] integrates on the calling thread alone.
const SERIAL_MUSCLES: usize = 4 * simulate::LANES;

/// Whether [`simulate_many`] of `n` muscles runs on the calling thread alone (no pool used).
pub fn simulate_is_serial(n: usize) -> bool {
    n <= SERIAL_MUSCLES
}

/// The threads of the current pool that integrate `n` muscles, each its own
/// lockstep lanes (1: on the calling thread, the pool unused): no more than
/// there are lane-fulls of muscles.
pub(crate) fn lane_threads(n: usize) -> usize {
    let threads = rayon::current_num_threads().max(1);
    if threads == 1 || simulate_is_serial(n) {
        1
    } else {
        threads.min(n.div_ceil(simulate::LANES))
    }
}

/// Whether the quantities `wanted` (indices into `sim_outputs()`) are all
/// states, inputs or `Formulation::LIGHT` outputs (then `output_row` may
/// compute them by `Formulation::evaluate_light`).
pub(crate) fn light_outputs<M: Formulation>(wanted: &[usize]) -> bool {
    let ns = SIM_STATES_AND_INPUTS.len();
    wanted
        .iter()
        .all(|&q| q < ns || M::LIGHT.contains(&M::OUTPUTS[q - ns]))
}

/// Every quantity of one output time `t` (`sim_outputs()` order) into
/// `vals`: the reported state of the integrated `y` = (activation, fiber
/// length), the `inputs` (excitation, muscle-tendon length and speed), then
/// the outputs (by `Formulation::evaluate_light` when `light`). NaN states
/// (or `ended`: the results ended earlier) give NaN states and outputs; a
/// state outside the model's domain gives NaN and the error.
#[inline(always)]
pub(crate) fn output_row<M: Formulation>(
    m: &M,
    light: bool,
    t: f64,
    y: [f64; 2],
    inputs: [f64; 3],
    ended: bool,
    vals: &mut [f64; MAX_OUTPUTS + SIM_STATES_AND_INPUTS.len()],
) -> Option<ThelenError> {
    let (ns, nq) = (SIM_STATES_AND_INPUTS.len(), M::OUTPUTS.len());
    let [u, lmt, vmt] = inputs;
    let [a, lm] = m.reported_state(y);
    let ended = ended || a.is_nan() || lm.is_nan();
    let mut failure = None;
    if !ended {
        let r = if light {
            m.evaluate_light(a, lm, lmt, u, vmt, &mut vals[ns..])
        } else {
            m.evaluate_integrated(a, lm, lmt, u, vmt, &mut vals[ns..])
        };
        if let Err(e) = r {
            failure = Some(ThelenError::Integration {
                t,
                reason: format!("the state left the model's domain: {e}"),
                cause: Some(Box::new(e)),
            });
        }
    }
    let (a, lm) = if ended || failure.is_some() {
        (f64::NAN, f64::NAN)
    } else {
        (a, lm)
    };
    if a.is_nan() {
        vals[ns..ns + nq].fill(f64::NAN);
    }
    vals[..ns].copy_from_slice(&[a, lm, u, lmt, vmt]);
    failure
}

/// Simulate every job over `t_out` (each its own adaptive solve, in
/// parallel), writing `out[q][i * T + j]` for quantity `sim_outputs()[q]`,
/// muscle `i`, time `j`. Returns each muscle's stats and status.
///
/// Each muscle's numbers depend only on its own job: the result is the same
/// bit for bit whatever the number of threads.
pub fn simulate_many<M: Formulation>(
    jobs: &[Job<M>],
    t_out: &[f64],
    out: &mut [&mut [f64]],
    cancel: &Cancel,
) -> Vec<(simulate::Stats, Result<(), ThelenError>)> {
    let all: Vec<usize> = (0..sim_quantities::<M>()).collect();
    simulate_some(jobs, t_out, &all, out, cancel)
}

/// [`simulate_many`] writing only the quantities `wanted` (indices into
/// `sim_outputs()`), `out[k]` for `wanted[k]`: when every wanted output is
/// one of `Formulation::LIGHT`, the outputs are computed by
/// `Formulation::evaluate_light` (the same numbers, with the same domain checks).
pub fn simulate_some<M: Formulation>(
    jobs: &[Job<M>],
    t_out: &[f64],
    wanted: &[usize],
    out: &mut [&mut [f64]],
    cancel: &Cancel,
) -> Vec<(simulate::Stats, Result<(), ThelenError>)> {
    let nt = t_out.len();
    let nq = M::OUTPUTS.len();
    let ns = SIM_STATES_AND_INPUTS.len();
    assert!(out.len() == wanted.len() && wanted.iter().all(|&q| q < ns + nq));
    assert!(out.iter().all(|o| o.len() == jobs.len() * nt));
    let light = light_outputs::<M>(wanted);
    let ptrs: Vec<Out> = out.iter_mut().map(|o| Out(o.as_mut_ptr())).collect();
    // the states of muscle i at the output times, then every output quantity;
    // an output state outside the model's domain ends the results there (the error)
    let write_row =
        |i: usize, job: &Job<M>, sol: &simulate::Solution| -> (Option<ThelenError>, Option<f64>) {
            let ptrs = &ptrs;
            let exc = &job.inputs.excitation;
            let mtu = &job.inputs.mtu_length;
            let mut vals = [0.0; MAX_OUTPUTS + SIM_STATES_AND_INPUTS.len()];
            let (mut cu, mut cl) = (0usize, 0usize);
            let mut failure = None;
            let mut last_finite = None;
            for (j, &t) in t_out.iter().enumerate() {
                if j % 64 == 0 && cancelled(cancel) {
                    // Ctrl-C: the results are dropped, the rest is not worth computing
                    return (Some(ThelenError::Interrupted), None);
                }
                // t_out is increasing: walk the pieces (the values of `value`, `derivative`)
                let (u, _) = exc.at_sorted(t, &mut cu);
                let (lmt, vmt) = mtu.at_sorted(t, &mut cl);
                let y = [sol.activation[j], sol.fiber_length[j]];
                let f = output_row(
                    &job.muscle,
                    light,
                    t,
                    y,
                    [u, lmt, vmt],
                    failure.is_some(),
                    &mut vals,
                );
                failure = failure.or(f);
                if failure.is_none() && !vals[0].is_nan() {
                    last_finite = Some(t);
                }
                for (k, &q) in wanted.iter().enumerate() {
                    // SAFETY: row i belongs to this task only.
                    unsafe { *ptrs[k].0.add(i * nt + j) = vals[q] };
                }
            }
            (failure, last_finite)
        };
    // Each thread integrates its own lanes (`simulate::simulate_from`) and
    // draws the muscles from one shared counter, one at a time as its lanes
    // free up (a muscle's start state is computed when it is drawn): the
    // threads stay busy until the last muscles, whatever each one costs.
    let next = AtomicUsize::new(0);
    let run_thread = || -> Vec<(usize, simulate::Stats, Result<(), ThelenError>)> {
        let mut source = Shared {
            jobs,
            next: &next,
            t0: t_out[0],
        };
        let mut done = Vec::new();
        simulate::simulate_from(&mut source, t_out, cancel, |i, sol| {
            // an interrupted muscle's rows are not written (the call raises KeyboardInterrupt)
            let (failure, last_finite) = if cancelled(cancel) {
                (Some(ThelenError::Interrupted), None)
            } else {
                write_row(i, &jobs[i], &sol)
            };
            // a result outside the domain is earlier than an integration failure (the states are NaN after that)
            let st = match failure {
                Some(e) => Err(e),
                None => sol.status,
            };
            let st = st.map_err(|e| at_last_finite(e, last_finite));
            done.push((i, sol.stats, st));
        });
        done
    };
    let n = jobs.len();
    let parts: Vec<Vec<_>> = match lane_threads(n) {
        // on the calling thread, without waking the thread pool
        1 => vec![run_thread()],
        k => (0..k).into_par_iter().map(|_| run_thread()).collect(),
    };
    let mut status: Vec<(simulate::Stats, Result<(), ThelenError>)> = (0..n)
        .map(|_| (simulate::Stats::default(), Err(ThelenError::Interrupted)))
        .collect();
    for (i, stats, st) in parts.into_iter().flatten() {
        status[i] = (stats, st);
    }
    status
}

/// A simulation failure dated at its last finite output (docs/reliability.md):
/// where the integrator stopped, or the state left the domain, later than
/// that, the reason says when.
fn at_last_finite(e: ThelenError, last_finite: Option<f64>) -> ThelenError {
    match (e, last_finite) {
        (ThelenError::Integration { t, reason, cause }, Some(tl)) if tl < t => {
            ThelenError::Integration {
                t: tl,
                reason: format!("{reason} (at t = {t:?} s, after this last finite output)"),
                cause,
            }
        }
        (e, _) => e,
    }
}

/// The muscles of a batch, drawn by several threads from one counter.
struct Shared<'s, 'a, M: Formulation> {
    jobs: &'s [Job<'a, M>],
    next: &'s AtomicUsize,
    t0: f64,
}

impl<'a, M: Formulation> simulate::JobSource<'a, M> for Shared<'_, 'a, M> {
    fn len(&self) -> usize {
        self.jobs.len()
    }
    fn next(&mut self) -> Option<(usize, Result<simulate::Job<'a, M>, ThelenError>)> {
        let i = self.skip()?;
        let job = &self.jobs[i];
        Some((
            i,
            initial_state(job, self.t0).map(|y0| (job.muscle, job.inputs, y0, job.options)),
        ))
    }
    fn skip(&mut self) -> Option<usize> {
        let i = self.next.fetch_add(1, Ordering::Relaxed);
        (i < self.jobs.len()).then_some(i)
    }
}

/// The isometric fiber length of `n` (activation, muscle-tendon length)
/// pairs into `out`; the first failure (by index) is returned.
pub fn equilibrium_many<M: Formulation>(
    params: &ParamColumns,
    activation: Column,
    mtu_length: Column,
    out: &mut [f64],
    cancel: &Cancel,
) -> Result<(), (usize, ThelenError)> {
    /// Problems handed to `Formulation::equilibrium_group` at a time.
    const GROUP: usize = 64;
    let n = out.len();
    let po = Out(out.as_mut_ptr());
    let uniform = params.is_uniform();
    let m0 = M::new(&params.at::<M>(0));
    run_chunks(n, cancel, |start, end| {
        let po = po;
        let mut cache = None;
        let mut ms = [m0; GROUP];
        let (mut a, mut l) = ([0.0; GROUP], [0.0; GROUP]);
        let mut res: [Result<f64, ThelenError>; GROUP] = std::array::from_fn(|_| Ok(f64::NAN));
        let mut g = start;
        while g < end {
            if cancelled(cancel) {
                // a search may take up to its scan bound: Ctrl-C is checked every group too
                return Err((g, ThelenError::Interrupted));
            }
            let k = GROUP.min(end - g);
            for j in 0..k {
                if !uniform {
                    ms[j] = params.muscle_at::<M>(g + j, &mut cache);
                }
                a[j] = activation.at(g + j);
                l[j] = mtu_length.at(g + j);
            }
            let mk = if uniform { &ms[..1] } else { &ms[..k] };
            M::equilibrium_group(mk, &a[..k], &l[..k], &mut res[..k]);
            for (j, r) in res[..k].iter_mut().enumerate() {
                let lm = std::mem::replace(r, Ok(f64::NAN)).map_err(|e| (g + j, e))?;
                // SAFETY: index g + j < n belongs to this chunk only.
                unsafe { *po.0.add(g + j) = lm };
            }
            g += k;
        }
        Ok(())
    })
}

/// OpenSim's initialisation of formulation `M` (`opensim4::equilibrium::OpenSimInit`)
/// of `n` (activation, muscle-tendon length, speed) triples: the fiber
/// length (NaN where it failed), the status (0 converged, 1 minimum length,
/// 2 failed, 3 ended outside the model's domain: a fiber length that
/// `evaluate` refuses) and the iterations of each.
pub fn opensim_equilibrium_many<M: crate::opensim4::equilibrium::OpenSimInit>(
    params: &ParamColumns,
    activation: Column,
    mtu_length: Column,
    mtu_speed: Column,
    fiber_length: &mut [f64],
    status: &mut [f64],
    iterations: &mut [f64],
    cancel: &Cancel,
) -> Result<(), (usize, ThelenError)> {
    use crate::opensim4::equilibrium::OpenSimStatus;
    let n = fiber_length.len();
    assert!(status.len() == n && iterations.len() == n);
    let outs = [
        Out(fiber_length.as_mut_ptr()),
        Out(status.as_mut_ptr()),
        Out(iterations.as_mut_ptr()),
    ];
    run_chunks(n, cancel, |start, end| {
        let outs = &outs;
        let mut cache = None;
        for i in start..end {
            let m: M = params.muscle_at::<M>(i, &mut cache);
            let e = m.opensim_equilibrium(activation.at(i), mtu_length.at(i), mtu_speed.at(i));
            let mut code = match e.status {
                OpenSimStatus::Converged => 0.0,
                OpenSimStatus::MinimumLength => 1.0,
                OpenSimStatus::Failed => 2.0,
            };
            let mut lm = e.fiber_length;
            // an end outside the model's domain (a zero fiber, a negative tendon) is no result
            // (3.x's failure ends at l_o, a result too: checked as well)
            if (code < 2.0 || !M::FAILURE_IS_ERROR)
                && accepted_equilibrium(&m, activation.at(i), mtu_length.at(i), lm).is_err()
            {
                code = 3.0;
                lm = f64::NAN;
            }
            // SAFETY: index i < n belongs to this chunk only.
            unsafe {
                *outs[0].0.add(i) = lm;
                *outs[1].0.add(i) = code;
                *outs[2].0.add(i) = e.iterations as f64;
            }
        }
        Ok(())
    })
}
