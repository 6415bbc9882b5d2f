//! `L` `"opensim4"` muscles side by side: [`MuscleLanes::rates`] is
//! [`super::muscle::fiber_kinetics`], [`super::muscle::fiber_velocity`] and
//! [`super::muscle::activation_rate`], branch by branch, written without
//! branches so that the compiler vectorizes it, with
//! [`crate::fastmath::exp_polynomial`] for `exp` (within 2 ulp) and products
//! with per-muscle reciprocals where `muscle.rs` divides by a constant. It
//! agrees with `muscle.rs` to about 1e-13 relative (tested); a lane's bits
//! do not depend on the other lanes or on the vector width.
//!
//! The switching functions (zero at the model's kinks, `docs/opensim4.md`):
//!
//! | k | function | kink |
//! |---|---|---|
//! | 0 | F - a f_AL | fiber velocity 0: the slope of v(F) halves (§6) |
//! | 1 | F | the concentric extrapolation below F = 0 |
//! | 2 | F - theta F_len a f_AL | the eccentric extrapolation |
//! | 3 | eps / eps_0^T | tendon slack (§4) |
//! | 4 | eps / eps_toe - 1 | tendon toe to linear (C1 only) |
//! | 5 | l / l_o - 1 | passive onset (§5) |
//! | 6 | u - a_bar | activation vs deactivation time constant (§2) |
//! | 7 | a / a_min - 1 | the activation clamp below |
//! | 8 | a - 1 | the activation clamp above |
//! | 9 | l / l_min - 1 | the fiber-length clamp and the fiber clamp (§3); NaN if l_min = 0 |
#![allow(clippy::needless_range_loop, clippy::manual_clamp)] // index loops over lanes; NaN-aware selects

use super::curves::{EXP_KTOE_1, FTOE, KTOE};
use super::muscle::Muscle;
use crate::fastmath::exp_polynomial;
use crate::formulation::LaneKernel;
use crate::lanes::{Rates, NSWITCH};

/// `L` muscles' constants, one array per quantity.
#[derive(Debug, Clone, Copy)]
pub struct MuscleLanes<const L: usize> {
    l0: [f64; L],
    lts: [f64; L],
    lmin: [f64; L],
    height: [f64; L],
    sin_max: [f64; L],
    cos_max: [f64; L],
    pennated: [bool; L],
    e_toe: [f64; L],
    k_lin: [f64; L],
    pub(crate) amin: [f64; L],
    af: [f64; L],
    flen: [f64; L],
    theta: [f64; L],
    vmax_l0: [f64; L],
    /// 1/l0, 1/lts, KTOE/eps_toe, 1/gamma, kPE/eps0M, 1/(exp(kPE) - 1), 1/eps0T, 1/eps_toe, 1/amin, 1/lmin
    inv_l0: [f64; L],
    inv_lts: [f64; L],
    ktoe_e_toe: [f64; L],
    inv_kshape_active: [f64; L],
    kpe_e0m: [f64; L],
    inv_exp_kpe_1: [f64; L],
    inv_e0t: [f64; L],
    inv_e_toe: [f64; L],
    inv_amin: [f64; L],
    inv_lmin: [f64; L],
    /// 1/af, (2 + 2/af) / (flen - 1), 1/tau_act, 1/tau_deact
    inv_af: [f64; L],
    c_len: [f64; L],
    pub(crate) inv_tau_act: [f64; L],
    pub(crate) tau_deact_inv: [f64; L],
}

impl<const L: usize> Default for MuscleLanes<L> {
    /// OpenSim 4.6's default muscle in every lane.
    fn default() -> Self {
        let m = Muscle::new(&super::params::MuscleParams::default());
        let z = [0.0; L];
        let mut ml = MuscleLanes {
            l0: z,
            lts: z,
            lmin: z,
            height: z,
            sin_max: z,
            cos_max: z,
            pennated: [false; L],
            e_toe: z,
            k_lin: z,
            amin: z,
            af: z,
            flen: z,
            theta: z,
            vmax_l0: z,
            inv_l0: z,
            inv_lts: z,
            ktoe_e_toe: z,
            inv_kshape_active: z,
            kpe_e0m: z,
            inv_exp_kpe_1: z,
            inv_e0t: z,
            inv_e_toe: z,
            inv_amin: z,
            inv_lmin: z,
            inv_af: z,
            c_len: z,
            inv_tau_act: z,
            tau_deact_inv: z,
        };
        for i in 0..L {
            LaneKernel::set(&mut ml, i, &m);
        }
        ml
    }
}

impl<const L: usize> LaneKernel<L, Muscle> for MuscleLanes<L> {
    fn set(&mut self, i: usize, m: &Muscle) {
        let p = &m.p;
        self.l0[i] = p.optimal_fiber_length;
        self.lts[i] = p.tendon_slack_length;
        self.lmin[i] = m.min_fiber_length;
        self.height[i] = m.height;
        self.sin_max[i] = m.sin_max;
        self.cos_max[i] = m.cos_max;
        self.pennated[i] = m.pennated;
        self.e_toe[i] = m.toe_strain;
        self.k_lin[i] = m.k_lin;
        self.amin[i] = p.minimum_activation;
        self.af[i] = p.af;
        self.flen[i] = p.flen;
        self.theta[i] = p.fv_linear_extrap_threshold;
        self.vmax_l0[i] = p.max_contraction_velocity * p.optimal_fiber_length;
        self.inv_l0[i] = 1.0 / p.optimal_fiber_length;
        self.inv_lts[i] = 1.0 / p.tendon_slack_length;
        self.ktoe_e_toe[i] = KTOE / m.toe_strain;
        self.inv_kshape_active[i] = 1.0 / p.kshape_active;
        self.kpe_e0m[i] = p.kshape_passive / p.fmax_muscle_strain;
        self.inv_exp_kpe_1[i] = 1.0 / (m.exp_kshape_passive - 1.0);
        self.inv_e0t[i] = 1.0 / p.fmax_tendon_strain;
        self.inv_e_toe[i] = 1.0 / m.toe_strain;
        self.inv_amin[i] = 1.0 / p.minimum_activation;
        self.inv_lmin[i] = if m.min_fiber_length > 0.0 {
            1.0 / m.min_fiber_length
        } else {
            f64::NAN
        };
        self.inv_af[i] = 1.0 / p.af;
        self.c_len[i] = (2.0 + 2.0 / p.af) / (p.flen - 1.0);
        self.inv_tau_act[i] = 1.0 / p.activation_time_constant;
        self.tau_deact_inv[i] = 1.0 / p.deactivation_time_constant;
    }

    fn benign_state(&self, i: usize) -> ([f64; 2], (f64, f64)) {
        let lm = if self.l0[i] > 1.5 * self.lmin[i] {
            self.l0[i]
        } else {
            2.0 * self.lmin[i]
        };
        ([0.5, lm], (0.5, self.lts[i] + lm))
    }

    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
    #[inline(always)]
    fn rates(&self, u: &[f64; L], y: &[[f64; L]; 2], lmt: &[f64; L], _vmt: &[f64; L]) -> Rates<L> {
        const TOE_SCALE: f64 = FTOE / EXP_KTOE_1;
        let mut o = Rates {
            d: [[0.0; L]; 2],
            g: [[0.0; L]; NSWITCH],
            ok: [false; L],
        };
        for i in 0..L {
            let (a_state, l_state) = (y[0][i], y[1][i]);
            o.ok[i] = l_state > 0.0 && l_state.is_finite() && a_state.is_finite();
            // curves::clamp_activation, and the fiber-length clamp
            let amin = self.amin[i];
            let a = if a_state < amin {
                amin
            } else if a_state > 1.0 {
                1.0
            } else {
                a_state
            };
            let lmin = self.lmin[i];
            let l = if l_state < lmin { lmin } else { l_state };
            let xn = l * self.inv_l0[i];
            // Muscle::pennation (cos only)
            let x = self.height[i] / l;
            let inside = l > lmin && x < self.sin_max[i];
            let cos = if !self.pennated[i] {
                1.0
            } else if inside {
                (1.0 - x * x).sqrt()
            } else {
                self.cos_max[i]
            };
            let e = (lmt[i] - l * cos) * self.inv_lts[i] - 1.0;
            // the domain: a tendon of length >= 0 (strain >= -1)
            o.ok[i] &= e >= -1.0;
            // curves::tendon_force_length_with
            let e_toe = self.e_toe[i];
            let fse = if e > e_toe {
                self.k_lin[i] * (e - e_toe) + FTOE
            } else if e > 0.0 {
                TOE_SCALE * (exp_polynomial(self.ktoe_e_toe[i] * e) - 1.0)
            } else {
                0.0
            };
            // curves::active_force_length, passive_force_length_with
            let fal = exp_polynomial(-((xn - 1.0) * (xn - 1.0)) * self.inv_kshape_active[i]);
            let fpe = if xn > 1.0 {
                (exp_polynomial(self.kpe_e0m[i] * (xn - 1.0)) - 1.0) * self.inv_exp_kpe_1[i]
            } else {
                0.0
            };
            let force = fse / cos - fpe;
            // curves::force_velocity_inverse
            let a_fal = a * fal;
            let g = 0.25 + 0.75 * a;
            let (flen, c_len, inv_af) = (self.flen[i], self.c_len[i], self.inv_af[i]);
            let f_high = self.theta[i] * flen * a_fal;
            let inside_fv = force > 0.0 && force < f_high;
            let f0 = if inside_fv {
                force
            } else if force <= 0.0 {
                0.0
            } else {
                f_high
            };
            let concentric = f0 <= a_fal;
            let (b, db) = if concentric {
                (a_fal + f0 * inv_af, inv_af)
            } else {
                (c_len * (a_fal * flen - f0), -c_len)
            };
            let q = g * (f0 - a_fal);
            let v0 = q / b;
            let v_norm = if inside_fv {
                v0
            } else {
                v0 + (g / b - q * db / (b * b)) * (force - f0)
            };
            // muscle::fiber_velocity: the unilateral fiber clamp
            let clamped = l_state <= lmin && v_norm <= 0.0;
            o.d[1][i] = if clamped {
                0.0
            } else {
                v_norm * self.vmax_l0[i]
            };
            // curves::activation_rate
            let ua = u[i] - a;
            let s = 0.5 + 1.5 * a;
            o.d[0][i] = if u[i] > a {
                ua * self.inv_tau_act[i] / s
            } else {
                ua * self.tau_deact_inv[i] * s
            };
            let g = [
                force - a_fal,
                force,
                force - f_high,
                e * self.inv_e0t[i],
                e * self.inv_e_toe[i] - 1.0,
                xn - 1.0,
                ua,
                a_state * self.inv_amin[i] - 1.0,
                a_state - 1.0,
                l_state * self.inv_lmin[i] - 1.0,
            ];
            for k in 0..NSWITCH {
                o.g[k][i] = g[k];
            }
        }
        o
    }
}
