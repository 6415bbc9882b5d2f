//! One Dormand-Prince step with everything its dense output needs, and
//! Hairer's error norm of it.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use super::tableau::D;

/// One Dormand–Prince step from `t0` to `t1 = t0 + h`, with everything
/// needed for dense output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step<const N: usize> {
    /// Start time.
    pub t0: f64,
    /// End time. Within [`super::Dopri5::integrate_segment`] this is assigned
    /// exactly (e.g. `t1 == t_end` bit for bit on the last step), and the
    /// stages use `h = t1 - t0`.
    pub t1: f64,
    /// Step size used by the stages, `t1 - t0` (as computed in `f64`).
    pub h: f64,
    /// State at `t0`.
    pub y0: [f64; N],
    /// 5th-order state at `t1`.
    pub y1: [f64; N],
    /// Stage derivatives `k_i = f(t0 + c_i h, Y_i)`; `k[0] = f(t0, y0)` and
    /// `k[6] = f(t1, y1)` (FSAL).
    pub k: [[f64; N]; 7],
    /// Local error estimate `h Σ e_i k_i` (5th- minus 4th-order solution).
    pub err: [f64; N],
}

impl<const N: usize> Step<N> {
    /// Derivative at the step end, `f(t1, y1)` (the FSAL stage).
    pub fn f1(&self) -> [f64; N] {
        self.k[6]
    }

    /// Hairer's error norm of this step:
    /// `sqrt(mean((err_i / (atol_i + rtol max(|y0_i|, |y1_i|)))^2))`.
    /// A component with zero error counts as zero even if its scale is zero.
    pub fn error_norm(&self, rtol: f64, atol: &[f64; N]) -> f64 {
        error_norm(rtol, atol, &self.y0, &self.y1, &self.err)
    }

    /// Dense output: the 4th-order continuous extension (Shampine 1986;
    /// Hairer et al. sec. II.6) at time `t`.
    ///
    /// `t` is clamped to `[t0, t1]`: the interpolant is never used to
    /// extrapolate. At `t == t0` it returns `y0` and at `t == t1` it returns
    /// `y1`, bit for bit. Inside, with `θ = (t - t0)/h`, it evaluates
    /// Hairer's Horner form
    /// `y0 + θ(Δ + (1-θ)(r3 + θ(r4 + (1-θ) r5)))` with `Δ = y1 - y0`,
    /// `r3 = h k1 - Δ`, `r4 = Δ - h k7 - r3`, `r5 = h Σ d_i k_i`.
    pub fn dense(&self, t: f64) -> [f64; N] {
        if !(t > self.t0) {
            // t <= t0, or NaN (documented as clamped to t0).
            return self.y0;
        }
        if t >= self.t1 {
            return self.y1;
        }
        let h = self.h;
        let theta = (t - self.t0) / h;
        let theta1 = 1.0 - theta;
        let k = &self.k;
        let mut out = [0.0; N];
        for i in 0..N {
            let dy = self.y1[i] - self.y0[i];
            let r3 = h * k[0][i] - dy;
            let r4 = dy - h * k[6][i] - r3;
            let r5 = h
                * (D[0] * k[0][i]
                    + D[2] * k[2][i]
                    + D[3] * k[3][i]
                    + D[4] * k[4][i]
                    + D[5] * k[5][i]
                    + D[6] * k[6][i]);
            out[i] = self.y0[i] + theta * (dy + theta1 * (r3 + theta * (r4 + theta1 * r5)));
        }
        out
    }
}

/// Hairer's error norm of a step from `y0` to `y1` with local error `err`
/// (see [`Step::error_norm`]), written without branches (a component with
/// zero error adds zero) so that [`super::verdict_lanes`] vectorizes it.
#[inline(always)]
pub fn error_norm<const N: usize>(
    rtol: f64,
    atol: &[f64; N],
    y0: &[f64; N],
    y1: &[f64; N],
    err: &[f64; N],
) -> f64 {
    if N == 0 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..N {
        let sk = atol[i] + rtol * y0[i].abs().max(y1[i].abs());
        let r = err[i] / sk;
        s += if err[i] != 0.0 { r * r } else { 0.0 };
    }
    (s / N as f64).sqrt()
}
