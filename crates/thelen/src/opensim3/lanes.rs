//! `L` OpenSim 3.x muscles side by side: [`crate::opensim4::lanes::MuscleLanes`]
//! with the activation rule of [`super::Rule`]. 3.1-3.3 integrate the 4.x
//! ODE at the excitation clamped to [a_min, 1], so their lanes are 4.x's
//! at that excitation (the same bits as `"opensim4"` driven by it); 3.0's
//! activation rate and its switching function (k = 6, u_c - a_hat) replace
//! 4.x's. The fiber's rates and the other switching functions are 4.x's
//! (`crates/thelen/src/opensim4/lanes.rs` lists them).
//!
//! The clamp of the excitation is a kink in time (where the excitation
//! signal crosses a_min, 0 or 1), not in the state: the step-size control
//! handles it as any kink of an input signal.
#![allow(clippy::needless_range_loop)] // index loops over lanes

use std::marker::PhantomData;

use super::muscle::{clamped_excitation_31, Rule};
use super::Muscle;
use crate::formulation::LaneKernel;
use crate::lanes::Rates;
use crate::opensim4::lanes::MuscleLanes as Lanes4;

/// The switching function of the activation rule (`u - a_bar` in 4.x).
const ACTIVATION_SWITCH: usize = 6;

/// `L` muscles' constants: 4.x's, and the rule.
#[derive(Debug, Clone, Copy)]
pub struct MuscleLanes<const L: usize, R> {
    inner: Lanes4<L>,
    rule: PhantomData<R>,
}

impl<const L: usize, R> Default for MuscleLanes<L, R> {
    /// OpenSim 4.6's default muscle in every lane (3.x's defaults are the same).
    fn default() -> Self {
        MuscleLanes {
            inner: Lanes4::default(),
            rule: PhantomData,
        }
    }
}

/// How a rule's lanes compute (a rule's part of [`LaneKernel::rates`]).
pub trait RuleLanes: Rule {
    /// The rates and switching functions of every lane.
    fn rates<const L: usize>(
        inner: &Lanes4<L>,
        u: &[f64; L],
        y: &[[f64; L]; 2],
        lmt: &[f64; L],
        vmt: &[f64; L],
    ) -> Rates<L>;
}

impl RuleLanes for super::V31 {
    #[inline(always)]
    fn rates<const L: usize>(
        inner: &Lanes4<L>,
        u: &[f64; L],
        y: &[[f64; L]; 2],
        lmt: &[f64; L],
        vmt: &[f64; L],
    ) -> Rates<L> {
        let mut u_c = [0.0; L];
        for i in 0..L {
            u_c[i] = clamped_excitation_31(u[i], inner.amin[i]);
        }
        LaneKernel::<L, crate::opensim4::Muscle>::rates(inner, &u_c, y, lmt, vmt)
    }
}

impl RuleLanes for super::V30 {
    #[allow(clippy::manual_clamp)] // NaN-aware selects, as 4.x's lanes
    #[inline(always)]
    fn rates<const L: usize>(
        inner: &Lanes4<L>,
        u: &[f64; L],
        y: &[[f64; L]; 2],
        lmt: &[f64; L],
        vmt: &[f64; L],
    ) -> Rates<L> {
        let mut o = LaneKernel::<L, crate::opensim4::Muscle>::rates(inner, u, y, lmt, vmt);
        for i in 0..L {
            let amin = inner.amin[i];
            let a_state = y[0][i];
            let a = if a_state < amin {
                amin
            } else if a_state > 1.0 {
                1.0
            } else {
                a_state
            };
            let u_c = if u[i] < 0.0 {
                0.0
            } else if u[i] > 1.0 {
                1.0
            } else {
                u[i]
            };
            let a_hat = (a - amin) / (1.0 - amin);
            let s = 0.5 + 1.5 * a_hat;
            let d = u_c - a_hat;
            o.d[0][i] = if u_c > a_hat {
                d * inner.inv_tau_act[i] / s
            } else {
                d * inner.tau_deact_inv[i] / s
            };
            o.g[ACTIVATION_SWITCH][i] = d;
        }
        o
    }
}

impl<const L: usize, R: RuleLanes> LaneKernel<L, Muscle<R>> for MuscleLanes<L, R> {
    #[inline(always)]
    fn set(&mut self, i: usize, m: &Muscle<R>) {
        LaneKernel::<L, crate::opensim4::Muscle>::set(&mut self.inner, i, &m.m);
    }
    fn benign_state(&self, i: usize) -> ([f64; 2], (f64, f64)) {
        LaneKernel::<L, crate::opensim4::Muscle>::benign_state(&self.inner, i)
    }
    #[inline(always)]
    fn rates(&self, u: &[f64; L], y: &[[f64; L]; 2], lmt: &[f64; L], vmt: &[f64; L]) -> Rates<L> {
        R::rates(&self.inner, u, y, lmt, vmt)
    }
}
