//! The opensim4 formulation (`thelen::opensim4`): its curves' continuity
//! and exact constants, the vectorized kernel against the scalar
//! equations, lockstep simulations against single ones (bit for bit, at
//! every vector width), and the equilibrium rule.

use thelen::formulation::LaneKernel;
use thelen::lanes::{Vectors, NSWITCH};
use thelen::opensim4::curves::*;
use thelen::opensim4::equilibrium::{
    equilibrium_fiber_length, opensim_equilibrium, residual, OpenSimStatus,
};
use thelen::opensim4::lanes::MuscleLanes;
use thelen::opensim4::muscle::{activation_rate, fiber_kinetics, fiber_velocity};
use thelen::opensim4::{Muscle, MuscleParams};
use thelen::signal::{Kind, Signal};
use thelen::simulate::{simulate_many, simulate_many_on, simulate_one, Inputs, Options, Solution};

mod common;
use common::rng;

fn soleus4() -> MuscleParams {
    MuscleParams {
        max_isometric_force: 3549.0,
        optimal_fiber_length: 0.05,
        tendon_slack_length: 0.25,
        pennation_angle_at_optimal: 0.4363,
        ..Default::default()
    }
}

fn random_muscle(u: &mut impl FnMut() -> f64) -> MuscleParams {
    let p = MuscleParams {
        max_isometric_force: 100.0 + 5000.0 * u(),
        optimal_fiber_length: 0.02 + 0.2 * u(),
        tendon_slack_length: 0.01 + 0.4 * u(),
        pennation_angle_at_optimal: if u() < 0.2 { 0.0 } else { 0.5 * u() },
        fmax_tendon_strain: 0.02 + 0.1 * u(),
        minimum_activation: 0.01 + 0.1 * u(),
        af: 0.1 + 0.4 * u(),
        flen: 1.2 + 0.8 * u(),
        ..Default::default()
    };
    p.validate().unwrap();
    p
}

/// §4: eps_toe and k_lin make the tendon curve C1 with f_SE(eps_0^T) = 1;
/// exactly 0 at and below slack.
#[test]
fn tendon_curve_is_c1_and_reaches_one() {
    for e0 in [0.02, 0.033, 0.04, 0.1] {
        let (et, kl) = (toe_strain(e0), linear_stiffness(e0));
        assert!((et / e0 - 0.6086155379).abs() < 1e-9);
        assert!((kl * e0 - 1.7118717395).abs() < 1e-9);
        assert!((tendon_force_length(e0, e0) - 1.0).abs() < 1e-14);
        assert!((tendon_force_length_with(et, et, kl) - FTOE).abs() < 1e-15);
        let below = tendon_force_length_slope_with(et * (1.0 - 1e-12), et, kl);
        assert!((below - kl).abs() / kl < 1e-8, "{below} {kl}");
        assert_eq!(tendon_force_length(0.0, e0), 0.0);
        assert_eq!(tendon_force_length(-0.1, e0), 0.0);
    }
}

/// §5: the passive curve passes (1, 0) and (1 + eps_0^M, 1), is 0 below 1
/// and exponential above (no linear piece).
#[test]
fn passive_curve() {
    for (e0, k) in [(0.6, 5.0), (0.5, 4.0)] {
        assert_eq!(passive_force_length(1.0, e0, k), 0.0);
        assert_eq!(passive_force_length(0.7, e0, k), 0.0);
        assert!((passive_force_length(1.0 + e0, e0, k) - 1.0).abs() < 1e-14);
    }
    // with the opensim2 constants (eps_0^M 0.6, k_PE 4): 3.8458, where opensim2 continues linearly to 2.3333
    assert!((passive_force_length(1.8, 0.6, 4.0) - 3.8458).abs() < 1e-4);
}

/// §6: v(F) is continuous at 0, A and theta F_len A, C1 at both anchors,
/// and its slope halves across F = A; calcfvInv inverts it.
#[test]
fn force_velocity_inverse_pieces() {
    let (af, flen, th) = (0.25, 1.4, 0.95);
    for &a in &[0.01, 0.3, 1.0] {
        for &fal in &[0.2, 1.0] {
            let big_a = a * fal;
            let g = 0.25 + 0.75 * a;
            let v = |f: f64| force_velocity_inverse(f, a, fal, af, flen, th);
            // F = 0: -g, continuous and C1
            let h = 1e-9 * big_a;
            assert!((v(0.0).0 + g).abs() < 1e-14);
            assert!((v(h).0 - v(-h).0).abs() < 1e-7 * g);
            assert!((v(h).1 - v(-h).1).abs() < 1e-6 * v(h).1);
            // F = A: zero; slope ratio 2
            assert!(v(big_a).0.abs() < 1e-15);
            let (lo, hi) = (v(big_a * (1.0 - 1e-9)).1, v(big_a * (1.0 + 1e-9)).1);
            assert!((lo / hi - 2.0).abs() < 1e-6, "{lo} {hi}");
            // the eccentric anchor: continuous and C1
            let f1 = th * flen * big_a;
            let (below, above) = (v(f1 * (1.0 - 1e-12)), v(f1 * (1.0 + 1e-12)));
            assert!((below.0 - above.0).abs() < 1e-9 * below.0.abs().max(1.0));
            assert!((below.1 - above.1).abs() < 1e-6 * below.1);
            // calcfvInv inverts v
            for &vt in &[-0.9 * g, -0.1, 0.0, 0.05, 0.3] {
                let fv = force_velocity(vt, a, fal, af, flen, th, 1e-12, 100).unwrap();
                assert!(
                    (v(fv * big_a).0 - vt).abs() < 1e-11,
                    "a {a} fal {fal} v {vt}"
                );
            }
        }
    }
}

/// §2: activation-dependent time constants, activation clamped, excitation not.
#[test]
fn activation_dynamics() {
    // a = 0.5, u = 1.1: 48 1/s with tau_a = 10 ms (the spec's example)
    assert!((activation_rate_raw(1.1, 0.5, 0.01, 0.04, 0.01) - 48.0).abs() < 1e-12);
    // a state below a_min behaves as a_min: u = 0, a = 0.005 -> -0.129 1/s (tau_d 40 ms)
    let r = activation_rate_raw(0.0, 0.005, 0.01, 0.04, 0.01);
    assert!((r + 0.01 * 0.515 / 0.04).abs() < 1e-15, "{r}");
}

fn activation_rate_raw(u: f64, a: f64, ta: f64, td: f64, amin: f64) -> f64 {
    thelen::opensim4::curves::activation_rate(u, a, ta, td, amin)
}

/// The vectorized kernel is the scalar equations to ~1e-13 (in units of
/// v_max l_o for the fiber velocity), and its switching functions have the
/// signs of the scalar quantities.
#[test]
fn kernel_equals_the_scalar_equations() {
    const L: usize = 8;
    let mut u = rng(7);
    let mut worst = 0.0f64;
    let mut clamped = 0;
    for _ in 0..3000 {
        let ps: Vec<MuscleParams> = (0..L).map(|_| random_muscle(&mut u)).collect();
        let ms: Vec<Muscle> = ps.iter().map(Muscle::new).collect();
        let mut ml = MuscleLanes::<L>::default();
        for (i, m) in ms.iter().enumerate() {
            ml.set(i, m);
        }
        let (mut exc, mut y, mut lmt, vmt) = ([0.0; L], [[0.0; L]; 2], [0.0; L], [0.0; L]);
        for i in 0..L {
            let (p, m) = (&ps[i], &ms[i]);
            exc[i] = 1.4 * u() - 0.2;
            y[0][i] = 1.2 * u() - 0.1;
            y[1][i] = if u() < 0.1 {
                m.min_fiber_length * (0.5 + 0.5 * u())
            } else {
                p.optimal_fiber_length * (0.3 + 1.5 * u())
            };
            lmt[i] = p.tendon_slack_length * (0.97 + 0.15 * u()) + y[1][i] * (0.8 + 0.2 * u());
        }
        let r = ml.rates(&exc, &y, &lmt, &vmt);
        for i in 0..L {
            let m = &ms[i];
            let k = fiber_kinetics(m, y[0][i], y[1][i], lmt[i]);
            if k.tendon_length < 0.0 {
                continue;
            }
            clamped += k.clamped as u32;
            let unit = m.p.max_contraction_velocity * m.p.optimal_fiber_length;
            let dl = fiber_velocity(m, &k);
            let e = (r.d[1][i] - dl).abs() / (unit * (1.0 + (dl / unit).abs()));
            worst = worst.max(e);
            let da = activation_rate(m, exc[i], y[0][i]);
            assert!(
                (r.d[0][i] - da).abs() <= 1e-13 * (1.0 + da.abs()),
                "{} {}",
                r.d[0][i],
                da
            );
            // switch 0 is F - A: its sign is the velocity's (outside the clamp)
            if !k.clamped && (k.force - k.activation * k.fal).abs() > 1e-9 {
                assert_eq!(r.g[0][i] > 0.0, dl > 0.0);
            }
        }
    }
    assert!(worst < 1e-12, "worst {worst:e}");
    assert!(clamped > 50, "{clamped}");
    assert_eq!(NSWITCH, 10);
}

fn same(a: &Solution, b: &Solution) {
    assert_eq!(a.stats, b.stats);
    assert_eq!(a.status, b.status);
    for (x, y) in a
        .activation
        .iter()
        .zip(&b.activation)
        .chain(a.fiber_length.iter().zip(&b.fiber_length))
    {
        assert!(
            x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
            "{x} {y}"
        );
    }
}

/// 29 opensim4 muscles in lockstep equal single simulations bit for bit,
/// and every vector width gives the same bits.
#[test]
fn lockstep_equals_single_at_every_width() {
    let mut u = rng(29);
    let n = 29;
    let ps: Vec<MuscleParams> = (0..n).map(|_| random_muscle(&mut u)).collect();
    let ut: Vec<f64> = (0..=10).map(|i| 0.05 * i as f64).collect();
    let lt: Vec<f64> = (0..=25).map(|i| 0.02 * i as f64).collect();
    let ucs: Vec<Vec<[f64; 4]>> = (0..n)
        .map(|_| (0..10).map(|_| [1.3 * u() - 0.1, 0.0, 0.0, 0.0]).collect())
        .collect();
    let lcs: Vec<Vec<[f64; 4]>> = ps
        .iter()
        .map(|p| {
            let base = p.tendon_slack_length + p.optimal_fiber_length * (0.9 + 0.2 * u());
            let amp = p.optimal_fiber_length * 0.2 * u();
            (0..25)
                .map(|k| {
                    [
                        base + amp * (k as f64).sin(),
                        amp * (((k + 1) as f64).sin() - (k as f64).sin()) / 0.02,
                        0.0,
                        0.0,
                    ]
                })
                .collect()
        })
        .collect();
    let t_out: Vec<f64> = (0..=50).map(|i| 0.01 * i as f64).collect();
    let jobs: Vec<_> = (0..n)
        .map(|i| {
            let mut opts = Options {
                rtol: 1e-7,
                atol: [1e-9, 1e-11],
                ..Default::default()
            };
            if i % 11 == 4 {
                opts.max_steps = 3;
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
            (
                Muscle::new(&ps[i]),
                inputs,
                [0.05, ps[i].optimal_fiber_length],
                opts,
            )
        })
        .collect();
    let mut lockstep: Vec<Option<Solution>> = vec![None; n];
    simulate_many(&jobs, &t_out, |i, s| lockstep[i] = Some(s));
    let mut failed = 0;
    for (i, (m, inputs, y0, opts)) in jobs.iter().enumerate() {
        let alone = simulate_one(m, inputs, &t_out, *y0, opts);
        same(lockstep[i].as_ref().unwrap(), &alone);
        failed += alone.status.is_err() as u32;
    }
    assert!(failed >= 2);
    for v in [Vectors::Avx2, Vectors::Baseline, Vectors::Single] {
        let mut out: Vec<Option<Solution>> = vec![None; n];
        simulate_many_on(v, &jobs, &t_out, |i, s| out[i] = Some(s));
        for i in 0..n {
            same(out[i].as_ref().unwrap(), lockstep[i].as_ref().unwrap());
        }
    }
}

/// The rule: the root is isometric (fiber velocity ~0), on the ascending
/// limb it is the only root, and a fiber that would shorten below l_min
/// rests there (clamped).
#[test]
fn equilibrium_rule() {
    let m = Muscle::new(&soleus4());
    let mut n_clamped = 0;
    for k in 0..=60 {
        let lmt = 0.22 + 0.004 * k as f64;
        for &a in &[0.0, 0.01, 0.2, 0.7, 1.0] {
            let e = equilibrium_fiber_length(&m, a, lmt).unwrap();
            if e.clamped {
                n_clamped += 1;
                assert_eq!(e.fiber_length, m.min_fiber_length);
                assert!(residual(&m, a.max(0.01), m.min_fiber_length, lmt) <= 0.0);
                // resting: the fiber velocity is 0 (the clamp)
                let kin = fiber_kinetics(&m, a, e.fiber_length, lmt);
                assert!(kin.clamped);
                continue;
            }
            let kin = fiber_kinetics(&m, a, e.fiber_length, lmt);
            assert!(
                kin.norm_fiber_velocity.abs() < 1e-9,
                "a {a} lmt {lmt} v {}",
                kin.norm_fiber_velocity
            );
        }
    }
    assert!(n_clamped > 0);
}

/// OpenSim's initialisation converges on gait-like states (2-16 iterations
/// in OpenSim), and ends at l_min for a muscle-tendon unit shorter than slack.
#[test]
fn opensim_initialisation() {
    let m = Muscle::new(&soleus4());
    for k in 0..20 {
        let lmt = 0.27 + 0.002 * k as f64;
        let e = opensim_equilibrium(&m, 0.3, lmt, 0.0);
        assert_eq!(e.status, OpenSimStatus::Converged);
        let exact = equilibrium_fiber_length(&m, 0.3, lmt).unwrap().fiber_length;
        // with mtu_speed 0 both are the isometric root (OpenSim to its force tolerance)
        assert!(
            (e.fiber_length - exact).abs() < 1e-7 * exact,
            "{} {}",
            e.fiber_length,
            exact
        );
    }
    let e = opensim_equilibrium(&m, 0.3, 0.24, 0.0);
    assert_eq!(e.status, OpenSimStatus::MinimumLength);
    assert_eq!(e.fiber_length, m.min_fiber_length);
}
