//! The feasible primal–dual interior-point iteration: the dual residual, the Newton matrix with
//! inertia correction, the line search on the barrier function and the barrier update.

use super::constraints::{Kind, for_each_ball};
use super::kernels::{cholesky_solve, cholesky_solve_fixed, dot, log_sum, mat_vec, max_abs};
use super::{Dims, FastMpc, PAPER_DIMS, Work};
use crate::problem::{KeepOut, SubproblemStatus};

/// How far each `λ_i s_i` may stray from `μ` (IPOPT's value).
const KAPPA: f64 = 1e10;

/// The first barrier parameter. The cost gradient is scaled to at most `GRADIENT_SCALE`, so
/// this keeps the first iterates well inside.
const MU0: f64 = 3.0;

/// Below this barrier parameter the line search starts from the fraction-to-boundary step
/// (`FINAL_FRACTION_TO_BOUNDARY`) instead of α = 1, saving the halvings that the superlinear μ
/// update otherwise costs. (From the start, at every μ, it made iterates hug the boundary in the
/// early, non-convex phase: docs/mpc.md.)
const FINAL_PHASE_MU: f64 = 1e-4;
/// The fraction of each slack's distance to its bound that the final phase's first trial may
/// take (the line search still checks the true slacks).
const FINAL_FRACTION_TO_BOUNDARY: f64 = 0.99;

/// The duality gap `Σ λ_i s_i / γ`, relative to the objective, at which the interior point may
/// stop (with the dual tolerance met) before every `λ_i s_i` is below the absolute tolerance
/// (clarabel's `tol_gap_rel`): a constraint only just active at the optimum (its multiplier
/// tends to zero with its slack) halves both per Newton step, and the absolute test alone waits
/// for it.
const GAP_TOLERANCE_REL: f64 = 1e-8;

/// Iterations allowed past the scaled dual tolerance towards the stricter one (see
/// `interior_point_in`).
const EXTRA_ITERATIONS: u32 = 10;
/// The most the dual tolerance is tightened for a start deep in a keep-out (see
/// `interior_point_in`).
const DUAL_TIGHTENING_LIMIT: f64 = 1e-3;

/// The tolerance on the scaled dual residual `max |γ∇J + Jᵀλ|` (the cost gradient is scaled to
/// at most `GRADIENT_SCALE`, so this is 1e-8 relative).
const DUAL_TOLERANCE: f64 = 1e-6;
/// The tolerance on every complementarity product `λ_i s_i`; a tenth of it is the smallest
/// barrier parameter.
const COMPLEMENTARITY_TOLERANCE: f64 = 1e-8;
/// The largest entry of the cost's gradient at the start after scaling by γ (IPOPT's gradient
/// scaling).
const GRADIENT_SCALE: f64 = 100.0;
/// The regularisation added to the diagonal of `J Jᵀ` for the initial duals' least squares.
const GRAM_REGULARISATION: f64 = 1e-8;

/// The barrier problem counts as solved, and μ is decreased, when the dual residual and every
/// `|λ_i s_i − μ|` are at most this many μ.
const BARRIER_SOLVED: f64 = 10.0;
/// The barrier update `μ ← min(MU_FACTOR μ, μ^MU_POWER)`.
const MU_FACTOR: f64 = 0.1;
const MU_POWER: f64 = 1.5;

/// The most diagonal shifts the inertia correction tries on the convexified Newton matrix: none
/// first, then `FIRST_SHIFT` times its largest diagonal entry, growing `SHIFT_GROWTH`-fold.
const INERTIA_CORRECTIONS: usize = 8;
const FIRST_SHIFT: f64 = 1e-8;
const SHIFT_GROWTH: f64 = 100.0;

/// The most line-search trials (each halves the step).
const LINE_SEARCH_TRIALS: usize = 40;
/// The fraction of its value every slack must keep at a line-search trial.
const SLACK_KEPT: f64 = 0.005;
/// The Armijo test's fraction of the predicted decrease (the line search and the feasibility
/// restoration).
pub(super) const ARMIJO_FRACTION: f64 = 1e-4;
/// A step at most this, relative to the largest input (at least 1), at the smallest μ counts as
/// stagnation: converged to what double precision resolves.
const STAGNATION_STEP: f64 = 1e-13;
/// How far past the scaled dual tolerance the dual residual may be at a stagnated iterate.
const STAGNATION_DUAL_FACTOR: f64 = 100.0;
/// The fraction of its distance to zero each decreasing multiplier may move in one dual step.
const DUAL_FRACTION_TO_BOUNDARY: f64 = 0.995;

/// An extra start is abandoned when, at an iterate where its barrier problem counts as solved
/// (near the central path), its cost less this many times its duality gap `Σ λ_i s_i / γ` is
/// still above the incumbent's: the local optimum it is heading for is not below the best plan
/// so far (exact for a convex problem at factor 1; 2 keeps every best plan on the thirteen
/// problem files of docs/mpc.md, 1 lost one).
const ABANDON_GAP_FACTOR: f64 = 2.0;
/// From this barrier decrease on (the first ends the first barrier level), an extra start that
/// may merge along the line ([`Incumbent::merge_along_line`]) merges where the cost descends
/// along the straight line from its iterate to the incumbent's plan. At the first decrease the
/// same test lost three best plans on `track` (docs/mpc.md).
const LINE_MERGE_FROM_DECREASE: u32 = 2;
/// The points of that line, besides its ends, at which the cost is evaluated: 3 keeps every best
/// plan on the thirteen problem files of docs/mpc.md, 1 lost one (`shield`), 0 (the ends only)
/// lost 1–11 per file.
const LINE_MERGE_SAMPLES: u32 = 3;

/// The best plan so far, which an extra start ([`Starts::Sidesteps`](crate::Starts::Sidesteps))
/// merges with or is abandoned against.
#[derive(Debug, Clone, Copy)]
pub(super) struct Incumbent<'a> {
    /// Its inputs.
    pub(super) inputs: &'a [f64],
    /// An extra start whose iterate comes within this of `inputs`, input by input, merges.
    pub(super) merge_distance: f64,
    /// Its cost as the interior point measures it ([`Ended::Converged`]).
    pub(super) cost: f64,
    /// Whether an extra start also merges where, near its central path, the cost descends
    /// all along the straight line from its iterate to `inputs` (`LINE_MERGE_FROM_DECREASE`):
    /// the two are then taken to be in one basin. (Not for the reverse start: it runs only
    /// where the problem has shown a second local optimum.)
    pub(super) merge_along_line: bool,
}

/// How an interior-point solve that did not fail ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Ended {
    /// Converged (or stagnated at the smallest barrier parameter), at this cost (its quadratic
    /// part without constants plus the penalties: the measure an [`Incumbent`] keeps).
    Converged { cost: f64 },
    /// An extra start came within the merge distance of the incumbent or, `along_line`, the
    /// cost descends along the line to it ([`Incumbent::merge_along_line`]): `w.u` is the
    /// incumbent's plan.
    Merged { along_line: bool },
    /// An extra start that cannot end below the incumbent (`ABANDON_GAP_FACTOR`): no plan.
    Abandoned,
}

/// The stopping test: its dual tolerances and the first iteration that met the looser.
struct Stopping {
    /// `DUAL_TOLERANCE` on the scaled dual residual.
    dual_loose: f64,
    /// The same in the scale of the quadratic cost (see `interior_point_in`): at most as large.
    dual: f64,
    /// The first iteration that met the looser tolerance: the stricter one gets
    /// `EXTRA_ITERATIONS` more.
    loosely_converged_at: Option<u32>,
}

impl Stopping {
    /// Whether the iterate with the dual residual `dual_err`, the slacks `s` and the multipliers
    /// `lambda` is converged (`gamma` the cost scale, `cost` the cost): complementarity met in absolute
    /// terms, or the duality gap `Σ λ s / γ` small relative to the objective, with the stricter
    /// dual tolerance; or the looser one met for `EXTRA_ITERATIONS` iterations.
    #[inline(always)]
    fn converged(
        &mut self,
        iterations: u32,
        dual_err: f64,
        gamma: f64,
        cost: f64,
        s: &[f64],
        lambda: &[f64],
    ) -> bool {
        let tol = COMPLEMENTARITY_TOLERANCE;
        let (comp, comp_sum) = (s.iter().zip(lambda)).fold((0.0_f64, 0.0), |(a, sum), (s, l)| {
            (a.max(s * l), sum + s * l)
        });
        let gap_met = comp <= tol || comp_sum <= GAP_TOLERANCE_REL * gamma * cost.abs();
        if gap_met && dual_err <= self.dual {
            return true;
        }
        if comp <= tol && dual_err <= self.dual_loose {
            match self.loosely_converged_at {
                Some(first) if iterations >= first + EXTRA_ITERATIONS => return true,
                Some(_) => {}
                None => self.loosely_converged_at = Some(iterations),
            }
        }
        false
    }
}

/// The quadratic cost along the Newton direction, closed-form:
/// `q(α) = q + α gᵀΔu + α² ΔuᵀHΔu / 2`.
struct QuadraticAlong {
    value: f64,
    slope: f64,
    curvature: f64,
}

impl QuadraticAlong {
    #[inline(always)]
    fn at(&self, alpha: f64) -> f64 {
        self.value + alpha * self.slope + 0.5 * alpha * alpha * self.curvature
    }
}

/// The barrier function `B = γ J − μ Σ ln s` along the Newton direction: its value and slope at
/// `α = 0`, and the quadratic cost along the line.
struct BarrierLine {
    gamma: f64,
    mu: f64,
    value: f64,
    slope: f64,
    quadratic: QuadraticAlong,
}

impl FastMpc {
    /// In one pass over the constraints: the dual residual `w.rhs = γ ∇J + Σ_i λ_i ∇c_i`, and
    /// `w.grad_b = Σ_i ∇c_i / s_i` (the barrier's gradient is `γ ∇J + μ w.grad_b`).
    #[inline(always)]
    pub(super) fn dual_combinations(&self, d: Dims, gamma: f64, w: &mut Work) {
        let (nx, nu) = (d.nx, d.nu);
        // Lengths from `d` (the buffers' own): inline stores at the paper's sizes.
        let stage_len = (d.n + 1) * nx;
        w.stage_y[..stage_len].fill(0.0);
        w.stage_y_barrier[..stage_len].fill(0.0);
        w.input_y[..d.nv].fill(0.0);
        w.grad_b[..d.nv].fill(0.0);
        if self.planar.is_some() {
            // Lengths from `d`: constants at the paper's sizes (no bound checked at its
            // constant indices; `con_grad` holds two entries per ball only where every
            // constraint is a planar ball).
            let (stage_y, stage_y_barrier) = (
                &mut w.stage_y[..stage_len],
                &mut w.stage_y_barrier[..stage_len],
            );
            let (input_y, grad_b) = (&mut w.input_y[..d.nv], &mut w.grad_b[..d.nv]);
            let (lambda, inv_s) = (&w.lambda[..d.m], &w.inv_s[..d.m]);
            let con_grad = &w.con_grad[..2 * d.m];
            for_each_ball!(self, d, |i, _ball, ix| {
                let (y, y_barrier) = (lambda[i], inv_s[i]);
                let (target, target_barrier) = if ix.on_state {
                    (&mut *stage_y, &mut *stage_y_barrier)
                } else {
                    (&mut *input_y, &mut *grad_b)
                };
                for (at, g) in ix.at.into_iter().zip(&con_grad[2 * i..2 * i + 2]) {
                    target[at] += y * g;
                    target_barrier[at] += y_barrier * g;
                }
            });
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
            w.rhs[j] = gamma * w.cost.grad[j] + w.input_y[j];
        }
        self.map_stages(d, &w.stage_y, &mut w.rhs);
        self.map_stages(d, &w.stage_y_barrier, &mut w.grad_b);
    }

    /// The Newton matrix into `w.factor` (lower triangle):
    /// `γ ∇²J + Σ λ_i ∇²c_i + Jᵀ diag(λ/s) J`, with the penalties' negative curvature unless
    /// `convex`.
    #[inline(always)]
    pub(super) fn newton_matrix(&self, d: Dims, gamma: f64, convex: bool, w: &mut Work) {
        let (nx, nu, n, nv) = (d.nx, d.nu, d.n, d.nv);
        let nn = nx * nx;
        // The penalties' Hessians live in the position block; the rest of `M_k` starts at 0.
        // (The position indices differ whenever there are keep-outs: `MpcSpec::validate`.)
        let [px, py] = self.model.spec.position;
        let block = [px * nx + px, px * nx + py, py * nx + px, py * nx + py];
        w.stage_m[..(n + 1) * nn].fill(0.0);
        for k in 0..=n {
            let (h, hn) = (&w.cost.stage_hess[k * 4..], &w.cost.stage_hess_neg[k * 4..]);
            for (e, at) in block.into_iter().enumerate() {
                w.stage_m[k * nn + at] = if convex {
                    gamma * h[e]
                } else {
                    gamma * (h[e] + hn[e])
                };
            }
        }
        w.input_m[..n * nu * nu].fill(0.0);
        if self.planar.is_some() {
            let (stage_m, input_m) = (
                &mut w.stage_m[..(n + 1) * nn],
                &mut w.input_m[..n * nu * nu],
            );
            let (lambda, inv_s) = (&w.lambda[..d.m], &w.inv_s[..d.m]);
            let con_grad = &w.con_grad[..2 * d.m];
            for_each_ball!(self, d, |i, ball, ix| {
                let block = if ix.on_state {
                    &mut *stage_m
                } else {
                    &mut *input_m
                };
                let (ratio, curvature) = (lambda[i] * inv_s[i], lambda[i] * ball.inv_radius);
                let (g0, g1) = (con_grad[2 * i], con_grad[2 * i + 1]);
                let [a00, a01, a10, a11] = ix.block_at;
                block[a00] += ratio * g0 * g0;
                block[a01] += ratio * g0 * g1;
                block[a00] += curvature;
                block[a10] += ratio * g1 * g0;
                block[a11] += ratio * g1 * g1;
                block[a11] += curvature;
            });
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

    /// `w.du ← K⁻¹ w.du` with `K` in `w.factor` (overwritten by its factor); `false` if `K` is
    /// not numerically positive definite.
    #[inline(always)]
    pub(super) fn newton_solve(&self, d: Dims, w: &mut Work) -> bool {
        if d == PAPER_DIMS {
            cholesky_solve_fixed::<10>(&mut w.factor, &mut w.du)
        } else {
            cholesky_solve(&mut w.factor, d.nv, &mut w.du)
        }
    }

    /// The feasible primal–dual iteration from the strictly feasible `work.u`: every iterate keeps
    /// `c(U) + backoff < 0`, the line search is on the barrier function
    /// `B(U) = γ J(U) − μ Σ ln(−c(U) − backoff)` (γ scales the cost's gradient to at most 100, as
    /// IPOPT does), and the Newton direction with the primal–dual matrix is `−K⁻¹ ∇B`.
    pub(super) fn interior_point(
        &self,
        keep_outs: &[KeepOut],
        incumbent: Option<Incumbent<'_>>,
        w: &mut Work,
    ) -> Result<(Ended, u32), (SubproblemStatus, u32)> {
        let d = self.dims();
        if d != PAPER_DIMS {
            return self.interior_point_in(d, keep_outs, incumbent, w);
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && !portable_only() {
            // SAFETY: the CPU has AVX2 (detected just above), all the copy below may use.
            #[allow(unsafe_code)]
            return unsafe { self.interior_point_paper_avx2(keep_outs, incumbent, w) };
        }
        self.interior_point_in(PAPER_DIMS, keep_outs, incumbent, w)
    }

    /// The paper's sizes' copy of the iteration compiled for AVX2 (and AVX), chosen at run
    /// time where the CPU has it: 3–9 % faster solves, measured (the three-operand encodings,
    /// wider moves). The plans are the same to the bit as the default build's, since Rust never
    /// fuses a multiplication and an addition nor reorders a floating-point sum on its own
    /// (checked on the ten problem files of docs/mpc.md, "An AVX2 copy chosen at run time").
    ///
    /// # Safety
    /// Only on a CPU with AVX2.
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[target_feature(enable = "avx2")]
    unsafe fn interior_point_paper_avx2(
        &self,
        keep_outs: &[KeepOut],
        incumbent: Option<Incumbent<'_>>,
        w: &mut Work,
    ) -> Result<(Ended, u32), (SubproblemStatus, u32)> {
        self.interior_point_in(PAPER_DIMS, keep_outs, incumbent, w)
    }

    /// [`Self::interior_point`] for the sizes `d` (inlined, so that the paper's are constants).
    #[inline(always)]
    pub(super) fn interior_point_in(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        incumbent: Option<Incumbent<'_>>,
        w: &mut Work,
    ) -> Result<(Ended, u32), (SubproblemStatus, u32)> {
        let (nx, nv, m) = (d.nx, d.nv, d.m);
        let tol = COMPLEMENTARITY_TOLERANCE;
        self.simulate(d, &w.u, &mut w.x, &w.x0);
        // The quadratic cost's gradient at the start, for the dual tolerance below.
        let mut quad = self.quadratic(nv, &w.u, &mut w.cost);
        let quad_grad = max_abs(&w.cost.quad_grad);
        let mut cost = self.cost(d, keep_outs, &w.x, &mut w.cost, true, quad);
        let gamma = GRADIENT_SCALE / max_abs(&w.cost.grad).max(GRADIENT_SCALE);
        w.gamma = gamma;
        // The dual tolerance in the scale of the quadratic cost: when the keep-out penalties'
        // gradient at the start is orders larger (a start deep in a keep-out), γ is as much
        // smaller, and `DUAL_TOLERANCE` on γ∇J alone would accept points far from stationary
        // once the penalty has vanished.
        let tightening = gamma * quad_grad.max(GRADIENT_SCALE) / GRADIENT_SCALE;
        let mut stopping = Stopping {
            dual_loose: DUAL_TOLERANCE,
            dual: DUAL_TOLERANCE * tightening.clamp(DUAL_TIGHTENING_LIMIT, 1.0),
            loosely_converged_at: None,
        };
        let mut mu: f64 = MU0;
        let grads = Some(&mut w.con_grad[..]);
        self.slacks(d, &w.u, &w.x, &w.backoff, &mut w.s, grads);
        self.initial_duals(d, gamma, mu, w);
        let mut iterations = 0;
        let mut decreases = 0;
        loop {
            if iterations >= self.settings.max_newton_iterations {
                // The stricter tolerance out of reach: a point that meets the scaled one is
                // still a solution.
                return if stopping.loosely_converged_at.is_some() {
                    Ok((Ended::Converged { cost }, iterations))
                } else {
                    Err((SubproblemStatus::MaxIterations, iterations))
                };
            }
            iterations += 1;
            // Dual residual γ∇J + Jᵀλ and complementarity.
            self.dual_combinations(d, gamma, w);
            let dual_err = max_abs(&w.rhs[..nv]);
            if stopping.converged(iterations, dual_err, gamma, cost, &w.s[..m], &w.lambda[..m]) {
                return Ok((Ended::Converged { cost }, iterations));
            }
            let previous_mu = mu;
            mu = barrier_update(mu, dual_err, &w.s[..m], &w.lambda[..m]);
            if let Some(inc) = &incumbent
                && mu < previous_mu
            {
                let gap = (w.s[..m].iter().zip(&w.lambda[..m])).fold(0.0, |a, (s, l)| a + s * l);
                if cost - ABANDON_GAP_FACTOR * gap / gamma > inc.cost {
                    return Ok((Ended::Abandoned, iterations));
                }
                decreases += 1;
                if inc.merge_along_line
                    && decreases >= LINE_MERGE_FROM_DECREASE
                    && self.descends_along_line(d, keep_outs, inc.inputs, cost, quad, w)
                {
                    w.u.copy_from_slice(inc.inputs);
                    return Ok((Ended::Merged { along_line: true }, iterations));
                }
            }
            // ∇B = γ∇J + Jᵀ(μ/s); K = γ∇²J + Σ λ_i ∇²c_i + Jᵀ diag(λ/s) J.
            for j in 0..nv {
                w.grad_b[j] = gamma * w.cost.grad[j] + mu * w.grad_b[j];
            }
            if !self.newton_direction(d, gamma, w) {
                return Err((SubproblemStatus::NumericalError, iterations));
            }
            for v in w.du[..nv].iter_mut() {
                *v = -*v;
            }
            mat_vec(&self.hess_quad, nv, &w.du[..nv], &mut w.hdu[..nv]);
            let quadratic = QuadraticAlong {
                value: quad,
                slope: dot(&w.cost.quad_grad[..nv], &w.du[..nv]),
                curvature: dot(&w.du[..nv], &w.hdu[..nv]),
            };
            // The direction's states, and the dual direction.
            w.dx[..nx].fill(0.0);
            self.simulate_from(d, &w.du, &mut w.dx);
            let alpha_max = self.dual_direction(d, mu, w);
            let line = BarrierLine {
                gamma,
                mu,
                value: gamma * cost - mu * log_sum(&w.s[..m]),
                slope: dot(&w.grad_b[..nv], &w.du[..nv]),
                quadratic,
            };
            let first_trial = if mu <= FINAL_PHASE_MU {
                alpha_max
            } else {
                1.0_f64
            };
            let Some(alpha) = self.line_search(d, keep_outs, &line, first_trial, w) else {
                return Err((SubproblemStatus::InsufficientProgress, iterations));
            };
            let step = alpha * max_abs(&w.du[..nv]);
            std::mem::swap(&mut w.u, &mut w.u_try);
            std::mem::swap(&mut w.x, &mut w.x_try);
            // An extra start whose iterate has come within the merge distance of the best plan
            // so far, input by input, is taken to end there: stop it, returning that plan.
            if let Some(inc) = &incumbent {
                let (plan, distance) = (inc.inputs, inc.merge_distance);
                let within = (w.u[..nv].iter().zip(&plan[..nv]))
                    .fold(true, |all, (a, b)| all & ((a - b).abs() <= distance));
                if within {
                    w.u.copy_from_slice(plan);
                    return Ok((Ended::Merged { along_line: false }, iterations));
                }
            }
            // Stagnation at the smallest barrier parameter.
            if step <= STAGNATION_STEP * max_abs(&w.u[..nv]).max(1.0)
                && mu <= tol
                && dual_err <= STAGNATION_DUAL_FACTOR * stopping.dual_loose
            {
                return Ok((Ended::Converged { cost }, iterations));
            }
            dual_step(m, w);
            quad = line.quadratic.at(alpha);
            for (g, h) in w.cost.quad_grad[..nv].iter_mut().zip(&w.hdu[..nv]) {
                *g += alpha * h;
            }
            cost = self.cost(d, keep_outs, &w.x, &mut w.cost, true, quad);
            std::mem::swap(&mut w.s, &mut w.s_try);
            std::mem::swap(&mut w.con_grad, &mut w.con_grad_try);
            safeguard_multipliers(m, mu, w);
        }
    }

    /// Whether the cost descends along the straight line from the iterate `w.u` (its cost
    /// `cost`, quadratic part `quad`, gradient of that in `w.cost.quad_grad`) to `plan`: at
    /// `LINE_MERGE_SAMPLES` points evenly between them and at `plan`, each no higher than the
    /// one before. The line lies inside the hard constraints (they are convex). Uses `w.du`,
    /// `w.hdu`, `w.u_try` and `w.x_try` as scratch (the iteration writes them before it reads
    /// them); the quadratic part along the line is closed-form.
    #[inline(always)]
    fn descends_along_line(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        plan: &[f64],
        cost: f64,
        quad: f64,
        w: &mut Work,
    ) -> bool {
        let nv = d.nv;
        for ((step, p), u) in w.du[..nv].iter_mut().zip(&plan[..nv]).zip(&w.u[..nv]) {
            *step = p - u;
        }
        mat_vec(&self.hess_quad, nv, &w.du[..nv], &mut w.hdu[..nv]);
        let quadratic = QuadraticAlong {
            value: quad,
            slope: dot(&w.cost.quad_grad[..nv], &w.du[..nv]),
            curvature: dot(&w.du[..nv], &w.hdu[..nv]),
        };
        let mut previous = cost;
        for i in 1..=LINE_MERGE_SAMPLES + 1 {
            let t = f64::from(i) / f64::from(LINE_MERGE_SAMPLES + 1);
            for ((trial, u), step) in w.u_try[..nv].iter_mut().zip(&w.u[..nv]).zip(&w.du[..nv]) {
                *trial = u + t * step;
            }
            self.simulate(d, &w.u_try, &mut w.x_try, &w.x0);
            let at = self.cost(d, keep_outs, &w.x_try, &mut w.cost, false, quadratic.at(t));
            // A NaN (incomparable) ends the test too.
            if at
                .partial_cmp(&previous)
                .is_none_or(std::cmp::Ordering::is_gt)
            {
                return false;
            }
            previous = at;
        }
        true
    }

    /// The initial duals: the least-squares multipliers of the scaled cost gradient
    /// (argmin ‖γ∇J + Jᵀλ‖), kept at least μ/s, so that the first Newton matrices already
    /// carry the curvature of the constraints the cost pushes against:
    /// `λ = (J Jᵀ + GRAM_REGULARISATION I)⁻¹ J (−γ∇J)`, in the preallocated buffers; and `1 / s`.
    #[inline(always)]
    fn initial_duals(&self, d: Dims, gamma: f64, mu: f64, w: &mut Work) {
        let (nv, m) = (d.nv, d.m);
        self.jacobian(&w.con_grad, &mut w.jac);
        for i in 0..m {
            let row_i = &w.jac[i * nv..(i + 1) * nv];
            w.multipliers[i] = -gamma * dot(row_i, &w.cost.grad);
            for j in 0..=i {
                let v = dot(row_i, &w.jac[j * nv..(j + 1) * nv]);
                w.gram[i * m + j] = if i == j { v + GRAM_REGULARISATION } else { v };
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
    }

    /// The Newton direction `w.du = K⁻¹ ∇B` (`∇B` in `w.grad_b`) with inertia correction: the
    /// exact Newton matrix if it is positive definite, else the matrix without the penalties'
    /// negative curvature (Gauss–Newton in the keep-outs, positive semidefinite), regularised
    /// only if that still fails. `false` when every try failed.
    #[inline(always)]
    fn newton_direction(&self, d: Dims, gamma: f64, w: &mut Work) -> bool {
        let nv = d.nv;
        self.newton_matrix(d, gamma, false, w);
        w.du[..nv].copy_from_slice(&w.grad_b[..nv]);
        if self.newton_solve(d, w) {
            return true;
        }
        self.newton_matrix(d, gamma, true, w);
        w.kkt.copy_from_slice(&w.factor);
        let diag_max = (0..nv).fold(1.0_f64, |a, j| a.max(w.kkt[j * nv + j].abs()));
        let mut delta = 0.0;
        for _ in 0..INERTIA_CORRECTIONS {
            w.factor.copy_from_slice(&w.kkt);
            for j in 0..nv {
                w.factor[j * nv + j] += delta;
            }
            w.du[..nv].copy_from_slice(&w.grad_b[..nv]);
            if self.newton_solve(d, w) {
                return true;
            }
            delta = if delta == 0.0 {
                FIRST_SHIFT * diag_max
            } else {
                delta * SHIFT_GROWTH
            };
        }
        false
    }

    /// The dual direction `Δλ = diag(λ/s) J Δu + μ/s − λ` into `w.dlambda` (`Δu` in `w.du`, its
    /// states in `w.dx`), and the final phase's first trial: the largest step that keeps every
    /// linearised slack at least `1 − FINAL_FRACTION_TO_BOUNDARY` of its value (the μ update
    /// there asks active slacks to shrink by up to ~1000×, which halving from α = 1 reaches one
    /// halving per iteration).
    #[inline(always)]
    fn dual_direction(&self, d: Dims, mu: f64, w: &mut Work) -> f64 {
        let m = d.m;
        let mut alpha_max = 1.0_f64;
        if self.planar.is_some() {
            let stage_len = (d.n + 1) * d.nx;
            let (con_grad, dx, du) = (&w.con_grad[..2 * m], &w.dx[..stage_len], &w.du[..d.nv]);
            let (lambda, inv_s, s) = (&w.lambda[..m], &w.inv_s[..m], &w.s[..m]);
            let dlambda = &mut w.dlambda[..m];
            for_each_ball!(self, d, |i, _ball, ix| {
                let dv = if ix.on_state { dx } else { du };
                let mut jd = 0.0;
                jd += con_grad[2 * i] * dv[ix.at[0]];
                jd += con_grad[2 * i + 1] * dv[ix.at[1]];
                let bound;
                (dlambda[i], bound) = constraint_dual_direction(lambda[i], inv_s[i], s[i], mu, jd);
                alpha_max = alpha_max.min(bound);
            });
        } else {
            for (i, con) in self.constraints.iter().enumerate() {
                let dv = self.local(d, con, &w.dx, &w.du);
                let mut jd = 0.0;
                for j in con.span.0..con.span.1 {
                    jd += w.con_grad[j] * dv[self.con_idx[j]];
                }
                let bound;
                (w.dlambda[i], bound) =
                    constraint_dual_direction(w.lambda[i], w.inv_s[i], w.s[i], mu, jd);
                alpha_max = alpha_max.min(bound);
            }
        }
        alpha_max
    }

    /// Backtracking from `alpha` on the barrier function along `line`: the first step whose
    /// trial (into `w.u_try`, `w.x_try`, its slacks and their gradients into `w.s_try`,
    /// `w.con_grad_try`) keeps `SLACK_KEPT` of every slack and passes the Armijo test; `None`
    /// after `LINE_SEARCH_TRIALS` halvings.
    #[inline(always)]
    fn line_search(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        line: &BarrierLine,
        mut alpha: f64,
        w: &mut Work,
    ) -> Option<f64> {
        let (m, nv, stage_len) = (d.m, d.nv, (d.n + 1) * d.nx);
        for _ in 0..LINE_SEARCH_TRIALS {
            // Lengths from `d` (the buffers' own): unrolled at the paper's sizes.
            let (u, du) = (&w.u[..nv], &w.du[..nv]);
            for ((t, v), dv) in w.u_try[..nv].iter_mut().zip(u).zip(du) {
                *t = v + alpha * dv;
            }
            let (x, dx) = (&w.x[..stage_len], &w.dx[..stage_len]);
            for ((t, v), dv) in w.x_try[..stage_len].iter_mut().zip(x).zip(dx) {
                *t = v + alpha * dv;
            }
            // With the gradients: the accepted trial's are the next iterate's.
            let grads = Some(&mut w.con_grad_try[..]);
            self.slacks(d, &w.u_try, &w.x_try, &w.backoff, &mut w.s_try, grads);
            // Every slack keeps its fraction (a fold, not an early exit: no data-dependent
            // branch per constraint).
            let interior = (w.s_try[..m].iter().zip(&w.s[..m]))
                .fold(true, |all, (t, s)| all & (*t >= SLACK_KEPT * s));
            if interior {
                let quad = line.quadratic.at(alpha);
                let c_try = self.cost(d, keep_outs, &w.x_try, &mut w.cost, false, quad);
                if line.gamma * c_try - line.mu * log_sum(&w.s_try[..m])
                    <= line.value + ARMIJO_FRACTION * alpha * line.slope.min(0.0)
                {
                    return Some(alpha);
                }
            }
            alpha *= 0.5;
        }
        None
    }
}

/// Whether this thread solves with the portable copy of the iteration only (tests compare the
/// copies; outside tests always false).
#[cfg(all(target_arch = "x86_64", not(test)))]
#[inline(always)]
fn portable_only() -> bool {
    false
}

#[cfg(all(target_arch = "x86_64", test))]
thread_local! {
    pub(crate) static PORTABLE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

#[cfg(all(target_arch = "x86_64", test))]
fn portable_only() -> bool {
    PORTABLE_ONLY.get()
}

/// One constraint's dual direction `Δλ_i` from its slope `jd = ∇c_i · Δ` along the direction,
/// and the largest step that keeps `FINAL_FRACTION_TO_BOUNDARY` of its slack: only where the
/// slope is positive, branch-free (its sign is data): a slope ≤ 0 (never −0.0: the sums start
/// from +0.0) or NaN divides by +0.0, giving +∞.
#[inline(always)]
fn constraint_dual_direction(lambda: f64, inv_s: f64, s: f64, mu: f64, jd: f64) -> (f64, f64) {
    (
        (lambda * jd + mu) * inv_s - lambda,
        FINAL_FRACTION_TO_BOUNDARY * s / jd.max(0.0),
    )
}

/// The monotone barrier update: μ decreased (to at most a tenth of the complementarity
/// tolerance) as long as the barrier problem counts as solved at the iterate (`s`, `λ`, the
/// dual residual `dual_err`).
#[inline(always)]
fn barrier_update(mut mu: f64, dual_err: f64, s: &[f64], lambda: &[f64]) -> f64 {
    let tol = COMPLEMENTARITY_TOLERANCE;
    loop {
        let comp_mu = (s.iter().zip(lambda)).fold(0.0_f64, |a, (s, l)| a.max((s * l - mu).abs()));
        if dual_err.max(comp_mu) <= BARRIER_SOLVED * mu && mu > tol / 10.0 {
            mu = (MU_FACTOR * mu).min(mu.powf(MU_POWER)).max(tol / 10.0);
        } else {
            return mu;
        }
    }
}

/// The dual step along `w.dlambda`: the largest keeping `1 − DUAL_FRACTION_TO_BOUNDARY` of
/// every decreasing multiplier, branch-free: `0.995 λ / (−Δλ)` is `−0.995 λ / Δλ` to the bit,
/// and a Δλ ≥ 0 divides by a positive floor (the ratio is then above 1: λ ≥ μ / (κ s) is far
/// above the floor).
#[inline(always)]
fn dual_step(m: usize, w: &mut Work) {
    let alpha_d = (w.lambda[..m].iter().zip(&w.dlambda[..m]))
        .map(|(l, dl)| DUAL_FRACTION_TO_BOUNDARY * l / (-dl).max(f64::MIN_POSITIVE))
        .fold(1.0_f64, f64::min);
    for (l, dl) in w.lambda[..m].iter_mut().zip(&w.dlambda[..m]) {
        *l += alpha_d * dl;
    }
}

/// `1 / s` at the new iterate, and each `λ_i s_i` kept within a factor `KAPPA` of μ (IPOPT's
/// safeguard).
#[inline(always)]
fn safeguard_multipliers(m: usize, mu: f64, w: &mut Work) {
    for ((inv_s, s), l) in (w.inv_s[..m].iter_mut().zip(&w.s[..m])).zip(&mut w.lambda[..m]) {
        *inv_s = 1.0 / s;
        let mu_s = mu * *inv_s;
        *l = l.clamp(mu_s * (1.0 / KAPPA), KAPPA * mu_s);
    }
}
