//! Solver settings, one struct per solver with defaults per field: [`ClarabelSettings`] for
//! [`ClarabelMpc`](crate::ClarabelMpc), [`FastSettings`] for [`FastMpc`](crate::FastMpc), each
//! with the [`SharedSettings`] both read, and [`MpcSettings`] (both of them) for the
//! [`Mpc`](crate::Mpc) front end. Each solver checks its settings once, when it is built.

use serde::{Deserialize, Serialize};

use crate::error::{MpcError, positive};

/// Which clarabel settings each subproblem is solved with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverProfile {
    /// `subproblem_tolerance` for gap and feasibility, iterative refinement off, equilibration
    /// on: measured fastest on the paper's problems (see `docs/mpc.md`).
    #[default]
    Tuned,
    /// clarabel's own defaults (tolerances 1e-8, iterative refinement on), for comparison;
    /// `subproblem_tolerance` and `subproblem_max_iterations` are ignored.
    ClarabelDefault,
}

/// How slack penalties `w·(s)^q` are written as cones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PenaltyEncoding {
    /// Second-order cones for `q ∈ {1, 2, 4, 8, 16}` (a chain `a_1 ≥ s², a_2 ≥ a_1², …`), the
    /// power cone otherwise.
    #[default]
    Auto,
    /// The power cone `(t, 1, s) ∈ K_{1/q}` for every `q > 1` (measured less robust).
    PowerCone,
}

/// Where the fast path ([`FastMpc`](crate::FastMpc)) starts its interior-point iteration from.
///
/// The problem is non-convex (a plan may pass each keep-out on either side), and a local
/// method finds the best side only from a start on that side. Clarabel-SCP has no such
/// setting: it starts from its own linearisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Starts {
    /// One start: the warm start if there is one, else the braking plan (else zero inputs).
    /// Measured: the best known objective (to 1e-3) on 92.6–97.0 % of random cold problems.
    #[default]
    One,
    /// That start and two more, steering the velocity to either side of the direction the
    /// objective pulls in, and where either of them converges to a local optimum of its own
    /// (or fails) a third, steering against the pull (the reverse start); the best plan is
    /// kept. Where the first plan presses one keep-out (a stage inside its margin) only the
    /// sidestep farther from it runs, where it presses none neither. About 1.5–1.8× the time
    /// of `One` on cold problems, the best known on 98.5–99.8 % of random cold problems,
    /// near-contact ones included (seventeen sets of 470–500, fifteen of them at ≥ 99 %;
    /// docs/mpc.md, "Sidestep starts", "Starts restored to the interior", "The reverse start",
    /// "Merging along the line" and "The extra starts by the keep-outs the first plan
    /// presses"). The extra starts are skipped when the first plan is certified within
    /// [`FastSettings::certified_gap`] of the global optimum (6–19 % of those problems); one
    /// is abandoned when it cannot end below the best plan so far, and merged with that plan
    /// when it comes near it or, near its central path, the cost descends along the line to
    /// it. Needs a planar velocity with a braking fallback and a speed
    /// bound, and a tracking objective on the position or a shielding one (the
    /// double-integrator presets have all of it).
    Sidesteps,
}

/// What both solvers read: how hard constraints are kept and checked.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SharedSettings {
    /// State bounds are tightened by this much inside the solver (input bounds are met exactly
    /// by projection instead), so that returned plans meet them despite solver round-off.
    pub hard_backoff: f64,
    /// Tolerance of the final check that a plan meets every hard constraint.
    pub feasibility_check_tolerance: f64,
}

impl Default for SharedSettings {
    fn default() -> Self {
        Self {
            hard_backoff: 1e-4,
            feasibility_check_tolerance: 1e-6,
        }
    }
}

impl SharedSettings {
    fn validate(&self) -> Result<(), MpcError> {
        positive(
            "feasibility check tolerance",
            self.feasibility_check_tolerance,
        )?;
        non_negative("hard_backoff", self.hard_backoff, "a finite number ≥ 0")
    }
}

/// Settings of [`ClarabelMpc`](crate::ClarabelMpc): clarabel second-order cone programs inside
/// sequential convex programming (SCP).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClarabelSettings {
    /// What both solvers read.
    pub shared: SharedSettings,
    /// SCP stops when no input or state moves by more than this between linearisations.
    pub step_tolerance: f64,
    /// Largest number of linearisations (convex subproblems) per solve.
    pub max_linearisations: u32,
    /// Interior-point gap and feasibility tolerance of each subproblem.
    pub subproblem_tolerance: f64,
    /// Largest number of interior-point iterations per subproblem.
    pub subproblem_max_iterations: u32,
    /// Clarabel settings profile.
    pub solver_profile: SolverProfile,
    /// Cone encoding of the slack penalties.
    pub penalty_encoding: PenaltyEncoding,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            shared: SharedSettings::default(),
            step_tolerance: 1e-4,
            max_linearisations: 100,
            subproblem_tolerance: 1e-6,
            subproblem_max_iterations: 100,
            solver_profile: SolverProfile::Tuned,
            penalty_encoding: PenaltyEncoding::Auto,
        }
    }
}

impl ClarabelSettings {
    /// Checks every field ([`ClarabelMpc`](crate::ClarabelMpc) calls it when it is built).
    ///
    /// # Errors
    /// The first field out of range, named.
    pub fn validate(&self) -> Result<(), MpcError> {
        self.shared.validate()?;
        positive("SCP step tolerance", self.step_tolerance)?;
        positive("subproblem tolerance", self.subproblem_tolerance)?;
        at_least_one("max_linearisations", self.max_linearisations)?;
        at_least_one("subproblem_max_iterations", self.subproblem_max_iterations)
    }
}

/// Settings of [`FastMpc`](crate::FastMpc), the condensed interior point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FastSettings {
    /// What both solvers read.
    pub shared: SharedSettings,
    /// Largest number of Newton iterations per interior-point solve (per start).
    pub max_newton_iterations: u32,
    /// Where the interior point starts from.
    pub starts: Starts,
    /// With [`Starts::Sidesteps`], the extra starts are skipped once the best plan's
    /// [`optimality_gap`](crate::MpcSolution::optimality_gap) is at most this fraction of its
    /// objective: no start can then improve it by more. 0 keeps every start.
    pub certified_gap: f64,
}

impl Default for FastSettings {
    fn default() -> Self {
        Self {
            shared: SharedSettings::default(),
            max_newton_iterations: 100,
            starts: Starts::One,
            certified_gap: 1e-4,
        }
    }
}

impl FastSettings {
    /// The default settings with these starts.
    pub fn with_starts(starts: Starts) -> Self {
        Self {
            starts,
            ..Self::default()
        }
    }

    /// Checks every field ([`FastMpc`](crate::FastMpc) calls it when it is built).
    ///
    /// # Errors
    /// The first field out of range, named.
    pub fn validate(&self) -> Result<(), MpcError> {
        self.shared.validate()?;
        non_negative("certified_gap", self.certified_gap, "a finite fraction ≥ 0")?;
        at_least_one("max_newton_iterations", self.max_newton_iterations)
    }
}

/// Settings of the [`Mpc`](crate::Mpc) front end: each backend it builds reads its own.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcSettings {
    /// The fast path's.
    pub fast: FastSettings,
    /// Clarabel's.
    pub clarabel: ClarabelSettings,
}

impl MpcSettings {
    /// The default settings with the fast path's `starts`.
    pub fn with_starts(starts: Starts) -> Self {
        Self {
            fast: FastSettings::with_starts(starts),
            ..Self::default()
        }
    }
}

fn non_negative(name: &str, value: f64, expected: &str) -> Result<(), MpcError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(MpcError::InvalidParameter {
            name: name.into(),
            value,
            expected: expected.into(),
        })
    }
}

fn at_least_one(name: &str, value: u32) -> Result<(), MpcError> {
    if value >= 1 {
        Ok(())
    } else {
        Err(MpcError::InvalidParameter {
            name: name.into(),
            value: f64::from(value),
            expected: "an integer ≥ 1".into(),
        })
    }
}
