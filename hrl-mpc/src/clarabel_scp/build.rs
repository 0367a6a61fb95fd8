//! [`ClarabelMpc`]'s construction (what [`MpcSolver::new`](crate::MpcSolver::new) and
//! `with_settings` call): the second-order cone program's structure, built once: the objective's
//! `P` and `q`, the constraint rows grouped by cone ([`Constraints`]), the scaled copy and the
//! two solvers.

use clarabel::solver::{DefaultSolver, SupportedConeT};

use super::layout::{Encoding, Layout, Slot};
use super::scaling::Scaling;
use super::settings::clarabel_settings;
use super::triplets::Triplets;
use super::{ClarabelMpc, PLAIN};
use crate::error::MpcError;
use crate::plan::CheckedSpec;
use crate::settings::ClarabelSettings;
use crate::solver::SolverState;
use crate::spec::{HardConstraint, MpcSpec, Objective};

impl ClarabelMpc {
    /// Builds the solver's structure for `model` ([`MpcSolver::with_settings`](crate::MpcSolver::with_settings)).
    pub(super) fn build(model: CheckedSpec, settings: ClarabelSettings) -> Result<Self, MpcError> {
        settings.validate()?;
        let spec = &model.spec;
        let encodings = Encoding::of_classes(spec, settings.penalty_encoding);
        let layout = Layout::new(spec, &encodings);
        let (p, q) = objective(spec, &layout, &encodings);
        let rows = Constraints::new(spec, &layout, &encodings, settings.shared.hard_backoff);
        let Constraints {
            a,
            b,
            cones,
            mut slots,
            coefficient_handles,
            hard_rows,
        } = rows;

        let n_vars = layout.n_vars;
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
        let mut scaling = Scaling::new(spec, n_vars, layout.x_offset, layout.slack_offset);
        scaling.size_slacks(spec, &layout, &encodings);
        scaling.set_entries(&a_csc, m);
        let (solver_p, solver_a_csc, solver_q) = scaling.scale_problem(&p_csc, &q, &a_csc);
        let default_settings = clarabel_settings(&settings, false)?;
        let robust_settings = clarabel_settings(&settings, true)?;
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
        let plain = Scaling::identity(n_vars, a_values.len(), m);
        Ok(Self {
            model,
            settings,
            slack_offset: layout.slack_offset,
            assignment: vec![None; slots.len()],
            slots,
            class_slots: layout.class_slots,
            encodings,
            solver: [plain_solver, scaled_solver],
            subproblem_settings: [default_settings.clone(), default_settings],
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
            solve_iterations: 0,
            state: SolverState::default(),
        })
    }
}

/// Adds the upper triangle of `m + mᵀ` on the columns `cols(0..)` to `p`.
fn push_block(p: &mut Triplets, cols: &dyn Fn(usize) -> usize, m: &nalgebra::DMatrix<f64>) {
    for j in 0..m.ncols() {
        for i in 0..=j {
            let v = m[(i, j)] + m[(j, i)];
            if v != 0.0 {
                p.push(cols(i), cols(j), v);
            }
        }
    }
}

/// The objective: the upper triangle of `P` and `q` (the reference's part of `q` is written
/// per solve).
fn objective(spec: &MpcSpec, layout: &Layout, encodings: &[Encoding]) -> (Triplets, Vec<f64>) {
    let n = layout.n;
    let mut p = Triplets::default();
    let mut q = vec![0.0; layout.n_vars];
    match &spec.objective {
        Objective::Tracking {
            output,
            output_weight,
            input_weight,
            terminal_weight,
        } => {
            let stage = output.transpose() * output_weight * output;
            for k in 0..n {
                push_block(&mut p, &|i| layout.u_col(k, i), input_weight);
            }
            for k in 1..n {
                push_block(&mut p, &|i| layout.x_col(k, i), &stage);
            }
            if let Some(t) = terminal_weight {
                let terminal = output.transpose() * t * output;
                push_block(&mut p, &|i| layout.x_col(n, i), &terminal);
            }
        }
        Objective::Shielding {
            first_input_weight,
            input_weight,
        } => {
            push_block(&mut p, &|i| layout.u_col(0, i), first_input_weight);
            for k in 1..n {
                push_block(&mut p, &|i| layout.u_col(k, i), input_weight);
            }
        }
    }
    for (slot, &c) in layout.slot_class.iter().enumerate() {
        let w = spec.keep_outs[c].penalty.weight;
        let per = encodings[c].n_aux();
        for k in 1..=n {
            match encodings[c] {
                Encoding::Linear => q[layout.slack_col(slot, k)] = w,
                Encoding::Quadratic => {
                    p.push(
                        layout.slack_col(slot, k),
                        layout.slack_col(slot, k),
                        2.0 * w,
                    );
                }
                Encoding::Chain(_) => {
                    let last = layout.aux_col(slot, k, per - 1, per);
                    p.push(last, last, 2.0 * w);
                }
                Encoding::PowerCone(_) => q[layout.aux_col(slot, k, 0, per)] = w,
            }
        }
    }
    (p, q)
}

/// The constraint rows `b − A z ∈ K`, grouped by cone, as they are added.
struct Constraints {
    a: Triplets,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// The keep-out slots (their coefficients' positions filled in once `A` is built).
    slots: Vec<Slot>,
    /// Per slot and step, the [`Triplets`] handles of the two position coefficients.
    coefficient_handles: Vec<Vec<[usize; 2]>>,
    /// Rows whose constant is a hard bound, with the bound (tightened by the back-off).
    hard_rows: Vec<(usize, f64)>,
}

impl Constraints {
    /// Every row: the dynamics (zero cone), the keep-outs, linear-penalty slacks and boxes
    /// (nonnegative cone), norm balls and penalty chains (second-order cones), power cones.
    fn new(spec: &MpcSpec, layout: &Layout, encodings: &[Encoding], backoff: f64) -> Self {
        let mut rows = Self {
            a: Triplets::default(),
            b: Vec::new(),
            cones: Vec::new(),
            slots: Vec::with_capacity(layout.slot_class.len()),
            coefficient_handles: Vec::with_capacity(layout.slot_class.len()),
            hard_rows: Vec::new(),
        };
        rows.dynamics(spec, layout);
        let nonneg_start = rows.b.len();
        rows.keep_outs(spec, layout, encodings);
        rows.boxes(spec, layout, backoff);
        if rows.b.len() > nonneg_start {
            rows.cones.push(SupportedConeT::NonnegativeConeT(
                rows.b.len() - nonneg_start,
            ));
        }
        rows.norm_balls(spec, layout, backoff);
        rows.penalty_chains(layout, encodings);
        rows.power_cones(layout, encodings);
        rows
    }

    /// Dynamics: x_{k+1} − A x_k − B u_k = 0 (b = A x_0 at k = 0, set per solve).
    fn dynamics(&mut self, spec: &MpcSpec, layout: &Layout) {
        let (nx, nu, n) = (layout.nx, layout.nu, layout.n);
        let a_mat = spec.dynamics.state_matrix().clone();
        let b_mat = spec.dynamics.input_matrix().clone();
        let (a, b) = (&mut self.a, &mut self.b);
        for k in 0..n {
            for i in 0..nx {
                let row = b.len();
                a.push(row, layout.x_col(k + 1, i), 1.0);
                if k > 0 {
                    for j in 0..nx {
                        if a_mat[(i, j)] != 0.0 {
                            a.push(row, layout.x_col(k, j), -a_mat[(i, j)]);
                        }
                    }
                }
                for j in 0..nu {
                    if b_mat[(i, j)] != 0.0 {
                        a.push(row, layout.u_col(k, j), -b_mat[(i, j)]);
                    }
                }
                b.push(0.0);
            }
        }
        self.cones.push(SupportedConeT::ZeroConeT(n * nx));
    }

    /// The keep-out rows (coefficients written per linearisation) and, for linear penalties,
    /// `s ≥ 0`.
    fn keep_outs(&mut self, spec: &MpcSpec, layout: &Layout, encodings: &[Encoding]) {
        let n = layout.n;
        let [px, py] = spec.position;
        let (a, b) = (&mut self.a, &mut self.b);
        for (slot, &c) in layout.slot_class.iter().enumerate() {
            let eps = spec.keep_outs[c].penalty.scale;
            let mut rows = Vec::with_capacity(n);
            let mut handles = Vec::with_capacity(n);
            for k in 1..=n {
                let row = b.len();
                let hx = a.push(row, layout.x_col(k, px), 0.0);
                let hy = a.push(row, layout.x_col(k, py), 0.0);
                a.push(row, layout.slack_col(slot, k), -eps);
                b.push(1.0);
                rows.push(row);
                handles.push([hx, hy]);
            }
            self.slots.push(Slot {
                class: c,
                rows,
                coefficients: Vec::new(),
            });
            self.coefficient_handles.push(handles);
            if matches!(encodings[c], Encoding::Linear) {
                for k in 1..=n {
                    let row = b.len();
                    a.push(row, layout.slack_col(slot, k), -1.0);
                    b.push(0.0);
                }
            }
        }
    }

    /// Input and state boxes, the state bounds tightened by the back-off.
    fn boxes(&mut self, spec: &MpcSpec, layout: &Layout, backoff: f64) {
        let n = layout.n;
        let (a, b) = (&mut self.a, &mut self.b);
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
                    let col = if is_input {
                        layout.u_col(k, i)
                    } else {
                        layout.x_col(k, i)
                    };
                    if hi.is_finite() {
                        let row = b.len();
                        a.push(row, col, 1.0);
                        if !is_input {
                            self.hard_rows.push((row, *hi));
                        }
                        b.push(hi - backoff);
                    }
                    if lo.is_finite() {
                        let row = b.len();
                        a.push(row, col, -1.0);
                        if !is_input {
                            self.hard_rows.push((row, -lo));
                        }
                        b.push(-(lo + backoff));
                    }
                }
            }
        }
    }

    /// Input and state norm balls, the state balls tightened by the back-off.
    fn norm_balls(&mut self, spec: &MpcSpec, layout: &Layout, backoff: f64) {
        let (nu, n) = (layout.nu, layout.n);
        let (a, b) = (&mut self.a, &mut self.b);
        for h in &spec.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    // Input bounds are met exactly by projecting the inputs after each solve,
                    // so they need no back-off.
                    for k in 0..n {
                        b.push(*max);
                        for i in 0..nu {
                            let row = b.len();
                            a.push(row, layout.u_col(k, i), -1.0);
                            b.push(0.0);
                        }
                        self.cones.push(SupportedConeT::SecondOrderConeT(1 + nu));
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for k in 1..=n {
                        self.hard_rows.push((b.len(), *radius));
                        b.push((radius - backoff).max(0.0));
                        for (&i, c) in indices.iter().zip(center) {
                            let row = b.len();
                            a.push(row, layout.x_col(k, i), -1.0);
                            b.push(-c);
                        }
                        self.cones
                            .push(SupportedConeT::SecondOrderConeT(1 + indices.len()));
                    }
                }
                _ => {}
            }
        }
    }

    /// The chained rotated second-order cones of `q = 2^m` (m ≥ 2) penalties.
    fn penalty_chains(&mut self, layout: &Layout, encodings: &[Encoding]) {
        let (a, b) = (&mut self.a, &mut self.b);
        for (slot, &c) in layout.slot_class.iter().enumerate() {
            if let Encoding::Chain(m) = encodings[c] {
                let per = encodings[c].n_aux();
                for k in 1..=layout.n {
                    for j in 0..(m - 1) as usize {
                        // a_j ≥ y², y = s (j = 0) or a_{j−1}:
                        // ((a+1)/2, y, (a−1)/2) ∈ SOC.
                        let a_col = layout.aux_col(slot, k, j, per);
                        let y_col = if j == 0 {
                            layout.slack_col(slot, k)
                        } else {
                            layout.aux_col(slot, k, j - 1, per)
                        };
                        let r = b.len();
                        a.push(r, a_col, -0.5);
                        b.push(0.5);
                        a.push(r + 1, y_col, -1.0);
                        b.push(0.0);
                        a.push(r + 2, a_col, -0.5);
                        b.push(-0.5);
                        self.cones.push(SupportedConeT::SecondOrderConeT(3));
                    }
                }
            }
        }
    }

    /// Power cones: (t, 1, s) ∈ K_α, t ≥ |s|^q.
    fn power_cones(&mut self, layout: &Layout, encodings: &[Encoding]) {
        let (a, b) = (&mut self.a, &mut self.b);
        for (slot, &c) in layout.slot_class.iter().enumerate() {
            if let Encoding::PowerCone(alpha) = encodings[c] {
                for k in 1..=layout.n {
                    let r = b.len();
                    a.push(r, layout.aux_col(slot, k, 0, 1), -1.0);
                    b.push(0.0);
                    b.push(1.0);
                    a.push(r + 2, layout.slack_col(slot, k), -1.0);
                    b.push(0.0);
                    self.cones.push(SupportedConeT::PowerConeT(alpha));
                }
            }
        }
    }
}
