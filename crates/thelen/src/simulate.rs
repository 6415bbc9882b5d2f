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

use crate::curves::{EPSILON, EXTRAP};
use crate::dopri5::{
    step_lanes, verdict_lanes, Attempt, Begin, Control, Dopri5, Dopri5Error, LaneEnds, LaneRhs, Segment, SegmentEnd,
    Step, Verdict,
};
use crate::batch::{cancelled, Cancel, NEVER};
use crate::error::ThelenError;
use crate::formulation::{Formulation, LaneKernel};
use crate::lanes::PieceLanes;
pub use crate::lanes::Vectors;
use crate::muscle::{self, Muscle};
use crate::params::MuscleParams;
use crate::signal::Signal;

/// Number of switching functions.
pub use crate::lanes::NSWITCH;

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
        Solution { activation: Vec::new(), fiber_length: Vec::new(), stats: Stats::default(), status: Ok(()) }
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

/// The first time in (t0, t1] at which `s0 * g(t) + SWITCH_TOL` turns
/// negative (the switching function is past zero on the new side), by the
/// Anderson-Bjorck variant of regula falsi (N. Anderson and A. Bjorck,
/// BIT 13 (1973) 253-264) on a bracket that always changes sign: about 9
/// evaluations a kink where the Illinois variant took 11.
/// `phi0` > 0 and `phi1` < 0 are its values at t0 and t1.
fn locate(mut g: impl FnMut(f64) -> f64, t0: f64, t1: f64, phi0: f64, phi1: f64) -> f64 {
    let (mut a, mut fa, mut b, mut fb) = (t0, phi0, t1, phi1);
    let mut side = 0i8;
    for _ in 0..100 {
        if b - a <= 4.0 * f64::EPSILON * b.abs().max(f64::MIN_POSITIVE) {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let fc = g(c);
        // the end kept twice in a row is scaled down (Anderson and Bjorck's
        // factor 1 - fc/f_replaced, or Illinois' 1/2 where that is not positive)
        if fc < 0.0 {
            if side == -1 {
                let m = 1.0 - fc / fb;
                fa *= if m > 0.0 { m } else { 0.5 };
            }
            b = c;
            fb = fc;
            side = -1;
        } else {
            if side == 1 {
                let m = 1.0 - fc / fa;
                fb *= if m > 0.0 { m } else { 0.5 };
            }
            a = c;
            fa = fc;
            side = 1;
        }
    }
    b
}

/// The signs of the switching functions, one bit each: bit `k` of `pos`
/// where `g[k] > SWITCH_TOL`, of `neg` where `g[k] < -SWITCH_TOL`, neither
/// where it has no sign (closer to zero, or NaN).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Signs {
    pos: u16,
    neg: u16,
}

const _: () = assert!(NSWITCH <= 16, "a sign bit per switching function in u16");

impl Signs {
    /// The signs of `g`.
    #[inline(always)]
    fn of(g: &[f64; NSWITCH]) -> Signs {
        let g = std::array::from_fn(|k| [g[k]]);
        Signs::of_lanes::<1>(&g)[0]
    }

    /// The signs of every lane's `g[k][i]` at once.
    #[inline(always)]
    fn of_lanes<const L: usize>(g: &[[f64; L]; NSWITCH]) -> [Signs; L] {
        let (mut pos, mut neg) = ([0u16; L], [0u16; L]);
        for k in 0..NSWITCH {
            for i in 0..L {
                pos[i] |= ((g[k][i] > SWITCH_TOL) as u16) << k;
                neg[i] |= ((g[k][i] < -SWITCH_TOL) as u16) << k;
            }
        }
        std::array::from_fn(|i| Signs { pos: pos[i], neg: neg[i] })
    }

    /// The sign of function `k`: 1, -1, or 0 where it has none.
    #[inline(always)]
    fn get(self, k: usize) -> i8 {
        ((self.pos >> k) & 1) as i8 - ((self.neg >> k) & 1) as i8
    }

    /// Function `k` gets sign `s` (1, -1 or 0).
    fn set(&mut self, k: usize, s: i8) {
        let bit = 1u16 << k;
        self.pos = (self.pos & !bit) | if s > 0 { bit } else { 0 };
        self.neg = (self.neg & !bit) | if s < 0 { bit } else { 0 };
    }

    /// Whether a function with a sign here has the opposite one in `new`.
    #[inline(always)]
    fn crossed(self, new: Signs) -> bool {
        (self.pos & new.neg) | (self.neg & new.pos) != 0
    }

    /// The signs of `new` where it has one, these elsewhere.
    #[inline(always)]
    fn update(&mut self, new: Signs) {
        let defined = new.pos | new.neg;
        self.pos = (self.pos & !defined) | new.pos;
        self.neg = (self.neg & !defined) | new.neg;
    }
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
    simulate_lanes::<M, 1, _, _>(&mut Slice { jobs: &jobs, next: 0 }, t_out, &NEVER, |_, sol| {
        out = Some(sol)
    });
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
pub fn simulate_many<M: Formulation, F: FnMut(usize, Solution)>(jobs: &[Job<M>], t_out: &[f64], emit: F) {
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
    dispatch(Vectors::Best, &mut Slice { jobs, next: 0 }, t_out, cancel, emit)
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
pub fn simulate_many_on<M: Formulation, F: FnMut(usize, Solution)>(v: Vectors, jobs: &[Job<M>], t_out: &[f64], emit: F) {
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
fn simulate_lanes<'a, M: Formulation, const L: usize, S: JobSource<'a, M>, F: FnMut(usize, Solution)>(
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
        Solution { activation: vec![f64::NAN; n], fiber_length: vec![f64::NAN; n], stats: Stats::default(), status }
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
    let mut ends = LaneEnds { y0: [[0.0; L]; 2], y1: [[0.0; L]; 2], err: [[0.0; L]; 2] };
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
        let failed = step_lanes::<2, L, _>(&mut rhs, &live, &t0, &y0, &f0, &t1, &mut n_fev, &mut steps, &mut ends);
        // the error test and the step-size controller of every lane at once
        let (mut rtol, mut atol, mut beta, mut ln_err_old) = ([1.0; L], [[1.0; L]; 2], [0.0; L], [0.0; L]);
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

/// Why the kernel refused state `y` at muscle-tendon length `lmt`: a fiber
/// length or activation that is not finite and positive, else a tendon of
/// negative length (the unit shorter than the fiber's projection).
fn domain_error(y: &[f64; 2], lmt: f64) -> ThelenError {
    if !(y[1] > 0.0 && y[1].is_finite() && y[0].is_finite()) {
        let (field, value) = if y[0].is_finite() { ("fiber_length", y[1]) } else { ("activation", y[0]) };
        return ThelenError::InvalidInput { field, value, expected: "finite (and a fiber length > 0 m) during the simulation" };
    }
    ThelenError::InvalidInput {
        field: "mtu_length",
        value: lmt,
        expected: "at least the fiber's projection during the simulation (the tendon length would be negative: the muscle-tendon unit shortens faster than the fiber can)",
    }
}

/// One muscle's simulation, advanced one step attempt at a time (see
/// [`simulate_many`]): knot-to-knot segments, events, outputs.
struct Run<'a, M: Formulation> {
    job: usize,
    alone: Alone<'a, M>,
    /// The pieces changed since the lockstep driver last copied them.
    pieces_changed: bool,
    exc: Signal<'a>,
    mtu: Signal<'a>,
    t_out: &'a [f64],
    events: bool,
    /// Most step attempts (accepted and rejected) of the whole simulation.
    max_steps: u64,
    /// The fiber-length floor (`Formulation::fiber_floor`).
    floor: f64,
    /// Segment ends: every knot strictly inside (t_start, t_end), then
    /// `t_end` (kept apart: no knot inside, nothing allocated).
    knots: Vec<f64>,
    t_end: f64,
    /// The first segment end (index into `knots`, then `t_end`) that may lie after `t`.
    next_knot: usize,
    solver: Dopri5<2>,
    track: Track,
    t: f64,
    y: [f64; 2],
    h_next: f64,
    /// Inside the knot segment ending at `tb`, with the input pieces `ku`, `kl`.
    in_knot_segment: bool,
    tb: f64,
    ku: usize,
    kl: usize,
    /// The integrator's current segment (from `t` to `tb` or an event) and the attempt in flight.
    seg: Option<Segment<2>>,
    attempt: Option<Attempt>,
    done: bool,
    /// Emitted: no muscle is in it (its storage waits for the next, `Run::restart`).
    idle: bool,
}

/// One muscle evaluated alone, outside the lockstep stages (segment starts,
/// event location), with the same arithmetic as a lane of them.
struct Alone<'a, M: Formulation> {
    m: M::Lanes<1>,
    /// The current knot segment's input pieces.
    u: PieceLanes<'a, 1>,
    l: PieceLanes<'a, 1>,
}

impl<M: Formulation> Alone<'_, M> {
    /// The derivatives and switching functions at (s, y).
    fn rates(&self, s: f64, y: &[f64; 2]) -> (Result<[f64; 2], ThelenError>, [f64; NSWITCH]) {
        let (u, _) = self.u.eval(&[s]);
        let (lmt, vmt) = self.l.eval(&[s]);
        let r = self.m.rates(&u, &[[y[0]], [y[1]]], &lmt, &vmt);
        let g = std::array::from_fn(|k| r.g[k][0]);
        (
            if r.ok[0] {
                Ok([r.d[0][0], r.d[1][0]])
            } else {
                Err(domain_error(y, lmt[0]))
            },
            g,
        )
    }
}

/// What the accepted steps of a run update: the switching functions' signs,
/// the event being landed on, and the outputs.
struct Track {
    signs: Signs,
    pending: Option<(usize, f64, i8)>,
    landed: Option<usize>,
    next_out: usize,
    sol: Solution,
}

impl<'a, M: Formulation> Run<'a, M> {
    /// A run of `job` (`blank`: any lane constants, replaced by the muscle's).
    fn new(
        job: usize,
        muscle: &Job<'a, M>,
        t_out: &'a [f64],
        storage: [Vec<f64>; 2],
        constants: Option<&M::Lanes<1>>,
        blank: M::Lanes<1>,
    ) -> Self {
        let (_, inputs, initial, opts) = *muscle;
        let mut run = Run {
            job,
            alone: Alone::<M> {
                m: blank,
                u: PieceLanes::default(),
                l: PieceLanes::default(),
            },
            pieces_changed: false,
            exc: inputs.excitation,
            mtu: inputs.mtu_length,
            t_out,
            events: opts.events,
            max_steps: opts.max_steps,
            floor: 0.0,
            knots: Vec::new(),
            t_end: f64::NAN,
            next_knot: 0,
            solver: Dopri5::<2>::with_atol(opts.rtol, opts.atol),
            track: Track { signs: Signs::default(), pending: None, landed: None, next_out: 1, sol: Solution::empty() },
            t: f64::NAN,
            y: initial,
            h_next: 0.0,
            in_knot_segment: false,
            tb: f64::NAN,
            ku: 0,
            kl: 0,
            seg: None,
            attempt: None,
            done: true,
            idle: false,
        };
        run.restart(job, muscle, t_out, storage, constants);
        run
    }

    /// This run starts `job` afresh, in place: what [`Run::new`] makes, with
    /// the storage of its knots reused (a run is large: a new one would be
    /// made aside and copied in), the solution's from `storage` and the
    /// muscle's lane constants from `constants` (`JobSource::constants`).
    fn restart(
        &mut self,
        job: usize,
        (m, inputs, initial, opts): &Job<'a, M>,
        t_out: &'a [f64],
        storage: [Vec<f64>; 2],
        constants: Option<&M::Lanes<1>>,
    ) {
        let (inputs, initial, opts) = (*inputs, *initial, *opts);
        let [mut activation, mut fiber_length] = storage;
        let n_out = t_out.len();
        for v in [&mut activation, &mut fiber_length] {
            v.clear();
            v.resize(n_out, f64::NAN);
        }
        let mut sol = Solution { activation, fiber_length, stats: Stats::default(), status: Ok(()) };
        match constants {
            Some(c) => self.alone.m = *c,
            None => self.alone.m.set(0, m),
        }
        let mut solver = Dopri5::<2>::with_atol(opts.rtol, opts.atol);
        solver.h_max = opts.h_max;
        solver.max_steps = opts.max_steps;
        solver.h_init = opts.h_init;
        self.knots.clear();
        let (mut t, mut t_end, mut done) = (f64::NAN, f64::NAN, true);
        // a fiber started below its floor starts at it (it would rest there
        // while shortening, and the same forces act on it: the floor is the
        // opensim2 muscle width, or opensim4's clamped l_min)
        let floor = m.fiber_floor();
        let initial = if floor > 0.0 && initial[1] < floor { [initial[0], floor] } else { initial };
        if n_out > 0 {
            let t_start = t_out[0];
            t_end = t_out[n_out - 1];
            sol.activation[0] = initial[0];
            sol.fiber_length[0] = initial[1];
            self.knots.extend(
                inputs
                    .excitation
                    .step_ends()
                    .iter()
                    .chain(inputs.mtu_length.step_ends().iter())
                    .copied()
                    .filter(|&t| t > t_start && t < t_end),
            );
            self.knots.sort_by(|a, b| a.partial_cmp(b).unwrap());
            self.knots.dedup();
            t = t_start;
            done = false;
        }
        self.job = job;
        self.pieces_changed = false;
        self.exc = inputs.excitation;
        self.mtu = inputs.mtu_length;
        self.t_out = t_out;
        self.events = opts.events;
        self.max_steps = opts.max_steps;
        self.floor = floor;
        self.t_end = t_end;
        self.next_knot = 0;
        self.solver = solver;
        self.track = Track { signs: Signs::default(), pending: None, landed: None, next_out: 1, sol };
        self.t = t;
        self.y = initial;
        self.h_next = 0.0;
        self.in_knot_segment = false;
        self.tb = f64::NAN;
        self.ku = 0;
        self.kl = 0;
        self.seg = None;
        self.attempt = None;
        self.done = done;
        self.idle = false;
    }

    /// Segment end `k`: `knots[k]`, then `t_end`.
    #[inline(always)]
    fn segment_end(&self, k: usize) -> Option<f64> {
        match self.knots.get(k) {
            Some(&t) => Some(t),
            None => (k == self.knots.len()).then_some(self.t_end),
        }
    }

    fn fail(&mut self, e: Dopri5Error<ThelenError>) {
        // the integrator's budget is what was left of the simulation's
        let e = match e {
            Dopri5Error::TooManySteps { t, .. } => Dopri5Error::TooManySteps {
                t,
                max_steps: self.max_steps,
            },
            e => e,
        };
        self.track.sol.status = Err(integration_error(e));
        self.finish();
    }

    fn finish(&mut self) {
        let (sol, solver) = (&mut self.track.sol, &self.solver);
        finish_stats(sol, solver);
        sol.stats.h_next = self.h_next;
        self.done = true;
    }

    /// Moves on to the next step attempt (`attempt`); false when the
    /// simulation has ended (`sol` complete, or its status an error).
    fn next_attempt(&mut self) -> bool {
        loop {
            if self.done {
                return false;
            }
            if self.seg.is_none() {
                let knot_segment_starts = !self.in_knot_segment;
                if knot_segment_starts {
                    // the next knot segment: its input pieces (the signs at its start below)
                    // the first knot after t: the knots are sorted and t only moves
                    // forward, so an index that moves forward finds it (O(1) per segment)
                    while self.segment_end(self.next_knot).is_some_and(|k| k <= self.t) {
                        self.next_knot += 1;
                    }
                    let Some(tb) = self.segment_end(self.next_knot) else {
                        self.finish();
                        return false;
                    };
                    self.tb = tb;
                    self.track.sol.stats.n_segments += 1;
                    self.ku = self.exc.piece_in(self.t, tb);
                    self.kl = self.mtu.piece_in(self.t, tb);
                    self.alone.u.set(0, &self.exc, self.ku);
                    self.alone.l.set(0, &self.mtu, self.kl);
                    self.pieces_changed = true;
                    self.in_knot_segment = true;
                }
                // f(t, y) for the integrator, and the signs at a knot segment's start: one evaluation
                let (f_start, g_start) = self.alone.rates(self.t, &self.y);
                if knot_segment_starts {
                    self.track.signs = Signs::of(&g_start);
                }
                self.track.pending = None;
                self.track.landed = None;
                // `max_steps` counts the attempts of the whole simulation
                let used = self.solver.stats.n_accepted + self.solver.stats.n_rejected;
                if used >= self.max_steps {
                    self.fail(Dopri5Error::TooManySteps {
                        t: self.t,
                        max_steps: self.max_steps,
                    });
                    return false;
                }
                self.solver.max_steps = self.max_steps - used;
                let (t, y, tb, h_next) = (self.t, self.y, self.tb, self.h_next);
                let alone = &self.alone;
                let mut f_start = Some(f_start);
                let begun = self.solver.begin_segment(
                    &mut |s: f64, yy: &[f64; 2]| match f_start.take() {
                        Some(f) if s == t && *yy == y => f,
                        _ => alone.rates(s, yy).0,
                    },
                    t,
                    y,
                    tb,
                    h_next,
                );
                match begun {
                    Ok(Begin::Segment(seg)) => self.seg = Some(seg),
                    Ok(Begin::Empty(end)) => {
                        self.segment_ended(end);
                        continue;
                    }
                    Err(e) => {
                        self.fail(e);
                        return false;
                    }
                }
            }
            match self.solver.propose(self.seg.as_mut().unwrap()) {
                Ok(at) => {
                    self.attempt = Some(at);
                    return true;
                }
                Err(e) => {
                    self.fail(e);
                    return false;
                }
            }
        }
    }

    /// After a segment of the integrator ended (at the knot, or at an event).
    fn segment_ended(&mut self, end: SegmentEnd<2>) {
        self.seg = None;
        self.t = end.t;
        self.y = end.y;
        self.h_next = end.h_next;
        if end.stopped {
            self.track.sol.stats.n_events += 1;
            if self.track.landed == Some(NSWITCH - 1) && self.floor > 0.0 {
                // the fiber has reached its floor: exactly there (the redone step may end a hair
                // above it, and a fiber left above it would shorten past it unseen)
                self.y[1] = self.floor;
            }
            if self.t < self.tb {
                return; // on in the same knot segment
            }
        }
        self.in_knot_segment = false;
    }

    /// Takes the stages of the attempt in flight; `g1` are the switching
    /// functions at its end (the last stage, FSAL).
    fn take(&mut self, st: Result<(&Step<2>, Verdict), Dopri5Error<ThelenError>>, g1: &[f64; NSWITCH], s1: Signs) {
        let at = self.attempt.take().unwrap();
        let seg = self.seg.as_mut().unwrap();
        let (alone, track) = (&self.alone, &mut self.track);
        let (t_out, events, floor) = (self.t_out, self.events, self.floor);
        let mut on_step = |st: &Step<2>| track.on_step(alone, t_out, events, floor, st, g1, s1);
        let concluded = self.solver.conclude_judged(seg, &at, st, &mut on_step);
        match concluded {
            Ok(None) => {}
            Ok(Some(end)) => self.segment_ended(end),
            Err(e) => {
                self.seg = None;
                self.fail(e)
            }
        }
    }
}

impl Track {
    /// An accepted step: events (a kink inside it stops the step there), outputs.
    fn on_step<M: Formulation>(
        &mut self,
        alone: &Alone<'_, M>,
        t_out: &[f64],
        events: bool,
        floor: f64,
        st: &Step<2>,
        g1: &[f64; NSWITCH],
        s1: Signs,
    ) -> Control {
        if events {
            let g_at = |s: f64, y: &[f64; 2]| alone.rates(s, y).1;
            let mut first: Option<(usize, f64, i8)> = None;
            // only where a switching function changed sign over the step (the common case: none did)
            let crossed = self.signs.crossed(s1);
            for k in (0..NSWITCH).filter(|_| crossed) {
                let s0 = self.signs.get(k);
                if s0 == 0
                    || self
                        .pending
                        .map(|(pk, pt, _)| pk == k && pt == st.t1)
                        .unwrap_or(false)
                {
                    continue;
                }
                if s1.get(k) == -s0 {
                    let phi = |tt: f64| s0 as f64 * g_at(tt, &st.dense(tt))[k] + SWITCH_TOL;
                    let phi0 = s0 as f64 * g_at(st.t0, &st.y0)[k] + SWITCH_TOL;
                    if !(phi0 > 0.0) {
                        continue; // already past the kink at the step's start
                    }
                    let phi1 = s0 as f64 * g1[k] + SWITCH_TOL;
                    let hi = locate(phi, st.t0, st.t1, phi0, phi1);
                    if first.map(|(_, ft, _)| hi < ft).unwrap_or(true) {
                        first = Some((k, hi, s0));
                    }
                }
            }
            if let Some((k, te, s0)) = first {
                if te < st.t1 && te > st.t0 {
                    self.pending = Some((k, te, s0));
                    return Control::StopAt(te);
                }
            }
            // accepted: update the signs that are defined at the step's end
            self.signs.update(s1);
            if let Some((k, te, s0)) = self.pending {
                if te == st.t1 {
                    self.signs.set(k, -s0); // on the kink: from here on, the new side
                    self.landed = Some(k);
                }
            }
        }
        // outputs in (t0, t1]
        let n_out = t_out.len();
        while self.next_out < n_out && t_out[self.next_out] <= st.t1 {
            let yo = st.dense(t_out[self.next_out]);
            self.sol.activation[self.next_out] = yo[0];
            self.sol.fiber_length[self.next_out] =
                if floor > 0.0 { yo[1].max(floor) } else { yo[1] };
            self.next_out += 1;
        }
        Control::Continue
    }
}

fn finish_stats(sol: &mut Solution, solver: &Dopri5<2>) {
    sol.stats.n_accepted = solver.stats.n_accepted;
    sol.stats.n_rejected = solver.stats.n_rejected;
    sol.stats.n_fev = solver.stats.n_fev;
}

fn integration_error(e: Dopri5Error<ThelenError>) -> ThelenError {
    let (t, reason, cause) = match e {
        Dopri5Error::StepSizeUnderflow { t, h } => (t, format!("step size underflow (h = {h:e} s)"), None),
        Dopri5Error::TooManySteps { t, max_steps } => {
            (t, format!("more than {max_steps} steps (raise max_steps or loosen rtol)"), None)
        }
        Dopri5Error::NonFiniteDerivative { t } => (t, "the state derivative is not finite".into(), None),
        Dopri5Error::Domain { t, error } => (t, format!("the state left the valid domain: {error}"), Some(Box::new(error))),
        other => (f64::NAN, format!("{other:?}"), None),
    };
    ThelenError::Integration { t, reason, cause }
}
