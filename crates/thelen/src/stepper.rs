//! Co-simulation: a set of muscles of one formulation advanced one step at
//! a time by a caller that owns the clock (a multibody engine, a controller,
//! a learning loop), as `thelen.Muscles` in Python.
//!
//! A step from `t` to `t + dt` is one simulation of every muscle
//! (`batch::simulate_some`, the lockstep lanes, its events and domain
//! checks) with the inputs the caller gives at `t`:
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
//! A step is all or nothing: if any muscle fails, no state changes, the
//! failure (the muscle and why) is returned, and every later step is refused
//! until the state is set again.

use crate::batch::{self, Cancel, Column, Job};
use crate::error::ThelenError;
use crate::formulation::Formulation;
use crate::signal::{Kind, Signal};
use crate::simulate::{Inputs, Options, Stats};

/// A failure of a step: the muscle at fault (None: the call itself) and why.
pub type StepError = (Option<usize>, ThelenError);

/// N muscles of formulation `M`, their states and the time.
#[derive(Clone, Debug)]
pub struct Muscles<M: Formulation> {
    muscles: Vec<M>,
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
}

impl<M: Formulation> Muscles<M> {
    /// Muscles at `time` in the states `state`, integrated with `options` (one per muscle).
    pub fn new(muscles: Vec<M>, options: Vec<Options>, state: Vec<[f64; 2]>, time: f64) -> Result<Self, StepError> {
        assert!(options.len() == muscles.len() && state.len() == muscles.len());
        let mut s = Muscles { h_next: vec![0.0; muscles.len()], muscles, options, state: Vec::new(), time: 0.0, failed: None, serial: false };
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
            let e = ThelenError::InvalidInput { field: "h_next", value: h.len() as f64, expected: "one finite step size >= 0 per muscle" };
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
            let e = ThelenError::InvalidInput { field: "state", value: state.len() as f64, expected: "one (activation, fiber_length) per muscle" };
            return Err((None, e));
        }
        if !time.is_finite() {
            return Err((None, ThelenError::InvalidInput { field: "time", value: time, expected: "finite (s)" }));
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
    ) -> Result<Stats, StepError> {
        if let Some((i, e)) = &self.failed {
            let reason = format!("a previous step failed ({e}); set the state (or reset) before stepping again");
            return Err((*i, ThelenError::Integration { t: self.time, reason, cause: None }));
        }
        let n = self.len();
        let t0 = self.time;
        let t1 = t0 + dt;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err((None, ThelenError::InvalidInput { field: "dt", value: dt, expected: "finite and > 0 (s)" }));
        }
        if !(t1 > t0 && t1.is_finite()) {
            return Err((None, ThelenError::InvalidInput { field: "dt", value: dt, expected: "large enough to advance the time (s) in double precision" }));
        }
        for (name, c) in [("excitation", &excitation), ("mtu_length", &mtu_length), ("mtu_speed", &mtu_speed)] {
            if !c.fits(n) {
                let e = ThelenError::InvalidInput { field: name, value: c.0.len() as f64, expected: "one value, or one per muscle" };
                return Err((None, e));
            }
        }
        let nq = batch::sim_quantities::<M>();
        assert!(out.len() == wanted.len() && wanted.iter().all(|&q| q < nq) && out.iter().all(|o| o.len() == n));
        // the inputs, checked where the step starts and where it ends
        let mut exc = Vec::with_capacity(n);
        let mut mtu = Vec::with_capacity(n);
        for i in 0..n {
            let (u, l, v) = (excitation.at(i), mtu_length.at(i), mtu_speed.at(i));
            let [a, lm] = self.state[i];
            M::check_state(a, lm, l, Some(u), v).map_err(|e| (Some(i), e))?;
            let l1 = l + v * dt;
            if !(l1 > 0.0 && l1.is_finite()) {
                let expected = "> 0 m at the step's end too (mtu_length + mtu_speed dt)";
                return Err((Some(i), ThelenError::InvalidInput { field: "mtu_length", value: l1, expected }));
            }
            exc.push([[u, 0.0, 0.0, 0.0]]);
            mtu.push([[l, v, 0.0, 0.0]]);
        }
        let times = [t0, t1];
        let jobs: Vec<Job<M>> = (0..n)
            .map(|i| Job {
                muscle: self.muscles[i],
                inputs: Inputs {
                    excitation: Signal::constant(&exc[i]),
                    mtu_length: Signal { kind: Kind::Continuous, times: &times, coef: &mtu[i], initial: mtu[i][0][0] },
                },
                initial: self.state[i],
                options: Options { h_init: self.h_next[i], ..self.options[i] },
            })
            .collect();
        // the states (always), then what was asked for, at the step's end
        let all: Vec<usize> = [0, 1].iter().chain(wanted.iter()).copied().collect();
        let mut bufs: Vec<Vec<f64>> = all.iter().map(|_| vec![0.0; 2 * n]).collect();
        let mut views: Vec<&mut [f64]> = bufs.iter_mut().map(|b| &mut b[..]).collect();
        let results = batch::simulate_some_from(&jobs, &times, 1, &all, &mut views, cancel, self.serial);
        if let Some((i, (_, Err(e)))) = results.iter().enumerate().find(|(_, r)| r.1.is_err()) {
            if *e != ThelenError::Interrupted {
                self.failed = Some((Some(i), e.clone()));
            }
            return Err((Some(i), e.clone()));
        }
        let mut total = Stats { h_next: f64::INFINITY, ..Stats::default() };
        for (i, (st, _)) in results.iter().enumerate() {
            self.state[i] = [bufs[0][2 * i + 1], bufs[1][2 * i + 1]];
            self.h_next[i] = st.h_next;
            total.n_accepted += st.n_accepted;
            total.n_rejected += st.n_rejected;
            total.n_fev += st.n_fev;
            total.n_events += st.n_events;
            total.n_segments += st.n_segments;
            total.h_next = total.h_next.min(st.h_next);
        }
        for (k, o) in out.iter_mut().enumerate() {
            for i in 0..n {
                o[i] = bufs[k + 2][2 * i + 1];
            }
        }
        self.time = t1;
        Ok(total)
    }
}
