//! The one error type of `hrl-mpc`: bad specs and bad inputs. Solver failures are not errors,
//! they are [`MpcStatus`](crate::MpcStatus) values with a safe fallback plan.

use thiserror::Error;

/// A spec or a solve input that cannot be used, with what was wrong and what was expected.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum MpcError {
    /// A numeric parameter out of range or not finite.
    #[error("invalid {name}: got {}, expected {expected}", Shown(*.value))]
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

/// Largest magnitude accepted in specs and solve data: beyond it the problem is numerically
/// meaningless, and products of such numbers (a weight times a squared distance) overflow.
pub(crate) const MAX_MAGNITUDE: f64 = 1e12;

/// A number as messages show it: in exponent form when very large or small (`1e308`, not
/// 309 digits).
struct Shown(f64);

impl std::fmt::Display for Shown {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v.is_finite() && v != 0.0 && !(1e-4..1e15).contains(&v.abs()) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

pub(crate) fn positive(name: &str, value: f64) -> Result<f64, MpcError> {
    if value.is_finite() && value > 0.0 && value <= MAX_MAGNITUDE {
        Ok(value)
    } else {
        Err(MpcError::InvalidParameter {
            name: name.to_string(),
            value,
            expected: format!("a finite number > 0 and ≤ {MAX_MAGNITUDE:e}"),
        })
    }
}

/// Every value finite and of magnitude ≤ [`MAX_MAGNITUDE`].
pub(crate) fn bounded(what: &str, values: &[f64]) -> Result<(), MpcError> {
    all_finite(what, values)?;
    match values.iter().position(|v| v.abs() > MAX_MAGNITUDE) {
        None => Ok(()),
        Some(i) => Err(MpcError::InvalidParameter {
            name: format!("{what}[{i}]"),
            value: values[i],
            expected: format!("a magnitude ≤ {MAX_MAGNITUDE:e}"),
        }),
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
