//! The [`Environment`] trait (the world, at the level of accelerations) and the
//! [`MultiAgentEnv`] trait (what a learner steps, at the level of policy actions).

use crate::{
    ActionSpec, Command, ControlLimits, CoreError, HybridAction, Scene, StepOutcome, Vec2,
};

/// What a learner sees of any multi-agent episode, whether it steps accelerations
/// ([`Environment`]) or policy actions ([`MultiAgentEnv`]): the agents, their observations and
/// the global state, the episode's start, and what it tells at its end. Both traits extend it,
/// so a world and its composition ([`Hierarchical`](crate::Hierarchical)) say these things once
/// each, in the same words.
pub trait Episodic {
    /// Number of learned agents.
    fn n_agents(&self) -> usize;

    /// Length of one agent's observation vector.
    fn observation_len(&self) -> usize;

    /// Length of the global state vector given to a centralised critic.
    fn global_state_len(&self) -> usize;

    /// Starts a new episode; the same `seed` gives the same episode.
    fn reset(&mut self, seed: u64);

    /// Writes agent `agent_idx`'s observation into `out` (length [`observation_len`](Self::observation_len)).
    fn observe(&self, agent_idx: usize, out: &mut [f32]);

    /// Writes the global state into `out` (length [`global_state_len`](Self::global_state_len)).
    fn global_state(&self, out: &mut [f32]);

    /// The worst and the best episode return one agent can get, `(worst, best)`, when the
    /// environment knows them; learners report `(return − worst) / (best − worst)` as the
    /// normalised reward. `None` (the default) when there are no such bounds.
    fn return_bounds(&self) -> Option<(f64, f64)> {
        None
    }

    /// Whether the current episode's task is complete (e.g. every prey caught), for a success
    /// rate; `None` (the default) for environments without a notion of success.
    fn task_completed(&self) -> Option<bool> {
        None
    }

    /// Whether agent `agent_idx` is done for the rest of the episode (its samples are then
    /// masked out of a learner's losses); `false` (the default) for environments whose agents
    /// act until the episode ends.
    fn agent_done(&self, _agent_idx: usize) -> bool {
        false
    }
}

/// A multi-agent world whose learned agents are driven by accelerations.
///
/// An implementation owns the world state, the non-learned entities (e.g. heuristic prey) and
/// the reward. A minimal implementation provides the methods without defaults, these and
/// [`Episodic`]'s; the composition [`Hierarchical`](crate::Hierarchical) turns it into a
/// [`MultiAgentEnv`].
pub trait Environment: Episodic {
    /// Fills `scene` with what agent `agent_idx`'s low-level controller needs. Every field is
    /// the environment's to write, each call: `agent_idx`, the agent's state, its `limits` (as
    /// [`control_limits`](Self::control_limits)), `dt`, the neighbours, the obstacles (a
    /// moving one with its predicted motion, [`Obstacle::planned_positions`](crate::Obstacle::planned_positions))
    /// and the world (`None` when there is no boundary). The scene is reused between calls and agents,
    /// so a field left alone keeps another agent's value ([`check_environment`] catches it).
    ///
    /// [`check_environment`]: crate::conformance::check_environment
    fn scene(&self, agent_idx: usize, scene: &mut Scene);

    /// Writes the reference points an ROI may be built around for agent `agent_idx`
    /// (e.g. the prey positions) into `out`, replacing its contents.
    fn references(&self, agent_idx: usize, out: &mut Vec<Vec2>);

    /// Number of reference points (the number of discrete choices of an ROI action).
    fn n_references(&self) -> usize;

    /// Actuation limits of agent `agent_idx`.
    fn control_limits(&self, agent_idx: usize) -> ControlLimits;

    /// Advances the world by one step with one acceleration per learned agent. `commands`
    /// are the high-level commands that produced them, for observations that include them.
    fn step(&mut self, controls: &[Vec2], commands: &[Command]) -> StepOutcome;
}

/// The environment a learner steps: observations in, policy actions out (and, as every
/// episode, [`Episodic`]).
pub trait MultiAgentEnv: Episodic {
    /// What each agent's action must look like.
    fn action_spec(&self) -> ActionSpec;

    /// The reference index a simple rule would choose for agent `agent_idx` now (predator–prey:
    /// the nearest prey not yet caught), for learners' diagnostics: how often a policy's index
    /// agrees with it. `None` (the default) for environments without such a rule, and where
    /// the rule has no answer.
    fn index_hint(&self, _agent_idx: usize) -> Option<usize> {
        None
    }

    /// Which reference indices agent `agent_idx` may choose now, one flag per choice of
    /// [`action_spec`](Self::action_spec) written into `out` (predator–prey: the prey not yet
    /// caught). A learner that masks indices gives the others probability zero (as the official
    /// MAPPO's `available_actions`). The default: every index.
    fn available_indices(&self, _agent_idx: usize, out: &mut [bool]) {
        out.fill(true);
    }

    /// Applies one action per agent and advances the world by one step.
    ///
    /// # Errors
    /// An action that does not fit [`action_spec`](Self::action_spec), or a wrong number of actions.
    fn step(&mut self, actions: &[HybridAction]) -> Result<StepOutcome, CoreError>;
}
