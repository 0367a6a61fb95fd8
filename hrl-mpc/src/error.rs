//! The one error type of `hrl-mpc`: bad specs and bad inputs. Solver failures are not errors,
//! they are [`MpcStatus`](crate::MpcStatus) values with a safe fallback plan.

use thiserror::Error;

/// A spec or a solve input that cannot be used, with what was wrong and what was expected.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum MpcError {
    /// A numeric parameter out of range or not finite.
    #[error("invalid {name}: got {value}, expected {expected}")]
    InvalidParameter {
        /// Which parameter.
        name: String,
        /// The value given.
        value: f64,
        /// What would be accepted.
        expected: String,
    },
    /// A vector or matrix of the wrong size.
    #[error("wrong size for {what}: got {got}, expected {expected}")]
    WrongSize {
        /// What the vector or matrix is.
        what: String,
        /// The size expected.
        expected: String,
        /// The size given.
        got: String,
    },
    /// A structural problem with the spec (e.g. an index out of range).
    #[error("invalid MPC spec: {0}")]
    InvalidSpec(String),
    /// The solver could not be set up (a bug or an unsupported problem, never bad luck).
    #[error("solver setup failed: {0}")]
    Setup(String),
    /// An error from `hrl-core`.
    #[error(transparent)]
    Core(#[from] hrl_core::CoreError),
}

pub(crate) fn positive(name: &str, value: f64) -> Result<f64, MpcError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(MpcError::InvalidParameter {
            name: name.to_string(),
            value,
            expected: "a finite number > 0".into(),
        })
    }
}

pub(crate) fn all_finite(what: &str, values: &[f64]) -> Result<(), MpcError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(MpcError::InvalidParameter {
            name: format!("{what}[{i}]"),
            value: values[i],
            expected: "a finite number".into(),
        }),
    }
}

pub(crate) fn size(what: &str, expected: usize, got: usize) -> Result<(), MpcError> {
    if expected == got {
        Ok(())
    } else {
        Err(MpcError::WrongSize {
            what: what.to_string(),
            expected: expected.to_string(),
            got: got.to_string(),
        })
    }
}
