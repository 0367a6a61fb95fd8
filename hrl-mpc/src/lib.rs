//! # hrl-mpc
//!
//! Generic finite-horizon MPC for **hrl**: a spec ([`MpcSpec`]: linear dynamics of any size,
//! a tracking or shielding objective, hard input/state norm balls and boxes, soft keep-outs
//! from points or any parry shape, fixed or moving, with exact `w·(ξ/ε)^q` slack penalties),
//! checked once into a [`CheckedSpec`] and solved by an [`MpcSolver`] built from it with its
//! own settings. [`ClarabelMpc`] ([`ClarabelSettings`]) is the reference: clarabel second-order cone programs inside sequential convex
//! programming, structure built once and data updated in place, warm-started from the shifted
//! previous plan. A failed solve is a status ([`MpcStatus::Fallback`]) with a safe braking
//! plan, never a panic or a NaN.
//!
//! A second backend, [`FastMpc`] ([`FastSettings`]), solves small specs (keep-out powers ≥ 2)
//! directly with a condensed interior-point method, 40–55× faster on the paper's problems;
//! [`Mpc`], an enum over the [`Backend`]s ([`MpcSettings`]: each backend's settings), with
//! [`Backend::Auto`] uses it and hands whatever it cannot finish to clarabel, so every plan
//! stays as valid as clarabel's. Both solvers share the [`SharedSettings`] and the
//! [`SolverState`] they carry between solves (the previous plan, the [`MpcStats`]).
//! The problem is non-convex (a plan may pass each keep-out on either side): with
//! [`Starts::Sidesteps`] in its settings the fast path also starts from two plans that
//! steer to either side (one where the first plan presses one keep-out, none where it presses
//! none) and keeps the best, for 1.5–1.8 times one start's time on cold problems.
//!
//! [`DoubleIntegratorParams`] holds the paper's parameters (N = 5, Q = 100 I, R = 0.1 I,
//! R0 = 100 I, R_S = I, d_safe = 3.5 m, r_obs = 2.5 m, r_world = 20 m, predator and prey bounds,
//! and our documented defaults W_sep = 1000 between agents, W_obs = 100,000 for obstacles, ε = 1,
//! q = 4; docs/mpc.md says why W_obs is higher). [`MpcController`] plugs the MPCs into
//! `hrl-core` as a [`LowLevelController`](hrl_core::LowLevelController) (on `Backend::Auto`):
//! neighbours become separation keep-outs, static and moving obstacles
//! ([`hrl_core::Obstacle::planned_positions`]) obstacle keep-outs.
//! The problem, the conventions the paper leaves open and measured figures are in `docs/mpc.md`.
//!
//! ```
//! use hrl_mpc::{ClarabelMpc, DoubleIntegratorParams, KeepOut, KeepOutGeometry, MpcInput,
//!               MpcSolver, WarmStart, OBSTACLE_CLASS};
//!
//! let spec = DoubleIntegratorParams::predator().tracking_spec(0, 1)?;
//! let mut mpc = ClarabelMpc::new(spec)?;
//! let obstacle = [KeepOut { class: OBSTACLE_CLASS, geometry: KeepOutGeometry::Point([3.0, 0.0]) }];
//! let solution = mpc.solve(&MpcInput {
//!     initial_state: &[0.0, 0.0, 0.0, 0.0],
//!     reference: &[8.0, 0.0],
//!     keep_outs: &obstacle,
//!     warm_start: WarmStart::Cold,
//! })?;
//! assert!(solution.status.has_plan());
//! let u0 = solution.input(0);
//! assert!((u0[0] * u0[0] + u0[1] * u0[1]).sqrt() <= 0.75 + 1e-9);
//! # Ok::<(), hrl_mpc::MpcError>(())
//! ```

mod backend;
mod clarabel_scp;
mod controller;
mod error;
mod fast;
mod plan;
pub mod presets;
mod problem;
pub mod problem_file;
mod settings;
mod solver;
mod spec;
mod starts;
mod stats;

pub use backend::{AutoMpc, Backend, Mpc};
pub use clarabel_scp::ClarabelMpc;
pub use controller::{MpcController, MpcControllerConfig, MpcKind};
pub use error::MpcError;
pub use fast::{FastMpc, Unsupported};
pub use plan::CheckedSpec;
pub use presets::{DoubleIntegratorParams, OBSTACLE_CLASS, SEPARATION_CLASS};
pub use problem::{
    Convergence, KeepOut, KeepOutGeometry, MpcInput, MpcSolution, MpcStatus, ScpStop, SolveFailure,
    SubproblemStatus, WarmStart,
};
pub use settings::{
    ClarabelSettings, FastSettings, MpcSettings, PenaltyEncoding, SharedSettings, SolverProfile,
    Starts,
};
pub use solver::{CheckedInput, MpcSolver, SolverState};
pub use spec::{
    Fallback, HardConstraint, KeepOutClass, LinearDynamics, MAX_HORIZON, MpcSpec, Objective,
    SlackPenalty,
};
pub use stats::MpcStats;
