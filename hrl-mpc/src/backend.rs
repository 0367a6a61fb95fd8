//! One front end over both backends: [`Mpc`], an enum over the [`Backend`] choices.

use serde::{Deserialize, Serialize};

use crate::{
    CheckedSpec, ClarabelMpc, FastMpc, MpcError, MpcInput, MpcSettings, MpcSolution, MpcSolver,
    MpcStats, MpcStatus, ScpStop,
};

/// Which solver an [`Mpc`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The fast path where the spec fits it, falling back to clarabel on any fast-path failure;
    /// clarabel alone otherwise. Where both fail and the spec's fallback plan meets every hard
    /// constraint (e.g. a start at rest inside the world), that plan is returned as a valid,
    /// not optimised one ([`ScpStop::FallbackPlanFeasible`](crate::ScpStop::FallbackPlanFeasible)).
    #[default]
    Auto,
    /// The fast path only (its failures return the spec's fallback plan).
    Fast,
    /// Clarabel with sequential convex programming only.
    Clarabel,
}

/// An MPC solver for one spec, on the chosen [`Backend`]: one variant per backend, so that a
/// solve is a `match`, not a dynamic call.
#[derive(Debug)]
// Inline like the two backends it held before it was an enum (one per controller, built once,
// never moved on the hot path): boxing would only add an indirection per solve.
#[allow(clippy::large_enum_variant)]
pub enum Mpc {
    /// [`Backend::Fast`].
    Fast(FastMpc),
    /// [`Backend::Clarabel`].
    Clarabel(ClarabelMpc),
    /// [`Backend::Auto`].
    Auto(AutoMpc),
}

/// [`Backend::Auto`]: the fast path where the spec fits it, clarabel for every solve the fast
/// path cannot finish (and for every solve of a spec it does not fit).
#[derive(Debug)]
pub struct AutoMpc {
    /// `None` when the spec does not fit the fast path ([`FastMpc::supports`]).
    fast: Option<FastMpc>,
    clarabel: ClarabelMpc,
    /// Solves the fast path could not finish, handed to clarabel.
    handed_over: u64,
    /// Final outcomes at this front end.
    stats: MpcStats,
}

impl AutoMpc {
    /// The fast path where `spec` fits it, and clarabel.
    fn new(spec: CheckedSpec, settings: &MpcSettings) -> Result<Self, MpcError> {
        let fast = match FastMpc::supports(&spec) {
            Ok(()) => Some(FastMpc::with_settings(spec.clone(), settings.fast)?),
            Err(_) => None,
        };
        Ok(Self {
            fast,
            clarabel: ClarabelMpc::with_settings(spec, settings.clarabel)?,
            handed_over: 0,
            stats: MpcStats::default(),
        })
    }

    /// The fast path, then clarabel if it has no plan; where both fail but the fallback plan
    /// meets every hard constraint, that plan as a valid one.
    fn solve(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        let input = self.clarabel.spec().check_input(input)?;
        let mut solution = match &mut self.fast {
            Some(fast) => {
                let fast_solution = fast.solve_checked(&input);
                if fast_solution.status.has_plan() {
                    fast_solution
                } else {
                    self.handed_over += 1;
                    let mut fallback = self.clarabel.solve_checked(&input);
                    fallback.solver_iterations += fast_solution.solver_iterations;
                    fallback
                }
            }
            None => self.clarabel.solve_checked(&input),
        };
        if let MpcStatus::Fallback(failure) = solution.status
            && self
                .clarabel
                .meets_hard_constraints(&solution.inputs, &solution.states)
        {
            // Both backends failed, but the fallback plan keeps every hard constraint: a
            // valid plan, though not an optimised one.
            solution.status = MpcStatus::NotConverged(ScpStop::FallbackPlanFeasible(failure));
            self.stats.feasible_fallbacks += 1;
        }
        self.stats.record(&solution);
        Ok(solution)
    }

    fn reset(&mut self) {
        if let Some(fast) = &mut self.fast {
            fast.reset();
        }
        self.clarabel.reset();
    }
}

impl Mpc {
    /// Builds the solver(s) for `spec`, each backend with its part of `settings`.
    ///
    /// # Errors
    /// Invalid settings, or `Backend::Fast` for a spec the fast path does not support.
    pub fn new(
        spec: CheckedSpec,
        backend: Backend,
        settings: &MpcSettings,
    ) -> Result<Self, MpcError> {
        Ok(match backend {
            Backend::Fast => Mpc::Fast(FastMpc::with_settings(spec, settings.fast)?),
            Backend::Clarabel => {
                Mpc::Clarabel(ClarabelMpc::with_settings(spec, settings.clarabel)?)
            }
            Backend::Auto => Mpc::Auto(AutoMpc::new(spec, settings)?),
        })
    }

    /// The backend asked for.
    pub fn backend(&self) -> Backend {
        match self {
            Mpc::Fast(_) => Backend::Fast,
            Mpc::Clarabel(_) => Backend::Clarabel,
            Mpc::Auto(_) => Backend::Auto,
        }
    }

    /// The spec.
    pub fn spec(&self) -> &CheckedSpec {
        match self {
            Mpc::Fast(fast) => fast.spec(),
            Mpc::Clarabel(clarabel) => clarabel.spec(),
            Mpc::Auto(auto) => auto.clarabel.spec(),
        }
    }

    /// Solves one problem ([`MpcSolver::solve`] of the backend; under `Auto`, see [`AutoMpc`]).
    ///
    /// # Errors
    /// Bad input only.
    pub fn solve(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        match self {
            Mpc::Fast(fast) => fast.solve(input),
            Mpc::Clarabel(clarabel) => clarabel.solve(input),
            Mpc::Auto(auto) => auto.solve(input),
        }
    }

    /// Forgets the previous plans.
    pub fn reset(&mut self) {
        match self {
            Mpc::Fast(fast) => fast.reset(),
            Mpc::Clarabel(clarabel) => clarabel.reset(),
            Mpc::Auto(auto) => auto.reset(),
        }
    }

    /// Counters of the final outcomes of this front end's solves (on one backend, that
    /// backend's own).
    pub fn stats(&self) -> MpcStats {
        match self {
            Mpc::Fast(fast) => fast.stats(),
            Mpc::Clarabel(clarabel) => clarabel.stats(),
            Mpc::Auto(auto) => auto.stats,
        }
    }

    /// The fast path, if in use.
    pub fn fast(&self) -> Option<&FastMpc> {
        match self {
            Mpc::Fast(fast) => Some(fast),
            Mpc::Clarabel(_) => None,
            Mpc::Auto(auto) => auto.fast.as_ref(),
        }
    }

    /// Clarabel, if in use.
    pub fn clarabel(&self) -> Option<&ClarabelMpc> {
        match self {
            Mpc::Fast(_) => None,
            Mpc::Clarabel(clarabel) => Some(clarabel),
            Mpc::Auto(auto) => Some(&auto.clarabel),
        }
    }

    /// Counters of the fast path and of clarabel (each `None` when not in use), and how many
    /// solves the fast path handed to clarabel.
    pub fn backend_stats(&self) -> (Option<MpcStats>, Option<MpcStats>, u64) {
        let handed_over = match self {
            Mpc::Auto(auto) => auto.handed_over,
            _ => 0,
        };
        (
            self.fast().map(FastMpc::stats),
            self.clarabel().map(ClarabelMpc::stats),
            handed_over,
        )
    }
}
