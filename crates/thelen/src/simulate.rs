//! Forward simulation of one muscle: the two states (activation, fiber
//! length) integrated with the project's Dormand-Prince 5(4)
//! ([`crate::dopri5`]) under an excitation and a muscle-tendon length.
//!
//! * The integration runs knot to knot: every knot of either input signal
//!   ends a segment exactly, so a step never straddles a jump of the
//!   excitation or of a derivative of the muscle-tendon length.
//! * The model's own kinks are located as events. The curves are only
//!   piecewise smooth in the state: the inverse force-velocity changes its
//!   formula at F^CE = 0, at F^CE = Fa (where the fiber velocity changes
//!   sign) and at 0.95 Fa Flen; the tendon at zero strain and at the toe
//!   strain; the passive curve at 1 + eps_0^M; the activation rate where
//!   u = a (tau switches), at the activation floor a = 1e-6 and at a = 1
//!   (Vmax); the pennation at lM = w. An error estimate does not see a kink
//!   inside a step, so each is located as a sign change of a switching
//!   function on the step's dense output and the step is redone to end
//!   exactly on it. A switching function closer to zero than
//!   [`SWITCH_TOL`] is treated as having no sign (the trajectory is then on
//!   the kink to roundoff, where stepping over it costs nothing): this keeps
//!   an isometric fiber (F^CE = Fa to roundoff) from chattering.
//! * At lM = w (pennation pi/2) the seed-reading's rule makes the fiber
//!   follow the muscle-tendon speed; when that would shorten it further, its
//!   velocity is set to zero: the fiber length never goes below the muscle
//!   width. The event lM = w lands the state exactly on w.

use crate::curves::{EPSILON, EXTRAP};
use crate::dopri5::{Control, Dopri5, Dopri5Error, Step};
use crate::error::ThelenError;
use crate::muscle::{self, Muscle};
use crate::params::MuscleParams;
use crate::signal::Signal;

/// Number of switching functions.
pub const NSWITCH: usize = 10;

/// |g| below this (in each function's natural units) has no sign.
pub const SWITCH_TOL: f64 = 1e-10;

/// Options of a simulation.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Relative tolerance of the error control.
    pub rtol: f64,
    /// Absolute tolerances of (activation, fiber length in m).
    pub atol: [f64; 2],
    /// Largest step, s (infinite by default).
    pub h_max: f64,
    /// Most step attempts in the whole simulation.
    pub max_steps: u64,
    /// Locate the model's kinks as events (on by default).
    pub events: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options { rtol: 1e-8, atol: [1e-8, 1e-10], h_max: f64::INFINITY, max_steps: 1_000_000, events: true }
    }
}

/// Work done by one simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    pub n_accepted: u64,
    pub n_rejected: u64,
    pub n_fev: u64,
    pub n_events: u64,
    pub n_segments: u64,
}

/// The result of one simulation: the states at the output times (NaN after a failure).
#[derive(Clone, Debug)]
pub struct Solution {
    pub activation: Vec<f64>,
    pub fiber_length: Vec<f64>,
    pub stats: Stats,
    /// `Err` when the integration stopped early (the states up to then are kept).
    pub status: Result<(), ThelenError>,
}

/// The inputs of one muscle.
#[derive(Clone, Copy, Debug)]
pub struct Inputs<'a> {
    pub excitation: Signal<'a>,
    pub mtu_length: Signal<'a>,
}

/// The switching functions at one state, NaN where undefined (F^CE at pennation pi/2).
#[inline]
pub fn switches(m: &Muscle, excitation: f64, activation: f64, fiber_length: f64, mtu_length: f64) -> [f64; NSWITCH] {
    let k = muscle::fiber_kinetics(m, activation, fiber_length, mtu_length, 0.0);
    switches_of(m, excitation, activation, fiber_length, &k)
}

/// The switching functions from the quantities the fiber velocity was computed from.
#[inline]
pub fn switches_of(m: &Muscle, excitation: f64, activation: f64, fiber_length: f64, k: &muscle::Kinetics) -> [f64; NSWITCH] {
    let p = &m.p;
    let (fce, fa) = (k.contractile_force, k.active_force);
    let width = m.muscle_width;
    [
        fce - fa,                                   // inverse force-velocity: v = 0
        fce,                                        // inverse force-velocity: F^CE = 0
        fce - EXTRAP * fa * p.flen,                 // inverse force-velocity: extrapolation above
        k.tendon_strain / p.fmax_tendon_strain,     // tendon: slack
        k.tendon_strain / m.toe_strain - 1.0,       // tendon: toe to linear
        k.norm_fiber_length - (1.0 + p.fmax_muscle_strain), // passive: exponential to linear
        excitation - activation,                    // activation rate: tau_act / tau_deact
        activation / EPSILON - 1.0,                 // activation floor of the force-velocity
        activation - 1.0,                           // Vmax: (Vmax0 + a (Vmax - Vmax0)) until a = 1
        if width > 0.0 { width / fiber_length - 1.0 } else { f64::NAN }, // pennation pi/2
    ]
}

/// The first time in (t0, t1] at which `s0 * g(t) + SWITCH_TOL` turns
/// negative (the switching function is past zero on the new side), by the
/// Illinois variant of regula falsi on a bracket that always changes sign.
/// `phi0` > 0 and `phi1` < 0 are its values at t0 and t1.
fn locate(mut g: impl FnMut(f64) -> f64, t0: f64, t1: f64, phi0: f64, phi1: f64) -> f64 {
    let (mut a, mut fa, mut b, mut fb) = (t0, phi0, t1, phi1);
    let mut side = 0i8;
    for _ in 0..100 {
        if b - a <= 4.0 * f64::EPSILON * b.abs().max(f64::MIN_POSITIVE) {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let fc = g(c);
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
    b
}

/// The sign of a switching function, 0 where it has none.
#[inline]
fn sign(g: f64) -> i8 {
    if !(g.abs() > SWITCH_TOL) {
        0
    } else if g > 0.0 {
        1
    } else {
        -1
    }
}

/// Integrate one muscle from `initial` = (activation, fiber length) at
/// `t_out[0]` and return its states at every `t_out`.
///
/// `t_out` must be strictly increasing and inside both signals' spans
/// (checked by the caller).
pub fn simulate(p: &MuscleParams, inputs: &Inputs, t_out: &[f64], initial: [f64; 2], opts: &Options) -> Solution {
    let n_out = t_out.len();
    let mut sol = Solution {
        activation: vec![f64::NAN; n_out],
        fiber_length: vec![f64::NAN; n_out],
        stats: Stats::default(),
        status: Ok(()),
    };
    if n_out == 0 {
        return sol;
    }
    let m = Muscle::new(p);
    let width = m.muscle_width;
    let (t_start, t_end) = (t_out[0], t_out[n_out - 1]);
    sol.activation[0] = initial[0];
    sol.fiber_length[0] = initial[1];

    // Segment ends: every knot strictly inside (t_start, t_end), then t_end.
    let mut knots: Vec<f64> = inputs
        .excitation
        .knots()
        .iter()
        .chain(inputs.mtu_length.knots().iter())
        .copied()
        .filter(|&t| t > t_start && t < t_end)
        .collect();
    knots.sort_by(|a, b| a.partial_cmp(b).unwrap());
    knots.dedup();
    knots.push(t_end);

    let mut solver = Dopri5::<2>::with_atol(opts.rtol, opts.atol);
    solver.h_max = opts.h_max;
    solver.max_steps = opts.max_steps;

    let mut t = t_start;
    let mut y = initial;
    let mut h_next = 0.0;
    let mut next_out = 1usize; // next output index to fill
    let exc = inputs.excitation;
    let mtu = inputs.mtu_length;

    for &tb in &knots {
        if !(tb > t) {
            continue;
        }
        sol.stats.n_segments += 1;
        let ku = exc.piece_in(t, tb);
        let kl = mtu.piece_in(t, tb);
        let u_at = |s: f64| exc.value_in(ku, s);
        let lmt_at = |s: f64| mtu.value_in(kl, s);
        // The last evaluation's switching functions: the integrator's last
        // stage is f(t1, y1) (FSAL), so after a step they are those of its end.
        let last = std::cell::Cell::new((f64::NAN, [f64::NAN; 2], f64::NAN, None::<muscle::Kinetics>));
        let rhs = |s: f64, y: &[f64; 2]| -> Result<[f64; 2], ThelenError> {
            let (a, lm) = (y[0], y[1]);
            if !(lm > 0.0) || !lm.is_finite() || !a.is_finite() {
                return Err(ThelenError::InvalidInput { field: "fiber_length", value: lm, expected: "finite and > 0 m during the simulation" });
            }
            let u = u_at(s);
            let da = muscle::activation_rate(u, a, p.activation_time_constant, p.deactivation_time_constant);
            let kin = muscle::fiber_kinetics(&m, a, lm, lmt_at(s), mtu.derivative_in(kl, s));
            if opts.events {
                last.set((s, *y, u, Some(kin)));
            }
            let mut dl = kin.fiber_velocity;
            if lm <= width && dl < 0.0 {
                dl = 0.0; // the fiber never shortens below the muscle width
            }
            Ok([da, dl])
        };
        let g_at = |s: f64, y: &[f64; 2]| {
            let (ls, ly, lu, lk) = last.get();
            if let (true, Some(k)) = (ls == s && ly == *y, lk) {
                switches_of(&m, lu, y[0], y[1], &k)
            } else {
                switches(&m, u_at(s), y[0], y[1], lmt_at(s))
            }
        };

        // Signs at the start of the segment (the inputs may have jumped here).
        let g0 = g_at(t, &y);
        let mut signs = [0i8; NSWITCH];
        for k in 0..NSWITCH {
            signs[k] = sign(g0[k]);
        }

        loop {
            let mut pending: Option<(usize, f64, i8)> = None;
            let mut landed: Option<usize> = None;
            let out = &mut sol;
            let signs_ref = &mut signs;
            let on_step = |st: &Step<2>| -> Control {
                if opts.events {
                    let g1 = g_at(st.t1, &st.y1);
                    let mut first: Option<(usize, f64, i8)> = None;
                    for k in 0..NSWITCH {
                        let s0 = signs_ref[k];
                        if s0 == 0 || pending.map(|(pk, pt, _)| pk == k && pt == st.t1).unwrap_or(false) {
                            continue;
                        }
                        if sign(g1[k]) == -s0 {
                            let phi = |tt: f64| s0 as f64 * g_at(tt, &st.dense(tt))[k] + SWITCH_TOL;
                            let phi0 = s0 as f64 * g_at(st.t0, &st.y0)[k] + SWITCH_TOL;
                            if !(phi0 > 0.0) {
                                continue; // already past the kink at the step's start
                            }
                            let phi1 = s0 as f64 * g1[k] + SWITCH_TOL;
                            let hi = locate(phi, st.t0, st.t1, phi0, phi1);
                            if first.map(|(_, ft, _)| hi < ft).unwrap_or(true) {
                                first = Some((k, hi, s0));
                            }
                        }
                    }
                    if let Some((k, te, s0)) = first {
                        if te < st.t1 && te > st.t0 {
                            pending = Some((k, te, s0));
                            return Control::StopAt(te);
                        }
                    }
                    // accepted: update the signs that are defined at the step's end
                    for k in 0..NSWITCH {
                        let s1 = sign(g1[k]);
                        if s1 != 0 {
                            signs_ref[k] = s1;
                        }
                    }
                    if let Some((k, te, s0)) = pending {
                        if te == st.t1 {
                            signs_ref[k] = -s0; // on the kink: from here on, the new side
                            landed = Some(k);
                        }
                    }
                }
                // outputs in (t0, t1]
                while next_out < n_out && t_out[next_out] <= st.t1 {
                    let yo = st.dense(t_out[next_out]);
                    out.activation[next_out] = yo[0];
                    out.fiber_length[next_out] = if width > 0.0 { yo[1].max(width) } else { yo[1] };
                    next_out += 1;
                }
                Control::Continue
            };
            let res = solver.integrate_segment(rhs, t, y, tb, h_next, on_step);
            match res {
                Ok(end) => {
                    t = end.t;
                    y = end.y;
                    h_next = end.h_next;
                    if end.stopped {
                        sol.stats.n_events += 1;
                        if landed == Some(NSWITCH - 1) && y[1] < width {
                            y[1] = width; // the fiber has reached the muscle width
                        }
                        if t < tb {
                            continue;
                        }
                    }
                    break;
                }
                Err(e) => {
                    sol.status = Err(integration_error(e));
                    finish_stats(&mut sol, &solver);
                    return sol;
                }
            }
        }
    }
    finish_stats(&mut sol, &solver);
    sol
}

fn finish_stats(sol: &mut Solution, solver: &Dopri5<2>) {
    sol.stats.n_accepted = solver.stats.n_accepted;
    sol.stats.n_rejected = solver.stats.n_rejected;
    sol.stats.n_fev = solver.stats.n_fev;
}

fn integration_error(e: Dopri5Error<ThelenError>) -> ThelenError {
    match e {
        Dopri5Error::StepSizeUnderflow { t, h } => {
            ThelenError::Integration { t, reason: format!("step size underflow (h = {h:e} s)") }
        }
        Dopri5Error::TooManySteps { t, max_steps } => {
            ThelenError::Integration { t, reason: format!("more than {max_steps} steps (raise max_steps or loosen rtol)") }
        }
        Dopri5Error::NonFiniteDerivative { t } => {
            ThelenError::Integration { t, reason: "the state derivative is not finite".into() }
        }
        Dopri5Error::Domain { t, error } => {
            ThelenError::Integration { t, reason: format!("the state left the valid domain: {error}") }
        }
        other => ThelenError::Integration { t: f64::NAN, reason: format!("{other:?}") },
    }
}
