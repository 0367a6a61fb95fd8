//! What a low-level controller sees of the world around one agent.

use parry2d_f64::math::{Pose, Vector};
use parry2d_f64::shape::SharedShape;

use crate::{AgentState, Vec2};

/// Converts an `hrl` vector into parry's vector type.
pub fn to_parry(v: Vec2) -> Vector {
    Vector::new(v.x, v.y)
}

/// Converts a parry vector into an `hrl` vector.
pub fn from_parry(v: Vector) -> Vec2 {
    Vec2::new(v.x, v.y)
}

/// Another agent near the one being controlled.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Neighbour {
    /// Its current state.
    pub state: AgentState,
    /// Its planned positions for steps `k = 0..=N` of the horizon, when it shares them
    /// (decentralised MPC with plan exchange); empty otherwise.
    pub planned_positions: Vec<Vec2>,
    /// Which agent of the environment it is, when the environment says so: a
    /// [`Hierarchical`](crate::Hierarchical) with shared plans fills
    /// [`planned_positions`](Self::planned_positions) from that agent's controller.
    pub agent_idx: Option<usize>,
}

/// A static obstacle: any parry shape at a pose.
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// The obstacle's geometry.
    pub shape: SharedShape,
    /// Where it is.
    pub pose: Pose,
}

impl Obstacle {
    /// A disk of `radius` centred at `center`.
    pub fn disk(center: Vec2, radius: f64) -> Self {
        Self {
            shape: SharedShape::ball(radius),
            pose: Pose::from_translation(to_parry(center)),
        }
    }

    /// The obstacle's reference point (its pose's translation; a disk's centre).
    pub fn center(&self) -> Vec2 {
        from_parry(self.pose.translation)
    }

    /// Euclidean distance from `point` to the obstacle's surface (0 inside).
    pub fn distance_to(&self, point: Vec2) -> f64 {
        self.shape
            .distance_to_point(&self.pose, to_parry(point), true)
    }

    /// If the obstacle is a disk, its radius.
    pub fn disk_radius(&self) -> Option<f64> {
        self.shape.as_ball().map(|b| b.radius)
    }
}

/// A circular world: positions must satisfy `‖p − center‖ ≤ radius`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldDisk {
    /// Centre of the world \[m\].
    pub center: Vec2,
    /// Radius of the world \[m\].
    pub radius: f64,
}

impl WorldDisk {
    /// Whether `point` is inside (or on) the world boundary.
    pub fn contains(&self, point: Vec2) -> bool {
        (point - self.center).norm() <= self.radius
    }
}

/// Everything a low-level controller needs to know about one agent's surroundings.
///
/// Environments fill a reusable `Scene` per agent and step ([`Environment::scene`](crate::Environment::scene)),
/// so the hot path does not allocate once the buffers have grown.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The controlled agent's index.
    pub agent_idx: usize,
    /// The controlled agent's state.
    pub agent: AgentState,
    /// The agent's actuation limits.
    pub limits: crate::ControlLimits,
    /// The time step \[s\].
    pub dt: f64,
    /// Agents to keep clear of.
    pub neighbours: Vec<Neighbour>,
    /// Obstacles to keep clear of.
    pub obstacles: Vec<Obstacle>,
    /// The world boundary, if any.
    pub world: Option<WorldDisk>,
}

impl Scene {
    /// An empty scene for `agent_idx` with the given state, limits and time step.
    pub fn new(agent_idx: usize, agent: AgentState, limits: crate::ControlLimits, dt: f64) -> Self {
        Self {
            agent_idx,
            agent,
            limits,
            dt,
            neighbours: Vec::new(),
            obstacles: Vec::new(),
            world: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_obstacle_distance_is_surface_distance() {
        let obstacle = Obstacle::disk(Vec2::new(1.0, 2.0), 0.5);
        assert!((obstacle.distance_to(Vec2::new(4.0, 6.0)) - 4.5).abs() < 1e-12);
        assert_eq!(obstacle.distance_to(Vec2::new(1.1, 2.0)), 0.0);
        assert_eq!(obstacle.disk_radius(), Some(0.5));
        assert_eq!(obstacle.center(), Vec2::new(1.0, 2.0));
    }
}
