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

/// An obstacle: any parry shape at a pose, static or moving with a predicted motion.
///
/// A static obstacle has no [`planned_positions`](Self::planned_positions). A moving one
/// carries the predicted positions of its reference point (the pose's translation; a disk's
/// centre) at the steps of the scene's time step, `k = 0` now: a low-level controller keeps
/// clear of where the obstacle *will be* at each step of its horizon, in the obstacle class
/// (for `hrl_mpc::MpcController`: `r_obs` from a disk's centre, weight `W_obs`), not the
/// agent-separation class that a [`Neighbour`] is charged in.
///
/// ```
/// use hrl_core::{Obstacle, Vec2};
///
/// // A disk of radius 1 m at (5, 0), moving at 0.5 m/s along +y, time step 1 s: the
/// // environment predicts its next steps (here 5, the paper's MPC horizon).
/// let center = Vec2::new(5.0, 0.0);
/// let velocity = Vec2::new(0.0, 0.5);
/// let dt = 1.0;
/// let obstacle = Obstacle::moving_disk(center, 1.0, (0..=5).map(|k| center + velocity * (k as f64 * dt)));
/// assert!(obstacle.is_moving());
/// assert_eq!(obstacle.position_at(2), Vec2::new(5.0, 1.0));
/// // Beyond the prediction it goes on at the velocity of its last two points.
/// assert_eq!(obstacle.position_at(7), Vec2::new(5.0, 3.5));
/// ```
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// The obstacle's geometry.
    pub shape: SharedShape,
    /// Where it is now (its translation is the reference point at `k = 0`).
    pub pose: Pose,
    /// Its predicted reference-point positions at steps `k = 0, 1, 2, …` of the scene's time
    /// step (`k = 0` now, normally the pose's translation); empty for a static obstacle. The
    /// shape keeps its orientation and moves with the point.
    ///
    /// Predict at least as many steps as the longest controller horizon `N` (`N + 1` points;
    /// the paper's `N` is 5): a controller reads [`position_at`](Self::position_at)`(k)` for
    /// `k = 0..=N`, which extends a shorter prediction at the velocity of its last two points
    /// (one point: it stays there). Environments reuse the vector between steps, so filling it
    /// does not allocate once it has grown.
    pub planned_positions: Vec<Vec2>,
}

impl Obstacle {
    /// A static disk of `radius` centred at `center`.
    ///
    /// This allocates the shape once: parry's [`SharedShape`] is reference-counted. Build an
    /// environment's obstacles when an episode starts and copy them into each [`Scene`] with
    /// `scene.obstacles.clone_from(&obstacles)`: for static obstacles that only bumps the
    /// counts, so filling a scene per step does not allocate (a moving obstacle's prediction
    /// is better written in place, [`planned_positions`](Self::planned_positions)).
    pub fn disk(center: Vec2, radius: f64) -> Self {
        Self {
            shape: SharedShape::ball(radius),
            pose: Pose::from_translation(to_parry(center)),
            planned_positions: Vec::new(),
        }
    }

    /// A moving disk of `radius` centred at `center` now, whose centre is predicted to be at
    /// `planned_positions` at steps `k = 0, 1, 2, …` (`k = 0` now, normally `center`; see
    /// [`planned_positions`](Self::planned_positions)).
    pub fn moving_disk(
        center: Vec2,
        radius: f64,
        planned_positions: impl IntoIterator<Item = Vec2>,
    ) -> Self {
        Self {
            planned_positions: planned_positions.into_iter().collect(),
            ..Self::disk(center, radius)
        }
    }

    /// Whether the obstacle has a predicted motion (a non-empty
    /// [`planned_positions`](Self::planned_positions)).
    pub fn is_moving(&self) -> bool {
        !self.planned_positions.is_empty()
    }

    /// The predicted reference point at step `k` (`k = 0` now): the pose's translation for a
    /// static obstacle; `planned_positions[k]` while the prediction lasts, then extended at
    /// the velocity of its last two points (a one-point prediction stays at its point).
    pub fn position_at(&self, k: usize) -> Vec2 {
        match *self.planned_positions.as_slice() {
            [] => self.center(),
            ref points if k < points.len() => points[k],
            [only] => only,
            [.., before, last] => {
                let beyond = (k + 1 - self.planned_positions.len()) as f64;
                last + (last - before) * beyond
            }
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
    /// Obstacles to keep clear of, static or moving (with their predicted motion in
    /// [`Obstacle::planned_positions`], which controllers read in the obstacle class).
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
        assert!(!obstacle.is_moving());
        assert_eq!(obstacle.position_at(0), Vec2::new(1.0, 2.0));
        assert_eq!(obstacle.position_at(9), Vec2::new(1.0, 2.0));
    }

    #[test]
    fn a_moving_obstacle_follows_its_prediction_then_its_last_velocity() {
        let c = Vec2::new(1.0, 2.0);
        let held = Obstacle::moving_disk(c, 0.5, [Vec2::new(3.0, 4.0)]);
        assert!(held.is_moving());
        assert_eq!(held.position_at(0), Vec2::new(3.0, 4.0));
        assert_eq!(held.position_at(4), Vec2::new(3.0, 4.0));
        let points = [c, c + Vec2::new(1.0, 0.0), c + Vec2::new(1.0, 2.0)];
        let moving = Obstacle::moving_disk(c, 0.5, points);
        assert_eq!(moving.disk_radius(), Some(0.5));
        assert_eq!(moving.center(), c);
        for (k, p) in points.iter().enumerate() {
            assert_eq!(moving.position_at(k), *p);
        }
        assert_eq!(moving.position_at(3), c + Vec2::new(1.0, 4.0));
        assert_eq!(moving.position_at(5), c + Vec2::new(1.0, 8.0));
    }
}
