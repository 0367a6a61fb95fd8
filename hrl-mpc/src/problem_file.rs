//! The JSON problem format of the `mpc_solve` program, so that any solver can be compared on
//! the same problems (see `docs/mpc.md`).
//!
//! Input: `{"problems": [P, ...], "sequence": false}`; each `P` has `kind` (`"tracking"` or
//! `"shield"`), `x0` (`[px, py, vx, vy]`), `target` (tracking) or `u_ref` (shield), and optional
//! `others` and `obstacles` (lists of `[x, y]`) and parameters (`horizon`, `dt`, `d_safe`,
//! `r_obs`, `r_world`, `u_max`, `v_max`, `q`, `r`, `r0`, `rs`, `w_sep`, `w_obs`, `eps_sep`,
//! `eps_obs`, `q_power`), which default to the paper's values with predator bounds.
//! `"sequence": true` declares consecutive receding-horizon steps of one agent, so warm
//! starting across them is allowed.
//!
//! Output: `{"solutions": [S, ...]}` in input order, each `S` with `status`, `u` (N × 2),
//! `x` ((N + 1) × 4), `objective`, `iterations` (linearisations), `solver_iterations`
//! (interior-point iterations), `max_slack`, `optimality_gap` (the fast path's bound on the
//! distance to the global optimum; absent from clarabel-SCP) and `solve_time_us` (the solve
//! alone).

use std::collections::HashMap;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::{
    Backend, CheckedSpec, DoubleIntegratorParams, KeepOut, KeepOutGeometry, Mpc, MpcError,
    MpcInput, MpcSettings, MpcStatus, OBSTACLE_CLASS, SEPARATION_CLASS, WarmStart,
};

/// A whole input file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// The problems, solved in order.
    pub problems: Vec<Problem>,
    /// Whether consecutive problems are receding-horizon steps of one agent (warm start allowed).
    #[serde(default)]
    pub sequence: bool,
}

/// Which objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProblemKind {
    /// Track `target`.
    Tracking,
    /// Shield `u_ref`.
    Shield,
}

/// One problem. Every field but `kind`, `x0` and `target`/`u_ref` may be omitted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct Problem {
    pub kind: ProblemKind,
    pub x0: [f64; 4],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_ref: Option<[f64; 2]>,
    #[serde(default)]
    pub others: Vec<[f64; 2]>,
    #[serde(default)]
    pub obstacles: Vec<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_safe: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_obs: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_world: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r0: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rs: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w_sep: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w_obs: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps_sep: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps_obs: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_power: Option<f64>,
}

impl Problem {
    /// The MPC parameters, paper defaults where a field is omitted.
    pub fn params(&self) -> DoubleIntegratorParams {
        let d = DoubleIntegratorParams::predator();
        DoubleIntegratorParams {
            horizon: self.horizon.unwrap_or(d.horizon),
            dt: self.dt.unwrap_or(d.dt),
            d_safe: self.d_safe.unwrap_or(d.d_safe),
            r_obs: self.r_obs.unwrap_or(d.r_obs),
            r_world: self.r_world.unwrap_or(d.r_world),
            u_max: self.u_max.unwrap_or(d.u_max),
            v_max: self.v_max.unwrap_or(d.v_max),
            q: self.q.unwrap_or(d.q),
            r: self.r.unwrap_or(d.r),
            r0: self.r0.unwrap_or(d.r0),
            rs: self.rs.unwrap_or(d.rs),
            w_sep: self.w_sep.unwrap_or(d.w_sep),
            w_obs: self.w_obs.unwrap_or(d.w_obs),
            eps_sep: self.eps_sep.unwrap_or(d.eps_sep),
            eps_obs: self.eps_obs.unwrap_or(d.eps_obs),
            q_power: self.q_power.unwrap_or(d.q_power),
        }
    }

    /// The spec of this problem: its kind's preset on its [`params`](Self::params), with room
    /// for its other agents and obstacles.
    ///
    /// # Errors
    /// Invalid parameters.
    pub fn spec(&self) -> Result<CheckedSpec, MpcError> {
        let params = self.params();
        let (others, obstacles) = (self.others.len(), self.obstacles.len());
        match self.kind {
            ProblemKind::Tracking => params.tracking_spec(others, obstacles),
            ProblemKind::Shield => params.shielding_spec(others, obstacles),
        }
    }

    /// The tracking target or the proposed input `u_ref`, whichever `kind` needs.
    ///
    /// # Errors
    /// The field `kind` needs is missing.
    pub fn reference(&self) -> Result<[f64; 2], String> {
        match self.kind {
            ProblemKind::Tracking => self
                .target
                .ok_or_else(|| "target: missing, required when kind is \"tracking\"".to_string()),
            ProblemKind::Shield => self
                .u_ref
                .ok_or_else(|| "u_ref: missing, required when kind is \"shield\"".to_string()),
        }
    }

    /// The keep-outs of this problem: the other agents, then the obstacles.
    pub fn keep_outs(&self) -> Vec<KeepOut> {
        let point = |class: usize| {
            move |p: &[f64; 2]| KeepOut {
                class,
                geometry: KeepOutGeometry::Point(*p),
            }
        };
        self.others
            .iter()
            .map(point(SEPARATION_CLASS))
            .chain(self.obstacles.iter().map(point(OBSTACLE_CLASS)))
            .collect()
    }
}

/// One solution of the output file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolutionRecord {
    /// `"solved"`, `"not_converged"` or `"fallback"`.
    pub status: String,
    /// Why SCP stopped early or fell back, if it did (e.g. `"PrimalInfeasible"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// `u_0 … u_{N−1}`.
    pub u: Vec<[f64; 2]>,
    /// `x_0 … x_N`.
    pub x: Vec<[f64; 4]>,
    /// The true objective.
    pub objective: f64,
    /// Linearisations (convex subproblems).
    pub iterations: u32,
    /// Interior-point iterations over all subproblems.
    pub solver_iterations: u32,
    /// Largest keep-out slack.
    pub max_slack: f64,
    /// Subproblems that did not end `Solved` at the first attempt (retried with robust settings).
    #[serde(default)]
    pub retries: u32,
    /// Re-solves with tightened hard bounds.
    #[serde(default)]
    pub tightenings: u32,
    /// Which test ended SCP (`step_below_tolerance`, `objective_stalled`, `keep_outs_inactive`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub converged_by: Option<crate::Convergence>,
    /// The solver's bound on the objective's distance to the global optimum, if it gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimality_gap: Option<f64>,
    /// Wall time of the solve alone \[µs\].
    pub solve_time_us: f64,
}

/// A whole output file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolutionFile {
    /// One per problem, in input order.
    pub solutions: Vec<SolutionRecord>,
}

/// Parses an input file, with errors that give the path of the bad field
/// (e.g. `problems[3].x0: invalid length 3, expected an array of length 4`).
///
/// # Errors
/// Malformed JSON or a field of the wrong type.
pub fn parse(json: &str) -> Result<ProblemFile, String> {
    let de = &mut serde_json::Deserializer::from_str(json);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." {
            e.into_inner().to_string()
        } else {
            format!("{path}: {}", e.into_inner())
        }
    })
}

/// Solves every problem in order. Solvers are built once per distinct structure (parameters
/// and keep-out counts) and reused; with `sequence`, each solve warm-starts from the previous
/// plan of its solver.
///
/// # Errors
/// The first invalid problem, as `problems[i]: ...`.
pub fn solve_all(file: &ProblemFile) -> Result<SolutionFile, String> {
    solve_all_with(file, &MpcSettings::default(), Backend::Clarabel)
}

/// [`solve_all`] with non-default solver settings (for experiments and comparisons).
///
/// # Errors
/// The first invalid problem, as `problems[i]: ...`, or invalid settings.
pub fn solve_all_with(
    file: &ProblemFile,
    settings: &MpcSettings,
    backend: Backend,
) -> Result<SolutionFile, String> {
    let mut solvers: HashMap<String, Mpc> = HashMap::new();
    let mut solutions = Vec::with_capacity(file.problems.len());
    for (i, problem) in file.problems.iter().enumerate() {
        let at = |e: String| format!("problems[{i}].{e}");
        let reference = problem.reference().map_err(at)?;
        let params = problem.params();
        let key = format!(
            "{:?}|{:?}|{}|{}",
            problem.kind,
            params,
            problem.others.len(),
            problem.obstacles.len()
        );
        let mpc = match solvers.entry(key) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => {
                let spec = problem.spec().map_err(|e| format!("problems[{i}]: {e}"))?;
                e.insert(
                    Mpc::new(spec, backend, settings).map_err(|e| format!("problems[{i}]: {e}"))?,
                )
            }
        };
        if !file.sequence {
            mpc.reset();
        }
        let keep_outs = problem.keep_outs();
        let input = MpcInput {
            initial_state: &problem.x0,
            reference: &reference,
            keep_outs: &keep_outs,
            warm_start: if file.sequence {
                WarmStart::ShiftPrevious
            } else {
                WarmStart::Cold
            },
        };
        let start = Instant::now();
        let solution = mpc
            .solve(&input)
            .map_err(|e| format!("problems[{i}]: {e}"))?;
        let elapsed = start.elapsed();
        let detail = match solution.status {
            MpcStatus::Solved => None,
            MpcStatus::NotConverged(stop) => Some(format!("{stop:?}")),
            MpcStatus::Fallback(failure) => Some(format!("{failure:?}")),
        };
        solutions.push(SolutionRecord {
            status: solution.status.name().to_string(),
            detail,
            u: (0..solution.horizon)
                .map(|k| {
                    let u = solution.input(k);
                    [u[0], u[1]]
                })
                .collect(),
            x: (0..=solution.horizon)
                .map(|k| {
                    let x = solution.state(k);
                    [x[0], x[1], x[2], x[3]]
                })
                .collect(),
            objective: solution.objective,
            iterations: solution.linearisations,
            solver_iterations: solution.solver_iterations,
            max_slack: solution.max_slack,
            retries: solution.retries,
            tightenings: solution.tightenings,
            converged_by: solution.converged_by,
            optimality_gap: solution.optimality_gap,
            solve_time_us: elapsed.as_secs_f64() * 1e6,
        });
    }
    Ok(SolutionFile { solutions })
}

fn in_disk(rng: &mut impl Rng, radius: f64) -> [f64; 2] {
    let r = radius * rng.random::<f64>().sqrt();
    let a = std::f64::consts::TAU * rng.random::<f64>();
    [r * a.cos(), r * a.sin()]
}

impl Problem {
    /// A generated problem of `kind` from position `p` and velocity `v` with these
    /// neighbours and obstacles, every other field at its default: its target is `goal`
    /// (tracking), or its proposed input the constant acceleration that would take it to
    /// `goal` at the end of the horizon (shielding, [`horizon_end`]).
    fn generated(
        kind: ProblemKind,
        [p, v]: [[f64; 2]; 2],
        goal: [f64; 2],
        others: Vec<[f64; 2]>,
        obstacles: Vec<[f64; 2]>,
    ) -> Self {
        let (target, u_ref) = match kind {
            ProblemKind::Tracking => (Some(goal), None),
            ProblemKind::Shield => (
                None,
                Some([
                    (goal[0] - p[0] - 5.0 * v[0]) / 12.5,
                    (goal[1] - p[1] - 5.0 * v[1]) / 12.5,
                ]),
            ),
        };
        Problem {
            kind,
            x0: [p[0], p[1], v[0], v[1]],
            target,
            u_ref,
            others,
            obstacles,
            horizon: None,
            dt: None,
            d_safe: None,
            r_obs: None,
            r_world: None,
            u_max: None,
            v_max: None,
            q: None,
            r: None,
            r0: None,
            rs: None,
            w_sep: None,
            w_obs: None,
            eps_sep: None,
            eps_obs: None,
            q_power: None,
        }
    }
}

/// Where the constant acceleration `u` takes an agent from `p` at velocity `v` over the
/// generators' horizon (5 steps of 1 s, speed bound ignored).
fn horizon_end(p: [f64; 2], v: [f64; 2], u: [f64; 2]) -> [f64; 2] {
    [
        p[0] + 5.0 * v[0] + 12.5 * u[0],
        p[1] + 5.0 * v[1] + 12.5 * u[1],
    ]
}

/// A point scattered around the way from `p` to `goal`: at most 8 m along it (15–100 % of the
/// way), give or take 3 m.
fn along_the_way(rng: &mut impl Rng, p: [f64; 2], goal: [f64; 2]) -> [f64; 2] {
    let t: f64 = rng.random_range(0.15..1.0);
    let jitter = in_disk(rng, 3.0);
    let t = t
        .min(8.0 / ((goal[0] - p[0]).hypot(goal[1] - p[1])).max(1e-9))
        .max(0.1);
    [
        p[0] + t * (goal[0] - p[0]) + jitter[0],
        p[1] + t * (goal[1] - p[1]) + jitter[1],
    ]
}

/// Random problems of the paper's size (predator bounds, 1 neighbour, 3 obstacles), placed so
/// that keep-outs often matter: the neighbour and obstacles are scattered around the agent's
/// way to its target (tracking) or along its proposed acceleration (shield). Deterministic in
/// `seed`.
pub fn random_problems(kind: ProblemKind, count: usize, seed: u64) -> ProblemFile {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let d = DoubleIntegratorParams::predator();
    let problems = (0..count)
        .map(|_| {
            let p = in_disk(&mut rng, 0.9 * d.r_world);
            let v = in_disk(&mut rng, d.v_max);
            let goal = match kind {
                ProblemKind::Tracking => in_disk(&mut rng, d.r_world),
                ProblemKind::Shield => {
                    let u = [
                        rng.random_range(-d.u_max..d.u_max),
                        rng.random_range(-d.u_max..d.u_max),
                    ];
                    // Where the proposed acceleration would take the agent within the horizon.
                    horizon_end(p, v, u)
                }
            };
            let others = vec![along_the_way(&mut rng, p, goal)];
            let obstacles = (0..3).map(|_| along_the_way(&mut rng, p, goal)).collect();
            Problem::generated(kind, [p, v], goal, others, obstacles)
        })
        .collect();
    ProblemFile {
        problems,
        sequence: false,
    }
}

/// Random problems near contact (issue 21): the cases [`random_problems`] rarely draws and
/// where a local solver most often settles on the worse side of a keep-out. Half the agents
/// start near the wall (80–98 % of the world's radius), all move fast (60–100 % of `v_max`),
/// and the first obstacle stands 3–9 m ahead on the agent's way, within a metre of its line;
/// the neighbour and the other two obstacles are scattered as in [`random_problems`]. A
/// shielding problem's proposed acceleration drives straight at that obstacle (near the wall
/// that is outward too, the agent heading outward); a tracking target lies beyond it. Deterministic in `seed`, and
/// another stream than [`random_problems`]' for the same seed.
pub fn near_contact_problems(kind: ProblemKind, count: usize, seed: u64) -> ProblemFile {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xc0_47ac_7000);
    let d = DoubleIntegratorParams::predator();
    let unit = |a: f64| [a.cos(), a.sin()];
    let problems = (0..count)
        .map(|_| {
            let near_wall = rng.random::<bool>();
            let p = if near_wall {
                let r = d.r_world * rng.random_range(0.8..0.98);
                let [c, s] = unit(rng.random_range(0.0..std::f64::consts::TAU));
                [r * c, r * s]
            } else {
                in_disk(&mut rng, 0.9 * d.r_world)
            };
            // Heading: outward (near the wall) or any direction, give or take 45°.
            let outward = p[1].atan2(p[0]);
            let heading = if near_wall {
                outward + rng.random_range(-0.8..0.8)
            } else {
                rng.random_range(0.0..std::f64::consts::TAU)
            };
            let dir = unit(heading);
            let speed = d.v_max * rng.random_range(0.6..1.0);
            let v = [speed * dir[0], speed * dir[1]];
            let ahead = rng.random_range(3.0..9.0);
            let side = rng.random_range(-1.0..1.0);
            let obstacle = [
                p[0] + ahead * dir[0] - side * dir[1],
                p[1] + ahead * dir[1] + side * dir[0],
            ];
            let goal = match kind {
                ProblemKind::Tracking => {
                    let beyond = ahead + rng.random_range(4.0..12.0);
                    [p[0] + beyond * dir[0], p[1] + beyond * dir[1]]
                }
                ProblemKind::Shield => {
                    // 70-100 % of the bound straight at the obstacle ahead, held over the horizon.
                    let to = [obstacle[0] - p[0], obstacle[1] - p[1]];
                    let n = to[0].hypot(to[1]).max(1e-9);
                    let a = d.u_max * rng.random_range(0.7..1.0);
                    let u = [a * to[0] / n, a * to[1] / n];
                    horizon_end(p, v, u)
                }
            };
            let others = vec![along_the_way(&mut rng, p, goal)];
            let mut obstacles = vec![obstacle];
            obstacles.extend((0..2).map(|_| along_the_way(&mut rng, p, goal)));
            Problem::generated(kind, [p, v], goal, others, obstacles)
        })
        .collect();
    ProblemFile {
        problems,
        sequence: false,
    }
}

/// Independent check of a solution against its problem, from the problem's own numbers (not
/// the solver's): the largest dynamics residual and the largest hard-constraint violation
/// (`‖u_k‖ ≤ u_max` on `k < N`, `‖v_k‖ ≤ v_max` and `‖p_k‖ ≤ r_world` on `k = 1..N`).
pub fn check_solution(problem: &Problem, solution: &SolutionRecord) -> (f64, f64) {
    let params = problem.params();
    let dt = params.dt;
    let mut dynamics: f64 = 0.0;
    let mut hard: f64 = 0.0;
    let all = solution
        .u
        .iter()
        .flatten()
        .chain(solution.x.iter().flatten());
    if all.clone().any(|v| !v.is_finite())
        || solution.u.len() != params.horizon
        || solution.x.len() != params.horizon + 1
    {
        return (f64::INFINITY, f64::INFINITY);
    }
    let x0 = solution.x[0];
    dynamics = dynamics.max(
        x0.iter()
            .zip(&problem.x0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max),
    );
    for (k, u) in solution.u.iter().enumerate() {
        let [px, py, vx, vy] = solution.x[k];
        let expected = [
            px + vx * dt + 0.5 * u[0] * dt * dt,
            py + vy * dt + 0.5 * u[1] * dt * dt,
            vx + u[0] * dt,
            vy + u[1] * dt,
        ];
        let next = solution.x[k + 1];
        for (a, b) in expected.iter().zip(next) {
            dynamics = dynamics.max((a - b).abs());
        }
        hard = hard.max(u[0].hypot(u[1]) - params.u_max);
        hard = hard.max(next[2].hypot(next[3]) - params.v_max);
        hard = hard.max(next[0].hypot(next[1]) - params.r_world);
    }
    (dynamics, hard)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Solves 160 cold and near-contact problems (seed `seed`) with the fast path, one start and
    /// the sidesteps, with `switch(false)` and then `switch(true)` in force, and asserts the same
    /// plans, objectives, statuses and iteration counts to the bit.
    fn assert_the_switch_keeps_every_bit(seed: u64, switch: impl Fn(bool)) {
        use crate::Starts;
        let files = [
            random_problems(ProblemKind::Tracking, 40, seed),
            random_problems(ProblemKind::Shield, 40, seed),
            near_contact_problems(ProblemKind::Tracking, 40, seed),
            near_contact_problems(ProblemKind::Shield, 40, seed),
        ];
        let bits = |s: &SolutionRecord| {
            let mut v: Vec<u64> = s.u.iter().flatten().map(|x| x.to_bits()).collect();
            v.extend(s.x.iter().flatten().map(|x| x.to_bits()));
            v.push(s.objective.to_bits());
            (v, s.status.clone(), s.solver_iterations)
        };
        for starts in [Starts::One, Starts::Sidesteps] {
            let settings = MpcSettings::with_starts(starts);
            for file in &files {
                switch(false);
                let off = solve_all_with(file, &settings, Backend::Fast).unwrap();
                switch(true);
                let on = solve_all_with(file, &settings, Backend::Fast).unwrap();
                switch(false);
                for (a, b) in off.solutions.iter().zip(&on.solutions) {
                    assert_eq!(bits(a), bits(b), "{starts:?}");
                }
            }
        }
    }

    /// The fast path's AVX2 copy of the iteration (chosen at run time) against its portable
    /// copy: the same plans, objectives and iteration counts to the bit, one start and the
    /// sidesteps, cold and near contact. (Without AVX2 there is only the portable copy.)
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_copy_of_the_fast_path_gives_the_portable_copys_plans_bit_for_bit() {
        use crate::fast::interior_point::PORTABLE_ONLY;
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        assert_the_switch_keeps_every_bit(11, |portable| PORTABLE_ONLY.set(portable));
    }

    /// The paper's hard constraints unrolled with constant indices (`PAPER_BALLS`) against the
    /// loops over the same balls: the same plans, objectives and iteration counts to the bit,
    /// one start and the sidesteps, cold and near contact.
    #[test]
    fn the_unrolled_paper_balls_give_the_loops_plans_bit_for_bit() {
        use crate::fast::LOOPS_ONLY;
        assert_the_switch_keeps_every_bit(12, |loops| LOOPS_ONLY.set(loops));
    }

    #[test]
    fn near_contact_problems_are_fast_near_the_wall_or_an_obstacle_and_seeded() {
        let d = DoubleIntegratorParams::predator();
        for kind in [ProblemKind::Shield, ProblemKind::Tracking] {
            let file = near_contact_problems(kind, 200, 3);
            assert_eq!(file, near_contact_problems(kind, 200, 3), "same seed");
            assert_ne!(file, near_contact_problems(kind, 200, 4), "another seed");
            let mut near_wall = 0;
            for problem in &file.problems {
                let [px, py, vx, vy] = problem.x0;
                let speed = vx.hypot(vy);
                assert!(
                    speed >= 0.6 * d.v_max - 1e-12 && speed <= d.v_max,
                    "{speed}"
                );
                near_wall += usize::from(px.hypot(py) >= 0.8 * d.r_world);
                // The first obstacle lies 3–9 m ahead along the velocity, within 1 m of it.
                let [ox, oy] = problem.obstacles[0];
                let (dx, dy) = (ox - px, oy - py);
                let along = (dx * vx + dy * vy) / speed;
                let across = (dx * vy - dy * vx).abs() / speed;
                assert!(
                    (3.0..=9.0).contains(&along) && across <= 1.0 + 1e-9,
                    "{along} {across}"
                );
                assert_eq!(problem.obstacles.len(), 3);
                assert_eq!(problem.others.len(), 1);
                match kind {
                    ProblemKind::Shield => {
                        let [ux, uy] = problem.u_ref.expect("a proposal");
                        // Pointed at the obstacle, at 70-100 % of the bound.
                        let norm = ux.hypot(uy);
                        assert!(norm >= 0.7 * d.u_max - 1e-9 && norm <= d.u_max + 1e-9);
                        assert!(ux * dx + uy * dy > 0.99 * norm * dx.hypot(dy));
                    }
                    ProblemKind::Tracking => assert!(problem.target.is_some()),
                }
            }
            assert!(
                (60..=140).contains(&near_wall),
                "{near_wall} of 200 near the wall"
            );
        }
    }
}
