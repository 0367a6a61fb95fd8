//! One solve: the start candidates, the attempts from them (the sidesteps' extra starts
//! included) and the plan kept.

use super::interior_point::{Ended, Incumbent};
use super::{FastMpc, Work};
use crate::problem::{
    Convergence, MpcInput, MpcSolution, MpcStatus, SolveFailure, SubproblemStatus,
};
use crate::settings::FastSettings;
use crate::solver::{CheckedInput, MpcSolver, solver_parts};
use crate::starts::Heading;

/// One interior-point solve's outcome ([`FastMpc::attempt`]).
struct Attempt {
    status: MpcStatus,
    inputs: Vec<f64>,
    states: Vec<f64>,
    /// Infinite without a plan, and for an extra start merged with the incumbent (its plan
    /// is the incumbent's, never taken again).
    objective: f64,
    max_slack: f64,
    iterations: u32,
    /// [`FastMpc::optimality_gap`] of the plan; infinite without one or without a bound.
    gap: f64,
    /// Whether its start was restored to the hard constraints' interior.
    restored: bool,
    /// How its interior point ended (`None`: it failed, or no start was feasible).
    ended: Option<Ended>,
    /// The interior point's cost at the plan ([`Incumbent::cost`]; infinite without a plan of
    /// its own).
    cost: f64,
}

impl Attempt {
    /// Whether this extra start ended at a local optimum of its own, or failed: neither merged
    /// with the best plan so far nor abandoned against it.
    fn found_another_optimum(&self) -> bool {
        matches!(self.ended, None | Some(Ended::Converged { .. }))
    }
}

/// The factor by which a start candidate's inputs are shrunk for its second candidate: towards
/// zero, into the input constraints' interior.
const SHRINK: f64 = 0.98;

/// The squared Euclidean distance between two plans' inputs.
fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// `inputs` shrunk by `SHRINK`.
fn shrunk(inputs: &[f64]) -> Vec<f64> {
    inputs.iter().map(|v| SHRINK * v).collect()
}

impl MpcSolver for FastMpc {
    solver_parts!(FastSettings);

    /// The interior point from each start candidate (the sidesteps' too), the plan of least
    /// objective kept: without one, the fallback plan with a [`MpcStatus::Fallback`] status.
    fn plan(&mut self, input: &CheckedInput<'_>) -> MpcSolution {
        let input: &MpcInput<'_> = input;
        let n = self.model.n;
        self.prepare(input);
        // The first strictly feasible start among: the warm start, the same shrunk into the
        // input constraints' interior, the braking plan shrunk likewise. Without a warm start,
        // the braking plan (shrunk) comes first, then zero inputs: coasting from a moving start
        // runs deep into the keep-outs ahead, and the iteration started there ends in a worse
        // local optimum far more often (measured in docs/mpc.md).
        let brake = self.model.fallback_inputs(input.initial_state);
        let shrunk_brake = shrunk(&brake);
        let candidates = match self
            .model
            .warm_inputs(input.warm_start, self.state.previous_inputs())
        {
            Some(warm) => {
                let shrunk_warm = shrunk(&warm);
                vec![warm, shrunk_warm, shrunk_brake]
            }
            None => vec![shrunk_brake, vec![0.0; n * self.model.nu]],
        };
        let mut work = std::mem::take(&mut self.work);
        let mut best = self.attempt(input, candidates, None, f64::INFINITY, &mut work);
        let mut iterations = best.iterations;
        let mut restored = best.restored;
        if let Some(sidesteps) = &self.sidesteps {
            let certified_gap = self.settings.certified_gap;
            // A plan no other start can improve on by more than the tolerance.
            let certified = |best: &Attempt| {
                best.status.has_plan() && best.gap <= certified_gap * best.objective.abs()
            };
            // The two sidesteps, or one or none by the keep-outs the first plan presses (below);
            // then the reverse start, where a sidestep converged to a local optimum of its own
            // or failed (the problem has more than one). Where they merged or were abandoned,
            // the reverse start never found a better plan on the thirteen problem files of
            // docs/mpc.md.
            let mut another = false;
            // The extra starts' headings, each with its start where it was made to choose it.
            let extra: Vec<(Heading, Option<Vec<f64>>)> = if certified(&best) {
                self.state.stats_mut().certified += 1;
                Vec::new()
            } else {
                let pressed = best
                    .status
                    .has_plan()
                    .then(|| self.model.pressed_keep_outs(input, &best.states));
                match pressed {
                    // No keep-out's penalty is active at the plan: a stationary point of the
                    // problem without keep-outs (convex), whose least objective is at most every
                    // plan's. Where it is not certified (an objective near zero, which a relative
                    // test cannot certify, or a loose bound where the iteration stopped short of
                    // stationarity), the extra starts never improved such a plan on the seventeen
                    // files of docs/mpc.md.
                    Some(0) => {
                        self.state.stats_mut().unpressed += 1;
                        Vec::new()
                    }
                    // One keep-out bends the plan: the plans passing it on its other side are
                    // where a better one may lie, and the sidestep start farther from the plan
                    // is the one that crosses over (run alone, it lost 1 of the 8,500 best
                    // plans there).
                    Some(1) => {
                        let start = |heading| {
                            let start = sidesteps.inputs(
                                &self.model,
                                input.initial_state,
                                input.reference,
                                heading,
                            );
                            let distance = squared_distance(&start, &best.inputs);
                            (distance, heading, start)
                        };
                        let (left, right) = (start(Heading::Left), start(Heading::Right));
                        let (_, farther, start) = if left.0 >= right.0 { left } else { right };
                        self.state.stats_mut().one_sidestep += 1;
                        vec![(farther, Some(start)), (Heading::Back, None)]
                    }
                    _ => [Heading::Left, Heading::Right, Heading::Back]
                        .map(|heading| (heading, None))
                        .into(),
                }
            };
            for (heading, made) in extra {
                // A later start's plan certified.
                if certified(&best) {
                    break;
                }
                if heading == Heading::Back {
                    if !another {
                        break;
                    }
                    self.state.stats_mut().reverse_starts += 1;
                }
                let start = made.unwrap_or_else(|| {
                    sidesteps.inputs(&self.model, input.initial_state, input.reference, heading)
                });
                let shrunk_start = shrunk(&start);
                let incumbent = best.status.has_plan().then_some(Incumbent {
                    inputs: best.inputs.as_slice(),
                    merge_distance: sidesteps.merge_distance,
                    cost: best.cost,
                    merge_along_line: heading != Heading::Back,
                });
                let other = self.attempt(
                    input,
                    vec![start, shrunk_start],
                    incumbent,
                    best.objective,
                    &mut work,
                );
                iterations += other.iterations;
                restored |= other.restored;
                another |= other.found_another_optimum();
                match other.ended {
                    Some(Ended::Abandoned) => self.state.stats_mut().abandoned += 1,
                    Some(Ended::Merged { along_line: true }) => {
                        self.state.stats_mut().line_merges += 1;
                    }
                    _ => {}
                }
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
            (objective, max_slack)
        } else {
            inputs = brake;
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            self.model.true_objective(input, &inputs, &states)
        };
        self.state.stats_mut().restored += u64::from(restored);
        MpcSolution {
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
        }
    }
}

impl FastMpc {
    /// One interior-point solve from the first strictly feasible of `candidates`, its plan
    /// checked against the hard constraints (a status without a plan when none is feasible,
    /// the iteration fails or the check does), and its optimality-gap bound if its objective
    /// is below `gap_below` (an extra start's plan is kept only then).
    fn attempt(
        &self,
        input: &MpcInput<'_>,
        mut candidates: Vec<Vec<f64>>,
        incumbent: Option<Incumbent<'_>>,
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
        let (mut status, iterations, mut ended, mut cost) = match outcome {
            Ok((merged @ Ended::Merged { .. }, iterations)) => {
                // The incumbent's plan, already checked and kept: nothing to simulate or check
                // again (its objective would equal the incumbent's, so it is never taken).
                if let Some(backoff) = backoff {
                    work.backoff = backoff;
                }
                return Attempt {
                    status: MpcStatus::Solved,
                    inputs: Vec::new(),
                    states: Vec::new(),
                    objective: f64::INFINITY,
                    max_slack: 0.0,
                    iterations,
                    gap: f64::INFINITY,
                    restored,
                    ended: Some(merged),
                    cost: f64::INFINITY,
                };
            }
            Ok((Ended::Abandoned, its)) => (
                // Never the solve's status: an abandoned start never has the least objective.
                MpcStatus::Fallback(SolveFailure::Subproblem(SubproblemStatus::Other)),
                its,
                Some(Ended::Abandoned),
                f64::INFINITY,
            ),
            Ok((converged @ Ended::Converged { cost }, its)) => {
                (MpcStatus::Solved, its, Some(converged), cost)
            }
            Err((sub, its)) => (
                MpcStatus::Fallback(SolveFailure::Subproblem(sub)),
                its,
                None,
                f64::INFINITY,
            ),
        };
        let mut inputs = work.u.clone();
        let mut states = Vec::with_capacity((self.model.n + 1) * nx);
        let (mut objective, mut max_slack, mut gap) = (f64::INFINITY, 0.0, f64::INFINITY);
        if status.has_plan() {
            self.model.project_inputs(&mut inputs);
            self.model
                .simulate(input.initial_state, &inputs, &mut states);
            let violation = self.model.hard_violation(&inputs, &states);
            if violation > self.settings.shared.feasibility_check_tolerance {
                status = MpcStatus::Fallback(SolveFailure::HardConstraintViolation { violation });
                (ended, cost) = (None, f64::INFINITY);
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
            ended,
            cost,
        }
    }
}
