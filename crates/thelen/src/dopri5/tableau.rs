//! The Dormand–Prince RK5(4)7M coefficients (Dormand & Prince 1980;
//! Hairer, Nørsett & Wanner, Table II.5.2) and Shampine's dense-output
//! coefficients (Hairer et al., sec. II.6).
//!
//! Every entry is the correctly rounded `f64` value of an exact rational
//! (Rust evaluates `p / q` in IEEE double arithmetic, which rounds
//! correctly; all numerators and denominators are exact in `f64`).

/// Number of stages.
pub const STAGES: usize = 7;

/// Nodes `c_i`.
pub const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];

/// Runge–Kutta matrix `a_ij` (strictly lower triangular).
pub const A: [[f64; 7]; 7] = [
    [0.0; 7],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
        0.0,
    ],
];

/// Weights `b_i` of the propagated 5th-order solution (equal to the
/// last row of [`A`]: FSAL).
pub const B: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];

/// Weights `b̂_i` of the embedded 4th-order solution.
pub const B_HAT: [f64; 7] = [
    5179.0 / 57600.0,
    0.0,
    7571.0 / 16695.0,
    393.0 / 640.0,
    -92097.0 / 339200.0,
    187.0 / 2100.0,
    1.0 / 40.0,
];

/// Error weights `e_i = b_i - b̂_i`, each the rounded exact rational
/// (not the rounded difference of the rounded `B` and `B_HAT`).
pub const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Shampine's (1986) dense-output coefficients `d_i` (Hairer et al.,
/// sec. II.6, routine `CONTD5`); see [`dense_weights`].
pub const D: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

/// Weights `b_i(θ)` of the continuous extension,
/// `u(t0 + θh) = y0 + h Σ b_i(θ) k_i`, where
///
/// `b_i(θ) = θ b_i + θ(1-θ)(δ_i1 - b_i) + θ²(1-θ)(2 b_i - δ_i1 - δ_i7)
///          + θ²(1-θ)² d_i`.
///
/// This is the polynomial form of Hairer's Horner scheme (see
/// [`super::Step::dense`]); `b_i(1) = b_i` and `b_i(0) = 0`. Provided
/// for verification; [`super::Step::dense`] evaluates the (better
/// conditioned) Horner form instead.
pub fn dense_weights(theta: f64) -> [f64; 7] {
    let t1 = 1.0 - theta;
    let mut w = [0.0; 7];
    for i in 0..7 {
        let d1 = if i == 0 { 1.0 } else { 0.0 };
        let d7 = if i == 6 { 1.0 } else { 0.0 };
        w[i] = theta * B[i]
            + theta * t1 * (d1 - B[i])
            + theta * theta * t1 * (2.0 * B[i] - d1 - d7)
            + theta * theta * t1 * t1 * D[i];
    }
    w
}
