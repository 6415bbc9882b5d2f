//! The lockstep machinery (`thelen::lanes`, `dopri5::step_lanes`,
//! `simulate::simulate_many`) against the one-at-a-time code it must equal:
//! the derivative kernel against `muscle.rs`, the stages of several problems
//! against `Dopri5::step`, and lockstep simulations against single ones,
//! bit for bit.

use thelen::curves::EPSILON;
use thelen::dopri5::{step_lanes, verdict, verdict_lanes, Dopri5, LaneEnds, LaneRhs};
use thelen::fastmath::ln_polynomial;
use thelen::lanes::{MuscleLanes, NSWITCH};
use thelen::muscle::{activation_rate, fiber_kinetics, Muscle};
use thelen::params::MuscleParams;
use thelen::signal::{Kind, Signal};
use thelen::simulate::{
    simulate, simulate_many, simulate_many_on, switches_of, Inputs, Options, Solution,
};

mod common;
use common::rng;

fn random_muscle(u: &mut impl FnMut() -> f64) -> MuscleParams {
    let p = MuscleParams {
        max_isometric_force: 100.0 + 5000.0 * u(),
        optimal_fiber_length: 0.02 + 0.2 * u(),
        tendon_slack_length: 0.01 + 0.4 * u(),
        pennation_angle_at_optimal: if u() < 0.2 { 0.0 } else { 0.5 * u() },
        fmax_tendon_strain: 0.02 + 0.1 * u(),
        damping: if u() < 0.2 { 0.0 } else { 0.1 * u() },
        ..Default::default()
    };
    p.validate().unwrap();
    p
}

/// The kernel is `fiber_kinetics`, `activation_rate` and `switches_of` to
/// a few ulp (`exp_polynomial` is within 2 ulp of the C library's, and
/// quotients by constants are products with reciprocals), except in the
/// secant extrapolations of the inverse force-velocity relation, whose
/// slope is a difference over 1e-6.
#[test]
fn kernel_equals_the_scalar_equations() {
    const L: usize = 16;
    let mut u = rng(41);
    let (mut worst, mut worst_secant, mut n_secant) = (0.0f64, 0.0f64, 0);
    for _ in 0..2000 {
        let ps: Vec<MuscleParams> = (0..L).map(|_| random_muscle(&mut u)).collect();
        let ms: Vec<Muscle> = ps.iter().map(Muscle::new).collect();
        let mut ml = MuscleLanes::<L>::default();
        for (i, m) in ms.iter().enumerate() {
            ml.set(i, m);
        }
        let (mut exc, mut y, mut lmt, mut vmt) = ([0.0; L], [[0.0; L]; 2], [0.0; L], [0.0; L]);
        for i in 0..L {
            let p = &ps[i];
            exc[i] = u();
            y[0][i] = if u() < 0.1 { 1e-7 * u() } else { u() };
            y[1][i] = p.optimal_fiber_length * (0.3 + 1.5 * u());
            lmt[i] = p.tendon_slack_length * (0.97 + 0.15 * u()) + y[1][i] * (0.8 + 0.2 * u());
            vmt[i] = u() - 0.5;
        }
        let r = ml.rates(&exc, &y, &lmt, &vmt);
        for i in 0..L {
            let (m, p) = (&ms[i], &ps[i]);
            let (a, lm) = (y[0][i], y[1][i]);
            // the domain: a tendon of length >= 0
            let tendon_length = fiber_kinetics(m, a, lm, lmt[i], vmt[i]).tendon_length;
            assert_eq!(r.ok[i], tendon_length >= 0.0, "{tendon_length}");
            if !r.ok[i] {
                continue;
            }
            let da = activation_rate(
                exc[i],
                a,
                p.activation_time_constant,
                p.deactivation_time_constant,
            );
            assert!(
                (r.d[0][i] - da).abs() <= 2.0 * f64::EPSILON * da.abs(),
                "{} vs {da}",
                r.d[0][i]
            );
            let k = fiber_kinetics(m, a, lm, lmt[i], vmt[i]);
            let mut v = k.fiber_velocity;
            if lm <= m.muscle_width && v < 0.0 {
                v = 0.0;
            }
            // in units of the natural velocity scale vmax l0 (the velocity crosses zero)
            let scale = p.vmax * p.optimal_fiber_length;
            let rel = (r.d[1][i] - v).abs() / scale;
            let fa = k.active_force;
            let secant = k.contractile_force < 0.0 || k.contractile_force >= 0.95 * fa * p.flen;
            if secant {
                // relative: these lines are steep at low activation (|v| >> vmax l0)
                worst_secant = worst_secant.max((r.d[1][i] - v).abs() / (v.abs() + scale));
                n_secant += 1;
            } else {
                worst = worst.max(rel);
            }
            let g = switches_of(m, exc[i], a, lm, &k);
            for j in 0..NSWITCH {
                let (x, want) = (r.g[j][i], g[j]);
                if want.is_nan() {
                    assert!(x.is_nan(), "switch {j}: {x} vs NaN (pennation pi/2)");
                } else {
                    assert!(
                        (x - want).abs() <= 1e-13 * (1.0 + want.abs()),
                        "switch {j}: {x} vs {want}"
                    );
                }
            }
        }
    }
    eprintln!("fiber velocity: worst {worst:.1e} vmax l0; {n_secant} secant states, worst {worst_secant:.1e} relative");
    assert!(worst < 1e-13, "{worst}");
    assert!(
        n_secant > 100 && worst_secant < 1e-9,
        "{n_secant} {worst_secant}"
    );
    let _ = EPSILON;
}

/// y'' = -w^2 y with a frequency per lane.
struct Osc<const L: usize>([f64; L]);

impl<const L: usize> LaneRhs<2, L> for Osc<L> {
    type Error = ();
    fn eval(&mut self, _t: &[f64; L], y: &[[f64; L]; 2], d: &mut [[f64; L]; 2]) -> [bool; L] {
        for i in 0..L {
            d[0][i] = y[1][i];
            d[1][i] = -self.0[i] * self.0[i] * y[0][i];
        }
        [true; L]
    }
    fn domain_error(&self, _: usize, _: &[f64; 2]) {}
}

#[test]
fn step_lanes_equals_step_bit_for_bit() {
    const L: usize = 5;
    let mut u = rng(3);
    for _ in 0..100 {
        let w: [f64; L] = std::array::from_fn(|_| 0.5 + 3.0 * u());
        let t0: [f64; L] = std::array::from_fn(|_| u());
        let t1: [f64; L] = std::array::from_fn(|i| t0[i] + 0.3 * u());
        let y0: [[f64; 2]; L] = std::array::from_fn(|_| [u() - 0.5, u() - 0.5]);
        let f0: [[f64; 2]; L] = std::array::from_fn(|i| [y0[i][1], -w[i] * w[i] * y0[i][0]]);
        let live = [true, true, false, true, true];
        let mut n_fev = [0; L];
        let blank = thelen::dopri5::Step {
            t0: 0.0,
            t1: 0.0,
            h: 0.0,
            y0: [0.0; 2],
            y1: [0.0; 2],
            k: [[0.0; 2]; 7],
            err: [0.0; 2],
        };
        let mut got = [blank; L];
        let mut ends = LaneEnds {
            y0: [[0.0; L]; 2],
            y1: [[0.0; L]; 2],
            err: [[0.0; L]; 2],
        };
        let failed = step_lanes::<2, L, _>(
            &mut Osc(w),
            &live,
            &t0,
            &y0,
            &f0,
            &t1,
            &mut n_fev,
            &mut got,
            &mut ends,
        );
        // the error test of every lane at once, each with its own tolerances and controller state
        let rtol: [f64; L] = std::array::from_fn(|_| 10f64.powf(-3.0 - 6.0 * u()));
        let atol: [[f64; L]; 2] =
            std::array::from_fn(|_| std::array::from_fn(|_| 10f64.powf(-4.0 - 6.0 * u())));
        let beta: [f64; L] = std::array::from_fn(|i| [0.04, 0.0, 0.08, 0.04, 0.2][i]);
        let ln_err_old: [f64; L] = std::array::from_fn(|_| -9.2 + 9.0 * u());
        let verdicts = verdict_lanes(&rtol, &atol, &beta, &ln_err_old, &ends);
        for i in 0..L {
            assert!(failed[i].is_none());
            if !live[i] {
                assert!(got[i] == blank && n_fev[i] == 0);
                continue;
            }
            let mut solver = Dopri5::<2>::new(1e-6, 1e-6);
            let wi = w[i];
            let mut f =
                |_t: f64, y: &[f64; 2]| -> Result<[f64; 2], ()> { Ok([y[1], -wi * wi * y[0]]) };
            let want = solver.step(&mut f, t0[i], &y0[i], &f0[i], t1[i]).unwrap();
            assert_eq!(got[i], want);
            assert_eq!(n_fev[i], 6);
            for n in 0..2 {
                assert_eq!(
                    (ends.y0[n][i], ends.y1[n][i], ends.err[n][i]),
                    (want.y0[n], want.y1[n], want.err[n])
                );
            }
            let atol_i = [atol[0][i], atol[1][i]];
            let alone = verdict(
                rtol[i],
                &atol_i,
                beta[i],
                ln_err_old[i],
                &want.y0,
                &want.y1,
                &want.err,
            );
            assert_eq!(verdicts[i], alone);
            assert_eq!(alone.err, want.error_norm(rtol[i], &atol_i));
            assert_eq!(alone.ln_err, ln_polynomial(alone.err));
        }
    }
}

fn same(a: &Solution, b: &Solution) {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.activation), bits(&b.activation));
    assert_eq!(bits(&a.fiber_length), bits(&b.fiber_length));
    assert_eq!(a.stats, b.stats);
    assert_eq!(format!("{:?}", a.status), format!("{:?}", b.status));
}

/// 37 muscles in lockstep (16 lanes, refilled as muscles end; two of them
/// fail early) give each the same bits as simulating it alone.
#[test]
fn lockstep_simulations_equal_single_ones() {
    let mut u = rng(17);
    let n = 37;
    let ps: Vec<MuscleParams> = (0..n).map(|_| random_muscle(&mut u)).collect();
    let ut: Vec<f64> = (0..=10).map(|i| 0.05 * i as f64).collect();
    let lt: Vec<f64> = (0..=25).map(|i| 0.02 * i as f64).collect();
    let ucs: Vec<Vec<[f64; 4]>> = (0..n)
        .map(|_| {
            (0..10)
                .map(|_| [0.02 + 0.98 * u(), 0.0, 0.0, 0.0])
                .collect()
        })
        .collect();
    let lcs: Vec<Vec<[f64; 4]>> = ps
        .iter()
        .map(|p| {
            let base = p.tendon_slack_length + p.optimal_fiber_length * (0.9 + 0.2 * u());
            let amp = p.optimal_fiber_length * 0.1 * u();
            (0..25)
                .map(|k| {
                    [
                        base + amp * (k as f64).sin(),
                        amp * ((k + 1) as f64).sin() - amp * (k as f64).sin(),
                        0.0,
                        0.0,
                    ]
                })
                .collect()
        })
        .collect();
    let lcs: Vec<Vec<[f64; 4]>> = lcs
        .into_iter()
        .map(|c| c.iter().map(|r| [r[0], r[1] / 0.02, 0.0, 0.0]).collect())
        .collect();
    let t_out: Vec<f64> = (0..=50).map(|i| 0.01 * i as f64).collect();
    let jobs: Vec<_> = (0..n)
        .map(|i| {
            let mut opts = Options {
                rtol: 1e-7,
                atol: [1e-9, 1e-11],
                ..Default::default()
            };
            if i % 13 == 5 {
                opts.max_steps = 3; // fails: too many steps
            }
            let inputs = Inputs {
                excitation: Signal {
                    kind: Kind::Steps,
                    times: &ut,
                    coef: &ucs[i],
                    initial: ucs[i][0][0],
                },
                mtu_length: Signal {
                    kind: Kind::Continuous,
                    times: &lt,
                    coef: &lcs[i],
                    initial: lcs[i][0][0],
                },
            };
            let m = Muscle::new(&ps[i]);
            (m, inputs, [ucs[i][0][0], ps[i].optimal_fiber_length], opts)
        })
        .collect();
    let mut lockstep: Vec<Option<Solution>> = vec![None; n];
    simulate_many(&jobs, &t_out, |i, s| lockstep[i] = Some(s));
    let mut failed = 0;
    for (i, (m, inputs, y0, opts)) in jobs.iter().enumerate() {
        let alone = simulate(&m.p, inputs, &t_out, *y0, opts);
        let got = lockstep[i].as_ref().unwrap();
        same(got, &alone);
        failed += got.status.is_err() as u32;
    }
    assert!(failed >= 2, "{failed}");
}

/// The lanes compiled for AVX-512, AVX2 or the baseline, and one problem at
/// a time, give the same bits (no fused multiply-add anywhere): simulations
/// and equilibria.
#[test]
fn every_vector_width_gives_the_same_bits() {
    use thelen::equilibrium::{solve_group_on, Equilibrium, LANES};
    use thelen::lanes::Vectors;
    let mut u = rng(23);
    let n = 21;
    let ps: Vec<MuscleParams> = (0..n).map(|_| random_muscle(&mut u)).collect();
    let ut: Vec<f64> = (0..=10).map(|i| 0.03 * i as f64).collect();
    let ucs: Vec<Vec<[f64; 4]>> = (0..n)
        .map(|_| {
            (0..10)
                .map(|_| [0.02 + 0.98 * u(), 0.0, 0.0, 0.0])
                .collect()
        })
        .collect();
    let lcs: Vec<[[f64; 4]; 1]> = ps
        .iter()
        .map(|p| {
            [[
                p.tendon_slack_length + p.optimal_fiber_length,
                0.0,
                0.0,
                0.0,
            ]]
        })
        .collect();
    let t_out: Vec<f64> = (0..=30).map(|i| 0.01 * i as f64).collect();
    let jobs: Vec<_> = (0..n)
        .map(|i| {
            let inputs = Inputs {
                excitation: Signal {
                    kind: Kind::Steps,
                    times: &ut,
                    coef: &ucs[i],
                    initial: ucs[i][0][0],
                },
                mtu_length: Signal::constant(&lcs[i]),
            };
            (
                Muscle::new(&ps[i]),
                inputs,
                [ucs[i][0][0], ps[i].optimal_fiber_length],
                Options::default(),
            )
        })
        .collect();
    let run = |v: Vectors| {
        let mut out: Vec<Option<Solution>> = vec![None; n];
        simulate_many_on(v, &jobs, &t_out, |i, s| out[i] = Some(s));
        out.into_iter().map(Option::unwrap).collect::<Vec<_>>()
    };
    let best = run(Vectors::Best);
    for v in [Vectors::Avx2, Vectors::Baseline, Vectors::Single] {
        for (a, b) in best.iter().zip(run(v).iter()) {
            same(a, b);
        }
    }
    // equilibria: a group of LANES problems, a muscle each
    let ms: Vec<Muscle> = ps.iter().take(LANES).map(Muscle::new).collect();
    let a: Vec<f64> = (0..LANES).map(|_| u()).collect();
    let l: Vec<f64> = ms
        .iter()
        .map(|m| m.p.tendon_slack_length * (1.0 + 0.03 * u()) + m.p.optimal_fiber_length)
        .collect();
    let solve = |v: Vectors| {
        let mut out: Vec<Result<Equilibrium, thelen::ThelenError>> = (0..LANES)
            .map(|_| {
                Ok(Equilibrium {
                    fiber_length: f64::NAN,
                    evaluations: 0,
                })
            })
            .collect();
        solve_group_on(v, &ms, &a, &l, &mut out);
        out.into_iter()
            .map(|r| {
                r.map(|e| e.fiber_length.to_bits())
                    .map_err(|e| e.to_string())
            })
            .collect::<Vec<_>>()
    };
    let best = solve(Vectors::Best);
    assert!(best.iter().all(|r| r.is_ok()));
    for v in [Vectors::Avx2, Vectors::Baseline, Vectors::Single] {
        assert_eq!(best, solve(v), "{v:?}");
    }
}
