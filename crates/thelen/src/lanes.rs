//! Many muscles side by side: the state derivatives of `L` muscles at
//! once, one array per quantity, written without branches so that the
//! compiler vectorizes them (see `simulate`, which integrates several
//! muscles in lockstep, and `equilibrium`, which solves several problems at
//! once).
//!
//! [`MuscleLanes::rates`] is [`crate::muscle::fiber_kinetics`],
//! [`crate::muscle::activation_rate`] and `simulate::switches_of`, the
//! formulas of docs/model.md branch by branch, computed for speed: `exp` is
//! [`exp_polynomial`] (within 2 ulp of the C library's), and a quotient by
//! a per-muscle constant is a product with its reciprocal (computed once in
//! [`MuscleLanes::set`]). So the derivatives agree with `muscle.rs` to about
//! 1e-13 relative (tested), 1e-10 in the secant extrapolations of the
//! inverse force-velocity relation (their slopes are differences over
//! 1e-6, which amplify roundoff in any form). A lane's bits do not depend
//! on the other lanes or on the vector width.
#![allow(clippy::needless_range_loop, clippy::manual_clamp)] // index loops over lanes: what the vectorizer sees; NaN-propagating selects

use crate::curves::{EPSILON, EXTRAP, FTOE, KTOE, TENDON_FLOOR};
use crate::fastmath::exp_polynomial;
use crate::muscle::{cos_from_width_ratio, Muscle, SINGULAR_FORCE};

/// Which vector instructions `simulate::simulate_many_on` and
/// `equilibrium::solve_group_on` compile their lanes for (a test hook: every
/// choice gives the same bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vectors {
    /// The widest the processor has (AVX-512, AVX2, else the baseline).
    Best,
    /// AVX2 if the processor has it, else the baseline.
    Avx2,
    /// The target's baseline (SSE2 on x86-64); one lane when `Single`.
    Baseline,
    /// One muscle at a time (no lockstep).
    Single,
}

/// The number of switching functions of a simulation (see `simulate`).
pub const NSWITCH: usize = 10;

/// `L` muscles' constants, one array per quantity (see [`MuscleLanes::set`]):
/// the parameters the derivatives use, and the reciprocals and products of
/// them that let [`MuscleLanes::rates`] multiply where `muscle.rs` divides
/// by a constant.
#[derive(Debug, Clone, Copy)]
pub struct MuscleLanes<const L: usize> {
    // (the fields `equilibrium` uses too are crate-visible)
    pub(crate) l0: [f64; L],
    pub(crate) w: [f64; L],
    pub(crate) lts: [f64; L],
    pub(crate) e_toe: [f64; L],
    pub(crate) k_lin: [f64; L],
    af: [f64; L],
    flen: [f64; L],
    damping: [f64; L],
    vmax: [f64; L],
    vmax0: [f64; L],
    tau_act: [f64; L],
    tau_deact: [f64; L],
    /// 1/l0, 1/lTs, KTOE/eps_toe, 1/gamma, 1/exp(kPE), 1/eps_0^T, 1/eps_toe
    pub(crate) inv_l0: [f64; L],
    pub(crate) inv_lts: [f64; L],
    pub(crate) ktoe_e_toe: [f64; L],
    pub(crate) inv_kshape_active: [f64; L],
    pub(crate) inv_exp_kpe: [f64; L],
    inv_e0t: [f64; L],
    inv_e_toe: [f64; L],
    /// 1 + eps_0^M, kPE/eps_0^M
    pub(crate) one_e0m: [f64; L],
    pub(crate) kpe_e0m: [f64; L],
    /// 1/af, 2 + 2/af, 1/(flen - 1), eps/af
    inv_af: [f64; L],
    two_af: [f64; L],
    inv_flen1: [f64; L],
    eps_af: [f64; L],
    /// 1/tau_act, 1/tau_deact
    inv_tau_act: [f64; L],
    inv_tau_deact: [f64; L],
}

/// What [`MuscleLanes::force_length`] gives for one lane.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ForceLength {
    pub(crate) cos_alpha: f64,
    pub(crate) tendon_strain: f64,
    /// F^T / F0
    pub(crate) fse: f64,
    pub(crate) norm_fiber_length: f64,
    pub(crate) fl: f64,
    pub(crate) fpe: f64,
    /// lM / l0 > 1 + eps_0^M: the passive curve's linear piece
    pub(crate) lengthened: bool,
}

/// The derivatives and switching functions of every lane.
#[derive(Debug, Clone, Copy)]
pub struct Rates<const L: usize> {
    /// (da/dt, dlM/dt) of lane i: `d[0][i]`, `d[1][i]`, with the
    /// muscle-width floor of `simulate`.
    pub d: [[f64; L]; 2],
    /// `simulate::switches_of` at lane i's state: `g[k][i]`.
    pub g: [[f64; L]; NSWITCH],
    /// The state is in the domain (finite, fiber length > 0, tendon length >= 0).
    pub ok: [bool; L],
}

/// One polynomial piece of an input signal per lane, evaluated as
/// `signal::Signal::value_in` / `derivative_in` do (same operations). A lane
/// on a smooth spline (`signal::Kind::Smooth`, whose knots end no step)
/// looks its piece up at each evaluation: the piece `Signal::piece_at`
/// gives, found from the last one in O(1) as time moves on.
#[derive(Debug, Clone)]
pub struct PieceLanes<'a, const L: usize> {
    /// The piece's start time (`s = t - t0`), and whether the signal is
    /// constant (`s = 0`).
    t0: [f64; L],
    constant: [bool; L],
    c: [[f64; L]; 4],
    /// The lanes on a smooth spline, and whether there are any.
    smooth: [Option<Spline<'a>>; L],
    any_smooth: bool,
}

/// A smooth spline's knots and pieces, and the piece of the last evaluation.
#[derive(Debug, Clone)]
struct Spline<'a> {
    times: &'a [f64],
    coef: &'a [[f64; 4]],
    last: std::cell::Cell<usize>,
}

impl Spline<'_> {
    /// `Signal::piece_at(t)`: the last piece or the next one when it holds t, else a search.
    #[inline]
    fn piece(&self, t: f64) -> usize {
        let (n, k) = (self.coef.len(), self.last.get());
        let holds =
            |k: usize| (k == 0 || self.times[k] < t) && (k + 1 == n || t <= self.times[k + 1]);
        let k = if holds(k) {
            k
        } else if k + 1 < n && holds(k + 1) {
            k + 1
        } else {
            self.times
                .partition_point(|&x| x < t)
                .saturating_sub(1)
                .min(n - 1)
        };
        self.last.set(k);
        k
    }
}

impl<const L: usize> Default for PieceLanes<'_, L> {
    fn default() -> Self {
        PieceLanes {
            t0: [0.0; L],
            constant: [true; L],
            c: [[0.0; L]; 4],
            smooth: std::array::from_fn(|_| None),
            any_smooth: false,
        }
    }
}

impl<'a, const L: usize> PieceLanes<'a, L> {
    /// Lane `i` gets piece `k` of `sig` (a smooth spline: the whole spline, from piece `k`).
    pub fn set(&mut self, i: usize, sig: &crate::signal::Signal<'a>, k: usize) {
        let constant = sig.kind == crate::signal::Kind::Constant;
        self.constant[i] = constant;
        self.t0[i] = if constant { 0.0 } else { sig.times[k] };
        for j in 0..4 {
            self.c[j][i] = sig.coef[k][j];
        }
        self.smooth[i] = (sig.kind == crate::signal::Kind::Smooth).then(|| Spline {
            times: sig.times,
            coef: sig.coef,
            last: std::cell::Cell::new(k),
        });
        self.any_smooth = self.smooth.iter().any(Option::is_some);
    }

    /// Lane `i` gets the constant `v`.
    pub fn set_constant(&mut self, i: usize, v: f64) {
        self.constant[i] = true;
        self.t0[i] = 0.0;
        self.c[0][i] = v;
        for j in 1..4 {
            self.c[j][i] = 0.0;
        }
        if self.smooth[i].take().is_some() {
            self.any_smooth = self.smooth.iter().any(Option::is_some);
        }
    }

    /// Value and derivative of every lane's piece at `t`.
    #[inline(always)]
    pub fn eval(&self, t: &[f64; L]) -> ([f64; L], [f64; L]) {
        let (mut t0, mut cs) = (self.t0, self.c);
        if self.any_smooth {
            for i in 0..L {
                if let Some(sp) = &self.smooth[i] {
                    let k = sp.piece(t[i]);
                    t0[i] = sp.times[k];
                    for j in 0..4 {
                        cs[j][i] = sp.coef[k][j];
                    }
                }
            }
        }
        let (mut v, mut dv) = ([0.0; L], [0.0; L]);
        for i in 0..L {
            let s = if self.constant[i] { 0.0 } else { t[i] - t0[i] };
            let c = [cs[0][i], cs[1][i], cs[2][i], cs[3][i]];
            v[i] = c[0] + s * (c[1] + s * (c[2] + s * c[3]));
            dv[i] = c[1] + s * (2.0 * c[2] + s * 3.0 * c[3]);
        }
        (v, dv)
    }
}

impl<const L: usize> Default for MuscleLanes<L> {
    /// docs/model.md's default muscle in every lane.
    fn default() -> Self {
        let m = Muscle::new(&crate::params::MuscleParams::default());
        let mut ml = MuscleLanes {
            l0: [0.0; L],
            w: [0.0; L],
            lts: [0.0; L],
            e_toe: [0.0; L],
            k_lin: [0.0; L],
            af: [0.0; L],
            flen: [0.0; L],
            damping: [0.0; L],
            vmax: [0.0; L],
            vmax0: [0.0; L],
            tau_act: [0.0; L],
            tau_deact: [0.0; L],
            inv_l0: [0.0; L],
            inv_lts: [0.0; L],
            ktoe_e_toe: [0.0; L],
            inv_kshape_active: [0.0; L],
            inv_exp_kpe: [0.0; L],
            inv_e0t: [0.0; L],
            inv_e_toe: [0.0; L],
            one_e0m: [0.0; L],
            kpe_e0m: [0.0; L],
            inv_af: [0.0; L],
            two_af: [0.0; L],
            inv_flen1: [0.0; L],
            eps_af: [0.0; L],
            inv_tau_act: [0.0; L],
            inv_tau_deact: [0.0; L],
        };
        for i in 0..L {
            ml.set(i, &m);
        }
        ml
    }
}

impl<const L: usize> MuscleLanes<L> {
    /// Lane `i` gets muscle `m`.
    pub fn set(&mut self, i: usize, m: &Muscle) {
        let p = &m.p;
        self.set_force_length(i, m);
        self.af[i] = p.af;
        self.flen[i] = p.flen;
        self.damping[i] = p.damping;
        self.vmax[i] = p.vmax;
        self.vmax0[i] = p.vmax0;
        self.tau_act[i] = p.activation_time_constant;
        self.tau_deact[i] = p.deactivation_time_constant;
        self.inv_e0t[i] = 1.0 / p.fmax_tendon_strain;
        self.inv_e_toe[i] = 1.0 / m.toe_strain;
        self.inv_af[i] = 1.0 / p.af;
        self.two_af[i] = 2.0 + 2.0 / p.af;
        self.inv_flen1[i] = 1.0 / (p.flen - 1.0);
        self.eps_af[i] = EPSILON / p.af;
        self.inv_tau_act[i] = 1.0 / p.activation_time_constant;
        self.inv_tau_deact[i] = 1.0 / p.deactivation_time_constant;
    }

    /// Lane `i` gets what [`MuscleLanes::force_length`] needs of muscle `m`
    /// (all the equilibrium needs; `set` does this and the rest).
    pub(crate) fn set_force_length(&mut self, i: usize, m: &Muscle) {
        let p = &m.p;
        self.l0[i] = p.optimal_fiber_length;
        self.w[i] = m.muscle_width;
        self.lts[i] = p.tendon_slack_length;
        self.e_toe[i] = m.toe_strain;
        self.k_lin[i] = m.k_lin;
        self.inv_l0[i] = 1.0 / p.optimal_fiber_length;
        self.inv_lts[i] = 1.0 / p.tendon_slack_length;
        self.ktoe_e_toe[i] = KTOE / m.toe_strain;
        self.inv_kshape_active[i] = 1.0 / p.kshape_active;
        self.inv_exp_kpe[i] = 1.0 / m.exp_kshape_passive;
        self.one_e0m[i] = 1.0 + p.fmax_muscle_strain;
        self.kpe_e0m[i] = p.kshape_passive / p.fmax_muscle_strain;
    }

    /// Lane `to` gets lane `from`'s [`MuscleLanes::set_force_length`] constants.
    pub(crate) fn copy_force_length(&mut self, from: usize, to: usize) {
        for a in [
            &mut self.l0,
            &mut self.w,
            &mut self.lts,
            &mut self.e_toe,
            &mut self.k_lin,
            &mut self.inv_l0,
            &mut self.inv_lts,
            &mut self.ktoe_e_toe,
            &mut self.inv_kshape_active,
            &mut self.inv_exp_kpe,
            &mut self.one_e0m,
            &mut self.kpe_e0m,
        ] {
            a[to] = a[from];
        }
    }

    /// A state and inputs of lane `i` at which every quantity is a normal
    /// number (for idle lanes): ((a, lM), (u, lMT)).
    pub fn benign_state(&self, i: usize) -> ([f64; 2], (f64, f64)) {
        let (l0, w) = (self.l0[i], self.w[i]);
        let lm = if l0 > w { l0 } else { 2.0 * w };
        ([0.5, lm], (0.5, self.lts[i] + lm))
    }

    /// The first half of `muscle::fiber_kinetics` on lane `i`: pennation,
    /// tendon strain and the three force-length curves at fiber length `lm`
    /// and muscle-tendon length `lmt`, given `x = w / lM` (each caller forms
    /// it its own way). Shared by [`MuscleLanes::rates`] and the
    /// equilibrium's residual.
    #[inline(always)]
    pub(crate) fn force_length(&self, i: usize, lm: f64, x: f64, lmt: f64) -> ForceLength {
        const TOE_SCALE: f64 = FTOE / 19.085_536_923_187_668; // FTOE / (exp(KTOE) - 1)
        let norm_fiber_length = lm * self.inv_l0[i];
        let cos_alpha = cos_from_width_ratio(x);
        let tendon_length = lmt - lm * cos_alpha;
        let tendon_strain = tendon_length * self.inv_lts[i] - 1.0;
        // curves::tendon_force_length_with
        let e = tendon_strain;
        let e_toe = self.e_toe[i];
        let fse = if e > e_toe {
            self.k_lin[i] * (e - e_toe) + FTOE
        } else if e > 0.0 {
            TOE_SCALE * (exp_polynomial(self.ktoe_e_toe[i] * e) - 1.0)
        } else {
            0.0
        } + TENDON_FLOOR * (1.0 + e);
        // curves::active_force_length
        let xn = norm_fiber_length;
        let fl = exp_polynomial(-((xn - 1.0) * (xn - 1.0)) * self.inv_kshape_active[i]);
        // curves::passive_force_length_with
        let kpe_e0m = self.kpe_e0m[i];
        let lengthened = xn > self.one_e0m[i];
        let fpe = if lengthened {
            1.0 + kpe_e0m * (xn - self.one_e0m[i])
        } else {
            exp_polynomial(kpe_e0m * (xn - 1.0)) * self.inv_exp_kpe[i]
        };
        ForceLength {
            cos_alpha,
            tendon_strain,
            fse,
            norm_fiber_length,
            fl,
            fpe,
            lengthened,
        }
    }

    /// The state derivatives and switching functions of every lane at
    /// excitation `u`, state `y` = (a, lM), muscle-tendon length and speed.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
    #[inline(always)]
    pub fn rates(
        &self,
        u: &[f64; L],
        y: &[[f64; L]; 2],
        lmt: &[f64; L],
        vmt: &[f64; L],
    ) -> Rates<L> {
        let mut o = Rates {
            d: [[0.0; L]; 2],
            g: [[0.0; L]; NSWITCH],
            ok: [false; L],
        };
        for i in 0..L {
            let (a, lm) = (y[0][i], y[1][i]);
            o.ok[i] = lm > 0.0 && lm.is_finite() && a.is_finite();
            let (l0, w) = (self.l0[i], self.w[i]);
            // muscle::fiber_kinetics
            let x = if lm == 0.0 { 0.0 } else { w / lm };
            let ForceLength {
                cos_alpha,
                tendon_strain: e,
                fse,
                norm_fiber_length: xn,
                fl,
                fpe,
                ..
            } = self.force_length(i, lm, x, lmt[i]);
            // the domain: a tendon of length >= 0 (strain >= -1)
            o.ok[i] &= e >= -1.0;
            let af_a = if a < EPSILON { EPSILON } else { a };
            let fa = af_a * fl;
            let fce = fse / cos_alpha - fpe;
            // curves::force_velocity_inverse (each branch's formula only in its branch)
            let (flen, d) = (self.flen[i], self.damping[i]);
            let c_len = self.two_af[i] * self.inv_flen1[i]; // (2 + 2/af) / (flen - 1)
            let g0 = EXTRAP * fa * flen;
            let v_norm = if fce < fa {
                if fce < 0.0 {
                    // the line through the first row at F = 0 and F = eps
                    let fv0 = -fa / (fa + d);
                    let fv1 = (EPSILON - fa) / (fa + self.eps_af[i] + d);
                    fv0 + fce * ((fv1 - fv0) * (1.0 / EPSILON))
                } else {
                    (fce - fa) / (fa + fce * self.inv_af[i] + d)
                }
            } else if fce < g0 {
                (fce - fa) / (c_len * (fa * flen - fce) + d)
            } else {
                // the line through the second row at 0.95 Fa Flen and (0.95 + eps) Fa Flen
                let gv0 = (g0 - fa) / (c_len * (fa * flen - g0) + d);
                let g1 = (EXTRAP + EPSILON) * fa * flen;
                let gv1 = (g1 - fa) / (c_len * (fa * flen - g1) + d);
                gv0 + ((gv1 - gv0) / (g1 - g0)) * (fce - g0)
            };
            // muscle::max_contraction_velocity
            let vmax_l0 = (if a < 1.0 {
                self.vmax0[i] + a * (self.vmax[i] - self.vmax0[i])
            } else {
                self.vmax[i]
            }) * l0;
            let singular = cos_alpha == 0.0;
            let velocity = if singular {
                if fse < SINGULAR_FORCE {
                    0.0
                } else {
                    vmt[i]
                }
            } else {
                v_norm * vmax_l0
            };
            // simulate: the fiber never shortens below the muscle width
            o.d[1][i] = if lm <= w && velocity < 0.0 {
                0.0
            } else {
                velocity
            };
            // muscle::activation_rate
            let ua = u[i] - a;
            o.d[0][i] = ua
                * if u[i] >= a {
                    self.inv_tau_act[i]
                } else {
                    self.inv_tau_deact[i]
                };
            // simulate::switches_of
            let fce_k = if singular { f64::NAN } else { fce };
            let g = [
                fce_k - fa,
                fce_k,
                fce_k - EXTRAP * fa * flen,
                e * self.inv_e0t[i],
                e * self.inv_e_toe[i] - 1.0,
                xn - self.one_e0m[i],
                ua,
                a * (1.0 / EPSILON) - 1.0,
                a - 1.0,
                if w > 0.0 { x - 1.0 } else { f64::NAN },
            ];
            for k in 0..NSWITCH {
                o.g[k][i] = g[k];
            }
        }
        o
    }
}
