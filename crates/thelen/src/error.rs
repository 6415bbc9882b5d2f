//! Errors of the core. Every variant names the field or quantity at fault,
//! so that the Python layer can turn it into a message a user understands.

use std::fmt;

/// An error from the Thelen core.
#[derive(Debug, Clone, PartialEq)]
pub enum ThelenError {
    /// A muscle parameter outside its valid range (`field` is its snake_case name).
    InvalidParam {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// A state or input outside its valid domain (`field` is the input's name).
    InvalidInput {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// No isometric fiber length exists; `reason` says why.
    NoEquilibrium { reason: String },
    /// The integrator could not continue; `reason` says why, at time `t`;
    /// `cause`: the error of the state that left the model's domain, if one did.
    Integration {
        t: f64,
        reason: String,
        cause: Option<Box<ThelenError>>,
    },
    /// The caller asked the work to stop (`batch::Cancel`).
    Interrupted,
}

impl fmt::Display for ThelenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ThelenError::InvalidParam {
                field,
                value,
                expected,
            } => {
                write!(f, "MuscleParams.{field} must be {expected}, got {value:?}")
            }
            ThelenError::InvalidInput {
                field,
                value,
                expected,
            } => {
                write!(f, "{field} must be {expected}, got {value:?}")
            }
            ThelenError::NoEquilibrium { reason } => {
                write!(f, "no isometric fiber length: {reason}")
            }
            ThelenError::Integration { t, reason, .. } => {
                write!(f, "integration failed at t = {t:?}: {reason}")
            }
            ThelenError::Interrupted => write!(f, "interrupted"),
        }
    }
}

impl std::error::Error for ThelenError {}
