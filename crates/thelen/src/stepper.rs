//! Co-simulation: a set of muscles of one formulation advanced one step at
//! a time by a caller that owns the clock (a multibody engine, a controller,
//! a learning loop), as `thelen.Muscles` in Python.
//!
//! A step from `t` to `t + dt` is one simulation of every muscle (the
//! lockstep lanes of `simulate::simulate_from`, their events and domain
//! checks, the outputs by `batch::output_row`: the numbers of
//! `batch::simulate_some`) with the inputs the caller gives at `t`:
//! * the excitation held over the step (a zero-order hold, as a controller
//!   sampled at the step's start);
//! * the muscle-tendon length `mtu_length + mtu_speed (s - t)`: a linear
//!   ramp at the given speed (what an engine knows at `t`: its tendon length
//!   and lengthening speed).
//!
//! Each muscle's step size carries over from one step to the next
//! (`Options::h_init`, `Stats::h_next`), so a sequence of steps is the
//! simulation of the piecewise-linear inputs through the same knots, step
//! for step: the same numbers as `simulate::simulate` with linear and step
//! signals on those knots, up to the roundoff of `mtu_length + mtu_speed dt`
//! against the next knot's value.
//!
//! What a step needs per muscle and does not keep (its inputs' pieces, its
//! results until every muscle has succeeded, its lane's solution storage)
//! lives in buffers kept between steps, and each muscle's lane constants are
//! computed once (`simulate::JobSource::constants`): a step allocates
//! nothing and recomputes nothing of the muscles.
//!
//! A step is all or nothing: if any muscle fails, no state changes, the
//! failure (the muscle and why) is returned, and every later step is refused
//! until the state is set again.

use std::cell::RefCell;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::batch::{self, Cancel, Column};
use crate::error::ThelenError;
use crate::formulation::{Formulation, LaneKernel, MAX_OUTPUTS};
use crate::signal::{Kind, Signal};
use crate::simulate::{self, Inputs, JobSource, Options, Solution, Stats};

/// A failure of a step: the muscle at fault (None: the call itself) and why.
pub type StepError = (Option<usize>, ThelenError);

/// N muscles of formulation `M`, their states and the time.
#[derive(Clone)]
pub struct Muscles<M: Formulation> {
    muscles: Vec<M>,
    /// Each muscle's constants as one lane (`simulate::JobSource::constants`: computed once, not at every step).
    constants: Vec<M::Lanes<1>>,
    options: Vec<Options>,
    /// (activation, fiber length) of each muscle at `time`.
    state: Vec<[f64; 2]>,
    /// Each muscle's next step size (0: the automatic first step).
    h_next: Vec<f64>,
    time: f64,
    /// The failure that stopped the stepping, until the state is set again.
    failed: Option<(Option<usize>, ThelenError)>,
    /// Step on the calling thread alone (no thread pool).
    pub serial: bool,
    /// Buffers every step reuses (a step's scratch, no state).
    work: Work,
}

/// What a step fills in per muscle, kept between steps so that a step
/// allocates nothing: the inputs' pieces over the step, and the results
/// (taken as the new state only when every muscle succeeded).
#[derive(Clone, Debug, Default)]
struct Work {
    /// Each muscle's excitation `[u, 0, 0, 0]` and muscle-tendon length `[l, v, 0, 0]`.
    excitation: Vec<[[f64; 4]; 1]>,
    mtu_length: Vec<[[f64; 4]; 1]>,
    /// The state and next step size at the step's end.
    state: Vec<[f64; 2]>,
    h_next: Vec<f64>,
    /// The wanted quantities at the step's end, muscle by muscle (`out[i * Q + k]`).
    out: Vec<f64>,
    /// Storage of the lanes' solutions (`simulate::JobSource::storage`), on one thread.
    pool: Vec<[Vec<f64>; 2]>,
}

impl<M: Formulation> std::fmt::Debug for Muscles<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Muscles")
            .field("muscles", &self.muscles)
            .field("options", &self.options)
            .field("state", &self.state)
            .field("h_next", &self.h_next)
            .field("time", &self.time)
            .field("failed", &self.failed)
            .field("serial", &self.serial)
            .finish_non_exhaustive()
    }
}

impl<M: Formulation> Muscles<M> {
    /// Muscles at `time` in the states `state`, integrated with `options` (one per muscle).
    pub fn new(
        muscles: Vec<M>,
        options: Vec<Options>,
        state: Vec<[f64; 2]>,
        time: f64,
    ) -> Result<Self, StepError> {
        assert!(options.len() == muscles.len() && state.len() == muscles.len());
        let constants = muscles
            .iter()
            .map(|m| {
                let mut c = M::Lanes::<1>::default();
                c.set(0, m);
                c
            })
            .collect();
        let mut s = Muscles {
            h_next: vec![0.0; muscles.len()],
            muscles,
            constants,
            options,
            state: Vec::new(),
            time: 0.0,
            failed: None,
            serial: false,
            work: Work::default(),
        };
        s.set_state(state, time)?;
        Ok(s)
    }

    /// The number of muscles.
    pub fn len(&self) -> usize {
        self.muscles.len()
    }

    /// Whether there are no muscles.
    pub fn is_empty(&self) -> bool {
        self.muscles.is_empty()
    }

    /// The time of the states, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// (activation, fiber length) of each muscle.
    pub fn state(&self) -> &[[f64; 2]] {
        &self.state
    }

    /// Each muscle's next step size, s (0: chosen automatically).
    pub fn h_next(&self) -> &[f64] {
        &self.h_next
    }

    /// Set each muscle's next step size (to continue a copy exactly as the original would).
    pub fn set_h_next(&mut self, h: &[f64]) -> Result<(), StepError> {
        if h.len() != self.len() || !h.iter().all(|&x| x >= 0.0 && x.is_finite()) {
            let e = ThelenError::InvalidInput {
                field: "h_next",
                value: h.len() as f64,
                expected: "one finite step size >= 0 per muscle",
            };
            return Err((None, e));
        }
        self.h_next.copy_from_slice(h);
        Ok(())
    }

    /// The failure that stopped the stepping, if any.
    pub fn failure(&self) -> Option<&(Option<usize>, ThelenError)> {
        self.failed.as_ref()
    }

    /// New states at `time` (a fresh start: the step sizes are chosen anew,
    /// and a failure is forgotten). Each activation must be finite (in
    /// [0, 1] for opensim2), each fiber length finite and > 0.
    pub fn set_state(&mut self, state: Vec<[f64; 2]>, time: f64) -> Result<(), StepError> {
        if state.len() != self.muscles.len() {
            let e = ThelenError::InvalidInput {
                field: "state",
                value: state.len() as f64,
                expected: "one (activation, fiber_length) per muscle",
            };
            return Err((None, e));
        }
        if !time.is_finite() {
            return Err((
                None,
                ThelenError::InvalidInput {
                    field: "time",
                    value: time,
                    expected: "finite (s)",
                },
            ));
        }
        for (i, y) in state.iter().enumerate() {
            // the inputs are checked at each step; here a harmless unit of 1 m, still
            M::check_state(y[0], y[1], 1.0, None, 0.0).map_err(|e| (Some(i), e))?;
        }
        self.state = state;
        self.time = time;
        self.h_next.iter_mut().for_each(|h| *h = 0.0);
        self.failed = None;
        Ok(())
    }

    /// Advances every muscle from `time` to `time + dt` under the inputs at
    /// `time` (module docs), then writes quantity `wanted[k]` (indices into
    /// `batch::sim_outputs::<M>()`) of muscle `i` at the new time into
    /// `out[k][i]`. Returns the work done (summed over the muscles; `h_next`
    /// the smallest). On failure nothing changes but the failure, which is
    /// remembered (see [`Muscles::failure`]).
    pub fn step(
        &mut self,
        dt: f64,
        excitation: Column,
        mtu_length: Column,
        mtu_speed: Column,
        wanted: &[usize],
        out: &mut [&mut [f64]],
        cancel: &Cancel,
    ) -> Result<Stats, StepError>
    where
        M::Lanes<1>: Sync,
    {
        if let Some((i, e)) = &self.failed {
            let reason = format!(
                "a previous step failed ({e}); set the state (or reset) before stepping again"
            );
            return Err((
                *i,
                ThelenError::Integration {
                    t: self.time,
                    reason,
                    cause: None,
                },
            ));
        }
        let n = self.len();
        let t0 = self.time;
        let t1 = t0 + dt;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err((
                None,
                ThelenError::InvalidInput {
                    field: "dt",
                    value: dt,
                    expected: "finite and > 0 (s)",
                },
            ));
        }
        if !(t1 > t0 && t1.is_finite()) {
            return Err((
                None,
                ThelenError::InvalidInput {
                    field: "dt",
                    value: dt,
                    expected: "large enough to advance the time (s) in double precision",
                },
            ));
        }
        for (name, c) in [
            ("excitation", &excitation),
            ("mtu_length", &mtu_length),
            ("mtu_speed", &mtu_speed),
        ] {
            if !c.fits(n) {
                let e = ThelenError::InvalidInput {
                    field: name,
                    value: c.0.len() as f64,
                    expected: "one value, or one per muscle",
                };
                return Err((None, e));
            }
        }
        let nq = batch::sim_quantities::<M>();
        let q = wanted.len();
        assert!(
            out.len() == q && wanted.iter().all(|&q| q < nq) && out.iter().all(|o| o.len() == n)
        );
        // the inputs, checked where the step starts and where it ends
        let w = &mut self.work;
        w.excitation.resize(n, [[0.0; 4]]);
        w.mtu_length.resize(n, [[0.0; 4]]);
        for i in 0..n {
            let (u, l, v) = (excitation.at(i), mtu_length.at(i), mtu_speed.at(i));
            let [a, lm] = self.state[i];
            M::check_state(a, lm, l, Some(u), v).map_err(|e| (Some(i), e))?;
            let l1 = l + v * dt;
            if !(l1 > 0.0 && l1.is_finite()) {
                let expected = "> 0 m at the step's end too (mtu_length + mtu_speed dt)";
                return Err((
                    Some(i),
                    ThelenError::InvalidInput {
                        field: "mtu_length",
                        value: l1,
                        expected,
                    },
                ));
            }
            w.excitation[i] = [[u, 0.0, 0.0, 0.0]];
            w.mtu_length[i] = [[l, v, 0.0, 0.0]];
        }
        w.state.resize(n, [0.0; 2]);
        w.h_next.resize(n, 0.0);
        w.out.resize(n * q, 0.0);
        let times = [t0, t1];
        let light = batch::light_outputs::<M>(wanted); // (the states always are)
        let slots = Slots {
            state: w.state.as_mut_ptr(),
            h_next: w.h_next.as_mut_ptr(),
            out: w.out.as_mut_ptr(),
        };
        let next = AtomicUsize::new(0);
        let step = StepJobs {
            muscles: &self.muscles,
            constants: &self.constants,
            options: &self.options,
            state: &self.state,
            h_next: &self.h_next,
            excitation: &w.excitation,
            mtu_length: &w.mtu_length,
            times: &times,
            next: &next,
        };
        // each thread integrates its own lanes, drawing the muscles from one counter (as
        // `batch::simulate_some`), and its solutions' storage goes round in `pool`
        let threads = if self.serial {
            1
        } else {
            batch::lane_threads(n)
        };
        let run_thread =
            |pool: Vec<[Vec<f64>; 2]>| -> (Stats, Option<StepError>, Vec<[Vec<f64>; 2]>) {
                let pool = RefCell::new(pool);
                // one thread alone counts the muscles itself (no atomic increment per muscle)
                let mut source = Draw {
                    jobs: step,
                    pool: &pool,
                    alone: (threads == 1).then_some(0),
                };
                let mut total = Stats {
                    h_next: f64::INFINITY,
                    ..Stats::default()
                };
                let mut first: Option<StepError> = None;
                simulate::simulate_from(&mut source, &times, cancel, |i, sol| {
                    let r = step.conclude(i, &sol, light, wanted, slots, &mut total);
                    pool.borrow_mut().push([sol.activation, sol.fiber_length]);
                    if let Err(e) = r {
                        if first.as_ref().is_none_or(|f| f.0 > Some(i)) {
                            first = Some((Some(i), e));
                        }
                    }
                });
                (total, first, pool.into_inner())
            };
        let parts: Vec<(Stats, Option<StepError>, _)> = match threads {
            1 => vec![run_thread(std::mem::take(&mut w.pool))],
            k => (0..k)
                .into_par_iter()
                .map(|_| run_thread(Vec::new()))
                .collect(),
        };
        let mut total = Stats {
            h_next: f64::INFINITY,
            ..Stats::default()
        };
        let mut first: Option<StepError> = None;
        for (st, f, pool) in parts {
            if threads == 1 {
                w.pool = pool;
            }
            total.add(&st);
            if let Some(f) = f {
                if first.as_ref().is_none_or(|g| g.0 > f.0) {
                    first = Some(f);
                }
            }
        }
        if let Some((i, e)) = first {
            if e != ThelenError::Interrupted {
                self.failed = Some((i, e.clone()));
            }
            return Err((i, e));
        }
        std::mem::swap(&mut self.state, &mut w.state);
        std::mem::swap(&mut self.h_next, &mut w.h_next);
        for (k, o) in out.iter_mut().enumerate() {
            for i in 0..n {
                o[i] = w.out[i * q + k];
            }
        }
        self.time = t1;
        Ok(total)
    }
}

/// Where a step writes muscle `i`'s results (each muscle by one thread only).
#[derive(Clone, Copy)]
struct Slots {
    state: *mut [f64; 2],
    h_next: *mut f64,
    out: *mut f64,
}
// SAFETY: every muscle's slots are written by the one thread that drew it.
unsafe impl Send for Slots {}
unsafe impl Sync for Slots {}

/// One step of every muscle, as the lockstep lanes draw them (from one
/// counter, shared by the threads): muscle `i` from its state over the
/// step's two times, under its inputs' pieces.
#[derive(Clone, Copy)]
struct StepJobs<'s, M: Formulation> {
    muscles: &'s [M],
    constants: &'s [M::Lanes<1>],
    options: &'s [Options],
    state: &'s [[f64; 2]],
    h_next: &'s [f64],
    excitation: &'s [[[f64; 4]; 1]],
    mtu_length: &'s [[[f64; 4]; 1]],
    times: &'s [f64; 2],
    next: &'s AtomicUsize,
}

impl<'s, M: Formulation> StepJobs<'s, M> {
    fn inputs(&self, i: usize) -> Inputs<'s> {
        let l = &self.mtu_length[i];
        Inputs {
            excitation: Signal::constant(&self.excitation[i]),
            mtu_length: Signal {
                kind: Kind::Continuous,
                times: self.times,
                coef: l,
                initial: l[0][0],
            },
        }
    }

    /// Muscle `i`'s solution over the step: its state, next step size and
    /// wanted quantities at the step's end into `slots`, its work into
    /// `total`; the error where it failed (as `batch::simulate_some` reports it).
    fn conclude(
        &self,
        i: usize,
        sol: &Solution,
        light: bool,
        wanted: &[usize],
        slots: Slots,
        total: &mut Stats,
    ) -> Result<(), ThelenError> {
        let (m, inputs) = (&self.muscles[i], self.inputs(i));
        let t = self.times[1];
        let (u, _) = inputs.excitation.at_sorted(t, &mut 0);
        let (lmt, vmt) = inputs.mtu_length.at_sorted(t, &mut 0);
        let mut vals = [0.0; MAX_OUTPUTS + batch::SIM_STATES_AND_INPUTS.len()];
        let failure = batch::output_row(
            m,
            light,
            t,
            [sol.activation[1], sol.fiber_length[1]],
            [u, lmt, vmt],
            false,
            &mut vals,
        );
        // a result outside the domain is earlier than an integration failure (the states are NaN after that)
        if let Some(e) = failure {
            return Err(e);
        }
        sol.status.clone()?;
        total.add(&sol.stats);
        let q = wanted.len();
        // SAFETY: muscle i's slots (i < n, the buffers' lengths n and n * q), written by this thread only.
        unsafe {
            *slots.state.add(i) = [vals[0], vals[1]];
            *slots.h_next.add(i) = sol.stats.h_next;
            for (k, &w) in wanted.iter().enumerate() {
                *slots.out.add(i * q + k) = vals[w];
            }
        }
        Ok(())
    }
}

/// One thread's draw of a step's muscles, with the storage its emitted solutions gave back.
struct Draw<'s, 'p, M: Formulation> {
    jobs: StepJobs<'s, M>,
    pool: &'p RefCell<Vec<[Vec<f64>; 2]>>,
    /// The next muscle when this thread draws alone (`jobs.next` unused), else None.
    alone: Option<usize>,
}

impl<'s, M: Formulation> JobSource<'s, M> for Draw<'s, '_, M> {
    fn len(&self) -> usize {
        self.jobs.muscles.len()
    }
    fn next(&mut self) -> Option<(usize, Result<simulate::Job<'s, M>, ThelenError>)> {
        let i = self.skip()?;
        let j = &self.jobs;
        let options = Options {
            h_init: j.h_next[i],
            ..j.options[i]
        };
        Some((i, Ok((j.muscles[i], j.inputs(i), j.state[i], options))))
    }
    fn skip(&mut self) -> Option<usize> {
        let i = match &mut self.alone {
            Some(k) => {
                *k += 1;
                *k - 1
            }
            None => self.jobs.next.fetch_add(1, Ordering::Relaxed),
        };
        (i < self.jobs.muscles.len()).then_some(i)
    }
    fn storage(&mut self) -> [Vec<f64>; 2] {
        self.pool.borrow_mut().pop().unwrap_or_default()
    }
    fn constants(&self, i: usize) -> Option<&M::Lanes<1>> {
        Some(&self.jobs.constants[i])
    }
}
