//! Reliability at the edges of scale (docs/reliability.md): every solver
//! ends, parameters the curves cannot be computed with are refused by
//! `validate`, an equilibrium is a state `evaluate` accepts, a reported
//! quantity is finite, and `derivatives` share `evaluate`'s domain.

use thelen::error::ThelenError;
use thelen::formulation::Formulation;
use thelen::opensim4;
use thelen::params::MuscleParams;

fn refused(e: Result<(), ThelenError>, want: &str) -> bool {
    matches!(e, Err(ThelenError::InvalidParam { field, .. }) if field == want)
}

#[test]
fn parameters_without_a_double_precision_curve_are_refused() {
    let p = MuscleParams::default();
    assert!(refused(
        MuscleParams {
            optimal_fiber_length: 5e-324,
            ..p
        }
        .validate(),
        "optimal_fiber_length"
    ));
    assert!(refused(
        MuscleParams {
            activation_time_constant: 1e-310,
            ..p
        }
        .validate(),
        "activation_time_constant"
    ));
    assert!(refused(
        MuscleParams {
            kshape_passive: 1e-17,
            ..p
        }
        .validate(),
        "kshape_passive"
    ));
    assert!(refused(
        MuscleParams {
            fmax_tendon_strain: 1e-12,
            ..p
        }
        .validate(),
        "fmax_tendon_strain"
    ));
    assert!(MuscleParams {
        fmax_tendon_strain: 1e-9,
        kshape_passive: 1e-8,
        damping: 0.0,
        ..p
    }
    .validate()
    .is_ok());
    let q = opensim4::MuscleParams::default();
    assert!(refused(
        opensim4::MuscleParams {
            optimal_fiber_length: 5e-324,
            ..q
        }
        .validate(),
        "optimal_fiber_length"
    ));
    assert!(refused(
        opensim4::MuscleParams {
            fmax_tendon_strain: 1e-12,
            ..q
        }
        .validate(),
        "fmax_tendon_strain"
    ));
    assert!(refused(
        opensim4::MuscleParams {
            kshape_passive: 1e-17,
            ..q
        }
        .validate(),
        "kshape_passive"
    ));
}

#[test]
fn the_opensim4_scan_ends() {
    // was: no return (1e302 scan steps of 0.05 l0, or steps of 0 for a subnormal l0)
    for p in [
        opensim4::MuscleParams::default(),
        opensim4::MuscleParams {
            optimal_fiber_length: 1e-300,
            ..Default::default()
        },
        opensim4::MuscleParams {
            fmax_tendon_strain: 1e-9,
            ..Default::default()
        },
    ] {
        let m = opensim4::Muscle::new(&p);
        for lmt in [1e300, 1e30, 0.3] {
            match m.checked_equilibrium(0.5, lmt) {
                Ok(lm) => {
                    let mut out = [0.0; 40];
                    assert!(m.evaluate(0.5, lm, lmt, f64::NAN, 0.0, &mut out).is_ok());
                }
                Err(e) => assert!(matches!(e, ThelenError::NoEquilibrium { .. }), "{e}"),
            }
        }
    }
}

#[test]
fn a_result_with_a_non_finite_quantity_is_an_error_naming_it() {
    let m = thelen::Muscle::new(&MuscleParams {
        max_isometric_force: 1e308,
        ..Default::default()
    });
    let mut out = [0.0; 40];
    let e = m
        .evaluate(1.0, 0.1, 0.4, f64::NAN, 0.0, &mut out)
        .unwrap_err();
    assert!(
        matches!(
            e,
            ThelenError::InvalidInput {
                field: "tendon_force",
                ..
            }
        ),
        "{e}"
    );
    // and an equilibrium there is refused
    assert!(matches!(
        m.checked_equilibrium(1.0, 0.4),
        Err(ThelenError::NoEquilibrium { .. })
    ));
}

#[test]
fn derivatives_refuse_what_evaluate_refuses() {
    // was: (10.0, -1731.2) at 20 optimal fiber lengths, where the active force-length underflows
    let m = thelen::Muscle::new(&MuscleParams::default());
    let mut out = [0.0; 40];
    let e = m.evaluate(0.4, 2.0, 2.2, 0.5, 0.0, &mut out).unwrap_err();
    let d = m.derivatives(0.5, 0.4, 2.0, 2.2, 0.0).unwrap_err();
    assert_eq!(e, d);
}
