//! The OpenSim 3.x formulations (`thelen::opensim3`, docs/opensim3.md):
//! their lanes against the scalar equations for both activation rules;
//! "opensim3" is "opensim4" driven by the excitation clamped to [a_min, 1]
//! (bit for bit, scalar and lanes); the 3.0 rule's steady state; the C
//! runtime's `rand()` that stands in for 3.x's random step; 3.x's series
//! stiffness; 3.x's initialisation against 4.x's on well-posed states.

use thelen::formulation::{Formulation, LaneKernel};
use thelen::opensim3::equilibrium::{
    force_velocity_3x, opensim_equilibrium, MsvcRand, OPENSIM3_MAX_ITERATIONS,
};
use thelen::opensim3::lanes::MuscleLanes as Lanes3;
use thelen::opensim3::muscle::series_stiffness;
use thelen::opensim3::{Muscle30, Muscle31, V30, V31};
use thelen::opensim4::curves::force_velocity;
use thelen::opensim4::equilibrium::{
    equilibrium_fiber_length, opensim_equilibrium as opensim_equilibrium_4, OpenSimStatus,
};
use thelen::opensim4::lanes::MuscleLanes as Lanes4;
use thelen::opensim4::params::SIGNIFICANT_REAL;
use thelen::opensim4::{Muscle as Muscle4, MuscleParams};
use thelen::signal::{Kind, Signal};
use thelen::simulate::{simulate_one, Inputs, Options};

mod common;
use common::rng;

const L: usize = 8;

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
        minimum_activation: if u() < 0.3 { 0.01 } else { 0.01 + 0.1 * u() },
        activation_time_constant: 0.005 + 0.02 * u(),
        deactivation_time_constant: 0.02 + 0.06 * u(),
        af: 0.1 + 0.4 * u(),
        flen: 1.2 + 0.8 * u(),
        ..Default::default()
    };
    p.validate().unwrap();
    p
}

/// `L` random muscles and states: excitations in [-0.3, 1.4] (below a_min,
/// above 1, some exactly a_min, 0 and 1), activation states in [-0.1, 1.2].
#[allow(clippy::type_complexity)]
fn random_lanes(
    u: &mut impl FnMut() -> f64,
) -> (
    Vec<MuscleParams>,
    [f64; L],
    [[f64; L]; 2],
    [f64; L],
    [f64; L],
) {
    let ps: Vec<MuscleParams> = (0..L).map(|_| random_muscle(u)).collect();
    let (mut exc, mut y, mut lmt, mut vmt) = ([0.0; L], [[0.0; L]; 2], [0.0; L], [0.0; L]);
    for i in 0..L {
        let p = &ps[i];
        let m = Muscle4::new(p);
        exc[i] = match (8.0 * u()) as u32 {
            0 => p.minimum_activation,
            1 => 0.0,
            2 => 1.0,
            _ => 1.7 * u() - 0.3,
        };
        y[0][i] = 1.3 * u() - 0.1;
        y[1][i] = if u() < 0.1 {
            m.min_fiber_length * (0.5 + 0.5 * u())
        } else {
            p.optimal_fiber_length * (0.3 + 1.5 * u())
        };
        lmt[i] = p.tendon_slack_length * (0.97 + 0.15 * u()) + y[1][i] * (0.8 + 0.2 * u());
        vmt[i] = (2.0 * u() - 1.0) * p.max_contraction_velocity * p.optimal_fiber_length;
    }
    (ps, exc, y, lmt, vmt)
}

/// The lanes of rule `R` against the scalar `Formulation::derivatives`:
/// the activation rate to 1e-13 relative (3.0's lanes multiply by 1/tau
/// where the scalar divides), the fiber velocity to 1e-12 of v_max l_o.
fn lanes_equal_scalar<M: Formulation<Params = MuscleParams>>(seed: u64)
where
    M::Lanes<L>: LaneKernel<L, M>,
{
    let mut u = rng(seed);
    let (mut worst_a, mut worst_l, mut n) = (0.0f64, 0.0f64, 0);
    for _ in 0..2000 {
        let (ps, exc, y, lmt, vmt) = random_lanes(&mut u);
        let ms: Vec<M> = ps.iter().map(M::new).collect();
        let mut ml = M::Lanes::<L>::default();
        for (i, m) in ms.iter().enumerate() {
            ml.set(i, m);
        }
        let r = ml.rates(&exc, &y, &lmt, &vmt);
        for i in 0..L {
            let Ok((da, dl)) = ms[i].derivatives(exc[i], y[0][i], y[1][i], lmt[i], vmt[i]) else {
                continue;
            };
            let p = &ps[i];
            let unit = p.max_contraction_velocity * p.optimal_fiber_length;
            worst_a = worst_a
                .max((r.d[0][i] - da).abs() / (1.0 / p.activation_time_constant).max(da.abs()));
            worst_l = worst_l.max((r.d[1][i] - dl).abs() / (unit * (1.0 + (dl / unit).abs())));
            n += 1;
        }
    }
    assert!(worst_a < 1e-13, "{}: activation rate {worst_a:e}", M::NAME);
    assert!(worst_l < 1e-12, "{}: fiber velocity {worst_l:e}", M::NAME);
    assert!(n > 10000, "{n}");
}

#[test]
fn lanes_equal_the_scalar_equations_opensim3() {
    lanes_equal_scalar::<Muscle31>(31);
}

#[test]
fn lanes_equal_the_scalar_equations_opensim30() {
    lanes_equal_scalar::<Muscle30>(30);
}

/// 3.0's switching function of the activation rule is u_c - a_hat, and
/// its sign picks the time constant.
#[test]
fn opensim30_switching_function() {
    let mut u = rng(300);
    for _ in 0..500 {
        let (ps, exc, y, lmt, vmt) = random_lanes(&mut u);
        let mut ml = Lanes3::<L, V30>::default();
        for (i, p) in ps.iter().enumerate() {
            ml.set(i, &Muscle30::new(p));
        }
        let r = ml.rates(&exc, &y, &lmt, &vmt);
        for i in 0..L {
            let amin = ps[i].minimum_activation;
            let u_c = exc[i].clamp(0.0, 1.0);
            let a_hat = (y[0][i].clamp(amin, 1.0) - amin) / (1.0 - amin);
            assert_eq!(r.g[6][i].to_bits(), (u_c - a_hat).to_bits());
            if r.d[0][i] != 0.0 {
                assert_eq!(r.d[0][i] > 0.0, r.g[6][i] > 0.0);
            }
        }
    }
}

/// "opensim3" at excitation u is "opensim4" at clamp(u, a_min, 1), bit
/// for bit: every output of the scalar evaluation (the muscle stiffness
/// aside, 3.x's own formula), the derivatives, and the lanes (rates and
/// switching functions).
#[test]
fn opensim3_is_opensim4_at_the_clamped_excitation() {
    let mut u = rng(34);
    let mut n = 0;
    for _ in 0..1000 {
        let (ps, exc, y, lmt, vmt) = random_lanes(&mut u);
        let (mut l3, mut l4) = (Lanes3::<L, V31>::default(), Lanes4::<L>::default());
        let mut exc_c = [0.0; L];
        for (i, p) in ps.iter().enumerate() {
            l3.set(i, &Muscle31::new(p));
            l4.set(i, &Muscle4::new(p));
            exc_c[i] = exc[i].clamp(p.minimum_activation, 1.0);
        }
        let (r3, r4) = (
            l3.rates(&exc, &y, &lmt, &vmt),
            l4.rates(&exc_c, &y, &lmt, &vmt),
        );
        for i in 0..L {
            for k in 0..2 {
                assert_eq!(r3.d[k][i].to_bits(), r4.d[k][i].to_bits());
            }
            for k in 0..r3.g.len() {
                assert_eq!(r3.g[k][i].to_bits(), r4.g[k][i].to_bits());
            }
            assert_eq!(r3.ok[i], r4.ok[i]);
            let (m3, m4) = (Muscle31::new(&ps[i]), Muscle4::new(&ps[i]));
            let (d3, d4) = (
                m3.derivatives(exc[i], y[0][i], y[1][i], lmt[i], vmt[i]),
                m4.derivatives(exc_c[i], y[0][i], y[1][i], lmt[i], vmt[i]),
            );
            let (Ok(d3), Ok(d4)) = (&d3, &d4) else {
                assert!(d3.is_err() && d4.is_err());
                continue;
            };
            assert_eq!(
                (d3.0.to_bits(), d3.1.to_bits()),
                (d4.0.to_bits(), d4.1.to_bits())
            );
            let (mut o3, mut o4) = (
                vec![0.0; Muscle31::OUTPUTS.len()],
                vec![0.0; Muscle4::OUTPUTS.len()],
            );
            // a state some of whose quantities do not fit a double is refused by both (docs/reliability.md)
            let e3 = m3.evaluate(y[0][i], y[1][i], lmt[i], exc[i], vmt[i], &mut o3);
            let e4 = m4.evaluate(y[0][i], y[1][i], lmt[i], exc_c[i], vmt[i], &mut o4);
            if e3.is_err() || e4.is_err() {
                assert_eq!(format!("{e3:?}"), format!("{e4:?}"));
                continue;
            }
            for (k, name) in Muscle4::OUTPUTS.iter().enumerate() {
                if *name != "muscle_stiffness" {
                    assert!(
                        o3[k].to_bits() == o4[k].to_bits() || (o3[k].is_nan() && o4[k].is_nan()),
                        "{name} {} {}",
                        o3[k],
                        o4[k]
                    );
                }
            }
            n += 1;
        }
    }
    assert!(n > 5000, "{n}");
}

/// 3.1-3.3: an excitation at or below a_min holds an activation state at
/// a_min (4.x's falls below it).
#[test]
fn opensim3_holds_a_min() {
    let m3 = Muscle31::new(&soleus4());
    let m4 = Muscle4::new(&soleus4());
    let (da3, _) = m3.derivatives(0.0, 0.01, 0.05, 0.3, 0.0).unwrap();
    let (da4, _) = m4.derivatives(0.0, 0.01, 0.05, 0.3, 0.0).unwrap();
    assert_eq!(da3, 0.0);
    assert!((da4 + 0.01 * 0.515 / 0.05).abs() < 1e-15, "{da4}");
    // above 1: clamped to 1
    assert_eq!(m3.derivatives(1.5, 1.0, 0.05, 0.3, 0.0).unwrap().0, 0.0);
}

/// OpenSim 3.0's rule: the rate vanishes at a = a_min + (1 - a_min) u_c,
/// is positive below and negative above, and a simulation at a constant
/// excitation settles there (u = 0.01 gives 0.0199, not 0.01).
#[test]
fn opensim30_steady_state() {
    let p = MuscleParams {
        minimum_activation: 0.01,
        ..soleus4()
    };
    let m = Muscle30::new(&p);
    for &exc in &[-0.2, 0.0, 0.01, 0.2, 0.5, 0.9, 1.0, 1.3] {
        let u_c: f64 = if exc < 0.0 {
            0.0
        } else if exc > 1.0 {
            1.0
        } else {
            exc
        };
        let a_ss = 0.01 + 0.99 * u_c;
        let (da, _) = m.derivatives(exc, a_ss, 0.05, 0.3, 0.0).unwrap();
        assert!(da.abs() < 1e-13, "u {exc}: {da}");
        if a_ss < 1.0 {
            assert!(m.derivatives(exc, a_ss + 1e-3, 0.05, 0.3, 0.0).unwrap().0 < 0.0);
        }
        if a_ss > 0.01 {
            assert!(m.derivatives(exc, a_ss - 1e-3, 0.05, 0.3, 0.0).unwrap().0 > 0.0);
        }
    }
    // the deactivation time constant is multiplied by 0.5 + 1.5 a_hat: at a_hat = 0.5, u_c = 0
    let a = 0.01 + 0.99 * 0.5;
    let (da, _) = m.derivatives(0.0, a, 0.05, 0.3, 0.0).unwrap();
    assert!(
        (da - (-0.5 / (p.deactivation_time_constant * 1.25))).abs() < 1e-12,
        "{da}"
    );
    // a simulation from a = 0.5 at u = 0.01 settles at 0.0199
    let ut = [0.0];
    let uc = [[0.01, 0.0, 0.0, 0.0]];
    let lt = [0.0];
    let lc = [[0.3, 0.0, 0.0, 0.0]];
    let inputs = Inputs {
        excitation: Signal {
            kind: Kind::Steps,
            times: &ut,
            coef: &uc,
            initial: 0.01,
        },
        mtu_length: Signal {
            kind: Kind::Steps,
            times: &lt,
            coef: &lc,
            initial: 0.3,
        },
    };
    let t_out = [0.0, 2.0];
    let opts = Options {
        rtol: 1e-10,
        atol: [1e-12, 1e-14],
        ..Default::default()
    };
    let s = simulate_one(&m, &inputs, &t_out, [0.5, 0.05], &opts);
    assert!(s.status.is_ok());
    assert!(
        (s.activation[1] - 0.0199).abs() < 1e-9,
        "{}",
        s.activation[1]
    );
    let s3 = simulate_one(&Muscle31::new(&p), &inputs, &t_out, [0.5, 0.05], &opts);
    assert!(
        (s3.activation[1] - 0.01).abs() < 1e-9,
        "{}",
        s3.activation[1]
    );
}

/// The C runtime's rand() of OpenSim 3.x's Windows builds, from its initial seed 1.
#[test]
fn msvc_rand_sequence() {
    let mut r = MsvcRand::new();
    let first: Vec<u32> = (0..5).map(|_| r.next_value()).collect();
    assert_eq!(first, [41, 18467, 6334, 26500, 19169]);
    let mut d = MsvcRand::default();
    assert_eq!(d.next_value(), 41);
    assert_eq!(MsvcRand::RAND_MAX, 32767);
    assert!((0..100_000).all(|_| r.next_value() <= MsvcRand::RAND_MAX));
}

/// 3.x's series stiffness: k_f k_T / (k_f + k_T) without 4.5.1's guard
/// (which gives 0 where |k_f + k_T| <= SignificantReal), 0 where the sum is exactly 0.
#[test]
fn series_stiffness_3x() {
    assert_eq!(series_stiffness(2.0, 2.0), 1.0);
    assert_eq!(series_stiffness(3.0, 6.0), 2.0);
    assert_eq!(series_stiffness(0.0, 5.0), 0.0);
    assert_eq!(series_stiffness(0.0, 0.0), 0.0);
    assert_eq!(series_stiffness(-1.0, 1.0), 0.0); // the sum is exactly 0
                                                  // a tiny sum: 3.x's formula, where 4.5.1+ report 0
    let (kf, kt) = (1e-20, 1e-20);
    assert!(kf + kt <= SIGNIFICANT_REAL);
    assert_eq!(series_stiffness(kf, kt), 5e-21);
    // the evaluation reports it
    let m = Muscle31::new(&soleus4());
    let mut o = vec![0.0; Muscle31::OUTPUTS.len()];
    m.evaluate(0.4, 0.05, 0.3, 0.5, 0.0, &mut o).unwrap();
    let ix = |name: &str| Muscle31::OUTPUTS.iter().position(|n| *n == name).unwrap();
    let want = series_stiffness(
        o[ix("fiber_stiffness_along_tendon")],
        o[ix("tendon_stiffness")],
    );
    assert_eq!(o[ix("muscle_stiffness")], want);
    assert!(want > 0.0);
}

/// 3.x's force-velocity inverse is 4.x's without the clamp at 0: equal
/// where 4.x's is positive, negative where 4.x's is 0.
#[test]
fn force_velocity_inverse_unclamped() {
    let (af, flen, th) = (0.25, 1.4, 0.95);
    for &a in &[0.05, 0.3, 1.0] {
        let g = 0.25 + 0.75 * a;
        for &v in &[-0.9 * g, -0.2, 0.0, 0.2] {
            let f3 = force_velocity_3x(v, a, 0.8, af, flen, th, 1e-10, 100).unwrap();
            let f4 = force_velocity(v, a, 0.8, af, flen, th, 1e-10, 100).unwrap();
            assert_eq!(f3, f4);
        }
        // faster than the curve's -g: the extrapolation goes below 0
        let f3 = force_velocity_3x(-1.2 * g, a, 0.8, af, flen, th, 1e-10, 100).unwrap();
        let f4 = force_velocity(-1.2 * g, a, 0.8, af, flen, th, 1e-10, 100).unwrap();
        assert!(f3 < 0.0 && f4 == 0.0, "{f3} {f4}");
    }
}

/// 3.x's initialisation converges on well-posed states to within its force
/// tolerance of 4.x's (and of the isometric root at zero speed); a unit
/// shorter than slack ends at l_min; the clamped activation is used.
#[test]
fn initialisation_agrees_with_4x_where_well_posed() {
    for p in [
        soleus4(),
        MuscleParams {
            pennation_angle_at_optimal: 0.0,
            ..soleus4()
        },
    ] {
        let m = Muscle4::new(&p);
        let tol = (1e-8 * p.max_isometric_force).max(10.0 * SIGNIFICANT_REAL);
        for k in 0..20 {
            let lmt = 0.27 + 0.003 * k as f64;
            for &(a, v) in &[(0.3, 0.0), (0.8, 0.0), (0.3, 0.1), (0.6, -0.1)] {
                let e3 = opensim_equilibrium(&m, a, lmt, v);
                let e4 = opensim_equilibrium_4(&m, a, lmt, v);
                assert_eq!(e3.status, OpenSimStatus::Converged, "lmt {lmt} a {a} v {v}");
                assert_eq!(e4.status, OpenSimStatus::Converged);
                assert!(e3.residual.abs() < tol && e3.iterations < OPENSIM3_MAX_ITERATIONS);
                // both are roots of a force balance to tol; the fiber lengths within what tol allows
                let stiff = p.max_isometric_force / p.optimal_fiber_length;
                assert!(
                    (e3.fiber_length - e4.fiber_length).abs() < 1e-4 * p.optimal_fiber_length,
                    "{} {}",
                    e3.fiber_length,
                    e4.fiber_length
                );
                if v == 0.0 {
                    let exact = equilibrium_fiber_length(&m, a, lmt).unwrap().fiber_length;
                    assert!(
                        (e3.fiber_length - exact).abs() < 10.0 * tol / stiff + 1e-9 * exact,
                        "{} {}",
                        e3.fiber_length,
                        exact
                    );
                    assert!(
                        (e3.fiber_length - e4.fiber_length).abs()
                            < 10.0 * tol / stiff + 1e-9 * exact
                    );
                }
            }
        }
    }
    let m = Muscle4::new(&soleus4());
    let e = opensim_equilibrium(&m, 0.3, 0.24, 0.0);
    assert_eq!(e.status, OpenSimStatus::MinimumLength);
    assert_eq!(e.fiber_length, m.min_fiber_length);
    // an activation below a_min is used clamped (3.x writes it back)
    let (lo, at) = (
        opensim_equilibrium(&m, -0.5, 0.3, 0.0),
        opensim_equilibrium(&m, 0.01, 0.3, 0.0),
    );
    assert_eq!(lo.fiber_length.to_bits(), at.fiber_length.to_bits());
}

/// Where 3.x finds nothing in 200 iterations it returns the optimal fiber
/// length and a tendon force of 0 (a warning in 3.x, not an error).
#[test]
fn initialisation_failure_is_the_optimal_length() {
    let mut u = rng(200);
    let mut failed = 0;
    for _ in 0..400 {
        let p = random_muscle(&mut u);
        let m = Muscle4::new(&p);
        let lmt = p.tendon_slack_length * (1.0 + 3.0 * p.fmax_tendon_strain * u())
            + p.optimal_fiber_length * (0.2 + 1.8 * u());
        let v = (4.0 * u() - 2.0) * p.max_contraction_velocity * p.optimal_fiber_length;
        let e = opensim_equilibrium(&m, 0.02 * u(), lmt, v);
        if e.status == OpenSimStatus::Failed {
            failed += 1;
            assert_eq!(e.fiber_length, p.optimal_fiber_length);
            assert_eq!(e.tendon_force, 0.0);
            assert_eq!(e.iterations, OPENSIM3_MAX_ITERATIONS);
        }
    }
    assert!(failed > 0, "no failure among the cases");
}
