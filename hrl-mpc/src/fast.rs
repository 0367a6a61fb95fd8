//! The fast path for small problems: a condensed primal–dual interior-point method on the
//! original (non-convex) problem.
//!
//! The states are eliminated (`x_k = A^k x_0 + S_k U`, `U = (u_0, …, u_{N−1})`), so the unknowns
//! are the `N·n_u` inputs alone (10 for the paper's problem). For a penalty power `q > 1` the
//! optimal slack of a keep-out is `ξ = max(0, margin² − f(p_k))` in closed form, so every soft
//! keep-out becomes the smooth hinge-power penalty `w·(ξ/ε)^q` of the inputs. Hard norm balls
//! `‖G U + h‖ ≤ r` and boxes are inequality constraints handled by a primal–dual barrier with
//! slacks (infeasible start), exact Hessians, a dense Cholesky of the small Newton matrix with
//! inertia correction (the penalties are non-convex), and a backtracking line search on a
//! barrier merit function.
//!
//! It returns the same [`MpcSolution`] as [`ClarabelMpc`](crate::ClarabelMpc), and the same
//! guarantees: plans are re-simulated exactly and checked against every hard constraint; a
//! solve that does not converge, or whose plan fails the check, is a
//! [`MpcStatus::Fallback`] (the [`Mpc`](crate::Mpc) front end then asks clarabel).

#![allow(clippy::needless_range_loop)] // step-indexed maths reads better with indices

use nalgebra::{DMatrix, DVector};

use crate::MpcStats;
use crate::error::MpcError;
use crate::plan::Model;
use crate::problem::{
    Convergence, KeepOut, KeepOutGeometry, MpcInput, MpcSolution, MpcStatus, SolveFailure,
    SubproblemStatus,
};
use crate::spec::{HardConstraint, MpcSpec, Objective};

/// Why a spec cannot use the fast path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unsupported(pub String);

/// A norm-ball constraint `‖G U + h‖ ≤ r`, normalised as `(‖G U + h‖² − r²) / (2 r) ≤ 0`.
#[derive(Debug, Clone)]
struct Ball {
    g: DMatrix<f64>,
    gtg: DMatrix<f64>,
    radius: f64,
    /// For state balls: step and the state indices and centre (h = x̄_k[idx] − centre).
    state: Option<(usize, Vec<usize>, Vec<f64>)>,
    h: DVector<f64>,
}

/// A linear constraint `aᵀ U + offset ≤ 0`.
#[derive(Debug, Clone)]
struct Linear {
    a: DVector<f64>,
    /// `(step, state index, sign, bound)` for state boxes (offset depends on x̄), or the
    /// constant offset for input boxes.
    state: Option<(usize, usize, f64, f64)>,
    offset: f64,
}

/// The fast backend for one spec. Build once, solve many times.
#[derive(Debug, Clone)]
pub struct FastMpc {
    model: Model,
    nv: usize,
    /// `A^k`, k = 0..=N.
    powers: Vec<DMatrix<f64>>,
    /// `S_k` (n_x × nv), k = 0..=N.
    sens: Vec<DMatrix<f64>>,
    /// Hessian of the quadratic cost (constant).
    hess_quad: DMatrix<f64>,
    balls: Vec<Ball>,
    linears: Vec<Linear>,
    /// Position rows of `S_k` (2 × nv), k = 0..=N.
    pos_sens: Vec<DMatrix<f64>>,
    previous_inputs: Option<Vec<f64>>,
    stats: MpcStats,
    max_iterations: u32,
}

/// Free response and per-solve data.
struct Data {
    /// `x̄_k = A^k x_0`, k = 0..=N.
    free: Vec<DVector<f64>>,
    /// Gradient of the quadratic cost at `U = 0`.
    grad0: DVector<f64>,
}

/// Values of one evaluation at `U`.
struct Eval {
    cost: f64,
    grad: DVector<f64>,
    /// Full Hessian (may be indefinite).
    hess: DMatrix<f64>,
    /// The positive semidefinite part of the Hessian (negative curvature of the keep-outs left
    /// out): the fallback when the full one cannot be factorised.
    hess_convex: DMatrix<f64>,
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
        let [px, py] = model.spec.position;
        let pos_sens = sens
            .iter()
            .map(|s| {
                let mut p = DMatrix::zeros(2, nv);
                p.row_mut(0).copy_from(&s.row(px));
                p.row_mut(1).copy_from(&s.row(py));
                p
            })
            .collect();
        let mut hess_quad = DMatrix::zeros(nv, nv);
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
                let stage = output.transpose() * output_weight * output;
                for s in sens.iter().take(n).skip(1) {
                    hess_quad += 2.0 * s.transpose() * &stage * s;
                }
                if let Some(t) = terminal_weight {
                    let terminal = output.transpose() * t * output;
                    hess_quad += 2.0 * sens[n].transpose() * terminal * &sens[n];
                }
            }
            Objective::Shielding {
                first_input_weight,
                input_weight,
            } => {
                add_input_block(&mut hess_quad, 0, first_input_weight);
                for k in 1..n {
                    add_input_block(&mut hess_quad, k, input_weight);
                }
            }
        }
        let mut balls = Vec::new();
        let mut linears = Vec::new();
        let select_input = |k: usize, i: usize| {
            let mut row = DVector::zeros(nv);
            row[k * nu + i] = 1.0;
            row
        };
        for h in &model.spec.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    for k in 0..n {
                        let mut g = DMatrix::zeros(nu, nv);
                        for i in 0..nu {
                            g[(i, k * nu + i)] = 1.0;
                        }
                        balls.push(Ball {
                            gtg: g.transpose() * &g,
                            g,
                            radius: *max,
                            state: None,
                            h: DVector::zeros(nu),
                        });
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for k in 1..=n {
                        let g = sens[k].select_rows(indices.iter());
                        balls.push(Ball {
                            gtg: g.transpose() * &g,
                            g,
                            radius: *radius,
                            state: Some((k, indices.clone(), center.clone())),
                            h: DVector::zeros(indices.len()),
                        });
                    }
                }
                HardConstraint::InputBox { lower, upper } => {
                    for k in 0..n {
                        for (i, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                            if hi.is_finite() {
                                linears.push(Linear {
                                    a: select_input(k, i),
                                    state: None,
                                    offset: -hi,
                                });
                            }
                            if lo.is_finite() {
                                linears.push(Linear {
                                    a: -select_input(k, i),
                                    state: None,
                                    offset: *lo,
                                });
                            }
                        }
                    }
                }
                HardConstraint::StateBox { lower, upper } => {
                    for k in 1..=n {
                        for (i, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                            let row = sens[k].row(i).transpose();
                            if hi.is_finite() {
                                linears.push(Linear {
                                    a: row.clone(),
                                    state: Some((k, i, 1.0, *hi)),
                                    offset: 0.0,
                                });
                            }
                            if lo.is_finite() {
                                linears.push(Linear {
                                    a: -row,
                                    state: Some((k, i, -1.0, *lo)),
                                    offset: 0.0,
                                });
                            }
                        }
                    }
                }
            }
        }
        let max_iterations = model.spec.settings.solver_max_iterations.max(50);
        Ok(Self {
            model,
            nv,
            powers,
            sens,
            hess_quad,
            balls,
            linears,
            pos_sens,
            previous_inputs: None,
            stats: MpcStats::default(),
            max_iterations,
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

    /// Lifetime counters (`linearisations` counts Newton iterations here).
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// Forgets the previous plan.
    pub fn reset(&mut self) {
        self.previous_inputs = None;
    }

    fn data(&self, input: &MpcInput<'_>) -> Data {
        let (nx, n) = (self.model.nx, self.model.n);
        let x0 = DVector::from_column_slice(input.initial_state);
        let free: Vec<DVector<f64>> = self.powers.iter().map(|p| p * &x0).collect();
        let mut grad0 = DVector::zeros(self.nv);
        match &self.model.spec.objective {
            Objective::Tracking {
                output,
                output_weight,
                terminal_weight,
                ..
            } => {
                let target = DVector::from_column_slice(input.reference);
                for k in 1..n {
                    let err = output * &free[k] - &target;
                    grad0 +=
                        2.0 * self.sens[k].transpose() * output.transpose() * output_weight * err;
                }
                if let Some(t) = terminal_weight {
                    let err = output * &free[n] - &target;
                    grad0 += 2.0 * self.sens[n].transpose() * output.transpose() * t * err;
                }
            }
            Objective::Shielding {
                first_input_weight, ..
            } => {
                let u_ref = DVector::from_column_slice(input.reference);
                let g = -2.0 * first_input_weight * u_ref;
                grad0.rows_mut(0, g.len()).copy_from(&g);
            }
        }
        debug_assert_eq!(free[0].len(), nx);
        Data { free, grad0 }
    }

    /// Cost (quadratic part without constants, plus penalties on k = 1..N), gradient, Hessians.
    fn evaluate(&self, data: &Data, keep_outs: &[KeepOut], u: &DVector<f64>) -> Eval {
        let hu = &self.hess_quad * u;
        let mut cost = 0.5 * u.dot(&hu) + data.grad0.dot(u);
        let mut grad = hu + &data.grad0;
        let mut hess = self.hess_quad.clone();
        let mut hess_convex = self.hess_quad.clone();
        let [px, py] = self.model.spec.position;
        for ko in keep_outs {
            let class = &self.model.spec.keep_outs[ko.class];
            let (w, eps, q) = (
                class.penalty.weight,
                class.penalty.scale,
                class.penalty.power,
            );
            let m2 = class.margin * class.margin;
            for k in 1..=self.model.n {
                let ps = &self.pos_sens[k];
                let pv = ps * u;
                let p = [data.free[k][px] + pv[0], data.free[k][py] + pv[1]];
                let (f, gp) = ko.geometry.value_and_gradient(k, p);
                let xi = m2 - f;
                if xi <= 0.0 {
                    continue;
                }
                let t = xi / eps;
                cost += w * t.powf(q);
                // ∇f in U, then the chain rule through ξ = m² − f.
                let gf = ps.transpose() * nalgebra::Vector2::new(gp[0], gp[1]);
                let d1 = w * q * t.powf(q - 1.0) / eps; // dφ/dξ
                let d2 = w * q * (q - 1.0) * t.powf(q - 2.0) / (eps * eps); // d²φ/dξ²
                grad -= d1 * &gf;
                let outer = &gf * gf.transpose();
                hess += d2 * &outer;
                hess_convex += d2 * &outer;
                // −dφ/dξ · ∇²f, with ∇²_p f = 2 I for points (the exact value), 2 n nᵀ for shapes.
                let hp = match &ko.geometry {
                    KeepOutGeometry::Shape { .. } => {
                        let norm = gp[0].hypot(gp[1]).max(1e-12);
                        let n = nalgebra::Vector2::new(gp[0] / norm, gp[1] / norm);
                        2.0 * n * n.transpose()
                    }
                    _ => 2.0 * nalgebra::Matrix2::identity(),
                };
                hess -= d1 * ps.transpose() * hp * ps;
            }
        }
        Eval {
            cost,
            grad,
            hess,
            hess_convex,
        }
    }

    /// Constraint values `c(U)` (normalised), their gradients (rows) and the λ-weighted Hessian.
    fn constraints(
        &self,
        u: &DVector<f64>,
        lambda: Option<&DVector<f64>>,
        values: &mut DVector<f64>,
        jac: &mut DMatrix<f64>,
        hess: &mut DMatrix<f64>,
    ) {
        hess.fill(0.0);
        for (i, ball) in self.balls.iter().enumerate() {
            let r = &ball.g * u + &ball.h;
            let scale = 1.0 / (2.0 * ball.radius);
            values[i] = (r.norm_squared() - ball.radius * ball.radius) * scale;
            let g = 2.0 * scale * ball.g.transpose() * r;
            jac.row_mut(i).copy_from(&g.transpose());
            if let Some(l) = lambda {
                *hess += (2.0 * scale * l[i]) * &ball.gtg;
            }
        }
        let nb = self.balls.len();
        for (j, lin) in self.linears.iter().enumerate() {
            values[nb + j] = lin.a.dot(u) + lin.offset;
            jac.row_mut(nb + j).copy_from(&lin.a.transpose());
        }
    }

    /// Solves one MPC problem.
    ///
    /// # Errors
    /// Bad input only, as [`ClarabelMpc::solve`](crate::ClarabelMpc::solve).
    pub fn solve(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        self.model.check_input(input)?;
        let (nx, nu, n) = (self.model.nx, self.model.nu, self.model.n);
        self.stats.solves += 1;
        // Per-solve constraint offsets from the free response.
        let data = self.data(input);
        for ball in &mut self.balls {
            if let Some((k, idx, center)) = &ball.state {
                for (j, (&i, c)) in idx.iter().zip(center).enumerate() {
                    ball.h[j] = data.free[*k][i] - c;
                }
            }
        }
        for lin in &mut self.linears {
            if let Some((k, i, sign, bound)) = lin.state {
                lin.offset = sign * (data.free[k][i] - bound);
            }
        }
        let m = self.balls.len() + self.linears.len();
        let hard_backoff = self.model.spec.settings.hard_backoff;
        // State constraints are tightened by the back-off; input constraints are met exactly by
        // projecting the inputs afterwards.
        let backoff = DVector::from_iterator(
            m,
            self.balls
                .iter()
                .map(|b| b.state.is_some())
                .chain(self.linears.iter().map(|l| l.state.is_some()))
                .map(|is_state| if is_state { hard_backoff } else { 0.0 }),
        );
        // The first strictly feasible start among: the warm start (or zero inputs), the same
        // shrunk into the input constraints' interior, the braking plan.
        let first = self
            .model
            .initial_inputs(input.warm_start, self.previous_inputs.as_deref());
        let brake = self.model.fallback_inputs(input.initial_state);
        let candidates = [
            first.clone(),
            first.iter().map(|v| 0.98 * v).collect(),
            brake.iter().map(|v| 0.98 * v).collect(),
        ];
        let mut c = DVector::zeros(m);
        let mut jac = DMatrix::zeros(m, self.nv);
        let mut hc = DMatrix::zeros(self.nv, self.nv);
        let start = candidates.into_iter().map(DVector::from_vec).find(|u| {
            self.constraints(u, None, &mut c, &mut jac, &mut hc);
            (&c + &backoff).iter().all(|v| *v < -1e-12)
        });
        let outcome = match start {
            Some(u) => self.interior_point(&data, input.keep_outs, u, &backoff),
            None => Err((SubproblemStatus::PrimalInfeasible, 0)),
        };
        let mut iterations = 0;
        let (status, mut inputs) = match outcome {
            Ok((u, its)) => {
                iterations = its;
                (MpcStatus::Solved, u.as_slice().to_vec())
            }
            Err((status, its)) => {
                iterations = iterations.max(its);
                (
                    MpcStatus::Fallback(SolveFailure::Subproblem(status)),
                    Vec::new(),
                )
            }
        };
        let mut states = Vec::with_capacity((n + 1) * nx);
        let mut status = status;
        if status.has_plan() {
            self.model.project_inputs(&mut inputs);
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            let violation = self.model.hard_violation(&inputs, &states);
            if violation > self.model.spec.settings.feasibility_check_tolerance {
                status = MpcStatus::Fallback(SolveFailure::HardConstraintViolation { violation });
            }
        }
        if !status.has_plan() {
            inputs = self.model.fallback_inputs(input.initial_state);
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            self.stats.fallbacks += 1;
        } else {
            self.stats.solved += 1;
        }
        self.stats.solver_iterations += u64::from(iterations);
        self.stats.linearisations += u64::from(iterations);
        let (objective, max_slack) = self.model.true_objective(input, &inputs, &states);
        self.previous_inputs = status.has_plan().then(|| inputs.clone());
        debug_assert_eq!(inputs.len(), n * nu);
        Ok(MpcSolution {
            status,
            inputs,
            states,
            objective,
            max_slack,
            linearisations: 1,
            solver_iterations: iterations,
            retries: 0,
            tightenings: 0,
            horizon: n,
            converged_by: status.has_plan().then_some(Convergence::StepBelowTolerance),
        })
    }

    /// The primal–dual interior-point iteration from a strictly feasible `u` (feasible
    /// variant: every iterate keeps `c(U) + backoff < 0`, the line search is on the barrier
    /// function `B(U) = J(U) − μ Σ ln(−c(U) − backoff)`, and the Newton direction with the
    /// primal–dual matrix is `−K⁻¹ ∇B`).
    fn interior_point(
        &self,
        data: &Data,
        keep_outs: &[KeepOut],
        mut u: DVector<f64>,
        backoff: &DVector<f64>,
    ) -> Result<(DVector<f64>, u32), (SubproblemStatus, u32)> {
        let nv = self.nv;
        let m = self.balls.len() + self.linears.len();
        let mut c = DVector::zeros(m);
        let mut jac = DMatrix::zeros(m, nv);
        let mut hc = DMatrix::zeros(nv, nv);
        self.constraints(&u, None, &mut c, &mut jac, &mut hc);
        let mut s = -(&c + backoff);
        if s.iter().any(|v| *v <= 0.0) {
            return Err((SubproblemStatus::PrimalInfeasible, 0));
        }
        // Gradient-based scaling of the cost (as IPOPT does): the barrier parameter and the
        // tolerances then mean the same on every problem.
        let raw = self.evaluate(data, keep_outs, &u);
        let gamma = 100.0 / raw.grad.amax().max(100.0);
        let scaled = |mut e: Eval| {
            e.cost *= gamma;
            e.grad *= gamma;
            e.hess *= gamma;
            e.hess_convex *= gamma;
            e
        };
        let mut eval = scaled(raw);
        let mut mu: f64 = 0.1;
        let mut lambda = s.map(|si| mu / si);
        let mut iterations = 0;
        let mut c_try = DVector::zeros(m);
        let mut jac_try = DMatrix::zeros(m, nv);
        let mut hc_try = DMatrix::zeros(nv, nv);
        let tol = 1e-8;
        while iterations < self.max_iterations {
            iterations += 1;
            self.constraints(&u, Some(&lambda), &mut c, &mut jac, &mut hc);
            s = -(&c + backoff);
            let r_d = &eval.grad + jac.transpose() * &lambda;
            let comp = s.component_mul(&lambda);
            let dual_err = r_d.amax();
            if dual_err.max(comp.amax()) <= tol {
                return Ok((u, iterations));
            }
            // Monotone barrier update: decrease μ once the barrier problem is solved well enough.
            while dual_err.max(comp.add_scalar(-mu).amax()) <= 10.0 * mu && mu > tol / 10.0 {
                mu = (0.2 * mu).min(mu.powf(1.5)).max(tol / 10.0);
            }
            if std::env::var_os("HRL_TRACE").is_some() {
                eprintln!(
                    "it {iterations} cost {:.9e} |rd| {dual_err:.3e} mu {mu:.3e} comp {:.3e} min s {:.3e} max lam {:.3e}",
                    eval.cost / gamma,
                    comp.amax(),
                    s.min(),
                    lambda.amax()
                );
            }
            let d = lambda.component_div(&s);
            let mut jd = jac.clone();
            for (i, mut row) in jd.row_iter_mut().enumerate() {
                row *= d[i].sqrt();
            }
            let jtdj = jd.transpose() * &jd;
            let barrier_weights = s.map(|si| mu / si);
            let grad_b = &eval.grad + jac.transpose() * &barrier_weights;
            let mut du = None;
            for h in [&eval.hess, &eval.hess_convex] {
                let k = h + &hc + &jtdj;
                let mut delta = 0.0;
                for _ in 0..8 {
                    let mut kk = k.clone();
                    for i in 0..nv {
                        kk[(i, i)] += delta;
                    }
                    if let Some(chol) = kk.cholesky() {
                        du = Some(-chol.solve(&grad_b));
                        break;
                    }
                    delta = if delta == 0.0 {
                        1e-8 * k.diagonal().amax().max(1.0)
                    } else {
                        delta * 100.0
                    };
                }
                if du.is_some() {
                    break;
                }
            }
            let Some(du) = du else {
                return Err((SubproblemStatus::NumericalError, iterations));
            };
            let dlambda = d.component_mul(&(&jac * &du)) + &barrier_weights - &lambda;
            let slope = grad_b.dot(&du);
            let barrier =
                |cost: f64, s: &DVector<f64>| cost - mu * s.iter().map(|v| v.ln()).sum::<f64>();
            let b0 = barrier(eval.cost, &s);
            // Fraction to the boundary, then backtracking on the barrier function.
            let mut alpha = 1.0_f64;
            let mut accepted = None;
            for _ in 0..40 {
                let u_try = &u + alpha * &du;
                self.constraints(&u_try, None, &mut c_try, &mut jac_try, &mut hc_try);
                let s_try = -(&c_try + backoff);
                if s_try
                    .iter()
                    .zip(s.iter())
                    .all(|(new, old)| *new >= 0.005 * old)
                {
                    let e_try = scaled(self.evaluate(data, keep_outs, &u_try));
                    if barrier(e_try.cost, &s_try) <= b0 + 1e-4 * alpha * slope.min(0.0) {
                        accepted = Some((u_try, e_try));
                        break;
                    }
                }
                alpha *= 0.5;
            }
            let Some((u_new, e_new)) = accepted else {
                return Err((SubproblemStatus::InsufficientProgress, iterations));
            };
            let alpha_d = dlambda
                .iter()
                .zip(lambda.iter())
                .filter(|(dl, _)| **dl < 0.0)
                .map(|(dl, l)| -0.995 * l / dl)
                .fold(1.0_f64, f64::min);
            lambda += alpha_d * &dlambda;
            u = u_new;
            eval = e_new;
            // Keep each λ_i s_i within a factor of μ (IPOPT's safeguard).
            self.constraints(&u, None, &mut c, &mut jac, &mut hc);
            for ((l, ci), b) in lambda.iter_mut().zip(c.iter()).zip(backoff.iter()) {
                let si = -(ci + b);
                *l = l.clamp(mu / (1e10 * si), 1e10 * mu / si);
            }
        }
        Err((SubproblemStatus::MaxIterations, iterations))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ClarabelMpc, DoubleIntegratorParams, OBSTACLE_CLASS, SEPARATION_CLASS, WarmStart};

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
