//! The one error type of `hrl-core`.

use thiserror::Error;

/// Everything that can go wrong in `hrl-core`: bad input, caught before it can produce a
/// wrong answer. Every variant says what was wrong and what was expected.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum CoreError {
    /// A numeric parameter is out of its valid range (or not finite).
    #[error("invalid {name}: got {value}, expected {expected}")]
    InvalidParameter {
        /// Which parameter.
        name: &'static str,
        /// The value that was given.
        value: f64,
        /// What would have been accepted.
        expected: &'static str,
    },
    /// A buffer or list has the wrong length.
    #[error("wrong length for {what}: got {got}, expected {expected}")]
    WrongLength {
        /// What the list holds.
        what: &'static str,
        /// The length that was expected.
        expected: usize,
        /// The length that was given.
        got: usize,
    },
    /// A policy action that does not fit the action spec.
    #[error("invalid action for agent {agent_idx}: {reason}")]
    InvalidAction {
        /// The agent whose action was rejected.
        agent_idx: usize,
        /// Why it was rejected.
        reason: String,
    },
    /// A plugin configuration that could not be built.
    #[error("invalid {plugin} configuration: {reason}")]
    Config {
        /// Which plugin point (e.g. "roi", "controller").
        plugin: &'static str,
        /// What was wrong and what was expected.
        reason: String,
    },
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, CoreError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(CoreError::InvalidParameter {
            name,
            value,
            expected: "a finite number > 0",
        })
    }
}
