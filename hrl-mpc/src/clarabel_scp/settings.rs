//! Clarabel's own settings for the subproblems, from [`ClarabelSettings`], and the mapping of its
//! statuses.

use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, SolverStatus};

use crate::error::MpcError;
use crate::problem::SubproblemStatus;
use crate::settings::{ClarabelSettings, SolverProfile};

/// A clarabel status as a [`SubproblemStatus`].
pub(super) fn subproblem_status(status: SolverStatus) -> SubproblemStatus {
    match status {
        SolverStatus::PrimalInfeasible => SubproblemStatus::PrimalInfeasible,
        SolverStatus::DualInfeasible => SubproblemStatus::DualInfeasible,
        SolverStatus::AlmostSolved => SubproblemStatus::AlmostSolved,
        SolverStatus::AlmostPrimalInfeasible => SubproblemStatus::AlmostPrimalInfeasible,
        SolverStatus::AlmostDualInfeasible => SubproblemStatus::AlmostDualInfeasible,
        SolverStatus::MaxIterations => SubproblemStatus::MaxIterations,
        SolverStatus::MaxTime => SubproblemStatus::MaxTime,
        SolverStatus::NumericalError => SubproblemStatus::NumericalError,
        SolverStatus::InsufficientProgress => SubproblemStatus::InsufficientProgress,
        _ => SubproblemStatus::Other,
    }
}

/// Clarabel's settings for the subproblems of `settings`; `robust` for the retry of a failed
/// subproblem.
pub(super) fn clarabel_settings(
    settings: &ClarabelSettings,
    robust: bool,
) -> Result<DefaultSettings<f64>, MpcError> {
    let (profile, tolerance, max_iter) = (
        settings.solver_profile,
        settings.subproblem_tolerance,
        settings.subproblem_max_iterations,
    );
    // Data updates in place need presolve off and structural zeros kept, whatever the profile.
    let mut builder = DefaultSettingsBuilder::default();
    builder
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false);
    if profile == SolverProfile::Tuned || robust {
        builder
            .equilibrate_enable(true)
            .iterative_refinement_enable(robust)
            .tol_gap_abs(tolerance)
            .tol_gap_rel(tolerance)
            .tol_feas(tolerance)
            .max_iter(if robust { max_iter.max(200) } else { max_iter });
    }
    builder.build().map_err(|e| MpcError::Setup(e.to_string()))
}
