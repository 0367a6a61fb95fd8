//! [`MpcStats`], the lifetime counters shared by both backends ([`ClarabelMpc`](crate::ClarabelMpc)
//! and [`FastMpc`](crate::FastMpc)) and the [`Mpc`](crate::Mpc) front end.

/// Lifetime counters of a solver.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MpcStats {
    /// Number of solves.
    pub solves: u64,
    /// Solves that converged.
    pub solved: u64,
    /// Solves that returned a valid plan without converging.
    pub not_converged: u64,
    /// Solves that fell back.
    pub fallbacks: u64,
    /// Subproblems that did not end `Solved` at the first attempt and were retried with robust
    /// settings.
    pub retries: u64,
    /// Subproblems re-solved with tightened hard bounds because the plan broke one by more
    /// than the check tolerance.
    pub tightenings: u64,
    /// Subproblems solved (linearisations).
    pub linearisations: u64,
    /// Interior-point iterations.
    pub solver_iterations: u64,
    /// Fast-path solves whose plan was certified within
    /// [`certified_gap`](crate::FastSettings::certified_gap) of the global optimum before the
    /// extra starts of [`Starts::Sidesteps`](crate::Starts::Sidesteps) (the rest then skipped).
    #[serde(default)]
    pub certified: u64,
    /// Extra starts of [`Starts::Sidesteps`](crate::Starts::Sidesteps) abandoned before their
    /// end: the local optimum each was heading for could not be below the best plan so far.
    #[serde(default)]
    pub abandoned: u64,
    /// Extra starts of [`Starts::Sidesteps`](crate::Starts::Sidesteps) merged with the best plan
    /// so far, before coming within the merge distance of it, because near their central path
    /// the cost descends all along the straight line from their iterate to that plan.
    #[serde(default)]
    pub line_merges: u64,
    /// Fast-path solves that also ran the reverse start of
    /// [`Starts::Sidesteps`](crate::Starts::Sidesteps) (a sidestep had converged to a local
    /// optimum of its own, or failed).
    #[serde(default)]
    pub reverse_starts: u64,
    /// Fast-path solves whose first plan pressed no keep-out (no stage inside a keep-out's
    /// margin), so that the extra starts of [`Starts::Sidesteps`](crate::Starts::Sidesteps)
    /// were skipped: no other start can improve on a stationary point of the problem without
    /// keep-outs (convex).
    #[serde(default)]
    pub unpressed: u64,
    /// Fast-path solves whose first plan pressed one keep-out, so that
    /// [`Starts::Sidesteps`](crate::Starts::Sidesteps) ran only the sidestep start farther from
    /// it (the one that crosses to the keep-out's other side).
    #[serde(default)]
    pub one_sidestep: u64,
    /// Fast-path solves none of whose start candidates was strictly feasible, started from one
    /// restored to the hard constraints' interior (`FastMpc` docs) instead of falling back.
    #[serde(default)]
    pub restored: u64,
    /// `Auto` solves where both backends failed and the fallback plan, which meets every hard
    /// constraint, was returned as a valid plan
    /// ([`ScpStop::FallbackPlanFeasible`](crate::ScpStop::FallbackPlanFeasible); also counted in
    /// `not_converged`).
    #[serde(default)]
    pub feasible_fallbacks: u64,
    /// Clarabel subproblems that failed as written (also on their robust retry) and were
    /// solved again with the problem data scaled (`clarabel_scp/`, issue 23 item 7).
    #[serde(default)]
    pub scaled_retries: u64,
}
