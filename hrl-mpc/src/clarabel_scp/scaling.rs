//! [`Scaling`], the scaled formulation solved where a subproblem as written fails.

use clarabel::algebra::CscMatrix;

use super::layout::{Encoding, Layout};
use crate::spec::{HardConstraint, MpcSpec};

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
pub(super) struct Scaling {
    /// `D`, per variable.
    pub(super) column: Vec<f64>,
    /// `D` of the column of each entry of `A`, in `A`'s value order.
    pub(super) a_entry: Vec<f64>,
    /// The objective's factor.
    pub(super) cost: f64,
    /// Per row of `A`, its factor: 1 but for the keep-out rows, each divided by its largest
    /// coefficient (in the scaled variables) when linearised.
    pub(super) row: Vec<f64>,
}

impl Scaling {
    /// The column sizes of the inputs and states from the hard constraints (the rest 1).
    pub(super) fn new(spec: &MpcSpec, n_vars: usize, x_offset: usize, slack_offset: usize) -> Self {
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

    /// The scaling of the problem as written: every factor 1.
    pub(super) fn identity(n_vars: usize, n_entries: usize, m: usize) -> Self {
        Self {
            column: vec![1.0; n_vars],
            a_entry: vec![1.0; n_entries],
            cost: 1.0,
            row: vec![1.0; m],
        }
    }

    /// Sizes the keep-out slacks' columns and their penalties' auxiliaries'.
    pub(super) fn size_slacks(&mut self, spec: &MpcSpec, layout: &Layout, encodings: &[Encoding]) {
        // A slack `s = ξ/ε` is at most `margin²/ε` (`ξ ≤ margin²`), and its penalty's
        // auxiliaries are powers of it.
        // (Clamped to 1e-4 … 1e4: wider, as 1e-8 … 1e8, measured worse on the clearly
        // feasible extreme problems of `tests/fuzz.rs`, high powers then dominating.)
        let size = |v: f64| v.clamp(1e-4, 1e4);
        for (slot, &c) in layout.slot_class.iter().enumerate() {
            let class = &spec.keep_outs[c];
            let most = class.margin * class.margin / class.penalty.scale;
            let per = encodings[c].n_aux();
            for k in 1..=layout.n {
                self.column[layout.slack_col(slot, k)] = size(most);
                match encodings[c] {
                    Encoding::Chain(m) => {
                        for j in 0..(m - 1) as usize {
                            self.column[layout.aux_col(slot, k, j, per)] =
                                size(most.powi(1 << (j + 1)));
                        }
                    }
                    Encoding::PowerCone(alpha) => {
                        self.column[layout.aux_col(slot, k, 0, per)] = size(most.powf(1.0 / alpha));
                    }
                    Encoding::Linear | Encoding::Quadratic => {}
                }
            }
        }
    }

    /// Sets the entries' column factors from `a`'s pattern and every row's factor to 1.
    pub(super) fn set_entries(&mut self, a: &CscMatrix<f64>, m: usize) {
        self.a_entry = (0..a.n)
            .flat_map(|j| (a.colptr[j]..a.colptr[j + 1]).map(move |_| j))
            .map(|j| self.column[j])
            .collect();
        self.row = vec![1.0; m];
    }

    /// The scaled problem's `P`, `A` and `q`; sets the objective's factor from the largest
    /// curvature or linear cost in the scaled variables.
    pub(super) fn scale_problem(
        &mut self,
        p: &CscMatrix<f64>,
        q: &[f64],
        a: &CscMatrix<f64>,
    ) -> (CscMatrix<f64>, CscMatrix<f64>, Vec<f64>) {
        let mut solver_p = p.clone();
        let mut largest_curvature: f64 = 0.0;
        for j in 0..solver_p.n {
            for idx in solver_p.colptr[j]..solver_p.colptr[j + 1] {
                let i = solver_p.rowval[idx];
                solver_p.nzval[idx] *= self.column[i] * self.column[j];
                if i == j {
                    largest_curvature = largest_curvature.max(solver_p.nzval[idx].abs());
                }
            }
        }
        for (v, d) in q.iter().zip(&self.column) {
            largest_curvature = largest_curvature.max((v * d).abs());
        }
        if largest_curvature > 0.0 && largest_curvature.is_finite() {
            self.cost = 1.0 / largest_curvature;
        }
        solver_p.nzval.iter_mut().for_each(|v| *v *= self.cost);
        let mut solver_a = a.clone();
        for (v, d) in solver_a.nzval.iter_mut().zip(&self.a_entry) {
            *v *= d;
        }
        let solver_q: Vec<f64> = q
            .iter()
            .zip(&self.column)
            .map(|(v, d)| v * d * self.cost)
            .collect();
        (solver_p, solver_a, solver_q)
    }
}
