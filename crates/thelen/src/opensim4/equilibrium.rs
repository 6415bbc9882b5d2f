//! The initial equilibrium of an `"opensim4"` muscle, two ways.
//!
//! # The isometric fiber length ([`equilibrium_fiber_length`], thelen's rule)
//! For activation `a` (clamped to [a_min, 1]) and muscle-tendon length
//! `lMT`, the fiber is isometric where the velocity-dependent active force
//! equals `a f_AL` (`docs/opensim4.md` §6: v(F) = 0 exactly at F = A), i.e.
//! at a root of
//!
//! ```text
//! r(l) = f_SE(eps(l)) - cos(phi(l)) (a f_AL(l) + f_PE(l)),   l in [l_min, hi]
//! ```
//!
//! with `hi` the fiber length at which the tendon length is 0. `r > 0`
//! lengthens the fiber, `r < 0` shortens it. The rule is the opensim2
//! formulation's (`crate::equilibrium`): **the stable equilibrium in whose
//! basin the optimal fiber length lies**, with one addition for the fiber
//! clamp (§3):
//! * `x0 = clamp(l_o, l_min, hi)`; `r(x0) = 0`: `x0`.
//! * `r(x0) < 0`: on `[l_min, l_o]` `f_SE(eps(l))` decreases and
//!   `cos(phi)`, `f_AL` increase (`f_PE = 0`), so `r` is strictly
//!   decreasing there and has at most one root: it is the answer. If
//!   `r(l_min) <= 0` there is none: the fiber shortens until the fiber
//!   clamp holds it at `l_min`, which is then the answer (a rest state,
//!   not a root: OpenSim's own initialisation ends there too, with a
//!   warning); [`Equilibrium::clamped`] says so.
//! * `r(x0) > 0`: the first `+` to `-` sign change of `r` right of `x0`
//!   (one exists: `r(hi) < 0`). Stretches where `s(l) = f_SE - a - f_PE`
//!   (a lower bound of `r`, strictly decreasing) is positive are skipped,
//!   the rest is scanned in steps of at most [`SCAN_STEP`]` l_o` (two roots
//!   closer together than that may be stepped over).
//!
//! Each root is refined by the Illinois variant of regula falsi to a
//! bracket at most 4 ulp wide.
//!
//! # OpenSim's own initialisation ([`opensim_equilibrium`])
//! `Thelen2003Muscle::computeInitialFiberEquilibrium` of OpenSim 4.6
//! (§7): Newton's method with backtracking on the force residual, the
//! force-velocity multiplier estimated from `mtu_speed` shared between
//! fiber and tendon by their stiffnesses, 20 iterations, the tolerance
//! `max(1e-8 F_max, 10 SignificantReal)` newtons. It does not find an
//! isometric state when `mtu_speed != 0` (the fiber then moves), and it
//! may fail where an equilibrium exists: it is there to reproduce
//! OpenSim's starting states, failures included.

use super::curves::{
    active_force_length, active_force_length_slope, clamp_activation, force_velocity,
    passive_force_length_slope_with, passive_force_length_with, tendon_force_length_slope_with,
    tendon_force_length_with,
};
use super::muscle::Muscle;
use super::params::SIGNIFICANT_REAL;
use crate::error::ThelenError;

/// The resolution of the scan for the first stable root, in optimal fiber lengths.
pub const SCAN_STEP: f64 = 0.05;
/// The most refinement iterations inside a bracket.
pub const MAX_ITERATIONS: u32 = 200;
/// The most scan steps (a guard, as `crate::equilibrium::MAX_SCAN_STEPS`:
/// reached only for absurd muscle-tendon lengths, 5,000 optimal fiber
/// lengths of scan; the search then ends in `NoEquilibrium`).
pub const MAX_SCAN_STEPS: u32 = 100_000;

/// The isometric fiber length, and whether the fiber clamp holds it at l_min.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    pub fiber_length: f64,
    pub clamped: bool,
    pub evaluations: u32,
}

/// The residual r(l) at a clamped activation `a` (see the module docs).
#[inline]
pub fn residual(m: &Muscle, a: f64, fiber_length: f64, mtu_length: f64) -> f64 {
    let p = &m.p;
    let l = fiber_length.max(m.min_fiber_length);
    let (_, _, cos) = m.pennation(l);
    let e = (mtu_length - l * cos) / p.tendon_slack_length - 1.0;
    let xn = l / p.optimal_fiber_length;
    let fse = tendon_force_length_with(e, m.toe_strain, m.k_lin);
    let fal = active_force_length(xn, p.kshape_active);
    let fpe = passive_force_length_with(
        xn,
        p.fmax_muscle_strain,
        p.kshape_passive,
        m.exp_kshape_passive,
    );
    fse - cos * (a * fal + fpe)
}

/// s(l) = f_SE - a - f_PE <= r(l), strictly decreasing in l.
fn lower_bound(m: &Muscle, a: f64, l: f64, mtu_length: f64) -> f64 {
    let p = &m.p;
    let (_, _, cos) = m.pennation(l);
    let e = (mtu_length - l * cos) / p.tendon_slack_length - 1.0;
    let xn = l / p.optimal_fiber_length;
    tendon_force_length_with(e, m.toe_strain, m.k_lin)
        - a
        - passive_force_length_with(
            xn,
            p.fmax_muscle_strain,
            p.kshape_passive,
            m.exp_kshape_passive,
        )
}

/// The fiber length at which the tendon length is 0 (beyond it the tendon would be negative).
fn longest(m: &Muscle, mtu_length: f64) -> f64 {
    let h = m.height;
    let l = (mtu_length * mtu_length + h * h).sqrt();
    if m.pennation(l).2 * l <= mtu_length {
        l
    } else {
        mtu_length / m.cos_max // phi is phi_max there
    }
}

/// thelen's isometric fiber length (the rule above); `NoEquilibrium` where
/// the scan takes more than [`MAX_SCAN_STEPS`] steps or makes no progress.
pub fn equilibrium_fiber_length(
    m: &Muscle,
    activation: f64,
    mtu_length: f64,
) -> Result<Equilibrium, ThelenError> {
    if !activation.is_finite() {
        return Err(ThelenError::InvalidInput {
            field: "activation",
            value: activation,
            expected: "finite",
        });
    }
    if !(mtu_length > 0.0 && mtu_length.is_finite()) {
        return Err(ThelenError::InvalidInput {
            field: "mtu_length",
            value: mtu_length,
            expected: "finite and > 0 m",
        });
    }
    let a = clamp_activation(activation, m.p.minimum_activation);
    let l0 = m.p.optimal_fiber_length;
    let lo = m.min_fiber_length.max(1e-6 * l0);
    let hi = longest(m, mtu_length);
    let mut n = 0u32;
    let mut r = |l: f64| {
        n += 1;
        residual(m, a, l, mtu_length)
    };
    if hi <= lo {
        // even the shortest fiber leaves no room for the tendon
        return Err(ThelenError::NoEquilibrium {
            reason: format!("mtu_length {mtu_length} m is shorter than the shortest fiber's projection (l_min = {lo} m)"),
        });
    }
    let x0 = l0.clamp(lo, hi);
    let r0 = r(x0);
    if r0 == 0.0 {
        return Ok(Equilibrium {
            fiber_length: x0,
            clamped: false,
            evaluations: n,
        });
    }
    if r0 < 0.0 {
        let rlo = r(lo);
        if rlo <= 0.0 {
            // no root above l_min: the fiber clamp holds the fiber there
            if m.min_fiber_length > 0.0 {
                return Ok(Equilibrium {
                    fiber_length: m.min_fiber_length,
                    clamped: true,
                    evaluations: n,
                });
            }
            return Err(ThelenError::NoEquilibrium {
                reason: "the fiber pulls harder than the tendon at every length (the muscle-tendon unit is too short)".into(),
            });
        }
        let root = refine(&mut r, lo, x0, rlo, r0);
        return Ok(Equilibrium {
            fiber_length: root,
            clamped: false,
            evaluations: n,
        });
    }
    // r(x0) > 0: skip where s > 0 proves r > 0, then scan
    let mut a_pt = x0;
    if lower_bound(m, a, x0, mtu_length) > 0.0 {
        let (mut p, mut q) = (x0, hi); // s(p) > 0 >= s(q)
        for _ in 0..200 {
            let mid = 0.5 * (p + q);
            if mid <= p || mid >= q {
                break;
            }
            if lower_bound(m, a, mid, mtu_length) > 0.0 {
                p = mid
            } else {
                q = mid
            }
        }
        a_pt = p;
    }
    let mut ra = r(a_pt);
    if !(ra > 0.0) {
        // roundoff at the skip's end: back to x0
        a_pt = x0;
        ra = r0;
    }
    let step = SCAN_STEP * l0;
    for _ in 0..MAX_SCAN_STEPS {
        let b = (a_pt + step).min(hi);
        let rb = r(b);
        if rb <= 0.0 {
            let root = if rb == 0.0 {
                b
            } else {
                refine(&mut r, a_pt, b, ra, rb)
            };
            return Ok(Equilibrium {
                fiber_length: root,
                clamped: false,
                evaluations: n,
            });
        }
        if b >= hi {
            return Err(ThelenError::NoEquilibrium {
                reason: "no stable root below the fiber length of a zero-length tendon".into(),
            });
        }
        if !(b > a_pt) || rb.is_nan() {
            break; // no progress (a step below the resolution of a_pt) or no answer
        }
        a_pt = b;
        ra = rb;
    }
    Err(ThelenError::NoEquilibrium {
        reason: format!(
            "the scan for a stable root stopped at {a_pt} m after at most {MAX_SCAN_STEPS} steps of {step:e} m \
             (the fiber length of a zero-length tendon is {hi} m)"
        ),
    })
}

/// A root of `r` in [a, b] with r(a) > 0 > r(b), to a bracket of 4 ulp.
fn refine(r: &mut impl FnMut(f64) -> f64, mut a: f64, mut b: f64, mut fa: f64, mut fb: f64) -> f64 {
    let mut side = 0i8;
    for _ in 0..MAX_ITERATIONS {
        if b - a <= 4.0 * f64::EPSILON * b {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let fc = r(c);
        if fc == 0.0 {
            return c;
        }
        if fc < 0.0 {
            b = c;
            fb = fc;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        } else {
            a = c;
            fa = fc;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        }
    }
    // the end with the smaller residual
    if fa.abs() <= fb.abs() {
        a
    } else {
        b
    }
}

/// How OpenSim's initialisation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenSimStatus {
    /// |residual| < tolerance.
    Converged,
    /// Not converged, fiber at its minimum length: OpenSim sets l_min and warns.
    MinimumLength,
    /// Not converged in 20 iterations: OpenSim throws `MuscleCannotEquilibrate`.
    Failed,
}

/// The outcome of [`opensim_equilibrium`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpenSimEquilibrium {
    /// m (NaN when failed)
    pub fiber_length: f64,
    /// N (NaN when failed)
    pub tendon_force: f64,
    /// the last force residual, N
    pub residual: f64,
    pub iterations: u32,
    pub status: OpenSimStatus,
}

/// A formulation with OpenSim's own initialisation (`computeInitialFiberEquilibrium`).
pub trait OpenSimInit: crate::formulation::Formulation {
    /// The OpenSim whose initialisation it is, for messages ("OpenSim 4.6").
    const OPENSIM: &'static str;
    /// Whether a `Failed` status is an error (4.x throws
    /// `MuscleCannotEquilibrate`) or a result (3.x warns and goes on).
    const FAILURE_IS_ERROR: bool;
    /// The initialisation at (activation, muscle-tendon length, speed).
    fn opensim_equilibrium(
        &self,
        activation: f64,
        mtu_length: f64,
        mtu_speed: f64,
    ) -> OpenSimEquilibrium;
}

impl OpenSimInit for Muscle {
    const OPENSIM: &'static str = "OpenSim 4.6";
    const FAILURE_IS_ERROR: bool = true;
    fn opensim_equilibrium(
        &self,
        activation: f64,
        mtu_length: f64,
        mtu_speed: f64,
    ) -> OpenSimEquilibrium {
        opensim_equilibrium(self, activation, mtu_length, mtu_speed)
    }
}

/// OpenSim 4.6's iteration cap.
pub const OPENSIM_MAX_ITERATIONS: u32 = 20;

/// What OpenSim's iteration tracks at a fiber length.
#[derive(Clone, Copy, Default)]
struct Point {
    cos: f64,
    sin: f64,
    tl: f64,
    fse: f64,
    fal: f64,
    fpe: f64,
    xn: f64,
}

/// `Thelen2003Muscle::computeInitialFiberEquilibrium` (OpenSim 4.6), §7.
pub fn opensim_equilibrium(
    m: &Muscle,
    activation: f64,
    mtu_length: f64,
    mtu_speed: f64,
) -> OpenSimEquilibrium {
    let p = &m.p;
    let a = clamp_activation(activation, p.minimum_activation);
    let (lmt, vmt) = (mtu_length, mtu_speed);
    let (lts, l0, f_max, h) = (
        p.tendon_slack_length,
        p.optimal_fiber_length,
        p.max_isometric_force,
        m.height,
    );
    let tol = (1e-8 * f_max).max(10.0 * SIGNIFICANT_REAL);
    let vmax_l0 = p.max_contraction_velocity * l0;
    let lmin = m.min_fiber_length;
    // the position-level quantities at l, with OpenSim's pennation
    let at = |l: f64| -> Point {
        let (_, sin, cos) = m.pennation(l);
        let tl = lmt - l * cos;
        let xn = l / l0;
        Point {
            cos,
            sin,
            tl,
            fse: tendon_force_length_with(tl / lts - 1.0, m.toe_strain, m.k_lin),
            fal: active_force_length(xn, p.kshape_active),
            fpe: passive_force_length_with(
                xn,
                p.fmax_muscle_strain,
                p.kshape_passive,
                m.exp_kshape_passive,
            ),
            xn,
        }
    };
    // the partial derivatives: d(F_M cos phi)/dl, its value along the tendon, dF_T/dl_T, dF_T/dl
    let partials = |l: f64, q: &Point, fv: f64, fm: f64| -> (f64, f64, f64, f64) {
        let dfal = active_force_length_slope(q.xn, p.kshape_active);
        let dfpe = passive_force_length_slope_with(
            q.xn,
            p.fmax_muscle_strain,
            p.kshape_passive,
            m.exp_kshape_passive,
        );
        let dfm = ((a * fv) * dfal + dfpe) * f_max * (1.0 / l0);
        let (h2, l2) = (h * h, l * l);
        let dcos = h2 / (l2 * l * (1.0 - h2 / l2).sqrt());
        let dfmat = dfm * q.cos + fm * dcos;
        let dfse = tendon_force_length_slope_with(q.tl / lts - 1.0, m.toe_strain, m.k_lin);
        let dft_dtl = dfse * (f_max / lts);
        let x = h / l;
        let dphi = -h / (l2 * (1.0 - x * x).sqrt());
        let dtl_dl = -q.cos + l * q.sin * dphi;
        (dfmat, dfmat * q.cos, dft_dtl, dfse * dtl_dl * (f_max / lts))
    };
    // the force-velocity multiplier from the stiffness-shared velocity
    let velocity = |q: &Point, k_fiber_along: f64, k_tendon: f64| -> f64 {
        let vt = if (k_fiber_along + k_tendon).abs() > SIGNIFICANT_REAL && q.tl > lts {
            (k_fiber_along / (k_fiber_along + k_tendon)) * vmt
        } else {
            vmt
        };
        let v = (vmt - vt) * q.cos;
        force_velocity(
            v / vmax_l0,
            a,
            q.fal,
            p.af,
            p.flen,
            p.fv_linear_extrap_threshold,
            tol,
            100,
        )
        .unwrap_or(f64::NAN)
    };
    let error = |q: &Point, fv: f64| -> (f64, f64) {
        let fm = (a * q.fal * fv + q.fpe) * f_max;
        (fm, fm * q.cos - q.fse * f_max)
    };
    // the first guess: a tendon 1% longer than slack
    let mut l = {
        let along = lmt - 1.01 * lts;
        if along < lmin * m.cos_max {
            lmin
        } else {
            (h * h + along * along).sqrt()
        }
    };
    let mut q = at(l);
    let mut fv = 1.0;
    // the first partials use F_M = 0 (they precede the first force evaluation)
    let (_, mut kfat, mut kt, _) = partials(l, &q, fv, 0.0);
    fv = velocity(&q, kfat, kt);
    let (mut fm, mut ferr) = error(&q, fv);
    let (mut dfmat, mut dft_dl);
    (dfmat, kfat, kt, dft_dl) = partials(l, &q, fv, fm);
    let (mut ferr_prev, mut l_prev) = (ferr, l);
    let mut iter = 0;
    while ferr.abs() > tol && iter < OPENSIM_MAX_ITERATIONS {
        let slope = dfmat - dft_dl;
        let mut step = 1.0;
        while ferr.abs() >= ferr_prev.abs() {
            let delta = -step * ferr_prev / slope;
            if delta.abs() > SIGNIFICANT_REAL {
                l = l_prev + delta;
            } else {
                // stagnated: approach from the other side
                // SimTK's sign: 1, -1, or 0 (also for NaN, unlike f64::signum)
                let sign = if delta > 0.0 {
                    1.0
                } else if delta < 0.0 {
                    -1.0
                } else {
                    0.0
                };
                l = l_prev - sign * f64::EPSILON.sqrt();
                step = 0.0;
            }
            if l < lmin {
                l = lmin;
            }
            q = at(l);
            (fm, ferr) = error(&q, fv);
            if step <= f64::EPSILON.sqrt() {
                break;
            }
            step *= 0.5;
        }
        ferr_prev = ferr;
        l_prev = l;
        (dfmat, kfat, kt, dft_dl) = partials(l, &q, fv, fm);
        fv = velocity(&q, kfat, kt);
        iter += 1;
    }
    let _ = (kfat, kt);
    if ferr.abs() < tol {
        return OpenSimEquilibrium {
            fiber_length: l,
            tendon_force: q.fse * f_max,
            residual: ferr,
            iterations: iter,
            status: OpenSimStatus::Converged,
        };
    }
    if l <= lmin {
        let q = at(lmin);
        return OpenSimEquilibrium {
            fiber_length: lmin,
            tendon_force: q.fse * f_max,
            residual: ferr,
            iterations: iter,
            status: OpenSimStatus::MinimumLength,
        };
    }
    OpenSimEquilibrium {
        fiber_length: f64::NAN,
        tendon_force: f64::NAN,
        residual: ferr,
        iterations: iter,
        status: OpenSimStatus::Failed,
    }
}
