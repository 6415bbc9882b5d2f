//! The safeguarded bracketing search of [`super`] (its documentation:
//! "The rule when several roots exist" and "Refinement"): it decides every
//! problem the certified Newton iteration does not.

use super::*;

/// The bracketing search of the module documentation, from the start.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN-aware on purpose
pub fn solve_bracketed(
    m: &Muscle,
    activation: f64,
    mtu_length: f64,
) -> Result<Equilibrium, ThelenError> {
    if !(0.0..=1.0).contains(&activation) {
        return Err(ThelenError::InvalidInput {
            field: "activation",
            value: activation,
            expected: "in [0, 1]",
        });
    }
    if !(mtu_length > 0.0 && mtu_length.is_finite()) {
        return Err(ThelenError::InvalidInput {
            field: "mtu_length",
            value: mtu_length,
            expected: "finite and > 0",
        });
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
    Ok(Equilibrium {
        fiber_length: x,
        evaluations: n,
    })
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
pub(super) fn start(
    pb: &Problem,
    activation: f64,
    lo: f64,
    hi: f64,
    n: &mut u32,
) -> Result<f64, ThelenError> {
    let l0 = pb.m.p.optimal_fiber_length;
    let cap = SCAN_STEP * l0;
    let x0 = l0.clamp(lo, hi);
    let y = pb.guess();
    let py = if y > lo && y < hi {
        Some(pb.eval(y))
    } else {
        None
    };
    if let Some(py) = py {
        *n += 1;
        if py.r == 0.0 {
            return Ok(y);
        }
        if y <= x0 || py.mono {
            return if py.r > 0.0 {
                search(pb, y, hi, false, py, cap, n)
            } else {
                left_of(pb, activation, lo, py, n)
            };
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
pub(super) fn left_of(
    pb: &Problem,
    activation: f64,
    lo: f64,
    p: Point,
    n: &mut u32,
) -> Result<f64, ThelenError> {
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
pub(super) fn too_short(pb: &Problem, activation: f64, shortest: Option<Point>) -> ThelenError {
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
pub(super) fn search(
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
            let probe = if p.r > 0.0 {
                newton + tol * reach
            } else {
                newton - tol * reach
            };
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
                let jump = if p.s > 0.0 && p.ds < 0.0 {
                    0.9 * (p.s / -p.ds)
                } else {
                    0.0
                };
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
