//! Learning for hrl: MAPPO (multi-agent PPO) on [tch] (libtorch).
//!
//! Centralised training, decentralised execution: a parameter-shared actor on each agent's
//! local observation and a centralised critic on the global state (plus the agent's one-hot
//! index). The learner steps any [`hrl_core::MultiAgentEnv`]: `n_envs` copies in parallel on
//! all cores (rayon) with one batched forward pass per step, GAE(λ), the clipped surrogate,
//! clipped (Huber) value loss on normalised targets, advantage normalisation, an entropy
//! bonus, Adam with gradient clipping, epochs × minibatches, orthogonal initialisation.
//! Episodes cut by the time limit bootstrap from the critic; terminated ones do not; agents
//! that are done are masked out of the losses.
//!
//! Action heads: a categorical index × independent distributions for the continuous
//! parameters in `[0, 1]` (Beta by default, or RLlib's clipped or a
//! tanh-squashed Gaussian, [`ParamDist`]); without a discrete part, the continuous part alone.
//! Indices the environment reports unavailable can be masked out
//! ([`MappoConfig::mask_indices`]). [`Preset::Marllib`] is MARLlib's MAPPO, the learner the
//! paper ran, on the paper's sizes; [`Preset::Hrl`] is hrl's default (the fast learner with
//! masked indices), and [`MappoConfig::with_held_decisions`] scales any settings to decisions
//! held several environment steps.
//!
//! Runs are reproducible: every random stream (initialisation, episodes, sampling,
//! minibatches) derives from the seed and the update counter, so a run resumed from a
//! checkpoint continues exactly as if it had not stopped.
//!
//! ```no_run
//! use hrl_core::testing::Waypoints;
//! use hrl_core::{AccelerationBox, Hierarchical, PassThrough};
//! use hrl_learn::{Mappo, MappoConfig, Preset, Quiet};
//!
//! # fn main() -> Result<(), hrl_learn::LearnError> {
//! let config = MappoConfig { total_steps: 8_000, ..MappoConfig::preset(Preset::Fast) };
//! let mut learner = Mappo::new(
//!     config,
//!     |_| Ok(Hierarchical::new(Waypoints::new(2), AccelerationBox, |_| PassThrough::default())),
//!     serde_json::Value::Null,
//! )?;
//! learner.train(None, &mut Quiet)?;
//! println!("{} updates", learner.counters().updates);
//! # Ok(())
//! # }
//! ```
//!
//! libtorch: the workspace's `cargo xtask` commands install it into `target/libtorch` and set
//! `LIBTORCH`; this crate's build script puts its library directory into the rpath of test
//! binaries and hands it to dependents as `DEP_HRL_LEARN_LIBTORCH_LIB`.

mod adam;
pub mod checkpoint;
mod comm;
mod config;
pub mod curve;
mod dist;
mod error;
mod gae;
mod memory;
#[cfg(feature = "mpi")]
mod mpi;
mod nets;
mod policy;
mod ppo;
mod progress;
mod rollout;
mod run;
mod seeds;
mod trainer;
mod value_norm;

pub use checkpoint::{Checkpoint, Counters, PolicyMeta, TrainingState};
pub use comm::{Communicator, SingleProcess, copies_per_rank, env_shard};
pub use config::{
    Activation, DeviceChoice, MAX_EPOCHS, MAX_N_ENVS, MAX_STEPS_PER_UPDATE, MappoConfig, ParamDist,
    Preset, WeightInit,
};
pub use curve::CurveRow;
pub use error::LearnError;
pub use memory::retain_freed_memory;
#[cfg(feature = "mpi")]
pub use mpi::MpiCommunicator;
pub use policy::{PolicySnapshot, TrainedPolicy};
pub use progress::ProgressObserver;
pub use rollout::{Rollout, RolloutColumns};
pub use run::{Quiet, RunDir, TrainObserver};
pub use trainer::Mappo;
pub use value_norm::ValueNorm;
