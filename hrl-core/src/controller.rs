//! Low-level controllers: how a [`Command`] becomes an acceleration.

use serde::{Deserialize, Serialize};

use crate::error::positive;
use crate::{Command, ControlLimits, CoreError, Scene, Vec2};

/// What a controller returns for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutcome {
    /// The acceleration to apply, within the agent's limits.
    pub acceleration: Vec2,
    /// Whether the controller could not solve its problem and applied its safe fallback.
    pub fell_back: bool,
}

/// Counters a controller keeps over its lifetime (not reset by [`LowLevelController::reset`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ControllerStats {
    /// Number of [`LowLevelController::control`] calls.
    pub calls: u64,
    /// Number of calls that fell back to the safe input.
    pub fallbacks: u64,
    /// Total optimisation iterations (solver-specific; 0 for closed-form controllers).
    pub iterations: u64,
}

/// Turns a high-level command into an acceleration for one agent, step by step.
///
/// One instance per agent: an implementation may keep state between steps (e.g. the previous
/// MPC plan to warm-start from). A minimal impl is [`control`](Self::control).
pub trait LowLevelController {
    /// The acceleration for this step. Never panics on a bad scene: it falls back and says so.
    fn control(&mut self, scene: &Scene, command: &Command) -> ControlOutcome;

    /// Forgets per-episode state (e.g. the warm start). The default does nothing.
    fn reset(&mut self) {}

    /// Lifetime counters. The default reports nothing.
    fn stats(&self) -> ControllerStats {
        ControllerStats::default()
    }

    /// The positions the controller planned for `k = 0..=N` at its last call, if it plans;
    /// neighbours may use them. The default is empty.
    fn planned_positions(&self) -> &[Vec2] {
        &[]
    }
}

impl<C: LowLevelController + ?Sized> LowLevelController for Box<C> {
    fn control(&mut self, scene: &Scene, command: &Command) -> ControlOutcome {
        (**self).control(scene, command)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn stats(&self) -> ControllerStats {
        (**self).stats()
    }
    fn planned_positions(&self) -> &[Vec2] {
        (**self).planned_positions()
    }
}

/// A serialisable controller recipe: experiment files name one (`{"type": "pass_through"}`),
/// and it builds one controller per agent.
#[typetag::serde(tag = "type")]
pub trait ControllerConfig: std::fmt::Debug + Send + Sync {
    /// Builds the controller for agent `agent_idx` with actuation `limits`.
    ///
    /// # Errors
    /// The configuration is invalid for these limits.
    fn build(
        &self,
        agent_idx: usize,
        limits: ControlLimits,
    ) -> Result<Box<dyn LowLevelController + Send>, CoreError>;
}

/// No optimisation: an acceleration command is applied as given (clamped to the limits), and a
/// target command is tracked by a saturated proportional–derivative law
/// `u = position_gain·(τ − p) − velocity_gain·v`. The end-to-end scheme's controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PassThrough {
    /// Gain on the position error \[1/s²\].
    pub position_gain: f64,
    /// Gain on the velocity \[1/s\].
    pub velocity_gain: f64,
}

impl Default for PassThrough {
    fn default() -> Self {
        Self {
            position_gain: 0.5,
            velocity_gain: 1.0,
        }
    }
}

impl PassThrough {
    /// Checks the gains.
    ///
    /// # Errors
    /// A gain that is not finite and positive.
    pub fn validate(self) -> Result<Self, CoreError> {
        positive("position_gain", self.position_gain)?;
        positive("velocity_gain", self.velocity_gain)?;
        Ok(self)
    }
}

impl LowLevelController for PassThrough {
    fn control(&mut self, scene: &Scene, command: &Command) -> ControlOutcome {
        let raw = match *command {
            Command::Acceleration(u) => u,
            Command::Target(target) => {
                self.position_gain * (target - scene.agent.position)
                    - self.velocity_gain * scene.agent.velocity
            }
        };
        ControlOutcome {
            acceleration: scene.limits.clamp_acceleration(raw),
            fell_back: false,
        }
    }
}

#[typetag::serde(name = "pass_through")]
impl ControllerConfig for PassThrough {
    fn build(
        &self,
        _agent_idx: usize,
        _limits: ControlLimits,
    ) -> Result<Box<dyn LowLevelController + Send>, CoreError> {
        Ok(Box::new(self.validate()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::AgentState;

    #[test]
    fn pass_through_clamps_and_tracks() {
        let limits = ControlLimits {
            max_acceleration: 0.75,
            max_speed: 1.5,
        };
        let scene = Scene::new(0, AgentState::default(), limits, 1.0);
        let mut c = PassThrough::default();
        let out = c.control(&scene, &Command::Acceleration(Vec2::new(3.0, 0.0)));
        assert_eq!(out.acceleration, Vec2::new(0.75, 0.0));
        let out = c.control(&scene, &Command::Target(Vec2::new(0.0, -10.0)));
        assert!((out.acceleration - Vec2::new(0.0, -0.75)).norm() < 1e-12);
        let out = c.control(&scene, &Command::Target(Vec2::new(0.2, 0.0)));
        assert!((out.acceleration - Vec2::new(0.1, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn controller_configs_deserialise_by_name() {
        let cfg: Box<dyn ControllerConfig> =
            serde_json::from_str(r#"{"type":"pass_through","position_gain":2.0}"#).unwrap();
        let limits = ControlLimits {
            max_acceleration: 1.0,
            max_speed: 1.0,
        };
        assert!(cfg.build(0, limits).is_ok());
        let bad: Box<dyn ControllerConfig> =
            serde_json::from_str(r#"{"type":"pass_through","position_gain":-2.0}"#).unwrap();
        let err = bad.build(0, limits).err().unwrap().to_string();
        assert!(err.contains("position_gain"), "{err}");
        let err = serde_json::from_str::<Box<dyn ControllerConfig>>(r#"{"type":"nope"}"#)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("nope") && err.contains("pass_through"),
            "{err}"
        );
    }
}
