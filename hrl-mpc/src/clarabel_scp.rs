//! The clarabel backend: the exact, general reference solver.
//!
//! Non-convex keep-outs are handled by sequential convex programming: each keep-out
//! `f(p_k) ≥ margin² − ξ_k` (`f` the squared distance, convex in `p`) is replaced by its
//! linearisation about the previous iterate, which lies inside the true feasible set, so every
//! iterate is feasible and the true objective never increases. Each convexified problem is a
//! second-order cone program with the states kept as variables (sparse); its structure is built
//! once in [`ClarabelMpc::new`] and only its data are updated between subproblems and solves.
//!
//! Slack penalties `w·(ξ/ε)^q` are exact: with the normalised slack `s = ξ/ε`, `q = 1` is a
//! linear cost with `s ≥ 0`; `q = 2` a quadratic cost; `q = 2^m` (m ≥ 2) a chain of rotated
//! second-order cones `a_1 ≥ s², a_2 ≥ a_1², …` with the quadratic cost `w·a_{m−1}²`; any other
//! `q ≥ 1` the power cone `(t, 1, s) ∈ K_{1/q}` with linear cost `w·t`. For even powers the
//! `s ≥ 0` rows are redundant (a negative slack only tightens its constraint) and are omitted.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::MpcStats;
use crate::error::MpcError;
use crate::plan::{Model, mul_add};
use crate::problem::{
    Convergence, KeepOut, MpcInput, MpcSolution, MpcStatus, ScpStop, SolveFailure, SubproblemStatus,
};
use crate::spec::{HardConstraint, MpcSpec, Objective, PenaltyEncoding, SolverProfile};

/// How a slack's penalty is encoded.
#[derive(Debug, Clone, Copy)]
enum Encoding {
    /// `w·s`, with `s ≥ 0`.
    Linear,
    /// `w·s²`.
    Quadratic,
    /// `m − 1` chained cones and `w·a²` on the last auxiliary.
    Chain(u32),
    /// Power cone with exponent `1/q`, linear cost on `t`.
    PowerCone(f64),
}

impl Encoding {
    fn n_aux(self) -> usize {
        match self {
            Encoding::Linear | Encoding::Quadratic => 0,
            Encoding::Chain(m) => (m - 1) as usize,
            Encoding::PowerCone(_) => 1,
        }
    }
}

/// A keep-out slot: one possible geometry of a class, with its rows for `k = 1..=N`.
#[derive(Debug, Clone)]
struct Slot {
    class: usize,
    /// Row of the linearised constraint at step `k` (index `k − 1`).
    rows: Vec<usize>,
    /// Positions in `A`'s values of the two position coefficients at step `k`.
    coefficients: Vec<[usize; 2]>,
}

/// Collects sparse entries and remembers where chosen ones end up in CSC order.
#[derive(Default)]
struct Triplets {
    entries: Vec<(usize, usize, f64)>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, value: f64) -> usize {
        self.entries.push((row, col, value));
        self.entries.len() - 1
    }

    /// Builds the CSC matrix; returns it and, for each pushed entry, its position in `nzval`.
    fn build(self, m: usize, n: usize) -> (CscMatrix<f64>, Vec<usize>) {
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&i| (self.entries[i].1, self.entries[i].0));
        let mut position = vec![0; self.entries.len()];
        let mut colptr = vec![0; n + 1];
        let mut rowval = Vec::with_capacity(order.len());
        let mut nzval = Vec::with_capacity(order.len());
        for (nz, &i) in order.iter().enumerate() {
            let (r, c, v) = self.entries[i];
            debug_assert!(
                nz == 0 || {
                    let (pr, pc, _) = self.entries[order[nz - 1]];
                    (pc, pr) != (c, r)
                },
                "duplicate entry ({r}, {c})"
            );
            position[i] = nz;
            rowval.push(r);
            nzval.push(v);
            colptr[c + 1] += 1;
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        (CscMatrix::new(m, n, colptr, rowval, nzval), position)
    }
}

/// How the problem's data are scaled for clarabel where a subproblem as written fails (issue
/// 23, item 7). Each
/// variable is divided by its own size (`z = D z̃`): inputs by their bound, states by the
/// radius or box of their hard constraint, a keep-out slack `s = ξ/ε` by its largest value
/// `margin²/ε` and its penalty's auxiliaries by the matching powers (clamped to 1e-4 … 1e4),
/// so that each is about 1 where it matters. The objective is multiplied by `cost`, making its
/// largest curvature or linear cost in those units 1, and each linearised keep-out row is
/// divided by its largest coefficient. Scaling columns keeps every cone as it is, and the
/// keep-out rows are non-negative ones, scaled one by one; the other rows are left to
/// clarabel's equilibration. Without this, weights spanning 1e-8 … 1e8 and worlds of radius
/// 1e4 left the interior point's systems too badly conditioned (spurious `PrimalInfeasible`
/// and `DualInfeasible`, stalls), which clarabel's equilibration, computed once at the first
/// build from placeholder keep-out coefficients and a cost without its reference, could not
/// undo. Used for every subproblem, this scaling also solved the paper's problems, but less
/// accurately (its tolerances apply to the scaled data: objectives up to 4× worse on the
/// shielding files), so it is the retry of a failed subproblem, not the first attempt
/// (docs/reliability.md).
#[derive(Debug, Clone)]
struct Scaling {
    /// `D`, per variable.
    column: Vec<f64>,
    /// `D` of the column of each entry of `A`, in `A`'s value order.
    a_entry: Vec<f64>,
    /// The objective's factor.
    cost: f64,
    /// Per row of `A`, its factor: 1 but for the keep-out rows, each divided by its largest
    /// coefficient (in the scaled variables) when linearised.
    row: Vec<f64>,
}

impl Scaling {
    fn new(spec: &MpcSpec, n_vars: usize, x_offset: usize, slack_offset: usize) -> Self {
        let (nx, nu, n) = (
            spec.dynamics.n_states(),
            spec.dynamics.n_inputs(),
            spec.horizon,
        );
        let mut input = vec![f64::INFINITY; nu];
        let mut state = vec![f64::INFINITY; nx];
        let box_size = |lo: f64, hi: f64| {
            let s = lo.abs().max(hi.abs());
            if s.is_finite() { s } else { f64::INFINITY }
        };
        for h in &spec.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    input.iter_mut().for_each(|s| *s = s.min(*max))
                }
                HardConstraint::InputBox { lower, upper } => {
                    for ((s, lo), hi) in input.iter_mut().zip(lower).zip(upper) {
                        *s = s.min(box_size(*lo, *hi));
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for (&i, c) in indices.iter().zip(center) {
                        state[i] = state[i].min(radius + c.abs());
                    }
                }
                HardConstraint::StateBox { lower, upper } => {
                    for ((s, lo), hi) in state.iter_mut().zip(lower).zip(upper) {
                        *s = s.min(box_size(*lo, *hi));
                    }
                }
            }
        }
        let usable = |s: f64| if s.is_finite() && s > 0.0 { s } else { 1.0 };
        let mut column = vec![1.0; n_vars];
        for k in 0..n {
            for i in 0..nu {
                column[k * nu + i] = usable(input[i]);
            }
            for i in 0..nx {
                column[x_offset + k * nx + i] = usable(state[i]);
            }
        }
        debug_assert_eq!(x_offset + n * nx, slack_offset);
        Self {
            column,
            a_entry: Vec::new(),
            cost: 1.0,
            row: Vec::new(),
        }
    }
}

/// The index of the problem as written, in [`ClarabelMpc`]'s solvers.
const PLAIN: usize = 0;
/// The index of the scaled problem, solved where the one as written fails.
const SCALED: usize = 1;

/// The clarabel + SCP solver for one [`MpcSpec`]. Build once, solve many times.
pub struct ClarabelMpc {
    model: Model,
    slack_offset: usize,
    slots: Vec<Slot>,
    /// Per class: its slot indices.
    class_slots: Vec<Vec<usize>>,
    encodings: Vec<Encoding>,
    /// The problem as written ([`PLAIN`]) and scaled ([`SCALED`]), each with its solver and
    /// settings; `active` is the one of the last subproblem.
    solver: [DefaultSolver<f64>; 2],
    settings: [DefaultSettings<f64>; 2],
    robust_settings: [DefaultSettings<f64>; 2],
    active: usize,
    a_values: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
    /// Sparsity pattern of `A` (values live in `a_values`) and the upper triangle of `P`.
    a_pattern: CscMatrix<f64>,
    p_upper: CscMatrix<f64>,
    /// The point each subproblem is written around (the linearisation plan; slacks 0): the
    /// solver works on the deviation `δ = z − origin`, so that its objective and residuals are
    /// on the scale of the change, not of the (large) constants of the problem.
    origin: Vec<f64>,
    shifted_b: Vec<f64>,
    shifted_q: Vec<f64>,
    /// What the solver sees is scaled (see [`Scaling`]): its `A` values and `q` by these.
    scaling: [Scaling; 2],
    solver_a: Vec<f64>,
    solver_b: Vec<f64>,
    solver_q: Vec<f64>,
    /// Per slot, the index into the current input's keep-outs (None: switched off).
    assignment: Vec<Option<usize>>,
    hard_rows: Vec<(usize, f64)>,
    previous_inputs: Option<Vec<f64>>,
    stats: MpcStats,
}

impl std::fmt::Debug for ClarabelMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelMpc")
            .field("spec", &self.model.spec)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

fn subproblem_status(status: SolverStatus) -> SubproblemStatus {
    match status {
        SolverStatus::PrimalInfeasible => SubproblemStatus::PrimalInfeasible,
        SolverStatus::DualInfeasible => SubproblemStatus::DualInfeasible,
        SolverStatus::AlmostSolved => SubproblemStatus::AlmostSolved,
        SolverStatus::AlmostPrimalInfeasible => SubproblemStatus::AlmostPrimalInfeasible,
        SolverStatus::AlmostDualInfeasible => SubproblemStatus::AlmostDualInfeasible,
        SolverStatus::MaxIterations => SubproblemStatus::MaxIterations,
        SolverStatus::MaxTime => SubproblemStatus::MaxTime,
        SolverStatus::NumericalError => SubproblemStatus::NumericalError,
        SolverStatus::InsufficientProgress => SubproblemStatus::InsufficientProgress,
        _ => SubproblemStatus::Other,
    }
}

fn settings(
    profile: SolverProfile,
    tolerance: f64,
    max_iter: u32,
    robust: bool,
) -> Result<DefaultSettings<f64>, MpcError> {
    // Data updates in place need presolve off and structural zeros kept, whatever the profile.
    let mut builder = DefaultSettingsBuilder::default();
    builder
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false);
    if profile == SolverProfile::Tuned || robust {
        builder
            .equilibrate_enable(true)
            .iterative_refinement_enable(robust)
            .tol_gap_abs(tolerance)
            .tol_gap_rel(tolerance)
            .tol_feas(tolerance)
            .max_iter(if robust { max_iter.max(200) } else { max_iter });
    }
    builder.build().map_err(|e| MpcError::Setup(e.to_string()))
}

impl ClarabelMpc {
    /// Validates `spec` and builds the solver's structure.
    ///
    /// # Errors
    /// An invalid spec (see [`MpcSpec::validate`]).
    pub fn new(spec: MpcSpec) -> Result<Self, MpcError> {
        spec.validate()?;
        let nx = spec.dynamics.n_states();
        let nu = spec.dynamics.n_inputs();
        let n = spec.horizon;
        let backoff = spec.settings.hard_backoff;
        let a_mat = spec.dynamics.state_matrix().clone();
        let b_mat = spec.dynamics.input_matrix().clone();

        // Variables: u_0..u_{N-1} | x_1..x_N | slacks (slot, k=1..N) | auxiliaries.
        let x_offset = n * nu;
        let slack_offset = x_offset + n * nx;
        let encodings: Vec<Encoding> = spec
            .keep_outs
            .iter()
            .map(|c| match c.penalty.power_of_two() {
                _ if spec.settings.penalty_encoding == PenaltyEncoding::PowerCone
                    && c.penalty.power > 1.0 =>
                {
                    Encoding::PowerCone(1.0 / c.penalty.power)
                }
                Some(0) => Encoding::Linear,
                Some(1) => Encoding::Quadratic,
                Some(m) => Encoding::Chain(m),
                None => Encoding::PowerCone(1.0 / c.penalty.power),
            })
            .collect();
        let mut slot_class = Vec::new();
        let mut class_slots = vec![Vec::new(); spec.keep_outs.len()];
        for (c, class) in spec.keep_outs.iter().enumerate() {
            for _ in 0..class.capacity {
                class_slots[c].push(slot_class.len());
                slot_class.push(c);
            }
        }
        let n_slots = slot_class.len();
        let aux_offset = slack_offset + n_slots * n;
        let mut aux_of_slot = Vec::with_capacity(n_slots);
        let mut n_vars = aux_offset;
        for &c in &slot_class {
            aux_of_slot.push(n_vars);
            n_vars += encodings[c].n_aux() * n;
        }
        let u_col = |k: usize, i: usize| k * nu + i;
        let x_col = |k: usize, i: usize| x_offset + (k - 1) * nx + i;
        let slack_col = |slot: usize, k: usize| slack_offset + slot * n + (k - 1);
        let aux_col =
            |slot: usize, k: usize, j: usize, per: usize| aux_of_slot[slot] + (k - 1) * per + j;

        // Objective.
        let mut p = Triplets::default();
        let mut q = vec![0.0; n_vars];
        let push_block =
            |p: &mut Triplets, cols: &dyn Fn(usize) -> usize, m: &nalgebra::DMatrix<f64>| {
                for j in 0..m.ncols() {
                    for i in 0..=j {
                        let v = m[(i, j)] + m[(j, i)];
                        if v != 0.0 {
                            p.push(cols(i), cols(j), v);
                        }
                    }
                }
            };
        match &spec.objective {
            Objective::Tracking {
                output,
                output_weight,
                input_weight,
                terminal_weight,
            } => {
                let stage = output.transpose() * output_weight * output;
                for k in 0..n {
                    push_block(&mut p, &|i| u_col(k, i), input_weight);
                }
                for k in 1..n {
                    push_block(&mut p, &|i| x_col(k, i), &stage);
                }
                if let Some(t) = terminal_weight {
                    let terminal = output.transpose() * t * output;
                    push_block(&mut p, &|i| x_col(n, i), &terminal);
                }
            }
            Objective::Shielding {
                first_input_weight,
                input_weight,
            } => {
                push_block(&mut p, &|i| u_col(0, i), first_input_weight);
                for k in 1..n {
                    push_block(&mut p, &|i| u_col(k, i), input_weight);
                }
            }
        }
        for (slot, &c) in slot_class.iter().enumerate() {
            let w = spec.keep_outs[c].penalty.weight;
            let per = encodings[c].n_aux();
            for k in 1..=n {
                match encodings[c] {
                    Encoding::Linear => q[slack_col(slot, k)] = w,
                    Encoding::Quadratic => {
                        p.push(slack_col(slot, k), slack_col(slot, k), 2.0 * w);
                    }
                    Encoding::Chain(_) => {
                        let last = aux_col(slot, k, per - 1, per);
                        p.push(last, last, 2.0 * w);
                    }
                    Encoding::PowerCone(_) => q[aux_col(slot, k, 0, per)] = w,
                }
            }
        }

        // Constraints, grouped by cone.
        let mut a = Triplets::default();
        let mut b = Vec::new();
        let mut cones = Vec::new();
        // Dynamics: x_{k+1} − A x_k − B u_k = 0 (b = A x_0 at k = 0, set per solve).
        for k in 0..n {
            for i in 0..nx {
                let row = b.len();
                a.push(row, x_col(k + 1, i), 1.0);
                if k > 0 {
                    for j in 0..nx {
                        if a_mat[(i, j)] != 0.0 {
                            a.push(row, x_col(k, j), -a_mat[(i, j)]);
                        }
                    }
                }
                for j in 0..nu {
                    if b_mat[(i, j)] != 0.0 {
                        a.push(row, u_col(k, j), -b_mat[(i, j)]);
                    }
                }
                b.push(0.0);
            }
        }
        cones.push(SupportedConeT::ZeroConeT(n * nx));

        // Nonnegative rows: keep-outs, linear-penalty slacks, boxes.
        let nonneg_start = b.len();
        let [px, py] = spec.position;
        let mut slots = Vec::with_capacity(n_slots);
        let mut coefficient_handles = Vec::with_capacity(n_slots);
        for (slot, &c) in slot_class.iter().enumerate() {
            let eps = spec.keep_outs[c].penalty.scale;
            let mut rows = Vec::with_capacity(n);
            let mut handles = Vec::with_capacity(n);
            for k in 1..=n {
                let row = b.len();
                let hx = a.push(row, x_col(k, px), 0.0);
                let hy = a.push(row, x_col(k, py), 0.0);
                a.push(row, slack_col(slot, k), -eps);
                b.push(1.0);
                rows.push(row);
                handles.push([hx, hy]);
            }
            slots.push(Slot {
                class: c,
                rows,
                coefficients: Vec::new(),
            });
            coefficient_handles.push(handles);
            if matches!(encodings[c], Encoding::Linear) {
                for k in 1..=n {
                    let row = b.len();
                    a.push(row, slack_col(slot, k), -1.0);
                    b.push(0.0);
                }
            }
        }
        // Rows whose constant is a hard bound, with the bound (tightened by the back-off).
        let mut hard_rows: Vec<(usize, f64)> = Vec::new();
        for h in &spec.hard {
            let (lower, upper, is_input) = match h {
                HardConstraint::InputBox { lower, upper } => (lower, upper, true),
                HardConstraint::StateBox { lower, upper } => (lower, upper, false),
                _ => continue,
            };
            let steps: Vec<usize> = if is_input {
                (0..n).collect()
            } else {
                (1..=n).collect()
            };
            let backoff = if is_input { 0.0 } else { backoff };
            for k in steps {
                for (i, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                    let col = if is_input { u_col(k, i) } else { x_col(k, i) };
                    if hi.is_finite() {
                        let row = b.len();
                        a.push(row, col, 1.0);
                        if !is_input {
                            hard_rows.push((row, *hi));
                        }
                        b.push(hi - backoff);
                    }
                    if lo.is_finite() {
                        let row = b.len();
                        a.push(row, col, -1.0);
                        if !is_input {
                            hard_rows.push((row, -lo));
                        }
                        b.push(-(lo + backoff));
                    }
                }
            }
        }
        if b.len() > nonneg_start {
            cones.push(SupportedConeT::NonnegativeConeT(b.len() - nonneg_start));
        }

        // Second-order cones: norm balls, then penalty chains.
        for h in &spec.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    // Input bounds are met exactly by projecting the inputs after each solve,
                    // so they need no back-off.
                    for k in 0..n {
                        b.push(*max);
                        for i in 0..nu {
                            let row = b.len();
                            a.push(row, u_col(k, i), -1.0);
                            b.push(0.0);
                        }
                        cones.push(SupportedConeT::SecondOrderConeT(1 + nu));
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for k in 1..=n {
                        hard_rows.push((b.len(), *radius));
                        b.push((radius - backoff).max(0.0));
                        for (&i, c) in indices.iter().zip(center) {
                            let row = b.len();
                            a.push(row, x_col(k, i), -1.0);
                            b.push(-c);
                        }
                        cones.push(SupportedConeT::SecondOrderConeT(1 + indices.len()));
                    }
                }
                _ => {}
            }
        }
        for (slot, &c) in slot_class.iter().enumerate() {
            if let Encoding::Chain(m) = encodings[c] {
                let per = encodings[c].n_aux();
                for k in 1..=n {
                    for j in 0..(m - 1) as usize {
                        // a_j ≥ y², y = s (j = 0) or a_{j−1}:
                        // ((a+1)/2, y, (a−1)/2) ∈ SOC.
                        let a_col = aux_col(slot, k, j, per);
                        let y_col = if j == 0 {
                            slack_col(slot, k)
                        } else {
                            aux_col(slot, k, j - 1, per)
                        };
                        let r = b.len();
                        a.push(r, a_col, -0.5);
                        b.push(0.5);
                        a.push(r + 1, y_col, -1.0);
                        b.push(0.0);
                        a.push(r + 2, a_col, -0.5);
                        b.push(-0.5);
                        cones.push(SupportedConeT::SecondOrderConeT(3));
                    }
                }
            }
        }
        // Power cones: (t, 1, s) ∈ K_α, t ≥ |s|^q.
        for (slot, &c) in slot_class.iter().enumerate() {
            if let Encoding::PowerCone(alpha) = encodings[c] {
                for k in 1..=n {
                    let r = b.len();
                    a.push(r, aux_col(slot, k, 0, 1), -1.0);
                    b.push(0.0);
                    b.push(1.0);
                    a.push(r + 2, slack_col(slot, k), -1.0);
                    b.push(0.0);
                    cones.push(SupportedConeT::PowerConeT(alpha));
                }
            }
        }

        let m = b.len();
        let (p_csc, _) = p.build(n_vars, n_vars);
        let (a_csc, positions) = a.build(m, n_vars);
        for (slot, handles) in slots.iter_mut().zip(coefficient_handles) {
            slot.coefficients = handles
                .iter()
                .map(|[hx, hy]| [positions[*hx], positions[*hy]])
                .collect();
        }
        let a_values = a_csc.nzval.clone();
        let mut scaling = Scaling::new(&spec, n_vars, x_offset, slack_offset);
        // A slack `s = ξ/ε` is at most `margin²/ε` (`ξ ≤ margin²`), and its penalty's
        // auxiliaries are powers of it.
        // (Clamped to 1e-4 … 1e4: wider, as 1e-8 … 1e8, measured worse on the clearly
        // feasible extreme problems of `tests/fuzz.rs`, high powers then dominating.)
        let size = |v: f64| v.clamp(1e-4, 1e4);
        for (slot, &c) in slot_class.iter().enumerate() {
            let class = &spec.keep_outs[c];
            let most = class.margin * class.margin / class.penalty.scale;
            let per = encodings[c].n_aux();
            for k in 1..=n {
                scaling.column[slack_col(slot, k)] = size(most);
                match encodings[c] {
                    Encoding::Chain(m) => {
                        for j in 0..(m - 1) as usize {
                            scaling.column[aux_col(slot, k, j, per)] =
                                size(most.powi(1 << (j + 1)));
                        }
                    }
                    Encoding::PowerCone(alpha) => {
                        scaling.column[aux_col(slot, k, 0, per)] = size(most.powf(1.0 / alpha));
                    }
                    Encoding::Linear | Encoding::Quadratic => {}
                }
            }
        }
        scaling.a_entry = (0..a_csc.n)
            .flat_map(|j| (a_csc.colptr[j]..a_csc.colptr[j + 1]).map(move |_| j))
            .map(|j| scaling.column[j])
            .collect();
        scaling.row = vec![1.0; m];
        let mut solver_p = p_csc.clone();
        let mut largest_curvature: f64 = 0.0;
        for j in 0..solver_p.n {
            for idx in solver_p.colptr[j]..solver_p.colptr[j + 1] {
                let i = solver_p.rowval[idx];
                solver_p.nzval[idx] *= scaling.column[i] * scaling.column[j];
                if i == j {
                    largest_curvature = largest_curvature.max(solver_p.nzval[idx].abs());
                }
            }
        }
        for (v, d) in q.iter().zip(&scaling.column) {
            largest_curvature = largest_curvature.max((v * d).abs());
        }
        if largest_curvature > 0.0 && largest_curvature.is_finite() {
            scaling.cost = 1.0 / largest_curvature;
        }
        solver_p.nzval.iter_mut().for_each(|v| *v *= scaling.cost);
        let mut solver_a_csc = a_csc.clone();
        for (v, d) in solver_a_csc.nzval.iter_mut().zip(&scaling.a_entry) {
            *v *= d;
        }
        let solver_q: Vec<f64> = q
            .iter()
            .zip(&scaling.column)
            .map(|(v, d)| v * d * scaling.cost)
            .collect();
        let default_settings = settings(
            spec.settings.solver_profile,
            spec.settings.solver_tolerance,
            spec.settings.solver_max_iterations,
            false,
        )?;
        let robust_settings = settings(
            spec.settings.solver_profile,
            spec.settings.solver_tolerance,
            spec.settings.solver_max_iterations,
            true,
        )?;
        let plain_solver =
            DefaultSolver::new(&p_csc, &q, &a_csc, &b, &cones, default_settings.clone())
                .map_err(|e| MpcError::Setup(e.to_string()))?;
        let scaled_solver = DefaultSolver::new(
            &solver_p,
            &solver_q,
            &solver_a_csc,
            &b,
            &cones,
            default_settings.clone(),
        )
        .map_err(|e| MpcError::Setup(e.to_string()))?;
        let plain = Scaling {
            column: vec![1.0; n_vars],
            a_entry: vec![1.0; a_values.len()],
            cost: 1.0,
            row: vec![1.0; m],
        };
        Ok(Self {
            model: Model::new(spec)?,
            slack_offset,
            assignment: vec![None; slots.len()],
            slots,
            class_slots,
            encodings,
            solver: [plain_solver, scaled_solver],
            settings: [default_settings.clone(), default_settings],
            robust_settings: [robust_settings.clone(), robust_settings],
            active: PLAIN,
            origin: vec![0.0; q.len()],
            shifted_b: b.clone(),
            shifted_q: q.clone(),
            solver_a: a_values.clone(),
            solver_b: b.clone(),
            solver_q,
            scaling: [plain, scaling],
            a_values,
            b,
            q,
            a_pattern: a_csc,
            p_upper: p_csc,
            hard_rows,
            previous_inputs: None,
            stats: MpcStats::default(),
        })
    }

    /// The spec this solver was built for.
    pub fn spec(&self) -> &MpcSpec {
        &self.model.spec
    }

    /// Lifetime counters.
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// Forgets the previous plan (the next [`WarmStart::ShiftPrevious`](crate::WarmStart::ShiftPrevious) is cold).
    pub fn reset(&mut self) {
        self.previous_inputs = None;
    }

    /// Writes the linearisation of every active keep-out about `states` into `A` and `b`.
    ///
    /// With `break_symmetry`, each linearisation point is first moved sideways (counter-clockwise
    /// around the keep-out) by 2 % of the margin. Any linearisation point gives a conservative
    /// constraint (`f` is convex), so this stays safe; it only keeps SCP from stalling on a
    /// symmetric head-on approach, where the untouched linearisation can only push back.
    fn linearise(&mut self, keep_outs: &[KeepOut], states: &[f64], break_symmetry: bool) {
        let nx = self.model.nx;
        let [px, py] = self.model.spec.position;
        for (slot_idx, slot) in self.slots.iter().enumerate() {
            let margin = self.model.spec.keep_outs[slot.class].margin;
            for k in 1..=self.model.n {
                let [cx, cy] = slot.coefficients[k - 1];
                let row = slot.rows[k - 1];
                match self.assignment[slot_idx] {
                    None => {
                        self.a_values[cx] = 0.0;
                        self.a_values[cy] = 0.0;
                        self.b[row] = 1.0;
                        self.scaling[SCALED].row[row] = 1.0;
                    }
                    Some(i) => {
                        let mut p = [states[k * nx + px], states[k * nx + py]];
                        if break_symmetry {
                            let (_, g) = keep_outs[i].geometry.value_and_gradient(k, p);
                            let norm = g[0].hypot(g[1]);
                            if norm > 0.0 {
                                let shift = 0.02 * margin / norm;
                                p = [p[0] - g[1] * shift, p[1] + g[0] * shift];
                            }
                        }
                        let (f, g) = keep_outs[i].geometry.value_and_gradient(k, p);
                        // g·p + ε s ≥ margin² − f + g·p̄   ⇔   b − A z ≥ 0.
                        let r = margin * margin - f + g[0] * p[0] + g[1] * p[1];
                        self.a_values[cx] = -g[0];
                        self.a_values[cy] = -g[1];
                        self.b[row] = -r;
                        let largest = (g[0] * self.scaling[SCALED].a_entry[cx])
                            .abs()
                            .max((g[1] * self.scaling[SCALED].a_entry[cy]).abs())
                            .max(
                                self.model.spec.keep_outs[slot.class].penalty.scale
                                    * self.scaling[SCALED].column
                                        [self.slack_offset + slot_idx * self.model.n + (k - 1)],
                            );
                        self.scaling[SCALED].row[row] = if largest > 0.0 && largest.is_finite() {
                            1.0 / largest
                        } else {
                            1.0
                        };
                    }
                }
            }
        }
    }

    /// Tightens every hard bound by `backoff` inside the solver.
    fn set_backoff(&mut self, backoff: f64) {
        for &(row, bound) in &self.hard_rows {
            self.b[row] = bound - backoff;
        }
    }

    /// Solves the current convex subproblem as written; where that fails (also on its robust
    /// retry), scaled ([`Scaling`]). A subproblem clarabel solves as written is solved exactly
    /// as before scaling existed, so only failures move.
    fn solve_subproblem(
        &mut self,
        retries: &mut u32,
        objective_scale: f64,
    ) -> Result<(), SubproblemStatus> {
        self.active = PLAIN;
        if self.solve_active(retries, objective_scale).is_ok() {
            return Ok(());
        }
        self.active = SCALED;
        self.stats.scaled_retries += 1;
        self.solve_active(retries, objective_scale)
    }

    /// Solves the current convex subproblem in the `active` formulation, retrying once with
    /// robust settings.
    ///
    /// The solver works on deviations from the origin, whose objective is near zero, so its
    /// relative gap test would be an absolute one; the absolute gap tolerance is therefore
    /// scaled by `objective_scale` (the true objective at the origin), making the subproblem
    /// accuracy relative to the problem's objective as intended.
    fn solve_active(
        &mut self,
        retries: &mut u32,
        objective_scale: f64,
    ) -> Result<(), SubproblemStatus> {
        if self.model.spec.settings.solver_profile == SolverProfile::Tuned {
            let tol_abs = self.scaling[self.active].cost
                * self.model.spec.settings.solver_tolerance
                * objective_scale.abs().max(1.0);
            if (self.settings[self.active].tol_gap_abs - tol_abs).abs() > 1e-3 * tol_abs {
                self.settings[self.active].tol_gap_abs = tol_abs;
                self.robust_settings[self.active].tol_gap_abs = tol_abs;
                self.solver[self.active]
                    .update_settings(self.settings[self.active].clone())
                    .map_err(|_| SubproblemStatus::Other)?;
            }
        }
        // Around the origin z̄: q' = q + P z̄, b' = b − A z̄.
        self.shifted_q.copy_from_slice(&self.q);
        let p = &self.p_upper;
        for j in 0..p.n {
            for idx in p.colptr[j]..p.colptr[j + 1] {
                let (i, v) = (p.rowval[idx], p.nzval[idx]);
                self.shifted_q[i] += v * self.origin[j];
                if i != j {
                    self.shifted_q[j] += v * self.origin[i];
                }
            }
        }
        self.shifted_b.copy_from_slice(&self.b);
        let a = &self.a_pattern;
        for j in 0..a.n {
            let zj = self.origin[j];
            if zj != 0.0 {
                for idx in a.colptr[j]..a.colptr[j + 1] {
                    self.shifted_b[a.rowval[idx]] -= self.a_values[idx] * zj;
                }
            }
        }
        for ((a, v), d) in self
            .solver_a
            .iter_mut()
            .zip(&self.a_values)
            .zip(&self.scaling[self.active].a_entry)
        {
            *a = v * d;
        }
        for (a, row) in self.solver_a.iter_mut().zip(&self.a_pattern.rowval) {
            *a *= self.scaling[self.active].row[*row];
        }
        for ((b, v), r) in self
            .solver_b
            .iter_mut()
            .zip(&self.shifted_b)
            .zip(&self.scaling[self.active].row)
        {
            *b = v * r;
        }
        let cost = self.scaling[self.active].cost;
        for ((q, v), d) in self
            .solver_q
            .iter_mut()
            .zip(&self.shifted_q)
            .zip(&self.scaling[self.active].column)
        {
            *q = v * d * cost;
        }
        let update = |s: &mut Self| -> Result<(), SubproblemStatus> {
            s.solver[s.active]
                .update_A(&s.solver_a)
                .map_err(|_| SubproblemStatus::Other)?;
            s.solver[s.active]
                .update_b(&s.solver_b)
                .map_err(|_| SubproblemStatus::Other)?;
            s.solver[s.active]
                .update_q(&s.solver_q)
                .map_err(|_| SubproblemStatus::Other)
        };
        update(self)?;
        self.solver[self.active].solve();
        self.stats.solver_iterations += u64::from(self.solver[self.active].solution.iterations);
        if self.solver[self.active].solution.status == SolverStatus::Solved {
            return Ok(());
        }
        let first = subproblem_status(self.solver[self.active].solution.status);
        if matches!(first, SubproblemStatus::PrimalInfeasible) {
            return Err(first);
        }
        *retries += 1;
        self.stats.retries += 1;
        let ok = self.solver[self.active]
            .update_settings(self.robust_settings[self.active].clone())
            .is_ok();
        if ok {
            self.solver[self.active].solve();
            self.stats.solver_iterations += u64::from(self.solver[self.active].solution.iterations);
        }
        let status = self.solver[self.active].solution.status;
        let _ = self.solver[self.active].update_settings(self.settings[self.active].clone());
        if ok && status == SolverStatus::Solved {
            Ok(())
        } else {
            Err(subproblem_status(status))
        }
    }

    /// The subproblem's inputs: origin plus deviation.
    fn read_inputs(&self, inputs: &mut [f64]) {
        for (((u, o), d), scale) in inputs
            .iter_mut()
            .zip(&self.origin)
            .zip(&self.solver[self.active].solution.x)
            .zip(&self.scaling[self.active].column)
        {
            *u = o + d * scale;
        }
    }

    /// Solves one MPC problem.
    ///
    /// Never panics and never returns NaN: if no acceptable plan exists, the solution carries
    /// the fallback plan and a [`MpcStatus::Fallback`] status.
    ///
    /// # Errors
    /// Bad input only: wrong sizes, non-finite numbers, unknown keep-out classes, more
    /// keep-outs than a class's capacity.
    pub fn solve(&mut self, input: &MpcInput<'_>) -> Result<MpcSolution, MpcError> {
        self.model.check_input(input)?;
        let (nx, nu, n) = (self.model.nx, self.model.nu, self.model.n);
        self.stats.solves += 1;

        // Assign geometries to slots.
        self.assignment.iter_mut().for_each(|a| *a = None);
        let mut used = vec![0usize; self.class_slots.len()];
        for (i, ko) in input.keep_outs.iter().enumerate() {
            let slot = self.class_slots[ko.class][used[ko.class]];
            used[ko.class] += 1;
            self.assignment[slot] = Some(i);
        }

        // Per-solve data: dynamics right-hand side and the reference in q.
        let mut ax0 = vec![0.0; nx];
        mul_add(
            self.model.spec.dynamics.state_matrix(),
            input.initial_state,
            &mut ax0,
        );
        self.b[..nx].copy_from_slice(&ax0);
        let x_offset = n * nu;
        match &self.model.spec.objective {
            Objective::Tracking {
                output,
                output_weight,
                terminal_weight,
                ..
            } => {
                let target = nalgebra::DVector::from_column_slice(input.reference);
                let lin = -2.0 * output.transpose() * output_weight * &target;
                for k in 1..n {
                    self.q[x_offset + (k - 1) * nx..x_offset + k * nx]
                        .copy_from_slice(lin.as_slice());
                }
                let last = match terminal_weight {
                    Some(t) => -2.0 * output.transpose() * t * &target,
                    None => nalgebra::DVector::zeros(nx),
                };
                self.q[x_offset + (n - 1) * nx..x_offset + n * nx].copy_from_slice(last.as_slice());
            }
            Objective::Shielding {
                first_input_weight, ..
            } => {
                let u_ref = nalgebra::DVector::from_column_slice(input.reference);
                let lin = -2.0 * first_input_weight * u_ref;
                self.q[..nu].copy_from_slice(lin.as_slice());
            }
        }

        // First linearisation.
        let mut lin_inputs = self
            .model
            .initial_inputs(input.warm_start, self.previous_inputs.as_deref());
        let mut lin_states = Vec::with_capacity((n + 1) * nx);
        self.model
            .simulate(input.initial_state, &lin_inputs, &mut lin_states);

        let tolerance = self.model.spec.settings.tolerance;
        let check_tol = self.model.spec.settings.feasibility_check_tolerance;
        let mut linearisations = 0;
        let mut retries = 0;
        let mut total_tightenings = 0;
        let iterations_before = self.stats.solver_iterations;
        let mut have_plan = false;
        let mut best_objective = f64::INFINITY;
        let mut first_linearisation = true;
        let rel_tol = self.model.spec.settings.solver_tolerance;
        let mut status = MpcStatus::NotConverged(ScpStop::IterationLimit);
        let mut converged_by = None;
        let mut inputs = vec![0.0; n * nu];
        let mut states = Vec::with_capacity((n + 1) * nx);
        for _ in 0..self.model.spec.settings.max_iterations {
            self.linearise(input.keep_outs, &lin_states, first_linearisation);
            self.origin[..n * nu].copy_from_slice(&lin_inputs);
            self.origin[x_offset..x_offset + n * nx].copy_from_slice(&lin_states[nx..]);
            let origin_objective = if best_objective.is_finite() {
                best_objective
            } else {
                self.model.true_objective(input, &lin_inputs, &lin_states).0
            };
            first_linearisation = false;
            linearisations += 1;
            if let Err(sub) = self.solve_subproblem(&mut retries, origin_objective) {
                status = if have_plan {
                    MpcStatus::NotConverged(ScpStop::Subproblem(sub))
                } else {
                    MpcStatus::Fallback(SolveFailure::Subproblem(sub))
                };
                break;
            }
            self.read_inputs(&mut inputs);
            self.model.project_inputs(&mut inputs);
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            let mut violation = self.model.hard_violation(&inputs, &states);
            // Solver round-off relative to a large problem scale can leave the re-simulated
            // plan slightly outside a hard bound: tighten the bounds by what was seen, re-solve.
            let mut backoff = self.model.spec.settings.hard_backoff;
            let mut tightenings = 0;
            while violation > check_tol && tightenings < 3 {
                tightenings += 1;
                total_tightenings += 1;
                self.stats.tightenings += 1;
                backoff += 2.0 * violation;
                self.set_backoff(backoff);
                let solved = self.solve_subproblem(&mut retries, origin_objective);
                if solved.is_ok() {
                    self.read_inputs(&mut inputs);
                    self.model.project_inputs(&mut inputs);
                    self.model
                        .simulate(input.initial_state, &inputs, &mut states);
                    violation = self.model.hard_violation(&inputs, &states);
                }
            }
            if tightenings > 0 {
                self.set_backoff(self.model.spec.settings.hard_backoff);
            }
            if violation > check_tol {
                status = if have_plan {
                    MpcStatus::NotConverged(ScpStop::Subproblem(SubproblemStatus::Other))
                } else {
                    MpcStatus::Fallback(SolveFailure::HardConstraintViolation { violation })
                };
                break;
            }
            have_plan = true;
            let moved = inputs
                .iter()
                .zip(&lin_inputs)
                .chain(states.iter().zip(&lin_states))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let (objective, _) = self.model.true_objective(input, &inputs, &states);
            // Subproblems are solved to a relative tolerance, so the true objective (which
            // sequential convex programming never increases in exact arithmetic) is only known
            // to about that much: a decrease below it means convergence.
            let stalled = objective > best_objective - rel_tol * objective.abs().max(1.0);
            if objective < best_objective {
                best_objective = objective;
                lin_inputs.copy_from_slice(&inputs);
                std::mem::swap(&mut lin_states, &mut states);
            }
            // The subproblem was solved to a tolerance relative to the objective at its origin;
            // when the plan's objective is far below that, solve again around the plan before
            // trusting any convergence test.
            let accurate = origin_objective.abs().max(1.0) <= 10.0 * objective.abs().max(1.0);
            converged_by = if !accurate {
                None
            } else if moved < tolerance {
                Some(Convergence::StepBelowTolerance)
            } else if stalled {
                Some(Convergence::ObjectiveStalled)
            } else if self.keep_outs_inactive(input.keep_outs, &lin_states) {
                Some(Convergence::KeepOutsInactive)
            } else {
                None
            };
            if converged_by.is_some() {
                status = MpcStatus::Solved;
                break;
            }
        }
        // `lin_*` hold the last accepted plan.
        let (inputs, states) = if status.has_plan() {
            (lin_inputs, lin_states)
        } else {
            let fallback = self.model.fallback_inputs(input.initial_state);
            let mut states = Vec::with_capacity((n + 1) * nx);
            self.model
                .simulate(input.initial_state, &fallback, &mut states);
            (fallback, states)
        };
        match status {
            MpcStatus::Solved => self.stats.solved += 1,
            MpcStatus::NotConverged(_) => self.stats.not_converged += 1,
            MpcStatus::Fallback(_) => self.stats.fallbacks += 1,
        }
        self.stats.linearisations += u64::from(linearisations);
        let (objective, max_slack) = self.model.true_objective(input, &inputs, &states);
        self.previous_inputs = status.has_plan().then(|| inputs.clone());
        Ok(MpcSolution {
            status,
            inputs,
            states,
            objective,
            max_slack,
            linearisations,
            solver_iterations: (self.stats.solver_iterations - iterations_before) as u32,
            retries,
            tightenings: total_tightenings,
            converged_by,
            optimality_gap: None,
            horizon: n,
        })
    }

    /// Whether the last subproblem's keep-out rows were all slack with zero slack variables
    /// and the true keep-outs hold along `states`: then the plan is the optimum of the problem
    /// without keep-outs, feasible for the true one, so SCP has converged.
    fn keep_outs_inactive(&self, keep_outs: &[KeepOut], states: &[f64]) -> bool {
        let sol = &self.solver[self.active].solution;
        let [px, py] = self.model.spec.position;
        self.slots.iter().enumerate().all(|(slot_idx, slot)| {
            let Some(i) = self.assignment[slot_idx] else {
                return true;
            };
            let margin2 = self.model.spec.keep_outs[slot.class].margin.powi(2);
            let eps = self.model.spec.keep_outs[slot.class].penalty.scale;
            (1..=self.model.n).all(|k| {
                // The row's slack without the slack variable's contribution: positive means the
                // linearised keep-out holds with room to spare even at zero slack.
                let col = self.slack_offset + slot_idx * self.model.n + (k - 1);
                let slack = sol.x[col] * self.scaling[self.active].column[col];
                let row = slot.rows[k - 1];
                let row_slack = sol.s[row] / self.scaling[self.active].row[row] - eps * slack;
                let p = [
                    states[k * self.model.nx + px],
                    states[k * self.model.nx + py],
                ];
                let (f, _) = keep_outs[i].geometry.value_and_gradient(k, p);
                row_slack > 1e-4 * margin2.max(1.0) && f >= margin2
            })
        })
    }

    /// Whether a plan meets every hard constraint to the feasibility check's tolerance.
    pub(crate) fn meets_hard_constraints(&self, inputs: &[f64], states: &[f64]) -> bool {
        self.model.hard_violation(inputs, states)
            <= self.model.spec.settings.feasibility_check_tolerance
    }

    /// How each class's slack penalty is encoded, for diagnostics.
    pub fn penalty_encodings(&self) -> Vec<&'static str> {
        self.encodings
            .iter()
            .map(|e| match e {
                Encoding::Linear => "linear",
                Encoding::Quadratic => "quadratic",
                Encoding::Chain(_) => "chained second-order cones",
                Encoding::PowerCone(_) => "power cone",
            })
            .collect()
    }
}
