//! Parameters of the `"opensim4"` formulation (OpenSim 3.x/4.x
//! `Thelen2003Muscle`, `docs/opensim4.md` §1), named as OpenSim 4.6 names
//! its properties (snake_case): `FmaxTendonStrain` is `fmax_tendon_strain`,
//! `Af` is `af`. Defaults are OpenSim 4.6's.

use crate::error::ThelenError;
use crate::params::{
    defaults, field, names, Field, Range, FLEN_RANGE, KSHAPE_PASSIVE_FLOOR, KSHAPE_PASSIVE_RANGE,
    MUSCLE_STRAIN_FLOOR, PENNATION_RANGE, TENDON_STRAIN_FLOOR,
};

/// One muscle's parameters, in the order of [`TABLE`] (which `python/thelen/params.py` takes through `thelen._core`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleParams {
    /// F_max, N.
    pub max_isometric_force: f64,
    /// l_o, m.
    pub optimal_fiber_length: f64,
    /// l_s, m.
    pub tendon_slack_length: f64,
    /// alpha_o, rad.
    pub pennation_angle_at_optimal: f64,
    /// tau_a, s.
    pub activation_time_constant: f64,
    /// tau_d, s.
    pub deactivation_time_constant: f64,
    /// v_max, optimal fiber lengths per second.
    pub max_contraction_velocity: f64,
    /// a_min: the activation is clamped to [a_min, 1] inside the model.
    pub minimum_activation: f64,
    /// eps_0^T, tendon strain at maximum isometric force.
    pub fmax_tendon_strain: f64,
    /// eps_0^M, passive fiber strain at maximum isometric force.
    pub fmax_muscle_strain: f64,
    /// gamma, shape factor of the Gaussian active force-length.
    pub kshape_active: f64,
    /// k_PE, exponential shape factor of the passive force-length.
    pub kshape_passive: f64,
    /// A_f, force-velocity shape factor.
    pub af: f64,
    /// F_len, maximum normalized force when lengthening.
    pub flen: f64,
    /// theta: the force-velocity inverse is linear above theta F_len a f_AL.
    pub fv_linear_extrap_threshold: f64,
    /// phi_max, rad: the pennation angle never exceeds it.
    pub maximum_pennation_angle: f64,
}

/// SimTK's SignificantReal (eps^(7/8)), OpenSim's "not zero" threshold.
pub const SIGNIFICANT_REAL: f64 = 2.0097183471152322e-14;

/// acos(0.1), rad (84.26 degrees): OpenSim 4.6's default maximum pennation
/// angle (tested to equal `0.1f64.acos()`).
pub const ACOS_0_1: f64 = 1.4706289056333368;

const TIME_CONSTANT_RANGE: Range = Range {
    lo: SIGNIFICANT_REAL,
    lo_open: false,
    hi: f64::INFINITY,
    hi_open: true,
    expected: ">= SignificantReal (2.0e-14 s)",
};

/// The parameters of the `"opensim4"` formulation, in the order of the
/// struct's fields: OpenSim 4.6's defaults and the rules it enforces when
/// it finalizes a model (`docs/opensim4.md` §1), plus `minimum_activation
/// < 1`; `fv_linear_extrap_threshold` must also be > 1/flen (checked by
/// [`MuscleParams::validate`]).
pub const TABLE: [Field; 16] = [
    field(
        "max_isometric_force",
        "F0",
        "N",
        "F_max, the maximum isometric force",
        1000.0,
        Range::POSITIVE,
    ),
    field(
        "optimal_fiber_length",
        "l0",
        "m",
        "l_o, the optimal fiber length",
        0.1,
        Range::POSITIVE,
    ),
    field(
        "tendon_slack_length",
        "lTs",
        "m",
        "l_s, the tendon slack length",
        0.2,
        Range::POSITIVE,
    ),
    field(
        "pennation_angle_at_optimal",
        "alpha0",
        "rad",
        "alpha_o, the pennation angle at the optimal fiber length",
        0.0,
        PENNATION_RANGE,
    ),
    field(
        "activation_time_constant",
        "tau_act",
        "s",
        "tau_a, the activation time constant",
        0.015,
        TIME_CONSTANT_RANGE,
    ),
    field(
        "deactivation_time_constant",
        "tau_deact",
        "s",
        "tau_d, the deactivation time constant",
        0.05,
        TIME_CONSTANT_RANGE,
    ),
    field(
        "max_contraction_velocity",
        "vmax",
        "l0/s",
        "v_max, the maximum contraction velocity",
        10.0,
        Range::POSITIVE,
    ),
    field(
        "minimum_activation",
        "a_min",
        "",
        "a_min: the activation is clamped to [a_min, 1] inside the model",
        0.01,
        Range {
            lo: 0.01,
            lo_open: false,
            hi: 1.0,
            hi_open: true,
            expected: "in [0.01, 1) (OpenSim 4.6 refuses less than 0.01)",
        },
    ),
    field(
        "fmax_tendon_strain",
        "eps0T",
        "",
        "eps_0^T, the tendon strain at the maximum isometric force",
        0.04,
        Range::POSITIVE,
    )
    .with_floor(TENDON_STRAIN_FLOOR.0, TENDON_STRAIN_FLOOR.1),
    field(
        "fmax_muscle_strain",
        "eps0M",
        "",
        "eps_0^M, the passive fiber strain at the maximum isometric force",
        0.6,
        Range::POSITIVE,
    )
    .with_floor(MUSCLE_STRAIN_FLOOR.0, MUSCLE_STRAIN_FLOOR.1),
    field(
        "kshape_active",
        "gamma",
        "",
        "gamma, the shape factor of the Gaussian active force-length",
        0.45,
        Range::POSITIVE,
    ),
    field(
        "kshape_passive",
        "kPE",
        "",
        "k_PE, the exponential shape factor of the passive force-length",
        5.0,
        KSHAPE_PASSIVE_RANGE,
    )
    .with_floor(KSHAPE_PASSIVE_FLOOR.0, KSHAPE_PASSIVE_FLOOR.1),
    field(
        "af",
        "Af",
        "",
        "A_f, the force-velocity shape factor",
        0.25,
        Range::POSITIVE,
    ),
    field(
        "flen",
        "Flen",
        "",
        "F_len, the maximum normalized force when lengthening",
        1.4,
        FLEN_RANGE,
    ),
    field(
        "fv_linear_extrap_threshold",
        "fv_thresh",
        "",
        "theta: the force-velocity inverse is linear above theta F_len a f_AL (> 1/flen)",
        0.95,
        Range::POSITIVE,
    ),
    field(
        "maximum_pennation_angle",
        "phi_max",
        "rad",
        "phi_max, the largest pennation angle",
        ACOS_0_1,
        Range {
            lo: 0.0,
            lo_open: false,
            hi: std::f64::consts::FRAC_PI_2,
            hi_open: false,
            expected: "in [0, pi/2] rad",
        },
    ),
];

/// The field names, in order.
pub const FIELDS: [&str; 16] = names(&TABLE);

/// The defaults, in `FIELDS` order.
pub const DEFAULTS: [f64; 16] = defaults(&TABLE);

impl Default for MuscleParams {
    /// OpenSim 4.6's defaults (`docs/opensim4.md` §1), from [`TABLE`].
    fn default() -> Self {
        MuscleParams::from_array(&DEFAULTS)
    }
}

impl MuscleParams {
    /// The fields as an array, in `FIELDS` order.
    pub fn to_array(&self) -> [f64; 16] {
        [
            self.max_isometric_force,
            self.optimal_fiber_length,
            self.tendon_slack_length,
            self.pennation_angle_at_optimal,
            self.activation_time_constant,
            self.deactivation_time_constant,
            self.max_contraction_velocity,
            self.minimum_activation,
            self.fmax_tendon_strain,
            self.fmax_muscle_strain,
            self.kshape_active,
            self.kshape_passive,
            self.af,
            self.flen,
            self.fv_linear_extrap_threshold,
            self.maximum_pennation_angle,
        ]
    }

    /// Build from an array in `FIELDS` order (not validated: call `validate`).
    pub fn from_array(v: &[f64; 16]) -> Self {
        MuscleParams {
            max_isometric_force: v[0],
            optimal_fiber_length: v[1],
            tendon_slack_length: v[2],
            pennation_angle_at_optimal: v[3],
            activation_time_constant: v[4],
            deactivation_time_constant: v[5],
            max_contraction_velocity: v[6],
            minimum_activation: v[7],
            fmax_tendon_strain: v[8],
            fmax_muscle_strain: v[9],
            kshape_active: v[10],
            kshape_passive: v[11],
            af: v[12],
            flen: v[13],
            fv_linear_extrap_threshold: v[14],
            maximum_pennation_angle: v[15],
        }
    }

    /// Check every field: finite, and within OpenSim 4.6's rules (it
    /// throws for anything else when a model is finalized, §1): its range
    /// in [`TABLE`], and `fv_linear_extrap_threshold > 1/flen`.
    pub fn validate(&self) -> Result<(), ThelenError> {
        for (i, (f, &x)) in TABLE.iter().zip(self.to_array().iter()).enumerate() {
            f.check(x)?;
            if i == 14 && !(x > 1.0 / self.flen) {
                return Err(ThelenError::InvalidParam {
                    field: f.name,
                    value: x,
                    expected: "> 1/flen (the extrapolation starts above the isometric force)",
                });
            }
        }
        Ok(())
    }

    /// The parallelogram height h = l_o sin(alpha_o), constant (§3).
    #[inline]
    pub fn parallelogram_height(&self) -> f64 {
        self.optimal_fiber_length * self.pennation_angle_at_optimal.sin()
    }

    /// The minimum fiber length l_min = h / sin(phi_max), or 0.01 l_o when
    /// phi_max is not above SignificantReal (§3).
    #[inline]
    pub fn minimum_fiber_length(&self) -> f64 {
        if self.maximum_pennation_angle > SIGNIFICANT_REAL {
            self.parallelogram_height() / self.maximum_pennation_angle.sin()
        } else {
            0.01 * self.optimal_fiber_length
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_the_struct() {
        assert_eq!(ACOS_0_1, 0.1f64.acos());
        let p = MuscleParams::default();
        assert_eq!(p.to_array(), DEFAULTS);
        assert!(p.validate().is_ok());
        assert_eq!(FIELDS[14], "fv_linear_extrap_threshold");
        let bad = MuscleParams {
            fv_linear_extrap_threshold: 0.5,
            ..p
        };
        assert!(matches!(
            bad.validate(),
            Err(ThelenError::InvalidParam {
                field: "fv_linear_extrap_threshold",
                ..
            })
        ));
        let bad = MuscleParams {
            minimum_activation: 0.009,
            ..p
        };
        assert!(matches!(
            bad.validate(),
            Err(ThelenError::InvalidParam {
                field: "minimum_activation",
                ..
            })
        ));
        assert!(MuscleParams {
            maximum_pennation_angle: std::f64::consts::FRAC_PI_2,
            ..p
        }
        .validate()
        .is_ok());
        assert!(MuscleParams {
            activation_time_constant: SIGNIFICANT_REAL,
            ..p
        }
        .validate()
        .is_ok());
    }
}
