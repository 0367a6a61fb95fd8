//! Per-solve data ([`MpcInput`]) and results ([`MpcSolution`], [`MpcStatus`]).

use parry2d_f64::math::{Pose, Vector};
use parry2d_f64::shape::SharedShape;
use serde::{Deserialize, Serialize};

/// What a keep-out keeps the agent away from.
#[derive(Debug, Clone)]
pub enum KeepOutGeometry {
    /// A fixed point (an obstacle centre, a neighbour's current position).
    Point([f64; 2]),
    /// A moving point, one position per step `k = 0..=N` (a neighbour's shared plan).
    Trajectory(Vec<[f64; 2]>),
    /// Any parry shape at a pose; distance is measured to its surface, and inside the shape the
    /// squared distance counts as negative (minus the squared penetration depth), so the
    /// violation keeps growing with depth.
    Shape {
        /// The geometry.
        shape: SharedShape,
        /// Where it is.
        pose: Pose,
    },
    /// A moving parry shape, one pose per step `k = 0..=N` (a moving obstacle of any shape);
    /// at step `k` it is [`Shape`](Self::Shape) at `poses[k]`.
    ShapeTrajectory {
        /// The geometry.
        shape: SharedShape,
        /// Where it is at each step.
        poses: Vec<Pose>,
    },
}

impl KeepOutGeometry {
    /// Moves the geometry by `offset` (every point of it, or the shape's pose).
    pub fn translate(&mut self, offset: [f64; 2]) {
        let shift = |q: &mut [f64; 2]| {
            q[0] += offset[0];
            q[1] += offset[1];
        };
        match self {
            KeepOutGeometry::Point(q) => shift(q),
            KeepOutGeometry::Trajectory(points) => points.iter_mut().for_each(shift),
            KeepOutGeometry::Shape { pose, .. } => {
                pose.translation.x += offset[0];
                pose.translation.y += offset[1];
            }
            KeepOutGeometry::ShapeTrajectory { poses, .. } => {
                for pose in poses {
                    pose.translation.x += offset[0];
                    pose.translation.y += offset[1];
                }
            }
        }
    }

    /// The signed squared distance `f(p)` from `p` at step `k`, and its gradient in `p`.
    /// For points, `f = ‖p − o‖²`; for shapes, `f = sd·|sd|` with `sd` the signed distance.
    pub(crate) fn value_and_gradient(&self, k: usize, p: [f64; 2]) -> (f64, [f64; 2]) {
        let from_point = |o: [f64; 2]| {
            let d = [p[0] - o[0], p[1] - o[1]];
            (d[0] * d[0] + d[1] * d[1], [2.0 * d[0], 2.0 * d[1]])
        };
        match self {
            KeepOutGeometry::Point(o) => from_point(*o),
            KeepOutGeometry::Trajectory(points) => from_point(points[k.min(points.len() - 1)]),
            KeepOutGeometry::Shape { shape, pose } => shape_value_and_gradient(shape, pose, p),
            KeepOutGeometry::ShapeTrajectory { shape, poses } => {
                shape_value_and_gradient(shape, &poses[k.min(poses.len() - 1)], p)
            }
        }
    }

    /// Whether every number of the geometry is finite and at most `max` in magnitude.
    pub(crate) fn is_valid(&self, max: f64) -> bool {
        let ok = |v: f64| v.is_finite() && v.abs() <= max;
        match self {
            KeepOutGeometry::Point(o) => o.iter().all(|v| ok(*v)),
            KeepOutGeometry::Trajectory(points) => points.iter().flatten().all(|v| ok(*v)),
            KeepOutGeometry::Shape { shape, pose } => shape_is_valid(shape, pose, max),
            KeepOutGeometry::ShapeTrajectory { shape, poses } => {
                poses.iter().all(|pose| shape_is_valid(shape, pose, max))
            }
        }
    }
}

/// `f = sd·|sd|` (`sd` the signed distance from `p` to `shape` at `pose`) and its gradient.
fn shape_value_and_gradient(shape: &SharedShape, pose: &Pose, p: [f64; 2]) -> (f64, [f64; 2]) {
    let q = Vector::new(p[0], p[1]);
    let proj = shape.project_point(pose, q, false);
    let delta = [p[0] - proj.point.x, p[1] - proj.point.y];
    let dist = (delta[0] * delta[0] + delta[1] * delta[1]).sqrt();
    // Outward unit normal at the nearest boundary point.
    let sign = if proj.is_inside { -1.0 } else { 1.0 };
    let normal = if dist > 1e-12 {
        [sign * delta[0] / dist, sign * delta[1] / dist]
    } else {
        let c = pose.translation;
        let away = [p[0] - c.x, p[1] - c.y];
        let n = (away[0] * away[0] + away[1] * away[1]).sqrt().max(1e-12);
        [away[0] / n, away[1] / n]
    };
    let sd = sign * dist;
    // Gradient of sd·|sd| is 2|sd|·n; keep it from vanishing on the boundary.
    let g = 2.0 * dist.max(1e-3);
    (sd * dist, [g * normal[0], g * normal[1]])
}

/// Whether the shape's bounding box and pose are finite and at most `max` in magnitude.
fn shape_is_valid(shape: &SharedShape, pose: &Pose, max: f64) -> bool {
    let ok = |v: f64| v.is_finite() && v.abs() <= max;
    let aabb = shape.compute_aabb(pose);
    [aabb.mins.x, aabb.mins.y, aabb.maxs.x, aabb.maxs.y]
        .into_iter()
        .chain([pose.translation.x, pose.translation.y])
        .all(ok)
        && pose.rotation.angle().is_finite()
}

/// One soft keep-out in a solve: a geometry in a keep-out class of the spec.
#[derive(Debug, Clone)]
pub struct KeepOut {
    /// Index into [`MpcSpec::keep_outs`](crate::MpcSpec::keep_outs).
    pub class: usize,
    /// What to keep away from.
    pub geometry: KeepOutGeometry,
}

/// Where sequential convex programming takes its first linearisation from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WarmStart<'a> {
    /// Zero inputs from the initial state.
    Cold,
    /// The previous plan of this solver shifted by one step (receding horizon); cold if none.
    ShiftPrevious,
    /// These inputs (`N × n_inputs`, step by step), projected onto the input constraints.
    Inputs(&'a [f64]),
}

/// The data of one solve.
#[derive(Debug, Clone, Copy)]
pub struct MpcInput<'a> {
    /// `x_0`.
    pub initial_state: &'a [f64],
    /// The tracking target (tracking objective) or the proposed input `u_ref` (shielding).
    pub reference: &'a [f64],
    /// The soft keep-outs of this solve.
    pub keep_outs: &'a [KeepOut],
    /// The first linearisation.
    pub warm_start: WarmStart<'a>,
}

/// The outcome of one convex subproblem when it is not `Solved` (clarabel's statuses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum SubproblemStatus {
    /// Certificate of primal infeasibility (e.g. a hard constraint cannot be met from `x_0`).
    PrimalInfeasible,
    /// Certificate of dual infeasibility.
    DualInfeasible,
    /// Solved to reduced accuracy only.
    AlmostSolved,
    /// Primal infeasible to reduced accuracy.
    AlmostPrimalInfeasible,
    /// Dual infeasible to reduced accuracy.
    AlmostDualInfeasible,
    /// Iteration limit.
    MaxIterations,
    /// Time limit.
    MaxTime,
    /// Numerical error.
    NumericalError,
    /// Lack of progress.
    InsufficientProgress,
    /// Anything else.
    Other,
}

/// Why no optimised plan could be returned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum SolveFailure {
    /// The first convex subproblem failed, also on retry.
    Subproblem(SubproblemStatus),
    /// The solver's plan broke a hard constraint by more than the check tolerance.
    HardConstraintViolation {
        /// The largest violation.
        violation: f64,
    },
}

/// Why sequential convex programming stopped before its tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum ScpStop {
    /// The linearisation limit was reached.
    IterationLimit,
    /// A later subproblem failed; the plan is the last good iterate.
    Subproblem(SubproblemStatus),
    /// Neither the fast path nor clarabel found an optimised plan, but the spec's fallback plan
    /// (braking or zero input) meets every hard constraint: it is returned as a valid plan, not
    /// optimised ([`Mpc`](crate::Mpc) with [`Backend::Auto`](crate::Backend::Auto) only;
    /// counted in [`MpcStats::feasible_fallbacks`](crate::MpcStats::feasible_fallbacks)).
    FallbackPlanFeasible(SolveFailure),
}

/// Which test ended a converged SCP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Convergence {
    /// No input or state moved by more than the SCP tolerance.
    StepBelowTolerance,
    /// The true objective decreased by less than the subproblems resolve (their relative
    /// tolerance).
    ObjectiveStalled,
    /// No keep-out was active and all held: the plan is optimal for every later linearisation.
    KeepOutsInactive,
    /// The fast path's first-order optimality conditions hold to its tolerance.
    Kkt,
}

/// The status of a solve. Only [`Solved`](Self::Solved) and [`NotConverged`](Self::NotConverged)
/// carry an optimised plan; both plans meet every hard constraint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum MpcStatus {
    /// Converged to the SCP tolerance; every hard constraint checked.
    Solved,
    /// A valid plan (hard constraints checked) that is not known to be optimal: a solved
    /// subproblem whose SCP did not converge, or, under [`Backend::Auto`](crate::Backend::Auto)
    /// when both backends failed, the fallback plan where it meets every hard constraint
    /// ([`ScpStop::FallbackPlanFeasible`]).
    NotConverged(ScpStop),
    /// No optimised plan: the plan is the spec's fallback (braking or zero input, within the
    /// input constraints).
    Fallback(SolveFailure),
}

impl MpcStatus {
    /// Whether the plan is an optimised one (not the fallback).
    pub fn has_plan(&self) -> bool {
        !matches!(self, MpcStatus::Fallback(_))
    }

    /// A short name (`"solved"`, `"not_converged"`, `"fallback"`).
    pub fn name(&self) -> &'static str {
        match self {
            MpcStatus::Solved => "solved",
            MpcStatus::NotConverged(_) => "not_converged",
            MpcStatus::Fallback(_) => "fallback",
        }
    }
}

/// A plan and how it was obtained.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcSolution {
    /// How the plan was obtained.
    pub status: MpcStatus,
    /// `u_0 … u_{N−1}`, step by step (`N × n_inputs`).
    pub inputs: Vec<f64>,
    /// `x_0 … x_N`, step by step (`(N + 1) × n_states`), simulated exactly from the inputs.
    pub states: Vec<f64>,
    /// The true (non-convexified) objective of the plan, constants and the `k = 0` slacks included.
    pub objective: f64,
    /// The largest keep-out slack `ξ = margin² − dist²` over the plan (0 when all are met).
    pub max_slack: f64,
    /// Number of convex subproblems solved (SCP linearisations; 0 for the fast path, which solves
    /// the non-convex problem directly).
    pub linearisations: u32,
    /// Total interior-point iterations.
    pub solver_iterations: u32,
    /// Number of subproblems that did not end `Solved` at the first attempt and were retried
    /// with robust settings.
    pub retries: u32,
    /// Number of re-solves with tightened hard bounds (solver round-off broke a bound).
    pub tightenings: u32,
    /// Which test ended SCP, when it converged.
    pub converged_by: Option<Convergence>,
    /// An upper bound on how far `objective` is above the problem's global optimum (the best
    /// any plan meeting the hard constraints can reach), when the solver can give one: the
    /// fast path's Lagrangian bound (see [`FastMpc`](crate::FastMpc)), `None` from clarabel-SCP
    /// and for a fallback plan. Near 0 the plan is certified globally optimal.
    pub optimality_gap: Option<f64>,
    /// The horizon `N`.
    pub horizon: usize,
}

impl MpcSolution {
    /// The horizon `N`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of inputs per step.
    pub fn n_inputs(&self) -> usize {
        self.inputs.len() / self.horizon
    }

    /// Number of states per step.
    pub fn n_states(&self) -> usize {
        self.states.len() / (self.horizon + 1)
    }

    /// `u_k`.
    pub fn input(&self, k: usize) -> &[f64] {
        let nu = self.n_inputs();
        &self.inputs[k * nu..(k + 1) * nu]
    }

    /// `x_k`.
    pub fn state(&self, k: usize) -> &[f64] {
        let nx = self.n_states();
        &self.states[k * nx..(k + 1) * nx]
    }
}
