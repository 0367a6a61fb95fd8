//! The fast path for small problems: a condensed primal–dual interior-point method on the
//! original (non-convex) problem.
//!
//! The states are eliminated (`x_k = A^k x_0 + S_k U`, `U = (u_0, …, u_{N−1})`), so the unknowns
//! are the `N·n_u` inputs alone (10 for the paper's problem). For a penalty power `q > 1` the
//! optimal slack of a keep-out is `ξ = max(0, margin² − f(p_k))` in closed form, so every soft
//! keep-out becomes the smooth hinge-power penalty `w·(ξ/ε)^q` of the inputs. Hard norm balls
//! `‖G U + h‖ ≤ r` and boxes are inequality constraints handled by a feasible primal–dual
//! barrier method: exact Hessians, a dense Cholesky of the small Newton matrix with inertia
//! correction (the penalties are non-convex), a backtracking line search on the barrier
//! function, and a monotone barrier-parameter update. Everything after construction works in
//! preallocated buffers.
//!
//! It returns the same [`MpcSolution`] as [`ClarabelMpc`](crate::ClarabelMpc) and keeps the same
//! guarantees: plans are re-simulated exactly and checked against every hard constraint; a solve
//! that does not converge, or whose plan fails the check, is a [`MpcStatus::Fallback`] (the
//! [`Mpc`](crate::Mpc) front end then hands it to clarabel).
#![allow(clippy::needless_range_loop)] // step-indexed maths reads better with indices

use nalgebra::DMatrix;

use crate::MpcStats;
use crate::error::MpcError;
use crate::plan::Model;
use crate::problem::{
    Convergence, KeepOut, KeepOutGeometry, MpcInput, MpcSolution, MpcStatus, SolveFailure,
    SubproblemStatus,
};
use crate::spec::{HardConstraint, MpcSpec, Objective};

/// How far each `λ_i s_i` may stray from `μ` (IPOPT's value; a tight band of 10 was measured to
/// fail twice as often on the paper's problems).
const KAPPA: f64 = 1e10;

/// Why a spec cannot use the fast path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unsupported(pub String);

/// One inequality constraint, normalised to about distance units:
/// a ball `(‖G U + h‖² − r²) / (2r) ≤ 0` or a linear `aᵀU + offset ≤ 0`.
#[derive(Debug, Clone)]
enum Constraint {
    Ball {
        /// The columns where `G` may be non-zero.
        cols: (usize, usize),
        /// Rows of `G`, each `nv` long (row-major).
        g: Vec<f64>,
        rows: usize,
        /// `GᵀG / r` (the Hessian of the normalised constraint), `nv × nv`.
        hessian: Vec<f64>,
        radius: f64,
        /// For state balls: `(k, indices, centre)`; `h = x̄_k[idx] − centre` per solve.
        state: Option<(usize, Vec<usize>, Vec<f64>)>,
        h: Vec<f64>,
    },
    Linear {
        /// The columns where `a` may be non-zero.
        cols: (usize, usize),
        a: Vec<f64>,
        /// For state boxes: `(k, index, sign, bound)`; offset `= sign·(x̄_k[i] − bound)` per solve.
        state: Option<(usize, usize, f64, f64)>,
        offset: f64,
    },
}

impl Constraint {
    fn cols(&self) -> (usize, usize) {
        match self {
            Constraint::Ball { cols, .. } | Constraint::Linear { cols, .. } => *cols,
        }
    }

    fn is_state(&self) -> bool {
        match self {
            Constraint::Ball { state, .. } => state.is_some(),
            Constraint::Linear { state, .. } => state.is_some(),
        }
    }
}

/// Preallocated buffers of one solve.
#[derive(Debug, Clone, Default)]
struct Work {
    u: Vec<f64>,
    u_try: Vec<f64>,
    du: Vec<f64>,
    grad: Vec<f64>,
    hess: Vec<f64>,
    /// The Hessian without the keep-outs' negative curvature (positive semidefinite).
    hess_convex: Vec<f64>,
    kkt: Vec<f64>,
    factor: Vec<f64>,
    rhs: Vec<f64>,
    grad_b: Vec<f64>,
    gf: Vec<f64>,
    c: Vec<f64>,
    c_try: Vec<f64>,
    jac: Vec<f64>,
    s: Vec<f64>,
    s_try: Vec<f64>,
    lambda: Vec<f64>,
    dlambda: Vec<f64>,
    backoff: Vec<f64>,
    tmp: Vec<f64>,
    /// `x̄_k = A^k x_0`, flat `(N + 1) × n_x`.
    free: Vec<f64>,
    /// Gradient of the quadratic cost at `U = 0`.
    grad0: Vec<f64>,
}

/// The fast backend for one spec. Build once, solve many times.
#[derive(Debug, Clone)]
pub struct FastMpc {
    model: Model,
    nv: usize,
    /// `A^k`, k = 0..=N, column-major `n_x × n_x`.
    powers: Vec<DMatrix<f64>>,
    /// `S_k`, k = 0..=N, `n_x × nv`.
    sens: Vec<DMatrix<f64>>,
    /// Position rows of `S_k`, row-major `2 × nv`.
    pos_sens: Vec<Vec<f64>>,
    /// `P_kᵀ P_k` (the Hessian of `‖p_k‖²` is twice it), `nv × nv`.
    pos_gram: Vec<Vec<f64>>,
    /// Hessian of the quadratic cost (constant), `nv × nv`.
    hess_quad: Vec<f64>,
    constraints: Vec<Constraint>,
    work: Work,
    previous_inputs: Option<Vec<f64>>,
    stats: MpcStats,
    max_iterations: u32,
}

/// `out[i] = Σ_j m[i·cols + j] v[j]` (row-major `rows × cols`).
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

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

/// `m += alpha · v vᵀ` on the lower triangle (`n × n`, row-major), for the entries of `v` in
/// `range` (the others are zero).
fn rank_one(m: &mut [f64], n: usize, alpha: f64, v: &[f64], range: (usize, usize)) {
    for i in range.0..range.1 {
        let a = alpha * v[i];
        if a != 0.0 {
            let row = &mut m[i * n + range.0..=i * n + i];
            for (x, vj) in row.iter_mut().zip(&v[range.0..=i]) {
                *x += a * vj;
            }
        }
    }
}

/// `m += alpha · other` on the lower triangle, rows and columns in `range`.
fn add_scaled(m: &mut [f64], n: usize, alpha: f64, other: &[f64], range: (usize, usize)) {
    for i in range.0..range.1 {
        let span = i * n + range.0..=i * n + i;
        for (x, o) in m[span.clone()].iter_mut().zip(&other[span]) {
            *x += alpha * o;
        }
    }
}

/// Solves `K x = b` in place (`b` becomes `x`) by a Cholesky factorisation of `K` (overwritten);
/// `false` if `K` is not numerically positive definite.
fn cholesky_solve(k: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    for j in 0..n {
        let mut d = k[j * n + j];
        for p in 0..j {
            d -= k[j * n + p] * k[j * n + p];
        }
        if d.is_nan() || d <= 1e-14 * k[j * n + j].abs().max(1e-300) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        k[j * n + j] = d;
        for i in j + 1..n {
            let mut v = k[i * n + j];
            for p in 0..j {
                v -= k[i * n + p] * k[j * n + p];
            }
            k[i * n + j] = v / d;
        }
    }
    for i in 0..n {
        let mut v = b[i];
        for p in 0..i {
            v -= k[i * n + p] * b[p];
        }
        b[i] = v / k[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for p in i + 1..n {
            v -= k[p * n + i] * b[p];
        }
        b[i] = v / k[i * n + i];
    }
    true
}

fn to_flat(m: &DMatrix<f64>) -> Vec<f64> {
    // Row-major flattening (symmetric matrices are the same either way).
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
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
        let pos: Vec<DMatrix<f64>> = sens
            .iter()
            .map(|s| s.select_rows([px, py].iter()))
            .collect();
        let pos_sens = pos.iter().map(to_flat).collect();
        let pos_gram = pos.iter().map(|p| to_flat(&(p.transpose() * p))).collect();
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
                for k in 1..n {
                    hess_quad += 2.0 * sens[k].transpose() * &stage * &sens[k];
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
        let mut constraints = Vec::new();
        let select_input = |k: usize, i: usize, sign: f64| {
            let mut row = vec![0.0; nv];
            row[k * nu + i] = sign;
            row
        };
        let ball = |g: DMatrix<f64>,
                    radius: f64,
                    state: Option<(usize, Vec<usize>, Vec<f64>)>,
                    cols: (usize, usize)| {
            Constraint::Ball {
                cols,
                hessian: to_flat(&(g.transpose() * &g / radius)),
                rows: g.nrows(),
                h: vec![0.0; g.nrows()],
                g: to_flat(&g),
                radius,
                state,
            }
        };
        for h in &model.spec.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    for k in 0..n {
                        let mut g = DMatrix::zeros(nu, nv);
                        for i in 0..nu {
                            g[(i, k * nu + i)] = 1.0;
                        }
                        constraints.push(ball(g, *max, None, (k * nu, (k + 1) * nu)));
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for k in 1..=n {
                        let g = sens[k].select_rows(indices.iter());
                        constraints.push(ball(
                            g,
                            *radius,
                            Some((k, indices.clone(), center.clone())),
                            (0, k * nu),
                        ));
                    }
                }
                HardConstraint::InputBox { lower, upper } => {
                    for k in 0..n {
                        for (i, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                            if hi.is_finite() {
                                constraints.push(Constraint::Linear {
                                    cols: (k * nu, (k + 1) * nu),
                                    a: select_input(k, i, 1.0),
                                    state: None,
                                    offset: -hi,
                                });
                            }
                            if lo.is_finite() {
                                constraints.push(Constraint::Linear {
                                    cols: (k * nu, (k + 1) * nu),
                                    a: select_input(k, i, -1.0),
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
                            let row: Vec<f64> = sens[k].row(i).iter().copied().collect();
                            if hi.is_finite() {
                                constraints.push(Constraint::Linear {
                                    cols: (0, k * nu),
                                    a: row.clone(),
                                    state: Some((k, i, 1.0, *hi)),
                                    offset: 0.0,
                                });
                            }
                            if lo.is_finite() {
                                constraints.push(Constraint::Linear {
                                    cols: (0, k * nu),
                                    a: row.iter().map(|v| -v).collect(),
                                    state: Some((k, i, -1.0, *lo)),
                                    offset: 0.0,
                                });
                            }
                        }
                    }
                }
            }
        }
        let m = constraints.len();
        let hard_backoff = model.spec.settings.hard_backoff;
        let work = Work {
            u: vec![0.0; nv],
            u_try: vec![0.0; nv],
            du: vec![0.0; nv],
            grad: vec![0.0; nv],
            hess: vec![0.0; nv * nv],
            hess_convex: vec![0.0; nv * nv],
            kkt: vec![0.0; nv * nv],
            factor: vec![0.0; nv * nv],
            rhs: vec![0.0; nv],
            grad_b: vec![0.0; nv],
            gf: vec![0.0; nv],
            c: vec![0.0; m],
            c_try: vec![0.0; m],
            jac: vec![0.0; m * nv],
            s: vec![0.0; m],
            s_try: vec![0.0; m],
            lambda: vec![0.0; m],
            dlambda: vec![0.0; m],
            // State constraints are tightened by the back-off; input constraints are met exactly
            // by projecting the inputs afterwards.
            backoff: constraints
                .iter()
                .map(|c| if c.is_state() { hard_backoff } else { 0.0 })
                .collect(),
            tmp: vec![0.0; nv.max(nx).max(4)],
            free: vec![0.0; (n + 1) * nx],
            grad0: vec![0.0; nv],
        };
        let max_iterations = model.spec.settings.solver_max_iterations.max(50);
        Ok(Self {
            nv,
            powers,
            sens,
            pos_sens,
            pos_gram,
            hess_quad: to_flat(&hess_quad),
            constraints,
            work,
            previous_inputs: None,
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

    /// Free response, cost gradient at zero and constraint offsets for this solve.
    fn prepare(&mut self, input: &MpcInput<'_>) {
        let (nx, n, nv) = (self.model.nx, self.model.n, self.nv);
        let w = &mut self.work;
        for k in 0..=n {
            let out = &mut w.free[k * nx..(k + 1) * nx];
            out.fill(0.0);
            crate::plan::mul_add(&self.powers[k], input.initial_state, out);
        }
        w.grad0.fill(0.0);
        match &self.model.spec.objective {
            Objective::Tracking {
                output,
                output_weight,
                terminal_weight,
                ..
            } => {
                let target = nalgebra::DVector::from_column_slice(input.reference);
                let mut add = |k: usize, weight: &DMatrix<f64>| {
                    let x = nalgebra::DVector::from_column_slice(&w.free[k * nx..(k + 1) * nx]);
                    let g = 2.0
                        * self.sens[k].transpose()
                        * output.transpose()
                        * weight
                        * (output * x - &target);
                    for (a, b) in w.grad0.iter_mut().zip(g.iter()) {
                        *a += b;
                    }
                };
                for k in 1..n {
                    add(k, output_weight);
                }
                if let Some(t) = terminal_weight {
                    add(n, t);
                }
            }
            Objective::Shielding {
                first_input_weight, ..
            } => {
                let u_ref = nalgebra::DVector::from_column_slice(input.reference);
                let g = -2.0 * first_input_weight * u_ref;
                w.grad0[..g.len()].copy_from_slice(g.as_slice());
            }
        }
        debug_assert_eq!(w.grad0.len(), nv);
        for c in &mut self.constraints {
            match c {
                Constraint::Ball {
                    state: Some((k, idx, center)),
                    h,
                    ..
                } => {
                    for (j, (&i, c)) in idx.iter().zip(center.iter()).enumerate() {
                        h[j] = w.free[*k * nx + i] - c;
                    }
                }
                Constraint::Linear {
                    state: Some((k, i, sign, bound)),
                    offset,
                    ..
                } => *offset = *sign * (w.free[*k * nx + *i] - *bound),
                _ => {}
            }
        }
    }

    /// The cost at `u` (quadratic part without constants, plus penalties on `k = 1..N`); with
    /// `derivatives`, also writes the gradient and both Hessians into the work buffers.
    fn cost(&self, keep_outs: &[KeepOut], u: &[f64], work: &mut Work, derivatives: bool) -> f64 {
        let (nx, nv) = (self.model.nx, self.nv);
        let [px, py] = self.model.spec.position;
        mat_vec(&self.hess_quad, nv, u, &mut work.tmp[..nv]);
        let mut cost = 0.5 * dot(u, &work.tmp[..nv]) + dot(&work.grad0, u);
        if derivatives {
            for i in 0..nv {
                work.grad[i] = work.tmp[i] + work.grad0[i];
            }
            work.hess.copy_from_slice(&self.hess_quad);
            work.hess_convex.copy_from_slice(&self.hess_quad);
        }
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
                let p = [
                    work.free[k * nx + px] + dot(&ps[..nv], u),
                    work.free[k * nx + py] + dot(&ps[nv..], u),
                ];
                let (f, gp) = ko.geometry.value_and_gradient(k, p);
                let xi = m2 - f;
                if xi <= 0.0 {
                    continue;
                }
                let t = xi / eps;
                let tq2 = t.powf(q - 2.0);
                cost += w * tq2 * t * t;
                if !derivatives {
                    continue;
                }
                // ∇f in U (Pᵀ ∇_p f), then the chain rule through ξ = m² − f.
                let gf = &mut work.gf;
                let (px_row, py_row) = ps.split_at(nv);
                for ((g, a), b) in gf.iter_mut().zip(px_row).zip(py_row) {
                    *g = a * gp[0] + b * gp[1];
                }
                let d1 = w * q * tq2 * t / eps; // dφ/dξ
                let d2 = w * q * (q - 1.0) * tq2 / (eps * eps); // d²φ/dξ²
                for (g, f) in work.grad.iter_mut().zip(gf.iter()) {
                    *g -= d1 * f;
                }
                let range = (0, k * self.model.nu);
                rank_one(&mut work.hess, nv, d2, gf, range);
                rank_one(&mut work.hess_convex, nv, d2, gf, range);
                // −dφ/dξ · Pᵀ ∇²_p f P, with ∇²_p f = 2 I for points (exact), 2 n nᵀ for shapes.
                match &ko.geometry {
                    KeepOutGeometry::Shape { .. } => {
                        let norm = gp[0].hypot(gp[1]).max(1e-12);
                        for j in 0..nv {
                            gf[j] /= norm;
                        }
                        rank_one(&mut work.hess, nv, -2.0 * d1, gf, range);
                    }
                    _ => add_scaled(&mut work.hess, nv, -2.0 * d1, &self.pos_gram[k], range),
                }
            }
        }
        cost
    }

    /// Constraint values at `u` into `c`; with `jac`, also their gradients (rows of `nv`).
    fn constraint_values(
        &self,
        u: &[f64],
        c: &mut [f64],
        mut jac: Option<&mut [f64]>,
        tmp: &mut [f64],
    ) {
        let nv = self.nv;
        for (i, con) in self.constraints.iter().enumerate() {
            match con {
                Constraint::Ball {
                    g,
                    rows,
                    radius,
                    h,
                    cols,
                    ..
                } => {
                    let r = &mut tmp[..*rows];
                    for (l, rl) in r.iter_mut().enumerate() {
                        *rl = dot(&g[l * nv + cols.0..l * nv + cols.1], &u[cols.0..cols.1]);
                    }
                    for (ri, hi) in r.iter_mut().zip(h) {
                        *ri += hi;
                    }
                    c[i] = (dot(r, r) - radius * radius) / (2.0 * radius);
                    if let Some(jac) = jac.as_deref_mut() {
                        let row = &mut jac[i * nv..(i + 1) * nv];
                        row.fill(0.0);
                        for (l, rl) in r.iter().enumerate() {
                            let scale = rl / radius;
                            let gl = &g[l * nv + cols.0..l * nv + cols.1];
                            for (x, gj) in row[cols.0..cols.1].iter_mut().zip(gl) {
                                *x += gj * scale;
                            }
                        }
                    }
                }
                Constraint::Linear { a, offset, .. } => {
                    c[i] = dot(a, u) + offset;
                    if let Some(jac) = jac.as_deref_mut() {
                        jac[i * nv..(i + 1) * nv].copy_from_slice(a);
                    }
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
        let (nx, n) = (self.model.nx, self.model.n);
        self.stats.solves += 1;
        self.prepare(input);
        // The first strictly feasible start among: the warm start (or zero inputs), the same
        // shrunk into the input constraints' interior, the braking plan shrunk likewise.
        let first = self
            .model
            .initial_inputs(input.warm_start, self.previous_inputs.as_deref());
        let brake = self.model.fallback_inputs(input.initial_state);
        let mut work = std::mem::take(&mut self.work);
        let mut start = None;
        for candidate in [
            first.clone(),
            first.iter().map(|v| 0.98 * v).collect(),
            brake.iter().map(|v| 0.98 * v).collect::<Vec<f64>>(),
        ] {
            self.constraint_values(&candidate, &mut work.c, None, &mut work.tmp);
            if work
                .c
                .iter()
                .zip(&work.backoff)
                .all(|(c, b)| c + b < -1e-12)
            {
                start = Some(candidate);
                break;
            }
        }
        let outcome = match start {
            Some(u) => {
                work.u.copy_from_slice(&u);
                self.interior_point(input.keep_outs, &mut work)
            }
            None => Err((SubproblemStatus::PrimalInfeasible, 0)),
        };
        let (mut status, iterations) = match outcome {
            Ok(its) => (MpcStatus::Solved, its),
            Err((sub, its)) => (MpcStatus::Fallback(SolveFailure::Subproblem(sub)), its),
        };
        let mut inputs = work.u.clone();
        self.work = work;
        let mut states = Vec::with_capacity((n + 1) * nx);
        if status.has_plan() {
            self.model.project_inputs(&mut inputs);
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            let violation = self.model.hard_violation(&inputs, &states);
            if violation > self.model.spec.settings.feasibility_check_tolerance {
                status = MpcStatus::Fallback(SolveFailure::HardConstraintViolation { violation });
            }
        }
        if status.has_plan() {
            self.stats.solved += 1;
        } else {
            inputs = brake;
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            self.stats.fallbacks += 1;
        }
        self.stats.solver_iterations += u64::from(iterations);
        let (objective, max_slack) = self.model.true_objective(input, &inputs, &states);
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
        })
    }

    /// The feasible primal–dual iteration from the strictly feasible `work.u`: every iterate keeps
    /// `c(U) + backoff < 0`, the line search is on the barrier function
    /// `B(U) = γ J(U) − μ Σ ln(−c(U) − backoff)` (γ scales the cost's gradient to at most 100, as
    /// IPOPT does), and the Newton direction with the primal–dual matrix is `−K⁻¹ ∇B`.
    fn interior_point(
        &self,
        keep_outs: &[KeepOut],
        w: &mut Work,
    ) -> Result<u32, (SubproblemStatus, u32)> {
        let nv = self.nv;
        let m = self.constraints.len();
        // Scaled dual residual (the cost gradient is scaled to at most 100, so this is 1e-8
        // relative) and complementarity.
        let (tol_dual, tol) = (1e-6, 1e-8);
        let u0 = w.u.clone();
        let mut cost = self.cost(keep_outs, &u0, w, true);
        let gamma = 100.0 / max_abs(&w.grad).max(100.0);
        let mut mu: f64 = 0.1;
        self.constraint_values(&u0, &mut w.c, Some(&mut w.jac), &mut w.tmp);
        for i in 0..m {
            w.s[i] = -(w.c[i] + w.backoff[i]);
        }
        // Initial duals: the least-squares multipliers of the scaled cost gradient
        // (argmin ‖γ∇J + Jᵀλ‖), kept at least μ/s, so that the first Newton matrices already
        // carry the curvature of the constraints the cost pushes against.
        let jm = DMatrix::from_row_slice(m, nv, &w.jac);
        let g = nalgebra::DVector::from_iterator(nv, w.grad.iter().map(|v| -gamma * v));
        let least_squares = (&jm * jm.transpose() + DMatrix::identity(m, m) * 1e-8)
            .cholesky()
            .map(|c| c.solve(&(&jm * g)));
        for i in 0..m {
            let floor = mu / w.s[i];
            w.lambda[i] = match &least_squares {
                Some(l) if l[i].is_finite() => l[i].max(floor),
                _ => floor,
            };
        }
        let mut iterations = 0;
        while iterations < self.max_iterations {
            iterations += 1;
            // Dual residual γ∇J + Jᵀλ and complementarity.
            for j in 0..nv {
                w.rhs[j] = gamma * w.grad[j];
            }
            for (row, l) in w.jac.chunks_exact(nv).zip(&w.lambda) {
                for (x, r) in w.rhs.iter_mut().zip(row) {
                    *x += l * r;
                }
            }
            let dual_err = max_abs(&w.rhs);
            let comp = (0..m).fold(0.0_f64, |a, i| a.max(w.s[i] * w.lambda[i]));
            if dual_err <= tol_dual && comp <= tol {
                return Ok(iterations);
            }
            // Monotone barrier update once the barrier problem is solved well enough.
            loop {
                let comp_mu = (0..m).fold(0.0_f64, |a, i| a.max((w.s[i] * w.lambda[i] - mu).abs()));
                if dual_err.max(comp_mu) <= 10.0 * mu && mu > tol / 10.0 {
                    mu = (0.1 * mu).min(mu.powf(1.5)).max(tol / 10.0);
                } else {
                    break;
                }
            }
            // ∇B = γ∇J + Jᵀ(μ/s); K = γ∇²J + Σ λ_i ∇²c_i + Jᵀ diag(λ/s) J.
            for j in 0..nv {
                w.rhs[j] = gamma * w.grad[j];
            }
            w.kkt.fill(0.0);
            for (i, con) in self.constraints.iter().enumerate() {
                let row = &w.jac[i * nv..(i + 1) * nv];
                let weight = mu / w.s[i];
                for (x, r) in w.rhs.iter_mut().zip(row) {
                    *x += weight * r;
                }
                let range = con.cols();
                rank_one(&mut w.kkt, nv, w.lambda[i] / w.s[i], row, range);
                if let Constraint::Ball { hessian, .. } = con {
                    add_scaled(&mut w.kkt, nv, w.lambda[i], hessian, range);
                }
            }
            w.grad_b.copy_from_slice(&w.rhs);
            let mut solved = false;
            for convex in [false, true] {
                let h = if convex { &w.hess_convex } else { &w.hess };
                let diag_max = (0..nv).fold(1.0_f64, |a, j| {
                    a.max((gamma * h[j * nv + j] + w.kkt[j * nv + j]).abs())
                });
                let mut delta = 0.0;
                for _ in 0..8 {
                    w.factor.copy_from_slice(&w.kkt);
                    add_scaled(&mut w.factor, nv, gamma, h, (0, nv));
                    for j in 0..nv {
                        w.factor[j * nv + j] += delta;
                    }
                    w.du.copy_from_slice(&w.grad_b);
                    if cholesky_solve(&mut w.factor, nv, &mut w.du) {
                        solved = true;
                        break;
                    }
                    delta = if delta == 0.0 {
                        1e-8 * diag_max
                    } else {
                        delta * 100.0
                    };
                }
                if solved {
                    break;
                }
            }
            if !solved {
                return Err((SubproblemStatus::NumericalError, iterations));
            }
            for v in w.du.iter_mut() {
                *v = -*v;
            }
            let slope = dot(&w.grad_b, &w.du);
            // Dual direction Δλ = diag(λ/s) J Δu + μ/s − λ.
            for i in 0..m {
                let jd = dot(&w.jac[i * nv..(i + 1) * nv], &w.du);
                w.dlambda[i] = w.lambda[i] / w.s[i] * jd + mu / w.s[i] - w.lambda[i];
            }
            let log_sum = |s: &[f64]| s.iter().map(|v| v.ln()).sum::<f64>();
            let b0 = gamma * cost - mu * log_sum(&w.s);
            let mut alpha = 1.0_f64;
            let mut accepted = None;
            for _ in 0..40 {
                for j in 0..nv {
                    w.u_try[j] = w.u[j] + alpha * w.du[j];
                }
                let u_try = std::mem::take(&mut w.u_try);
                self.constraint_values(&u_try, &mut w.c_try, None, &mut w.tmp);
                let mut interior = true;
                for i in 0..m {
                    w.s_try[i] = -(w.c_try[i] + w.backoff[i]);
                    interior &= w.s_try[i] >= 0.005 * w.s[i];
                }
                if interior {
                    let c_try = self.cost(keep_outs, &u_try, w, false);
                    if gamma * c_try - mu * log_sum(&w.s_try) <= b0 + 1e-4 * alpha * slope.min(0.0)
                    {
                        accepted = Some(c_try);
                    }
                }
                w.u_try = u_try;
                if accepted.is_some() {
                    break;
                }
                alpha *= 0.5;
            }
            let Some(_) = accepted else {
                return Err((SubproblemStatus::InsufficientProgress, iterations));
            };
            let step = alpha * max_abs(&w.du);
            std::mem::swap(&mut w.u, &mut w.u_try);
            // Stagnation at the smallest barrier parameter: converged to what double precision
            // resolves.
            if step <= 1e-13 * max_abs(&w.u).max(1.0) && mu <= tol && dual_err <= 100.0 * tol_dual {
                return Ok(iterations);
            }
            let alpha_d = (0..m)
                .filter(|&i| w.dlambda[i] < 0.0)
                .map(|i| -0.995 * w.lambda[i] / w.dlambda[i])
                .fold(1.0_f64, f64::min);
            for i in 0..m {
                w.lambda[i] += alpha_d * w.dlambda[i];
            }
            let u = w.u.clone();
            cost = self.cost(keep_outs, &u, w, true);
            self.constraint_values(&u, &mut w.c, Some(&mut w.jac), &mut w.tmp);
            for i in 0..m {
                w.s[i] = -(w.c[i] + w.backoff[i]);
                // Keep each λ_i s_i within a factor of μ (IPOPT's safeguard).
                w.lambda[i] = w.lambda[i].clamp(mu / (KAPPA * w.s[i]), KAPPA * mu / w.s[i]);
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
    fn cholesky_solves_a_small_system() {
        let mut k = vec![4.0, 2.0, 2.0, 3.0];
        let mut b = vec![2.0, 1.0];
        assert!(cholesky_solve(&mut k, 2, &mut b));
        assert!((b[0] - 0.5).abs() < 1e-12 && b[1].abs() < 1e-12, "{b:?}");
        let mut indefinite = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(&mut indefinite, 2, &mut [1.0, 1.0]));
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
