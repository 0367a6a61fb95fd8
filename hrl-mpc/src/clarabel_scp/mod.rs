//! The clarabel backend: the exact, general reference solver.
//!
//! Non-convex keep-outs are handled by sequential convex programming: each keep-out
//! `f(p_k) ≥ margin² − ξ_k` (`f` the squared distance, convex in `p`) is replaced by its
//! linearisation about the previous iterate, which lies inside the true feasible set, so every
//! iterate is feasible and the true objective never increases. Each convexified problem is a
//! second-order cone program with the states kept as variables (sparse); its structure is built
//! once in [`ClarabelMpc::new`] and only its data are updated between subproblems and solves.
//!
//! Slack penalties `w·(ξ/ε)^q` are exact: with the normalised slack `s = ξ/ε`, `q = 1` is a
//! linear cost with `s ≥ 0`; `q = 2` a quadratic cost; `q = 2^m` (m ≥ 2) a chain of rotated
//! second-order cones `a_1 ≥ s², a_2 ≥ a_1², …` with the quadratic cost `w·a_{m−1}²`; any other
//! `q ≥ 1` the power cone `(t, 1, s) ∈ K_{1/q}` with linear cost `w·t`. For even powers the
//! `s ≥ 0` rows are redundant (a negative slack only tightens its constraint) and are omitted.
//!
//! The files by job: `layout.rs` (the variables and the penalties' encodings), `triplets.rs`
//! (the sparse builder), `build.rs` ([`ClarabelMpc::new`]: objective, constraint rows by cone,
//! solvers), `scaling.rs` (the scaled formulation), `settings.rs` (clarabel's settings and
//! statuses), `subproblem.rs` (one convex subproblem: linearisation, data, solve and retries)
//! and `solve.rs` (its [`MpcSolver`](crate::MpcSolver) implementation: `plan`, the SCP loop).
#![warn(missing_docs)]

mod build;
mod layout;
mod scaling;
mod settings;
mod solve;
mod subproblem;
mod triplets;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver};

use crate::plan::CheckedSpec;
use crate::settings::ClarabelSettings;
use crate::solver::SolverState;
use layout::{Encoding, Slot};
use scaling::Scaling;

/// The index of the problem as written, in [`ClarabelMpc`]'s solvers.
const PLAIN: usize = 0;
/// The index of the scaled problem, solved where the one as written fails.
const SCALED: usize = 1;

/// The clarabel + SCP solver for one spec, an [`MpcSolver`](crate::MpcSolver) with
/// [`ClarabelSettings`]. Build once, solve many times.
pub struct ClarabelMpc {
    model: CheckedSpec,
    settings: ClarabelSettings,
    slack_offset: usize,
    slots: Vec<Slot>,
    /// Per class: its slot indices.
    class_slots: Vec<Vec<usize>>,
    encodings: Vec<Encoding>,
    /// The problem as written ([`PLAIN`]) and scaled ([`SCALED`]), each with its solver and
    /// settings; `active` is the one of the last subproblem.
    solver: [DefaultSolver<f64>; 2],
    subproblem_settings: [DefaultSettings<f64>; 2],
    robust_settings: [DefaultSettings<f64>; 2],
    active: usize,
    a_values: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
    /// Sparsity pattern of `A` (values live in `a_values`) and the upper triangle of `P`.
    a_pattern: CscMatrix<f64>,
    p_upper: CscMatrix<f64>,
    /// The point each subproblem is written around (the linearisation plan; slacks 0): the
    /// solver works on the deviation `δ = z − origin`, so that its objective and residuals are
    /// on the scale of the change, not of the (large) constants of the problem.
    origin: Vec<f64>,
    shifted_b: Vec<f64>,
    shifted_q: Vec<f64>,
    /// What the solver sees is scaled (see [`Scaling`]): its `A` values and `q` by these.
    scaling: [Scaling; 2],
    solver_a: Vec<f64>,
    solver_b: Vec<f64>,
    solver_q: Vec<f64>,
    /// Per slot, the index into the current input's keep-outs (None: switched off).
    assignment: Vec<Option<usize>>,
    hard_rows: Vec<(usize, f64)>,
    /// Interior-point iterations of the solve in progress.
    solve_iterations: u64,
    state: SolverState,
}

impl std::fmt::Debug for ClarabelMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelMpc")
            .field("spec", &self.model.spec)
            .field("settings", &self.settings)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

impl ClarabelMpc {
    /// Whether a plan meets every hard constraint to the feasibility check's tolerance.
    pub(crate) fn meets_hard_constraints(&self, inputs: &[f64], states: &[f64]) -> bool {
        self.model.hard_violation(inputs, states)
            <= self.settings.shared.feasibility_check_tolerance
    }

    /// How each class's slack penalty is encoded, for diagnostics.
    pub fn penalty_encodings(&self) -> Vec<&'static str> {
        self.encodings
            .iter()
            .map(|e| match e {
                Encoding::Linear => "linear",
                Encoding::Quadratic => "quadratic",
                Encoding::Chain(_) => "chained second-order cones",
                Encoding::PowerCone(_) => "power cone",
            })
            .collect()
    }
}
