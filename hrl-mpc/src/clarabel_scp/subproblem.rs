//! One convex subproblem: the keep-outs' linearisation, the hard bounds' back-off, the data
//! written around the origin (scaled where the problem as written failed), clarabel's solve
//! with its retries, and what is read back.

use clarabel::solver::{IPSolver, SolverStatus};

use super::settings::subproblem_status;
use super::{ClarabelMpc, PLAIN, SCALED};
use crate::problem::{KeepOut, SubproblemStatus};
use crate::settings::SolverProfile;

impl ClarabelMpc {
    /// Writes the linearisation of every active keep-out about `states` into `A` and `b`.
    ///
    /// With `break_symmetry`, each linearisation point is first moved sideways (counter-clockwise
    /// around the keep-out) by 2 % of the margin. Any linearisation point gives a conservative
    /// constraint (`f` is convex), so this stays safe; it only keeps SCP from stalling on a
    /// symmetric head-on approach, where the untouched linearisation can only push back.
    pub(super) fn linearise(
        &mut self,
        keep_outs: &[KeepOut],
        states: &[f64],
        break_symmetry: bool,
    ) {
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
    pub(super) fn set_backoff(&mut self, backoff: f64) {
        for &(row, bound) in &self.hard_rows {
            self.b[row] = bound - backoff;
        }
    }

    /// Solves the current convex subproblem as written; where that fails (also on its robust
    /// retry), scaled ([`Scaling`]). A subproblem clarabel solves as written is solved exactly
    /// as before scaling existed, so only failures move.
    pub(super) fn solve_subproblem(
        &mut self,
        retries: &mut u32,
        objective_scale: f64,
    ) -> Result<(), SubproblemStatus> {
        self.active = PLAIN;
        if self.solve_active(retries, objective_scale).is_ok() {
            return Ok(());
        }
        self.active = SCALED;
        self.state.stats_mut().scaled_retries += 1;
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
        if self.settings.solver_profile == SolverProfile::Tuned {
            let tol_abs = self.scaling[self.active].cost
                * self.settings.subproblem_tolerance
                * objective_scale.abs().max(1.0);
            if (self.subproblem_settings[self.active].tol_gap_abs - tol_abs).abs() > 1e-3 * tol_abs
            {
                self.subproblem_settings[self.active].tol_gap_abs = tol_abs;
                self.robust_settings[self.active].tol_gap_abs = tol_abs;
                self.solver[self.active]
                    .update_settings(self.subproblem_settings[self.active].clone())
                    .map_err(|_| SubproblemStatus::Other)?;
            }
        }
        self.write_subproblem()?;
        self.solver[self.active].solve();
        self.solve_iterations += u64::from(self.solver[self.active].solution.iterations);
        if self.solver[self.active].solution.status == SolverStatus::Solved {
            return Ok(());
        }
        let first = subproblem_status(self.solver[self.active].solution.status);
        if matches!(first, SubproblemStatus::PrimalInfeasible) {
            return Err(first);
        }
        *retries += 1;
        let ok = self.solver[self.active]
            .update_settings(self.robust_settings[self.active].clone())
            .is_ok();
        if ok {
            self.solver[self.active].solve();
            self.solve_iterations += u64::from(self.solver[self.active].solution.iterations);
        }
        let status = self.solver[self.active].solution.status;
        let _ =
            self.solver[self.active].update_settings(self.subproblem_settings[self.active].clone());
        if ok && status == SolverStatus::Solved {
            Ok(())
        } else {
            Err(subproblem_status(status))
        }
    }

    /// The subproblem's inputs: origin plus deviation.
    pub(super) fn read_inputs(&self, inputs: &mut [f64]) {
        for (((u, o), d), scale) in inputs
            .iter_mut()
            .zip(&self.origin)
            .zip(&self.solver[self.active].solution.x)
            .zip(&self.scaling[self.active].column)
        {
            *u = o + d * scale;
        }
    }

    /// Writes the subproblem around the origin `z̄` (`q' = q + P z̄`, `b' = b − A z̄`), scaled as
    /// the `active` formulation is, into the solver.
    fn write_subproblem(&mut self) -> Result<(), SubproblemStatus> {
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
        update(self)
    }

    /// Whether the last subproblem's keep-out rows were all slack with zero slack variables
    /// and the true keep-outs hold along `states`: then the plan is the optimum of the problem
    /// without keep-outs, feasible for the true one, so SCP has converged.
    pub(super) fn keep_outs_inactive(&self, keep_outs: &[KeepOut], states: &[f64]) -> bool {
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
}
