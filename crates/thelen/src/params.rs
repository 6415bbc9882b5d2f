//! Muscle parameters, named as OpenSim names its `Thelen2003Muscle` properties
//! (snake_case): `Vmax` is `vmax`, `FmaxTendonStrain` is `fmax_tendon_strain`.
//!
//! Defaults are the opensim2 constants (tau_act 10 ms, tau_deact 40 ms,
//! eps_0^T 0.033, eps_0^M 0.6, gamma 0.5, k^PE 4, xi 0.05, A_f 0.3,
//! F_len 1.8, Vmax = 5 + 5a optimal fiber lengths per second), and for the
//! four per-muscle parameters the OpenSim class constructor's values.

use crate::error::ThelenError;

/// One muscle's parameters, in the order of [`TABLE`] (which `python/thelen/params.py` takes through `thelen._core`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleParams {
    /// F_0^M, N.
    pub max_isometric_force: f64,
    /// l_0^M, m.
    pub optimal_fiber_length: f64,
    /// l_s^T, m.
    pub tendon_slack_length: f64,
    /// alpha_0, rad.
    pub pennation_angle_at_optimal: f64,
    /// tau_act, s.
    pub activation_time_constant: f64,
    /// tau_deact, s.
    pub deactivation_time_constant: f64,
    /// Maximum contraction velocity at full activation, optimal fiber lengths per second.
    pub vmax: f64,
    /// Maximum contraction velocity at zero activation, optimal fiber lengths per second.
    pub vmax0: f64,
    /// eps_0^T, tendon strain at maximum isometric force.
    pub fmax_tendon_strain: f64,
    /// eps_0^M, passive fiber strain at maximum isometric force.
    pub fmax_muscle_strain: f64,
    /// gamma, shape factor of the Gaussian active force-length.
    pub kshape_active: f64,
    /// k^PE, exponential shape factor of the passive force-length.
    pub kshape_passive: f64,
    /// xi, passive damping of the inverse force-velocity.
    pub damping: f64,
    /// A_f, force-velocity shape factor.
    pub af: f64,
    /// F_len^M, maximum normalized force when lengthening.
    pub flen: f64,
}

/// What a parameter's value must be: in the interval from `lo` to `hi`,
/// each end open or closed (infinite ends are open), `expected` in words
/// (completing "must be ...": the messages of both the core and Python).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub lo: f64,
    pub lo_open: bool,
    pub hi: f64,
    pub hi_open: bool,
    pub expected: &'static str,
}

impl Range {
    /// `> 0`.
    pub const POSITIVE: Range = Range {
        lo: 0.0,
        lo_open: true,
        hi: f64::INFINITY,
        hi_open: true,
        expected: "> 0",
    };

    /// Whether `x` is inside (NaN never is).
    #[inline]
    pub fn contains(&self, x: f64) -> bool {
        (if self.lo_open {
            x > self.lo
        } else {
            x >= self.lo
        }) && (if self.hi_open {
            x < self.hi
        } else {
            x <= self.hi
        })
    }
}

/// One parameter of a formulation: the one table of its name, symbol,
/// unit, description, default and valid range, which the Python package
/// takes through `thelen._core` (`PARAMS`, `PARAMS_OPENSIM4`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    /// The snake_case of the OpenSim property name.
    pub name: &'static str,
    /// A short symbol for tables (`F0`, `l0`, `alpha0`, ...).
    pub symbol: &'static str,
    /// The unit ("" for a ratio or a shape factor; `l0/s`: optimal fiber lengths per second).
    pub unit: &'static str,
    /// What it is, in a phrase.
    pub description: &'static str,
    /// The default value.
    pub default: f64,
    /// The valid values (every value must also be finite).
    pub range: Range,
    /// The smallest magnitude of a non-zero value: a double precision
    /// computation of the curves must be possible (docs/reliability.md);
    /// [`f64::MIN_POSITIVE`] (no subnormal value) unless the field needs more.
    pub floor: f64,
    /// The floor in words (completing "must be ...").
    pub floor_expected: &'static str,
}

/// The floor of every field: subnormal values are refused (they carry
/// fewer digits, and their reciprocals overflow to infinity).
pub const NORMAL: &str = "a normal double (magnitude >= 2.2250738585072014e-308: a subnormal value loses its digits, and its reciprocal is infinite)";

impl Field {
    /// Check a value of this field: finite, and in its range.
    #[inline]
    pub fn check(&self, x: f64) -> Result<(), ThelenError> {
        let expected = if !x.is_finite() {
            "finite"
        } else if !self.range.contains(x) {
            self.range.expected
        } else if x != 0.0 && x.abs() < self.floor {
            self.floor_expected
        } else {
            return Ok(());
        };
        Err(ThelenError::InvalidParam {
            field: self.name,
            value: x,
            expected,
        })
    }
}

/// ln(f64::MAX) = 709.78...: `exp` of more is infinite (tested to equal `f64::MAX.ln()`).
pub const LOG_MAX: f64 = 709.782712893384;

/// The names of a table, in order.
pub const fn names<const N: usize>(table: &[Field; N]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = table[i].name;
        i += 1;
    }
    out
}

/// The defaults of a table, in order.
pub const fn defaults<const N: usize>(table: &[Field; N]) -> [f64; N] {
    let mut out = [0.0; N];
    let mut i = 0;
    while i < N {
        out[i] = table[i].default;
        i += 1;
    }
    out
}

pub(crate) const fn field(
    name: &'static str,
    symbol: &'static str,
    unit: &'static str,
    description: &'static str,
    default: f64,
    range: Range,
) -> Field {
    Field {
        name,
        symbol,
        unit,
        description,
        default,
        range,
        floor: f64::MIN_POSITIVE,
        floor_expected: NORMAL,
    }
}

impl Field {
    /// This field with the smallest non-zero magnitude `floor` (`expected`: it in words).
    pub const fn with_floor(self, floor: f64, expected: &'static str) -> Field {
        Field {
            floor,
            floor_expected: expected,
            ..self
        }
    }
}

/// The floor of `fmax_tendon_strain`: below it one ulp of tendon strain
/// (2.2e-16) moves the tendon force by more than 1e-6 F_max (k_lin =
/// 1.712 / eps_0^T), and the tendon curve is no longer computable.
pub const TENDON_STRAIN_FLOOR: (f64, &str) =
    (1e-9, ">= 1e-9 (below it one ulp of tendon strain moves the tendon force by more than 1e-6 of its maximum)");
/// The floor of `fmax_muscle_strain`: below it one ulp of the normalized
/// fiber length moves the passive curve's exponent by more than 1e-6 k_PE.
pub const MUSCLE_STRAIN_FLOOR: (f64, &str) =
    (1e-9, ">= 1e-9 (below it one ulp of fiber length moves the passive force-length by more than 1e-6 of kshape_passive)");
/// The floor of `kshape_passive`: the passive curve divides by
/// exp(k_PE) - 1, which keeps 8 digits only from 1e-8 on (it is 0, and
/// the curve 0/0, below 1.1e-16).
pub const KSHAPE_PASSIVE_FLOOR: (f64, &str) =
    (1e-8, ">= 1e-8 (the passive force-length divides by exp(kshape_passive) - 1, which is 0 below 1.1e-16 and inexact below 1e-8)");

/// `[0, pi/2)` rad: the pennation angle at the optimal fiber length.
pub const PENNATION_RANGE: Range = Range {
    lo: 0.0,
    lo_open: false,
    hi: std::f64::consts::FRAC_PI_2,
    hi_open: true,
    expected: "in [0, pi/2) rad",
};
/// `(0, ln(f64::MAX)]`: the passive shape factor, whose `exp` must be finite.
pub const KSHAPE_PASSIVE_RANGE: Range = Range {
    lo: 0.0,
    lo_open: true,
    hi: LOG_MAX,
    hi_open: false,
    expected: "in (0, 709.78] (exp(kshape_passive) must be finite)",
};
/// `> 1`: F_len, the maximum normalized force when lengthening.
pub const FLEN_RANGE: Range = Range {
    lo: 1.0,
    lo_open: true,
    hi: f64::INFINITY,
    hi_open: true,
    expected: "> 1",
};

/// The parameters of the `"opensim2"` formulation, in the order of the
/// struct's fields (and of every array of them). Defaults: the opensim2
/// constants of docs/model.md §1 and, for the four per-muscle parameters,
/// the OpenSim class constructor's values.
pub const TABLE: [Field; 15] = [
    field(
        "max_isometric_force",
        "F0",
        "N",
        "F_0^M, the maximum isometric force (OpenSim constructor default)",
        1000.0,
        Range::POSITIVE,
    ),
    field(
        "optimal_fiber_length",
        "l0",
        "m",
        "l_0^M, the optimal fiber length (OpenSim constructor default)",
        0.1,
        Range::POSITIVE,
    ),
    field(
        "tendon_slack_length",
        "lTs",
        "m",
        "l_s^T, the tendon slack length (OpenSim constructor default)",
        0.2,
        Range::POSITIVE,
    ),
    field(
        "pennation_angle_at_optimal",
        "alpha0",
        "rad",
        "alpha_0, the pennation angle at the optimal fiber length (OpenSim constructor default)",
        0.0,
        PENNATION_RANGE,
    ),
    field(
        "activation_time_constant",
        "tau_act",
        "s",
        "tau_act, the activation time constant",
        0.01,
        Range::POSITIVE,
    ),
    field(
        "deactivation_time_constant",
        "tau_deact",
        "s",
        "tau_deact, the deactivation time constant",
        0.04,
        Range::POSITIVE,
    ),
    field(
        "vmax",
        "Vmax",
        "l0/s",
        "the maximum contraction velocity at full activation (Vmax = Vmax0 + a (Vmax - Vmax0))",
        10.0,
        Range::POSITIVE,
    ),
    field(
        "vmax0",
        "Vmax0",
        "l0/s",
        "the maximum contraction velocity at zero activation",
        5.0,
        Range::POSITIVE,
    ),
    field(
        "fmax_tendon_strain",
        "eps0T",
        "",
        "eps_0^T, the tendon strain at the maximum isometric force",
        0.033,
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
        0.5,
        Range::POSITIVE,
    ),
    field(
        "kshape_passive",
        "kPE",
        "",
        "k^PE, the exponential shape factor of the passive force-length",
        4.0,
        KSHAPE_PASSIVE_RANGE,
    )
    .with_floor(KSHAPE_PASSIVE_FLOOR.0, KSHAPE_PASSIVE_FLOOR.1),
    field(
        "damping",
        "damping",
        "",
        "xi, the passive damping of the inverse force-velocity",
        0.05,
        Range {
            lo: 0.0,
            lo_open: false,
            hi: f64::INFINITY,
            hi_open: true,
            expected: ">= 0",
        },
    ),
    field(
        "af",
        "Af",
        "",
        "A_f, the force-velocity shape factor",
        0.3,
        Range::POSITIVE,
    ),
    field(
        "flen",
        "Flen",
        "",
        "F_len^M, the maximum normalized force when lengthening",
        1.8,
        FLEN_RANGE,
    ),
];

/// The field names, in order.
pub const FIELDS: [&str; 15] = names(&TABLE);

/// The defaults, in `FIELDS` order.
pub const DEFAULTS: [f64; 15] = defaults(&TABLE);

impl Default for MuscleParams {
    /// The defaults of [`TABLE`].
    fn default() -> Self {
        MuscleParams::from_array(&DEFAULTS)
    }
}

impl MuscleParams {
    /// The fields as an array, in `FIELDS` order.
    pub fn to_array(&self) -> [f64; 15] {
        [
            self.max_isometric_force,
            self.optimal_fiber_length,
            self.tendon_slack_length,
            self.pennation_angle_at_optimal,
            self.activation_time_constant,
            self.deactivation_time_constant,
            self.vmax,
            self.vmax0,
            self.fmax_tendon_strain,
            self.fmax_muscle_strain,
            self.kshape_active,
            self.kshape_passive,
            self.damping,
            self.af,
            self.flen,
        ]
    }

    /// Build from an array in `FIELDS` order (not validated: call `validate`).
    pub fn from_array(v: &[f64; 15]) -> Self {
        MuscleParams {
            max_isometric_force: v[0],
            optimal_fiber_length: v[1],
            tendon_slack_length: v[2],
            pennation_angle_at_optimal: v[3],
            activation_time_constant: v[4],
            deactivation_time_constant: v[5],
            vmax: v[6],
            vmax0: v[7],
            fmax_tendon_strain: v[8],
            fmax_muscle_strain: v[9],
            kshape_active: v[10],
            kshape_passive: v[11],
            damping: v[12],
            af: v[13],
            flen: v[14],
        }
    }

    /// Check every field: finite, and within its range ([`TABLE`]).
    pub fn validate(&self) -> Result<(), ThelenError> {
        for (f, &x) in TABLE.iter().zip(self.to_array().iter()) {
            f.check(x)?;
        }
        Ok(())
    }

    /// The muscle width w = l0 sin(alpha0), constant (docs/model.md).
    #[inline]
    pub fn muscle_width(&self) -> f64 {
        self.optimal_fiber_length * self.pennation_angle_at_optimal.sin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_max_is_the_log_of_the_largest_double() {
        assert_eq!(LOG_MAX, f64::MAX.ln());
        assert!(LOG_MAX.exp().is_finite() && (LOG_MAX + 1e-12).exp().is_infinite());
    }

    #[test]
    fn the_table_is_the_struct() {
        let p = MuscleParams::default();
        assert_eq!(p.to_array(), DEFAULTS);
        assert_eq!(MuscleParams::from_array(&p.to_array()), p);
        assert!(p.validate().is_ok());
        assert_eq!(FIELDS[11], "kshape_passive");
        let bad = MuscleParams { flen: 1.0, ..p };
        assert_eq!(
            bad.validate(),
            Err(ThelenError::InvalidParam {
                field: "flen",
                value: 1.0,
                expected: "> 1"
            })
        );
        let bad = MuscleParams {
            kshape_passive: 710.0,
            ..p
        };
        assert!(matches!(
            bad.validate(),
            Err(ThelenError::InvalidParam {
                field: "kshape_passive",
                ..
            })
        ));
        let bad = MuscleParams {
            damping: f64::NAN,
            ..p
        };
        assert!(matches!(
            bad.validate(),
            Err(ThelenError::InvalidParam {
                field: "damping",
                expected: "finite",
                ..
            })
        ));
        assert!(MuscleParams { damping: 0.0, ..p }.validate().is_ok());
    }
}
