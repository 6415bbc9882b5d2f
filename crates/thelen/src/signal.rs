//! Input signals as piecewise polynomials of degree <= 3 (excitations and
//! muscle-tendon lengths), the representation `python/thelen/signal.py`
//! builds: linear and natural cubic interpolation, OpenSim `ControlLinear`
//! steps, constants.
//!
//! Piece `k` covers `(t_k, t_k+1]` (piece 0 also covers `t_0`), the
//! convention of OpenSim's `ControlLinear` with `use_steps` (the value of
//! node k+1 holds on `(t_k, t_k+1]`). For continuous signals the choice of
//! side at a knot only matters for the derivative (the left one is used).
//! An integrator evaluates a linear or step signal on one open interval
//! between knots at a time, with the piece fixed for the whole interval
//! (`Signal::piece_in`): their knots end its steps. A natural cubic spline
//! ([`Kind::Smooth`]) is C2 at its knots, which the error control does not
//! need to see: its knots end no step, and the piece is looked up at each
//! evaluation (`lanes::PieceLanes`).

/// How a signal behaves between and at its knots.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// One value for all time (no knots, one piece).
    Constant,
    /// Continuous at the knots (linear or cubic interpolation).
    Continuous,
    /// Piecewise constant, jumping at the knots (OpenSim `use_steps`).
    Steps,
    /// A natural cubic spline: continuous with two continuous derivatives
    /// at the knots, which therefore end no integration step.
    Smooth,
}

/// A borrowed piecewise polynomial: `times` (K knots, or none for a
/// constant) and `coef` (one `[c0, c1, c2, c3]` per piece, in powers of
/// `t - t_k`).
#[derive(Clone, Copy, Debug)]
pub struct Signal<'a> {
    pub kind: Kind,
    pub times: &'a [f64],
    pub coef: &'a [[f64; 4]],
    /// Steps only: node 0's value, which holds at `t_0` itself.
    pub initial: f64,
}

impl<'a> Signal<'a> {
    /// A constant signal (`coef` must hold the value as `[v, 0, 0, 0]`).
    pub fn constant(coef: &'a [[f64; 4]]) -> Self {
        Signal {
            kind: Kind::Constant,
            times: &[],
            coef,
            initial: coef[0][0],
        }
    }

    /// The closed span on which the signal is defined.
    pub fn span(&self) -> (f64, f64) {
        if self.kind == Kind::Constant {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (self.times[0], self.times[self.times.len() - 1])
        }
    }

    /// The knots, where the signal (steps) or a derivative may jump.
    pub fn knots(&self) -> &'a [f64] {
        self.times
    }

    /// The knots that must end an integration step: those of linear and
    /// step signals, none of a smooth spline's (C2 there).
    pub fn step_ends(&self) -> &'a [f64] {
        if self.kind == Kind::Smooth {
            &[]
        } else {
            self.times
        }
    }

    /// The piece holding time `t`: `(t_k, t_k+1]` is piece k; t_0 is piece 0.
    #[inline]
    pub fn piece_at(&self, t: f64) -> usize {
        if self.kind == Kind::Constant {
            return 0;
        }
        // first knot index with times[i] >= t, minus one
        let i = self.times.partition_point(|&x| x < t);
        i.saturating_sub(1).min(self.coef.len() - 1)
    }

    /// The piece used on the open interval (ta, tb) between two consecutive knots of the union.
    #[inline]
    pub fn piece_in(&self, ta: f64, tb: f64) -> usize {
        self.piece_at(0.5 * (ta + tb))
    }

    /// Value of piece `k` at `t`.
    #[inline(always)]
    pub fn value_in(&self, k: usize, t: f64) -> f64 {
        let c = &self.coef[k];
        let s = if self.kind == Kind::Constant {
            0.0
        } else {
            t - self.times[k]
        };
        c[0] + s * (c[1] + s * (c[2] + s * c[3]))
    }

    /// Derivative of piece `k` at `t`.
    #[inline(always)]
    pub fn derivative_in(&self, k: usize, t: f64) -> f64 {
        let c = &self.coef[k];
        let s = if self.kind == Kind::Constant {
            0.0
        } else {
            t - self.times[k]
        };
        c[1] + s * (2.0 * c[2] + s * 3.0 * c[3])
    }

    /// Value at `t` (piece by `piece_at`; a step signal holds node 0's value at `t_0`).
    pub fn value(&self, t: f64) -> f64 {
        if self.kind == Kind::Steps && t <= self.times[0] {
            return self.initial;
        }
        self.value_in(self.piece_at(t), t)
    }

    /// Derivative at `t` (the left one at a knot).
    pub fn derivative(&self, t: f64) -> f64 {
        self.derivative_in(self.piece_at(t), t)
    }

    /// `(value(t), derivative(t))` for non-decreasing `t` across calls:
    /// `cursor` (start it at 0) remembers how many knots lie before the last
    /// `t`, so a sweep over sorted times finds each piece by walking forward
    /// instead of searching; the same piece as `piece_at`, the same numbers.
    #[inline]
    pub fn at_sorted(&self, t: f64, cursor: &mut usize) -> (f64, f64) {
        if self.kind == Kind::Constant {
            return (self.value_in(0, t), self.derivative_in(0, t));
        }
        while *cursor < self.times.len() && self.times[*cursor] < t {
            *cursor += 1;
        }
        let k = cursor.saturating_sub(1).min(self.coef.len() - 1);
        let v = if self.kind == Kind::Steps && t <= self.times[0] {
            self.initial
        } else {
            self.value_in(k, t)
        };
        (v, self.derivative_in(k, t))
    }
}

/// The coefficients of the natural cubic spline through `(times, values)`
/// (K knots, K >= 2), one `[c0, c1, c2, c3]` per piece in powers of
/// `t - t_k`: the second derivatives `m` at the knots, zero at both ends,
/// solve the symmetric, diagonally dominant tridiagonal system
/// `h_{i-1} m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_i m_{i+1} = 6 (d_i - d_{i-1})`
/// (d_i the slope of interval i) by the Thomas algorithm, O(K).
pub fn natural_cubic(times: &[f64], values: &[f64]) -> Vec<[f64; 4]> {
    let mut flat = vec![0.0; 4 * times.len().saturating_sub(1)];
    natural_cubic_into(times, values, &mut flat);
    flat.chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect()
}

/// [`natural_cubic`] into `out` (`4 (K - 1)` values, piece after piece).
pub fn natural_cubic_into(times: &[f64], values: &[f64], out: &mut [f64]) {
    let k = times.len();
    assert!(
        k >= 2 && values.len() == k && out.len() == 4 * (k - 1),
        "natural_cubic: K >= 2 knots, K values, 4 (K - 1) outputs"
    );
    let h: Vec<f64> = (0..k - 1).map(|i| times[i + 1] - times[i]).collect();
    // each piece's slope, divided once (the same operation as in the sweep's right-hand side and
    // the linear coefficient, so the same bits; it halves the divisions, the costly part)
    let slope: Vec<f64> = (0..k - 1)
        .map(|i| (values[i + 1] - values[i]) / h[i])
        .collect();
    let mut m = vec![0.0; k];
    if k > 2 {
        let n = k - 2;
        // forward sweep: c (the super-diagonal over the pivot) and d (the right-hand side)
        let mut c = vec![0.0; n];
        let mut d = vec![0.0; n];
        let diag = |i: usize| 2.0 * (h[i] + h[i + 1]);
        let off = |i: usize| h[i + 1];
        let rhs = |i: usize| 6.0 * (slope[i + 1] - slope[i]);
        c[0] = if n > 1 { off(0) / diag(0) } else { 0.0 };
        d[0] = rhs(0) / diag(0);
        for i in 1..n {
            let den = diag(i) - off(i - 1) * c[i - 1];
            c[i] = if i < n - 1 { off(i) / den } else { 0.0 };
            d[i] = (rhs(i) - off(i - 1) * d[i - 1]) / den;
        }
        // back substitution
        m[n] = d[n - 1];
        for i in (0..n.saturating_sub(1)).rev() {
            m[i + 1] = d[i] - c[i] * m[i + 2];
        }
    }
    for (i, o) in out.chunks_exact_mut(4).enumerate() {
        o[0] = values[i];
        o[1] = slope[i] - h[i] * (2.0 * m[i] + m[i + 1]) / 6.0;
        o[2] = m[i] / 2.0;
        o[3] = (m[i + 1] - m[i]) / (6.0 * h[i]);
    }
}
