//! What one environment step returns.

use serde::{Deserialize, Serialize};

/// What an agent collided with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum CollisionWith {
    /// Another agent, by index.
    Agent(usize),
    /// An obstacle, by index.
    Obstacle(usize),
    /// The world boundary.
    Boundary,
}

/// Something notable that happened during a step, for metrics and rendering.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Event {
    /// Agent `agent_idx` caught (reached) target entity `target_idx` (e.g. a prey).
    Capture {
        /// The capturing agent.
        agent_idx: usize,
        /// The captured entity.
        target_idx: usize,
    },
    /// Agent `agent_idx` collided.
    Collision {
        /// The colliding agent.
        agent_idx: usize,
        /// What it collided with.
        with: CollisionWith,
    },
    /// A low-level controller fell back to its safe input for agent `agent_idx`.
    ControllerFallback {
        /// The agent whose controller fell back.
        agent_idx: usize,
    },
    /// An event of the domain's own (a door opened, a package delivered, a rule broken),
    /// identified by a `code` the domain defines and documents, concerning agent
    /// `agent_idx` when it concerns one. [`EpisodeRecord`](crate::EpisodeRecord) counts
    /// them per code.
    Domain {
        /// The agent it concerns, if any.
        agent_idx: Option<usize>,
        /// Which of the domain's events it is.
        code: u32,
    },
}

/// The result of one environment step.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StepOutcome {
    /// Reward per learned agent.
    pub rewards: Vec<f64>,
    /// The episode ended by the task (success or failure): do not bootstrap.
    pub terminated: bool,
    /// The episode was cut by the time limit: bootstrap from the value of the last state.
    pub truncated: bool,
    /// What happened during the step.
    pub events: Vec<Event>,
}

impl StepOutcome {
    /// Whether the episode is over, for whatever reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}
