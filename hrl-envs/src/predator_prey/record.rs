//! A recorded episode: everything a renderer needs, frame by frame.

use serde::{Deserialize, Serialize};

/// A disk obstacle as drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObstacleRecord {
    /// Centre `[x, y]` \[m\].
    pub center: [f64; 2],
    /// Radius of the obstacle's body \[m\].
    pub radius: f64,
}

/// One predator in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PredatorFrame {
    /// Position `[x, y]` \[m\].
    pub position: [f64; 2],
    /// The target the low-level controller was given this step (ROI-guided scheme), if any.
    pub target: Option<[f64; 2]>,
    /// The centre and radius of the ROI the target was drawn from, if any.
    pub roi: Option<([f64; 2], f64)>,
    /// Whether the predator collided this step.
    pub collided: bool,
}

/// One prey in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PreyFrame {
    /// Position `[x, y]` \[m\].
    pub position: [f64; 2],
    /// Whether it has been caught (caught prey stay where they were caught).
    pub caught: bool,
}

/// The world at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Step index (0 = after reset).
    pub step: usize,
    /// The predators.
    pub predators: Vec<PredatorFrame>,
    /// The prey.
    pub prey: Vec<PreyFrame>,
}

/// A whole episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Radius of the circular world, centred at the origin \[m\].
    pub world_radius: f64,
    /// Radius of an agent's body as drawn \[m\].
    pub body_radius: f64,
    /// Capture distance \[m\].
    pub capture_radius: f64,
    /// The obstacles (static).
    pub obstacles: Vec<ObstacleRecord>,
    /// Frames, one per step, starting with the state after reset.
    pub frames: Vec<Frame>,
    /// A title line (scheme, layout, seed, outcome).
    pub title: String,
}
