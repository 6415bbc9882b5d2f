//! The `"opensim4"` muscle at one instant (`docs/opensim4.md` §2-§6): the
//! clamped activation and fiber length, pennation, tendon, fiber forces,
//! the fiber velocity from the inverted force-velocity relation with the
//! unilateral fiber clamp, stiffnesses and powers: every quantity OpenSim
//! 4.6's `Thelen2003Muscle` reports.
//!
//! Names, order and one-line comments follow `python/thelen/reference_opensim4.py`.

use super::curves::{
    active_force_length, clamp_activation, force_velocity_inverse, linear_stiffness,
    passive_force_length_with, tendon_force_length_with, toe_strain,
};
use super::curves::{EXP_KTOE_1, FTOE, KTOE};
use super::params::{MuscleParams, SIGNIFICANT_REAL};

/// Per-muscle constants, computed once from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Muscle {
    pub p: MuscleParams,
    /// h = l_o sin(alpha_o), the parallelogram height
    pub height: f64,
    /// l_min = h / sin(phi_max) (0.01 l_o when phi_max is 0)
    pub min_fiber_length: f64,
    /// sin(phi_max), cos(phi_max)
    pub sin_max: f64,
    pub cos_max: f64,
    /// alpha_o > machine epsilon: the muscle is pennated
    pub pennated: bool,
    /// eps_toe, k_lin of the tendon curve
    pub toe_strain: f64,
    pub k_lin: f64,
    /// exp(k_PE)
    pub exp_kshape_passive: f64,
    /// the toe region's energy per F_max l_s
    pub toe_energy: f64,
}

impl Muscle {
    /// The constants of `p` (assumed valid).
    pub fn new(p: &MuscleParams) -> Self {
        Muscle {
            p: *p,
            height: p.parallelogram_height(),
            min_fiber_length: p.minimum_fiber_length(),
            sin_max: p.maximum_pennation_angle.sin(),
            cos_max: p.maximum_pennation_angle.cos(),
            pennated: p.pennation_angle_at_optimal > f64::EPSILON,
            toe_strain: toe_strain(p.fmax_tendon_strain),
            k_lin: linear_stiffness(p.fmax_tendon_strain),
            exp_kshape_passive: p.kshape_passive.exp(),
            toe_energy: toe_energy(toe_strain(p.fmax_tendon_strain)),
        }
    }

    /// §3: the pennation of a (clamped) fiber length: (phi, sin phi, cos phi), computed as OpenSim 4.6 does.
    /// phi = asin(h / l) while l > l_min and h / l < sin(phi_max), else phi_max; 0 unpennated.
    #[inline(always)]
    pub fn pennation(&self, fiber_length: f64) -> (f64, f64, f64) {
        if !self.pennated {
            return (0.0, 0.0, 1.0);
        }
        let x = self.height / fiber_length;
        if fiber_length > self.min_fiber_length && x < self.sin_max {
            // cos as OpenSim computes it, cos(asin(x)), not sqrt(1 - x^2) (they
            // differ by an ulp, and at a kink, such as the tendon at slack, that
            // decides the branch); sin(asin(x)) is x to an ulp
            let phi = x.asin();
            (phi, x, phi.cos())
        } else {
            (self.p.maximum_pennation_angle, self.sin_max, self.cos_max)
        }
    }
}

/// The names of `Outputs`' fields, in order (the keys of Python's result).
pub const OUTPUTS: [&str; 39] = [
    "clamped_activation",
    "clamped_fiber_length",
    "norm_fiber_length",
    "fiber_length_along_tendon",
    "pennation_angle",
    "cos_pennation",
    "tendon_length",
    "tendon_strain",
    "norm_tendon_force",
    "tendon_force",
    "active_force_length",
    "passive_force_length",
    "force_velocity",
    "fiber_force",
    "active_fiber_force",
    "passive_fiber_force",
    "fiber_force_along_tendon",
    "active_fiber_force_along_tendon",
    "passive_fiber_force_along_tendon",
    "max_contraction_velocity",
    "norm_fiber_velocity",
    "fiber_velocity",
    "fiber_velocity_along_tendon",
    "pennation_angular_velocity",
    "tendon_velocity",
    "fiber_stiffness",
    "fiber_stiffness_along_tendon",
    "tendon_stiffness",
    "muscle_stiffness",
    "fiber_potential_energy",
    "tendon_potential_energy",
    "muscle_potential_energy",
    "fiber_active_power",
    "fiber_passive_power",
    "tendon_power",
    "muscle_power",
    "at_minimum_length",
    "fiber_clamped",
    "activation_rate",
];

/// The quantities of one instant, in `OUTPUTS` order: forces in N, lengths
/// in m, velocities in m/s, stiffnesses in N/m, energies in J, powers in W;
/// the flags are 1.0 or 0.0. `activation_rate` is NaN when no excitation
/// was given.
pub type Outputs = [f64; 39];

/// What the fiber velocity is computed from (a simulation's switching
/// functions are made of it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinetics {
    /// The clamped activation a_bar, and the fiber length used (>= l_min).
    pub activation: f64,
    pub fiber_length: f64,
    pub pennation_angle: f64,
    pub sin_pennation: f64,
    pub cos_pennation: f64,
    pub tendon_length: f64,
    pub tendon_strain: f64,
    pub norm_fiber_length: f64,
    /// f_SE, f_AL, f_PE
    pub fse: f64,
    pub fal: f64,
    pub fpe: f64,
    /// F = f_SE / cos(phi) - f_PE, the velocity-dependent active force (in F_max)
    pub force: f64,
    /// The normalized fiber velocity before the clamp
    pub norm_fiber_velocity: f64,
    /// The unilateral fiber clamp acts (state l <= l_min and shortening)
    pub clamped: bool,
}

/// §3-§6: the fiber velocity's chain at state (a, l) and muscle-tendon length.
#[inline(always)]
pub fn fiber_kinetics(m: &Muscle, activation: f64, fiber_length: f64, mtu_length: f64) -> Kinetics {
    let l = fiber_length.max(m.min_fiber_length); // l_used
    kinetics_with(m, activation, fiber_length, mtu_length, m.pennation(l))
}

#[inline(always)]
fn kinetics_with(
    m: &Muscle,
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    pennation: (f64, f64, f64),
) -> Kinetics {
    let p = &m.p;
    let a = clamp_activation(activation, p.minimum_activation); // a_bar
    let l = fiber_length.max(m.min_fiber_length); // l_used
    let norm_fiber_length = l / p.optimal_fiber_length;
    let (pennation_angle, sin_pennation, cos_pennation) = pennation;
    let tendon_length = mtu_length - l * cos_pennation; // l_T = l_MT - l cos(phi)
    let tendon_strain = tendon_length / p.tendon_slack_length - 1.0;
    let fse = tendon_force_length_with(tendon_strain, m.toe_strain, m.k_lin);
    let fal = active_force_length(norm_fiber_length, p.kshape_active);
    let fpe = passive_force_length_with(
        norm_fiber_length,
        p.fmax_muscle_strain,
        p.kshape_passive,
        m.exp_kshape_passive,
    );
    let force = fse / cos_pennation - fpe; // F = a f_AL f_V
    let (norm_fiber_velocity, _) =
        force_velocity_inverse(force, a, fal, p.af, p.flen, p.fv_linear_extrap_threshold);
    let clamped = fiber_length <= m.min_fiber_length && norm_fiber_velocity <= 0.0;
    Kinetics {
        activation: a,
        fiber_length: l,
        pennation_angle,
        sin_pennation,
        cos_pennation,
        tendon_length,
        tendon_strain,
        norm_fiber_length,
        fse,
        fal,
        fpe,
        force,
        norm_fiber_velocity,
        clamped,
    }
}

/// The fiber velocity (m/s) of the kinetics, 0 under the fiber clamp.
#[inline(always)]
pub fn fiber_velocity(m: &Muscle, k: &Kinetics) -> f64 {
    if k.clamped {
        0.0
    } else {
        k.norm_fiber_velocity * (m.p.max_contraction_velocity * m.p.optimal_fiber_length)
    }
}

/// The activation rate (1/s) at excitation `u`, §2.
#[inline(always)]
pub fn activation_rate(m: &Muscle, excitation: f64, activation: f64) -> f64 {
    let p = &m.p;
    super::curves::activation_rate(
        excitation,
        activation,
        p.activation_time_constant,
        p.deactivation_time_constant,
        p.minimum_activation,
    )
}

/// Every quantity at one instant, in `OUTPUTS` order (`excitation` NaN: no activation rate).
pub fn evaluate(
    m: &Muscle,
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    excitation: f64,
    mtu_speed: f64,
) -> Outputs {
    let p = &m.p;
    let f_max = p.max_isometric_force;
    let k = fiber_kinetics(m, activation, fiber_length, mtu_length);
    let (a, l, cos, sin) = (
        k.activation,
        k.fiber_length,
        k.cos_pennation,
        k.sin_pennation,
    );
    let phi = k.pennation_angle;
    let vmax_l0 = p.max_contraction_velocity * p.optimal_fiber_length;
    // §3, §6: velocities, or the fiber clamp
    let (fv, v_norm, v, v_along, dphi, v_tendon) = if k.clamped {
        (1.0, 0.0, 0.0, 0.0, 0.0, mtu_speed)
    } else {
        let v = k.norm_fiber_velocity * vmax_l0;
        let dphi = -(v / l) * (sin / cos); // -(v / l) tan(phi)
        let v_along = v * cos - l * sin * dphi;
        (
            k.force / (a * k.fal),
            k.norm_fiber_velocity,
            v,
            v_along,
            dphi,
            mtu_speed - v_along,
        )
    };
    // §5: forces and stiffnesses (0 under the clamp, but the passive force)
    let passive = k.fpe * f_max;
    // the slopes from the curves' values (no second exponential): toe d f_SE/d eps
    // = (k_toe/eps_toe)(f_SE + F_toe/(e^3 - 1)), d f_AL/dl = -2 (l - 1)/gamma f_AL,
    // d f_PE/dl = (k_PE/eps_0^M)(f_PE + 1/(e^k_PE - 1)), each within an ulp or two of OpenSim's
    let e = k.tendon_strain;
    let fse_slope = if e > m.toe_strain {
        m.k_lin
    } else if e > 0.0 {
        (KTOE / m.toe_strain) * (k.fse + FTOE / EXP_KTOE_1)
    } else {
        0.0
    };
    let (fiber, active, k_fiber, k_fiber_along, k_tendon, k_muscle) = if k.clamped {
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    } else {
        let active = a * k.fal * fv * f_max;
        let fiber = (a * k.fal * fv + k.fpe) * f_max;
        let x = k.norm_fiber_length;
        let dfal = -2.0 * (x - 1.0) / p.kshape_active * k.fal;
        let dfpe = if x > 1.0 {
            (p.kshape_passive / p.fmax_muscle_strain) * (k.fpe + 1.0 / (m.exp_kshape_passive - 1.0))
        } else {
            0.0
        };
        let k_fiber = ((a * fv) * dfal + dfpe) * f_max * (1.0 / p.optimal_fiber_length);
        let h2 = m.height * m.height;
        let dcos = h2 / (l * l * l * (1.0 - h2 / (l * l)).sqrt()); // d cos(phi) / d l
        let k_fiber_along = (k_fiber * cos + fiber * dcos) * cos;
        let k_tendon = fse_slope * (f_max / p.tendon_slack_length);
        let k_muscle = series_stiffness(k_fiber_along, k_tendon);
        (fiber, active, k_fiber, k_fiber_along, k_tendon, k_muscle)
    };
    let tendon_force = k.fse * f_max;
    // the energies as OpenSim 4.6 reports them (see `fiber_potential_energy`)
    let pe_fiber = fiber_potential_energy(
        l,
        p.fmax_muscle_strain,
        p.kshape_passive,
        m.exp_kshape_passive,
        f_max,
        p.optimal_fiber_length,
    );
    let pe_tendon = tendon_potential_energy_with(
        k.tendon_strain,
        m.toe_strain,
        m.k_lin,
        m.toe_energy,
        f_max,
        p.tendon_slack_length,
    );
    [
        a,
        l,
        k.norm_fiber_length,
        l * cos,
        phi,
        cos,
        k.tendon_length,
        k.tendon_strain,
        k.fse,
        tendon_force,
        k.fal,
        k.fpe,
        fv,
        fiber,
        active,
        passive,
        fiber * cos,
        active * cos,
        passive * cos,
        vmax_l0,
        v_norm,
        v,
        v_along,
        dphi,
        v_tendon,
        k_fiber,
        k_fiber_along,
        k_tendon,
        k_muscle,
        pe_fiber,
        pe_tendon,
        pe_fiber + pe_tendon,
        -active * v,               // fiber active power
        -passive * v,              // fiber passive power
        -tendon_force * v_tendon,  // tendon power
        -tendon_force * mtu_speed, // muscle power
        if fiber_length <= m.min_fiber_length {
            1.0
        } else {
            0.0
        },
        if k.clamped { 1.0 } else { 0.0 },
        activation_rate(m, excitation, activation),
    ]
}

/// §5: the fiber and the tendon in series, k_f k_T / (k_f + k_T); 0 when
/// the product is 0 (or not a number) or the sum is not above SignificantReal.
#[inline]
pub fn series_stiffness(k_fiber_along: f64, k_tendon: f64) -> f64 {
    let product = k_fiber_along * k_tendon;
    let sum = k_fiber_along + k_tendon;
    if product.abs() > 0.0 && sum.abs() > SIGNIFICANT_REAL {
        product / sum
    } else {
        0.0
    }
}

/// The energy OpenSim 4.6 reports as stored in the passive fiber, J:
/// F_max l_o times the integral of f_PE from 1 to `x`,
/// (1/(e^k - 1)) (eps_0^M / k) (expm1(y) - y), y = k (x - 1) / eps_0^M, for
/// x > 1. OpenSim passes the fiber length *in metres* as `x` (where the
/// normalized length belongs), so it is 0 for every fiber shorter than
/// 1 m; this reproduces it (`fiber_length` in m).
#[inline]
pub fn fiber_potential_energy(
    fiber_length: f64,
    fmax_muscle_strain: f64,
    kshape_passive: f64,
    exp_kpe: f64,
    f_max: f64,
    l0: f64,
) -> f64 {
    let x = fiber_length;
    if x > 1.0 {
        let y = (kshape_passive / fmax_muscle_strain) * (x - 1.0);
        f_max
            * l0
            * ((1.0 / (exp_kpe - 1.0)) * (fmax_muscle_strain / kshape_passive) * (y.exp_m1() - y))
    } else {
        0.0
    }
}

/// The energy stored in the tendon, J: F_max l_s times the integral of
/// f_SE from 0 to the strain (the toe, then the line).
#[inline]
pub fn tendon_potential_energy(
    tendon_strain: f64,
    fmax_tendon_strain: f64,
    f_max: f64,
    lts: f64,
) -> f64 {
    let (e_toe, k_lin) = (
        toe_strain(fmax_tendon_strain),
        linear_stiffness(fmax_tendon_strain),
    );
    tendon_potential_energy_with(tendon_strain, e_toe, k_lin, toe_energy(e_toe), f_max, lts)
}

/// The toe region's energy up to strain `e`, per F_max l_s.
#[inline(always)]
fn toe_energy_at(e: f64, e_toe: f64) -> f64 {
    let x = KTOE * e / e_toe;
    (FTOE / EXP_KTOE_1) * (e_toe / KTOE) * (x.exp_m1() - x)
}

/// The whole toe region's energy, per F_max l_s (a per-muscle constant).
#[inline]
pub fn toe_energy(e_toe: f64) -> f64 {
    toe_energy_at(e_toe, e_toe)
}

/// [`tendon_potential_energy`] with the per-muscle constants computed once.
#[inline(always)]
pub fn tendon_potential_energy_with(
    tendon_strain: f64,
    e_toe: f64,
    k_lin: f64,
    toe_energy: f64,
    f_max: f64,
    lts: f64,
) -> f64 {
    let x = tendon_strain;
    let pe = if x > e_toe {
        let d = x - e_toe;
        toe_energy + 0.5 * k_lin * d * d + FTOE * d
    } else if x > 0.0 {
        toe_energy_at(x, e_toe)
    } else {
        0.0
    };
    f_max * lts * pe
}
