//! [`MpcSolver`], what every backend is: built once from a [`CheckedSpec`] and its settings,
//! then solving one [`MpcInput`] after another; and the [`SolverState`] it carries between
//! solves (the previous plan a warm start shifts, the lifetime counters), kept apart from the
//! structure it builds.

use crate::error::MpcError;
use crate::plan::CheckedSpec;
use crate::problem::{MpcInput, MpcSolution, MpcStatus};
use crate::stats::MpcStats;

/// A solve's data checked against a solver's spec ([`CheckedSpec::check_input`]); it reads as
/// the input it holds.
#[derive(Debug, Clone, Copy)]
pub struct CheckedInput<'a>(pub(crate) MpcInput<'a>);

impl<'a> std::ops::Deref for CheckedInput<'a> {
    type Target = MpcInput<'a>;

    fn deref(&self) -> &MpcInput<'a> {
        &self.0
    }
}

/// What a solver carries from one solve to the next: the last plan's inputs (what
/// [`WarmStart::ShiftPrevious`](crate::WarmStart::ShiftPrevious) shifts; none after a solve
/// without a plan or a reset) and the lifetime counters.
#[derive(Debug, Clone, Default)]
pub struct SolverState {
    previous_inputs: Option<Vec<f64>>,
    stats: MpcStats,
}

impl SolverState {
    /// The last plan's inputs, if the last solve had a plan.
    pub fn previous_inputs(&self) -> Option<&[f64]> {
        self.previous_inputs.as_deref()
    }

    /// Lifetime counters.
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// The counters only a solver's own steps know (restored starts, scaled retries, …).
    pub(crate) fn stats_mut(&mut self) -> &mut MpcStats {
        &mut self.stats
    }

    /// Forgets the previous plan (the counters stay).
    pub fn forget_plan(&mut self) {
        self.previous_inputs = None;
    }

    /// Counts a finished solve and keeps its plan for the next warm start.
    fn finish(&mut self, solution: &MpcSolution) {
        self.stats.record(solution);
        self.previous_inputs = solution.status.has_plan().then(|| solution.inputs.clone());
    }
}

impl MpcStats {
    /// Counts one solve's outcome and work.
    pub(crate) fn record(&mut self, solution: &MpcSolution) {
        self.solves += 1;
        match solution.status {
            MpcStatus::Solved => self.solved += 1,
            MpcStatus::NotConverged(_) => self.not_converged += 1,
            MpcStatus::Fallback(_) => self.fallbacks += 1,
        }
        self.retries += u64::from(solution.retries);
        self.tightenings += u64::from(solution.tightenings);
        self.linearisations += u64::from(solution.linearisations);
        self.solver_iterations += u64::from(solution.solver_iterations);
    }
}

/// The [`MpcSolver`] items every backend writes alike: `Settings = $settings`, built by its
/// `build(spec, settings)`, with its spec, settings and state in the fields `model`,
/// `settings` and `state`.
macro_rules! solver_parts {
    ($settings:ty) => {
        type Settings = $settings;

        fn with_settings(
            spec: crate::plan::CheckedSpec,
            settings: $settings,
        ) -> Result<Self, crate::error::MpcError> {
            Self::build(spec, settings)
        }

        fn spec(&self) -> &crate::plan::CheckedSpec {
            &self.model
        }

        fn settings(&self) -> &$settings {
            &self.settings
        }

        fn state(&self) -> &crate::solver::SolverState {
            &self.state
        }

        fn state_mut(&mut self) -> &mut crate::solver::SolverState {
            &mut self.state
        }
    };
}
pub(crate) use solver_parts;

/// An MPC solver for one spec: build once, solve many times.
///
/// A solver implements how one checked problem is planned ([`plan`](Self::plan)); checking the
/// input, counting the outcome and keeping the plan for the next warm start are this trait's
/// ([`solve`](Self::solve)), the same for every solver. Never panics and never returns NaN: a
/// solve without an acceptable plan returns the spec's fallback plan with a
/// [`MpcStatus::Fallback`] status.
///
/// ```
/// use hrl_mpc::{DoubleIntegratorParams, FastMpc, FastSettings, MpcInput, MpcSolver, Starts,
///               WarmStart};
///
/// let spec = DoubleIntegratorParams::predator().tracking_spec(0, 0)?;
/// let mut mpc = FastMpc::with_settings(spec, FastSettings::with_starts(Starts::Sidesteps))?;
/// let input = MpcInput {
///     initial_state: &[0.0, 0.0, 0.0, 0.0],
///     reference: &[5.0, 0.0],
///     keep_outs: &[],
///     warm_start: WarmStart::ShiftPrevious,
/// };
/// let first = mpc.solve(&input)?;
/// assert!(first.status.has_plan());
/// assert_eq!(mpc.state().previous_inputs(), Some(first.inputs.as_slice()));
/// mpc.reset();
/// assert_eq!((mpc.stats().solves, mpc.state().previous_inputs()), (1, None));
/// # Ok::<(), hrl_mpc::MpcError>(())
/// ```
pub trait MpcSolver: Sized {
    /// The solver's settings (with the [`SharedSettings`](crate::SharedSettings) inside).
    type Settings: Clone + Default + std::fmt::Debug;

    /// Builds the solver for `spec`, checking `settings`.
    ///
    /// # Errors
    /// Invalid settings, or a spec this solver does not support.
    fn with_settings(spec: CheckedSpec, settings: Self::Settings) -> Result<Self, MpcError>;

    /// The spec this solver was built for.
    fn spec(&self) -> &CheckedSpec;

    /// The settings it was built with.
    fn settings(&self) -> &Self::Settings;

    /// What it carries between solves.
    fn state(&self) -> &SolverState;

    /// The same, to update (solvers count their own steps in it).
    fn state_mut(&mut self) -> &mut SolverState;

    /// Plans one checked problem, warm-started from [`state`](Self::state) as the input asks.
    /// The state's counters and previous plan are [`solve_checked`](Self::solve_checked)'s
    /// to update: call that (or [`solve`](Self::solve)), not this.
    fn plan(&mut self, input: &CheckedInput<'_>) -> MpcSolution;

    /// Builds the solver for `spec` with the default settings.
    ///
    /// # Errors
    /// As [`with_settings`](Self::with_settings).
    fn new(spec: CheckedSpec) -> Result<Self, MpcError> {
        Self::with_settings(spec, Self::Settings::default())
    }

    /// Solves one problem.
    ///
    /// # Errors
    /// Bad input only ([`CheckedSpec::check_input`]).
    fn solve(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        let input = self.spec().check_input(input)?;
        Ok(self.solve_checked(&input))
    }

    /// Solves one checked problem: [`plan`](Self::plan), then the outcome counted and the plan
    /// kept for the next warm start.
    fn solve_checked(&mut self, input: &CheckedInput<'_>) -> MpcSolution {
        let solution = self.plan(input);
        self.state_mut().finish(&solution);
        solution
    }

    /// Lifetime counters.
    fn stats(&self) -> MpcStats {
        self.state().stats()
    }

    /// Forgets the previous plan (the next
    /// [`WarmStart::ShiftPrevious`](crate::WarmStart::ShiftPrevious) is cold).
    fn reset(&mut self) {
        self.state_mut().forget_plan();
    }
}
