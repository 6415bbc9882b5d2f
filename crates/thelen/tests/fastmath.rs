//! `fastmath::ln_polynomial` (the step-size controller's logarithm, for every
//! lane at once) against the C library's `ln`.
use thelen::fastmath::ln_polynomial;

fn ulp(x: f64) -> f64 {
    let x = x.abs();
    f64::from_bits(x.to_bits() + 1) - x
}

#[test]
fn ln_polynomial_is_within_one_ulp_of_the_c_library() {
    let mut worst = 0.0f64;
    let n = 2_000_000u64;
    for i in 0..n {
        let u = (i as f64 + 0.5) / n as f64;
        for x in [
            // every binade, subnormals included (2^-1074 .. 2^1023)
            (2.0f64).powf(-1074.0 + 2097.0 * u),
            // densely around 1 (where ln is small and the relative error counts)
            0.5 + 1.5 * u,
            // the error norms the controller meets
            1e-6 + 10.0 * u,
        ] {
            let (got, want) = (ln_polynomial(x), x.ln());
            if want != 0.0 {
                worst = worst.max((got - want).abs() / ulp(want));
            } else {
                assert_eq!(got, 0.0);
            }
        }
    }
    for x in [
        1.0,
        2.0,
        0.5,
        std::f64::consts::SQRT_2,
        1e-4,
        f64::MIN_POSITIVE,
        5e-324,
        f64::MAX,
        1.0 + f64::EPSILON,
    ] {
        let (got, want) = (ln_polynomial(x), x.ln());
        if want == 0.0 {
            assert_eq!(got, 0.0, "{x}");
        } else {
            worst = worst.max((got - want).abs() / ulp(want));
        }
    }
    eprintln!("ln_polynomial: worst {worst:.2} ulp");
    assert!(worst <= 1.0, "{worst} ulp");
    assert_eq!(ln_polynomial(0.0), f64::NEG_INFINITY);
    assert_eq!(ln_polynomial(-0.0), f64::NEG_INFINITY);
    assert_eq!(ln_polynomial(f64::INFINITY), f64::INFINITY);
    assert!(ln_polynomial(f64::NAN).is_nan());
    assert!(ln_polynomial(-1.0).is_nan());
}
