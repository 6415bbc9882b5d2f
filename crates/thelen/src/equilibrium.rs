//! The initial equilibrium: the isometric fiber length.
//!
//! OpenSim 2.x's description never says how a simulation starts;
//! `docs/model.md` §8 states the problem: for a given activation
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
//!   With the opensim2 passive curve this never finds a root, and the answer is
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
//! # Two paths, one rule
//! [`solve`] and [`solve_group`] first run a **certified Newton iteration**
//! (see `LaneStates`): Newton's method from the first guess, then one probe
//! just beyond the Newton point once a step is below `1e-8 lM`. It returns a
//! root only with a certificate that it is the rule's root: a stable sign
//! change `r(A) > 0 > r(B)`, `A < B`, no wider than the bracketing search's
//! final bracket, with `r` proven strictly decreasing on `[lo, B]` (`B <= x0`,
//! or the `mono` bound at `B`), so that the crossing is the only root in
//! `[lo, B]`. Anything else (no certificate in [`MAX_NEWTON_EVALUATIONS`],
//! a step leaving the domain, bad input) goes to the bracketing search above
//! ([`solve_bracketed`]), which decides and reports errors. The two agree on
//! the root to a few ulp (tested).
//!
//! The Newton iteration runs [`LANES`] problems side by side, branch-free,
//! one array per quantity, so that the compiler vectorizes it (AVX-512 or
//! AVX2 where the processor has them, chosen at run time). For that it uses
//! [`exp_polynomial`] instead of the C library's `exp` (within 2 ulp) and
//! multiplies by reciprocals of the constants: its residual agrees with the
//! one above to a few ulp of its terms, which moves a root by far less than
//! the final bracket. No fused multiply-add is used, and a lane's arithmetic
//! does not depend on the others or on the vector width, so a problem gets
//! the same bits alone (`solve`), in a group, on any of these processors.
//!
//! Cost: about 4.5 residual evaluations per solve on gait-like states, ~70
//! ns per solve in groups on one core of the development machine, ~270 ns
//! alone (see `examples/equilibrium.rs`).
#![allow(clippy::needless_range_loop)] // index loops over lanes: what the vectorizer sees

use crate::curves::{
    active_force_length, passive_force_length_with, tendon_force_length, EPSILON, FTOE,
    KLIN_NUMERATOR, KTOE, TENDON_FLOOR, TOE_STRAIN_FRACTION,
};
use crate::error::ThelenError;
pub use crate::fastmath::{exp_polynomial, ln_1p_guess};
use crate::lanes::{ForceLength, MuscleLanes};
use crate::muscle::{cos_from_width_ratio, cos_pennation, Muscle};

mod bracket;
mod newton;
pub use bracket::solve_bracketed;
use newton::{LaneStates, Lanes};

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
pub fn equilibrium_fiber_length(
    m: &Muscle,
    activation: f64,
    mtu_length: f64,
) -> Result<f64, ThelenError> {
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
        let af = if activation < EPSILON {
            EPSILON
        } else {
            activation
        };
        // max over lM of -dfl/dlM = sqrt(2 / (gamma e)) / l0
        let max_dfl =
            (2.0 / (p.kshape_active * std::f64::consts::E)).sqrt() / p.optimal_fiber_length;
        Problem {
            m,
            af,
            lmt: mtu_length,
            mono_slope: af * max_dfl * p.tendon_slack_length * (1.0 + 1e-9),
        }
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
        let dfpe = (kpe / e0m) / l0
            * if norm_fiber_length > 1.0 + e0m {
                1.0
            } else {
                fpe
            };
        let dfse = dfse_de * de;
        let dr = dfse - (dcos * (fa + fpe) + cos_alpha * (self.af * dfl + dfpe));
        // dr/dlM <= -(dfse/deT)/lTs + af max(-dfl/dlM) (cos <= 1; dcos, fpe' >= 0), and
        // dfse/deT over all strains >= eT(x) (all fiber lengths <= x) is at least
        // min(dfse/deT(eT(x)), k_lin + floor): the toe slope grows with strain and
        // ends 1% above k_lin. So r falls strictly on [.., x] when that beats the fiber.
        let mono = dfse_de.min(k_lin + TENDON_FLOOR) > self.mono_slope;
        Point {
            x,
            r,
            dr,
            s: fse - self.af - fpe,
            ds: dfse - dfpe,
            fse,
            fpe,
            mono,
        }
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
                + passive_force_length_with(
                    x,
                    p.fmax_muscle_strain,
                    p.kshape_passive,
                    self.m.exp_kshape_passive,
                ));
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
pub fn solve(m: &Muscle, activation: f64, mtu_length: f64) -> Result<Equilibrium, ThelenError> {
    let mut out = [Ok(Equilibrium {
        fiber_length: f64::NAN,
        evaluations: 0,
    })];
    solve_group(
        std::slice::from_ref(m),
        &[activation],
        &[mtu_length],
        &mut out,
    );
    let [e] = out;
    e
}

/// [`solve`] for up to [`LANES`] independent problems at once (`m.len() == 1`:
/// one muscle for all, else one per problem), with the same results: the
/// certified Newton iterations of the problems are interleaved, so that the
/// processor overlaps their evaluations.
pub fn solve_group(
    m: &[Muscle],
    activation: &[f64],
    mtu_length: &[f64],
    out: &mut [Result<Equilibrium, ThelenError>],
) {
    solve_group_on(crate::lanes::Vectors::Best, m, activation, mtu_length, out)
}

/// [`solve_group`] with the lanes compiled for `v` (a test hook: every
/// choice gives the same bits).
pub fn solve_group_on(
    v: crate::lanes::Vectors,
    m: &[Muscle],
    activation: &[f64],
    mtu_length: &[f64],
    out: &mut [Result<Equilibrium, ThelenError>],
) {
    use crate::lanes::Vectors;
    if v == Vectors::Single {
        let k = out.len();
        for i in 0..k {
            let mi = if m.len() == 1 { &m[..1] } else { &m[i..i + 1] };
            solve_group_lanes::<1>(
                mi,
                &activation[i..i + 1],
                &mtu_length[i..i + 1],
                &mut out[i..i + 1],
            );
        }
        return;
    }
    if out.len() == 1 {
        // one problem: one lane (each lane's arithmetic is the same whatever the width)
        return solve_group_lanes::<1>(m, activation, mtu_length, out);
    }
    #[cfg(target_arch = "x86_64")]
    {
        if v == Vectors::Best && std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor has AVX-512F (checked above).
            return unsafe { solve_group_avx512(m, activation, mtu_length, out) };
        }
        if v != Vectors::Baseline && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked above).
            return unsafe { solve_group_avx2(m, activation, mtu_length, out) };
        }
    }
    solve_group_lanes::<LANES>(m, activation, mtu_length, out)
}

// The same code compiled for wider vectors. No fused multiply-add is enabled
// and none is written, so every path gives the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn solve_group_avx512(
    m: &[Muscle],
    a: &[f64],
    l: &[f64],
    out: &mut [Result<Equilibrium, ThelenError>],
) {
    solve_group_lanes::<LANES>(m, a, l, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn solve_group_avx2(
    m: &[Muscle],
    a: &[f64],
    l: &[f64],
    out: &mut [Result<Equilibrium, ThelenError>],
) {
    solve_group_lanes::<LANES>(m, a, l, out)
}

#[inline(always)]
fn solve_group_lanes<const L: usize>(
    m: &[Muscle],
    activation: &[f64],
    mtu_length: &[f64],
    out: &mut [Result<Equilibrium, ThelenError>],
) {
    let n = out.len();
    assert!(
        n <= L && activation.len() == n && mtu_length.len() == n && (m.len() == 1 || m.len() == n)
    );
    let muscle = |i: usize| if m.len() == 1 { &m[0] } else { &m[i] };
    let mut soa = Lanes::<L>::default();
    let mut st = LaneStates::<L>::default();
    // lanes with bad input, and idle lanes, compute a copy of a good problem
    // (finite values throughout) and end at once without a root
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
    let good = |i: usize| {
        (0.0..=1.0).contains(&activation[i]) && mtu_length[i] > 0.0 && mtu_length[i].is_finite()
    };
    if let Some(f) = (0..n).find(|&i| good(i)) {
        let mut a = [0.0; L];
        let mut valid = [false; L];
        for i in 0..L {
            valid[i] = i < n && good(i);
            let src = if valid[i] { i } else { f };
            if i == 0 || m.len() > 1 {
                soa.set_muscle(i, muscle(src));
            } else {
                soa.copy_muscle(0, i);
            }
            a[i] = activation[src];
            soa.lmt[i] = mtu_length[src];
        }
        soa.set_activation(&a);
        st.start(&soa, &valid);
        while st.running() {
            let pts = soa.eval(&st.x);
            st.advance(&pts);
        }
    }
    for i in 0..n {
        let k = st.evaluations[i] as u32;
        out[i] = if st.root[i].is_nan() {
            solve_bracketed(muscle(i), activation[i], mtu_length[i]).map(|e| Equilibrium {
                fiber_length: e.fiber_length,
                evaluations: e.evaluations + k,
            })
        } else {
            Ok(Equilibrium {
                fiber_length: st.root[i],
                evaluations: k,
            })
        };
    }
}

/// The number of problems [`solve_group`] interleaves.
pub const LANES: usize = 16;
/// The most evaluations of the certified Newton iteration before the
/// bracketing search takes over.
pub const MAX_NEWTON_EVALUATIONS: u32 = 10;
