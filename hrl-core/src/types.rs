//! Plain value types exchanged between environments, controllers and policies.

use serde::{Deserialize, Serialize};

/// A planar vector (metres, metres per second or metres per second squared).
pub type Vec2 = nalgebra::Vector2<f64>;

/// The kinematic state of one planar agent.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AgentState {
    /// Position in the world frame \[m\].
    pub position: Vec2,
    /// Velocity in the world frame \[m/s\].
    pub velocity: Vec2,
}

impl AgentState {
    /// A state at `position` with velocity `velocity`.
    pub fn new(position: Vec2, velocity: Vec2) -> Self {
        Self { position, velocity }
    }

    /// The state as `[px, py, vx, vy]`, the double integrator's state vector.
    pub fn to_array(&self) -> [f64; 4] {
        [
            self.position.x,
            self.position.y,
            self.velocity.x,
            self.velocity.y,
        ]
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// Actuation limits of one agent: Euclidean norms, as in the paper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControlLimits {
    /// Largest acceleration norm `‖u‖` \[m/s²\].
    pub max_acceleration: f64,
    /// Largest speed `‖v‖` \[m/s\].
    pub max_speed: f64,
}

impl ControlLimits {
    /// Scales `acceleration` into the disk `‖u‖ ≤ max_acceleration` (direction kept).
    pub fn clamp_acceleration(&self, acceleration: Vec2) -> Vec2 {
        clamp_norm(acceleration, self.max_acceleration)
    }
}

/// Scales `v` so that `‖v‖ ≤ max`, keeping its direction. A non-finite `v` becomes zero.
pub fn clamp_norm(v: Vec2, max: f64) -> Vec2 {
    if !(v.x.is_finite() && v.y.is_finite()) {
        return Vec2::zeros();
    }
    let norm = v.norm();
    if norm > max && norm > 0.0 {
        v * (max / norm)
    } else {
        v
    }
}

/// What a policy action asks the low-level controller to do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Go to this target point (ROI-guided schemes).
    Target(Vec2),
    /// Apply this acceleration (end-to-end), possibly filtered by a safety shield.
    Acceleration(Vec2),
}

impl Command {
    /// The vector the command carries (a point or an acceleration).
    pub fn vector(&self) -> Vec2 {
        match *self {
            Command::Target(v) | Command::Acceleration(v) => v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_norm_keeps_direction_and_bounds_norm() {
        let v = clamp_norm(Vec2::new(3.0, 4.0), 1.0);
        assert!((v.norm() - 1.0).abs() < 1e-12);
        assert!((v.x / v.y - 0.75).abs() < 1e-12);
        assert_eq!(clamp_norm(Vec2::new(0.3, 0.4), 1.0), Vec2::new(0.3, 0.4));
        assert_eq!(clamp_norm(Vec2::new(f64::NAN, 0.4), 1.0), Vec2::zeros());
    }
}
