//! One front end over both backends: [`Mpc`] with a [`Backend`] choice.

use serde::{Deserialize, Serialize};

use crate::{
    ClarabelMpc, FastMpc, MpcError, MpcInput, MpcSolution, MpcSpec, MpcStats, MpcStatus, ScpStop,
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

/// An MPC solver for one spec, on the chosen [`Backend`].
#[derive(Debug)]
pub struct Mpc {
    backend: Backend,
    fast: Option<FastMpc>,
    clarabel: Option<ClarabelMpc>,
    /// Solves the fast path could not finish, handed to clarabel (`Auto`).
    handed_over: u64,
    /// Final outcomes at this front end.
    stats: MpcStats,
}

impl Mpc {
    /// Builds the solver(s) for `spec`.
    ///
    /// # Errors
    /// An invalid spec, or `Backend::Fast` for a spec the fast path does not support.
    pub fn new(spec: MpcSpec, backend: Backend) -> Result<Self, MpcError> {
        let fast_ok = FastMpc::supports(&spec).is_ok();
        let fast = match backend {
            Backend::Fast => Some(FastMpc::new(spec.clone())?),
            Backend::Auto if fast_ok => Some(FastMpc::new(spec.clone())?),
            _ => None,
        };
        let clarabel = match backend {
            Backend::Fast => None,
            _ => Some(ClarabelMpc::new(spec)?),
        };
        Ok(Self {
            backend,
            fast,
            clarabel,
            handed_over: 0,
            stats: MpcStats::default(),
        })
    }

    /// The backend asked for.
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The spec.
    pub fn spec(&self) -> &MpcSpec {
        match (&self.fast, &self.clarabel) {
            (Some(f), _) => f.spec(),
            (None, Some(c)) => c.spec(),
            (None, None) => unreachable!("an Mpc always holds a backend"),
        }
    }

    /// Solves one problem (see [`ClarabelMpc::solve`] and [`FastMpc::solve`]).
    ///
    /// # Errors
    /// Bad input only.
    pub fn solve(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        let mut solution = self.solve_on_backends(input)?;
        if self.backend == Backend::Auto
            && let MpcStatus::Fallback(failure) = solution.status
            && let Some(clarabel) = &self.clarabel
            && clarabel.meets_hard_constraints(&solution.inputs, &solution.states)
        {
            // Both backends failed, but the fallback plan keeps every hard constraint: a
            // valid plan, though not an optimised one.
            solution.status = MpcStatus::NotConverged(ScpStop::FallbackPlanFeasible(failure));
            self.stats.feasible_fallbacks += 1;
        }
        self.stats.solves += 1;
        match solution.status {
            MpcStatus::Solved => self.stats.solved += 1,
            MpcStatus::NotConverged(_) => self.stats.not_converged += 1,
            MpcStatus::Fallback(_) => self.stats.fallbacks += 1,
        }
        self.stats.retries += u64::from(solution.retries);
        self.stats.tightenings += u64::from(solution.tightenings);
        self.stats.linearisations += u64::from(solution.linearisations);
        self.stats.solver_iterations += u64::from(solution.solver_iterations);
        Ok(solution)
    }

    fn solve_on_backends(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        if let Some(fast) = &mut self.fast {
            let solution = fast.solve(input)?;
            if solution.status.has_plan() {
                return Ok(solution);
            }
            match &mut self.clarabel {
                Some(clarabel) => {
                    self.handed_over += 1;
                    let mut fallback = clarabel.solve(input)?;
                    fallback.solver_iterations += solution.solver_iterations;
                    Ok(fallback)
                }
                None => Ok(solution),
            }
        } else {
            match &mut self.clarabel {
                Some(clarabel) => clarabel.solve(input),
                None => unreachable!("an Mpc always holds a backend"),
            }
        }
    }

    /// Forgets the previous plans.
    pub fn reset(&mut self) {
        if let Some(f) = &mut self.fast {
            f.reset();
        }
        if let Some(c) = &mut self.clarabel {
            c.reset();
        }
    }

    /// Counters of the final outcomes of this front end's solves.
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// Counters of the fast path and of clarabel (each `None` when not in use), and how many
    /// solves the fast path handed to clarabel.
    pub fn backend_stats(&self) -> (Option<MpcStats>, Option<MpcStats>, u64) {
        (
            self.fast.as_ref().map(FastMpc::stats),
            self.clarabel.as_ref().map(ClarabelMpc::stats),
            self.handed_over,
        )
    }
}
