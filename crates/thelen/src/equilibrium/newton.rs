//! The certified Newton iteration of [`super::solve_group`]: [`LANES`]
//! problems side by side, branch-free so that it vectorizes (module
//! documentation of [`super`], "Two paths, one rule").
#![allow(clippy::needless_range_loop)] // index loops over lanes: what the vectorizer sees

use super::*;

/// [`LANES`] problems side by side (one array per quantity), for [`Lanes::eval`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Lanes<const L: usize> {
    /// The muscles' constants, as the simulation's kernel has them.
    m: MuscleLanes<L>,
    pub(super) lmt: [f64; L],
    af: [f64; L],
    mono_slope: [f64; L],
    // what only the residual's derivative, the guess and the monotonicity
    // proof need: 2/(gamma l0), kPE/(e0M l0), 1/k_lin, max(-dfl/dlM) lTs (1 + 1e-9)
    dfl_factor: [f64; L],
    dfpe_factor: [f64; L],
    inv_k_lin: [f64; L],
    mono_factor: [f64; L],
}

/// The residual, its derivative and `mono` of every lane.
pub(super) struct LanePoints<const L: usize> {
    pub(super) x: [f64; L],
    r: [f64; L],
    dr: [f64; L],
    mono: [u64; L],
}

impl<const L: usize> Default for Lanes<L> {
    fn default() -> Self {
        let z = [0.0; L];
        Lanes {
            m: MuscleLanes::default(),
            lmt: z,
            af: z,
            mono_slope: z,
            dfl_factor: z,
            dfpe_factor: z,
            inv_k_lin: z,
            mono_factor: z,
        }
    }
}

impl<const L: usize> Lanes<L> {
    /// Lane `i`'s muscle constants.
    pub(super) fn set_muscle(&mut self, i: usize, m: &Muscle) {
        let p = &m.p;
        self.m.set_force_length(i, m);
        self.dfl_factor[i] = 2.0 / (p.kshape_active * p.optimal_fiber_length);
        self.dfpe_factor[i] = p.kshape_passive / p.fmax_muscle_strain / p.optimal_fiber_length;
        self.inv_k_lin[i] = 1.0 / m.k_lin;
        // as `Problem::new`: max over lM of -dfl/dlM = sqrt(2 / (gamma e)) / l0, times lTs, with a margin
        self.mono_factor[i] = (2.0 / (p.kshape_active * std::f64::consts::E)).sqrt()
            / p.optimal_fiber_length
            * p.tendon_slack_length
            * (1.0 + 1e-9);
    }

    /// Lane `to` gets lane `from`'s muscle constants.
    pub(super) fn copy_muscle(&mut self, from: usize, to: usize) {
        self.m.copy_force_length(from, to);
        for a in [
            &mut self.dfl_factor,
            &mut self.dfpe_factor,
            &mut self.inv_k_lin,
            &mut self.mono_factor,
        ] {
            a[to] = a[from];
        }
    }

    /// The activations: `af = max(a, 1e-6)` and the slope of the monotonicity proof.
    #[inline(always)]
    pub(super) fn set_activation(&mut self, a: &[f64; L]) {
        for i in 0..L {
            self.af[i] = if a[i] < EPSILON { EPSILON } else { a[i] };
            self.mono_slope[i] = self.af[i] * self.mono_factor[i];
        }
    }

    /// [`Problem::guess`] on lane `i`, branch-free (with [`exp_polynomial`]
    /// and [`ln_1p_guess`]: only a starting point, its last digits do not matter).
    #[inline(always)]
    pub(super) fn guess(&self, i: usize) -> f64 {
        const TOE_LOG_SCALE: f64 = 19.085_536_923_187_668 / FTOE; // (exp(KTOE) - 1) / FTOE
        let m = &self.m;
        let (l0, w, lts, lmt) = (m.l0[i], m.w[i], m.lts[i], self.lmt[i]);
        let d = lmt - lts;
        let g = if d > 0.0 { (d * d + w * w).sqrt() } else { l0 };
        let x = g * m.inv_l0[i];
        let q = w / g;
        let cos_alpha = cos_from_width_ratio(q);
        let dd = x - 1.0;
        let fl = exp_polynomial(-(dd * dd) * m.inv_kshape_active[i]);
        let fpe_exp = exp_polynomial(m.kpe_e0m[i] * dd) * m.inv_exp_kpe[i];
        let fpe = if x > m.one_e0m[i] {
            1.0 + m.kpe_e0m[i] * (x - m.one_e0m[i])
        } else {
            fpe_exp
        };
        let f = cos_alpha * (self.af[i] * fl + fpe);
        let f1 = f - TENDON_FLOOR;
        let toe = ln_1p_guess(f1 * TOE_LOG_SCALE) / m.ktoe_e_toe[i];
        let e = if f1 <= 0.0 {
            f * (1.0 / TENDON_FLOOR) - 1.0
        } else if f1 >= FTOE {
            m.e_toe[i] + (f1 - FTOE) * self.inv_k_lin[i]
        } else {
            toe
        };
        let d = lmt - lts * (1.0 + e);
        let d = if d > 0.0 { d } else { 0.0 };
        (d * d + w * w).sqrt()
    }

    /// [`Problem::eval`] on every lane, branch-free: the same expressions,
    /// with the simulation kernel's force-length parts
    /// (`MuscleLanes::force_length`: [`exp_polynomial`] for `exp`, within 2
    /// ulp, and products with reciprocals for the quotients by constants;
    /// two divisions per evaluation are left: 1/lM and 1/cos(alpha)). The
    /// residual agrees with `muscle.rs` to a few ulp of its terms (tested),
    /// which moves the root by less than 1e-15 lM.
    #[inline(always)]
    pub(super) fn eval(&self, x: &[f64; L]) -> LanePoints<L> {
        let mut o = LanePoints {
            x: *x,
            r: [0.0; L],
            dr: [0.0; L],
            mono: [0; L],
        };
        const TOE_SCALE: f64 = FTOE / 19.085_536_923_187_668; // FTOE / (exp(KTOE) - 1)
        let m = &self.m;
        for i in 0..L {
            let lm = x[i];
            let inv_lm = 1.0 / lm;
            // w/lM as a product (lM > w > 0 or w = 0 inside the search domain)
            let q = m.w[i] * inv_lm;
            let ForceLength {
                cos_alpha,
                tendon_strain: e,
                fse,
                norm_fiber_length,
                fl,
                fpe,
                lengthened,
            } = m.force_length(i, lm, q, self.lmt[i]);
            let fa = self.af[i] * fl;
            o.r[i] = fse - cos_alpha * (fa + fpe);

            // derivatives (they only steer; the values above decide)
            let e_toe = m.e_toe[i];
            let dfse_de = TENDON_FLOOR
                + if e > e_toe {
                    m.k_lin[i]
                } else if e > 0.0 {
                    m.ktoe_e_toe[i] * (fse - TENDON_FLOOR * (1.0 + e) + TOE_SCALE)
                } else {
                    0.0
                };
            let inv_cos = 1.0 / cos_alpha;
            let de = -inv_cos * m.inv_lts[i];
            let dcos = q * q * inv_cos * inv_lm;
            let d = norm_fiber_length - 1.0;
            let dfl = -fl * d * self.dfl_factor[i];
            let dfpe = self.dfpe_factor[i] * if lengthened { 1.0 } else { fpe };
            o.dr[i] = dfse_de * de - (dcos * (fa + fpe) + cos_alpha * (self.af[i] * dfl + dfpe));
            o.mono[i] = (dfse_de.min(m.k_lin[i] + TENDON_FLOOR) > self.mono_slope[i]) as u64;
        }
        o
    }
}

/// The iteration of [`solve_group`], for every lane: Newton's iteration from
/// the first guess, then one probe beyond the converged Newton point. A lane
/// ends with a root (`root` not NaN) only when that root is **certified** to
/// be the one the rule picks; otherwise (`root` NaN) the bracketing search
/// decides.
///
/// The certificate: the last iterate and the probe have residuals of
/// opposite signs, `r(A) > 0 > r(B)` with `A < B` (a stable crossing), and
/// `r` is proven strictly decreasing on `[lo, B]` (`B <= x0`, the ascending
/// limb, or `mono` at `B`). Then the crossing is the only root in `[lo, B]`;
/// if it lies left of `x0` it is the unique root of `[lo, x0]`, else it is
/// the first `+` to `-` sign change right of `x0`: either way the rule's
/// root, and the returned Newton point lies in the bracket `[A, B]`, whose
/// width is that of the bracketing search's final probe (`2 eps lM` beyond
/// a correction of at most `2 eps lM`, or `1e-8 lM` right after a Newton
/// step that small). Where roundoff hides the sign change, the iteration goes
/// on from the probe, each further probe 4 times as far.
///
/// [`LaneStates::advance`] is written without branches, one array per
/// quantity, so that it vectorizes with the evaluation.
#[derive(Debug, Clone, Copy)]
pub(super) struct LaneStates<const L: usize> {
    /// Where the next evaluation is.
    pub(super) x: [f64; L],
    lo: [f64; L],
    hi: [f64; L],
    x0: [f64; L],
    // flags are 0 or 1, 64 bits wide like the numbers, so that all vectorizes
    /// `x` is a probe just beyond the Newton point of the iterate `last_x`
    /// (residual `last_r`, `last_mono`), whose Newton step was below 1e-8 lM.
    probing: [u64; L],
    last_x: [f64; L],
    last_r: [f64; L],
    last_mono: [u64; L],
    /// The probe's distance beyond the Newton point, in units of 2 eps lM.
    reach: [f64; L],
    done: [u64; L],
    pub(super) root: [f64; L],
    pub(super) evaluations: [u64; L],
}

impl<const L: usize> Default for LaneStates<L> {
    fn default() -> Self {
        LaneStates {
            x: [0.0; L],
            lo: [0.0; L],
            hi: [0.0; L],
            x0: [0.0; L],
            probing: [0; L],
            last_x: [0.0; L],
            last_r: [0.0; L],
            last_mono: [0; L],
            reach: [1.0; L],
            done: [1; L],
            root: [f64::NAN; L],
            evaluations: [0; L],
        }
    }
}

impl<const L: usize> LaneStates<L> {
    /// Every lane's domain `[lo, hi]`, `x0` and first guess. A lane with bad
    /// input (`valid` false), an empty domain or a guess outside it ends at
    /// once, without a root: the bracketing search decides from the start.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
    #[inline(always)]
    pub(super) fn start(&mut self, soa: &Lanes<L>, valid: &[bool; L]) {
        for i in 0..L {
            let (l0, w, lmt) = (soa.m.l0[i], soa.m.w[i], soa.lmt[i]);
            let lo = if w > MIN_NORM_FIBER_LENGTH * l0 {
                w
            } else {
                MIN_NORM_FIBER_LENGTH * l0
            };
            let hi = (lmt * lmt + w * w).sqrt();
            let y = soa.guess(i);
            let ok = valid[i] & (hi > lo) & (y > lo) & (y < hi);
            self.x[i] = if ok { y } else { l0 };
            self.lo[i] = lo;
            self.hi[i] = hi;
            self.x0[i] = if l0 < lo {
                lo
            } else if l0 > hi {
                hi
            } else {
                l0
            };
            self.done[i] = !ok as u64;
        }
    }

    /// Some lane has not ended.
    #[inline(always)]
    pub(super) fn running(&self) -> bool {
        self.done.iter().fold(1, |a, &d| a & d) == 0
    }

    /// Takes the evaluations at `x` and moves every lane that has not ended on.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
    #[inline(always)]
    pub(super) fn advance(&mut self, q: &LanePoints<L>) {
        let pick = |c: bool, a: f64, b: f64| if c { a } else { b };
        for i in 0..L {
            let (x, r, dr, mono) = (q.x[i], q.r[i], q.dr[i], q.mono[i] != 0);
            let active = self.done[i] == 0;
            self.evaluations[i] += active as u64;
            let positive = r > 0.0;
            // Newton's step from x; below 1e-8 lM it is in its quadratic regime
            let tol = 2.0 * f64::EPSILON * x;
            let step = -r / dr;
            let newton = x + step;
            let small = step.abs() <= 1e-8 * x;
            // an exact zero ends the lane (a root if certified)
            let zero = r == 0.0;
            let zero_root = zero & ((x <= self.x0[i]) | mono);
            // a probe: a sign change ends the lane (a root if certified)
            let probing = self.probing[i] != 0;
            let last_positive = self.last_r[i] > 0.0;
            let sign_change = probing & (positive != last_positive);
            let ax = pick(last_positive, self.last_x[i], x);
            let bx = pick(last_positive, x, self.last_x[i]);
            let b_mono = if last_positive {
                mono
            } else {
                self.last_mono[i] != 0
            };
            // the Newton point of the probe, or (roundoff: it fell outside a
            // bracket a few ulps wide) the nearest end of the bracket
            let in_bracket = (newton >= ax) & (newton <= bx);
            let tight = bx - ax <= 64.0 * tol;
            let certified = sign_change
                & (ax < bx)
                & ((small & in_bracket) | tight)
                & ((bx <= self.x0[i]) | b_mono);
            let newton_in = pick(newton < ax, ax, pick(newton > bx, bx, newton));
            // no sign change after a probe (roundoff, or the Newton point fell
            // short): go on from the probe, each further probe 4 times as far
            let reach = pick(probing & !sign_change, 4.0 * self.reach[i], self.reach[i]);
            let probe = pick(positive, newton + tol * reach, newton - tol * reach);
            let next = pick(small, probe, newton);
            let inside = (next > self.lo[i]) & (next < self.hi[i]);
            let budget = self.evaluations[i] < MAX_NEWTON_EVALUATIONS as u64;
            let ends = zero | sign_change | !budget | !inside;
            let go_on = active & !ends;
            let root = pick(zero_root, x, pick(certified, newton_in, f64::NAN));
            self.root[i] = pick(active & ends, root, self.root[i]);
            self.done[i] |= (active & ends) as u64;
            self.reach[i] = pick(go_on, reach, self.reach[i]);
            self.probing[i] = if go_on { small as u64 } else { self.probing[i] };
            self.last_x[i] = pick(go_on, x, self.last_x[i]);
            self.last_r[i] = pick(go_on, r, self.last_r[i]);
            self.last_mono[i] = if go_on {
                mono as u64
            } else {
                self.last_mono[i]
            };
            self.x[i] = pick(go_on, next, self.x[i]);
        }
    }
}
