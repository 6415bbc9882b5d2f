//! One muscle's simulation in the core: the activation's closed form under
//! steps, knots and events landed on exactly, the width floor, batches equal
//! to single solves whatever the thread count.

use thelen::batch::{self, Job};
use thelen::params::MuscleParams;
use thelen::signal::{Kind, Signal};
use thelen::simulate::{simulate, Inputs, Options};
use thelen::Muscle;

mod common;
use common::soleus;

fn steps<'a>(times: &'a [f64], coef: &'a [[f64; 4]], initial: f64) -> Signal<'a> {
    Signal {
        kind: Kind::Steps,
        times,
        coef,
        initial,
    }
}

#[test]
fn activation_follows_the_closed_form_under_steps() {
    // node i+1 holds on (t_i, t_i+1]: 0.3 on (0, 0.2], 0.05 on (0.2, 0.5]
    let times = [0.0, 0.2, 0.5];
    let coef = [[0.3, 0.0, 0.0, 0.0], [0.05, 0.0, 0.0, 0.0]];
    let exc = steps(&times, &coef, 0.3);
    let c = [[0.30, 0.0, 0.0, 0.0]];
    let mtu = Signal::constant(&c);
    let t_out: Vec<f64> = (0..=50).map(|i| i as f64 * 0.01).collect();
    let opts = Options {
        rtol: 1e-10,
        atol: [1e-12, 1e-12],
        ..Default::default()
    };
    let lm0 =
        thelen::equilibrium::equilibrium_fiber_length(&thelen::Muscle::new(&soleus()), 0.3, 0.30)
            .unwrap();
    let sol = simulate(
        &soleus(),
        &Inputs {
            excitation: exc,
            mtu_length: mtu,
        },
        &t_out,
        [0.3, lm0],
        &opts,
    );
    assert!(sol.status.is_ok());
    for (j, &t) in t_out.iter().enumerate() {
        let exact = if t <= 0.2 {
            0.3
        } else {
            0.05 + 0.25 * (-(t - 0.2) / 0.04f64).exp()
        };
        assert!(
            (sol.activation[j] - exact).abs() < 1e-9,
            "t={t}: {} vs {exact}",
            sol.activation[j]
        );
    }
    // the isometric start stays isometric while the excitation holds
    assert!((sol.fiber_length[10] - lm0).abs() < 1e-12);
    // one segment per piece of the excitation
    assert_eq!(sol.stats.n_segments, 2);
}

#[test]
fn fiber_stays_at_the_width_when_pushed() {
    let p = soleus();
    let w = p.muscle_width();
    let e = [[0.5, 0.0, 0.0, 0.0]];
    let times = [0.0, 0.1];
    let mtu_coef = [[0.26, -0.05, 0.0, 0.0]]; // shortening at 5 cm/s
    let mtu = Signal {
        kind: Kind::Continuous,
        times: &times,
        coef: &mtu_coef,
        initial: 0.26,
    };
    let t_out = [0.0, 0.05, 0.1];
    let sol = simulate(
        &p,
        &Inputs {
            excitation: Signal::constant(&e),
            mtu_length: mtu,
        },
        &t_out,
        [0.5, w],
        &Options::default(),
    );
    assert!(sol.status.is_ok());
    assert!(
        sol.fiber_length.iter().all(|&l| l >= w),
        "{:?}",
        sol.fiber_length
    );
}

#[test]
fn batch_is_bit_for_bit_whatever_the_threads() {
    let times: Vec<f64> = (0..=20).map(|i| i as f64 * 0.025).collect();
    let n = 6;
    let coefs: Vec<Vec<[f64; 4]>> = (0..n)
        .map(|i| {
            (0..20)
                .map(|k| {
                    [
                        0.05 + 0.9 * (((i * 7 + k * 3) % 10) as f64) / 9.0,
                        0.0,
                        0.0,
                        0.0,
                    ]
                })
                .collect()
        })
        .collect();
    let mtu_c = [[0.295, 0.0, 0.0, 0.0]];
    let jobs: Vec<Job<Muscle>> = (0..n)
        .map(|i| Job {
            muscle: Muscle::new(&MuscleParams {
                max_isometric_force: 3000.0 + 100.0 * i as f64,
                ..soleus()
            }),
            inputs: Inputs {
                excitation: steps(&times, &coefs[i], 0.05),
                mtu_length: Signal::constant(&mtu_c),
            },
            initial: [f64::NAN, f64::NAN],
            options: Options::default(),
        })
        .collect();
    let t_out: Vec<f64> = (0..=50).map(|i| i as f64 * 0.01).collect();
    let one = run(&jobs, &t_out, 1);
    let two = run(&jobs, &t_out, 2);
    assert_eq!(one, two);
    // and a muscle alone gives its row of the batch
    let nt = t_out.len();
    let alone = run(&jobs[3..4], &t_out, 1);
    for q in 0..batch::sim_quantities::<Muscle>() {
        let (a, b) = (&alone[q][..], &one[q][3 * nt..4 * nt]);
        assert!(
            a.iter()
                .zip(b)
                .all(|(x, y)| x == y || (x.is_nan() && y.is_nan())),
            "quantity {q}"
        );
    }
}

/// More muscles than one thread takes alone: the threads draw them from one
/// shared counter, in an order that depends on the timing, and still every
/// muscle gets the bits it gets alone; a muscle whose start state fails (an
/// impossible muscle-tendon length) fails alone, with its error.
#[test]
fn shared_batch_is_bit_for_bit_whatever_the_threads() {
    let times: Vec<f64> = (0..=20).map(|i| i as f64 * 0.025).collect();
    let n = 75;
    let coefs: Vec<Vec<[f64; 4]>> = (0..n)
        .map(|i| {
            (0..20)
                .map(|k| {
                    [
                        0.05 + 0.9 * (((i * 7 + k * 3) % 10) as f64) / 9.0,
                        0.0,
                        0.0,
                        0.0,
                    ]
                })
                .collect()
        })
        .collect();
    let mtu_c: Vec<[[f64; 4]; 1]> = (0..n)
        .map(|i| {
            [[
                if i % 31 == 5 {
                    -1.0
                } else {
                    0.29 + 0.0002 * i as f64
                },
                0.0,
                0.0,
                0.0,
            ]]
        })
        .collect();
    let jobs: Vec<Job<Muscle>> = (0..n)
        .map(|i| Job {
            muscle: Muscle::new(&MuscleParams {
                max_isometric_force: 3000.0 + 10.0 * i as f64,
                ..soleus()
            }),
            inputs: Inputs {
                excitation: steps(&times, &coefs[i], 0.05),
                mtu_length: Signal::constant(&mtu_c[i]),
            },
            initial: [f64::NAN, f64::NAN],
            options: Options {
                rtol: 1e-7,
                ..Options::default()
            },
        })
        .collect();
    let t_out: Vec<f64> = (0..=50).map(|i| i as f64 * 0.01).collect();
    let nt = t_out.len();
    let (one, status1) = run_status(&jobs, &t_out, 1);
    for threads in [2, 3] {
        let (many, status) = run_status(&jobs, &t_out, threads);
        let bits = |b: &Vec<Vec<f64>>| {
            b.iter()
                .map(|q| q.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&one), bits(&many), "{threads} threads");
        assert_eq!(format!("{status1:?}"), format!("{status:?}"));
    }
    for (i, (stats, st)) in status1.iter().enumerate() {
        assert_eq!(st.is_err(), i % 31 == 5, "muscle {i}: {st:?}");
        if i % 31 == 5 {
            assert_eq!(stats.n_fev, 0);
            assert!(one[0][i * nt..(i + 1) * nt].iter().all(|x| x.is_nan()));
        }
    }
    // a muscle alone gives its row of the batch
    let (alone, _) = run_status(&jobs[40..41], &t_out, 1);
    for q in 0..batch::sim_quantities::<Muscle>() {
        let same = alone[q]
            .iter()
            .zip(&one[q][40 * nt..41 * nt])
            .all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same, "quantity {q}");
    }
}

type Status = Vec<(
    thelen::simulate::Stats,
    Result<(), thelen::error::ThelenError>,
)>;

/// [`run`] that returns each muscle's stats and status too, failures included.
fn run_status(jobs: &[Job<Muscle>], t_out: &[f64], threads: usize) -> (Vec<Vec<f64>>, Status) {
    let n = jobs.len();
    let mut bufs: Vec<Vec<f64>> = (0..batch::sim_quantities::<Muscle>())
        .map(|_| vec![0.0; n * t_out.len()])
        .collect();
    let status = {
        let mut out: Vec<&mut [f64]> = bufs.iter_mut().map(|b| b.as_mut_slice()).collect();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| batch::simulate_many(jobs, t_out, &mut out, &batch::NEVER))
    };
    (bufs, status)
}

/// Simulate `jobs` on `threads` threads; the output buffers, one per quantity.
fn run(jobs: &[Job<Muscle>], t_out: &[f64], threads: usize) -> Vec<Vec<f64>> {
    let n = jobs.len();
    let mut bufs: Vec<Vec<f64>> = (0..batch::sim_quantities::<Muscle>())
        .map(|_| vec![0.0; n * t_out.len()])
        .collect();
    {
        let mut out: Vec<&mut [f64]> = bufs.iter_mut().map(|b| b.as_mut_slice()).collect();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let status = pool.install(|| batch::simulate_many(jobs, t_out, &mut out, &batch::NEVER));
        assert!(status.iter().all(|(_, s)| s.is_ok()));
    }
    bufs
}

/// `max_steps` bounds the step attempts of the whole simulation, not of each
/// knot segment: 100 excitation steps need more than 50 attempts in all.
#[test]
fn max_steps_counts_the_whole_simulation() {
    let times: Vec<f64> = (0..=100).map(|i| 0.01 * i as f64).collect();
    let coef: Vec<[f64; 4]> = (0..100)
        .map(|i| [if i % 2 == 0 { 0.9 } else { 0.1 }, 0.0, 0.0, 0.0])
        .collect();
    let exc = steps(&times, &coef, 0.1);
    let c = [[0.30, 0.0, 0.0, 0.0]];
    let mtu = Signal::constant(&c);
    let t_out = [0.0, 1.0];
    let inputs = Inputs {
        excitation: exc,
        mtu_length: mtu,
    };
    let ok = simulate(&soleus(), &inputs, &t_out, [0.1, 0.05], &Options::default());
    assert!(ok.status.is_ok());
    let attempts = ok.stats.n_accepted + ok.stats.n_rejected;
    assert!(
        attempts > 200 && ok.stats.n_segments == 100,
        "{:?}",
        ok.stats
    );
    let capped = simulate(
        &soleus(),
        &inputs,
        &t_out,
        [0.1, 0.05],
        &Options {
            max_steps: 50,
            ..Default::default()
        },
    );
    let msg = format!("{}", capped.status.unwrap_err());
    assert!(msg.contains("more than 50 steps"), "{msg}");
    assert!(
        capped.stats.n_accepted + capped.stats.n_rejected <= 50,
        "{:?}",
        capped.stats
    );
}

/// `Signal::at_sorted` (a forward walk over sorted times) gives what
/// `value` and `derivative` give, at knots, between them and at the ends,
/// for every kind of signal.
#[test]
fn at_sorted_equals_value_and_derivative() {
    let times = [0.0, 0.1, 0.25, 0.4, 1.0];
    let coef = [
        [0.3, 1.0, -2.0, 0.5],
        [0.2, 0.0, 3.0, 1.0],
        [0.9, -1.0, 0.0, 0.0],
        [0.1, 0.2, 0.3, 0.4],
    ];
    let c = [[0.7, 0.0, 0.0, 0.0]];
    let sigs = [
        Signal {
            kind: Kind::Continuous,
            times: &times,
            coef: &coef,
            initial: 0.3,
        },
        steps(&times, &coef, 0.55),
        Signal::constant(&c),
    ];
    let mut ts: Vec<f64> = (0..=200).map(|i| i as f64 / 200.0).collect();
    ts.extend_from_slice(&times);
    ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    for sig in &sigs {
        let mut cursor = 0;
        for &t in &ts {
            let (v, d) = sig.at_sorted(t, &mut cursor);
            assert_eq!(
                (v.to_bits(), d.to_bits()),
                (sig.value(t).to_bits(), sig.derivative(t).to_bits()),
                "{:?} at {t}",
                sig.kind
            );
        }
    }
}
