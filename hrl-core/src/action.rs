//! Hybrid actions (a discrete index plus continuous parameters in `[0, 1]`) and their spec.

use serde::{Deserialize, Serialize};

use crate::CoreError;

/// What a policy must output for one agent: optionally a discrete choice among `n_choices`,
/// and `n_params` continuous parameters, each in `[0, 1]`.
///
/// Every scheme uses the unit interval for continuous outputs; the [`CommandMap`](crate::CommandMap)
/// scales them (to an ROI radius and angle, or to an acceleration box).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionSpec {
    /// Number of discrete choices; `None` when the action has no discrete part.
    pub n_choices: Option<usize>,
    /// Number of continuous parameters in `[0, 1]`.
    pub n_params: usize,
}

impl ActionSpec {
    /// Checks that `action` fits this spec: index in range (or zero when there is no discrete
    /// part), the right number of parameters, each finite and in `[0, 1]`.
    pub fn check(&self, agent_idx: usize, action: &HybridAction) -> Result<(), CoreError> {
        let invalid = |reason: String| CoreError::InvalidAction { agent_idx, reason };
        match self.n_choices {
            Some(n) if action.index >= n => {
                return Err(invalid(format!(
                    "index {} out of range, expected 0..{n}",
                    action.index
                )));
            }
            None if action.index != 0 => {
                return Err(invalid(format!(
                    "index {} given but the action has no discrete part, expected 0",
                    action.index
                )));
            }
            _ => {}
        }
        if action.params.len() != self.n_params {
            return Err(invalid(format!(
                "{} continuous parameters, expected {}",
                action.params.len(),
                self.n_params
            )));
        }
        if let Some((i, p)) = action
            .params
            .iter()
            .enumerate()
            .find(|(_, p)| !(0.0..=1.0).contains(*p))
        {
            return Err(invalid(format!(
                "parameter {i} is {p}, expected a number in [0, 1]"
            )));
        }
        Ok(())
    }
}

/// One agent's action: a discrete index and continuous parameters in `[0, 1]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct HybridAction {
    /// The discrete choice (0 when the spec has none).
    pub index: usize,
    /// The continuous parameters, each in `[0, 1]`.
    pub params: Vec<f64>,
}

impl HybridAction {
    /// An action with discrete `index` and continuous `params`.
    pub fn new(index: usize, params: impl Into<Vec<f64>>) -> Self {
        Self {
            index,
            params: params.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_rejects_what_does_not_fit() {
        let spec = ActionSpec {
            n_choices: Some(3),
            n_params: 2,
        };
        assert!(spec.check(0, &HybridAction::new(2, [0.0, 1.0])).is_ok());
        let err = spec
            .check(1, &HybridAction::new(3, [0.5, 0.5]))
            .unwrap_err();
        assert!(err.to_string().contains("expected 0..3"), "{err}");
        assert!(spec.check(0, &HybridAction::new(0, [0.5])).is_err());
        assert!(spec.check(0, &HybridAction::new(0, [0.5, 1.5])).is_err());
        assert!(
            spec.check(0, &HybridAction::new(0, [f64::NAN, 0.5]))
                .is_err()
        );
        let continuous = ActionSpec {
            n_choices: None,
            n_params: 2,
        };
        assert!(
            continuous
                .check(0, &HybridAction::new(1, [0.5, 0.5]))
                .is_err()
        );
        assert!(
            continuous
                .check(0, &HybridAction::new(0, [0.5, 0.5]))
                .is_ok()
        );
    }
}
