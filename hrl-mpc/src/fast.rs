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
//! so it finds the interior when there is one; [`MpcStats::restored`]), inside the state
//! bounds' back-off or, where that has none, inside the true bounds.
//!
//! With [`Starts::Sidesteps`](crate::Starts::Sidesteps) in the spec's settings a solve runs from
//! its usual start and from two sidestep starts (`starts.rs`) and keeps the plan of least
//! objective; an extra start stops as soon as its iterate is within the merge distance of the
//! best plan so far.
//!
//! Every plan comes with an upper bound on its distance to the global optimum
//! ([`MpcSolution::optimality_gap`]): the hard constraints are convex and the penalties
//! non-negative, so the Lagrangian of the problem without keep-outs, at the interior-point
//! multipliers, bounds every feasible plan's objective from below (`FastMpc::optimality_gap`).
//! It is small when the keep-outs hardly bend the plan; the sidesteps are then skipped
//! ([`ScpSettings::certified_gap`](crate::ScpSettings::certified_gap)).
#![allow(clippy::needless_range_loop)] // step-indexed maths reads better with indices

use nalgebra::DMatrix;

use crate::MpcStats;
use crate::error::MpcError;
use crate::plan::Model;
use crate::problem::{
    Convergence, KeepOut, KeepOutGeometry, MpcInput, MpcSolution, MpcStatus, SolveFailure,
    SubproblemStatus,
};
use crate::spec::{HardConstraint, MpcSpec, Objective, Starts};
use crate::starts::Sidesteps;

/// How far each `λ_i s_i` may stray from `μ` (IPOPT's value; a tight band of 10 was measured to
/// fail twice as often on the paper's problems).
const KAPPA: f64 = 1e10;

/// The first barrier parameter. The cost gradient is scaled to at most 100, so this keeps the
/// first iterates well inside (measured on the paper's problems: 0.1 took 27 % more Newton
/// iterations and ended 32 of 1000 solves in a fallback, 1–10 none or one; 0.01 and less fail
/// often).
const MU0: f64 = 3.0;

/// Below this barrier parameter the line search starts from the fraction-to-boundary step
/// (`FINAL_FRACTION_TO_BOUNDARY`) instead of α = 1. From the start (every μ) it made iterates
/// hug the boundary in the early, non-convex phase (docs/mpc.md); in the final phase it saves
/// the halvings that the superlinear μ update otherwise costs (tracking: 26.3 → 25.5 mean Newton
/// iterations, quality unchanged; 1e-2 and 1e-6 measured the same).
const FINAL_PHASE_MU: f64 = 1e-4;
/// The fraction of each slack's distance to its bound that the final phase's first trial may
/// take (the line search still checks the true slacks).
const FINAL_FRACTION_TO_BOUNDARY: f64 = 0.99;

/// The duality gap `Σ λ_i s_i / γ`, relative to the objective, at which the interior point may
/// stop (with the dual tolerance met) before every `λ_i s_i` is below the absolute tolerance
/// (clarabel's `tol_gap_rel`). A constraint only just active at the optimum (its multiplier
/// tends to zero with its slack) halves both per Newton step, and the absolute test alone spent
/// ~1.5 of tracking's ~26 iterations on it. On the eight problem files the same number of plans
/// reach the best known; cold plans moved by at most 2.5e-9 (tracking) and 1e-7 (shielding)
/// relative, or 3e-13 absolute on objectives below 1e-10 (docs/mpc.md).
const GAP_TOLERANCE_REL: f64 = 1e-8;

/// Iterations allowed past the scaled dual tolerance towards the stricter one (see
/// `interior_point_in`).
const EXTRA_ITERATIONS: u32 = 10;
/// The most the dual tolerance is tightened for a start deep in a keep-out (see
/// `interior_point_in`): 1e-3 gave 482 of 500 shielding problems within 1e-3 of the best known
/// (465 untightened, 484 unlimited) for 9 % more instructions (unlimited: 15 %).
const DUAL_TIGHTENING_LIMIT: f64 = 1e-3;

/// The slacks (about distance units) a restored start aims for on every hard constraint, in
/// turn, and the most Gauss–Newton steps for each ([`FastMpc::restore_feasibility`]), each
/// with at most `FEASIBILITY_HALVINGS` halvings: an infeasible start costs at most a few hundred slack evaluations
/// (30 steps and 30 halvings made the failed restorations 0.07 M instructions per solve of
/// the sidesteps' 0.64 M on the shielding problems).
const FEASIBILITY_MARGINS: [f64; 3] = [1e-3, 1e-5, 1e-7];
const FEASIBILITY_ITERATIONS: usize = 30;
const FEASIBILITY_HALVINGS: usize = 8;

/// Why a spec cannot use the fast path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unsupported(pub String);

/// What one inequality constraint `c(v) ≤ 0` bounds: `v` is the state `x_k` or the input `u_k`
/// of its stage, and `c` is normalised to about distance units.
#[derive(Debug, Clone, Copy)]
enum Kind {
    /// `(‖v[idx] − centre‖² − r²) / (2r)`; `idx` and `centre` are `span` in the flat index and
    /// centre arrays.
    Ball {
        radius: f64,
        /// `1 / r` (divisions are slow, and this is the hot loop).
        inv_radius: f64,
    },
    /// `sign · (v[idx] − bound)`, one index.
    Linear { sign: f64, bound: f64 },
}

impl Kind {
    fn ball(radius: f64) -> Self {
        Kind::Ball {
            radius,
            inv_radius: 1.0 / radius,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Constraint {
    /// `k`: `x_k` (`1..=N`) for state constraints, `u_k` (`0..N`) for input constraints.
    stage: usize,
    on_state: bool,
    kind: Kind,
    /// Range in `FastMpc::con_idx` / `con_centre` and in `Work::con_grad`.
    span: (usize, usize),
}

/// A hard constraint of the common shape, a norm ball on two entries of one stage's state or
/// input (the paper's speed, arena and input bounds), with every index its hot loops need
/// precomputed: [`FastMpc::planar`] holds one per constraint when all have this shape, and the
/// loops over constraints then read them instead of the general spans (the same arithmetic in
/// the same order, so the same iterates; fewer instructions).
#[derive(Debug, Clone, Copy)]
struct PlanarBall {
    on_state: bool,
    /// The two entries in the flat stage arrays: `x` (`(N + 1) × n_x`) for a state constraint,
    /// `u` (`N × n_u`) for an input constraint.
    at: [usize; 2],
    /// Entries `(0, 0)`, `(0, 1)`, `(1, 0)`, `(1, 1)` of its block in the flat per-stage
    /// matrices (`Work::stage_m` or `Work::input_m`).
    block_at: [usize; 4],
    centre: [f64; 2],
    inv_radius: f64,
    /// `r²` and `1 / (2r)`, the factors of `c` (the same products as the general loop's).
    radius_sq: f64,
    half_inv_radius: f64,
}

/// The sparsity of the planar double integrator (`x = (p, v)`): `A = [[I, T], [0, I]]` and
/// `B = [[P], [Q]]` with `T`, `P`, `Q` diagonal, so that every `A^d B = [[P_d], [Q]]` is
/// diagonal in its blocks too. With it the Newton matrix's stage recursion multiplies by the
/// non-zero entries alone: each sum is the dense one's without its exactly-zero terms (and a
/// product with an exact one is the factor itself), so the result is the same to the bit.
#[derive(Debug, Clone)]
struct DoubleIntegrator {
    /// `T`'s diagonal (`A[0][2]`, `A[1][3]`).
    t: [f64; 2],
    /// `B`'s non-zero entries: `B[0][0]`, `B[1][1]` (`P`) and `B[2][0]`, `B[3][1]` (`Q`).
    b: [f64; 4],
    /// The same four entries of `A^d B`, `d = 0..N−1`.
    powers_b: Vec<[f64; 4]>,
}

impl DoubleIntegrator {
    /// `Some` when `a` (row-major 4 × 4), `b` (4 × 2) and `powers_b` (`A^d B`, each 4 × 2) have
    /// exactly this sparsity, with ones on `A`'s diagonal.
    fn detect(a: &[f64], b: &[f64], powers_b: &[f64]) -> Option<Self> {
        let a_pattern = |r: usize, c: usize| r == c || (r < 2 && c == r + 2);
        let b_pattern = |r: usize, c: usize| r % 2 == c;
        let ok = a.len() == 16
            && b.len() == 8
            && (0..16).all(|i| {
                let (r, c) = (i / 4, i % 4);
                if r == c {
                    a[i] == 1.0
                } else {
                    a_pattern(r, c) || a[i] == 0.0
                }
            })
            && powers_b
                .chunks_exact(8)
                .chain(std::iter::once(b))
                .all(|m| (0..8).all(|i| b_pattern(i / 2, i % 2) || m[i] == 0.0));
        let entries = |m: &[f64]| [m[0], m[3], m[4], m[7]];
        ok.then(|| Self {
            t: [a[2], a[7]],
            b: entries(b),
            powers_b: powers_b.chunks_exact(8).map(entries).collect(),
        })
    }

    /// [`simulate_into`] on the non-zero entries (the same result).
    #[inline(always)]
    fn simulate(&self, u: &[f64], x: &mut [f64]) {
        let ([t0, t1], [b00, b11, b20, b31]) = (self.t, self.b);
        let (first, rest) = x.split_at_mut(4);
        let mut xk = [first[0], first[1], first[2], first[3]];
        for (uk, next) in u.chunks_exact(2).zip(rest.chunks_exact_mut(4)) {
            xk = [
                (xk[0] + t0 * xk[2]) + b00 * uk[0],
                (xk[1] + t1 * xk[3]) + b11 * uk[1],
                xk[2] + b20 * uk[0],
                xk[3] + b31 * uk[1],
            ];
            next.copy_from_slice(&xk);
        }
    }

    /// [`FastMpc::map_stages_fixed`] on the non-zero entries (the same result): the adjoint
    /// `λ_k = g_k + Aᵀ λ_{k+1}`, `out_{k−1} += Bᵀ λ_k`.
    #[inline(always)]
    fn map_stages(&self, n: usize, g: &[f64], out: &mut [f64]) {
        let ([t0, t1], [b00, b11, b20, b31]) = (self.t, self.b);
        let (g, out) = (&g[..(n + 1) * 4], &mut out[..2 * n]);
        let mut adjoint = [0.0_f64; 4];
        for k in (1..=n).rev() {
            let gk = &g[k * 4..(k + 1) * 4];
            adjoint = [
                gk[0] + adjoint[0],
                gk[1] + adjoint[1],
                gk[2] + (t0 * adjoint[0] + adjoint[2]),
                gk[3] + (t1 * adjoint[1] + adjoint[3]),
            ];
            let o = &mut out[(k - 1) * 2..k * 2];
            o[0] += b00 * adjoint[0] + b20 * adjoint[2];
            o[1] += b11 * adjoint[1] + b31 * adjoint[3];
        }
    }
}

/// One keep-out class's penalty `weight · (ξ / scale)^power` on `ξ = margin² − f`.
#[derive(Debug, Clone, Copy)]
struct Penalty {
    weight: f64,
    scale: f64,
    power: f64,
    margin2: f64,
}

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
    /// Gradient of the cost in `U`.
    grad: Vec<f64>,
    /// Per-stage state-space gradient of the penalties, `(N + 1) × n_x`.
    stage_grad: Vec<f64>,
    /// Per-stage Hessians of the penalties in the position `(p_x, p_y)`, the only states they
    /// depend on: `(N + 1) × 4` (row-major 2 × 2 blocks), their convex part (`γ` not applied)
    /// and their negative curvature.
    stage_hess: Vec<f64>,
    stage_hess_neg: Vec<f64>,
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
    tmp: Vec<f64>,
    /// Gradient of the quadratic cost at `U = 0`.
    grad0: Vec<f64>,
    /// Gradient of the quadratic cost at the iterate, and its Hessian times the direction (the
    /// quadratic cost along the line is then closed-form: no product per trial).
    quad_grad: Vec<f64>,
    hdu: Vec<f64>,
    /// The constraint Jacobian `m × nv`, its Gram matrix `m × m` and the least-squares
    /// multipliers, for the initial duals.
    jac: Vec<f64>,
    gram: Vec<f64>,
    multipliers: Vec<f64>,
    /// The last interior-point solve's cost scale γ (its multipliers are those of `γ J`).
    gamma: f64,
}

/// The fast backend for one spec. Build once, solve many times.
#[derive(Debug, Clone)]
pub struct FastMpc {
    model: Model,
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
    /// The dynamics' sparsity, when they are the planar double integrator.
    double_integrator: Option<DoubleIntegrator>,
    work: Work,
    previous_inputs: Option<Vec<f64>>,
    /// The extra starts of [`Starts::Sidesteps`], `None` for [`Starts::One`].
    sidesteps: Option<Sidesteps>,
    stats: MpcStats,
    max_iterations: u32,
}

/// `out[i] = Σ_j m[i·cols + j] v[j]` (row-major `rows × cols`).
#[inline(always)]
fn mat_vec(m: &[f64], rows: usize, v: &[f64], out: &mut [f64]) {
    let cols = v.len();
    for i in 0..rows {
        out[i] = m[i * cols..(i + 1) * cols]
            .iter()
            .zip(v)
            .map(|(a, b)| a * b)
            .sum();
    }
}

#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[inline(always)]
fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

/// `Σ ln s_i` with one logarithm per ~10 terms: products are taken while they stay within
/// `1e±150` (each factor within `1e±100` goes into the product, others are logged alone).
#[inline(always)]
fn log_sum(s: &[f64]) -> f64 {
    let (mut acc, mut prod) = (0.0, 1.0_f64);
    for &v in s {
        if (1e-100..=1e100).contains(&v) {
            prod *= v;
            if !(1e-150..=1e150).contains(&prod) {
                acc += prod.ln();
                prod = 1.0;
            }
        } else {
            acc += v.ln();
        }
    }
    acc + prod.ln()
}

/// `t^p` for the penalty powers, exact and cheap for the common small integers.
fn pow_small(t: f64, p: f64) -> f64 {
    if p == 0.0 {
        1.0
    } else if p == 1.0 {
        t
    } else if p == 2.0 {
        t * t
    } else {
        t.powf(p)
    }
}

/// Solves `K x = b` in place (`b` becomes `x`) by a Cholesky factorisation of `K` (overwritten:
/// the factor's lower triangle, with the inverses of its diagonal on the diagonal); `false` if
/// `K` is not numerically positive definite.
#[inline(always)]
fn cholesky_solve(k: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    for j in 0..n {
        let (row_j, rest) = k[j * n..].split_at_mut(n);
        let d0 = row_j[j];
        let d = d0 - dot(&row_j[..j], &row_j[..j]);
        if d.is_nan() || d <= 1e-14 * d0.abs().max(1e-300) || !d.is_finite() {
            return false;
        }
        let inv = 1.0 / d.sqrt();
        row_j[j] = inv;
        for row_i in rest.chunks_exact_mut(n) {
            let v = row_i[j] - dot(&row_i[..j], &row_j[..j]);
            row_i[j] = v * inv;
        }
    }
    cholesky_substitute(k, n, b);
    true
}

/// `b ← K⁻¹ b` from the factor [`cholesky_solve`] leaves in `k` (the lower triangle, the
/// inverses of the diagonal on the diagonal): the forward and the back substitution.
#[inline(always)]
fn cholesky_substitute(k: &[f64], n: usize, b: &mut [f64]) {
    // The forward sums written out (from `−0.0`, as `dot`'s): with `n` a constant this
    // measured 2 % faster than `dot` on sub-slices.
    for i in 0..n {
        let mut acc = -0.0;
        for q in 0..i {
            acc += k[i * n + q] * b[q];
        }
        b[i] = (b[i] - acc) * k[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for p in i + 1..n {
            v -= k[p * n + i] * b[p];
        }
        b[i] = v * k[i * n + i];
    }
}

/// [`cholesky_solve`] for a compile-time size: the same operations in the same order (each
/// sum from `−0.0`, as `dot`'s), the factorisation in loops of known trip counts on a slice of
/// known length (the substitutions are shared: unrolled, they were no faster).
#[inline(always)]
fn cholesky_solve_fixed<const N: usize>(k: &mut [f64], b: &mut [f64]) -> bool {
    let (k, b) = (&mut k[..N * N], &mut b[..N]);
    // One column at a time with its index a literal, so that every inner loop has a constant
    // trip count (unrolled).
    macro_rules! column {
        ($($j:literal)*) => {$(
            if $j < N && !cholesky_column::<N>(k, $j) {
                return false;
            }
        )*};
    }
    column!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
    for j in 16..N {
        if !cholesky_column::<N>(k, j) {
            return false;
        }
    }
    cholesky_substitute(k, N, b);
    true
}

/// Column `j` of [`cholesky_solve_fixed`]'s factorisation.
#[inline(always)]
fn cholesky_column<const N: usize>(k: &mut [f64], j: usize) -> bool {
    let d0 = k[j * N + j];
    let mut sq = -0.0;
    for q in 0..j {
        sq += k[j * N + q] * k[j * N + q];
    }
    let d = d0 - sq;
    // `cholesky_solve`'s test (NaN, too small or infinite fails) as one condition.
    if !(d > 1e-14 * d0.abs().max(1e-300) && d < f64::INFINITY) {
        return false;
    }
    let inv = 1.0 / d.sqrt();
    k[j * N + j] = inv;
    for i in j + 1..N {
        let mut acc = -0.0;
        for q in 0..j {
            acc += k[i * N + q] * k[j * N + q];
        }
        k[i * N + j] = (k[i * N + j] - acc) * inv;
    }
    true
}

fn to_flat(m: &DMatrix<f64>) -> Vec<f64> {
    // Row-major flattening (symmetric matrices are the same either way).
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

/// `x_{k+1} = A x_k + B u_k` for `k = 0..N−1`, `x` flat with `x_0` already set.
#[inline(always)]
fn simulate_into(a: &[f64], b: &[f64], nx: usize, nu: usize, u: &[f64], x: &mut [f64]) {
    for (k, uk) in u.chunks_exact(nu).enumerate() {
        let (done, next) = x.split_at_mut((k + 1) * nx);
        let xk = &done[k * nx..];
        for (i, out) in next[..nx].iter_mut().enumerate() {
            *out = dot(&a[i * nx..(i + 1) * nx], xk) + dot(&b[i * nu..(i + 1) * nu], uk);
        }
    }
}

/// One interior-point solve's outcome ([`FastMpc::attempt`]).
struct Attempt {
    status: MpcStatus,
    inputs: Vec<f64>,
    states: Vec<f64>,
    /// Infinite without a plan.
    objective: f64,
    max_slack: f64,
    iterations: u32,
    /// [`FastMpc::optimality_gap`] of the plan; infinite without one or without a bound.
    gap: f64,
    /// Whether its start was restored to the hard constraints' interior.
    restored: bool,
}

impl FastMpc {
    /// Builds the fast backend, or says why `spec` does not fit it (then use
    /// [`ClarabelMpc`](crate::ClarabelMpc)): every keep-out power must be ≥ 2 (smooth penalties).
    ///
    /// # Errors
    /// An invalid spec; [`MpcError::InvalidSpec`] with the reason for an unsupported one.
    pub fn new(spec: MpcSpec) -> Result<Self, MpcError> {
        if let Err(Unsupported(why)) = Self::supports(&spec) {
            return Err(MpcError::InvalidSpec(format!(
                "the fast path does not support this spec: {why}"
            )));
        }
        let model = Model::new(spec)?;
        // After the spec's validation: the sidesteps index its matrices by its velocity.
        let sidesteps = match model.spec.settings.starts {
            Starts::One => None,
            Starts::Sidesteps => Some(Sidesteps::new(&model.spec).map_err(|why| {
                MpcError::InvalidSpec(format!(
                    "starts = sidesteps does not fit this spec: {why} (use starts = one)"
                ))
            })?),
        };
        let (nx, nu, n) = (model.nx, model.nu, model.n);
        let nv = n * nu;
        let a = model.spec.dynamics.state_matrix().clone();
        let b = model.spec.dynamics.input_matrix().clone();
        let mut powers = vec![DMatrix::identity(nx, nx)];
        for k in 1..=n {
            let next = &a * &powers[k - 1];
            powers.push(next);
        }
        let mut sens = vec![DMatrix::zeros(nx, nv)];
        for k in 1..=n {
            // S_k = A S_{k−1} + B E_{k−1}.
            let mut s = &a * &sens[k - 1];
            for i in 0..nx {
                for j in 0..nu {
                    s[(i, (k - 1) * nu + j)] += b[(i, j)];
                }
            }
            sens.push(s);
        }
        let mut hess_quad = DMatrix::zeros(nv, nv);
        // grad0 = Σ_k 2 S_kᵀ Cᵀ W_k (C A^k x_0 − τ) (tracking), −2 W_0 u_ref in the first input
        // (shielding).
        let n_ref = model.spec.objective.reference_len(nu);
        let mut grad0_state = DMatrix::zeros(nv, nx);
        let mut grad0_reference = DMatrix::zeros(nv, n_ref);
        let add_input_block = |h: &mut DMatrix<f64>, k: usize, w: &DMatrix<f64>| {
            let mut blk = h.view_mut((k * nu, k * nu), (nu, nu));
            blk += 2.0 * w;
        };
        match &model.spec.objective {
            Objective::Tracking {
                output,
                output_weight,
                input_weight,
                terminal_weight,
            } => {
                for k in 0..n {
                    add_input_block(&mut hess_quad, k, input_weight);
                }
                let mut add_stage = |k: usize, weight: &DMatrix<f64>| {
                    let weighted = 2.0 * sens[k].transpose() * output.transpose() * weight;
                    hess_quad += &weighted * output * &sens[k];
                    grad0_state += &weighted * output * &powers[k];
                    grad0_reference -= weighted;
                };
                for k in 1..n {
                    add_stage(k, output_weight);
                }
                if let Some(t) = terminal_weight {
                    add_stage(n, t);
                }
            }
            Objective::Shielding {
                first_input_weight,
                input_weight,
            } => {
                add_input_block(&mut hess_quad, 0, first_input_weight);
                grad0_reference
                    .view_mut((0, 0), (nu, nu))
                    .copy_from(&(-2.0 * first_input_weight));
                for k in 1..n {
                    add_input_block(&mut hess_quad, k, input_weight);
                }
            }
        }
        let mut constraints = Vec::new();
        let (mut con_idx, mut con_centre) = (Vec::new(), Vec::new());
        let mut push = |stage: usize, on_state: bool, kind: Kind, idx: &[usize], centre: &[f64]| {
            let start = con_idx.len();
            con_idx.extend_from_slice(idx);
            con_centre.extend_from_slice(centre);
            constraints.push(Constraint {
                stage,
                on_state,
                kind,
                span: (start, con_idx.len()),
            });
        };
        for h in &model.spec.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    let idx: Vec<usize> = (0..nu).collect();
                    for k in 0..n {
                        push(k, false, Kind::ball(*max), &idx, &vec![0.0; nu]);
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for k in 1..=n {
                        push(k, true, Kind::ball(*radius), indices, center);
                    }
                }
                HardConstraint::InputBox { lower, upper } => {
                    for k in 0..n {
                        for (i, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                            for (finite, sign, bound) in
                                [(hi.is_finite(), 1.0, *hi), (lo.is_finite(), -1.0, *lo)]
                            {
                                if finite {
                                    push(k, false, Kind::Linear { sign, bound }, &[i], &[0.0]);
                                }
                            }
                        }
                    }
                }
                HardConstraint::StateBox { lower, upper } => {
                    for k in 1..=n {
                        for (i, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                            for (finite, sign, bound) in
                                [(hi.is_finite(), 1.0, *hi), (lo.is_finite(), -1.0, *lo)]
                            {
                                if finite {
                                    push(k, true, Kind::Linear { sign, bound }, &[i], &[0.0]);
                                }
                            }
                        }
                    }
                }
            }
        }
        let planar = constraints
            .iter()
            .map(|con| match con.kind {
                Kind::Ball { radius, inv_radius } if con.span.1 - con.span.0 == 2 => {
                    let (lo, dim) = (con.span.0, if con.on_state { nx } else { nu });
                    let idx = [con_idx[lo], con_idx[lo + 1]];
                    let block = con.stage * dim * dim;
                    Some(PlanarBall {
                        on_state: con.on_state,
                        at: idx.map(|i| con.stage * dim + i),
                        block_at: [
                            block + idx[0] * dim + idx[0],
                            block + idx[0] * dim + idx[1],
                            block + idx[1] * dim + idx[0],
                            block + idx[1] * dim + idx[1],
                        ],
                        centre: [con_centre[lo], con_centre[lo + 1]],
                        inv_radius,
                        radius_sq: radius * radius,
                        half_inv_radius: 0.5 * inv_radius,
                    })
                }
                _ => None,
            })
            .collect::<Option<Vec<_>>>();
        let m = constraints.len();
        let hard_backoff = model.spec.settings.hard_backoff;
        let sens_flat = sens.iter().flat_map(to_flat).collect();
        let stage_len = (n + 1) * nx;
        let work = Work {
            x0: vec![0.0; nx],
            u: vec![0.0; nv],
            u_try: vec![0.0; nv],
            du: vec![0.0; nv],
            x: vec![0.0; stage_len],
            x_try: vec![0.0; stage_len],
            dx: vec![0.0; stage_len],
            grad: vec![0.0; nv],
            stage_grad: vec![0.0; stage_len],
            stage_hess: vec![0.0; (n + 1) * 4],
            stage_hess_neg: vec![0.0; (n + 1) * 4],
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
            con_grad: vec![0.0; con_idx.len()],
            con_grad_try: vec![0.0; con_idx.len()],
            s: vec![0.0; m],
            inv_s: vec![0.0; m],
            s_try: vec![0.0; m],
            lambda: vec![0.0; m],
            dlambda: vec![0.0; m],
            // State constraints are tightened by the back-off; input constraints are met exactly
            // by projecting the inputs afterwards.
            backoff: constraints
                .iter()
                .map(|c| if c.on_state { hard_backoff } else { 0.0 })
                .collect(),
            tmp: vec![0.0; nv.max(nx).max(4)],
            grad0: vec![0.0; nv],
            quad_grad: vec![0.0; nv],
            hdu: vec![0.0; nv],
            jac: vec![0.0; m * nv],
            gram: vec![0.0; m * m],
            multipliers: vec![0.0; m],
            gamma: 1.0,
        };
        let max_iterations = model.spec.settings.solver_max_iterations.max(50);
        let (a, b, powers_b) = (
            to_flat(&a),
            to_flat(&b),
            powers[..n]
                .iter()
                .flat_map(|p| to_flat(&(p * &b)))
                .collect::<Vec<_>>(),
        );
        let double_integrator = DoubleIntegrator::detect(&a, &b, &powers_b);
        let hess_quad = to_flat(&hess_quad);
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
            grad0_state: to_flat(&grad0_state),
            grad0_reference: to_flat(&grad0_reference),
            sens_flat,
            hess_quad,
            hess_quad_factor,
            constraints,
            con_idx,
            con_centre,
            planar,
            work,
            previous_inputs: None,
            sidesteps,
            stats: MpcStats::default(),
            max_iterations,
            model,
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

    /// The spec this solver was built for.
    pub fn spec(&self) -> &MpcSpec {
        &self.model.spec
    }

    /// Lifetime counters (`solver_iterations` counts Newton iterations).
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// Forgets the previous plan.
    pub fn reset(&mut self) {
        self.previous_inputs = None;
    }

    /// The initial state and the cost gradient at zero for this solve.
    fn prepare(&mut self, input: &MpcInput<'_>) {
        let nv = self.nv;
        let w = &mut self.work;
        w.x0.copy_from_slice(input.initial_state);
        mat_vec(&self.grad0_state, nv, input.initial_state, &mut w.grad0);
        mat_vec(&self.grad0_reference, nv, input.reference, &mut w.tmp[..nv]);
        for (g, r) in w.grad0.iter_mut().zip(&w.tmp) {
            *g += r;
        }
    }

    /// `x` from `w.x0` and `u`.
    #[inline(always)]
    fn simulate(&self, d: Dims, u: &[f64], x: &mut [f64], x0: &[f64]) {
        x[..d.nx].copy_from_slice(x0);
        self.simulate_from(d, u, x);
    }

    /// `x_{k+1} = A x_k + B u_k` for `k = 0..N−1`, `x` flat with `x_0` already set.
    #[inline(always)]
    fn simulate_from(&self, d: Dims, u: &[f64], x: &mut [f64]) {
        if let Some(di) = &self.double_integrator {
            di.simulate(&u[..d.nv], &mut x[..(d.n + 1) * 4]);
        } else {
            simulate_into(&self.a, &self.b, d.nx, d.nu, u, x);
        }
    }

    /// `out[..k·n_u] += S_kᵀ g` for every stage `k` (`g` flat `(N + 1) × n_x`).
    #[inline(always)]
    fn map_stages(&self, d: Dims, g: &[f64], out: &mut [f64]) {
        if let Some(di) = &self.double_integrator {
            return di.map_stages(d.n, g, out);
        }
        if d == PAPER_DIMS {
            return self.map_stages_fixed::<4, 2>(d.n, g, out);
        }
        let (nx, nu, nv) = (d.nx, d.nu, d.nv);
        for k in 1..=d.n {
            let cols = k * nu;
            let sk = &self.sens_flat[k * nx * nv..(k + 1) * nx * nv];
            for (r, &gr) in g[k * nx..(k + 1) * nx].iter().enumerate() {
                if gr != 0.0 {
                    for (o, s) in out[..cols].iter_mut().zip(&sk[r * nv..r * nv + cols]) {
                        *o += s * gr;
                    }
                }
            }
        }
    }

    /// [`Self::map_stages`] for compile-time sizes, by the adjoint recursion
    /// `λ_N = g_N`, `λ_k = g_k + Aᵀ λ_{k+1}`, `out_j += Bᵀ λ_{j+1}` (fixed-size loops).
    #[inline(always)]
    fn map_stages_fixed<const NX: usize, const NU: usize>(
        &self,
        n: usize,
        g: &[f64],
        out: &mut [f64],
    ) {
        let a = &self.a[..NX * NX];
        let b = &self.b[..NX * NU];
        let mut adjoint = [0.0_f64; NX];
        for k in (1..=n).rev() {
            let gk = &g[k * NX..(k + 1) * NX];
            let mut next = [0.0_f64; NX];
            for (c, v) in next.iter_mut().enumerate() {
                *v = gk[c] + (0..NX).map(|r| a[r * NX + c] * adjoint[r]).sum::<f64>();
            }
            adjoint = next;
            for (c, o) in out[(k - 1) * NU..k * NU].iter_mut().enumerate() {
                *o += (0..NX).map(|r| b[r * NU + c] * adjoint[r]).sum::<f64>();
            }
        }
    }

    /// The constraints the general loops handle: none when [`Self::planar`] holds them all.
    #[inline(always)]
    fn general_constraints(&self) -> &[Constraint] {
        if self.planar.is_some() {
            &[]
        } else {
            &self.constraints
        }
    }

    /// [`Self::planar`]'s balls (all `d.m` constraints), or none.
    #[inline(always)]
    fn planar_balls(&self, d: Dims) -> &[PlanarBall] {
        match &self.planar {
            Some(balls) => &balls[..d.m],
            None => &[],
        }
    }

    /// The local variable of constraint `con`: `x_k` or `u_k`.
    #[inline(always)]
    fn local<'a>(&self, d: Dims, con: &Constraint, x: &'a [f64], u: &'a [f64]) -> &'a [f64] {
        let (nx, nu) = (d.nx, d.nu);
        if con.on_state {
            &x[con.stage * nx..(con.stage + 1) * nx]
        } else {
            &u[con.stage * nu..(con.stage + 1) * nu]
        }
    }

    /// Slacks `s = −c − backoff` at `(u, x)`; with `grad`, also the local constraint gradients.
    #[inline(always)]
    fn slacks(
        &self,
        d: Dims,
        u: &[f64],
        x: &[f64],
        backoff: &[f64],
        s: &mut [f64],
        mut grad: Option<&mut [f64]>,
    ) {
        if let Some(balls) = &self.planar {
            let (balls, s, backoff) = (&balls[..d.m], &mut s[..d.m], &backoff[..d.m]);
            // The offsets from the centre and the slack (`c` as in the general loop below).
            let slack = |ball: &PlanarBall, b: f64| {
                let v = if ball.on_state { x } else { u };
                let d0 = v[ball.at[0]] - ball.centre[0];
                let d1 = v[ball.at[1]] - ball.centre[1];
                let c = (d0 * d0 + d1 * d1 - ball.radius_sq) * ball.half_inv_radius;
                (d0, d1, -(c + b))
            };
            match grad {
                Some(g) => {
                    let g = &mut g[..2 * d.m];
                    for (((ball, s), b), g) in
                        balls.iter().zip(s).zip(backoff).zip(g.chunks_exact_mut(2))
                    {
                        let (d0, d1, slack) = slack(ball, *b);
                        g[0] = d0 * ball.inv_radius;
                        g[1] = d1 * ball.inv_radius;
                        *s = slack;
                    }
                }
                None => {
                    for ((ball, s), b) in balls.iter().zip(s).zip(backoff) {
                        *s = slack(ball, *b).2;
                    }
                }
            }
            return;
        }
        for (i, con) in self.constraints.iter().enumerate() {
            let v = self.local(d, con, x, u);
            let (lo, hi) = con.span;
            let c = match con.kind {
                Kind::Ball { radius, inv_radius } => {
                    let mut sq = 0.0;
                    for j in lo..hi {
                        let d = v[self.con_idx[j]] - self.con_centre[j];
                        sq += d * d;
                        if let Some(g) = grad.as_deref_mut() {
                            g[j] = d * inv_radius;
                        }
                    }
                    (sq - radius * radius) * (0.5 * inv_radius)
                }
                Kind::Linear { sign, bound } => {
                    if let Some(g) = grad.as_deref_mut() {
                        g[lo] = sign;
                    }
                    sign * (v[self.con_idx[lo]] - bound)
                }
            };
            s[i] = -(c + backoff[i]);
        }
    }

    /// Whether every constraint holds strictly (with its back-off) at `u`.
    fn strictly_feasible(&self, u: &[f64], w: &mut Work) -> bool {
        let mut x = std::mem::take(&mut w.x);
        self.simulate(self.dims(), u, &mut x, &w.x0);
        self.slacks(self.dims(), u, &x, &w.backoff, &mut w.s, None);
        w.x = x;
        w.s.iter().all(|s| *s > 1e-12)
    }

    /// Moves `u` into the strict interior of the hard constraints (with their back-off), if it
    /// can: Gauss–Newton on `Σ_i max(0, margin − s_i(U))²`, the squared shortfall of
    /// each slack from a small margin. The constraints are convex (balls and half-spaces of
    /// affine functions of `U`), so this has no local minima but the interior, when there is
    /// one with room for the margin (the margins 1e-3, 1e-5, 1e-7 in turn); each step passes
    /// an Armijo test on the shortfall. `true` when `u` ends strictly feasible.
    fn restore_feasibility(&self, u: &mut [f64], w: &mut Work) -> bool {
        let d = self.dims();
        let (nv, m) = (d.nv, d.m);
        let shortfall = |this: &Self, u: &[f64], w: &mut Work, margin: f64, grads: bool| {
            let mut x = std::mem::take(&mut w.x);
            this.simulate(d, u, &mut x, &w.x0);
            let mut g = std::mem::take(&mut w.con_grad);
            this.slacks(d, u, &x, &w.backoff, &mut w.s, grads.then_some(&mut g[..]));
            (w.x, w.con_grad) = (x, g);
            w.s[..m]
                .iter()
                .map(|s| (margin - s).max(0.0).powi(2))
                .sum::<f64>()
        };
        let interior = |w: &Work| w.s[..m].iter().all(|s| *s > 1e-12);
        // A smaller margin where the interior is too thin for the larger (a plan that must turn
        // at full input).
        for margin in FEASIBILITY_MARGINS {
            let mut merit = shortfall(self, u, w, margin, true);
            for _ in 0..FEASIBILITY_ITERATIONS {
                if interior(w) {
                    return true;
                }
                // (Jₐᵀ Jₐ + ε I) Δ = Jₐᵀ r on the constraints short of the margin (∇s = −∇c).
                self.jacobian(w);
                w.factor.fill(0.0);
                w.du.fill(0.0);
                for i in 0..m {
                    let r = (margin - w.s[i]).max(0.0);
                    if r == 0.0 {
                        continue;
                    }
                    let row = &w.jac[i * nv..(i + 1) * nv];
                    for a in 0..nv {
                        w.du[a] -= r * row[a];
                        for b in 0..=a {
                            w.factor[a * nv + b] += row[a] * row[b];
                        }
                    }
                }
                let scale = (0..nv).fold(0.0_f64, |t, a| t.max(w.factor[a * nv + a]));
                for a in 0..nv {
                    w.factor[a * nv + a] += 1e-10 * scale.max(1e-300);
                }
                // The right-hand side −Jᵀr, kept for the slope of the shortfall along Δ,
                // 2 rᵀJΔ = −2 (−Jᵀr)·Δ (negative): the Armijo test below.
                w.grad_b[..nv].copy_from_slice(&w.du[..nv]);
                if !cholesky_solve(&mut w.factor, nv, &mut w.du) {
                    break;
                }
                let slope = -2.0 * dot(&w.du[..nv], &w.grad_b[..nv]);
                let (mut alpha, mut improved) = (1.0, false);
                for _ in 0..FEASIBILITY_HALVINGS {
                    for ((t, v), dv) in w.u_try.iter_mut().zip(u.iter()).zip(&w.du) {
                        *t = v + alpha * dv;
                    }
                    let trial = std::mem::take(&mut w.u_try);
                    let value = shortfall(self, &trial, w, margin, false);
                    w.u_try = trial;
                    if value <= merit + 1e-4 * alpha * slope && value < merit {
                        u.copy_from_slice(&w.u_try);
                        merit = value;
                        improved = true;
                        break;
                    }
                    alpha *= 0.5;
                }
                // The slacks and gradients at `u` (a trial's came without gradients).
                shortfall(self, u, w, margin, true);
                if !improved {
                    break;
                }
            }
            if interior(w) {
                return true;
            }
        }
        false
    }

    /// The quadratic part of the cost at `u` (without constants), and its gradient into
    /// `w.quad_grad`.
    #[inline(always)]
    fn quadratic(&self, nv: usize, u: &[f64], w: &mut Work) -> f64 {
        mat_vec(&self.hess_quad, nv, u, &mut w.tmp[..nv]);
        for i in 0..nv {
            w.quad_grad[i] = w.tmp[i] + w.grad0[i];
        }
        0.5 * dot(u, &w.tmp[..nv]) + dot(&w.grad0, u)
    }

    /// The cost at the states `x` whose quadratic part (see [`Self::quadratic`]) is `quad`: that
    /// plus the penalties on `k = 1..N`; with `derivatives`, also its gradient `w.grad` (from
    /// `w.quad_grad`) and the per-stage Hessians.
    #[inline(always)]
    fn cost(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        x: &[f64],
        w: &mut Work,
        derivatives: bool,
        quad: f64,
    ) -> f64 {
        let mut cost = quad;
        if derivatives {
            w.grad.copy_from_slice(&w.quad_grad);
            w.stage_grad.fill(0.0);
            w.stage_hess.fill(0.0);
            w.stage_hess_neg.fill(0.0);
        }
        for ko in keep_outs {
            let class = &self.model.spec.keep_outs[ko.class];
            let penalty = Penalty {
                weight: class.penalty.weight,
                scale: class.penalty.scale,
                power: class.penalty.power,
                margin2: class.margin * class.margin,
            };
            // One loop over the stages per kind of geometry (the point case inline: the same
            // formula as `value_and_gradient`).
            cost = match &ko.geometry {
                KeepOutGeometry::Point(o) => {
                    let o = *o;
                    let point = |_: usize, p: [f64; 2]| {
                        let e = [p[0] - o[0], p[1] - o[1]];
                        (e[0] * e[0] + e[1] * e[1], [2.0 * e[0], 2.0 * e[1]])
                    };
                    self.penalty_terms(d, x, w, derivatives, cost, penalty, false, point)
                }
                g @ (KeepOutGeometry::Shape { .. } | KeepOutGeometry::ShapeTrajectory { .. }) => {
                    let shape = |k, p| g.value_and_gradient(k, p);
                    self.penalty_terms(d, x, w, derivatives, cost, penalty, true, shape)
                }
                g => {
                    let other = |k, p| g.value_and_gradient(k, p);
                    self.penalty_terms(d, x, w, derivatives, cost, penalty, false, other)
                }
            };
        }
        if derivatives {
            let g = std::mem::take(&mut w.stage_grad);
            self.map_stages(d, &g, &mut w.grad);
            w.stage_grad = g;
        }
        cost
    }

    /// `cost` plus one keep-out's penalties on `k = 1..N` (`geometry(k, p)` is its `f` and
    /// `∇f`; `shape`: `∇²f = 2 n nᵀ` instead of `2 I`), and with `derivatives` their gradient
    /// and Hessians into the per-stage buffers (see [`Self::cost`]).
    #[allow(clippy::too_many_arguments)] // the inlined body of `cost`'s loop
    #[inline(always)]
    fn penalty_terms(
        &self,
        d: Dims,
        x: &[f64],
        w: &mut Work,
        derivatives: bool,
        mut cost: f64,
        penalty: Penalty,
        shape: bool,
        geometry: impl Fn(usize, [f64; 2]) -> (f64, [f64; 2]),
    ) -> f64 {
        let nx = d.nx;
        let [px, py] = self.model.spec.position;
        let Penalty {
            weight,
            scale: eps,
            power: q,
            margin2: m2,
        } = penalty;
        let stages = x[..(d.n + 1) * nx].chunks_exact(nx);
        for (k, xk) in stages.enumerate().skip(1) {
            let p = [xk[px], xk[py]];
            let (f, gp) = geometry(k, p);
            let xi = m2 - f;
            if xi <= 0.0 {
                continue;
            }
            let t = xi / eps;
            let tq2 = pow_small(t, q - 2.0);
            cost += weight * tq2 * t * t;
            if !derivatives {
                continue;
            }
            let d1 = weight * q * tq2 * t / eps; // dφ/dξ
            let d2 = weight * q * (q - 1.0) * tq2 / (eps * eps); // d²φ/dξ²
            // ∇_x φ = −dφ/dξ ∇f; ∇²_x φ = d²φ/dξ² ∇f ∇fᵀ − dφ/dξ ∇²f, with ∇²_p f = 2 I for
            // points (exact), 2 n nᵀ for shapes.
            let g = &mut w.stage_grad[k * nx..(k + 1) * nx];
            g[px] -= d1 * gp[0];
            g[py] -= d1 * gp[1];
            let h = &mut w.stage_hess[k * 4..(k + 1) * 4];
            h[0] += d2 * gp[0] * gp[0];
            h[1] += d2 * gp[0] * gp[1];
            h[2] += d2 * gp[1] * gp[0];
            h[3] += d2 * gp[1] * gp[1];
            let hn = &mut w.stage_hess_neg[k * 4..(k + 1) * 4];
            if shape {
                let norm2 = (gp[0] * gp[0] + gp[1] * gp[1]).max(1e-24);
                let c = -2.0 * d1 / norm2;
                hn[0] += c * gp[0] * gp[0];
                hn[1] += c * gp[0] * gp[1];
                hn[2] += c * gp[1] * gp[0];
                hn[3] += c * gp[1] * gp[1];
            } else {
                hn[0] -= 2.0 * d1;
                hn[3] -= 2.0 * d1;
            }
        }
        cost
    }

    /// In one pass over the constraints: the dual residual `w.rhs = γ ∇J + Σ_i λ_i ∇c_i`, and
    /// `w.grad_b = Σ_i ∇c_i / s_i` (the barrier's gradient is `γ ∇J + μ w.grad_b`).
    #[inline(always)]
    fn dual_combinations(&self, d: Dims, gamma: f64, w: &mut Work) {
        let (nx, nu) = (d.nx, d.nu);
        w.stage_y.fill(0.0);
        w.stage_y_barrier.fill(0.0);
        w.input_y.fill(0.0);
        w.grad_b.fill(0.0);
        for (i, ball) in self.planar_balls(d).iter().enumerate() {
            let (y, y_barrier) = (w.lambda[i], w.inv_s[i]);
            let (target, target_barrier) = if ball.on_state {
                (&mut w.stage_y, &mut w.stage_y_barrier)
            } else {
                (&mut w.input_y, &mut w.grad_b)
            };
            for (at, g) in ball.at.into_iter().zip(&w.con_grad[2 * i..2 * i + 2]) {
                target[at] += y * g;
                target_barrier[at] += y_barrier * g;
            }
        }
        for (i, con) in self.general_constraints().iter().enumerate() {
            let (y, y_barrier) = (w.lambda[i], w.inv_s[i]);
            let (lo, hi) = con.span;
            let (base, target, target_barrier) = if con.on_state {
                (con.stage * nx, &mut w.stage_y, &mut w.stage_y_barrier)
            } else {
                (con.stage * nu, &mut w.input_y, &mut w.grad_b)
            };
            for j in lo..hi {
                let at = base + self.con_idx[j];
                target[at] += y * w.con_grad[j];
                target_barrier[at] += y_barrier * w.con_grad[j];
            }
        }
        for j in 0..d.nv {
            w.rhs[j] = gamma * w.grad[j] + w.input_y[j];
        }
        let (y, y_barrier) = (
            std::mem::take(&mut w.stage_y),
            std::mem::take(&mut w.stage_y_barrier),
        );
        self.map_stages(d, &y, &mut w.rhs);
        self.map_stages(d, &y_barrier, &mut w.grad_b);
        (w.stage_y, w.stage_y_barrier) = (y, y_barrier);
    }

    /// The Newton matrix into `w.factor` (lower triangle):
    /// `γ ∇²J + Σ λ_i ∇²c_i + Jᵀ diag(λ/s) J`, with the penalties' negative curvature unless
    /// `convex`.
    #[inline(always)]
    fn newton_matrix(&self, d: Dims, gamma: f64, convex: bool, w: &mut Work) {
        let (nx, nu, n, nv) = (d.nx, d.nu, d.n, d.nv);
        let nn = nx * nx;
        // The penalties' Hessians live in the position block; the rest of `M_k` starts at 0.
        // (The position indices differ whenever there are keep-outs: `MpcSpec::validate`.)
        let [px, py] = self.model.spec.position;
        let block = [px * nx + px, px * nx + py, py * nx + px, py * nx + py];
        w.stage_m.fill(0.0);
        for k in 0..=n {
            let (h, hn) = (&w.stage_hess[k * 4..], &w.stage_hess_neg[k * 4..]);
            for (e, at) in block.into_iter().enumerate() {
                w.stage_m[k * nn + at] = if convex {
                    gamma * h[e]
                } else {
                    gamma * (h[e] + hn[e])
                };
            }
        }
        w.input_m.fill(0.0);
        for (i, ball) in self.planar_balls(d).iter().enumerate() {
            let block = if ball.on_state {
                &mut w.stage_m
            } else {
                &mut w.input_m
            };
            let (ratio, curvature) = (w.lambda[i] * w.inv_s[i], w.lambda[i] * ball.inv_radius);
            let (g0, g1) = (w.con_grad[2 * i], w.con_grad[2 * i + 1]);
            let [a00, a01, a10, a11] = ball.block_at;
            block[a00] += ratio * g0 * g0;
            block[a01] += ratio * g0 * g1;
            block[a00] += curvature;
            block[a10] += ratio * g1 * g0;
            block[a11] += ratio * g1 * g1;
            block[a11] += curvature;
        }
        for (i, con) in self.general_constraints().iter().enumerate() {
            let (lo, hi) = con.span;
            let (dim, block) = if con.on_state {
                (nx, &mut w.stage_m[con.stage * nn..(con.stage + 1) * nn])
            } else {
                (
                    nu,
                    &mut w.input_m[con.stage * nu * nu..(con.stage + 1) * nu * nu],
                )
            };
            let ratio = w.lambda[i] * w.inv_s[i];
            for a in lo..hi {
                let ia = self.con_idx[a];
                for b in lo..hi {
                    block[ia * dim + self.con_idx[b]] += ratio * w.con_grad[a] * w.con_grad[b];
                }
                if let Kind::Ball { inv_radius, .. } = con.kind {
                    block[ia * dim + ia] += w.lambda[i] * inv_radius;
                }
            }
        }
        if let Some(di) = &self.double_integrator {
            self.stage_products_double_integrator(di, d.n, gamma, w);
        } else if d == PAPER_DIMS {
            self.stage_products_fixed::<4, 2>(d.n, gamma, w);
        } else {
            self.stage_products(d, gamma, w);
        }
        let k_mat = &mut w.factor;
        for k in 0..n {
            let block = &w.input_m[k * nu * nu..(k + 1) * nu * nu];
            for a in 0..nu {
                for b in 0..=a {
                    k_mat[(k * nu + a) * nv + k * nu + b] += block[a * nu + b];
                }
            }
        }
    }

    /// [`Self::stage_products`] for compile-time state and input sizes, by the backward
    /// recursion `V_{N−1} = M_N`, `V_j = M_{j+1} + Aᵀ V_{j+1} A`: the block of inputs `(j, i)`,
    /// `i ≤ j`, is `Bᵀ V_j A^{j−i} B`. About as many multiplications as the products with
    /// `S_k`, but in fixed-size loops that unroll (the short, zero-skipping loops of the generic
    /// form were mostly loop overhead).
    #[inline(always)]
    fn stage_products_fixed<const NX: usize, const NU: usize>(
        &self,
        n: usize,
        gamma: f64,
        w: &mut Work,
    ) {
        let nv = n * NU;
        for (f, h) in w.factor.iter_mut().zip(&self.hess_quad) {
            *f = gamma * h;
        }
        let mut a = [[0.0_f64; NX]; NX];
        for (row, src) in a.iter_mut().zip(self.a.chunks_exact(NX)) {
            row.copy_from_slice(src);
        }
        let mut v = [[0.0_f64; NX]; NX];
        for j in (0..n).rev() {
            let mut next = [[0.0_f64; NX]; NX];
            if j + 1 < n {
                let mut va = [[0.0_f64; NX]; NX];
                for r in 0..NX {
                    for c in 0..NX {
                        va[r][c] = (0..NX).map(|q| v[r][q] * a[q][c]).sum();
                    }
                }
                for r in 0..NX {
                    for c in 0..NX {
                        next[r][c] = (0..NX).map(|q| a[q][r] * va[q][c]).sum();
                    }
                }
            }
            let m = &w.stage_m[(j + 1) * NX * NX..(j + 2) * NX * NX];
            for (r, row) in next.iter_mut().enumerate() {
                for (c, out) in row.iter_mut().enumerate() {
                    *out += m[r * NX + c];
                }
            }
            v = next;
            // y = V_jᵀ B, then the blocks (j, i) = yᵀ A^{j−i} B = Bᵀ V_j A^{j−i} B.
            let b = &self.b[..NX * NU];
            let mut y = [[0.0_f64; NU]; NX];
            for r in 0..NX {
                for c in 0..NU {
                    y[r][c] = (0..NX).map(|q| v[q][r] * b[q * NU + c]).sum();
                }
            }
            for i in 0..=j {
                let p = &self.powers_b[(j - i) * NX * NU..(j - i + 1) * NX * NU];
                for r in 0..NU {
                    let row =
                        &mut w.factor[(j * NU + r) * nv + i * NU..(j * NU + r) * nv + (i + 1) * NU];
                    for (c, out) in row.iter_mut().enumerate() {
                        *out += (0..NX).map(|q| y[q][r] * p[q * NU + c]).sum::<f64>();
                    }
                }
            }
        }
    }

    /// [`Self::stage_products_fixed`] for the planar double integrator: the same recursion on
    /// the non-zero entries of `A`, `B` and `A^d B` ([`DoubleIntegrator`]; the same result).
    #[inline(always)]
    fn stage_products_double_integrator(
        &self,
        di: &DoubleIntegrator,
        n: usize,
        gamma: f64,
        w: &mut Work,
    ) {
        let nv = n * 2;
        let factor = &mut w.factor[..nv * nv];
        for (f, h) in factor.iter_mut().zip(&self.hess_quad[..nv * nv]) {
            *f = gamma * h;
        }
        let (stage_m, powers_b) = (&w.stage_m[..(n + 1) * 16], &di.powers_b[..n]);
        let [t0, t1] = di.t;
        let [b00, b11, b20, b31] = di.b;
        let mut v = [[0.0_f64; 4]; 4];
        for j in (0..n).rev() {
            let mut next = [[0.0_f64; 4]; 4];
            if j + 1 < n {
                // V A: columns 0 and 1 are V's; column 2 is V·(t0 e0 + e2), column 3 likewise.
                let mut va = [[0.0_f64; 4]; 4];
                for (out, row) in va.iter_mut().zip(&v) {
                    *out = [row[0], row[1], row[0] * t0 + row[2], row[1] * t1 + row[3]];
                }
                // Aᵀ (V A): rows 0 and 1 are VA's; row 2 is t0 VA_0 + VA_2, row 3 likewise.
                for c in 0..4 {
                    next[0][c] = va[0][c];
                    next[1][c] = va[1][c];
                    next[2][c] = t0 * va[0][c] + va[2][c];
                    next[3][c] = t1 * va[1][c] + va[3][c];
                }
            }
            let m = &stage_m[(j + 1) * 16..(j + 2) * 16];
            for (row, m_row) in next.iter_mut().zip(m.chunks_exact(4)) {
                for (out, m) in row.iter_mut().zip(m_row) {
                    *out += m;
                }
            }
            v = next;
            // y = V_jᵀ B (4 × 2).
            let y: [[f64; 2]; 4] = std::array::from_fn(|r| {
                [v[0][r] * b00 + v[2][r] * b20, v[1][r] * b11 + v[3][r] * b31]
            });
            // Rows 2j and 2j + 1, columns 0..2j + 2: the blocks (j, i), i = 0..=j.
            let (row0, row1) = factor[j * 2 * nv..(j * 2 + 2) * nv].split_at_mut(nv);
            let blocks = row0[..2 * j + 2]
                .chunks_exact_mut(2)
                .zip(row1[..2 * j + 2].chunks_exact_mut(2));
            for (i, (f0, f1)) in blocks.enumerate() {
                let [p00, p11, p20, p31] = powers_b[j - i];
                f0[0] += y[0][0] * p00 + y[2][0] * p20;
                f0[1] += y[1][0] * p11 + y[3][0] * p31;
                f1[0] += y[0][1] * p00 + y[2][1] * p20;
                f1[1] += y[1][1] * p11 + y[3][1] * p31;
            }
        }
    }

    /// `w.factor = γ ∇²J_quad + Σ_k S_kᵀ M_k S_k` (lower triangle), skipping zero entries.
    #[inline(always)]
    fn stage_products(&self, d: Dims, gamma: f64, w: &mut Work) {
        let (nx, nu, n, nv) = (d.nx, d.nu, d.n, d.nv);
        let nn = nx * nx;
        let k_mat = &mut w.factor;
        for (f, h) in k_mat.iter_mut().zip(&self.hess_quad) {
            *f = gamma * h;
        }
        for k in 1..=n {
            let cols = k * nu;
            let m = &w.stage_m[k * nn..(k + 1) * nn];
            if m.iter().all(|v| *v == 0.0) {
                continue;
            }
            let sk = &self.sens_flat[k * nx * nv..(k + 1) * nx * nv];
            // ms = M_k S_k (rows of nv, first `cols` columns).
            for r in 0..nx {
                let out = &mut w.ms[r * nv..r * nv + cols];
                out.fill(0.0);
                for q in 0..nx {
                    let mrq = m[r * nx + q];
                    if mrq != 0.0 {
                        for (o, s) in out.iter_mut().zip(&sk[q * nv..q * nv + cols]) {
                            *o += mrq * s;
                        }
                    }
                }
            }
            // K[a][..=a] += Σ_r S_k[r][a] ms[r][..=a].
            for a in 0..cols {
                let row = &mut k_mat[a * nv..a * nv + a + 1];
                for r in 0..nx {
                    let sra = sk[r * nv + a];
                    if sra != 0.0 {
                        for (o, v) in row.iter_mut().zip(&w.ms[r * nv..r * nv + a + 1]) {
                            *o += sra * v;
                        }
                    }
                }
            }
        }
    }

    /// `w.du ← K⁻¹ w.du` with `K` in `w.factor` (overwritten by its factor); `false` if `K` is
    /// not numerically positive definite.
    #[inline(always)]
    fn newton_solve(&self, d: Dims, w: &mut Work) -> bool {
        if d == PAPER_DIMS {
            cholesky_solve_fixed::<10>(&mut w.factor, &mut w.du)
        } else {
            cholesky_solve(&mut w.factor, d.nv, &mut w.du)
        }
    }

    /// The full constraint Jacobian at the current point into `w.jac` (`m × nv`, row-major).
    fn jacobian(&self, w: &mut Work) {
        let (nx, nu, nv) = (self.model.nx, self.model.nu, self.nv);
        w.jac.fill(0.0);
        for (i, con) in self.constraints.iter().enumerate() {
            let row = &mut w.jac[i * nv..(i + 1) * nv];
            for j in con.span.0..con.span.1 {
                let (idx, g) = (self.con_idx[j], w.con_grad[j]);
                if con.on_state {
                    let sk = &self.sens_flat[con.stage * nx * nv..(con.stage + 1) * nx * nv];
                    for (o, s) in row.iter_mut().zip(&sk[idx * nv..(idx + 1) * nv]) {
                        *o += g * s;
                    }
                } else {
                    row[con.stage * nu + idx] += g;
                }
            }
        }
    }

    /// Solves one MPC problem.
    ///
    /// # Errors
    /// Bad input only, as [`ClarabelMpc::solve`](crate::ClarabelMpc::solve).
    pub fn solve(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        self.model.check_input(input)?;
        let n = self.model.n;
        self.stats.solves += 1;
        self.prepare(input);
        // The first strictly feasible start among: the warm start, the same shrunk into the
        // input constraints' interior, the braking plan shrunk likewise. Without a warm start,
        // the braking plan (shrunk) comes first, then zero inputs: coasting from a moving start
        // runs deep into the keep-outs ahead, and the iteration started there ends in a worse
        // local optimum far more often (measured in docs/mpc.md).
        let brake = self.model.fallback_inputs(input.initial_state);
        let shrunk_brake: Vec<f64> = brake.iter().map(|v| 0.98 * v).collect();
        let candidates = match self
            .model
            .warm_inputs(input.warm_start, self.previous_inputs.as_deref())
        {
            Some(warm) => {
                let shrunk = warm.iter().map(|v| 0.98 * v).collect();
                vec![warm, shrunk, shrunk_brake]
            }
            None => vec![shrunk_brake, vec![0.0; n * self.model.nu]],
        };
        let mut work = std::mem::take(&mut self.work);
        let mut best = self.attempt(input, candidates, None, f64::INFINITY, &mut work);
        let mut iterations = best.iterations;
        let mut restored = best.restored;
        if let Some(sidesteps) = &self.sidesteps {
            let certified_gap = self.model.spec.settings.certified_gap;
            for side in [1.0, -1.0] {
                // A plan no other start can improve on by more than the tolerance.
                if best.status.has_plan() && best.gap <= certified_gap * best.objective.abs() {
                    if side == 1.0 {
                        self.stats.certified += 1;
                    }
                    break;
                }
                let start =
                    sidesteps.inputs(&self.model, input.initial_state, input.reference, side);
                let shrunk = start.iter().map(|v| 0.98 * v).collect();
                let incumbent = best
                    .status
                    .has_plan()
                    .then_some((best.inputs.as_slice(), sidesteps.merge_distance));
                let other = self.attempt(
                    input,
                    vec![start, shrunk],
                    incumbent,
                    best.objective,
                    &mut work,
                );
                iterations += other.iterations;
                restored |= other.restored;
                // Without a plan an attempt's objective is infinite.
                if other.objective < best.objective {
                    best = other;
                }
            }
        }
        self.work = work;
        let Attempt {
            status,
            mut inputs,
            mut states,
            objective,
            max_slack,
            gap,
            ..
        } = best;
        let (objective, max_slack) = if status.has_plan() {
            self.stats.solved += 1;
            (objective, max_slack)
        } else {
            inputs = brake;
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            self.stats.fallbacks += 1;
            self.model.true_objective(input, &inputs, &states)
        };
        self.stats.solver_iterations += u64::from(iterations);
        self.stats.restored += u64::from(restored);
        self.previous_inputs = status.has_plan().then(|| inputs.clone());
        Ok(MpcSolution {
            status,
            inputs,
            states,
            objective,
            max_slack,
            linearisations: 0,
            solver_iterations: iterations,
            retries: 0,
            tightenings: 0,
            horizon: n,
            converged_by: status.has_plan().then_some(Convergence::Kkt),
            optimality_gap: (status.has_plan() && gap.is_finite()).then_some(gap),
        })
    }

    /// One interior-point solve from the first strictly feasible of `candidates`, its plan
    /// checked against the hard constraints (a status without a plan when none is feasible,
    /// the iteration fails or the check does), and its optimality-gap bound if its objective
    /// is below `gap_below` (an extra start's plan is kept only then).
    fn attempt(
        &self,
        input: &MpcInput<'_>,
        mut candidates: Vec<Vec<f64>>,
        incumbent: Option<(&[f64], f64)>,
        gap_below: f64,
        work: &mut Work,
    ) -> Attempt {
        let nx = self.model.nx;
        let mut restored = false;
        // The back-off, while this attempt runs without it.
        let mut backoff = None;
        let start = candidates
            .iter()
            .position(|candidate| self.strictly_feasible(candidate, work))
            .map(|i| candidates.swap_remove(i))
            .or_else(|| {
                // None is: restore the hard constraints' interior from the last candidate (a
                // start near the world's edge, moving out, where every candidate crosses a
                // bound).
                let mut u = candidates.pop()?;
                restored = self.restore_feasibility(&mut u, work);
                if !restored {
                    // No interior inside the back-off (the best plan presses against a bound:
                    // clarabel's own sits on the backed-off one): the true bounds' interior
                    // (the plan is still checked against them).
                    let zeros = vec![0.0; work.backoff.len()];
                    backoff = Some(std::mem::replace(&mut work.backoff, zeros));
                    restored = self.restore_feasibility(&mut u, work);
                }
                restored.then_some(u)
            });
        let outcome = match start {
            Some(u) => {
                work.u.copy_from_slice(&u);
                self.interior_point(input.keep_outs, incumbent, work)
            }
            None => Err((SubproblemStatus::PrimalInfeasible, 0)),
        };
        let (mut status, iterations) = match outcome {
            Ok(its) => (MpcStatus::Solved, its),
            Err((sub, its)) => (MpcStatus::Fallback(SolveFailure::Subproblem(sub)), its),
        };
        let mut inputs = work.u.clone();
        let mut states = Vec::with_capacity((self.model.n + 1) * nx);
        let (mut objective, mut max_slack, mut gap) = (f64::INFINITY, 0.0, f64::INFINITY);
        if status.has_plan() {
            self.model.project_inputs(&mut inputs);
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            let violation = self.model.hard_violation(&inputs, &states);
            if violation > self.model.spec.settings.feasibility_check_tolerance {
                status = MpcStatus::Fallback(SolveFailure::HardConstraintViolation { violation });
            } else {
                (objective, max_slack) = self.model.true_objective(input, &inputs, &states);
                if objective < gap_below {
                    gap = self.optimality_gap(input.keep_outs, &inputs, &states, work);
                }
            }
        }
        if let Some(backoff) = backoff {
            work.backoff = backoff;
        }
        Attempt {
            status,
            inputs,
            states,
            objective,
            max_slack,
            iterations,
            gap,
            restored,
        }
    }

    /// An upper bound on how far the objective of the plan `(inputs, states)` is above the
    /// global optimum, from the multipliers `w.lambda` of the interior-point solve that ended
    /// there (infinite when the quadratic cost is not strictly convex).
    ///
    /// Every hard constraint `c_i` is convex in the inputs (balls and half-spaces of affine
    /// functions of `U`) and the cost is `J = Q(U) + P(U)` with `Q` a convex quadratic (Hessian
    /// `H`) and the keep-out penalties `P ≥ 0`. So for any multipliers `λ̃ ≥ 0` and any
    /// feasible `V`, `J(V) ≥ Q(V) + λ̃ᵀc(V) ≥ min_V L(V)` with the Lagrangian `L = Q + λ̃ᵀc`,
    /// and `L(V) ≥ L(U) + ∇L(U)ᵀ(V − U) + ½ (V − U)ᵀH(V − U)` (the constraint terms are
    /// convex), whose minimum is `L(U) − ½ ∇Lᵀ H⁻¹ ∇L`. The gap `J(U) − J*` is therefore at most
    /// `P(U) − λ̃ᵀc(U) + ½ ∇L(U)ᵀ H⁻¹ ∇L(U)`: with the interior-point multipliers (those of
    /// `γ J`, so `λ̃ = λ / γ`) this is small exactly when the keep-outs hardly bend the plan,
    /// and then no other start can do better by more than it. (The `k = 0` penalties are
    /// constants and cancel.)
    fn optimality_gap(
        &self,
        keep_outs: &[KeepOut],
        inputs: &[f64],
        states: &[f64],
        w: &mut Work,
    ) -> f64 {
        let d = self.dims();
        if d == PAPER_DIMS {
            self.optimality_gap_in(PAPER_DIMS, keep_outs, inputs, states, w)
        } else {
            self.optimality_gap_in(d, keep_outs, inputs, states, w)
        }
    }

    #[inline(always)]
    fn optimality_gap_in(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        inputs: &[f64],
        states: &[f64],
        w: &mut Work,
    ) -> f64 {
        let Some(factor) = &self.hess_quad_factor else {
            return f64::INFINITY;
        };
        let (nv, m) = (d.nv, d.m);
        // ∇Q, the penalties on k = 1..N, the slacks (into `w.s_try`: `w.s` and `w.inv_s` stay
        // the iterate's) and the constraint gradients at the plan.
        self.quadratic(nv, inputs, w);
        let penalties = self.cost(d, keep_outs, states, w, false, 0.0);
        let mut grads = std::mem::take(&mut w.con_grad);
        self.slacks(
            d,
            inputs,
            states,
            &w.backoff,
            &mut w.s_try,
            Some(&mut grads),
        );
        w.con_grad = grads;
        // ∇L = ∇Q + Jᵀλ̃ = (γ ∇Q + Jᵀλ) / γ, by the dual residual's pass with ∇J = ∇Q.
        let gamma = w.gamma;
        w.grad.copy_from_slice(&w.quad_grad);
        self.dual_combinations(d, gamma, w);
        let scale = 1.0 / gamma;
        let grad_l = &mut w.rhs[..nv];
        for g in grad_l.iter_mut() {
            *g *= scale;
        }
        // −λ̃ᵀc = λ̃ᵀ(s + backoff).
        let complementarity = scale
            * (w.lambda[..m].iter().zip(&w.s_try[..m]).zip(&w.backoff[..m]))
                .map(|((l, s), b)| l * (s + b))
                .sum::<f64>();
        let h_inv_grad = &mut w.grad_b[..nv];
        h_inv_grad.copy_from_slice(grad_l);
        cholesky_substitute(factor, nv, h_inv_grad);
        let gap = penalties + complementarity + 0.5 * dot(grad_l, h_inv_grad);
        // Round-off can take an exact 0 a little below; NaN (no bound) reads as infinite.
        if gap.is_nan() {
            f64::INFINITY
        } else {
            gap.max(0.0)
        }
    }

    /// The feasible primal–dual iteration from the strictly feasible `work.u`: every iterate keeps
    /// `c(U) + backoff < 0`, the line search is on the barrier function
    /// `B(U) = γ J(U) − μ Σ ln(−c(U) − backoff)` (γ scales the cost's gradient to at most 100, as
    /// IPOPT does), and the Newton direction with the primal–dual matrix is `−K⁻¹ ∇B`.
    fn interior_point(
        &self,
        keep_outs: &[KeepOut],
        incumbent: Option<(&[f64], f64)>,
        w: &mut Work,
    ) -> Result<u32, (SubproblemStatus, u32)> {
        let d = self.dims();
        if d == PAPER_DIMS {
            self.interior_point_in(PAPER_DIMS, keep_outs, incumbent, w)
        } else {
            self.interior_point_in(d, keep_outs, incumbent, w)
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

    #[inline(always)]
    fn interior_point_in(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        incumbent: Option<(&[f64], f64)>,
        w: &mut Work,
    ) -> Result<u32, (SubproblemStatus, u32)> {
        let (nx, nv, m) = (d.nx, d.nv, d.m);
        // Scaled dual residual (the cost gradient is scaled to at most 100, so this is 1e-8
        // relative) and complementarity.
        let (tol_dual, tol) = (1e-6, 1e-8);
        let (mut u, mut x) = (std::mem::take(&mut w.u), std::mem::take(&mut w.x));
        let (mut u_try, mut x_try) = (std::mem::take(&mut w.u_try), std::mem::take(&mut w.x_try));
        self.simulate(d, &u, &mut x, &w.x0);
        // The quadratic cost's gradient at the start, for the dual tolerance below.
        let mut quad = self.quadratic(nv, &u, w);
        let quad_grad = max_abs(&w.quad_grad);
        let mut cost = self.cost(d, keep_outs, &x, w, true, quad);
        let gamma = 100.0 / max_abs(&w.grad).max(100.0);
        w.gamma = gamma;
        // The dual tolerance in the scale of the quadratic cost: when the keep-out penalties'
        // gradient at the start is orders larger (a start deep in a keep-out), γ is as much
        // smaller, and `tol_dual` on γ∇J alone would accept points far from stationary once the
        // penalty has vanished.
        let (tol_dual_loose, tol_dual) = (
            tol_dual,
            tol_dual * (gamma * quad_grad.max(100.0) / 100.0).clamp(DUAL_TIGHTENING_LIMIT, 1.0),
        );
        // The first iteration that met the scaled tolerance: the stricter one gets a few more.
        let mut loosely_converged_at = None;
        let mut mu: f64 = MU0;
        let mut grads = std::mem::take(&mut w.con_grad);
        self.slacks(d, &u, &x, &w.backoff, &mut w.s, Some(&mut grads));
        w.con_grad = grads;
        // Initial duals: the least-squares multipliers of the scaled cost gradient
        // (argmin ‖γ∇J + Jᵀλ‖), kept at least μ/s, so that the first Newton matrices already
        // carry the curvature of the constraints the cost pushes against.
        // λ = (J Jᵀ + 1e-8 I)⁻¹ J (−γ∇J), in the preallocated buffers.
        self.jacobian(w);
        for i in 0..m {
            let row_i = &w.jac[i * nv..(i + 1) * nv];
            w.multipliers[i] = -gamma * dot(row_i, &w.grad);
            for j in 0..=i {
                let v = dot(row_i, &w.jac[j * nv..(j + 1) * nv]);
                w.gram[i * m + j] = if i == j { v + 1e-8 } else { v };
            }
        }
        let least_squares = if d == PAPER_DIMS {
            cholesky_solve_fixed::<15>(&mut w.gram, &mut w.multipliers)
        } else {
            cholesky_solve(&mut w.gram, m, &mut w.multipliers)
        };
        for i in 0..m {
            w.inv_s[i] = 1.0 / w.s[i];
            let floor = mu * w.inv_s[i];
            let l = w.multipliers[i];
            w.lambda[i] = if least_squares && l.is_finite() {
                l.max(floor)
            } else {
                floor
            };
        }
        let mut iterations = 0;
        let result = loop {
            if iterations >= self.max_iterations {
                // The stricter tolerance out of reach: a point that meets the scaled one is
                // still a solution.
                break if loosely_converged_at.is_some() {
                    Ok(iterations)
                } else {
                    Err((SubproblemStatus::MaxIterations, iterations))
                };
            }
            iterations += 1;
            // Dual residual γ∇J + Jᵀλ and complementarity.
            self.dual_combinations(d, gamma, w);
            let dual_err = max_abs(&w.rhs[..nv]);
            let (comp, comp_sum) = (w.s[..m].iter().zip(&w.lambda[..m]))
                .fold((0.0_f64, 0.0), |(a, sum), (s, l)| {
                    (a.max(s * l), sum + s * l)
                });
            // Complementarity met in absolute terms, or the duality gap `Σ λ s / γ` small
            // relative to the objective.
            let gap_met = comp <= tol || comp_sum <= GAP_TOLERANCE_REL * gamma * cost.abs();
            if gap_met && dual_err <= tol_dual {
                break Ok(iterations);
            }
            if comp <= tol && dual_err <= tol_dual_loose {
                match loosely_converged_at {
                    Some(first) if iterations >= first + EXTRA_ITERATIONS => break Ok(iterations),
                    Some(_) => {}
                    None => loosely_converged_at = Some(iterations),
                }
            }
            // Monotone barrier update once the barrier problem is solved well enough.
            loop {
                let comp_mu = (w.s[..m].iter().zip(&w.lambda[..m]))
                    .fold(0.0_f64, |a, (s, l)| a.max((s * l - mu).abs()));
                if dual_err.max(comp_mu) <= 10.0 * mu && mu > tol / 10.0 {
                    mu = (0.1 * mu).min(mu.powf(1.5)).max(tol / 10.0);
                } else {
                    break;
                }
            }
            // ∇B = γ∇J + Jᵀ(μ/s); K = γ∇²J + Σ λ_i ∇²c_i + Jᵀ diag(λ/s) J.
            for j in 0..nv {
                w.grad_b[j] = gamma * w.grad[j] + mu * w.grad_b[j];
            }
            // Inertia correction: the exact Newton matrix if it is positive definite, else the
            // matrix without the penalties' negative curvature (Gauss–Newton in the keep-outs,
            // positive semidefinite), regularised only if that still fails.
            let mut solved = false;
            self.newton_matrix(d, gamma, false, w);
            w.du.copy_from_slice(&w.grad_b);
            if self.newton_solve(d, w) {
                solved = true;
            } else {
                self.newton_matrix(d, gamma, true, w);
                w.kkt.copy_from_slice(&w.factor);
                let diag_max = (0..nv).fold(1.0_f64, |a, j| a.max(w.kkt[j * nv + j].abs()));
                let mut delta = 0.0;
                for _ in 0..8 {
                    w.factor.copy_from_slice(&w.kkt);
                    for j in 0..nv {
                        w.factor[j * nv + j] += delta;
                    }
                    w.du.copy_from_slice(&w.grad_b);
                    if self.newton_solve(d, w) {
                        solved = true;
                        break;
                    }
                    delta = if delta == 0.0 {
                        1e-8 * diag_max
                    } else {
                        delta * 100.0
                    };
                }
            }
            if !solved {
                break Err((SubproblemStatus::NumericalError, iterations));
            }
            for v in w.du.iter_mut() {
                *v = -*v;
            }
            let slope = dot(&w.grad_b, &w.du);
            // The quadratic cost along the line: q(α) = q + α gᵀΔu + α² ΔuᵀHΔu / 2.
            mat_vec(&self.hess_quad, nv, &w.du[..nv], &mut w.hdu[..nv]);
            let (quad_slope, quad_curv) = (dot(&w.quad_grad, &w.du), dot(&w.du, &w.hdu));
            let quad_at = |alpha: f64| quad + alpha * quad_slope + 0.5 * alpha * alpha * quad_curv;
            // The direction's states, and the dual direction Δλ = diag(λ/s) J Δu + μ/s − λ.
            w.dx[..nx].fill(0.0);
            self.simulate_from(d, &w.du, &mut w.dx);
            // Near the solution (small μ) the first trial is the largest step that keeps every
            // linearised slack at least `1 − FINAL_FRACTION_TO_BOUNDARY` of its value: the μ
            // update there asks active slacks to shrink by up to ~1000×, which halving from
            // α = 1 reaches one halving per iteration.
            let mut alpha_max = 1.0_f64;
            // Per constraint, from its slope along the direction `∇c_i · Δ`.
            let mut dual_step = |i: usize, jd: f64, w: &mut Work| {
                w.dlambda[i] = (w.lambda[i] * jd + mu) * w.inv_s[i] - w.lambda[i];
                // Only where the slope is positive; branch-free (its sign is data, and a third
                // of the branches on it were mispredicted): a slope ≤ 0 (never −0.0: the sums
                // start from +0.0) or NaN divides by +0.0, giving +∞.
                alpha_max = alpha_max.min(FINAL_FRACTION_TO_BOUNDARY * w.s[i] / jd.max(0.0));
            };
            if let Some(balls) = &self.planar {
                for (i, ball) in balls[..m].iter().enumerate() {
                    let dv = if ball.on_state { &w.dx } else { &w.du };
                    let mut jd = 0.0;
                    jd += w.con_grad[2 * i] * dv[ball.at[0]];
                    jd += w.con_grad[2 * i + 1] * dv[ball.at[1]];
                    dual_step(i, jd, w);
                }
            } else {
                for (i, con) in self.constraints.iter().enumerate() {
                    let dv = self.local(d, con, &w.dx, &w.du);
                    let mut jd = 0.0;
                    for j in con.span.0..con.span.1 {
                        jd += w.con_grad[j] * dv[self.con_idx[j]];
                    }
                    dual_step(i, jd, w);
                }
            }
            let b0 = gamma * cost - mu * log_sum(&w.s[..m]);
            let mut alpha = if mu <= FINAL_PHASE_MU {
                alpha_max
            } else {
                1.0_f64
            };
            let mut accepted = None;
            for _ in 0..40 {
                for ((t, v), dv) in u_try.iter_mut().zip(&u).zip(&w.du) {
                    *t = v + alpha * dv;
                }
                for ((t, v), dv) in x_try.iter_mut().zip(&x).zip(&w.dx) {
                    *t = v + alpha * dv;
                }
                // With the gradients: the accepted trial's are the next iterate's.
                let (mut s_try, mut grad_try) = (
                    std::mem::take(&mut w.s_try),
                    std::mem::take(&mut w.con_grad_try),
                );
                self.slacks(
                    d,
                    &u_try,
                    &x_try,
                    &w.backoff,
                    &mut s_try,
                    Some(&mut grad_try),
                );
                // Every slack keeps 0.5 % of its value (a fold, not an early exit: no
                // data-dependent branch per constraint).
                let interior = (s_try[..m].iter().zip(&w.s[..m]))
                    .fold(true, |all, (t, s)| all & (*t >= 0.005 * s));
                if interior {
                    let c_try = self.cost(d, keep_outs, &x_try, w, false, quad_at(alpha));
                    if gamma * c_try - mu * log_sum(&s_try[..m])
                        <= b0 + 1e-4 * alpha * slope.min(0.0)
                    {
                        accepted = Some(c_try);
                    }
                }
                (w.s_try, w.con_grad_try) = (s_try, grad_try);
                if accepted.is_some() {
                    break;
                }
                alpha *= 0.5;
            }
            if accepted.is_none() {
                break Err((SubproblemStatus::InsufficientProgress, iterations));
            }
            let step = alpha * max_abs(&w.du[..nv]);
            std::mem::swap(&mut u, &mut u_try);
            std::mem::swap(&mut x, &mut x_try);
            // An extra start whose iterate has come within the merge distance of the best plan
            // so far, input by input, is taken to end there: stop it, returning that plan.
            if let Some((inc, distance)) = incumbent {
                let within = (u[..nv].iter().zip(&inc[..nv]))
                    .fold(true, |all, (a, b)| all & ((a - b).abs() <= distance));
                if within {
                    u.copy_from_slice(inc);
                    break Ok(iterations);
                }
            }
            // Stagnation at the smallest barrier parameter: converged to what double precision
            // resolves.
            if step <= 1e-13 * max_abs(&u[..nv]).max(1.0)
                && mu <= tol
                && dual_err <= 100.0 * tol_dual_loose
            {
                break Ok(iterations);
            }
            // The largest dual step keeping 0.5 % of every decreasing multiplier, branch-free:
            // `0.995 λ / (−Δλ)` is `−0.995 λ / Δλ` to the bit, and a Δλ ≥ 0 divides by a
            // positive floor (the ratio is then above 1: λ ≥ μ / (κ s) is far above the floor).
            let alpha_d = (w.lambda[..m].iter().zip(&w.dlambda[..m]))
                .map(|(l, dl)| 0.995 * l / (-dl).max(f64::MIN_POSITIVE))
                .fold(1.0_f64, f64::min);
            for (l, dl) in w.lambda[..m].iter_mut().zip(&w.dlambda[..m]) {
                *l += alpha_d * dl;
            }
            quad = quad_at(alpha);
            for (g, h) in w.quad_grad.iter_mut().zip(&w.hdu) {
                *g += alpha * h;
            }
            cost = self.cost(d, keep_outs, &x, w, true, quad);
            std::mem::swap(&mut w.s, &mut w.s_try);
            std::mem::swap(&mut w.con_grad, &mut w.con_grad_try);
            for ((inv_s, s), l) in (w.inv_s[..m].iter_mut().zip(&w.s[..m])).zip(&mut w.lambda[..m])
            {
                *inv_s = 1.0 / s;
                // Keep each λ_i s_i within a factor of μ (IPOPT's safeguard).
                let mu_s = mu * *inv_s;
                *l = l.clamp(mu_s * (1.0 / KAPPA), KAPPA * mu_s);
            }
        };
        (w.u, w.x, w.u_try, w.x_try) = (u, x, u_try, x_try);
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ClarabelMpc, DoubleIntegratorParams, OBSTACLE_CLASS, SEPARATION_CLASS, WarmStart};

    #[test]
    fn cholesky_solves_a_small_system() {
        let mut k = vec![4.0, 2.0, 2.0, 3.0];
        let mut b = vec![2.0, 1.0];
        assert!(cholesky_solve(&mut k, 2, &mut b));
        assert!((b[0] - 0.5).abs() < 1e-12 && b[1].abs() < 1e-12, "{b:?}");
        let mut indefinite = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(&mut indefinite, 2, &mut [1.0, 1.0]));
    }

    /// The unrolled Cholesky of the paper's sizes (10, and 15 for the initial duals) against
    /// the generic one, to the bit, on random positive definite and indefinite matrices.
    #[test]
    fn fixed_size_cholesky_matches_the_generic_one() {
        use rand::{Rng, SeedableRng};
        fn check<const N: usize>(rng: &mut impl Rng, shift: f64) -> bool {
            // K = G Gᵀ + shift I: positive definite for shift > 0, indefinite for shift ≪ 0.
            let g: Vec<f64> = (0..N * N).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut k = vec![0.0; N * N];
            for i in 0..N {
                for j in 0..N {
                    k[i * N + j] = dot(&g[i * N..(i + 1) * N], &g[j * N..(j + 1) * N])
                        + if i == j { shift } else { 0.0 };
                }
            }
            let b: Vec<f64> = (0..N).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (mut k_fixed, mut b_fixed) = (k.clone(), b.clone());
            let (mut k_generic, mut b_generic) = (k, b);
            let fixed = cholesky_solve_fixed::<N>(&mut k_fixed, &mut b_fixed);
            let generic = cholesky_solve(&mut k_generic, N, &mut b_generic);
            assert_eq!(fixed, generic);
            if fixed {
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&b_fixed), bits(&b_generic));
                assert_eq!(bits(&k_fixed), bits(&k_generic));
            }
            fixed
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..50 {
            assert!(check::<10>(&mut rng, 0.1));
            assert!(check::<15>(&mut rng, 0.1));
            assert!(!check::<10>(&mut rng, -20.0));
            assert!(!check::<15>(&mut rng, -20.0));
        }
    }

    /// The fixed-size recursions of the paper's sizes against the generic products with `S_k`.
    #[test]
    fn fixed_size_recursions_match_the_generic_products() {
        use rand::{Rng, SeedableRng};
        let spec = DoubleIntegratorParams::predator()
            .tracking_spec(1, 3)
            .unwrap();
        let mut fast = FastMpc::new(spec).unwrap();
        let d = fast.dims();
        assert_eq!(d, PAPER_DIMS);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut w = std::mem::take(&mut fast.work);
        for v in w.stage_m.iter_mut() {
            *v = rng.random_range(-2.0..2.0);
        }
        let g: Vec<f64> = (0..(d.n + 1) * d.nx)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        fast.stage_products(d, 0.7, &mut w);
        let generic = w.factor.clone();
        fast.stage_products_fixed::<4, 2>(d.n, 0.7, &mut w);
        let mut generic_map = vec![0.5; d.nv];
        let mut fixed_map = generic_map.clone();
        fast.map_stages_fixed::<4, 2>(d.n, &g, &mut fixed_map);
        // The generic form, without the dispatch to the fixed one.
        for k in 1..=d.n {
            for r in 0..d.nx {
                for c in 0..d.nv {
                    generic_map[c] += fast.sens_flat[(k * d.nx + r) * d.nv + c] * g[k * d.nx + r];
                }
            }
        }
        for a in 0..d.nv {
            for b in 0..=a {
                let (x, y) = (generic[a * d.nv + b], w.factor[a * d.nv + b]);
                assert!(
                    (x - y).abs() < 1e-12 * x.abs().max(1.0),
                    "K[{a}][{b}]: {x} vs {y}"
                );
            }
            let (x, y) = (generic_map[a], fixed_map[a]);
            assert!(
                (x - y).abs() < 1e-12 * x.abs().max(1.0),
                "map[{a}]: {x} vs {y}"
            );
        }
    }

    /// The planar-ball loops against the general ones: the same iterates to the bit, on
    /// tracking and shielding problems, cold and warm.
    #[test]
    fn planar_ball_loops_match_the_general_ones() {
        use crate::problem_file::{ProblemKind, random_problems};
        let params = DoubleIntegratorParams::predator();
        for kind in [ProblemKind::Tracking, ProblemKind::Shield] {
            let spec = match kind {
                ProblemKind::Tracking => params.tracking_spec(1, 3),
                ProblemKind::Shield => params.shielding_spec(1, 3),
            }
            .unwrap();
            let mut planar = FastMpc::new(spec).unwrap();
            assert!(
                planar.planar.as_ref().is_some_and(|b| b.len() == 15),
                "the paper's 15 hard constraints are planar balls"
            );
            let mut general = planar.clone();
            general.planar = None;
            for problem in random_problems(kind, 40, 11).problems {
                let reference = problem.reference().unwrap();
                let keep_outs = problem.keep_outs();
                for warm_start in [WarmStart::Cold, WarmStart::ShiftPrevious] {
                    let input = MpcInput {
                        initial_state: &problem.x0,
                        reference: &reference,
                        keep_outs: &keep_outs,
                        warm_start,
                    };
                    let (a, b) = (
                        planar.solve(&input).unwrap(),
                        general.solve(&input).unwrap(),
                    );
                    assert_eq!(a.inputs, b.inputs, "{kind:?}, {warm_start:?}");
                    assert_eq!(a.solver_iterations, b.solver_iterations);
                    assert_eq!(a.status, b.status);
                }
            }
        }
    }

    /// The double integrator's sparse kernels against the dense fixed-size ones, to the bit.
    #[test]
    fn double_integrator_kernels_match_the_dense_ones() {
        use rand::{Rng, SeedableRng};
        let spec = DoubleIntegratorParams::predator()
            .shielding_spec(1, 3)
            .unwrap();
        let mut fast = FastMpc::new(spec).unwrap();
        let d = fast.dims();
        let di = fast
            .double_integrator
            .clone()
            .expect("the presets are double integrators");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut w = std::mem::take(&mut fast.work);
        for _ in 0..20 {
            for v in w.stage_m.iter_mut() {
                *v = rng.random_range(-2.0..2.0);
            }
            fast.stage_products_fixed::<4, 2>(d.n, 0.7, &mut w);
            let dense = w.factor.clone();
            fast.stage_products_double_integrator(&di, d.n, 0.7, &mut w);
            for a in 0..d.nv {
                for b in 0..=a {
                    assert_eq!(dense[a * d.nv + b], w.factor[a * d.nv + b], "K[{a}][{b}]");
                }
            }
            let g: Vec<f64> = (0..(d.n + 1) * d.nx)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let (mut dense_map, mut sparse_map) = (vec![0.5; d.nv], vec![0.5; d.nv]);
            fast.map_stages_fixed::<4, 2>(d.n, &g, &mut dense_map);
            di.map_stages(d.n, &g, &mut sparse_map);
            assert_eq!(dense_map, sparse_map);
            let u: Vec<f64> = (0..d.nv).map(|_| rng.random_range(-2.0..2.0)).collect();
            let (mut dense_x, mut sparse_x) = (g.clone(), g.clone());
            simulate_into(&fast.a, &fast.b, d.nx, d.nu, &u, &mut dense_x);
            di.simulate(&u, &mut sparse_x);
            assert_eq!(dense_x, sparse_x);
        }
        // Dynamics of another sparsity (a damped velocity) keep the dense kernels.
        let mut a = fast.a.clone();
        a[10] = 0.9;
        assert!(DoubleIntegrator::detect(&a, &fast.b, &fast.powers_b).is_none());
        let mut b = fast.b.clone();
        b[1] = 0.1;
        assert!(DoubleIntegrator::detect(&fast.a, &b, &fast.powers_b).is_none());
    }

    #[test]
    fn log_sum_matches_the_sum_of_logarithms() {
        let s: [f64; 10] = [
            1e-120, 3.0, 1e-90, 1e-90, 7e120, 0.5, 1e-12, 1e-12, 1e-12, 2.0,
        ];
        let direct: f64 = s.iter().map(|v| v.ln()).sum();
        assert!(
            (log_sum(&s) - direct).abs() < 1e-12 * direct.abs(),
            "{}",
            log_sum(&s)
        );
    }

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
