//! [`ClarabelMpc`]'s [`MpcSolver::plan`]: the sequential convex programming loop around the subproblems, from
//! the first linearisation to the plan (or the fallback plan) returned.

use super::ClarabelMpc;
use crate::plan::mul_add;
use crate::problem::{
    Convergence, KeepOut, MpcInput, MpcSolution, MpcStatus, ScpStop, SolveFailure, SubproblemStatus,
};
use crate::settings::ClarabelSettings;
use crate::solver::{CheckedInput, MpcSolver, solver_parts};
use crate::spec::Objective;

/// The state of one solve's sequential convex programming.
struct ScpRun {
    /// The last accepted plan, the next linearisation point.
    lin_inputs: Vec<f64>,
    lin_states: Vec<f64>,
    /// The latest subproblem's plan.
    inputs: Vec<f64>,
    states: Vec<f64>,
    linearisations: u32,
    retries: u32,
    tightenings: u32,
    have_plan: bool,
    best_objective: f64,
    status: MpcStatus,
    converged_by: Option<Convergence>,
}

impl MpcSolver for ClarabelMpc {
    solver_parts!(ClarabelSettings);

    /// Sequential convex programming from the warm start (or zero inputs): without an
    /// acceptable plan, the fallback plan with a [`MpcStatus::Fallback`] status.
    fn plan(&mut self, input: &CheckedInput<'_>) -> MpcSolution {
        let input: &MpcInput<'_> = input;
        let (nx, nu, n) = (self.model.nx, self.model.nu, self.model.n);
        self.solve_iterations = 0;
        self.assign_slots(input.keep_outs);
        self.write_solve_data(input);

        // First linearisation.
        let lin_inputs = self
            .model
            .initial_inputs(input.warm_start, self.state.previous_inputs());
        let mut lin_states = Vec::with_capacity((n + 1) * nx);
        self.model
            .simulate(input.initial_state, &lin_inputs, &mut lin_states);

        let mut run = ScpRun {
            lin_inputs,
            lin_states,
            inputs: vec![0.0; n * nu],
            states: Vec::with_capacity((n + 1) * nx),
            linearisations: 0,
            retries: 0,
            tightenings: 0,
            have_plan: false,
            best_objective: f64::INFINITY,
            status: MpcStatus::NotConverged(ScpStop::IterationLimit),
            converged_by: None,
        };
        for iteration in 0..self.settings.max_linearisations {
            if self.scp_iteration(input, &mut run, iteration == 0) {
                break;
            }
        }
        self.finish(input, run)
    }
}

impl ClarabelMpc {
    /// Assigns the input's geometries to slots.
    fn assign_slots(&mut self, keep_outs: &[KeepOut]) {
        self.assignment.iter_mut().for_each(|a| *a = None);
        let mut used = vec![0usize; self.class_slots.len()];
        for (i, ko) in keep_outs.iter().enumerate() {
            let slot = self.class_slots[ko.class][used[ko.class]];
            used[ko.class] += 1;
            self.assignment[slot] = Some(i);
        }
    }

    /// Per-solve data: dynamics right-hand side and the reference in q.
    fn write_solve_data(&mut self, input: &MpcInput<'_>) {
        let (nx, nu, n) = (self.model.nx, self.model.nu, self.model.n);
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
    }

    /// One linearisation about the last accepted plan: its subproblem solved, the hard bounds
    /// tightened where the plan breaks one, the plan accepted or not. True when SCP stops.
    fn scp_iteration(&mut self, input: &MpcInput<'_>, run: &mut ScpRun, first: bool) -> bool {
        let (nx, nu, n) = (self.model.nx, self.model.nu, self.model.n);
        let x_offset = n * nu;
        self.linearise(input.keep_outs, &run.lin_states, first);
        self.origin[..n * nu].copy_from_slice(&run.lin_inputs);
        self.origin[x_offset..x_offset + n * nx].copy_from_slice(&run.lin_states[nx..]);
        let origin_objective = if run.best_objective.is_finite() {
            run.best_objective
        } else {
            self.model
                .true_objective(input, &run.lin_inputs, &run.lin_states)
                .0
        };
        run.linearisations += 1;
        if let Err(sub) = self.solve_subproblem(&mut run.retries, origin_objective) {
            run.status = if run.have_plan {
                MpcStatus::NotConverged(ScpStop::Subproblem(sub))
            } else {
                MpcStatus::Fallback(SolveFailure::Subproblem(sub))
            };
            return true;
        }
        let violation = self.read_plan(input.initial_state, &mut run.inputs, &mut run.states);
        let violation = self.tighten(input, run, origin_objective, violation);
        if violation > self.settings.shared.feasibility_check_tolerance {
            run.status = if run.have_plan {
                MpcStatus::NotConverged(ScpStop::Subproblem(SubproblemStatus::Other))
            } else {
                MpcStatus::Fallback(SolveFailure::HardConstraintViolation { violation })
            };
            return true;
        }
        run.have_plan = true;
        self.accept(input, run, origin_objective)
    }

    /// Reads the subproblem's plan: its inputs projected, its states re-simulated; returns its
    /// hard-constraint violation.
    fn read_plan(&self, initial_state: &[f64], inputs: &mut [f64], states: &mut Vec<f64>) -> f64 {
        self.read_inputs(inputs);
        self.model.project_inputs(inputs);
        self.model.simulate(initial_state, inputs, states);
        self.model.hard_violation(inputs, states)
    }

    /// Solver round-off relative to a large problem scale can leave the re-simulated plan
    /// slightly outside a hard bound: tightens the bounds by what was seen and re-solves, at
    /// most three times. Returns the plan's violation.
    fn tighten(
        &mut self,
        input: &MpcInput<'_>,
        run: &mut ScpRun,
        origin_objective: f64,
        mut violation: f64,
    ) -> f64 {
        let check_tol = self.settings.shared.feasibility_check_tolerance;
        let mut backoff = self.settings.shared.hard_backoff;
        let mut tightenings = 0;
        while violation > check_tol && tightenings < 3 {
            tightenings += 1;
            run.tightenings += 1;
            backoff += 2.0 * violation;
            self.set_backoff(backoff);
            let solved = self.solve_subproblem(&mut run.retries, origin_objective);
            if solved.is_ok() {
                violation = self.read_plan(input.initial_state, &mut run.inputs, &mut run.states);
            }
        }
        if tightenings > 0 {
            self.set_backoff(self.settings.shared.hard_backoff);
        }
        violation
    }

    /// Accepts the subproblem's plan if it lowers the objective and tests convergence; true
    /// when SCP has converged.
    fn accept(&self, input: &MpcInput<'_>, run: &mut ScpRun, origin_objective: f64) -> bool {
        let tolerance = self.settings.step_tolerance;
        let rel_tol = self.settings.subproblem_tolerance;
        let moved = run
            .inputs
            .iter()
            .zip(&run.lin_inputs)
            .chain(run.states.iter().zip(&run.lin_states))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let (objective, _) = self.model.true_objective(input, &run.inputs, &run.states);
        // Subproblems are solved to a relative tolerance, so the true objective (which
        // sequential convex programming never increases in exact arithmetic) is only known
        // to about that much: a decrease below it means convergence.
        let stalled = objective > run.best_objective - rel_tol * objective.abs().max(1.0);
        if objective < run.best_objective {
            run.best_objective = objective;
            run.lin_inputs.copy_from_slice(&run.inputs);
            std::mem::swap(&mut run.lin_states, &mut run.states);
        }
        // The subproblem was solved to a tolerance relative to the objective at its origin;
        // when the plan's objective is far below that, solve again around the plan before
        // trusting any convergence test.
        let accurate = origin_objective.abs().max(1.0) <= 10.0 * objective.abs().max(1.0);
        run.converged_by = if !accurate {
            None
        } else if moved < tolerance {
            Some(Convergence::StepBelowTolerance)
        } else if stalled {
            Some(Convergence::ObjectiveStalled)
        } else if self.keep_outs_inactive(input.keep_outs, &run.lin_states) {
            Some(Convergence::KeepOutsInactive)
        } else {
            None
        };
        if run.converged_by.is_some() {
            run.status = MpcStatus::Solved;
            return true;
        }
        false
    }

    /// The solution: the last accepted plan (`lin_*`), or the fallback plan.
    fn finish(&self, input: &MpcInput<'_>, run: ScpRun) -> MpcSolution {
        let (nx, n) = (self.model.nx, self.model.n);
        let ScpRun {
            lin_inputs,
            lin_states,
            linearisations,
            retries,
            tightenings,
            status,
            converged_by,
            ..
        } = run;
        let (inputs, states) = if status.has_plan() {
            (lin_inputs, lin_states)
        } else {
            let fallback = self.model.fallback_inputs(input.initial_state);
            let mut states = Vec::with_capacity((n + 1) * nx);
            self.model
                .simulate(input.initial_state, &fallback, &mut states);
            (fallback, states)
        };
        let (objective, max_slack) = self.model.true_objective(input, &inputs, &states);
        MpcSolution {
            status,
            inputs,
            states,
            objective,
            max_slack,
            linearisations,
            solver_iterations: self.solve_iterations as u32,
            retries,
            tightenings,
            converged_by,
            optimality_gap: None,
            horizon: n,
        }
    }
}
