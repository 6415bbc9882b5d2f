//! Times the state-derivative loop of the core alone (no Python): ns per
//! state, for the opensim2 formulation and (argument `opensim4`) the opensim4 one.
use std::time::Instant;
use thelen::batch::{derivatives_many, Column, ParamColumns, StateColumns};
use thelen::Formulation;

fn time<M: Formulation>(values: &[f64]) {
    let n = 1_000_000usize;
    let pv: Vec<[f64; 1]> = values.iter().map(|&x| [x]).collect();
    let cols: Vec<Column> = pv.iter().map(|v| Column(&v[..])).collect();
    let pc = ParamColumns(&cols);
    let mut s = 12345u64;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let a: Vec<f64> = (0..n).map(|_| rnd()).collect();
    let u: Vec<f64> = (0..n).map(|_| rnd()).collect();
    let lm: Vec<f64> = (0..n).map(|_| 0.03 + 0.05 * rnd()).collect();
    let lmt: Vec<f64> = lm
        .iter()
        .map(|&l| 0.25 + 0.9 * l - 0.005 + 0.015 * rnd())
        .collect();
    let v0 = [0.0];
    let st = StateColumns {
        activation: Column(&a),
        fiber_length: Column(&lm),
        mtu_length: Column(&lmt),
        excitation: Some(Column(&u)),
        mtu_speed: Column(&v0),
    };
    let mut da = vec![0.0; n];
    let mut dl = vec![0.0; n];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    for _ in 0..3 {
        let t = Instant::now();
        pool.install(|| {
            derivatives_many::<M>(&pc, &st, n, &mut da, &mut dl, &thelen::batch::NEVER)
        })
        .unwrap();
        println!(
            "{} {:.1} ns/state",
            M::NAME,
            t.elapsed().as_secs_f64() / n as f64 * 1e9
        );
    }
    println!("{}", dl.iter().sum::<f64>());
}

fn main() {
    let four = std::env::args().nth(1).as_deref() == Some("opensim4");
    if four {
        let p = thelen::opensim4::MuscleParams {
            max_isometric_force: 3549.0,
            optimal_fiber_length: 0.05,
            tendon_slack_length: 0.25,
            pennation_angle_at_optimal: 0.4363,
            ..Default::default()
        };
        time::<thelen::opensim4::Muscle>(&p.to_array());
    } else {
        let p = thelen::MuscleParams {
            max_isometric_force: 3549.0,
            optimal_fiber_length: 0.05,
            tendon_slack_length: 0.25,
            pennation_angle_at_optimal: 0.4363,
            ..Default::default()
        };
        time::<thelen::Muscle>(&p.to_array());
    }
}
