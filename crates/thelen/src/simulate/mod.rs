//! Forward simulation of one muscle of either formulation (generic over
//! [`Formulation`]): the two states (activation, fiber length) integrated
//! with the project's Dormand-Prince 5(4) ([`crate::dopri5`]) under an
//! excitation and a muscle-tendon length. What follows names the opensim2
//! model's kinks and floor; opensim4's are listed in
//! `crates/thelen/src/opensim4/lanes.rs` and handled the same way (its floor
//! is l_min, under the fiber clamp). The outputs at the requested times are
//! computed in `batch` by `Formulation::evaluate_integrated` (or
//! `evaluate_light`), which also checks each state against the domain.
//!
//! * The integration runs knot to knot: every knot of a linear or step
//!   input ends a segment exactly, so a step never straddles a jump of the
//!   excitation or of the muscle-tendon speed. A natural cubic spline's
//!   knots end no segment: it is C2 there (its third derivative jumps, which
//!   the error control handles like any other variation), and its piece is
//!   looked up at each evaluation (`lanes::PieceLanes`).
//! * The model's own kinks are located as events. The curves are only
//!   piecewise smooth in the state: the inverse force-velocity changes its
//!   formula at F^CE = 0, at F^CE = Fa (where the fiber velocity changes
//!   sign) and at 0.95 Fa Flen; the tendon at zero strain and at the toe
//!   strain; the passive curve at 1 + eps_0^M; the activation rate where
//!   u = a (tau switches), at the activation floor a = 1e-6 and at a = 1
//!   (Vmax); the pennation at lM = w. An error estimate does not see a kink
//!   inside a step, so each is located as a sign change of a switching
//!   function on the step's dense output and the step is redone to end
//!   exactly on it. A switching function closer to zero than
//!   [`SWITCH_TOL`] is treated as having no sign (the trajectory is then on
//!   the kink to roundoff, where stepping over it costs nothing): this keeps
//!   an isometric fiber (F^CE = Fa to roundoff) from chattering.
//! * Many muscles are integrated in lockstep ([`simulate_many`]): each
//!   keeps its own steps, segments and events, and the stages of their step
//!   attempts are evaluated together by `lanes::MuscleLanes::rates`, which
//!   the compiler vectorizes. Its arithmetic is `muscle::fiber_kinetics`'s
//!   with `fastmath::exp_polynomial` for `exp` (within 2 ulp), so the
//!   right-hand side integrated agrees with `muscle::derivatives` to about
//!   1e-13 relative (1e-10 in the secant extrapolations of the inverse
//!   force-velocity relation, which divide by 1e-6), far below any
//!   tolerance; a muscle gets the same bits alone ([`simulate`]) as in any
//!   batch, on any thread. The outputs at the requested times are computed
//!   by `muscle::evaluate` from the integrated states.
//! * At lM = w (pennation pi/2) the rule of docs/model.md §3 makes the fiber
//!   follow the muscle-tendon speed; when that would shorten it further, its
//!   velocity is set to zero: the fiber length never goes below the muscle
//!   width. The event lM = w lands the state exactly on w.
#![allow(clippy::needless_range_loop)] // index loops over lanes and switching functions

use crate::batch::{cancelled, Cancel, NEVER};
use crate::curves::{EPSILON, EXTRAP};
use crate::dopri5::{
    step_lanes, verdict_lanes, Attempt, Begin, Control, Dopri5, Dopri5Error, LaneEnds, LaneRhs,
    Segment, SegmentEnd, Step, Verdict,
};
use crate::error::ThelenError;
use crate::formulation::{Formulation, LaneKernel};
use crate::lanes::PieceLanes;
pub use crate::lanes::Vectors;
use crate::muscle::{self, Muscle};
use crate::params::MuscleParams;
use crate::signal::Signal;

/// Number of switching functions.
pub use crate::lanes::NSWITCH;

mod run;
use run::{domain_error, Run, Signs};

/// |g| below this (in each function's natural units) has no sign.
pub const SWITCH_TOL: f64 = 1e-10;

/// Options of a simulation.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Relative tolerance of the error control.
    pub rtol: f64,
    /// Absolute tolerances of (activation, fiber length in m).
    pub atol: [f64; 2],
    /// Largest step, s (infinite by default).
    pub h_max: f64,
    /// Most step attempts (accepted and rejected) in the whole simulation.
    pub max_steps: u64,
    /// Locate the model's kinks as events (on by default).
    pub events: bool,
    /// The first step size tried, s (0: the automatic choice), e.g. the
    /// `Stats::h_next` of a simulation this one continues.
    pub h_init: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rtol: 1e-8,
            atol: [1e-8, 1e-10],
            h_max: f64::INFINITY,
            max_steps: 1_000_000,
            events: true,
            h_init: 0.0,
        }
    }
}

/// Work done by one simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    pub n_accepted: u64,
    pub n_rejected: u64,
    pub n_fev: u64,
    pub n_events: u64,
    pub n_segments: u64,
    /// The step size the integrator would have tried next, s (to continue
    /// from the end state with `Options::h_init`).
    pub h_next: f64,
}

impl Stats {
    /// Adds the work of `other` (a set of muscles' total; `h_next` the smallest).
    pub fn add(&mut self, other: &Stats) {
        self.n_accepted += other.n_accepted;
        self.n_rejected += other.n_rejected;
        self.n_fev += other.n_fev;
        self.n_events += other.n_events;
        self.n_segments += other.n_segments;
        self.h_next = self.h_next.min(other.h_next);
    }
}

/// The result of one simulation: the states at the output times (NaN after a failure).
#[derive(Clone, Debug)]
pub struct Solution {
    pub activation: Vec<f64>,
    pub fiber_length: Vec<f64>,
    pub stats: Stats,
    /// `Err` when the integration stopped early (the states up to then are kept).
    pub status: Result<(), ThelenError>,
}

impl Solution {
    /// No output times (nothing allocated).
    fn empty() -> Self {
        Solution {
            activation: Vec::new(),
            fiber_length: Vec::new(),
            stats: Stats::default(),
            status: Ok(()),
        }
    }
}

/// The inputs of one muscle.
#[derive(Clone, Copy, Debug)]
pub struct Inputs<'a> {
    pub excitation: Signal<'a>,
    pub mtu_length: Signal<'a>,
}

/// The switching functions from the quantities the fiber velocity was
/// computed from, NaN where undefined (F^CE at pennation pi/2). The
/// simulation computes them in `lanes::MuscleLanes::rates` (to a few ulp of
/// these; tested), this is their plain form.
#[inline]
pub fn switches_of(
    m: &Muscle,
    excitation: f64,
    activation: f64,
    fiber_length: f64,
    k: &muscle::Kinetics,
) -> [f64; NSWITCH] {
    let p = &m.p;
    let (fce, fa) = (k.contractile_force, k.active_force);
    let width = m.muscle_width;
    [
        fce - fa,                                           // inverse force-velocity: v = 0
        fce,                                                // inverse force-velocity: F^CE = 0
        fce - EXTRAP * fa * p.flen, // inverse force-velocity: extrapolation above
        k.tendon_strain / p.fmax_tendon_strain, // tendon: slack
        k.tendon_strain / m.toe_strain - 1.0, // tendon: toe to linear
        k.norm_fiber_length - (1.0 + p.fmax_muscle_strain), // passive: exponential to linear
        excitation - activation,    // activation rate: tau_act / tau_deact
        activation / EPSILON - 1.0, // activation floor of the force-velocity
        activation - 1.0,           // Vmax: (Vmax0 + a (Vmax - Vmax0)) until a = 1
        if width > 0.0 {
            width / fiber_length - 1.0
        } else {
            f64::NAN
        }, // pennation pi/2
    ]
}

/// Integrate one muscle from `initial` = (activation, fiber length) at
/// `t_out[0]` and return its states at every `t_out`.
///
/// `t_out` must be strictly increasing and inside both signals' spans
/// (checked by the caller). This is [`simulate_many`] with one muscle: the
/// same numbers, bit for bit.
pub fn simulate(
    p: &MuscleParams,
    inputs: &Inputs,
    t_out: &[f64],
    initial: [f64; 2],
    opts: &Options,
) -> Solution {
    simulate_one(&Muscle::new(p), inputs, t_out, initial, opts)
}

/// [`simulate`] for a muscle of any formulation (its constants `m`).
pub fn simulate_one<M: Formulation>(
    m: &M,
    inputs: &Inputs,
    t_out: &[f64],
    initial: [f64; 2],
    opts: &Options,
) -> Solution {
    let mut out = None;
    let jobs = [(*m, *inputs, initial, *opts)];
    simulate_lanes::<M, 1, _, _>(
        &mut Slice {
            jobs: &jobs,
            next: 0,
        },
        t_out,
        &NEVER,
        |_, sol| out = Some(sol),
    );
    out.expect("one job, one solution")
}

/// One muscle's simulation for [`simulate_many`]: the muscle, its inputs,
/// its initial (activation, fiber length) and options.
pub type Job<'a, M = Muscle> = (M, Inputs<'a>, [f64; 2], Options);

/// The number of muscles [`simulate_many`] integrates side by side.
pub const LANES: usize = 8;

/// Integrate every job over `t_out`, handing each muscle's solution to
/// `emit` (job index, solution) as it finishes.
///
/// Up to [`LANES`] muscles are integrated in lockstep: each keeps its own
/// adaptive steps, segments and events (a `Run` per muscle, on
/// [`Dopri5::propose`] / [`Dopri5::conclude`]), and the stages of their step
/// attempts are evaluated together by [`step_lanes`] on
/// [`crate::lanes::MuscleLanes::rates`], which the compiler vectorizes. A muscle that ends
/// makes room for the next job. A lane's arithmetic does not depend on the
/// other lanes: every muscle gets the same bits as alone ([`simulate`]).
pub fn simulate_many<M: Formulation, F: FnMut(usize, Solution)>(
    jobs: &[Job<M>],
    t_out: &[f64],
    emit: F,
) {
    simulate_many_on(Vectors::Best, jobs, t_out, emit)
}

/// [`simulate_many`] that stops when `cancel` is set: every muscle not
/// finished by then ends with [`ThelenError::Interrupted`] (checked between
/// step attempts).
pub fn simulate_many_until<M: Formulation, F: FnMut(usize, Solution)>(
    jobs: &[Job<M>],
    t_out: &[f64],
    cancel: &Cancel,
    emit: F,
) {
    dispatch(
        Vectors::Best,
        &mut Slice { jobs, next: 0 },
        t_out,
        cancel,
        emit,
    )
}

/// [`simulate_many_until`] on the muscles `source` hands out, one at a time
/// as lanes become free: several threads may draw from one shared source
/// (`batch::simulate_some`, `stepper`), each integrating its own lanes.
pub fn simulate_from<'a, M: Formulation, S: JobSource<'a, M>, F: FnMut(usize, Solution)>(
    source: &mut S,
    t_out: &'a [f64],
    cancel: &Cancel,
    emit: F,
) {
    dispatch(Vectors::Best, source, t_out, cancel, emit)
}

/// Where the lockstep lanes take their muscles from, one at a time.
#[allow(clippy::len_without_is_empty)] // a source is never asked whether it is empty
pub trait JobSource<'a, M: Formulation> {
    /// The number of muscles in all (what the lane width is chosen by).
    fn len(&self) -> usize;
    /// The next muscle: its index and job, or the error of preparing it
    /// (then it is emitted as failed, with NaN states); `None` when none is left.
    fn next(&mut self) -> Option<(usize, Result<Job<'a, M>, ThelenError>)>;
    /// The next muscle's index, unprepared (after a cancel: it is emitted as interrupted).
    fn skip(&mut self) -> Option<usize>;
    /// Storage for the next muscle's [`Solution::activation`] and
    /// [`Solution::fiber_length`] (any length: it is resized), e.g. those
    /// of an emitted solution given back, so that a caller of many short
    /// simulations allocates nothing; new by default.
    fn storage(&mut self) -> [Vec<f64>; 2] {
        Default::default()
    }
    /// Muscle `i`'s constants as lane 0 of one lane (`LaneKernel::set`),
    /// where the source keeps them (a caller of many short simulations of
    /// the same muscles); else None, and they are computed.
    fn constants(&self, i: usize) -> Option<&M::Lanes<1>> {
        let _ = i;
        None
    }
}

/// The jobs of a slice, in order.
struct Slice<'s, 'a, M: Formulation> {
    jobs: &'s [Job<'a, M>],
    next: usize,
}

impl<'a, M: Formulation> JobSource<'a, M> for Slice<'_, 'a, M> {
    fn len(&self) -> usize {
        self.jobs.len()
    }
    fn next(&mut self) -> Option<(usize, Result<Job<'a, M>, ThelenError>)> {
        let k = self.skip()?;
        Some((k, Ok(self.jobs[k])))
    }
    fn skip(&mut self) -> Option<usize> {
        let k = self.next;
        (k < self.jobs.len()).then(|| {
            self.next += 1;
            k
        })
    }
}

/// [`simulate_many`] with the lanes compiled for `v`.
pub fn simulate_many_on<M: Formulation, F: FnMut(usize, Solution)>(
    v: Vectors,
    jobs: &[Job<M>],
    t_out: &[f64],
    emit: F,
) {
    dispatch(v, &mut Slice { jobs, next: 0 }, t_out, &NEVER, emit)
}

fn dispatch<'a, M: Formulation, S: JobSource<'a, M>, F: FnMut(usize, Solution)>(
    v: Vectors,
    jobs: &mut S,
    t_out: &'a [f64],
    cancel: &Cancel,
    emit: F,
) {
    if jobs.len() < 4 || v == Vectors::Single {
        return simulate_lanes::<M, 1, S, F>(jobs, t_out, cancel, emit);
    }
    #[cfg(target_arch = "x86_64")]
    {
        if v == Vectors::Best && std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor has AVX-512F (checked above).
            return unsafe { simulate_avx512(jobs, t_out, cancel, emit) };
        }
        if v != Vectors::Baseline && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked above).
            return unsafe { simulate_avx2(jobs, t_out, cancel, emit) };
        }
    }
    simulate_lanes::<M, LANES, S, F>(jobs, t_out, cancel, emit)
}

// The same code compiled for wider vectors. No fused multiply-add is enabled
// and none is written, so every path gives the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn simulate_avx512<'a, M: Formulation, S: JobSource<'a, M>, F: FnMut(usize, Solution)>(
    jobs: &mut S,
    t_out: &'a [f64],
    cancel: &Cancel,
    emit: F,
) {
    simulate_lanes::<M, LANES, S, F>(jobs, t_out, cancel, emit)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn simulate_avx2<'a, M: Formulation, S: JobSource<'a, M>, F: FnMut(usize, Solution)>(
    jobs: &mut S,
    t_out: &'a [f64],
    cancel: &Cancel,
    emit: F,
) {
    simulate_lanes::<M, LANES, S, F>(jobs, t_out, cancel, emit)
}

#[inline(always)]
fn simulate_lanes<
    'a,
    M: Formulation,
    const L: usize,
    S: JobSource<'a, M>,
    F: FnMut(usize, Solution),
>(
    jobs: &mut S,
    t_out: &'a [f64],
    cancel: &Cancel,
    mut emit: F,
) {
    // each lane's run (idle once emitted: its storage kept for the lane's next muscle)
    let mut runs: [Option<Run<M>>; L] = std::array::from_fn(|_| None);
    // the constants a new run starts from (`Default` makes a muscle: once, not per run)
    let mut blank: Option<M::Lanes<1>> = None;
    let mut ml = M::Lanes::<L>::default();
    let (mut ul, mut ll) = (PieceLanes::<L>::default(), PieceLanes::<L>::default());
    let nan_solution = |status| {
        let n = t_out.len();
        Solution {
            activation: vec![f64::NAN; n],
            fiber_length: vec![f64::NAN; n],
            stats: Stats::default(),
            status,
        }
    };
    let mut drained = false;
    // the idle lanes whose inputs are set to their harmless state already
    let mut benign = [false; L];
    let mut steps = [Step {
        t0: 0.0,
        t1: 0.0,
        h: 0.0,
        y0: [0.0; 2],
        y1: [0.0; 2],
        k: [[0.0; 2]; 7],
        err: [0.0; 2],
    }; L];
    let mut ends = LaneEnds {
        y0: [[0.0; L]; 2],
        y1: [[0.0; L]; 2],
        err: [[0.0; L]; 2],
    };
    loop {
        if cancelled(cancel) {
            // every muscle not finished ends here, interrupted (its states so far are kept)
            for run in runs.iter_mut().flatten().filter(|r| !r.idle) {
                let mut sol = std::mem::replace(&mut run.track.sol, Solution::empty());
                sol.status = Err(ThelenError::Interrupted);
                emit(run.job, sol);
            }
            while let Some(job) = jobs.skip() {
                emit(job, nan_solution(Err(ThelenError::Interrupted)));
            }
            return;
        }
        // every lane to its next step attempt; ended muscles make room for new ones
        let mut any = false;
        for i in 0..L {
            loop {
                if !busy(&runs[i]) {
                    let next = if drained { None } else { jobs.next() };
                    let Some((k, job)) = next else {
                        // idle: a harmless state (normal numbers throughout), set once
                        drained = true;
                        if !benign[i] {
                            benign[i] = true;
                            let (_, (u, l)) = ml.benign_state(i);
                            ul.set_constant(i, u);
                            ll.set_constant(i, l);
                        }
                        break;
                    };
                    let job = match &job {
                        Ok(job) => job,
                        Err(e) => {
                            emit(k, nan_solution(Err(e.clone())));
                            continue;
                        }
                    };
                    ml.set(i, &job.0);
                    let (storage, constants) = (jobs.storage(), jobs.constants(k));
                    match &mut runs[i] {
                        Some(run) => run.restart(k, job, t_out, storage, constants),
                        slot => {
                            let blank = *blank.get_or_insert_with(Default::default);
                            *slot = Some(Run::new(k, job, t_out, storage, constants, blank))
                        }
                    }
                }
                let run = runs[i].as_mut().unwrap();
                if run.next_attempt() {
                    if run.pieces_changed {
                        run.pieces_changed = false;
                        ul.set(i, &run.exc, run.ku);
                        ll.set(i, &run.mtu, run.kl);
                    }
                    any = true;
                    break;
                }
                // the solution taken out of the run in place (a run is large: not moved)
                let run = runs[i].as_mut().unwrap();
                let sol = std::mem::replace(&mut run.track.sol, Solution::empty());
                run.idle = true;
                emit(run.job, sol);
            }
        }
        if !any {
            return;
        }
        // the stages of every attempt at once
        let mut live = [false; L];
        let (mut t0, mut t1) = ([0.0; L], [0.0; L]);
        let (mut y0, mut f0) = ([[0.0; 2]; L], [[0.0; 2]; L]);
        for i in 0..L {
            match &runs[i] {
                Some(r) if !r.idle => {
                    let (seg, at) = (r.seg.as_ref().unwrap(), r.attempt.as_ref().unwrap());
                    live[i] = true;
                    (t0[i], t1[i], y0[i], f0[i]) = (at.t0, at.t1, seg.y, seg.f0);
                }
                _ => {
                    let (y, _) = ml.benign_state(i);
                    (t0[i], t1[i], y0[i], f0[i]) = (0.0, 1e-3, y, [0.0; 2]);
                }
            }
        }
        let mut n_fev = [0u64; L];
        let mut rhs = StageRhs::<M, L> {
            ml: &ml,
            ul: &ul,
            ll: &ll,
            g: [[0.0; L]; NSWITCH],
            lmt: [0.0; L],
        };
        let failed = step_lanes::<2, L, _>(
            &mut rhs, &live, &t0, &y0, &f0, &t1, &mut n_fev, &mut steps, &mut ends,
        );
        // the error test and the step-size controller of every lane at once
        let (mut rtol, mut atol, mut beta, mut ln_err_old) =
            ([1.0; L], [[1.0; L]; 2], [0.0; L], [0.0; L]);
        for i in 0..L {
            if let Some(r) = runs[i].as_ref().filter(|r| !r.idle) {
                (rtol[i], beta[i]) = (r.solver.rtol, r.solver.beta);
                (atol[0][i], atol[1][i]) = (r.solver.atol[0], r.solver.atol[1]);
                ln_err_old[i] = r.seg.as_ref().unwrap().ln_err_old();
            }
        }
        let verdicts = verdict_lanes(&rtol, &atol, &beta, &ln_err_old, &ends);
        let g1 = rhs.g;
        let s1 = Signs::of_lanes(&g1);
        for (i, e) in failed.into_iter().enumerate() {
            if let Some(r) = runs[i].as_mut().filter(|r| !r.idle) {
                r.solver.stats.n_fev += n_fev[i];
                let g: [f64; NSWITCH] = std::array::from_fn(|k| g1[k][i]);
                r.take(e.map_or(Ok((&steps[i], verdicts[i])), Err), &g, s1[i]);
            }
        }
    }
}

/// Whether a lane's run has a muscle in it (not emitted yet).
#[inline(always)]
fn busy<M: Formulation>(slot: &Option<Run<'_, M>>) -> bool {
    slot.as_ref().is_some_and(|r| !r.idle)
}

/// The stages' right-hand side: every lane's inputs, then [`MuscleLanes::rates`].
struct StageRhs<'r, M: Formulation, const L: usize> {
    ml: &'r M::Lanes<L>,
    ul: &'r PieceLanes<'r, L>,
    ll: &'r PieceLanes<'r, L>,
    /// The switching functions of the last evaluation (the last stage: the step's end).
    g: [[f64; L]; NSWITCH],
    /// The muscle-tendon lengths of the last evaluation (for a domain error's message).
    lmt: [f64; L],
}

impl<M: Formulation, const L: usize> LaneRhs<2, L> for StageRhs<'_, M, L> {
    type Error = ThelenError;

    #[inline(always)]
    fn eval(&mut self, ts: &[f64; L], y: &[[f64; L]; 2], d: &mut [[f64; L]; 2]) -> [bool; L] {
        let (u, _) = self.ul.eval(ts);
        let (lmt, vmt) = self.ll.eval(ts);
        let rt = self.ml.rates(&u, y, &lmt, &vmt);
        *d = rt.d;
        self.g = rt.g;
        self.lmt = lmt;
        rt.ok
    }

    fn domain_error(&self, i: usize, y: &[f64; 2]) -> ThelenError {
        domain_error(y, self.lmt[i])
    }
}
