//! Environments for `hrl`: the benchmark domains that ship with the framework.
//!
//! **Status: shell crate.** Nothing is implemented here yet; this page describes what will live
//! in it so that the workspace layout is settled before the code lands.
//!
//! # The predator–prey benchmark
//!
//! The domain of the paper *Hierarchical Reinforcement Learning with Low-Level MPC for
//! Multi-Agent Control*, implemented against the `Environment` trait of `hrl-core`:
//!
//! - a circular world of radius 20 m with double-integrator agents and a time step of 1 s;
//! - **2 learned predators** that must catch **3 heuristic prey** (a prey is caught when a
//!   predator comes within 2 m; the episode ends when all prey are caught, or after T = 400
//!   steps), with a shared reward of −0.1 per step;
//! - heuristic prey that head for the point of a polar grid that maximises their minimal distance
//!   to the predators, and flee reactively from the nearest predator when that path is unsafe;
//! - **layouts 1–3**: 1 has no obstacles; 2 adds three circular obstacles; 3 is layout 2 where
//!   any predator–predator or predator–obstacle collision ends the episode with the maximal
//!   negative reward;
//! - fixed-length, normalised polar observations per predator and a global state for the
//!   centralised critic;
//! - three **action schemes** on the same environment:
//!   - *ROI-guided*: the policy picks a prey index and a point (r′, θ′) ∈ \[0, 1\]² inside a region
//!     of interest around that prey, and a tracking MPC (`hrl-mpc`) drives the predator there;
//!   - *end-to-end*: the policy outputs accelerations directly;
//!   - *shielding*: the policy's accelerations are filtered by a shielding MPC that enforces the
//!     safety constraints.
//!
//! Geometry (distances, contacts, the prey's path checks) will go through `parry2d`. Values the
//! paper leaves open (body radii, obstacle radius, spawn separations, the prey's grid) will be
//! configuration fields, documented in `docs/`.
//!
//! This crate will not depend on libtorch: environments only need `hrl-core` and `hrl-mpc`.
