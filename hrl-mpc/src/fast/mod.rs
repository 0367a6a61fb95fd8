//! The fast path for small problems: a condensed primal–dual interior-point method on the
//! original (non-convex) problem.
//!
//! The states are eliminated (`x_k = A^k x_0 + S_k U`, `U = (u_0, …, u_{N−1})`), so the unknowns
//! are the `N·n_u` inputs alone (10 for the paper's problem). For a penalty power `q > 1` the
//! optimal slack of a keep-out is `ξ = max(0, margin² − f(p_k))` in closed form, so every soft
//! keep-out becomes the smooth hinge-power penalty `w·(ξ/ε)^q` of the inputs. Hard norm balls
//! `‖v − c‖ ≤ r` and boxes on one stage's state or input are inequality constraints handled by a
//! feasible primal–dual barrier method: exact Hessians, a dense Cholesky of the small Newton
//! matrix with inertia correction (the penalties are non-convex), a backtracking line search on
//! the barrier function, and a monotone barrier-parameter update.
//!
//! Every per-iteration quantity is computed stage-wise in state space and mapped to the inputs
//! once: the states by simulation (`x_{k+1} = A x_k + B u_k`), the direction's states likewise
//! (so a line-search trial is `x + α Δx`, no products with `S_k`), gradients as `Σ S_kᵀ g_k` and
//! the Newton matrix as `Σ S_kᵀ M_k S_k` with one `n_x × n_x` matrix `M_k` per stage that sums
//! every keep-out and state-constraint term of that stage. Everything after construction works
//! in preallocated buffers. Two shapes of the paper's problem get their own loops, chosen at
//! construction and computing the same operations in the same order on fewer entries (so the
//! same iterates): hard constraints that are all balls on two entries ([`PlanarBall`]), and the
//! planar double integrator's sparsity in `A` and `B` ([`DoubleIntegrator`]).
//!
//! It returns the same [`MpcSolution`] as [`ClarabelMpc`](crate::ClarabelMpc) and keeps the same
//! guarantees: plans are re-simulated exactly and checked against every hard constraint; a solve
//! that does not converge, or whose plan fails the check, is a [`MpcStatus::Fallback`] (the
//! [`Mpc`](crate::Mpc) front end then hands it to clarabel). When no start candidate is strictly
//! feasible (an agent at the world's edge moving out: braking still crosses it), the last one is
//! first moved into the hard constraints' interior by Gauss–Newton on their shortfall (convex,
//! so it finds the interior when there is one; [`MpcStats::restored`](crate::MpcStats::restored)), inside the state
//! bounds' back-off or, where that has none, inside the true bounds.
//!
//! With [`Starts::Sidesteps`](crate::Starts::Sidesteps) in its settings a solve runs from
//! its usual start and from two sidestep starts (`starts.rs`) and keeps the plan of least
//! objective. Where the first plan presses one keep-out (a stage inside its margin), only the
//! sidestep start farther from it runs
//! ([`MpcStats::one_sidestep`](crate::MpcStats::one_sidestep)); where it presses none,
//! neither ([`MpcStats::unpressed`](crate::MpcStats::unpressed)). An extra start stops as
//! soon as its iterate is within the merge distance of the best plan so far or, near its
//! central path from the second barrier decrease on, the cost descends along the straight
//! line from its iterate to that plan
//! ([`MpcStats::line_merges`](crate::MpcStats::line_merges)), and is abandoned once, near its
//! central path, its cost less twice its duality gap is above that plan's
//! ([`MpcStats::abandoned`](crate::MpcStats::abandoned)). Where a sidestep converged to a local
//! optimum of its own or failed (the problem has more than one), a third extra start steers
//! the velocity against the pull ([`MpcStats::reverse_starts`](crate::MpcStats::reverse_starts)).
//!
//! Every plan comes with an upper bound on its distance to the global optimum
//! ([`MpcSolution::optimality_gap`]): the hard constraints are convex and the penalties
//! non-negative, so the Lagrangian of the problem without keep-outs, at the interior-point
//! multipliers, bounds every feasible plan's objective from below (`FastMpc::optimality_gap`).
//! It is small when the keep-outs hardly bend the plan; the sidesteps are then skipped
//! ([`FastSettings::certified_gap`](crate::FastSettings::certified_gap)).
#![allow(clippy::needless_range_loop)] // step-indexed maths reads better with indices

mod condense;
mod constraints;
mod cost;
mod double_integrator;
mod gap;
pub(crate) mod interior_point;
mod kernels;
mod multistart;
mod restore;

/// The switch tests use to run the balls' loops at the paper's layout too.
#[cfg(test)]
pub(crate) use constraints::LOOPS_ONLY;

use crate::error::MpcError;
use crate::plan::CheckedSpec;
use crate::settings::{FastSettings, Starts};
use crate::solver::SolverState;
use crate::spec::MpcSpec;
use crate::starts::Sidesteps;
use condense::Condensed;
use constraints::{Constraint, ConstraintSet, PlanarBall};
use cost::CostBuffers;
use double_integrator::DoubleIntegrator;
use kernels::cholesky_solve;

/// Why a spec cannot use the fast path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unsupported(pub String);

/// The problem's sizes. The paper's (`n_x = 4`, `n_u = 2`, `N = 5`, 15 constraints) are passed as
/// a constant into an inlined copy of the iteration, so that its small loops have known trip
/// counts (unrolled, no bounds checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Dims {
    nx: usize,
    nu: usize,
    n: usize,
    nv: usize,
    /// The number of inequality constraints.
    m: usize,
}

/// The planar double integrator with `N = 5` and the predator–prey bounds (input, speed and
/// arena balls at every stage: 15 constraints).
const PAPER_DIMS: Dims = Dims {
    nx: 4,
    nu: 2,
    n: 5,
    nv: 10,
    m: 15,
};

/// Preallocated buffers of one solve.
#[derive(Debug, Clone, Default)]
struct Work {
    x0: Vec<f64>,
    u: Vec<f64>,
    u_try: Vec<f64>,
    du: Vec<f64>,
    /// States of `u`, flat `(N + 1) × n_x`, and of the trial and the direction.
    x: Vec<f64>,
    x_try: Vec<f64>,
    dx: Vec<f64>,
    /// The cost's gradients and Hessians ([`FastMpc::cost`]'s, borrowed apart from the points
    /// it is evaluated at).
    cost: CostBuffers,
    /// Per-stage matrices `M_k` of the Newton matrix, and the input-stage ones `N × n_u × n_u`.
    stage_m: Vec<f64>,
    input_m: Vec<f64>,
    /// Per-stage constraint gradients (state space) weighted by the multipliers, and by `1 / s`
    /// (the barrier's); the multipliers' input part.
    stage_y: Vec<f64>,
    stage_y_barrier: Vec<f64>,
    input_y: Vec<f64>,
    /// `n_x × nv` scratch for `M_k S_k`.
    ms: Vec<f64>,
    kkt: Vec<f64>,
    factor: Vec<f64>,
    rhs: Vec<f64>,
    grad_b: Vec<f64>,
    /// Constraint gradients in the local variable (`x_k` or `u_k`), flat by `span`.
    con_grad: Vec<f64>,
    /// The same at the line search's trial point.
    con_grad_try: Vec<f64>,
    s: Vec<f64>,
    /// `1 / s` at the iterate.
    inv_s: Vec<f64>,
    s_try: Vec<f64>,
    lambda: Vec<f64>,
    dlambda: Vec<f64>,
    backoff: Vec<f64>,
    /// The quadratic cost's Hessian times the direction (the quadratic cost along the line is
    /// then closed-form: no product per trial).
    hdu: Vec<f64>,
    /// The constraint Jacobian `m × nv`, its Gram matrix `m × m` and the least-squares
    /// multipliers, for the initial duals.
    jac: Vec<f64>,
    gram: Vec<f64>,
    multipliers: Vec<f64>,
    /// The last interior-point solve's cost scale γ (its multipliers are those of `γ J`).
    gamma: f64,
}

impl Work {
    /// Zeroed buffers for the sizes `d`, `con_len` local constraint-gradient entries and the
    /// constraints' back-offs.
    fn new(d: Dims, con_len: usize, backoff: Vec<f64>) -> Self {
        let Dims { nx, nu, n, nv, m } = d;
        let stage_len = (n + 1) * nx;
        Self {
            x0: vec![0.0; nx],
            u: vec![0.0; nv],
            u_try: vec![0.0; nv],
            du: vec![0.0; nv],
            x: vec![0.0; stage_len],
            x_try: vec![0.0; stage_len],
            dx: vec![0.0; stage_len],
            cost: CostBuffers {
                grad: vec![0.0; nv],
                stage_grad: vec![0.0; stage_len],
                stage_hess: vec![0.0; (n + 1) * 4],
                stage_hess_neg: vec![0.0; (n + 1) * 4],
                tmp: vec![0.0; nv.max(nx).max(4)],
                grad0: vec![0.0; nv],
                quad_grad: vec![0.0; nv],
            },
            stage_m: vec![0.0; stage_len * nx],
            input_m: vec![0.0; n * nu * nu],
            stage_y: vec![0.0; stage_len],
            stage_y_barrier: vec![0.0; stage_len],
            input_y: vec![0.0; nv],
            ms: vec![0.0; nx * nv],
            kkt: vec![0.0; nv * nv],
            factor: vec![0.0; nv * nv],
            rhs: vec![0.0; nv],
            grad_b: vec![0.0; nv],
            con_grad: vec![0.0; con_len],
            con_grad_try: vec![0.0; con_len],
            s: vec![0.0; m],
            inv_s: vec![0.0; m],
            s_try: vec![0.0; m],
            lambda: vec![0.0; m],
            dlambda: vec![0.0; m],
            backoff,
            hdu: vec![0.0; nv],
            jac: vec![0.0; m * nv],
            gram: vec![0.0; m * m],
            multipliers: vec![0.0; m],
            gamma: 1.0,
        }
    }
}

/// The fast backend for one spec, an [`MpcSolver`](crate::MpcSolver) with [`FastSettings`].
/// Build once, solve many times.
#[derive(Debug, Clone)]
pub struct FastMpc {
    model: CheckedSpec,
    settings: FastSettings,
    nv: usize,
    /// The quadratic cost's gradient at `U = 0` is linear in the data:
    /// `grad0_state · x_0 + grad0_reference · reference` (row-major `nv × n_x`, `nv × n_ref`).
    grad0_state: Vec<f64>,
    grad0_reference: Vec<f64>,
    /// `S_k` row-major, flat `(N + 1) × n_x × nv` (columns `k·n_u..` are zero).
    sens_flat: Vec<f64>,
    /// `A` and `B` row-major.
    a: Vec<f64>,
    /// `A^d B`, d = 0..N−1, row-major `n_x × n_u` each.
    powers_b: Vec<f64>,
    b: Vec<f64>,
    /// Hessian of the quadratic cost (constant), `nv × nv`.
    hess_quad: Vec<f64>,
    /// Its Cholesky factor ([`cholesky_solve`]'s layout), for the optimality-gap bound; `None`
    /// when the quadratic cost is not strictly convex (then no bound is given).
    hess_quad_factor: Option<Vec<f64>>,
    constraints: Vec<Constraint>,
    con_idx: Vec<usize>,
    con_centre: Vec<f64>,
    /// `constraints` as [`PlanarBall`]s, when every one is a ball on two entries.
    planar: Option<Vec<PlanarBall>>,
    /// Whether `planar`'s balls are [`constraints::PAPER_BALLS`] (at the paper's sizes).
    paper_layout: bool,
    /// The dynamics' sparsity, when they are the planar double integrator.
    double_integrator: Option<DoubleIntegrator>,
    work: Work,
    /// The extra starts of [`Starts::Sidesteps`], `None` for [`Starts::One`].
    sidesteps: Option<Sidesteps>,
    state: SolverState,
}

impl FastMpc {
    /// Builds the fast backend ([`MpcSolver::with_settings`](crate::MpcSolver::with_settings)),
    /// or says why `model` does not fit it (then use [`ClarabelMpc`](crate::ClarabelMpc)):
    /// every keep-out power must be ≥ 2 (smooth penalties), and [`Starts::Sidesteps`] needs
    /// what [`Starts`] says.
    pub(super) fn build(model: CheckedSpec, settings: FastSettings) -> Result<Self, MpcError> {
        if let Err(Unsupported(why)) = Self::supports(&model) {
            return Err(MpcError::InvalidSpec(format!(
                "the fast path does not support this spec: {why}"
            )));
        }
        settings.validate()?;
        // On a checked spec: the sidesteps index its matrices by its velocity.
        let sidesteps = match settings.starts {
            Starts::One => None,
            Starts::Sidesteps => Some(Sidesteps::new(&model.spec).map_err(|why| {
                MpcError::InvalidSpec(format!(
                    "starts = sidesteps does not fit this spec: {why} (use starts = one)"
                ))
            })?),
        };
        let (nx, nu, n) = (model.nx, model.nu, model.n);
        let nv = n * nu;
        let Condensed {
            a,
            b,
            powers_b,
            sens_flat,
            hess_quad,
            grad0_state,
            grad0_reference,
        } = Condensed::new(&model);
        let ConstraintSet {
            constraints,
            con_idx,
            con_centre,
        } = ConstraintSet::new(&model.spec.hard, nu, n);
        let planar = PlanarBall::all_of(&constraints, &con_idx, &con_centre, nx, nu);
        let paper_layout = planar.as_ref().is_some_and(|balls| {
            balls.len() == constraints::PAPER_BALL_COUNT
                && (balls.iter().zip(constraints::PAPER_BALLS)).all(|(b, ix)| b.indices == ix)
        });
        let d = Dims {
            nx,
            nu,
            n,
            nv,
            m: constraints.len(),
        };
        // State constraints are tightened by the back-off; input constraints are met exactly by
        // projecting the inputs afterwards.
        let hard_backoff = settings.shared.hard_backoff;
        let backoff = constraints
            .iter()
            .map(|c| if c.on_state { hard_backoff } else { 0.0 })
            .collect();
        let work = Work::new(d, con_idx.len(), backoff);
        let double_integrator = DoubleIntegrator::detect(&a, &b, &powers_b);
        let hess_quad_factor = {
            let mut factor = hess_quad.clone();
            cholesky_solve(&mut factor, nv, &mut vec![0.0; nv]).then_some(factor)
        };
        Ok(Self {
            nv,
            a,
            powers_b,
            b,
            double_integrator,
            grad0_state,
            grad0_reference,
            sens_flat,
            hess_quad,
            hess_quad_factor,
            constraints,
            con_idx,
            con_centre,
            planar,
            paper_layout,
            work,
            sidesteps,
            state: SolverState::default(),
            model,
            settings,
        })
    }

    /// Whether `spec` fits the fast path (smooth penalties: every keep-out power ≥ 2).
    ///
    /// # Errors
    /// The reason it does not.
    pub fn supports(spec: &MpcSpec) -> Result<(), Unsupported> {
        match spec.keep_outs.iter().find(|c| c.penalty.power < 2.0) {
            Some(c) => Err(Unsupported(format!(
                "keep-out '{}' has power {} < 2 (its penalty is not smooth)",
                c.name, c.penalty.power
            ))),
            None => Ok(()),
        }
    }

    fn dims(&self) -> Dims {
        Dims {
            nx: self.model.nx,
            nu: self.model.nu,
            n: self.model.n,
            nv: self.nv,
            m: self.constraints.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        ClarabelMpc, DoubleIntegratorParams, KeepOut, KeepOutGeometry, MpcInput, MpcSolver,
        OBSTACLE_CLASS, SEPARATION_CLASS, WarmStart,
    };

    #[test]
    fn fast_path_matches_clarabel_on_a_keep_out_instance() {
        let spec = DoubleIntegratorParams::predator()
            .tracking_spec(1, 3)
            .unwrap();
        let mut fast = FastMpc::new(spec.clone()).unwrap();
        let mut reference = ClarabelMpc::new(spec).unwrap();
        let keep_outs = [
            KeepOut {
                class: SEPARATION_CLASS,
                geometry: KeepOutGeometry::Point([-4.0, 2.0]),
            },
            KeepOut {
                class: OBSTACLE_CLASS,
                geometry: KeepOutGeometry::Point([0.0, 0.5]),
            },
            KeepOut {
                class: OBSTACLE_CLASS,
                geometry: KeepOutGeometry::Point([4.0, -4.0]),
            },
            KeepOut {
                class: OBSTACLE_CLASS,
                geometry: KeepOutGeometry::Point([-3.0, -5.0]),
            },
        ];
        let input = MpcInput {
            initial_state: &[-5.0, 0.0, 1.0, 0.0],
            reference: &[6.0, 0.0],
            keep_outs: &keep_outs,
            warm_start: WarmStart::Cold,
        };
        let a = fast.solve(&input).unwrap();
        let b = reference.solve(&input).unwrap();
        assert!(a.status.has_plan(), "{:?}", a.status);
        let rel = (a.objective - b.objective).abs() / b.objective.abs().max(1.0);
        assert!(
            rel < 1e-3,
            "fast {} vs clarabel {}",
            a.objective,
            b.objective
        );
    }
}
