//! Learning for `hrl`: multi-agent PPO (MAPPO) for the high-level policy.
//!
//! **Status: shell crate.** Nothing is implemented here yet; this page describes what will live
//! in it so that the workspace layout is settled before the code lands.
//!
//! # What will live here
//!
//! - **MAPPO on [`tch`](https://crates.io/crates/tch)**: centralised training, decentralised
//!   execution — a parameter-shared actor on local observations and a centralised critic on the
//!   global state; GAE, clipped surrogate, value clipping and normalisation, entropy bonus, Adam,
//!   gradient clipping, minibatches and epochs; hybrid action heads (categorical reference index
//!   × continuous parameters in \[0, 1\]) and continuous heads for the end-to-end and shielding
//!   schemes; the paper's settings as a preset.
//! - **Rollouts**: many environment copies stepped in parallel on all cores, with batched policy
//!   inference; seeded and reproducible.
//! - **Checkpoints**: weights, optimiser, normaliser, RNG state and counters, written atomically,
//!   so that a killed run resumes where it stopped.
//! - **Metrics**: training curves (CSV/JSONL), live progress, and the paper's evaluation metrics
//!   (full capture rate, average capture time, collisions per 1,000 episodes, env steps to 80 %
//!   of the final reward).
//! - **Plots**: learning curves and comparisons as PNG/SVG.
//!
//! # libtorch
//!
//! This will be the **only** crate of the workspace that needs libtorch (through `tch`). Users
//! who only need MPC depend on `hrl-core` + `hrl-mpc` and never pull it in. Provisioning of
//! libtorch for development and CI will be done by `cargo xtask` (see the `Toolchain` type in
//! `xtask/src/toolchain.rs`), not by a build script here.
