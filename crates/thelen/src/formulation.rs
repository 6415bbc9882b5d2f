//! What a formulation of the model is to the shared machinery: the
//! integrator's lockstep lanes (`simulate`), the batches (`batch`) and the
//! Python glue see a model only through [`Formulation`] (implemented by a
//! formulation's per-muscle constants) and [`LaneKernel`] (its derivatives,
//! many muscles side by side).
//!
//! Four formulations implement them:
//! * `"opensim2"`: [`crate::muscle::Muscle`], OpenSim 2.x `Thelen2003Muscle`
//!   (OpenSim 4.x `Thelen2003Muscle_Deprecated`), `docs/model.md`;
//! * `"opensim4"`: [`crate::opensim4::Muscle`], OpenSim 4.x
//!   `Thelen2003Muscle`, `docs/opensim4.md`;
//! * `"opensim3"` and `"opensim3.0"`: [`crate::opensim3::Muscle31`] and
//!   [`crate::opensim3::Muscle30`], OpenSim 3.1-3.3's and 3.0's
//!   `Thelen2003Muscle`, variants of opensim4 (`docs/opensim3.md`).

use std::fmt::Debug;

use crate::error::ThelenError;
use crate::lanes::Rates;

/// The most output quantities a formulation has (a stack buffer's size).
pub const MAX_OUTPUTS: usize = 40;

/// A formulation, implemented by its per-muscle constants (computed once
/// from its parameters by [`Formulation::new`]).
pub trait Formulation: Copy + Debug + Send + Sync + 'static {
    /// `"opensim2"` or `"opensim4"`.
    const NAME: &'static str;
    /// The parameter fields, in order (snake_case of OpenSim's property names).
    const FIELDS: &'static [&'static str];
    /// The quantities of [`Formulation::evaluate`], in order.
    const OUTPUTS: &'static [&'static str];
    /// One muscle's parameters.
    type Params: Copy + PartialEq + Debug + Send + Sync;
    /// `L` muscles side by side.
    type Lanes<const L: usize>: LaneKernel<L, Self>;

    /// Parameters from their values in `FIELDS` order (not validated).
    fn params_from(value: impl Fn(usize) -> f64) -> Self::Params;
    /// Every parameter finite and inside the formulation's rules.
    fn validate(p: &Self::Params) -> Result<(), ThelenError>;
    /// The per-muscle constants.
    fn new(p: &Self::Params) -> Self;
    /// The parameters these constants were computed from.
    fn params(&self) -> &Self::Params;

    /// A state and inputs inside the formulation's domain (`excitation`: None when not given).
    fn check_state(
        activation: f64,
        fiber_length: f64,
        mtu_length: f64,
        excitation: Option<f64>,
        mtu_speed: f64,
    ) -> Result<(), ThelenError>;
    /// Every output quantity at a checked state, into `out[..OUTPUTS.len()]`
    /// (`excitation` NaN: no activation rate); an error where the state
    /// admits no answer (a negative tendon length, ...).
    fn evaluate(
        &self,
        activation: f64,
        fiber_length: f64,
        mtu_length: f64,
        excitation: f64,
        mtu_speed: f64,
        out: &mut [f64],
    ) -> Result<(), ThelenError>;
    /// [`Formulation::evaluate`] at an integrated state, as the simulation
    /// integrated it; an error where that state is outside the model's
    /// domain (then no result there is reported as a success).
    fn evaluate_integrated(
        &self,
        activation: f64,
        fiber_length: f64,
        mtu_length: f64,
        excitation: f64,
        mtu_speed: f64,
        out: &mut [f64],
    ) -> Result<(), ThelenError> {
        Self::check_state(
            activation,
            fiber_length,
            mtu_length,
            Some(excitation),
            mtu_speed,
        )?;
        self.evaluate(
            activation,
            fiber_length,
            mtu_length,
            excitation,
            mtu_speed,
            out,
        )
    }
    /// The outputs [`Formulation::evaluate_light`] computes (the others it leaves NaN).
    const LIGHT: &'static [&'static str] = &[];
    /// [`Formulation::evaluate_integrated`] of the [`Formulation::LIGHT`]
    /// outputs only (a simulation asked for no others), with the same
    /// domain checks; by default the full evaluation.
    fn evaluate_light(
        &self,
        activation: f64,
        fiber_length: f64,
        mtu_length: f64,
        excitation: f64,
        mtu_speed: f64,
        out: &mut [f64],
    ) -> Result<(), ThelenError> {
        self.evaluate_integrated(
            activation,
            fiber_length,
            mtu_length,
            excitation,
            mtu_speed,
            out,
        )
    }
    /// The integrated state (a, lM) as a simulation reports it (the
    /// formulation's projection of the integrator's roundoff; the identity
    /// by default).
    fn reported_state(&self, y: [f64; 2]) -> [f64; 2] {
        y
    }
    /// The state derivatives (da/dt, dlM/dt) at a checked state.
    fn derivatives(
        &self,
        excitation: f64,
        activation: f64,
        fiber_length: f64,
        mtu_length: f64,
        mtu_speed: f64,
    ) -> Result<(f64, f64), ThelenError>;

    /// The isometric fiber length (the documented rule of each formulation).
    fn equilibrium(&self, activation: f64, mtu_length: f64) -> Result<f64, ThelenError>;
    /// [`Formulation::equilibrium`], checked to be a state that
    /// [`Formulation::evaluate`] accepts with every quantity finite
    /// ([`accepted_equilibrium`]): what every caller reports or starts from.
    fn checked_equilibrium(&self, activation: f64, mtu_length: f64) -> Result<f64, ThelenError> {
        self.equilibrium(activation, mtu_length)
            .and_then(|lm| accepted_equilibrium(self, activation, mtu_length, lm))
    }
    /// [`Formulation::equilibrium`] of several problems (`muscles` of
    /// length 1: shared by all); a formulation may solve them side by side.
    fn equilibrium_group(
        muscles: &[Self],
        activation: &[f64],
        mtu_length: &[f64],
        out: &mut [Result<f64, ThelenError>],
    ) {
        for (j, o) in out.iter_mut().enumerate() {
            let m = if muscles.len() == 1 {
                &muscles[0]
            } else {
                &muscles[j]
            };
            *o = m.checked_equilibrium(activation[j], mtu_length[j]);
        }
    }

    /// The shortest fiber length of a simulation (the last switching
    /// function of [`LaneKernel::rates`] is zero there): a fiber at it
    /// does not shorten further.
    fn fiber_floor(&self) -> f64;
}

/// `L` muscles of one formulation side by side, one array per quantity.
pub trait LaneKernel<const L: usize, M>: Copy + Default {
    /// Lane `i` gets muscle `m`.
    fn set(&mut self, i: usize, m: &M);
    /// A state and inputs of lane `i` at which every quantity is a normal
    /// number (for idle lanes): ((a, lM), (u, lMT)).
    fn benign_state(&self, i: usize) -> ([f64; 2], (f64, f64));
    /// The state derivatives and switching functions of every lane at
    /// excitation `u`, state `y` = (a, lM), muscle-tendon length and speed.
    fn rates(&self, u: &[f64; L], y: &[[f64; L]; 2], lmt: &[f64; L], vmt: &[f64; L]) -> Rates<L>;
}

/// A fiber length `lm` an equilibrium solver found, if the state
/// (`activation`, `lm`, `mtu_length`) is one [`Formulation::evaluate`]
/// accepts with every quantity finite; else `NoEquilibrium` saying why
/// (docs/reliability.md: an equilibrium is a result only inside the domain).
pub fn accepted_equilibrium<M: Formulation>(
    m: &M,
    activation: f64,
    mtu_length: f64,
    lm: f64,
) -> Result<f64, ThelenError> {
    let mut out = [0.0; MAX_OUTPUTS];
    let checked = M::check_state(activation, lm, mtu_length, None, 0.0)
        .and_then(|_| m.evaluate(activation, lm, mtu_length, f64::NAN, 0.0, &mut out));
    match checked {
        Ok(()) => Ok(lm),
        Err(e) => Err(ThelenError::NoEquilibrium {
            reason: format!(
                "the isometric fiber length found, {lm:?} m, is outside the model's domain ({e})"
            ),
        }),
    }
}

/// The first output quantity that is not finite, as an error naming it
/// (`InvalidInput` with the quantity's name as its field): a state whose
/// result does not fit a double is no result (docs/reliability.md).
/// `skip(k)`: output `k` may be non-finite by definition (documented).
#[inline(always)]
pub(crate) fn check_finite(
    names: &[&'static str],
    out: &[f64],
    skip: impl Fn(usize) -> bool,
) -> Result<(), ThelenError> {
    if out[..names.len()].iter().all(|x| x.is_finite()) {
        return Ok(());
    }
    for (k, (&name, &x)) in names.iter().zip(out.iter()).enumerate() {
        if !x.is_finite() && !skip(k) {
            return Err(bad(
                name,
                x,
                "finite (the state's result does not fit a double)",
            ));
        }
    }
    Ok(())
}

fn bad(field: &'static str, value: f64, expected: &'static str) -> ThelenError {
    ThelenError::InvalidInput {
        field,
        value,
        expected,
    }
}

/// The checks of one state both formulations make, in one order
/// (activation, fiber length, muscle-tendon length, excitation, speed):
/// `unit`, activation and excitation in [0, 1] (opensim2), else any finite
/// value (opensim4); lengths finite and > 0; the speed finite.
#[inline(always)]
pub(crate) fn check_state_of(
    unit: bool,
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    excitation: Option<f64>,
    mtu_speed: f64,
) -> Result<(), ThelenError> {
    let (ok, expected): (fn(f64) -> bool, _) = if unit {
        (|x| x >= 0.0 && x <= 1.0, "in [0, 1]")
    } else {
        (|x: f64| x.is_finite(), "finite")
    };
    if !ok(activation) {
        return Err(bad("activation", activation, expected));
    }
    if !(fiber_length > 0.0 && fiber_length.is_finite()) {
        return Err(bad("fiber_length", fiber_length, "finite and > 0 m"));
    }
    if !(mtu_length > 0.0 && mtu_length.is_finite()) {
        return Err(bad("mtu_length", mtu_length, "finite and > 0 m"));
    }
    if let Some(u) = excitation {
        if !ok(u) {
            return Err(bad("excitation", u, expected));
        }
    }
    if !mtu_speed.is_finite() {
        return Err(bad("mtu_speed", mtu_speed, "finite"));
    }
    Ok(())
}

/// A muscle-tendon length shorter than the fiber's projection.
pub(crate) fn short_mtu(mtu_length: f64) -> ThelenError {
    bad(
        "mtu_length",
        mtu_length,
        "at least the fiber's projection lM cos(alpha) (tendon length >= 0)",
    )
}

/// A fiber so long that the active force-length underflows (to 0 or a
/// subnormal: lM/l0 beyond about 1 + sqrt(690 kshape_active), 19.6 at the
/// opensim2 default), so that the fiber velocity or F^CE / Fa is not finite.
pub(crate) fn no_active_force(fiber_length: f64) -> ThelenError {
    bad(
        "fiber_length",
        fiber_length,
        "short enough for the active force-length to be a normal float (so that the fiber velocity and force_velocity are finite)",
    )
}
