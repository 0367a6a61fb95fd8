//! # hrl-envs
//!
//! Environments for **hrl**. The reference domain is the predator–prey benchmark of the paper
//! *Hierarchical Reinforcement Learning with Low-Level MPC for Multi-Agent Control*: a circular
//! world of radius 20 m, 2 learned predators and 3 heuristic prey with double-integrator dynamics
//! (Δt = 1 s), capture within 2 m, a shared reward of −0.1 per step, T = 400, and three layouts
//! (1: no obstacles; 2: three obstacles; 3: as 2, and a predator–predator or predator–obstacle
//! collision ends the episode with the maximal negative reward).
//!
//! [`predator_prey::PredatorPrey`] implements `hrl_core::Environment`; [`predator_prey::SchemeEnv`]
//! composes it into the paper's three action schemes (ROI-guided with a tracking MPC,
//! end-to-end, shielding MPC), each a `hrl_core::MultiAgentEnv`. [`predator_prey::evaluate`] runs
//! many episodes in parallel and reports the paper's metrics.
//!
//! ```
//! use hrl_core::{Episodic, MultiAgentEnv};
//! use hrl_envs::predator_prey::{Layout, PredatorPreyConfig, Scheme, SchemeEnv, ScriptedPincer};
//! use hrl_core::Policy;
//! use rand::SeedableRng;
//!
//! let config = PredatorPreyConfig::layout(Layout::One);
//! let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), Default::default())?;
//! env.reset(7);
//! let mut policy = ScriptedPincer::new(&config);
//! let spec = env.action_spec();
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let mut obs = vec![0.0; env.observation_len()];
//! let mut actions = Vec::new();
//! for _ in 0..5 {
//!     actions.clear();
//!     for i in 0..env.n_agents() {
//!         env.observe(i, &mut obs);
//!         actions.push(policy.act(i, &obs, &spec, &mut rng));
//!     }
//!     let outcome = env.step(&actions)?;
//!     assert_eq!(outcome.rewards, vec![-0.1, -0.1]);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use thiserror::Error;

pub mod predator_prey;

/// The one error type of `hrl-envs`.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum EnvError {
    /// A configuration field is invalid (named, with what was expected).
    #[error("invalid predator–prey configuration: {0}")]
    InvalidConfig(String),
    /// An error of the MPC layer.
    #[error(transparent)]
    Mpc(#[from] hrl_mpc::MpcError),
    /// An error of `hrl-core` (e.g. an action that does not fit the action spec).
    #[error(transparent)]
    Core(#[from] hrl_core::CoreError),
}
