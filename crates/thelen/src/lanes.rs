//! Many muscles side by side: the state derivatives of `L` muscles at
//! once, one array per quantity, written without branches so that the
//! compiler vectorizes them (see `simulate`, which integrates several
//! muscles in lockstep, and `equilibrium`, which solves several problems at
//! once).
//!
//! [`MuscleLanes::rates`] is [`crate::muscle::fiber_kinetics`],
//! [`crate::muscle::activation_rate`] and `simulate::switches_of` with the
//! same expressions in the same order (every branch computed, the seed's
//! one selected), except that `exp` is [`exp_polynomial`] (within 2 ulp of
//! the C library's): the derivatives agree with `muscle.rs` to a few ulp,
//! more only where the seed's formulas amplify roundoff (the secant
//! extrapolations of the inverse force-velocity relation, which divide by
//! 1e-6), and a lane's bits do not depend on the other lanes or on the
//! vector width.

use crate::curves::{EPSILON, EXTRAP, FTOE, KTOE, TENDON_FLOOR};
use crate::muscle::{Muscle, SINGULAR_FORCE};

/// The number of switching functions of a simulation (see `simulate`).
pub const NSWITCH: usize = 10;

/// `exp(x)` in plain arithmetic (no call, no branch), so that loops over lanes
/// vectorizes: `x = k ln2 + r` (Cody and Waite's two-part ln2, fdlibm's
/// constants), the Taylor polynomial of degree 13 for `|r| <= ln2/2`
/// (truncation below 5e-18, evaluated by Estrin's scheme), times `2^k` built in the exponent bits. Within 2
/// ulp of the C library's `exp` on [-708, 709] (tested); arguments outside
/// are clamped (the residual only needs `exp` of values in [-708, 3]).
#[inline(always)]
pub fn exp_polynomial(x: f64) -> f64 {
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000); // 6.93147180369123816490e-01
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76); // 1.90821492927058770002e-10
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer
    let x = if x < -708.0 {
        -708.0
    } else if x > 709.0 {
        709.0
    } else {
        x
    };
    let t = x * LOG2_E + ROUND;
    let k = t - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Estrin's scheme (depth 4 instead of Horner's 13) for sum r^i / i!, i = 0..13
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let p01 = 1.0 + r;
    let p23 = 0.5 + r * (1.0 / 6.0);
    let p45 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let p67 = 1.0 / 720.0 + r * (1.0 / 5_040.0);
    let p89 = 1.0 / 40_320.0 + r * (1.0 / 362_880.0);
    let p1011 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let p1213 = 1.0 / 479_001_600.0 + r * (1.0 / 6_227_020_800.0);
    let p = (p01 + r2 * p23 + r4 * (p45 + r2 * p67)) + r8 * (p89 + r2 * p1011 + r4 * p1213);
    // the low bits of t hold k (ROUND's low 12 bits are zero): 2^k from (k + 1023) << 52
    let scale = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    p * scale
}

/// `ln(1 + u)` for `u >= 0` to about 1e-12, in plain arithmetic (no call,
/// no branch) so that it vectorizes; for the first guess only. `1 + u =
/// m 2^k` with `m` in `[sqrt(1/2), sqrt(2))` (from the exponent bits), then
/// `ln m = 2 atanh(s)`, `s = (m - 1)/(m + 1)`, by its series to `s^13`.
#[inline(always)]
pub fn ln_1p_guess(u: f64) -> f64 {
    let v = 1.0 + u;
    let b = v.to_bits();
    let m = f64::from_bits((b & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    // the biased exponent as a float: its bits under 2^52's, minus 2^52
    let k = f64::from_bits(((b >> 52) & 0x7ff) | 0x4330_0000_0000_0000) - 4_503_599_627_370_496.0 - 1023.0;
    let big = m > std::f64::consts::SQRT_2;
    let m = if big { 0.5 * m } else { m };
    let k = if big { k + 1.0 } else { k };
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let s4 = s2 * s2;
    let p = (1.0 + s2 * (1.0 / 3.0))
        + s4 * ((1.0 / 5.0 + s2 * (1.0 / 7.0)) + s4 * ((1.0 / 9.0 + s2 * (1.0 / 11.0)) + s4 * (1.0 / 13.0)));
    k * std::f64::consts::LN_2 + 2.0 * s * p
}

/// `L` muscles' constants, one array per quantity (see [`MuscleLanes::set`]).
#[derive(Debug, Clone, Copy)]
pub struct MuscleLanes<const L: usize> {
    l0: [f64; L],
    w: [f64; L],
    lts: [f64; L],
    kshape_active: [f64; L],
    e0m: [f64; L],
    kpe: [f64; L],
    exp_kpe: [f64; L],
    e_toe: [f64; L],
    k_lin: [f64; L],
    e0t: [f64; L],
    af: [f64; L],
    flen: [f64; L],
    damping: [f64; L],
    vmax: [f64; L],
    vmax0: [f64; L],
    tau_act: [f64; L],
    tau_deact: [f64; L],
    // subexpressions that depend on the muscle only, computed by the same
    // operations as inline: 1 + e0M, kPE/e0M, 1 + 1/af, 2 + 2/af, flen - 1, eps/af
    one_e0m: [f64; L],
    kpe_e0m: [f64; L],
    two_af: [f64; L],
    flen1: [f64; L],
    eps_af: [f64; L],
}

/// The derivatives and switching functions of every lane.
#[derive(Debug, Clone, Copy)]
pub struct Rates<const L: usize> {
    /// (da/dt, dlM/dt) of lane i: `d[0][i]`, `d[1][i]`, with the
    /// muscle-width floor of `simulate`.
    pub d: [[f64; L]; 2],
    /// `simulate::switches_of` at lane i's state: `g[k][i]`.
    pub g: [[f64; L]; NSWITCH],
    /// The state is in the domain (finite, fiber length > 0).
    pub ok: [bool; L],
}

/// One polynomial piece of an input signal per lane, evaluated as
/// `signal::Signal::value_in` / `derivative_in` do (same operations).
#[derive(Debug, Clone, Copy)]
pub struct PieceLanes<const L: usize> {
    /// The piece's start time (`s = t - t0`), and whether the signal is
    /// constant (`s = 0`).
    t0: [f64; L],
    constant: [bool; L],
    c: [[f64; L]; 4],
}

impl<const L: usize> Default for PieceLanes<L> {
    fn default() -> Self {
        PieceLanes { t0: [0.0; L], constant: [true; L], c: [[0.0; L]; 4] }
    }
}

impl<const L: usize> PieceLanes<L> {
    /// Lane `i` gets piece `k` of `sig`.
    pub fn set(&mut self, i: usize, sig: &crate::signal::Signal, k: usize) {
        let constant = sig.kind == crate::signal::Kind::Constant;
        self.constant[i] = constant;
        self.t0[i] = if constant { 0.0 } else { sig.times[k] };
        for j in 0..4 {
            self.c[j][i] = sig.coef[k][j];
        }
    }

    /// Lane `i` gets the constant `v`.
    pub fn set_constant(&mut self, i: usize, v: f64) {
        self.constant[i] = true;
        self.t0[i] = 0.0;
        self.c[0][i] = v;
        for j in 1..4 {
            self.c[j][i] = 0.0;
        }
    }

    /// Value and derivative of every lane's piece at `t`.
    #[inline(always)]
    pub fn eval(&self, t: &[f64; L]) -> ([f64; L], [f64; L]) {
        let (mut v, mut dv) = ([0.0; L], [0.0; L]);
        for i in 0..L {
            let s = if self.constant[i] { 0.0 } else { t[i] - self.t0[i] };
            let c = [self.c[0][i], self.c[1][i], self.c[2][i], self.c[3][i]];
            v[i] = c[0] + s * (c[1] + s * (c[2] + s * c[3]));
            dv[i] = c[1] + s * (2.0 * c[2] + s * 3.0 * c[3]);
        }
        (v, dv)
    }
}

impl<const L: usize> Default for MuscleLanes<L> {
    fn default() -> Self {
        let z = [0.0; L];
        let o = [1.0; L];
        MuscleLanes {
            l0: o,
            w: z,
            lts: o,
            kshape_active: o,
            e0m: o,
            kpe: o,
            exp_kpe: o,
            e_toe: o,
            k_lin: o,
            e0t: o,
            af: o,
            flen: [2.0; L],
            damping: z,
            vmax: o,
            vmax0: o,
            tau_act: o,
            tau_deact: o,
            one_e0m: o,
            kpe_e0m: o,
            two_af: o,
            flen1: o,
            eps_af: o,
        }
    }
}

impl<const L: usize> MuscleLanes<L> {
    /// Lane `i` gets muscle `m`.
    pub fn set(&mut self, i: usize, m: &Muscle) {
        let p = &m.p;
        self.l0[i] = p.optimal_fiber_length;
        self.w[i] = m.muscle_width;
        self.lts[i] = p.tendon_slack_length;
        self.kshape_active[i] = p.kshape_active;
        self.e0m[i] = p.fmax_muscle_strain;
        self.kpe[i] = p.kshape_passive;
        self.exp_kpe[i] = m.exp_kshape_passive;
        self.e_toe[i] = m.toe_strain;
        self.k_lin[i] = m.k_lin;
        self.e0t[i] = p.fmax_tendon_strain;
        self.af[i] = p.af;
        self.flen[i] = p.flen;
        self.damping[i] = p.damping;
        self.vmax[i] = p.vmax;
        self.vmax0[i] = p.vmax0;
        self.tau_act[i] = p.activation_time_constant;
        self.tau_deact[i] = p.deactivation_time_constant;
        self.one_e0m[i] = 1.0 + p.fmax_muscle_strain;
        self.kpe_e0m[i] = p.kshape_passive / p.fmax_muscle_strain;
        self.two_af[i] = 2.0 + 2.0 / p.af;
        self.flen1[i] = p.flen - 1.0;
        self.eps_af[i] = EPSILON / p.af;
    }

    /// A state and inputs of lane `i` at which every quantity is a normal
    /// number (for idle lanes): ((a, lM), (u, lMT)).
    pub fn benign_state(&self, i: usize) -> ([f64; 2], (f64, f64)) {
        let (l0, w) = (self.l0[i], self.w[i]);
        let lm = if l0 > w { l0 } else { 2.0 * w };
        ([0.5, lm], (0.5, self.lts[i] + lm))
    }

    /// The state derivatives and switching functions of every lane at
    /// excitation `u`, state `y` = (a, lM), muscle-tendon length and speed.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
    #[inline(always)]
    pub fn rates(&self, u: &[f64; L], y: &[[f64; L]; 2], lmt: &[f64; L], vmt: &[f64; L]) -> Rates<L> {
        let mut o = Rates { d: [[0.0; L]; 2], g: [[0.0; L]; NSWITCH], ok: [false; L] };
        for i in 0..L {
            let (a, lm) = (y[0][i], y[1][i]);
            o.ok[i] = lm > 0.0 && lm.is_finite() && a.is_finite();
            let (l0, w) = (self.l0[i], self.w[i]);
            // muscle::fiber_kinetics
            let norm_fiber_length = lm / l0;
            let x = if lm == 0.0 { 0.0 } else { w / lm };
            let cos_alpha = if x <= 0.0 {
                1.0
            } else if x >= 1.0 {
                0.0
            } else {
                (1.0 - x * x).sqrt()
            };
            let tendon_length = lmt[i] - lm * cos_alpha;
            let e = tendon_length / self.lts[i] - 1.0;
            // curves::tendon_force_length_with
            let e_toe = self.e_toe[i];
            let fse = if e > e_toe {
                self.k_lin[i] * (e - e_toe) + FTOE
            } else if e > 0.0 {
                FTOE * (exp_polynomial(KTOE * e / e_toe) - 1.0) / (KTOE.exp() - 1.0)
            } else {
                0.0
            } + TENDON_FLOOR * (1.0 + e);
            // curves::active_force_length
            let xn = norm_fiber_length;
            let fl = exp_polynomial(-((xn - 1.0) * (xn - 1.0)) / self.kshape_active[i]);
            let af_a = if a < EPSILON { EPSILON } else { a };
            let fa = af_a * fl;
            // curves::passive_force_length_with
            let (e0, k) = (self.e0m[i], self.kpe[i]);
            let fpe = if xn > self.one_e0m[i] {
                1.0 + self.kpe_e0m[i] * (xn - self.one_e0m[i])
            } else {
                exp_polynomial(k * (xn - 1.0) / e0) / self.exp_kpe[i]
            };
            let fce = fse / cos_alpha - fpe;
            // curves::force_velocity_inverse (each branch's formula only in its branch)
            let (af, flen, d) = (self.af[i], self.flen[i], self.damping[i]);
            let two_af = self.two_af[i];
            let flen1 = self.flen1[i];
            let g0 = EXTRAP * fa * flen;
            let v_norm = if fce < fa {
                if fce < 0.0 {
                    let fv0 = -fa / (fa + d); // shortening(0)
                    let fv1 = (EPSILON - fa) / (fa + self.eps_af[i] + d); // shortening(eps)
                    fv0 + fce / (EPSILON / (fv1 - fv0))
                } else {
                    (fce - fa) / (fa + fce / af + d)
                }
            } else if fce < g0 {
                (fce - fa) / (two_af * (fa * flen - fce) / flen1 + d)
            } else {
                let gv0 = (g0 - fa) / (two_af * (fa * flen - g0) / flen1 + d);
                let g1 = (EXTRAP + EPSILON) * fa * flen;
                let gv1 = (g1 - fa) / (two_af * (fa * flen - g1) / flen1 + d);
                gv0 + ((gv1 - gv0) / (g1 - g0)) * (fce - g0)
            };
            // muscle::max_contraction_velocity
            let vmax_l0 =
                (if a < 1.0 { self.vmax0[i] + a * (self.vmax[i] - self.vmax0[i]) } else { self.vmax[i] }) * l0;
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
            o.d[1][i] = if lm <= w && velocity < 0.0 { 0.0 } else { velocity };
            // muscle::activation_rate
            let ua = u[i] - a;
            o.d[0][i] = ua / if u[i] >= a { self.tau_act[i] } else { self.tau_deact[i] };
            // simulate::switches_of
            let fce_k = if singular { f64::NAN } else { fce };
            let g = [
                fce_k - fa,
                fce_k,
                fce_k - EXTRAP * fa * flen,
                e / self.e0t[i],
                e / e_toe - 1.0,
                xn - self.one_e0m[i],
                ua,
                a / EPSILON - 1.0,
                a - 1.0,
                if w > 0.0 { w / lm - 1.0 } else { f64::NAN },
            ];
            for k in 0..NSWITCH {
                o.g[k][i] = g[k];
            }
        }
        o
    }
}
