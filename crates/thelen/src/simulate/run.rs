//! One muscle's simulation advanced one step attempt at a time, for the
//! lockstep lanes of [`super::simulate_many`]: knot-to-knot segments, the
//! model's kinks located as events ([`locate`], the switching functions'
//! [`Signs`]), the outputs at the requested times.
#![allow(
    clippy::needless_range_loop,
    clippy::too_many_arguments,
    clippy::neg_cmp_op_on_partial_ord
)] // index loops; the event callback's context; NaN-aware comparisons

use super::*;

/// The first time in (t0, t1] at which `s0 * g(t) + SWITCH_TOL` turns
/// negative (the switching function is past zero on the new side), by the
/// Anderson-Bjorck variant of regula falsi (N. Anderson and A. Bjorck,
/// BIT 13 (1973) 253-264) on a bracket that always changes sign: about 9
/// evaluations a kink where the Illinois variant took 11.
/// `phi0` > 0 and `phi1` < 0 are its values at t0 and t1.
pub(super) fn locate(mut g: impl FnMut(f64) -> f64, t0: f64, t1: f64, phi0: f64, phi1: f64) -> f64 {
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
        // the end kept twice in a row is scaled down (Anderson and Bjorck's
        // factor 1 - fc/f_replaced, or Illinois' 1/2 where that is not positive)
        if fc < 0.0 {
            if side == -1 {
                let m = 1.0 - fc / fb;
                fa *= if m > 0.0 { m } else { 0.5 };
            }
            b = c;
            fb = fc;
            side = -1;
        } else {
            if side == 1 {
                let m = 1.0 - fc / fa;
                fb *= if m > 0.0 { m } else { 0.5 };
            }
            a = c;
            fa = fc;
            side = 1;
        }
    }
    b
}

/// The signs of the switching functions, one bit each: bit `k` of `pos`
/// where `g[k] > SWITCH_TOL`, of `neg` where `g[k] < -SWITCH_TOL`, neither
/// where it has no sign (closer to zero, or NaN).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Signs {
    pub(super) pos: u16,
    pub(super) neg: u16,
}

const _: () = assert!(NSWITCH <= 16, "a sign bit per switching function in u16");

impl Signs {
    /// The signs of `g`.
    #[inline(always)]
    pub(super) fn of(g: &[f64; NSWITCH]) -> Signs {
        let g = std::array::from_fn(|k| [g[k]]);
        Signs::of_lanes::<1>(&g)[0]
    }

    /// The signs of every lane's `g[k][i]` at once.
    #[inline(always)]
    pub(super) fn of_lanes<const L: usize>(g: &[[f64; L]; NSWITCH]) -> [Signs; L] {
        let (mut pos, mut neg) = ([0u16; L], [0u16; L]);
        for k in 0..NSWITCH {
            for i in 0..L {
                pos[i] |= ((g[k][i] > SWITCH_TOL) as u16) << k;
                neg[i] |= ((g[k][i] < -SWITCH_TOL) as u16) << k;
            }
        }
        std::array::from_fn(|i| Signs {
            pos: pos[i],
            neg: neg[i],
        })
    }

    /// The sign of function `k`: 1, -1, or 0 where it has none.
    #[inline(always)]
    pub(super) fn get(self, k: usize) -> i8 {
        ((self.pos >> k) & 1) as i8 - ((self.neg >> k) & 1) as i8
    }

    /// Function `k` gets sign `s` (1, -1 or 0).
    pub(super) fn set(&mut self, k: usize, s: i8) {
        let bit = 1u16 << k;
        self.pos = (self.pos & !bit) | if s > 0 { bit } else { 0 };
        self.neg = (self.neg & !bit) | if s < 0 { bit } else { 0 };
    }

    /// Whether a function with a sign here has the opposite one in `new`.
    #[inline(always)]
    pub(super) fn crossed(self, new: Signs) -> bool {
        (self.pos & new.neg) | (self.neg & new.pos) != 0
    }

    /// The signs of `new` where it has one, these elsewhere.
    #[inline(always)]
    pub(super) fn update(&mut self, new: Signs) {
        let defined = new.pos | new.neg;
        self.pos = (self.pos & !defined) | new.pos;
        self.neg = (self.neg & !defined) | new.neg;
    }
}

/// Why the kernel refused state `y` at muscle-tendon length `lmt`: a fiber
/// length or activation that is not finite and positive, else a tendon of
/// negative length (the unit shorter than the fiber's projection).
pub(super) fn domain_error(y: &[f64; 2], lmt: f64) -> ThelenError {
    if !(y[1] > 0.0 && y[1].is_finite() && y[0].is_finite()) {
        let (field, value) = if y[0].is_finite() {
            ("fiber_length", y[1])
        } else {
            ("activation", y[0])
        };
        return ThelenError::InvalidInput {
            field,
            value,
            expected: "finite (and a fiber length > 0 m) during the simulation",
        };
    }
    ThelenError::InvalidInput {
        field: "mtu_length",
        value: lmt,
        expected: "at least the fiber's projection during the simulation (the tendon length would be negative: the muscle-tendon unit shortens faster than the fiber can)",
    }
}

/// One muscle's simulation, advanced one step attempt at a time (see
/// [`simulate_many`]): knot-to-knot segments, events, outputs.
pub(super) struct Run<'a, M: Formulation> {
    pub(super) job: usize,
    pub(super) alone: Alone<'a, M>,
    /// The pieces changed since the lockstep driver last copied them.
    pub(super) pieces_changed: bool,
    pub(super) exc: Signal<'a>,
    pub(super) mtu: Signal<'a>,
    pub(super) t_out: &'a [f64],
    pub(super) events: bool,
    /// Most step attempts (accepted and rejected) of the whole simulation.
    pub(super) max_steps: u64,
    /// The fiber-length floor (`Formulation::fiber_floor`).
    pub(super) floor: f64,
    /// Segment ends: every knot strictly inside (t_start, t_end), then
    /// `t_end` (kept apart: no knot inside, nothing allocated).
    pub(super) knots: Vec<f64>,
    pub(super) t_end: f64,
    /// The first segment end (index into `knots`, then `t_end`) that may lie after `t`.
    pub(super) next_knot: usize,
    pub(super) solver: Dopri5<2>,
    pub(super) track: Track,
    pub(super) t: f64,
    pub(super) y: [f64; 2],
    pub(super) h_next: f64,
    /// Inside the knot segment ending at `tb`, with the input pieces `ku`, `kl`.
    pub(super) in_knot_segment: bool,
    pub(super) tb: f64,
    pub(super) ku: usize,
    pub(super) kl: usize,
    /// The integrator's current segment (from `t` to `tb` or an event) and the attempt in flight.
    pub(super) seg: Option<Segment<2>>,
    pub(super) attempt: Option<Attempt>,
    pub(super) done: bool,
    /// Emitted: no muscle is in it (its storage waits for the next, `Run::restart`).
    pub(super) idle: bool,
}

/// One muscle evaluated alone, outside the lockstep stages (segment starts,
/// event location), with the same arithmetic as a lane of them.
pub(super) struct Alone<'a, M: Formulation> {
    pub(super) m: M::Lanes<1>,
    /// The current knot segment's input pieces.
    pub(super) u: PieceLanes<'a, 1>,
    pub(super) l: PieceLanes<'a, 1>,
}

impl<M: Formulation> Alone<'_, M> {
    /// The derivatives and switching functions at (s, y).
    pub(super) fn rates(
        &self,
        s: f64,
        y: &[f64; 2],
    ) -> (Result<[f64; 2], ThelenError>, [f64; NSWITCH]) {
        let (u, _) = self.u.eval(&[s]);
        let (lmt, vmt) = self.l.eval(&[s]);
        let r = self.m.rates(&u, &[[y[0]], [y[1]]], &lmt, &vmt);
        let g = std::array::from_fn(|k| r.g[k][0]);
        (
            if r.ok[0] {
                Ok([r.d[0][0], r.d[1][0]])
            } else {
                Err(domain_error(y, lmt[0]))
            },
            g,
        )
    }
}

/// What the accepted steps of a run update: the switching functions' signs,
/// the event being landed on, and the outputs.
pub(super) struct Track {
    pub(super) signs: Signs,
    pub(super) pending: Option<(usize, f64, i8)>,
    pub(super) landed: Option<usize>,
    pub(super) next_out: usize,
    pub(super) sol: Solution,
}

impl<'a, M: Formulation> Run<'a, M> {
    /// A run of `job` (`blank`: any lane constants, replaced by the muscle's).
    pub(super) fn new(
        job: usize,
        muscle: &Job<'a, M>,
        t_out: &'a [f64],
        storage: [Vec<f64>; 2],
        constants: Option<&M::Lanes<1>>,
        blank: M::Lanes<1>,
    ) -> Self {
        let (_, inputs, initial, opts) = *muscle;
        let mut run = Run {
            job,
            alone: Alone::<M> {
                m: blank,
                u: PieceLanes::default(),
                l: PieceLanes::default(),
            },
            pieces_changed: false,
            exc: inputs.excitation,
            mtu: inputs.mtu_length,
            t_out,
            events: opts.events,
            max_steps: opts.max_steps,
            floor: 0.0,
            knots: Vec::new(),
            t_end: f64::NAN,
            next_knot: 0,
            solver: Dopri5::<2>::with_atol(opts.rtol, opts.atol),
            track: Track {
                signs: Signs::default(),
                pending: None,
                landed: None,
                next_out: 1,
                sol: Solution::empty(),
            },
            t: f64::NAN,
            y: initial,
            h_next: 0.0,
            in_knot_segment: false,
            tb: f64::NAN,
            ku: 0,
            kl: 0,
            seg: None,
            attempt: None,
            done: true,
            idle: false,
        };
        run.restart(job, muscle, t_out, storage, constants);
        run
    }

    /// This run starts `job` afresh, in place: what [`Run::new`] makes, with
    /// the storage of its knots reused (a run is large: a new one would be
    /// made aside and copied in), the solution's from `storage` and the
    /// muscle's lane constants from `constants` (`JobSource::constants`).
    pub(super) fn restart(
        &mut self,
        job: usize,
        (m, inputs, initial, opts): &Job<'a, M>,
        t_out: &'a [f64],
        storage: [Vec<f64>; 2],
        constants: Option<&M::Lanes<1>>,
    ) {
        let (inputs, initial, opts) = (*inputs, *initial, *opts);
        let [mut activation, mut fiber_length] = storage;
        let n_out = t_out.len();
        for v in [&mut activation, &mut fiber_length] {
            v.clear();
            v.resize(n_out, f64::NAN);
        }
        let mut sol = Solution {
            activation,
            fiber_length,
            stats: Stats::default(),
            status: Ok(()),
        };
        match constants {
            Some(c) => self.alone.m = *c,
            None => self.alone.m.set(0, m),
        }
        let mut solver = Dopri5::<2>::with_atol(opts.rtol, opts.atol);
        solver.h_max = opts.h_max;
        solver.max_steps = opts.max_steps;
        solver.h_init = opts.h_init;
        self.knots.clear();
        let (mut t, mut t_end, mut done) = (f64::NAN, f64::NAN, true);
        // a fiber started below its floor starts at it (it would rest there
        // while shortening, and the same forces act on it: the floor is the
        // opensim2 muscle width, or opensim4's clamped l_min)
        let floor = m.fiber_floor();
        let initial = if floor > 0.0 && initial[1] < floor {
            [initial[0], floor]
        } else {
            initial
        };
        if n_out > 0 {
            let t_start = t_out[0];
            t_end = t_out[n_out - 1];
            sol.activation[0] = initial[0];
            sol.fiber_length[0] = initial[1];
            self.knots.extend(
                inputs
                    .excitation
                    .step_ends()
                    .iter()
                    .chain(inputs.mtu_length.step_ends().iter())
                    .copied()
                    .filter(|&t| t > t_start && t < t_end),
            );
            self.knots.sort_by(|a, b| a.partial_cmp(b).unwrap());
            self.knots.dedup();
            t = t_start;
            done = false;
        }
        self.job = job;
        self.pieces_changed = false;
        self.exc = inputs.excitation;
        self.mtu = inputs.mtu_length;
        self.t_out = t_out;
        self.events = opts.events;
        self.max_steps = opts.max_steps;
        self.floor = floor;
        self.t_end = t_end;
        self.next_knot = 0;
        self.solver = solver;
        self.track = Track {
            signs: Signs::default(),
            pending: None,
            landed: None,
            next_out: 1,
            sol,
        };
        self.t = t;
        self.y = initial;
        self.h_next = 0.0;
        self.in_knot_segment = false;
        self.tb = f64::NAN;
        self.ku = 0;
        self.kl = 0;
        self.seg = None;
        self.attempt = None;
        self.done = done;
        self.idle = false;
    }

    /// Segment end `k`: `knots[k]`, then `t_end`.
    #[inline(always)]
    pub(super) fn segment_end(&self, k: usize) -> Option<f64> {
        match self.knots.get(k) {
            Some(&t) => Some(t),
            None => (k == self.knots.len()).then_some(self.t_end),
        }
    }

    pub(super) fn fail(&mut self, e: Dopri5Error<ThelenError>) {
        // the integrator's budget is what was left of the simulation's
        let e = match e {
            Dopri5Error::TooManySteps { t, .. } => Dopri5Error::TooManySteps {
                t,
                max_steps: self.max_steps,
            },
            e => e,
        };
        self.track.sol.status = Err(integration_error(e));
        self.finish();
    }

    pub(super) fn finish(&mut self) {
        let (sol, solver) = (&mut self.track.sol, &self.solver);
        finish_stats(sol, solver);
        sol.stats.h_next = self.h_next;
        self.done = true;
    }

    /// Moves on to the next step attempt (`attempt`); false when the
    /// simulation has ended (`sol` complete, or its status an error).
    pub(super) fn next_attempt(&mut self) -> bool {
        loop {
            if self.done {
                return false;
            }
            if self.seg.is_none() {
                let knot_segment_starts = !self.in_knot_segment;
                if knot_segment_starts {
                    // the next knot segment: its input pieces (the signs at its start below)
                    // the first knot after t: the knots are sorted and t only moves
                    // forward, so an index that moves forward finds it (O(1) per segment)
                    while self
                        .segment_end(self.next_knot)
                        .is_some_and(|k| k <= self.t)
                    {
                        self.next_knot += 1;
                    }
                    let Some(tb) = self.segment_end(self.next_knot) else {
                        self.finish();
                        return false;
                    };
                    self.tb = tb;
                    self.track.sol.stats.n_segments += 1;
                    self.ku = self.exc.piece_in(self.t, tb);
                    self.kl = self.mtu.piece_in(self.t, tb);
                    self.alone.u.set(0, &self.exc, self.ku);
                    self.alone.l.set(0, &self.mtu, self.kl);
                    self.pieces_changed = true;
                    self.in_knot_segment = true;
                }
                // f(t, y) for the integrator, and the signs at a knot segment's start: one evaluation
                let (f_start, g_start) = self.alone.rates(self.t, &self.y);
                if knot_segment_starts {
                    self.track.signs = Signs::of(&g_start);
                }
                self.track.pending = None;
                self.track.landed = None;
                // `max_steps` counts the attempts of the whole simulation
                let used = self.solver.stats.n_accepted + self.solver.stats.n_rejected;
                if used >= self.max_steps {
                    self.fail(Dopri5Error::TooManySteps {
                        t: self.t,
                        max_steps: self.max_steps,
                    });
                    return false;
                }
                self.solver.max_steps = self.max_steps - used;
                let (t, y, tb, h_next) = (self.t, self.y, self.tb, self.h_next);
                let alone = &self.alone;
                let mut f_start = Some(f_start);
                let begun = self.solver.begin_segment(
                    &mut |s: f64, yy: &[f64; 2]| match f_start.take() {
                        Some(f) if s == t && *yy == y => f,
                        _ => alone.rates(s, yy).0,
                    },
                    t,
                    y,
                    tb,
                    h_next,
                );
                match begun {
                    Ok(Begin::Segment(seg)) => self.seg = Some(seg),
                    Ok(Begin::Empty(end)) => {
                        self.segment_ended(end);
                        continue;
                    }
                    Err(e) => {
                        self.fail(e);
                        return false;
                    }
                }
            }
            match self.solver.propose(self.seg.as_mut().unwrap()) {
                Ok(at) => {
                    self.attempt = Some(at);
                    return true;
                }
                Err(e) => {
                    self.fail(e);
                    return false;
                }
            }
        }
    }

    /// After a segment of the integrator ended (at the knot, or at an event).
    pub(super) fn segment_ended(&mut self, end: SegmentEnd<2>) {
        self.seg = None;
        self.t = end.t;
        self.y = end.y;
        self.h_next = end.h_next;
        if end.stopped {
            self.track.sol.stats.n_events += 1;
            if self.track.landed == Some(NSWITCH - 1) && self.floor > 0.0 {
                // the fiber has reached its floor: exactly there (the redone step may end a hair
                // above it, and a fiber left above it would shorten past it unseen)
                self.y[1] = self.floor;
            }
            if self.t < self.tb {
                return; // on in the same knot segment
            }
        }
        self.in_knot_segment = false;
    }

    /// Takes the stages of the attempt in flight; `g1` are the switching
    /// functions at its end (the last stage, FSAL).
    pub(super) fn take(
        &mut self,
        st: Result<(&Step<2>, Verdict), Dopri5Error<ThelenError>>,
        g1: &[f64; NSWITCH],
        s1: Signs,
    ) {
        let at = self.attempt.take().unwrap();
        let seg = self.seg.as_mut().unwrap();
        let (alone, track) = (&self.alone, &mut self.track);
        let (t_out, events, floor) = (self.t_out, self.events, self.floor);
        let mut on_step = |st: &Step<2>| track.on_step(alone, t_out, events, floor, st, g1, s1);
        let concluded = self.solver.conclude_judged(seg, &at, st, &mut on_step);
        match concluded {
            Ok(None) => {}
            Ok(Some(end)) => self.segment_ended(end),
            Err(e) => {
                self.seg = None;
                self.fail(e)
            }
        }
    }
}

impl Track {
    /// An accepted step: events (a kink inside it stops the step there), outputs.
    pub(super) fn on_step<M: Formulation>(
        &mut self,
        alone: &Alone<'_, M>,
        t_out: &[f64],
        events: bool,
        floor: f64,
        st: &Step<2>,
        g1: &[f64; NSWITCH],
        s1: Signs,
    ) -> Control {
        if events {
            let g_at = |s: f64, y: &[f64; 2]| alone.rates(s, y).1;
            let mut first: Option<(usize, f64, i8)> = None;
            // only where a switching function changed sign over the step (the common case: none did)
            let crossed = self.signs.crossed(s1);
            for k in (0..NSWITCH).filter(|_| crossed) {
                let s0 = self.signs.get(k);
                if s0 == 0
                    || self
                        .pending
                        .map(|(pk, pt, _)| pk == k && pt == st.t1)
                        .unwrap_or(false)
                {
                    continue;
                }
                if s1.get(k) == -s0 {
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
                    self.pending = Some((k, te, s0));
                    return Control::StopAt(te);
                }
            }
            // accepted: update the signs that are defined at the step's end
            self.signs.update(s1);
            if let Some((k, te, s0)) = self.pending {
                if te == st.t1 {
                    self.signs.set(k, -s0); // on the kink: from here on, the new side
                    self.landed = Some(k);
                }
            }
        }
        // outputs in (t0, t1]
        let n_out = t_out.len();
        while self.next_out < n_out && t_out[self.next_out] <= st.t1 {
            let yo = st.dense(t_out[self.next_out]);
            self.sol.activation[self.next_out] = yo[0];
            self.sol.fiber_length[self.next_out] =
                if floor > 0.0 { yo[1].max(floor) } else { yo[1] };
            self.next_out += 1;
        }
        Control::Continue
    }
}

pub(super) fn finish_stats(sol: &mut Solution, solver: &Dopri5<2>) {
    sol.stats.n_accepted = solver.stats.n_accepted;
    sol.stats.n_rejected = solver.stats.n_rejected;
    sol.stats.n_fev = solver.stats.n_fev;
}

pub(super) fn integration_error(e: Dopri5Error<ThelenError>) -> ThelenError {
    let (t, reason, cause) = match e {
        Dopri5Error::StepSizeUnderflow { t, h } => {
            (t, format!("step size underflow (h = {h:e} s)"), None)
        }
        Dopri5Error::TooManySteps { t, max_steps } => (
            t,
            format!("more than {max_steps} steps (raise max_steps or loosen rtol)"),
            None,
        ),
        Dopri5Error::NonFiniteDerivative { t } => {
            (t, "the state derivative is not finite".into(), None)
        }
        Dopri5Error::Domain { t, error } => (
            t,
            format!("the state left the valid domain: {error}"),
            Some(Box::new(error)),
        ),
        other => (f64::NAN, format!("{other:?}"), None),
    };
    ThelenError::Integration { t, reason, cause }
}
