//! # hrl-core
//!
//! The traits and plain data types of **hrl**, hierarchical reinforcement learning over model
//! predictive control. A learned policy decides *where* each agent should go (a reference index
//! and a point inside a region of interest); a low-level controller decides *how* to get there.
//! No solver and no tensors live here: this crate is what every other `hrl` crate, and every user
//! domain, builds on.
//!
//! | trait | answers |
//! | --- | --- |
//! | [`Environment`] | what the world is, what each agent observes, what a step costs |
//! | [`RoiSpace`] | how a policy action maps to a target point ([`DiskRoi`] is the paper's; [`AnnulusSector`] and [`VoronoiDisk`] in [`roi_designs`]) |
//! | [`LowLevelController`] | how a [`Command`] becomes an acceleration ([`PassThrough`]; MPCs in `hrl-mpc`) |
//! | [`Policy`] | which action an agent takes from its observation ([`RandomPolicy`]; MAPPO in `hrl-learn`) |
//!
//! [`Hierarchical`] composes an environment, a [`CommandMap`] ([`RoiTargets`] or
//! [`AccelerationBox`]) and per-agent controllers into the [`MultiAgentEnv`] a learner steps.
//! Plugin points ([`RoiSpace`], [`ControllerConfig`]) are serialisable trait objects
//! (`typetag`), so an experiment file can name them. `typetag` is re-exported: with
//! `use hrl_core::typetag;` in scope, `#[typetag::serde(name = "...")]` registers a plugin
//! without a dependency of its own (one of its own, `typetag = "0.2"`, is the same crate too).
//!
//! ```
//! use hrl_core::testing::Waypoints;
//! use hrl_core::{
//!     DiskRoi, Episodic, Hierarchical, MultiAgentEnv, PassThrough, Policy, RandomPolicy, RoiTargets,
//! };
//! use rand::SeedableRng;
//!
//! // Two agents, ROI-guided targets around three waypoints, tracked by a PD law.
//! let mut env = Hierarchical::new(
//!     Waypoints::new(2),
//!     RoiTargets(DiskRoi::new(2.0)?),
//!     |_agent_idx| PassThrough::default(),
//! );
//! env.reset(42);
//! let spec = env.action_spec();
//! assert_eq!(spec.n_choices, Some(3));
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let mut obs = vec![0.0; env.observation_len()];
//! let mut actions = Vec::new();
//! for _ in 0..10 {
//!     actions.clear();
//!     for agent_idx in 0..env.n_agents() {
//!         env.observe(agent_idx, &mut obs);
//!         actions.push(RandomPolicy.act(agent_idx, &obs, &spec, &mut rng));
//!     }
//!     let outcome = env.step(&actions)?;
//!     assert_eq!(outcome.rewards.len(), 2);
//! }
//! # Ok::<(), hrl_core::CoreError>(())
//! ```

mod action;
pub mod conformance;
mod controller;
mod environment;
mod error;
pub mod evaluation;
mod hierarchical;
pub mod kinematics;
mod policy;
mod roi;
pub mod roi_designs;
mod scene;
mod step;
pub mod testing;
mod types;

pub use action::{ActionSpec, HybridAction};
pub use controller::{
    ControlOutcome, ControllerConfig, ControllerStats, LowLevelController, PassThrough,
};
pub use environment::{Environment, Episodic, MultiAgentEnv};
pub use error::CoreError;
pub use evaluation::{EpisodeRecord, EvalSettings, EvalSummary, evaluate, policy_rng, run_episode};
pub use hierarchical::{
    AccelerationBox, AsRoiSpace, CommandMap, Hierarchical, IndexRule, RoiTargets,
};
pub use policy::{Policy, RandomPolicy};
pub use roi::{DiskRoi, RoiSpace, disk_point};
pub use roi_designs::{AnnulusSector, SectorHeading, VoronoiDisk};
pub use scene::{Neighbour, Obstacle, Scene, WorldDisk, from_parry, to_parry};
pub use step::{CollisionWith, Event, StepOutcome};
pub use types::{AgentState, Command, ControlLimits, Vec2, clamp_norm};

/// Re-export of the geometry crate, so that users build obstacles with the same version.
pub use parry2d_f64 as parry;
/// The plugin registry's crate, for `#[typetag::serde]` on a plugin's impl.
pub use typetag;
