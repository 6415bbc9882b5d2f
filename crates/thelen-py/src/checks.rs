//! The checks of a signal's knots and pieces, one pass each (thelen/signal.py and
//! thelen/simulation.py give the messages): what NumPy did in a dozen passes with
//! temporaries, computed with the same floating-point operations in the same order, so
//! that a refused signal is refused at the same place with the same numbers.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::{slice, Arr};

fn coef4(flat: &[f64]) -> PyResult<&[[f64; 4]]> {
    if flat.len() % 4 != 0 {
        return Err(PyValueError::new_err("coefficients: not a multiple of 4"));
    }
    // SAFETY: [f64; 4] has the layout of 4 consecutive f64.
    Ok(unsafe { std::slice::from_raw_parts(flat.as_ptr() as *const [f64; 4], flat.len() / 4) })
}

/// Knot times: (0, -1) when finite, strictly increasing and with finite differences and
/// span; else (1, i) the first non-finite time, (2, i) the first i with
/// times[i+1] <= times[i] (reported at i + 1 by the caller), (3, 0) a span that overflows.
#[pyfunction]
pub(crate) fn check_times(times: Arr<'_>) -> PyResult<(u8, i64)> {
    let t = slice(&times, "times")?;
    if let Some(i) = t.iter().position(|x| !x.is_finite()) {
        return Ok((1, i as i64));
    }
    let mut overflow = false;
    for i in 0..t.len().saturating_sub(1) {
        let d = t[i + 1] - t[i];
        if d <= 0.0 {
            return Ok((2, i as i64));
        }
        overflow |= !d.is_finite();
    }
    if t.len() >= 2 && (overflow || !(t[t.len() - 1] - t[0]).is_finite()) {
        return Ok((3, 0));
    }
    Ok((0, -1))
}

/// The first index of a non-finite value, or -1.
#[pyfunction]
pub(crate) fn first_non_finite(values: Arr<'_>) -> PyResult<i64> {
    let v = slice(&values, "values")?;
    Ok(v.iter()
        .position(|x| !x.is_finite())
        .map_or(-1, |i| i as i64))
}

/// The first index of a value below lo or above hi (hi NaN: no upper bound), or -1.
#[pyfunction]
pub(crate) fn first_outside(values: Arr<'_>, lo: f64, hi: f64) -> PyResult<i64> {
    let v = slice(&values, "values")?;
    Ok(v.iter()
        .position(|&x| x < lo || x > hi)
        .map_or(-1, |i| i as i64))
}

/// The pieces of a signal (`coef`: rows x (K-1) x 4, flat) against its knots (`times`, K)
/// and values (rows x K, flat): (0, 0, 0, 0, 0, 0) when every coefficient is finite and
/// every piece gives back the value at its right end to `tol` of its row's largest |value|
/// (Horner's rule in s = t - t_i, as the core evaluates it); else (1, r, i, ...) for the
/// first piece (row-major) with a non-finite coefficient, or (2, r, i, end, err, scale) for
/// the first piece that misses its knot.
#[pyfunction]
pub(crate) fn check_pieces(
    times: Arr<'_>,
    values: Arr<'_>,
    coef: Arr<'_>,
    rows: usize,
    tol: f64,
) -> PyResult<(u8, i64, i64, f64, f64, f64)> {
    let t = slice(&times, "times")?;
    let y = slice(&values, "values")?;
    let c = coef4(slice(&coef, "coef")?)?;
    let k = t.len();
    if k < 2 || rows == 0 || y.len() != rows * k || c.len() != rows * (k - 1) {
        return Err(PyValueError::new_err(
            "check_pieces: the arrays' shapes do not agree",
        ));
    }
    let p = k - 1;
    if let Some(j) = c.iter().position(|q| !q.iter().all(|x| x.is_finite())) {
        return Ok((1, (j / p) as i64, (j % p) as i64, 0.0, 0.0, 0.0));
    }
    for r in 0..rows {
        let yr = &y[r * k..(r + 1) * k];
        let scale = yr
            .iter()
            .fold(0.0f64, |m, x| if x.abs() > m { x.abs() } else { m })
            .max(f64::MIN_POSITIVE);
        for (i, q) in c[r * p..(r + 1) * p].iter().enumerate() {
            let h = t[i + 1] - t[i];
            let end = q[0] + h * (q[1] + h * (q[2] + h * q[3]));
            let err = (end - yr[i + 1]).abs();
            if !(err <= tol * scale) {
                return Ok((2, r as i64, i as i64, end, err, scale));
            }
        }
    }
    Ok((0, 0, 0, 0.0, 0.0, 0.0))
}

/// A cubic's extrema between its knots against [lo, hi] (hi NaN: no upper bound): each
/// piece's derivative c1 + 2 c2 s + 3 c3 s^2 vanishes at two roots (one where c3 = 0);
/// (which root, row, piece, s, value) of the first extremum inside a piece that leaves the
/// range, in the order root 0 of every piece (row-major) before root 1; (-1, ...) if none.
#[pyfunction]
pub(crate) fn cubic_outside(
    times: Arr<'_>,
    coef: Arr<'_>,
    rows: usize,
    lo: f64,
    hi: f64,
) -> PyResult<(i64, i64, i64, f64, f64)> {
    let t = slice(&times, "times")?;
    let c = coef4(slice(&coef, "coef")?)?;
    if t.len() < 2 || rows == 0 || c.len() != rows * (t.len() - 1) {
        return Err(PyValueError::new_err(
            "cubic_outside: the arrays' shapes do not agree",
        ));
    }
    let p = t.len() - 1;
    let root = |q: &[f64; 4], which: usize| -> f64 {
        let (c1, c2, c3) = (q[1], q[2], q[3]);
        if c3 == 0.0 {
            return if which == 0 && c2 != 0.0 {
                -c1 / (2.0 * c2)
            } else {
                f64::NAN
            };
        }
        let disc = (2.0 * c2) * (2.0 * c2) - 12.0 * c3 * c1;
        let sq = if disc >= 0.0 { disc.sqrt() } else { f64::NAN };
        if which == 0 {
            (-2.0 * c2 + sq) / (6.0 * c3)
        } else {
            (-2.0 * c2 - sq) / (6.0 * c3)
        }
    };
    for which in 0..2 {
        for (j, q) in c.iter().enumerate() {
            let i = j % p;
            let h = t[i + 1] - t[i];
            let s = root(q, which);
            if s > 0.0 && s < h {
                let val = q[0] + s * (q[1] + s * (q[2] + s * q[3]));
                if val < lo || val > hi {
                    return Ok((which as i64, (j / p) as i64, i as i64, s, val));
                }
            }
        }
    }
    Ok((-1, 0, 0, 0.0, 0.0))
}
