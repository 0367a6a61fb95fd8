//! What both backends share: [`CheckedSpec`], the spec checked once with its derived sizes, and
//! on it the input checks, projection onto the input constraints, exact simulation,
//! hard-constraint checks, the true objective and the fallback plan.

use crate::error::{MAX_MAGNITUDE, MpcError, bounded, size};
use crate::problem::{KeepOut, MpcInput, WarmStart};
use crate::solver::CheckedInput;
use crate::spec::{Fallback, HardConstraint, MpcSpec, Objective};

/// Euclidean norm without overflow for huge components.
pub(crate) fn stable_norm(v: &[f64]) -> f64 {
    let scale = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return scale;
    }
    scale * v.iter().map(|x| (x / scale).powi(2)).sum::<f64>().sqrt()
}

/// `out += M · v` for a column-major dense matrix.
pub(crate) fn mul_add(m: &nalgebra::DMatrix<f64>, v: &[f64], out: &mut [f64]) {
    debug_assert_eq!((m.nrows(), m.ncols()), (out.len(), v.len()));
    // Column by column (the storage is column-major), each column's products added to `out`
    // in row order: `out_i += m_ij v_j` for j, then i, without bounds checks.
    for (column, vj) in m.as_slice().chunks_exact(m.nrows()).zip(v) {
        for (o, mij) in out.iter_mut().zip(column) {
            *o += mij * vj;
        }
    }
}

/// `vᵀ M v` for a square column-major dense matrix, without allocating (the spec's validation
/// gives every weight the size of what it weighs).
pub(crate) fn quadratic_form(m: &nalgebra::DMatrix<f64>, v: &[f64]) -> f64 {
    debug_assert_eq!((m.nrows(), m.ncols()), (v.len(), v.len()));
    let mut total = 0.0;
    for (column, vj) in m.as_slice().chunks_exact(v.len()).zip(v) {
        let row_times_column: f64 = column.iter().zip(v).map(|(a, b)| a * b).sum();
        total += row_times_column * vj;
    }
    total
}

/// `len` zeros on the stack when they fit, else on the heap (a short vector without allocating
/// for the usual sizes).
fn scratch<'a>(on_stack: &'a mut [f64; 8], on_heap: &'a mut Vec<f64>, len: usize) -> &'a mut [f64] {
    if len <= on_stack.len() {
        &mut on_stack[..len]
    } else {
        on_heap.resize(len, 0.0);
        on_heap
    }
}

/// An [`MpcSpec`] checked once ([`MpcSpec::check`]), with its sizes and the braking gain of its
/// fallback: what every solver is built from, so that none checks the spec again. It reads as
/// the spec it holds (`Deref`); [`into_spec`](Self::into_spec) gives the spec back to edit.
#[derive(Debug, Clone)]
pub struct CheckedSpec {
    pub(crate) spec: MpcSpec,
    pub(crate) nx: usize,
    pub(crate) nu: usize,
    pub(crate) n: usize,
    brake_gain: Option<nalgebra::DMatrix<f64>>,
}

impl std::ops::Deref for CheckedSpec {
    type Target = MpcSpec;

    fn deref(&self) -> &MpcSpec {
        &self.spec
    }
}

impl TryFrom<MpcSpec> for CheckedSpec {
    type Error = MpcError;

    fn try_from(spec: MpcSpec) -> Result<Self, MpcError> {
        spec.check()
    }
}

impl CheckedSpec {
    /// The spec.
    pub fn spec(&self) -> &MpcSpec {
        &self.spec
    }

    /// The spec, to edit (check it again to build a solver).
    pub fn into_spec(self) -> MpcSpec {
        self.spec
    }

    /// Validates `spec` ([`MpcSpec::check`]).
    pub(crate) fn new(spec: MpcSpec) -> Result<Self, MpcError> {
        spec.validate()?;
        let brake_gain = match &spec.fallback {
            Fallback::Brake { velocity } if !velocity.is_empty() => {
                // u = −(B_vᵀ B_v)⁺ B_vᵀ A_v x minimises ‖(A x + B u)_v‖.
                let bv = spec.dynamics.input_matrix().select_rows(velocity.iter());
                let av = spec.dynamics.state_matrix().select_rows(velocity.iter());
                let pinv = bv
                    .pseudo_inverse(1e-12)
                    .map_err(|e| MpcError::Setup(e.to_string()))?;
                Some(-(pinv * av))
            }
            _ => None,
        };
        Ok(Self {
            nx: spec.dynamics.n_states(),
            nu: spec.dynamics.n_inputs(),
            n: spec.horizon,
            brake_gain,
            spec,
        })
    }

    /// The first inputs to linearise or iterate from: the warm start, or zero inputs.
    pub(crate) fn initial_inputs(
        &self,
        warm_start: WarmStart<'_>,
        previous: Option<&[f64]>,
    ) -> Vec<f64> {
        self.warm_inputs(warm_start, previous)
            .unwrap_or_else(|| vec![0.0; self.n * self.nu])
    }

    /// The warm start's inputs (projected onto the input bounds), if there is one: the given
    /// inputs, or the previous plan shifted by one step; `None` for a cold solve.
    pub(crate) fn warm_inputs(
        &self,
        warm_start: WarmStart<'_>,
        previous: Option<&[f64]>,
    ) -> Option<Vec<f64>> {
        let (n, nu) = (self.n, self.nu);
        let mut u = match (warm_start, previous) {
            (WarmStart::Inputs(u), _) => u.to_vec(),
            (WarmStart::ShiftPrevious, Some(prev)) => {
                let mut u = prev[nu..].to_vec();
                u.extend_from_slice(&prev[(n - 1) * nu..]);
                u
            }
            _ => return None,
        };
        self.project_inputs(&mut u);
        Some(u)
    }

    /// Checks a solve's data against the spec.
    ///
    /// # Errors
    /// Wrong sizes, non-finite numbers, unknown keep-out classes, more keep-outs than a
    /// class's capacity, trajectories not of `N + 1` points.
    pub fn check_input<'a>(&self, input: &MpcInput<'a>) -> Result<CheckedInput<'a>, MpcError> {
        size("initial state", self.nx, input.initial_state.len())?;
        bounded("initial state", input.initial_state)?;
        let ref_len = self.spec.objective.reference_len(self.nu);
        size("reference", ref_len, input.reference.len())?;
        bounded("reference", input.reference)?;
        let mut count = vec![0usize; self.spec.keep_outs.len()];
        for (i, ko) in input.keep_outs.iter().enumerate() {
            let Some(c) = count.get_mut(ko.class) else {
                return Err(MpcError::InvalidSpec(format!(
                    "keep-out {i} names class {}, expected < {}",
                    ko.class,
                    self.spec.keep_outs.len()
                )));
            };
            *c += 1;
            if *c > self.spec.keep_outs[ko.class].capacity {
                return Err(MpcError::InvalidSpec(format!(
                    "more than {} keep-outs of class '{}' (its capacity)",
                    self.spec.keep_outs[ko.class].capacity, self.spec.keep_outs[ko.class].name
                )));
            }
            if !ko.geometry.is_valid(MAX_MAGNITUDE) {
                return Err(MpcError::InvalidParameter {
                    name: format!("keep-out {i} geometry"),
                    value: f64::NAN,
                    expected: format!(
                        "finite coordinates, rotation and extents of magnitude ≤ {MAX_MAGNITUDE:e}"
                    ),
                });
            }
            match &ko.geometry {
                crate::KeepOutGeometry::Trajectory(points) => size(
                    &format!("keep-out {i} trajectory"),
                    self.n + 1,
                    points.len(),
                )?,
                crate::KeepOutGeometry::ShapeTrajectory { poses, .. } => size(
                    &format!("keep-out {i} shape trajectory"),
                    self.n + 1,
                    poses.len(),
                )?,
                _ => {}
            }
        }
        if let WarmStart::Inputs(u) = input.warm_start {
            size("warm-start inputs", self.n * self.nu, u.len())?;
            bounded("warm-start inputs", u)?;
        }
        Ok(CheckedInput(*input))
    }

    /// Projects each `u_k` onto the input constraints (box clamp, then norm-ball scaling).
    pub(crate) fn project_inputs(&self, inputs: &mut [f64]) {
        for u in inputs.chunks_exact_mut(self.nu) {
            for v in u.iter_mut() {
                if !v.is_finite() {
                    *v = 0.0;
                }
            }
            for h in &self.spec.hard {
                match h {
                    HardConstraint::InputBox { lower, upper } => {
                        for ((v, lo), hi) in u.iter_mut().zip(lower).zip(upper) {
                            *v = v.clamp(*lo, *hi);
                        }
                    }
                    HardConstraint::InputNorm { max } => {
                        let norm = stable_norm(u);
                        if norm > *max {
                            u.iter_mut().for_each(|v| *v *= max / norm);
                        }
                    }
                    _ => {}
                }
            }
        }
    }

    /// `x_0 … x_N` from `x_0` and the inputs (into `states`, without allocating once it has
    /// the room).
    pub(crate) fn simulate(&self, x0: &[f64], inputs: &[f64], states: &mut Vec<f64>) {
        let (nx, nu) = (self.nx, self.nu);
        states.clear();
        states.resize((self.n + 1) * nx, 0.0);
        states[..nx].copy_from_slice(x0);
        for k in 0..self.n {
            let (done, rest) = states.split_at_mut((k + 1) * nx);
            let next = &mut rest[..nx];
            mul_add(self.spec.dynamics.state_matrix(), &done[k * nx..], next);
            mul_add(
                self.spec.dynamics.input_matrix(),
                &inputs[k * nu..(k + 1) * nu],
                next,
            );
        }
    }

    /// The largest violation of any hard constraint by the plan.
    pub(crate) fn hard_violation(&self, inputs: &[f64], states: &[f64]) -> f64 {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        let mut worst: f64 = 0.0;
        for h in &self.spec.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    for u in inputs.chunks_exact(nu) {
                        worst = worst.max(u.iter().map(|v| v * v).sum::<f64>().sqrt() - max);
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for k in 1..=n {
                        let x = &states[k * nx..(k + 1) * nx];
                        let d: f64 = indices
                            .iter()
                            .zip(center)
                            .map(|(&i, c)| (x[i] - c).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        worst = worst.max(d - radius);
                    }
                }
                HardConstraint::InputBox { lower, upper } => {
                    for u in inputs.chunks_exact(nu) {
                        for ((v, lo), hi) in u.iter().zip(lower).zip(upper) {
                            worst = worst.max(lo - v).max(v - hi);
                        }
                    }
                }
                HardConstraint::StateBox { lower, upper } => {
                    for k in 1..=n {
                        for ((v, lo), hi) in
                            states[k * nx..(k + 1) * nx].iter().zip(lower).zip(upper)
                        {
                            worst = worst.max(lo - v).max(v - hi);
                        }
                    }
                }
            }
        }
        if inputs.iter().chain(states).any(|v| !v.is_finite()) {
            f64::INFINITY
        } else {
            worst
        }
    }

    /// The true objective of a plan and its largest keep-out slack.
    pub(crate) fn true_objective(
        &self,
        input: &MpcInput<'_>,
        inputs: &[f64],
        states: &[f64],
    ) -> (f64, f64) {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        let mut cost = 0.0;
        match &self.spec.objective {
            Objective::Tracking {
                output,
                output_weight,
                input_weight,
                terminal_weight,
            } => {
                // The output error `C x_k − r`.
                let (mut on_stack, mut on_heap) = ([0.0; 8], Vec::new());
                let err = scratch(&mut on_stack, &mut on_heap, output.nrows());
                let mut output_cost = |k: usize, weight: &nalgebra::DMatrix<f64>| {
                    for (e, r) in err.iter_mut().zip(input.reference) {
                        *e = -r;
                    }
                    mul_add(output, &states[k * nx..(k + 1) * nx], err);
                    quadratic_form(weight, err)
                };
                for k in 0..n {
                    cost += output_cost(k, output_weight);
                    cost += quadratic_form(input_weight, &inputs[k * nu..(k + 1) * nu]);
                }
                if let Some(t) = terminal_weight {
                    cost += output_cost(n, t);
                }
            }
            Objective::Shielding {
                first_input_weight,
                input_weight,
            } => {
                let (mut on_stack, mut on_heap) = ([0.0; 8], Vec::new());
                let d = scratch(&mut on_stack, &mut on_heap, nu);
                for ((d, r), u) in d.iter_mut().zip(input.reference).zip(&inputs[..nu]) {
                    *d = r - u;
                }
                cost += quadratic_form(first_input_weight, d);
                for k in 1..n {
                    cost += quadratic_form(input_weight, &inputs[k * nu..(k + 1) * nu]);
                }
            }
        }
        let [px, py] = self.spec.position;
        let mut max_slack: f64 = 0.0;
        for ko in input.keep_outs {
            let class = &self.spec.keep_outs[ko.class];
            for k in 0..=n {
                let p = [states[k * nx + px], states[k * nx + py]];
                let (f, _) = ko.geometry.value_and_gradient(k, p);
                let slack = (class.margin * class.margin - f).max(0.0);
                max_slack = max_slack.max(slack);
                cost += class.penalty.value(slack);
            }
        }
        (cost, max_slack)
    }

    /// How many of `input`'s keep-outs the plan's `states` press: each with a stage
    /// `k = 1..N` inside its margin, where its penalty is active.
    pub(crate) fn pressed_keep_outs(&self, input: &MpcInput<'_>, states: &[f64]) -> usize {
        let (nx, n) = (self.nx, self.n);
        let [px, py] = self.spec.position;
        let inside = |ko: &&KeepOut| {
            let margin = self.spec.keep_outs[ko.class].margin;
            (1..=n).any(|k| {
                let p = [states[k * nx + px], states[k * nx + py]];
                ko.geometry.value_and_gradient(k, p).0 < margin * margin
            })
        };
        input.keep_outs.iter().filter(inside).count()
    }

    /// The fallback plan from `x_0`.
    pub(crate) fn fallback_inputs(&self, x0: &[f64]) -> Vec<f64> {
        let (nx, nu) = (self.nx, self.nu);
        let mut inputs = vec![0.0; self.n * nu];
        // The state and the next one, swapped at each step.
        let (mut x, mut next) = (x0.to_vec(), vec![0.0; nx]);
        for k in 0..self.n {
            let u = &mut inputs[k * nu..(k + 1) * nu];
            if let Some(gain) = &self.brake_gain {
                mul_add(gain, &x, u);
            }
            self.project_inputs(u);
            next.fill(0.0);
            mul_add(self.spec.dynamics.state_matrix(), &x, &mut next);
            mul_add(self.spec.dynamics.input_matrix(), u, &mut next);
            std::mem::swap(&mut x, &mut next);
        }
        inputs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadratic_form_matches_the_matrix_products() {
        // Not symmetric (a quadratic form sees only the symmetric part: the cross terms must
        // come from both triangles).
        let m = nalgebra::DMatrix::from_row_slice(
            3,
            3,
            &[2.0, -1.0, 0.5, 3.0, 4.0, -2.0, 0.0, 1.5, 1.0],
        );
        let v = [0.3, -1.2, 2.5];
        let dv = nalgebra::DVector::from_column_slice(&v);
        let expected = (dv.transpose() * &m * &dv)[(0, 0)];
        assert!((quadratic_form(&m, &v) - expected).abs() <= 1e-12 * expected.abs().max(1.0));
        assert_eq!(quadratic_form(&m, &[0.0; 3]), 0.0);
    }
}
