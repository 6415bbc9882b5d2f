//! The initial equilibrium: the isometric fiber length.
//!
//! The seed (C. T. John, "Complete Description of the Thelen2003Muscle
//! Model") never says how a simulation starts. `shared/spec/seed-reading.md`
//! ("Other facts", last bullets) states the problem: for a given activation
//! `a` and muscle-tendon length `lMT`, find the fiber length `lM` at which the
//! fiber is isometric, i.e. at which [`crate::muscle::fiber_velocity`] is zero.
//! The inverse force-velocity relation is zero exactly when `Fce = Fa`, with
//! `Fa = max(a, 1e-6) * fl(lM/l0)` (the activation floor
//! [`crate::curves::EPSILON`]) and `Fce = fse / cos(alpha) - fpe`, so the
//! isometric fiber length is a root of the residual
//!
//! ```text
//! r(lM) = fse(eT(lM)) - cos(alpha(lM)) * (Fa(lM) + fpe(lM))
//! lT = lMT - lM cos(alpha),  eT = lT / lTs - 1,  cos(alpha) = sqrt(1 - (w/lM)^2),  w = l0 sin(alpha0)
//! ```
//!
//! computed with the very functions and expressions of `muscle.rs`, so the
//! fiber velocity at the returned length is zero to roundoff.
//!
//! # Facts the solver relies on
//! * `r` is continuous on the search domain `[lo, hi]`, `lo = max(w, 1e-6 l0)`,
//!   `hi = sqrt(lMT^2 + w^2)` (the fiber length at which the tendon has length 0).
//! * `fse(eT(lM))` is strictly decreasing in `lM` (`lM cos(alpha) = sqrt(lM^2 - w^2)`
//!   grows with `lM`, and every piece of the tendon curve grows with strain).
//! * On the ascending limb (`lM <= l0`) `cos(alpha)`, `fl` and `fpe` all grow, so `r`
//!   is strictly decreasing there: at most one root in `(lo, l0]`.
//! * `r(w) = fse(lMT/lTs - 1) > 0` when `w > 0` (`cos(alpha) = 0`) and `r(hi) < 0`
//!   (tendon force 0, fiber force positive): a pennated muscle always has a root.
//!   An unpennated one (`w = 0`) has none when the muscle-tendon unit is so short
//!   that even the shortest fiber pulls harder than the slack tendon: `NoEquilibrium`.
//! * `r >= s := fse - Fa_floor - fpe` (because `cos <= 1`, `fl <= 1`), and `s` is
//!   strictly decreasing: if `s(y) > 0` then `r > 0` on all of `[x, y]` for `x <= y`.
//!   The search uses this to jump over long root-free stretches (huge `lMT`)
//!   without missing a root.
//!
//! # The rule when several roots exist (a design decision)
//! With a weak passive curve, low activation and a compliant tendon, the
//! descending limb can give `r` three roots. The solver returns **the stable
//! equilibrium in whose basin the optimal fiber length lies**: the fiber, started
//! at `l0` and held at fixed `a` and `lMT`, relaxes to it. A root is stable when
//! `r` crosses from `+` to `-` with increasing `lM` (then `d(velocity)/d(lM) < 0`).
//! Concretely, with `x0 = clamp(l0, lo, hi)`:
//! * `r(x0) = 0`: `x0` is the answer.
//! * `r(x0) < 0` (the fiber at `l0` shortens): the root lies in `[lo, x0]` and is
//!   unique there (ascending limb, `x0 <= l0`).
//! * `r(x0) > 0` (the fiber at `l0` lengthens): the answer is the first `+` to `-`
//!   sign change of `r` to the right of `x0`. It is found by a scan whose steps
//!   from a point where `r > 0` are at most [`SCAN_STEP`]` * l0` (0.05 optimal
//!   fiber lengths; Newton-guided steps are shorter, and longer jumps are taken
//!   only where `s > 0` proves `r > 0` throughout). **Resolution:** two sign
//!   changes closer together than `0.05 l0` (a pair of roots within one step)
//!   may be stepped over; every root separated from the previous sign change by
//!   more than that is found.
//! * Unpennated muscle with `r(lo) < 0` and `r(x0) < 0`: the fiber started at `l0`
//!   would shorten to zero length; `l0`'s basin holds no equilibrium. Then the
//!   first stable root to the right of `x0` is returned if there is one (found by
//!   a scan of the same resolution, after an unstable `-` to `+` root); the scan
//!   stops, proving that no root lies further right, as soon as `fse <= fpe`.
//!   With the seed's passive curve this never finds a root, and the answer is
//!   `NoEquilibrium`; only exotic, very weak passive curves have one.
//!
//! A consequence: since `r` is strictly decreasing on `[lo, l0]`, the rule
//! always returns the *shortest* root (it is stable, as `r(lo) > 0`), except in
//! the unpennated fallback just described. The search may start at a cheap
//! first guess (the fiber force at the rigid-tendon fiber length
//! `sqrt((lMT - lTs)^2 + w^2)`, carried by the inverted tendon curve) instead of
//! at `x0`, but only where that is proven to lead to the same root: a guess
//! `y <= x0` always (ascending limb), a guess `y > x0` only when `r` is proven
//! strictly decreasing on `[lo, y]` (`dfse/deT / lTs` above `a * max|dfl/dlM|`,
//! which bounds the only term of `dr/dlM` that can be positive). The same proof
//! lets the scan take Newton steps longer than `0.05 l0`.
//!
//! # Refinement
//! Inside a sign-changing bracket `[a, b]` (`r(a) > 0 > r(b)`) a safeguarded
//! Newton iteration (analytic derivative; bisection whenever the Newton point
//! leaves the bracket or does not halve the step of two iterations ago) always
//! keeps a bracket, so the kinks of the curves (tendon at `eT = 0` and
//! `0.609 eps0T`, passive at `lM/l0 = 1 + eps0M`) cannot make it diverge. It stops
//! when `r == 0` or the bracket is at most `4 * f64::EPSILON * lM` wide: a
//! converged Newton point (correction below `2 eps lM`, or below `1e-8 lM` right
//! after a Newton step that small) is confirmed by one probe `2 eps lM` beyond
//! it, on the far side. Where roundoff in `r` (about 1e-15) hides the sign change
//! over a few ulps, each further probe goes 4 times as far, so the final bracket
//! is then a few tens of ulps at most. At most [`MAX_ITERATIONS`] refinement
//! iterations.
//!
//! Conditioning: with fibers almost perpendicular to the tendon (`lM -> w`, a
//! muscle-tendon unit far shorter than the fiber) `Fce = fse / cos(alpha)`
//! amplifies roundoff, so the fiber velocity at the root is then only small,
//! not zero to roundoff; the bracket is still ulps wide.
//!
//! Cost: about 5 residual evaluations per solve on gait-like states (see
//! `examples/equilibrium.rs`).

use crate::curves::{
    active_force_length, passive_force_length_with, tendon_force_length, EPSILON, FTOE, KLIN_NUMERATOR, KTOE,
    TENDON_FLOOR, TOE_STRAIN_FRACTION,
};
use crate::error::ThelenError;
use crate::muscle::{cos_pennation, Muscle};

/// The shortest fiber length searched, in optimal fiber lengths (unpennated muscle).
pub const MIN_NORM_FIBER_LENGTH: f64 = 1e-6;
/// The resolution of the scan for the first stable root, in optimal fiber lengths.
pub const SCAN_STEP: f64 = 0.05;
/// The most refinement iterations inside a bracket.
pub const MAX_ITERATIONS: u32 = 200;
/// The most scan steps (a guard: reached only for absurd muscle-tendon lengths).
pub const MAX_SCAN_STEPS: u32 = 100_000;

/// The isometric fiber length and the work it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// lM, m.
    pub fiber_length: f64,
    /// The number of evaluations of the residual `r` (and its derivative).
    pub evaluations: u32,
}

/// The isometric fiber length (m) at `activation` and `mtu_length` (m), by the
/// rule of the module documentation.
#[inline]
pub fn equilibrium_fiber_length(m: &Muscle, activation: f64, mtu_length: f64) -> Result<f64, ThelenError> {
    solve(m, activation, mtu_length).map(|e| e.fiber_length)
}

/// The residual `r(lM) = fse - cos(alpha) (max(a, 1e-6) fl + fpe)`, normalized
/// by F0; zero exactly where the fiber is isometric.
pub fn residual(m: &Muscle, activation: f64, fiber_length: f64, mtu_length: f64) -> f64 {
    Problem::new(m, activation, mtu_length).eval(fiber_length).r
}

/// One muscle at fixed activation and muscle-tendon length.
struct Problem<'a> {
    m: &'a Muscle,
    /// max(a, EPSILON), as `force_velocity_inverse` floors it.
    af: f64,
    lmt: f64,
    /// af * max(-dfl/dlM) * lTs * (1 + 1e-9): the tendon slope dfse/deT above
    /// which r is proven strictly decreasing (see `Point::mono`).
    mono_slope: f64,
}

/// The residual and what the search needs at one fiber length.
#[derive(Debug, Clone, Copy)]
struct Point {
    x: f64,
    r: f64,
    dr: f64,
    /// The lower bound s = fse - af - fpe of r (s > 0 proves r > 0 on [.., x]).
    s: f64,
    ds: f64,
    fse: f64,
    fpe: f64,
    /// r is strictly decreasing on [y, x] for every y <= x (see `eval`).
    mono: bool,
}

impl<'a> Problem<'a> {
    #[inline(always)]
    fn new(m: &'a Muscle, activation: f64, mtu_length: f64) -> Self {
        let p = &m.p;
        let af = if activation < EPSILON { EPSILON } else { activation };
        // max over lM of -dfl/dlM = sqrt(2 / (gamma e)) / l0
        let max_dfl = (2.0 / (p.kshape_active * std::f64::consts::E)).sqrt() / p.optimal_fiber_length;
        Problem { m, af, lmt: mtu_length, mono_slope: af * max_dfl * p.tendon_slack_length * (1.0 + 1e-9) }
    }

    /// r, dr/dlM and the bound s at lM = x; the values exactly as `muscle::fiber_velocity`.
    #[inline(always)]
    fn eval(&self, x: f64) -> Point {
        let p = &self.m.p;
        let l0 = p.optimal_fiber_length;
        let w = self.m.muscle_width;
        let lm = x;
        let norm_fiber_length = lm / l0;
        let cos_alpha = cos_pennation(lm, w);
        let tendon_length = self.lmt - lm * cos_alpha;
        let e = tendon_length / p.tendon_slack_length - 1.0;
        let fse = tendon_force_length(e, p.fmax_tendon_strain);
        let fl = active_force_length(norm_fiber_length, p.kshape_active);
        let e0m = p.fmax_muscle_strain;
        let kpe = p.kshape_passive;
        let fpe = passive_force_length_with(norm_fiber_length, e0m, kpe, self.m.exp_kshape_passive);
        let fa = self.af * fl;
        let r = fse - cos_alpha * (fa + fpe);

        // derivatives (they only steer the search; the values above decide)
        let e_toe = TOE_STRAIN_FRACTION * p.fmax_tendon_strain;
        let k_lin = KLIN_NUMERATOR / p.fmax_tendon_strain;
        let dfse_de = TENDON_FLOOR
            + if e > e_toe {
                k_lin
            } else if e > 0.0 {
                // FTOE (exp(k e/e_toe) - 1)/(exp(k) - 1) differentiated, from its value
                let toe = fse - TENDON_FLOOR * (1.0 + e);
                (KTOE / e_toe) * (toe + FTOE / (KTOE.exp() - 1.0))
            } else {
                0.0
            };
        // d(lM cos)/dlM = 1/cos, so deT/dlM = -1/(cos lTs); dcos/dlM = (w/lM)^2 / (lM cos)
        let inv_cos = 1.0 / cos_alpha;
        let de = -inv_cos / p.tendon_slack_length;
        let q = w / lm;
        let dcos = q * q * inv_cos / lm;
        let dfl = fl * (-2.0 * (norm_fiber_length - 1.0) / p.kshape_active) / l0;
        let dfpe = (kpe / e0m) / l0 * if norm_fiber_length > 1.0 + e0m { 1.0 } else { fpe };
        let dfse = dfse_de * de;
        let dr = dfse - (dcos * (fa + fpe) + cos_alpha * (self.af * dfl + dfpe));
        // dr/dlM <= -(dfse/deT)/lTs + af max(-dfl/dlM) (cos <= 1; dcos, fpe' >= 0), and
        // dfse/deT over all strains >= eT(x) (all fiber lengths <= x) is at least
        // min(dfse/deT(eT(x)), k_lin + floor): the toe slope grows with strain and
        // ends 1% above k_lin. So r falls strictly on [.., x] when that beats the fiber.
        let mono = dfse_de.min(k_lin + TENDON_FLOOR) > self.mono_slope;
        Point { x, r, dr, s: fse - self.af - fpe, ds: dfse - dfpe, fse, fpe, mono }
    }

    /// A first guess of the isometric fiber length, no residual evaluated: the
    /// fiber force at the rigid-tendon fiber length sqrt((lMT - lTs)^2 + w^2),
    /// carried by the tendon curve inverted (floor term approximated). Only a
    /// starting point: the rule decides, with proofs, where the search may go.
    #[inline(always)]
    fn guess(&self) -> f64 {
        let p = &self.m.p;
        let l0 = p.optimal_fiber_length;
        let w = self.m.muscle_width;
        let lts = p.tendon_slack_length;
        let d = self.lmt - lts;
        let g = if d > 0.0 { (d * d + w * w).sqrt() } else { l0 };
        let x = g / l0;
        let cos_alpha = cos_pennation(g, w);
        let f = cos_alpha
            * (self.af * active_force_length(x, p.kshape_active)
                + passive_force_length_with(x, p.fmax_muscle_strain, p.kshape_passive, self.m.exp_kshape_passive));
        let e_toe = TOE_STRAIN_FRACTION * p.fmax_tendon_strain;
        let f1 = f - TENDON_FLOOR;
        let e = if f1 <= 0.0 {
            f / TENDON_FLOOR - 1.0
        } else if f1 >= FTOE {
            e_toe + (f1 - FTOE) * (p.fmax_tendon_strain / KLIN_NUMERATOR)
        } else {
            (e_toe / KTOE) * (f1 * ((KTOE.exp() - 1.0) / FTOE)).ln_1p()
        };
        let d = self.lmt - lts * (1.0 + e);
        (d.max(0.0) * d.max(0.0) + w * w).sqrt()
    }
}

/// The isometric fiber length and the number of residual evaluations.
///
/// Errors: `InvalidInput` for an activation outside [0, 1] or NaN
/// (`field: "activation"`) or a muscle-tendon length that is not finite and
/// positive (`field: "mtu_length"`); `NoEquilibrium` when no isometric fiber
/// length exists (unpennated muscle, muscle-tendon unit too short). The
/// parameters are assumed valid (`MuscleParams::validate`).
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
pub fn solve(m: &Muscle, activation: f64, mtu_length: f64) -> Result<Equilibrium, ThelenError> {
    if !(0.0..=1.0).contains(&activation) {
        return Err(ThelenError::InvalidInput { field: "activation", value: activation, expected: "in [0, 1]" });
    }
    if !(mtu_length > 0.0 && mtu_length.is_finite()) {
        return Err(ThelenError::InvalidInput { field: "mtu_length", value: mtu_length, expected: "finite and > 0" });
    }
    let pb = Problem::new(m, activation, mtu_length);
    let l0 = m.p.optimal_fiber_length;
    let w = m.muscle_width;
    let lo = w.max(MIN_NORM_FIBER_LENGTH * l0);
    let hi = (mtu_length * mtu_length + w * w).sqrt();
    if !(hi > lo) {
        return Err(too_short(&pb, activation, None));
    }
    let mut n = 0u32;
    let x = start(&pb, activation, lo, hi, &mut n)?;
    Ok(Equilibrium { fiber_length: x, evaluations: n })
}

/// How the search starts: the rule of the module documentation, entered at a
/// first guess `y` where that is proven equivalent, else at `x0 = clamp(l0)`.
///
/// With y <= x0 (ascending limb, r decreasing on [lo, x0]): r(y) > 0 means the
/// rule's root is the first + to - sign change right of y (none in [y, x0]
/// if r(x0) > 0, the unique one there otherwise); r(y) < 0 means it is the
/// unique root in [lo, y]. With y > x0 the same holds when `mono` proves r
/// decreasing on [lo, y]; otherwise r(x0) is evaluated and the rule applied as
/// written.
fn start(pb: &Problem, activation: f64, lo: f64, hi: f64, n: &mut u32) -> Result<f64, ThelenError> {
    let l0 = pb.m.p.optimal_fiber_length;
    let cap = SCAN_STEP * l0;
    let x0 = l0.clamp(lo, hi);
    let y = pb.guess();
    let py = if y > lo && y < hi { Some(pb.eval(y)) } else { None };
    if let Some(py) = py {
        *n += 1;
        if py.r == 0.0 {
            return Ok(y);
        }
        if y <= x0 || py.mono {
            return if py.r > 0.0 { search(pb, y, hi, false, py, cap, n) } else { left_of(pb, activation, lo, py, n) };
        }
    }
    let p0 = pb.eval(x0);
    *n += 1;
    if p0.r == 0.0 {
        return Ok(x0);
    }
    if p0.r < 0.0 {
        return left_of(pb, activation, lo, p0, n);
    }
    // the fiber at l0 lengthens: the first + to - sign change right of x0
    if let Some(py) = py {
        if py.r < 0.0 && py.x - x0 <= cap {
            return search(pb, x0, py.x, true, py, cap, n);
        }
    }
    search(pb, x0, hi, false, p0, cap, n)
}

/// The root when r(p.x) < 0 and r falls strictly on [lo, p.x]: unique in [lo, p.x] if r(lo) > 0.
fn left_of(pb: &Problem, activation: f64, lo: f64, p: Point, n: &mut u32) -> Result<f64, ThelenError> {
    let cap = SCAN_STEP * pb.m.p.optimal_fiber_length;
    if pb.m.muscle_width > 0.0 {
        // r(w) = fse(lMT/lTs - 1) > 0 (cos alpha = 0): no need to evaluate it
        return search(pb, lo, p.x, true, p, cap, n);
    }
    let pl = pb.eval(lo);
    *n += 1;
    if pl.r == 0.0 {
        return Ok(lo);
    }
    if pl.r > 0.0 {
        return search(pb, lo, p.x, true, p, cap, n);
    }
    // Unpennated, and even the shortest fiber pulls harder than the tendon:
    // l0's basin holds no equilibrium (r < 0 on [lo, max(p.x, x0)]). Look right
    // for an unstable root (- to +) and then the stable one after it; stop
    // once fse <= fpe proves r < 0 everywhere further right (cos = 1, fse
    // falls, fpe rises, Fa > 0).
    let hi = pb.lmt;
    let mut p = p;
    let mut steps = 0u32;
    loop {
        if p.fse <= p.fpe || p.x >= hi || steps >= MAX_SCAN_STEPS {
            return Err(too_short(pb, activation, Some(pl)));
        }
        let q = pb.eval((p.x + cap).min(hi));
        *n += 1;
        steps += 1;
        if q.r == 0.0 {
            return Ok(q.x);
        }
        if q.r > 0.0 {
            return search(pb, q.x, hi, false, q, cap, n);
        }
        p = q;
    }
}

/// The reason, in words, why an unpennated muscle has no isometric fiber length.
fn too_short(pb: &Problem, activation: f64, shortest: Option<Point>) -> ThelenError {
    let p = &pb.m.p;
    let f0 = p.max_isometric_force;
    let lmin = MIN_NORM_FIBER_LENGTH * p.optimal_fiber_length;
    let reason = match shortest {
        None => format!(
            "the muscle-tendon length {} m is shorter than the shortest fiber considered ({lmin:e} m, 1e-6 optimal fiber lengths)",
            pb.lmt
        ),
        Some(s) => format!(
            "at activation {activation} the muscle-tendon length {} m is too short: even a fiber of length {lmin:e} m \
             (1e-6 optimal fiber lengths) pulls with {:.6e} N, harder than the {:.6e} N of the tendon \
             (length {:.6e} m, slack length {} m), so the unpennated muscle shortens to zero length, and no longer \
             fiber balances the tendon either",
            pb.lmt,
            (s.fse - s.r) * f0,
            s.fse * f0,
            pb.lmt - lmin,
            p.tendon_slack_length
        ),
    };
    ThelenError::NoEquilibrium { reason }
}

/// The search from `p`: a scan to the right (`bracketed == false`: `r(a) > 0`,
/// `b` the end of the domain, `p.x == a`) that becomes a safeguarded Newton
/// refinement once a bracket `r(a) > 0 > r(b)` is found in which the first
/// sign change right of `a` is proven to lie (no wider than `cap`, or `r`
/// proven decreasing on it), or given (`bracketed == true`, `p.x` in `[a, b]`).
fn search(
    pb: &Problem,
    mut a: f64,
    mut b: f64,
    mut bracketed: bool,
    mut p: Point,
    cap: f64,
    n: &mut u32,
) -> Result<f64, ThelenError> {
    let mut dx = b - a;
    let mut reach = 1.0;
    let mut newton_small = false;
    let mut iterations = 0u32;
    let mut steps = 0u32;
    loop {
        let x = p.x;
        let tol = 2.0 * f64::EPSILON * x;
        if bracketed && b - a <= 2.0 * tol {
            return Ok(x);
        }
        let step = -p.r / p.dr;
        let newton = x + step;
        // converged when the correction is within tol, or when the Newton step that
        // led here was below 1e-8 lM (quadratic convergence: x is exact to roundoff,
        // and roundoff in r may keep the correction above tol)
        let converged = step.abs() <= tol || (newton_small && step.abs() <= 1e-8 * x);
        if converged && (bracketed || step >= 0.0) {
            // converged: confirm a bracket no wider than 2 tol with one probe beyond the
            // root estimate; where roundoff in r hides the sign change, probe 4x further
            let probe = if p.r > 0.0 { newton + tol * reach } else { newton - tol * reach };
            reach *= 4.0;
            if bracketed && (probe >= b || probe <= a) {
                return Ok(newton);
            }
            if probe < b {
                let q = pb.eval(probe);
                *n += 1;
                if q.r == 0.0 {
                    return Ok(probe);
                }
                if (q.r > 0.0) != (p.r > 0.0) {
                    return Ok(newton);
                }
                if q.r > 0.0 {
                    a = probe;
                } else {
                    b = probe;
                }
                p = q;
                continue;
            }
        }
        let next;
        if bracketed {
            iterations += 1;
            if iterations > MAX_ITERATIONS {
                return Err(ThelenError::NoEquilibrium {
                    reason: format!("the refinement did not converge in {MAX_ITERATIONS} iterations in [{a}, {b}] m"),
                });
            }
            let dx_old = dx;
            if newton > a && newton < b && (2.0 * p.r).abs() <= (dx_old * p.dr).abs() {
                dx = step;
                next = newton;
                newton_small = step.abs() <= 1e-8 * x;
            } else {
                dx = 0.5 * (b - a);
                next = a + dx;
                newton_small = false;
            }
        } else {
            // scan: r(a) > 0, p.x == a; every step <= cap unless proven root-free or monotone
            steps += 1;
            if a >= b || steps > MAX_SCAN_STEPS {
                return Err(ThelenError::NoEquilibrium {
                    reason: format!(
                        "the scan for an isometric fiber length stopped at {a} m (domain end {b} m, tendon length 0) \
                         without a sign change of the force balance"
                    ),
                });
            }
            if p.dr < 0.0 && step <= cap {
                next = newton.min(b);
                newton_small = step <= 1e-8 * x;
            } else {
                let mut proven = None;
                if p.dr < 0.0 && newton < b {
                    let q = pb.eval(newton);
                    *n += 1;
                    if q.mono || q.s > 0.0 {
                        proven = Some(q);
                    }
                }
                let jump = if p.s > 0.0 && p.ds < 0.0 { 0.9 * (p.s / -p.ds) } else { 0.0 };
                if proven.is_none() && jump > cap && x + jump < b {
                    let q = pb.eval(x + jump);
                    *n += 1;
                    if q.s > 0.0 {
                        proven = Some(q);
                    }
                }
                if let Some(q) = proven {
                    // s(q) > 0: r >= s > 0 on [a, q.x]; mono: r falls on [a, q.x]
                    if q.r == 0.0 {
                        return Ok(q.x);
                    }
                    if q.r > 0.0 {
                        a = q.x;
                    } else {
                        b = q.x;
                        bracketed = true;
                        dx = b - a;
                    }
                    p = q;
                    continue;
                }
                next = (x + cap).min(b);
            }
        }
        let q = pb.eval(next);
        *n += 1;
        if q.r == 0.0 {
            return Ok(next);
        }
        if q.r > 0.0 {
            a = next;
        } else {
            b = next;
            if !bracketed {
                bracketed = true;
                dx = b - a;
            }
        }
        p = q;
    }
}
