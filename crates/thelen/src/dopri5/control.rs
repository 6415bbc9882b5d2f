//! The error test and step-size control of [`super::Dopri5`]: the next
//! attempt of a segment ([`super::Dopri5::propose`]), the error test's
//! numbers ([`Verdict`]) and what follows from them
//! ([`super::Dopri5::conclude`]).
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{error_norm, Control, Dopri5, Dopri5Error, Segment, SegmentEnd, Step};
use crate::fastmath::{exp_polynomial, ln_polynomial};

/// The error test's numbers of one step attempt, which
/// [`Dopri5::conclude_judged`] acts on: computed for every lane at once by
/// [`super::verdict_lanes`], with the same bits as one at a time ([`verdict`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// Hairer's error norm ([`Step::error_norm`]); the step passes when `err <= 1`.
    pub err: f64,
    /// `ln err` ([`ln_polynomial`]).
    pub ln_err: f64,
    /// The PI controller's ratio `h / h_new` before the safety factor and the
    /// clamps (Hairer et al. IV.2.43c): `err^expo1 / err_old^beta` for a step
    /// that passes, `err^expo1` for one that fails, `expo1 = 1/5 - 0.75 beta`,
    /// as [`exp_polynomial`] of its logarithm.
    pub fac: f64,
}

/// The [`Verdict`] on a step from `y0` to `y1` with local error `err`,
/// given the controller's `beta` and the log of the last accepted step's
/// error norm (`Segment::ln_err_old`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn verdict<const N: usize>(
    rtol: f64,
    atol: &[f64; N],
    beta: f64,
    ln_err_old: f64,
    y0: &[f64; N],
    y1: &[f64; N],
    err: &[f64; N],
) -> Verdict {
    let e = error_norm(rtol, atol, y0, y1, err);
    let ln_err = ln_polynomial(e);
    let expo1 = 0.2 - 0.75 * beta;
    let x = if e <= 1.0 {
        expo1 * ln_err - beta * ln_err_old
    } else {
        expo1 * ln_err
    };
    Verdict {
        err: e,
        ln_err,
        fac: exp_polynomial(x),
    }
}

impl<const N: usize> Dopri5<N> {
    /// The next step to try in `seg`: from `seg.t` to `t1` (the segment end,
    /// or the stop time, exactly, when within 1% of the proposed step).
    pub fn propose<Er>(&self, seg: &mut Segment<N>) -> Result<Attempt, Dopri5Error<Er>> {
        let (t, h) = (seg.t, seg.h);
        let tiny = 16.0 * f64::EPSILON * t.abs();
        if !(h > tiny) || !(h >= f64::MIN_POSITIVE) {
            return Err(Dopri5Error::StepSizeUnderflow { t, h });
        }
        if seg.n_attempts >= self.max_steps {
            return Err(Dopri5Error::TooManySteps {
                t,
                max_steps: self.max_steps,
            });
        }
        seg.n_attempts += 1;
        let remaining = seg.target - t;
        let (t1, last) = if remaining <= 1.01 * h {
            (seg.target, true)
        } else {
            (t + h, false)
        };
        // Guard against t + h rounding onto or past the target.
        let (t1, last) = if !last && t1 >= seg.target {
            (seg.target, true)
        } else {
            (t1, last)
        };
        Ok(Attempt { t0: t, t1, last })
    }

    /// Takes the result of the attempt `at` (its stages evaluated from
    /// `seg.t`, `seg.y`, `seg.f0`): error test, step-size control, the
    /// callback on an accepted step. `Some` when the segment has ended.
    pub fn conclude<Er, CB>(
        &mut self,
        seg: &mut Segment<N>,
        at: &Attempt,
        st: Result<&Step<N>, Dopri5Error<Er>>,
        on_step: &mut CB,
    ) -> Result<Option<SegmentEnd<N>>, Dopri5Error<Er>>
    where
        CB: FnMut(&Step<N>) -> Control,
    {
        let (t, h_step) = (seg.t, at.t1 - seg.t);
        let st = match st {
            Ok(st) => st,
            // A trial step whose stages leave the domain (or give a
            // non-finite derivative) is rejected and retried five times
            // shorter; only when the step size underflows is it reported.
            Err(Dopri5Error::Domain { .. }) | Err(Dopri5Error::NonFiniteDerivative { .. })
                if h_step * self.fac_min > 16.0 * f64::EPSILON * t.abs()
                    && h_step * self.fac_min >= f64::MIN_POSITIVE =>
            {
                self.stats.n_rejected += 1;
                seg.rejected_last = true;
                seg.h = h_step * self.fac_min;
                return Ok(None);
            }
            Err(e) => return Err(e),
        };
        let v = self.verdict(seg, st);
        self.conclude_judged(seg, at, Ok((st, v)), on_step)
    }

    /// The [`Verdict`] on the attempt `st` of segment `seg`.
    #[inline(always)]
    pub fn verdict(&self, seg: &Segment<N>, st: &Step<N>) -> Verdict {
        verdict(
            self.rtol,
            &self.atol,
            self.beta,
            seg.ln_err_old,
            &st.y0,
            &st.y1,
            &st.err,
        )
    }

    /// [`Dopri5::conclude`] given the attempt's [`Verdict`] (which
    /// [`super::verdict_lanes`] computes for many segments at once).
    pub fn conclude_judged<Er, CB>(
        &mut self,
        seg: &mut Segment<N>,
        at: &Attempt,
        st: Result<(&Step<N>, Verdict), Dopri5Error<Er>>,
        on_step: &mut CB,
    ) -> Result<Option<SegmentEnd<N>>, Dopri5Error<Er>>
    where
        CB: FnMut(&Step<N>) -> Control,
    {
        let (t, t1, last) = (seg.t, at.t1, at.last);
        let h_step = t1 - t;
        let (st, v) = match st {
            Ok(st) => st,
            Err(e) => return self.conclude(seg, at, Err(e), on_step),
        };
        let (err, ln_err) = (v.err, v.ln_err);
        let h = seg.h;

        // PI controller (Hairer et al. IV.2.43c, DOPRI5). fac = 1/ratio =
        // err^expo1 / err_old^beta, as exp(expo1 ln err - beta ln err_old)
        // (one logarithm and one exponential a step instead of two powers,
        // both in plain arithmetic: `Verdict`).
        if err <= 1.0 {
            let mut fac = v.fac;
            fac = (fac / self.safety).clamp(1.0 / self.fac_max, 1.0 / self.fac_min);
            let mut h_new = h_step / fac;
            if seg.rejected_last {
                h_new = h_new.min(h_step);
            }
            h_new = h_new.min(self.h_max);

            let ctl = on_step(st);
            let mut end_here = last;
            let t_stop = match ctl {
                Control::Continue => None,
                Control::StopAt(ts) => {
                    if !(ts >= st.t0 && ts <= st.t1) {
                        return Err(Dopri5Error::InvalidStop {
                            t0: st.t0,
                            t1: st.t1,
                            t_stop: ts,
                        });
                    }
                    seg.stopped = true;
                    if ts == st.t1 {
                        end_here = true;
                        None
                    } else {
                        Some(ts)
                    }
                }
            };
            if let Some(ts) = t_stop {
                // Redo from (t, y) to exactly ts; the controller state
                // is left as it was before this step.
                seg.target = ts;
                if ts == t {
                    return Ok(Some(SegmentEnd {
                        t,
                        y: seg.y,
                        h_next: h,
                        stopped: seg.stopped,
                    }));
                }
                // The shortened step is at most h_step long; keep h.
                return Ok(None);
            }
            self.stats.n_accepted += 1;
            seg.ln_err_old = if err > 1e-4 { ln_err } else { 1e-4f64.ln() };
            seg.rejected_last = false;
            seg.t = t1;
            seg.y = st.y1;
            seg.f0 = st.f1();
            if end_here {
                let h_next = if h_step < h { h_new.max(h) } else { h_new };
                return Ok(Some(SegmentEnd {
                    t: t1,
                    y: seg.y,
                    h_next: h_next.min(self.h_max),
                    stopped: seg.stopped,
                }));
            }
            seg.h = h_new;
        } else {
            self.stats.n_rejected += 1;
            seg.rejected_last = true;
            let fac11 = if err.is_nan() { f64::INFINITY } else { v.fac };
            let fac = (fac11 / self.safety).min(1.0 / self.fac_min);
            seg.h = h_step / fac;
        }
        Ok(None)
    }
}

/// A step to try: from `t0` to `t1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attempt {
    pub t0: f64,
    pub t1: f64,
    /// It ends on the segment's target.
    last: bool,
}
