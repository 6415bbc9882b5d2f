//! Text tables at disk speed: rows of `%.17g` values, formatted in Rust.
//!
//! `%.17g` is what the Python writer used (`"%.17g" % v`): 17 significant
//! digits, correctly rounded (ties of the exact binary value to even, as
//! Python's and C's formatting do), so that every value reads back bit for
//! bit. Rust's `{:.16e}` gives the same 17 digits (exact, ties to even); this
//! module turns them into `%g`'s layout: fixed notation for decimal exponents
//! -4 ..= 16, else `d.ddde+XX` (at least two exponent digits), trailing zeros
//! and a trailing point dropped, `-0` for negative zero, `nan`, `inf`, `-inf`.

use std::cmp::Ordering;
use std::fmt::Write as _;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rayon::prelude::*;

use crate::{slice, Arr};

/// Append `v` formatted as `%.17g` (see the module docs).
pub(crate) fn push_g17(out: &mut Vec<u8>, v: f64, tmp: &mut String) {
    if v.is_nan() {
        out.extend_from_slice(b"nan");
        return;
    }
    if v.is_sign_negative() {
        out.push(b'-');
    }
    let a = v.abs();
    if a.is_infinite() {
        out.extend_from_slice(b"inf");
        return;
    }
    if a == 0.0 {
        out.push(b'0');
        return;
    }
    let mut digits = [0u8; 17];
    let exp = match digits17(a) {
        Some((d, x)) => {
            put17(&mut digits, d);
            x
        }
        None => {
            tmp.clear();
            write!(tmp, "{a:.16e}").expect("formatting into a String");
            let s = tmp.as_bytes();
            // s = d '.' 16 digits 'e' [-] exponent
            digits[0] = s[0];
            digits[1..].copy_from_slice(&s[2..18]);
            tmp[19..].parse().expect("an exponent")
        }
    };
    let mut n = 17;
    while n > 1 && digits[n - 1] == b'0' {
        n -= 1;
    }
    // the text, at most 1 + 1 + 16 + 5 (scientific) or 2 + 3 + 17 (fixed) bytes, built on the stack
    let mut buf = [0u8; 32];
    let mut w = 0;
    if !(-4..17).contains(&exp) {
        buf[0] = digits[0];
        w = 1;
        if n > 1 {
            buf[1] = b'.';
            buf[2..n + 1].copy_from_slice(&digits[1..n]);
            w = n + 1;
        }
        buf[w] = b'e';
        buf[w + 1] = if exp < 0 { b'-' } else { b'+' };
        w += 2;
        let e = exp.unsigned_abs();
        if e >= 100 {
            buf[w] = b'0' + (e / 100) as u8;
            w += 1;
        }
        buf[w] = b'0' + (e / 10 % 10) as u8;
        buf[w + 1] = b'0' + (e % 10) as u8;
        w += 2;
    } else if exp >= 0 {
        let int = exp as usize + 1; // digits before the point (<= 17)
        buf[..int].copy_from_slice(&digits[..int]);
        w = int;
        if n > int {
            buf[w] = b'.';
            buf[w + 1..w + 1 + n - int].copy_from_slice(&digits[int..n]);
            w += 1 + n - int;
        }
    } else {
        buf[0] = b'0';
        buf[1] = b'.';
        w += 2;
        for _ in 0..(-exp - 1) {
            buf[w] = b'0';
            w += 1;
        }
        buf[w..w + n].copy_from_slice(&digits[..n]);
        w += n;
    }
    out.extend_from_slice(&buf[..w]);
}

const PAIRS: [u8; 200] = {
    let mut t = [0u8; 200];
    let mut i = 0;
    while i < 100 {
        t[2 * i] = b'0' + (i / 10) as u8;
        t[2 * i + 1] = b'0' + (i % 10) as u8;
        i += 1;
    }
    t
};

/// The 17 decimal digits of d < 10^17, leading zeros included.
fn put17(digits: &mut [u8; 17], d: u64) {
    let hi = (d / 100_000_000) as u32; // 9 digits
    let mut lo = (d % 100_000_000) as u32; // 8 digits
    for k in 0..4 {
        let p = (lo % 100) as usize * 2;
        lo /= 100;
        digits[15 - 2 * k..17 - 2 * k].copy_from_slice(&PAIRS[p..p + 2]);
    }
    let mut hi = hi;
    for k in 0..4 {
        let p = (hi % 100) as usize * 2;
        hi /= 100;
        digits[7 - 2 * k..9 - 2 * k].copy_from_slice(&PAIRS[p..p + 2]);
    }
    digits[0] = b'0' + hi as u8;
}

const POW10: [u128; 23] = {
    let mut p = [1u128; 23];
    let mut k = 1;
    while k < 23 {
        p[k] = p[k - 1] * 10;
        k += 1;
    }
    p
};
const D16: u128 = 10_000_000_000_000_000;
const D17: u128 = 100_000_000_000_000_000;

/// floor(a * 10^k) of a normal a = m 2^e, and how the rest compares with a half, in
/// exact 128-bit integer arithmetic; None where that does not fit.
fn scaled(m: u64, e: i32, k: i32) -> Option<(u128, Ordering)> {
    if k < 0 {
        if !(0..=70).contains(&e) || k < -22 {
            return None;
        }
        let num = (m as u128) << e;
        let den = POW10[(-k) as usize];
        let (q, r) = (num / den, num % den);
        return Some((q, (2 * r).cmp(&den)));
    }
    if k > 22 {
        return None;
    }
    let num = m as u128 * POW10[k as usize];
    if e >= 0 {
        if num.leading_zeros() <= e as u32 {
            return None;
        }
        return Some((num << e, Ordering::Less));
    }
    let s = -e;
    if s > 126 {
        return None;
    }
    let q = num >> s;
    let r = num & ((1u128 << s) - 1);
    Some((q, r.cmp(&(1u128 << (s - 1)))))
}

/// The 17 significant digits of `%.17g` of a finite a > 0 (correctly rounded, ties to
/// even) and its decimal exponent, by exact integer arithmetic; None where that does
/// not fit in 128 bits (a below about 1e-6 or above about 1e38, subnormal): the caller
/// then formats with `{:.16e}`.
fn digits17(a: f64) -> Option<(u64, i32)> {
    let bits = a.to_bits();
    let eb = ((bits >> 52) & 0x7ff) as i32;
    if eb == 0 || eb == 0x7ff {
        return None;
    }
    let m = (bits & ((1u64 << 52) - 1)) | (1u64 << 52);
    let e = eb - 1075;
    let b = 52 + e; // floor(log2 a)
    let mut x = ((b as i64 * 78913) >> 18) as i32; // floor(b log10 2): the exponent or one less
    for _ in 0..3 {
        let (q, half) = scaled(m, e, 16 - x)?;
        if q >= D17 {
            x += 1;
            continue;
        }
        if q < D16 {
            x -= 1;
            continue;
        }
        let up = half == Ordering::Greater || (half == Ordering::Equal && q % 2 == 1);
        let q = q + up as u128;
        return Some(if q == D17 {
            (D16 as u64, x + 1)
        } else {
            (q as u64, x)
        });
    }
    None
}

/// Rows of `cols` values each (`values`: rows * cols, row-major), each row its
/// values as `%.17g` joined by `sep`, then `\n`: the bytes of a `.sto` / `.csv`
/// body. Formatted in parallel (rayon's pool) by blocks of rows, outside the
/// interpreter's lock.
#[pyfunction]
pub(crate) fn format_rows<'py>(
    py: Python<'py>,
    values: Arr<'py>,
    cols: usize,
    sep: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let v = slice(&values, "values")?;
    if cols == 0 || v.len() % cols != 0 {
        return Err(PyValueError::new_err(format!(
            "format_rows: {} values are not rows of {cols}",
            v.len()
        )));
    }
    let sep = sep.as_bytes();
    let text: Vec<u8> = py.detach(|| {
        let rows_per_block = (4096 / cols).max(1);
        let blocks: Vec<Vec<u8>> = v
            .par_chunks(rows_per_block * cols)
            .map(|block| {
                let mut out = Vec::with_capacity(block.len() * 24);
                let mut tmp = String::with_capacity(32);
                for row in block.chunks_exact(cols) {
                    for (j, &x) in row.iter().enumerate() {
                        if j > 0 {
                            out.extend_from_slice(sep);
                        }
                        push_g17(&mut out, x, &mut tmp);
                    }
                    out.push(b'\n');
                }
                out
            })
            .collect();
        blocks.concat()
    });
    Ok(PyBytes::new(py, &text))
}
