//! Explicit Runge–Kutta integrator of Dormand & Prince, order 5(4), with
//! dense output.
//!
//! # Method
//!
//! * Tableau: J. R. Dormand and P. J. Prince, "A family of embedded
//!   Runge–Kutta formulae", J. Comput. Appl. Math. 6 (1980) 19–26, the
//!   method RK5(4)7M, as tabulated in E. Hairer, S. P. Nørsett and G. Wanner,
//!   *Solving Ordinary Differential Equations I*, 2nd ed., Springer 1993,
//!   sec. II.5, Table 5.2. Seven stages; the last stage is evaluated at the
//!   new solution (`a_7j = b_j`, `c_7 = 1`), so it is reused as the first
//!   stage of the next step ("first same as last", FSAL): six new
//!   evaluations of the right-hand side per step.
//! * Error estimate: difference between the 5th-order solution `y1` (which is
//!   propagated, "local extrapolation") and the embedded 4th-order solution,
//!   measured in Hairer's norm (op. cit. eq. II.4.11):
//!   `err = sqrt(mean((e_i / (atol_i + rtol * max(|y0_i|, |y1_i|)))^2))`.
//!   A step is accepted when `err <= 1`.
//! * Step-size control: the PI ("Lund-stabilised") controller of Hairer et
//!   al., sec. IV.2 (eq. IV.2.43c) as used in their code DOPRI5:
//!   `h_new = h * clamp(safety * err^-(1/5 - 0.75 beta) * err_old^beta,
//!   fac_min, fac_max)`, with `beta = 0.04`, `safety = 0.9`,
//!   `fac_min = 0.2`, `fac_max = 10`; after a rejected step the step is not
//!   allowed to grow.
//! * Initial step: Hairer et al., sec. II.4, "Starting Step Size"
//!   (the algorithm of their routine `HINIT`), see [`Dopri5::initial_step`].
//! * Dense output: the continuous extension of order 4 due to
//!   L. F. Shampine, "Some practical Runge–Kutta formulas",
//!   Math. Comp. 46 (1986) 135–150, with the coefficients `d_i` given in
//!   Hairer et al., sec. II.6 (used by their `CONTD5`), see [`Step::dense`].
//!
//! All constants are exact rationals written out below; the test suite
//! (`tests/dopri5.rs`) re-derives every one of them from an independent
//! rational copy and checks the order conditions in exact arithmetic.
//!
//! # Use
//!
//! The integrator works on `[f64; N]` states (const generic `N`, no heap
//! allocation). A caller integrates a piecewise-smooth problem segment by
//! segment with [`Dopri5::integrate_segment`]: each segment ends exactly at
//! its `t_end`, every accepted step is handed to a callback as a [`Step`]
//! (with dense output), and the callback may ask for the step to be redone
//! shortened to an earlier time ([`Control::StopAt`]) to land exactly on an
//! event. [`Dopri5::step`] takes one raw step of a given size (fixed-step
//! use, tests).
//!
//! The right-hand side is any `FnMut(f64, &[f64; N]) -> Result<[f64; N], E>`;
//! returning `Err(e)` means "the state left the valid domain". A trial step
//! whose stages leave the domain (or give a non-finite derivative) is
//! rejected and retried five times shorter, since a smaller step may stay
//! inside; only when that would underflow the step size does the
//! integration stop, with [`Dopri5Error::Domain`] (or
//! [`Dopri5Error::NonFiniteDerivative`]).

// NaN-safe comparisons `!(x > y)` are intended; index loops over `0..N`
// mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use core::fmt;

mod control;
mod lanes;
mod step;
pub mod tableau;
pub use control::{verdict, Attempt, Verdict};
pub use lanes::{step_lanes, verdict_lanes, LaneEnds, LaneRhs};
pub use step::{error_norm, Step};

use tableau::{A, C, E};

/// Counters, accumulated over all calls on one [`Dopri5`] until reset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Steps that passed the error test and were kept (handed to the
    /// callback, which returned [`Control::Continue`], or which ended
    /// exactly at a requested stop time).
    pub n_accepted: u64,
    /// Steps that failed the error test (`err > 1`).
    pub n_rejected: u64,
    /// Evaluations of the right-hand side (including the one of the
    /// initial-step heuristic and those of steps discarded by
    /// [`Control::StopAt`]).
    pub n_fev: u64,
}

/// What the step callback of [`Dopri5::integrate_segment`] wants next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Control {
    /// Keep the step and go on.
    Continue,
    /// Discard this step, integrate from its start to exactly `t_stop`
    /// (with `step.t0 <= t_stop <= step.t1`) and end the segment there.
    /// The shortened step is offered to the callback again (which may
    /// again return `StopAt` with an even earlier time). `t_stop == step.t1`
    /// keeps the step and ends the segment; `t_stop == step.t0` ends the
    /// segment at `t0` without a step.
    StopAt(f64),
}

/// Why an integration stopped early. The run-time failures carry the time
/// `t` at which they happened; the state at the last accepted step was
/// handed to the step callback. No failure panics or loops forever.
#[derive(Clone, Debug, PartialEq)]
pub enum Dopri5Error<E> {
    /// The controller asked for `h < 16 eps |t|`: the solution is not
    /// resolvable in double precision (singularity, or stiffness with a
    /// tolerance too tight).
    StepSizeUnderflow { t: f64, h: f64 },
    /// More than `max_steps` step attempts (accepted + rejected) in one
    /// call; `t` is the time reached.
    TooManySteps { t: f64, max_steps: u64 },
    /// The right-hand side returned a NaN or infinite component when
    /// evaluated at time `t`.
    NonFiniteDerivative { t: f64 },
    /// The right-hand side reported that the state left its valid domain,
    /// when evaluated at time `t` (a stage of a step starting at the last
    /// accepted time, so `t` may lie inside a trial step).
    Domain { t: f64, error: E },
    /// An argument or option is invalid (non-finite, negative tolerance,
    /// `t_end < t0`, ...).
    InvalidInput { reason: &'static str },
    /// The callback returned [`Control::StopAt`] with a time outside
    /// `[t0, t1]` of the step.
    InvalidStop { t0: f64, t1: f64, t_stop: f64 },
}

impl<E: fmt::Debug> fmt::Display for Dopri5Error<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dopri5Error::StepSizeUnderflow { t, h } => {
                write!(f, "step size underflow at t = {t:e} (h = {h:e})")
            }
            Dopri5Error::TooManySteps { t, max_steps } => {
                write!(f, "more than {max_steps} steps, stopped at t = {t:e}")
            }
            Dopri5Error::NonFiniteDerivative { t } => {
                write!(f, "non-finite derivative at t = {t:e}")
            }
            Dopri5Error::Domain { t, error } => {
                write!(f, "state left the valid domain at t = {t:e}: {error:?}")
            }
            Dopri5Error::InvalidInput { reason } => write!(f, "invalid input: {reason}"),
            Dopri5Error::InvalidStop { t0, t1, t_stop } => {
                write!(f, "StopAt({t_stop:e}) outside the step [{t0:e}, {t1:e}]")
            }
        }
    }
}

impl<E: fmt::Debug> std::error::Error for Dopri5Error<E> {}

/// How a segment integrated by [`Dopri5::integrate_segment`] ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentEnd<const N: usize> {
    /// Final time: `t_end` exactly, or the `t_stop` of a [`Control::StopAt`]
    /// exactly.
    pub t: f64,
    /// State at `t`.
    pub y: [f64; N],
    /// Step size proposed for continuing (pass it as `h_guess` of the next
    /// segment). If the last step was shortened to hit `t` this is the
    /// larger of the controller's proposal after it and the step size the
    /// controller had proposed before the shortening. For an empty segment
    /// (`t_end == t0`) it is `h_guess` if positive, else `h_init` (possibly
    /// `0`, meaning "choose automatically").
    pub h_next: f64,
    /// `true` if the segment ended because of [`Control::StopAt`].
    pub stopped: bool,
}

/// Dormand–Prince 5(4) solver: options and counters.
///
/// Fields are public options; [`Dopri5::new`] sets Hairer's defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct Dopri5<const N: usize> {
    /// Relative tolerance (`>= 0`).
    pub rtol: f64,
    /// Absolute tolerance per component (`>= 0`).
    pub atol: [f64; N],
    /// Largest step size allowed (default `f64::INFINITY`); a last step
    /// stretched onto the segment end may exceed it by at most 1%.
    pub h_max: f64,
    /// Initial step size used when the caller passes `h_guess <= 0`;
    /// `0` (default) selects it automatically ([`Dopri5::initial_step`]).
    pub h_init: f64,
    /// Maximum number of step attempts per call of `integrate_segment`
    /// (default 100 000).
    pub max_steps: u64,
    /// Safety factor of the controller (default 0.9).
    pub safety: f64,
    /// Smallest step-size ratio `h_new / h` (default 0.2).
    pub fac_min: f64,
    /// Largest step-size ratio `h_new / h` (default 10).
    pub fac_max: f64,
    /// PI-controller exponent `beta` (default 0.04, as in DOPRI5; 0 gives
    /// the classical controller `err^(-1/5)`).
    pub beta: f64,
    /// Counters.
    pub stats: Stats,
}

impl<const N: usize> Dopri5<N> {
    /// Solver with relative tolerance `rtol`, the same absolute tolerance
    /// `atol` for every component, and default options.
    pub fn new(rtol: f64, atol: f64) -> Self {
        Self::with_atol(rtol, [atol; N])
    }

    /// Solver with a per-component absolute tolerance.
    pub fn with_atol(rtol: f64, atol: [f64; N]) -> Self {
        Dopri5 {
            rtol,
            atol,
            h_max: f64::INFINITY,
            h_init: 0.0,
            max_steps: 100_000,
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 10.0,
            beta: 0.04,
            stats: Stats::default(),
        }
    }

    fn check_options<Er>(&self) -> Result<(), Dopri5Error<Er>> {
        let bad = |reason| Err(Dopri5Error::InvalidInput { reason });
        if !(self.rtol >= 0.0 && self.rtol.is_finite()) {
            return bad("rtol must be finite and >= 0");
        }
        if !self.atol.iter().all(|a| *a >= 0.0 && a.is_finite()) {
            return bad("atol must be finite and >= 0");
        }
        if !(self.h_max > 0.0) {
            return bad("h_max must be > 0");
        }
        if !(self.h_init >= 0.0 && self.h_init.is_finite()) {
            return bad("h_init must be finite and >= 0");
        }
        if !(self.safety > 0.0 && self.safety <= 1.0) {
            return bad("safety must be in (0, 1]");
        }
        if !(self.fac_min > 0.0 && self.fac_min <= 1.0 && self.fac_max >= 1.0) {
            return bad("need 0 < fac_min <= 1 <= fac_max");
        }
        if !(self.beta >= 0.0 && self.beta <= 0.2) {
            return bad("beta must be in [0, 0.2]");
        }
        Ok(())
    }

    /// Evaluates `f`, counts it, and maps domain errors / non-finite values.
    fn eval<F, Er>(&mut self, f: &mut F, t: f64, y: &[f64; N]) -> Result<[f64; N], Dopri5Error<Er>>
    where
        F: FnMut(f64, &[f64; N]) -> Result<[f64; N], Er>,
    {
        self.stats.n_fev += 1;
        match f(t, y) {
            Ok(d) => {
                if d.iter().all(|v| v.is_finite()) {
                    Ok(d)
                } else {
                    Err(Dopri5Error::NonFiniteDerivative { t })
                }
            }
            Err(error) => Err(Dopri5Error::Domain { t, error }),
        }
    }

    /// One Dormand–Prince step of size `t1 - t0` from `(t0, y0)`, given
    /// `f0 = f(t0, y0)` (FSAL: pass `prev.f1()`). Six evaluations of `f`.
    ///
    /// `t1` is stored in the returned [`Step`] as given, so a caller can
    /// land exactly on a prescribed time. No error control is done here;
    /// use [`Step::error_norm`]. This is also the fixed-step interface.
    pub fn step<F, Er>(
        &mut self,
        f: &mut F,
        t0: f64,
        y0: &[f64; N],
        f0: &[f64; N],
        t1: f64,
    ) -> Result<Step<N>, Dopri5Error<Er>>
    where
        F: FnMut(f64, &[f64; N]) -> Result<[f64; N], Er>,
    {
        let h = t1 - t0;
        let mut k = [[0.0; N]; 7];
        k[0] = *f0;
        let mut yi = [0.0; N];
        for s in 1..7 {
            for n in 0..N {
                let mut acc = 0.0;
                for j in 0..s {
                    acc += A[s][j] * k[j][n];
                }
                yi[n] = y0[n] + h * acc;
            }
            // The last stage is evaluated exactly at t1 (c_6 = c_7 = 1).
            let ts = if s >= 5 { t1 } else { t0 + C[s] * h };
            k[s] = self.eval(f, ts, &yi)?;
        }
        // Stage 7 was evaluated at Y_7 = y0 + h Σ a_7j k_j = y1 (FSAL).
        let y1 = yi;
        let mut err = [0.0; N];
        for n in 0..N {
            let mut acc = 0.0;
            for j in 0..7 {
                acc += E[j] * k[j][n];
            }
            err[n] = h * acc;
        }
        Ok(Step {
            t0,
            t1,
            h,
            y0: *y0,
            y1,
            k,
            err,
        })
    }

    /// Hairer's automatic initial step size (Hairer et al., sec. II.4,
    /// "Starting Step Size"; routine `HINIT` of DOPRI5), for order `p = 5`:
    ///
    /// 1. `d0 = ||y0||`, `d1 = ||f0||` in the norm with weights
    ///    `sk_i = atol_i + rtol |y0_i|`;
    /// 2. `h0 = 0.01 d0/d1` (or `1e-6` if `d0` or `d1 < 1e-5`);
    /// 3. explicit Euler step `y1 = y0 + h0 f0`, `f1 = f(t0 + h0, y1)`;
    /// 4. `d2 = ||f1 - f0|| / h0`;
    /// 5. `h1 = (0.01 / max(d1, d2))^(1/5)` (or `max(1e-6, 1e-3 h0)` if
    ///    `max(d1, d2) <= 1e-15`);
    /// 6. `h = min(100 h0, h1, h_max)`.
    ///
    /// One evaluation of `f`. (Hairer's `HINIT` compares the squared norms
    /// with `1e-10`, i.e. the norms with `1e-5`, which is what is done here.)
    pub fn initial_step<F, Er>(
        &mut self,
        f: &mut F,
        t0: f64,
        y0: &[f64; N],
        f0: &[f64; N],
    ) -> Result<f64, Dopri5Error<Er>>
    where
        F: FnMut(f64, &[f64; N]) -> Result<[f64; N], Er>,
    {
        self.initial_step_capped(f, t0, y0, f0, self.h_max)
    }

    /// [`Dopri5::initial_step`] with the Euler probe step also limited to
    /// `h_cap` (used to keep the probe inside the segment).
    fn initial_step_capped<F, Er>(
        &mut self,
        f: &mut F,
        t0: f64,
        y0: &[f64; N],
        f0: &[f64; N],
        h_cap: f64,
    ) -> Result<f64, Dopri5Error<Er>>
    where
        F: FnMut(f64, &[f64; N]) -> Result<[f64; N], Er>,
    {
        let (rtol, atol) = (self.rtol, self.atol);
        let rms = |v: &dyn Fn(usize) -> f64| -> f64 {
            if N == 0 {
                return 0.0;
            }
            let mut s = 0.0;
            for i in 0..N {
                let sk = atol[i] + rtol * y0[i].abs();
                let x = v(i);
                if x != 0.0 {
                    let r = x / sk;
                    s += r * r;
                }
            }
            (s / N as f64).sqrt()
        };
        let d0 = rms(&|i| y0[i]);
        let d1 = rms(&|i| f0[i]);
        let mut h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        if !h0.is_finite() {
            h0 = 1e-6;
        }
        h0 = h0.min(self.h_max).min(h_cap);
        let mut ye = [0.0; N];
        for i in 0..N {
            ye[i] = y0[i] + h0 * f0[i];
        }
        let f1 = self.eval(f, t0 + h0, &ye)?;
        let d2 = rms(&|i| f1[i] - f0[i]) / h0;
        let dm = d1.max(d2);
        let h1 = if dm <= 1e-15 {
            (1e-6f64).max(h0 * 1e-3)
        } else {
            (0.01 / dm).powf(0.2)
        };
        Ok((100.0 * h0).min(h1).min(self.h_max))
    }

    /// Integrates `y' = f(t, y)` from `(t0, y0)` to exactly `t_end`
    /// (`t_end >= t0`) with adaptive steps.
    ///
    /// * `h_guess > 0` is the first step size tried (e.g. the `h_next` of
    ///   the previous segment); otherwise `self.h_init`, and if that is `0`
    ///   the automatic choice [`Dopri5::initial_step`].
    /// * Each accepted step is passed to `on_step`, in order; its
    ///   [`Step::dense`] is valid on `[step.t0, step.t1]`. Returning
    ///   [`Control::StopAt`] ends the segment exactly at an earlier time.
    /// * The last step is shortened so that it ends at `t_end` bit for bit.
    ///   If the remainder is at most 1% more than the proposed step, the
    ///   step is stretched to `t_end` instead (as in DOPRI5), so no
    ///   microscopic last step is taken; such a stretched step may exceed
    ///   `h_max` by at most 1%.
    /// * The PI controller is restarted at each call (each segment is a
    ///   fresh start after a possible discontinuity of `f`); only `h_guess`
    ///   carries over.
    ///
    /// Costs 6 evaluations per step attempt, plus 1 for `f(t0, y0)`, plus 1
    /// for the automatic initial step.
    pub fn integrate_segment<F, Er, CB>(
        &mut self,
        mut f: F,
        t0: f64,
        y0: [f64; N],
        t_end: f64,
        h_guess: f64,
        mut on_step: CB,
    ) -> Result<SegmentEnd<N>, Dopri5Error<Er>>
    where
        F: FnMut(f64, &[f64; N]) -> Result<[f64; N], Er>,
        CB: FnMut(&Step<N>) -> Control,
    {
        let mut seg = match self.begin_segment(&mut f, t0, y0, t_end, h_guess)? {
            Begin::Segment(seg) => seg,
            Begin::Empty(end) => return Ok(end),
        };
        loop {
            let at = self.propose(&mut seg)?;
            let end = match self.step(&mut f, at.t0, &seg.y, &seg.f0, at.t1) {
                Ok(st) => self.conclude(&mut seg, &at, Ok(&st), &mut on_step)?,
                Err(e) => self.conclude(&mut seg, &at, Err(e), &mut on_step)?,
            };
            if let Some(end) = end {
                return Ok(end);
            }
        }
    }

    /// The start of [`Dopri5::integrate_segment`]: checks, `f(t0, y0)` and
    /// the first step size (the automatic choice costs one more evaluation).
    pub fn begin_segment<F, Er>(
        &mut self,
        f: &mut F,
        t0: f64,
        y0: [f64; N],
        t_end: f64,
        h_guess: f64,
    ) -> Result<Begin<N>, Dopri5Error<Er>>
    where
        F: FnMut(f64, &[f64; N]) -> Result<[f64; N], Er>,
    {
        self.check_options()?;
        if !t0.is_finite() || !t_end.is_finite() {
            return Err(Dopri5Error::InvalidInput {
                reason: "t0 and t_end must be finite",
            });
        }
        if !(t_end >= t0) {
            return Err(Dopri5Error::InvalidInput {
                reason: "t_end must be >= t0",
            });
        }
        if !y0.iter().all(|v| v.is_finite()) {
            return Err(Dopri5Error::InvalidInput {
                reason: "y0 must be finite",
            });
        }
        if h_guess.is_nan() {
            return Err(Dopri5Error::InvalidInput {
                reason: "h_guess is NaN",
            });
        }
        if t_end == t0 {
            let h_next = if h_guess > 0.0 {
                h_guess.min(self.h_max)
            } else {
                self.h_init
            };
            return Ok(Begin::Empty(SegmentEnd {
                t: t0,
                y: y0,
                h_next,
                stopped: false,
            }));
        }

        let f0 = self.eval(f, t0, &y0)?;
        let mut h = if h_guess > 0.0 {
            h_guess
        } else if self.h_init > 0.0 {
            self.h_init
        } else {
            self.initial_step_capped(f, t0, &y0, &f0, t_end - t0)?
        };
        h = h.min(self.h_max);
        Ok(Begin::Segment(Segment {
            t: t0,
            y: y0,
            f0,
            h,
            target: t_end,
            ln_err_old: 1e-4f64.ln(),
            rejected_last: false,
            n_attempts: 0,
            stopped: false,
        }))
    }
}

/// How [`Dopri5::begin_segment`] starts a segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Begin<const N: usize> {
    /// `t_end == t0`: nothing to integrate.
    Empty(SegmentEnd<N>),
    Segment(Segment<N>),
}

/// A segment in progress (see [`Dopri5::integrate_segment`], which is
/// [`Dopri5::begin_segment`], then [`Dopri5::propose`], the stages and
/// [`Dopri5::conclude`] until it ends). The stages of an [`Attempt`] are
/// those of [`Dopri5::step`] from `(t, y, f0)`; [`step_lanes`] computes
/// them for several segments at once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment<const N: usize> {
    /// Time, state and derivative reached (the last accepted step's end).
    pub t: f64,
    pub y: [f64; N],
    pub f0: [f64; N],
    /// Proposed step size.
    pub h: f64,
    /// Where the segment ends: `t_end`, or a stop time.
    target: f64,
    /// ln of the last accepted step's error norm (at least 1e-4).
    ln_err_old: f64,
    rejected_last: bool,
    n_attempts: u64,
    stopped: bool,
}

impl<const N: usize> Segment<N> {
    /// ln of the last accepted step's error norm (at least ln 1e-4), which
    /// the controller's next [`Verdict`] needs.
    pub fn ln_err_old(&self) -> f64 {
        self.ln_err_old
    }
}
