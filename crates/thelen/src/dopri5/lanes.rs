//! The stages of [`super::Dopri5::step`] for `L` independent problems at
//! once, one array per component and stage, so that they vectorize.
#![allow(clippy::needless_range_loop)]

use super::tableau::{A, C, E};
use super::{verdict, Dopri5Error, Step, Verdict};

/// The right-hand side of `L` independent problems, evaluated together
/// (see [`step_lanes`]), one array per component. A trait rather than a
/// closure so that it is inlined, and vectorized, where [`step_lanes`] is.
pub trait LaneRhs<const N: usize, const L: usize> {
    type Error;
    /// Writes component `n` of `f(t_i, y_i)` into `d[n][i]` for every lane
    /// (`y[n][i]`: component `n` of lane `i`); `false` where the state is
    /// outside the domain of `f`.
    fn eval(&mut self, t: &[f64; L], y: &[[f64; L]; N], d: &mut [[f64; L]; N]) -> [bool; L];
    /// The error reported for lane `i`'s state `y` outside the domain.
    fn domain_error(&self, i: usize, y: &[f64; N]) -> Self::Error;
}

/// What [`step_lanes`] gives besides the steps, one array per component:
/// every lane's start state, 5th-order end state and local error estimate,
/// for [`verdict_lanes`].
#[derive(Clone, Copy, Debug)]
pub struct LaneEnds<const N: usize, const L: usize> {
    pub y0: [[f64; L]; N],
    pub y1: [[f64; L]; N],
    pub err: [[f64; L]; N],
}

/// [`super::Dopri5::verdict`] of every lane at once: lane `i`'s tolerances
/// `rtol[i]`, `atol[n][i]`, controller exponent `beta[i]` and
/// `Segment::ln_err_old` `ln_err_old[i]`, on the step of `ends`. The same
/// operations as one at a time ([`verdict`], inlined here so that the loop
/// vectorizes), so the same bits.
#[inline(always)]
pub fn verdict_lanes<const N: usize, const L: usize>(
    rtol: &[f64; L],
    atol: &[[f64; L]; N],
    beta: &[f64; L],
    ln_err_old: &[f64; L],
    ends: &LaneEnds<N, L>,
) -> [Verdict; L] {
    let (mut err, mut ln_err, mut fac) = ([0.0; L], [0.0; L], [0.0; L]);
    for i in 0..L {
        let at = |a: &[[f64; L]; N]| -> [f64; N] { std::array::from_fn(|n| a[n][i]) };
        let v = verdict(
            rtol[i],
            &at(atol),
            beta[i],
            ln_err_old[i],
            &at(&ends.y0),
            &at(&ends.y1),
            &at(&ends.err),
        );
        (err[i], ln_err[i], fac[i]) = (v.err, v.ln_err, v.fac);
    }
    std::array::from_fn(|i| Verdict {
        err: err[i],
        ln_err: ln_err[i],
        fac: fac[i],
    })
}

/// [`super::Dopri5::step`] for `L` independent problems at once, the stages of
/// each computed with the same operations in the same order (so each gets
/// the same bits as from `step`), written into `steps[i]` for every `live`
/// lane, and into `ends`. A lane whose state leaves the domain of `f`, or whose derivative
/// is not finite, gets that error instead (at the stage where `step` would
/// report it; `steps[i]` is then left as it was). `n_fev[i]` counts lane
/// `i`'s evaluations.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn step_lanes<const N: usize, const L: usize, F: LaneRhs<N, L>>(
    f: &mut F,
    live: &[bool; L],
    t0: &[f64; L],
    y0: &[[f64; N]; L],
    f0: &[[f64; N]; L],
    t1: &[f64; L],
    n_fev: &mut [u64; L],
    steps: &mut [Step<N>; L],
    ends: &mut LaneEnds<N, L>,
) -> [Option<Dopri5Error<F::Error>>; L] {
    // k[stage][component][lane]: the lane index innermost, so that it vectorizes
    let mut k = [[[0.0; L]; N]; 7];
    let mut h = [0.0; L];
    let mut y0s = [[0.0; L]; N];
    let mut failed: [Option<Dopri5Error<F::Error>>; L] = std::array::from_fn(|_| None);
    let mut alive = *live;
    for i in 0..L {
        h[i] = t1[i] - t0[i];
        for n in 0..N {
            k[0][n][i] = f0[i][n];
            y0s[n][i] = y0[i][n];
        }
    }
    let mut yi = [[0.0; L]; N];
    let mut ts = [0.0; L];
    let mut d = [[0.0; L]; N];
    for s in 1..7 {
        for n in 0..N {
            for i in 0..L {
                let mut acc = 0.0;
                for j in 0..s {
                    acc += A[s][j] * k[j][n][i];
                }
                yi[n][i] = y0s[n][i] + h[i] * acc;
            }
        }
        for i in 0..L {
            // The last stage is evaluated exactly at t1 (c_6 = c_7 = 1).
            ts[i] = if s >= 5 { t1[i] } else { t0[i] + C[s] * h[i] };
        }
        let ok = f.eval(&ts, &yi, &mut d);
        k[s] = d;
        // the common case without branches: every live lane in the domain, finite
        let mut bad = [false; L];
        let mut any_bad = false;
        for i in 0..L {
            n_fev[i] += alive[i] as u64;
            let mut finite = true;
            for n in 0..N {
                finite &= d[n][i].is_finite();
            }
            bad[i] = alive[i] & !(ok[i] & finite);
            any_bad |= bad[i];
        }
        if any_bad {
            for i in 0..L {
                if !bad[i] {
                    continue;
                }
                if !ok[i] {
                    let y: [f64; N] = std::array::from_fn(|n| yi[n][i]);
                    failed[i] = Some(Dopri5Error::Domain {
                        t: ts[i],
                        error: f.domain_error(i, &y),
                    });
                } else {
                    failed[i] = Some(Dopri5Error::NonFiniteDerivative { t: ts[i] });
                }
                alive[i] = false;
            }
        }
    }
    // the error estimates h sum e_j k_j, every lane at once
    ends.y0 = y0s;
    ends.y1 = yi;
    for n in 0..N {
        for i in 0..L {
            let mut acc = 0.0;
            for j in 0..7 {
                acc += E[j] * k[j][n][i];
            }
            ends.err[n][i] = h[i] * acc;
        }
    }
    for i in 0..L {
        if !live[i] || failed[i].is_some() {
            continue;
        }
        // Stage 7 was evaluated at Y_7 = y0 + h Σ a_7j k_j = y1 (FSAL): yi of the last stage.
        let err = std::array::from_fn(|n| ends.err[n][i]);
        let mut kl = [[0.0; N]; 7];
        for n in 0..N {
            for j in 0..7 {
                kl[j][n] = k[j][n][i];
            }
        }
        let y1 = std::array::from_fn(|n| yi[n][i]);
        steps[i] = Step {
            t0: t0[i],
            t1: t1[i],
            h: h[i],
            y0: y0[i],
            y1,
            k: kl,
            err,
        };
    }
    failed
}
