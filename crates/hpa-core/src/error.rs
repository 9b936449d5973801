//! The one error type of the science library. Every variant names the input that was wrong and
//! what was expected, so the CLI and the web API can show it to the user as it is.

use thiserror::Error;

/// Errors from building a patient, parsing a regimen, simulating or controlling.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HpaError {
    /// A parameter name that the model does not have.
    #[error("unknown parameter `{key}` for the {model} model; valid parameters: {valid}")]
    UnknownParameter {
        key: String,
        model: String,
        valid: String,
    },
    /// A parameter value outside its physical domain (or not finite).
    #[error("parameter `{key}` = {value} is invalid: expected {expected}")]
    InvalidParameter {
        key: String,
        value: f64,
        expected: String,
    },
    /// Any other bad input: `what` names it, `expected` says what would be accepted.
    #[error("invalid {what}: {detail}")]
    InvalidInput { what: String, detail: String },
    /// A numerical method did not succeed (integration, Newton, Riccati, QP).
    #[error("{method} failed: {detail}")]
    Numerical { method: String, detail: String },
}

impl HpaError {
    /// Shorthand for [`HpaError::InvalidInput`].
    pub fn input(what: impl Into<String>, detail: impl Into<String>) -> Self {
        HpaError::InvalidInput {
            what: what.into(),
            detail: detail.into(),
        }
    }
    /// Shorthand for [`HpaError::Numerical`].
    pub fn numerical(method: impl Into<String>, detail: impl Into<String>) -> Self {
        HpaError::Numerical {
            method: method.into(),
            detail: detail.into(),
        }
    }
}

/// Result alias of the library.
pub type Result<T> = std::result::Result<T, HpaError>;

/// A number as a person reads it in a message: plain, or in exponent form when huge or tiny
/// (`1e300`, not three hundred digits).
pub fn readable(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}
