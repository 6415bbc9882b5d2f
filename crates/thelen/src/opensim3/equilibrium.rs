//! The initial equilibrium of an OpenSim 3.x muscle, two ways.
//!
//! * thelen's isometric fiber length: `"opensim4"`'s rule
//!   ([`crate::opensim4::equilibrium::equilibrium_fiber_length`]); it depends on
//!   the fiber alone, which 3.x and 4.x compute the same way.
//! * OpenSim's own initialisation ([`opensim_equilibrium`]):
//!   `Thelen2003Muscle::computeInitialFiberEquilibrium` and `initMuscleState`
//!   of OpenSim 3.0-3.3 (`docs/opensim3.md` §4), which differ from 4.x's
//!   (`docs/opensim4.md` §7): full Newton steps from a first velocity
//!   guess that puts all of the speed in the fiber, 200 iterations, a stop
//!   after 10 hits of the minimum fiber length, an unclamped force-velocity
//!   inverse that gives 0 where it fails, and on failure not an error but
//!   the optimal fiber length (OpenSim printed a warning and went on).
//!
//! Where 3.x draws a random number (a Newton step on a flat residual,
//! `|d| <= SignificantReal`: `lce += 0.5 l_o (2 rand()/RAND_MAX - 1)`),
//! thelen draws from [`MsvcRand`], the C runtime generator of OpenSim 3.x's
//! released Windows builds, seeded with 1 (the C standard's initial seed)
//! at every initialisation: deterministic, and what a fresh OpenSim
//! 3.x process on Windows drew for its first muscle.

use crate::opensim4::curves::{
    active_force_length, active_force_length_slope, clamp_activation,
    passive_force_length_slope_with, passive_force_length_with, tendon_force_length_slope_with,
    tendon_force_length_with,
};
use crate::opensim4::equilibrium::{OpenSimEquilibrium, OpenSimStatus};
use crate::opensim4::params::SIGNIFICANT_REAL;
use crate::opensim4::Muscle as Muscle4;

/// OpenSim 3.x's iteration cap of `initMuscleState`.
pub const OPENSIM3_MAX_ITERATIONS: u32 = 200;
/// The hits of the minimum fiber length after which 3.x stops.
pub const OPENSIM3_MAX_FLOOR_HITS: u32 = 10;
/// The iteration cap of 3.x's force-velocity inverse in the initialisation.
pub const FV_MAX_ITERATIONS: u32 = 100;

/// The Microsoft C runtime's `rand()` (RAND_MAX 32767): x <- 214013 x + 2531011
/// (mod 2^32), returning bits 16-30.
#[derive(Debug, Clone, Copy)]
pub struct MsvcRand(u32);

impl MsvcRand {
    /// RAND_MAX of the Microsoft C runtime.
    pub const RAND_MAX: u32 = 32767;
    /// The generator as `srand(1)` (or no `srand`) leaves it.
    pub fn new() -> Self {
        MsvcRand(1)
    }
    /// The next `rand()`.
    pub fn next_value(&mut self) -> u32 {
        self.0 = self.0.wrapping_mul(214013).wrapping_add(2531011);
        (self.0 >> 16) & 0x7fff
    }
}

impl Default for MsvcRand {
    fn default() -> Self {
        MsvcRand::new()
    }
}

/// 3.x `calcfvInv`: the force-velocity multiplier by 4.x's Newton
/// iteration, **not** clamped at 0, or None where it does not converge
/// (3.x then uses 0 in the initialisation).
pub use crate::opensim4::curves::force_velocity_unclamped as force_velocity_3x;

/// `computeInitialFiberEquilibrium` of OpenSim 3.0-3.3 at activation
/// `activation` (clamped to [a_min, 1]: 3.x writes the clamped value back
/// into the activation state), muscle-tendon length and speed. Status:
/// `Converged`; `MinimumLength` (the loop ended without converging, not
/// at its iteration cap: the fiber at l_min, as 3.x sets it with a
/// message); `Failed` (200 iterations: 3.x warns and sets the optimal
/// fiber length and a tendon force of 0, which `fiber_length` and
/// `tendon_force` then are).
pub fn opensim_equilibrium(
    m: &Muscle4,
    activation: f64,
    mtu_length: f64,
    mtu_speed: f64,
) -> OpenSimEquilibrium {
    let p = &m.p;
    let ma = clamp_activation(activation, p.minimum_activation);
    let (ml, dml) = (mtu_length, mtu_speed);
    let (lts, l0, f_max, h) = (
        p.tendon_slack_length,
        p.optimal_fiber_length,
        p.max_isometric_force,
        m.height,
    );
    let tol = (1e-8 * f_max).max(10.0 * SIGNIFICANT_REAL);
    let vmax_l0 = p.max_contraction_velocity * l0;
    let lmin = m.min_fiber_length;
    let mut rand = MsvcRand::new();
    // the first guess: a tendon 1% longer than slack (calcFiberLength)
    let mut tl = 1.01 * lts;
    let mut lce = if ml - tl >= lmin * m.cos_max {
        (h * h + (ml - tl) * (ml - tl)).sqrt()
    } else {
        lmin
    };
    let (_, mut sin, mut cos) = m.pennation(lce);
    let mut tl_n = tl / lts;
    let mut lce_n = lce / l0;
    let mut dlce_n = dml * cos / vmax_l0; // all of the speed in the fiber
    let (mut iter, mut ctr, mut ferr) = (0u32, 0u32, 1.0f64);
    let (mut fse, mut fpe) = (0.0, 0.0);
    while ferr.abs() > tol && iter < OPENSIM3_MAX_ITERATIONS && ctr < OPENSIM3_MAX_FLOOR_HITS {
        fse = tendon_force_length_with(tl_n - 1.0, m.toe_strain, m.k_lin);
        let fal = active_force_length(lce_n, p.kshape_active);
        fpe = passive_force_length_with(
            lce_n,
            p.fmax_muscle_strain,
            p.kshape_passive,
            m.exp_kshape_passive,
        );
        let fv = force_velocity_3x(
            dlce_n,
            ma,
            fal,
            p.af,
            p.flen,
            p.fv_linear_extrap_threshold,
            tol,
            FV_MAX_ITERATIONS,
        )
        .unwrap_or(0.0);
        let fm = (ma * fal * fv + fpe) * f_max;
        ferr = fm * cos - fse * f_max;
        let dfal = active_force_length_slope(lce_n, p.kshape_active);
        let dfpe = passive_force_length_slope_with(
            lce_n,
            p.fmax_muscle_strain,
            p.kshape_passive,
            m.exp_kshape_passive,
        );
        let dfse = tendon_force_length_slope_with(tl_n - 1.0, m.toe_strain, m.k_lin);
        let dfm = ((ma * fv) * dfal + dfpe) * f_max / l0;
        let (h2, l2) = (h * h, lce * lce);
        let dfmat_dlce = dfm * cos + fm * h2 / (l2 * lce * (1.0 - h2 / l2).sqrt());
        let dfmat_dlce_at = dfmat_dlce * cos;
        let dft_dtl = dfse * f_max / lts;
        let x = h / lce;
        let dphi_dlce = -h / (l2 * (1.0 - x * x).sqrt());
        let dft_dlce = dfse * (-cos + lce * sin * dphi_dlce) * f_max / lts;
        if ferr.abs() > tol {
            let d = dfmat_dlce - dft_dlce;
            if d.abs() > SIGNIFICANT_REAL {
                lce -= ferr / d;
            } else {
                let r = rand.next_value() as f64 / MsvcRand::RAND_MAX as f64;
                lce += 0.5 * l0 * (2.0 * r - 1.0);
            }
            if lce < lmin {
                ctr += 1;
                lce = lmin;
            }
            (_, sin, cos) = m.pennation(lce);
            tl = ml - lce * cos;
            lce_n = lce / l0;
            tl_n = tl / lts;
            let dtl = if (dfmat_dlce_at + dft_dtl).abs() > SIGNIFICANT_REAL && tl > lts {
                dfmat_dlce_at / (dfmat_dlce_at + dft_dtl) * dml
            } else {
                dml
            };
            dlce_n = (dml - dtl) * cos / vmax_l0;
        }
        iter += 1;
    }
    if ferr.abs() < tol {
        let _ = fpe;
        return OpenSimEquilibrium {
            fiber_length: lce,
            tendon_force: fse * f_max,
            residual: ferr,
            iterations: iter,
            status: OpenSimStatus::Converged,
        };
    }
    if iter < OPENSIM3_MAX_ITERATIONS {
        let (_, _, cos) = m.pennation(lmin);
        let fse = tendon_force_length_with((ml - lmin * cos) / lts - 1.0, m.toe_strain, m.k_lin);
        return OpenSimEquilibrium {
            fiber_length: lmin,
            tendon_force: fse * f_max,
            residual: ferr,
            iterations: iter,
            status: OpenSimStatus::MinimumLength,
        };
    }
    OpenSimEquilibrium {
        fiber_length: l0,
        tendon_force: 0.0,
        residual: ferr,
        iterations: iter,
        status: OpenSimStatus::Failed,
    }
}
