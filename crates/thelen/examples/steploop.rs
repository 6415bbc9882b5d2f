//! Times `stepper::Muscles::step` for one muscle (the core's share of a `thelen.Muscles.step` call).
use thelen::batch::{Column, NEVER};
use thelen::formulation::Formulation;
use thelen::opensim4::Muscle;
use thelen::simulate::Options;
use thelen::stepper::Muscles;

fn main() {
    let p = thelen::opensim4::params::MuscleParams {
        max_isometric_force: 3549.0,
        optimal_fiber_length: 0.05,
        tendon_slack_length: 0.25,
        pennation_angle_at_optimal: 0.43633231,
        ..Default::default()
    };
    let m = <Muscle as Formulation>::new(&p);
    let opts = Options {
        rtol: 1e-8,
        atol: [1e-10, 5e-12],
        ..Default::default()
    };
    let mut s = Muscles::new(vec![m], vec![opts], vec![[0.2, 0.048]], 0.0).unwrap();
    let mut out = vec![0.0];
    let n = 200_000;
    for round in 0..3 {
        let t0 = std::time::Instant::now();
        for _ in 0..n {
            let mut o = [&mut out[..]];
            s.step(
                1e-3,
                Column(&[0.5]),
                Column(&[0.30]),
                Column(&[0.0]),
                &[6],
                &mut o,
                &NEVER,
            )
            .unwrap();
        }
        println!(
            "round {round}: {:.3} us per step, force {}",
            t0.elapsed().as_secs_f64() / n as f64 * 1e6,
            out[0]
        );
    }
}
