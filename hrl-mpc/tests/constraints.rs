//! Property tests: on random paper-size instances (tracking and shielding, predator and prey
//! bounds, random initial state, reference, neighbours, obstacles, time step and horizon),
//! every plan the solver returns meets the dynamics and the hard constraints, every solution
//! (fallbacks included) is finite and within the input bound, and the reported objective and
//! slack are the true ones, recomputed here from the problem's own numbers.
//!
//! Nothing here uses the library to check the library: dynamics are re-simulated with the
//! double-integrator formulas, distances and penalties are computed by hand.

use hrl_mpc::MpcSolver;
use std::f64::consts::TAU;

use hrl_mpc::{
    ClarabelMpc, DoubleIntegratorParams, KeepOut, KeepOutGeometry, MpcInput, MpcSolution,
    MpcStatus, OBSTACLE_CLASS, SEPARATION_CLASS, WarmStart,
};
use parry2d_f64::math::{Pose, Vector};
use parry2d_f64::shape::SharedShape;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

/// Case count per property: enough to hit fallbacks, active keep-outs and the world boundary,
/// few enough for the file to run in well under a minute in debug mode.
const CASES: u32 = 128;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        // Tests run with the package root as working directory: this is
        // `hrl-mpc/proptest-regressions/constraints.txt`, committed.
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/constraints.txt",
        ))),
        ..ProptestConfig::default()
    }
}

/// A keep-out as the test generates it (and evaluates it, independently of the library).
#[derive(Debug, Clone)]
enum Geometry {
    Point([f64; 2]),
    /// Constant-velocity motion from a start point, one position per step `k = 0..=N`.
    Moving {
        start: [f64; 2],
        velocity: [f64; 2],
    },
    /// A rectangle with half extents `half` centred at `center`, rotated by `angle`.
    Rectangle {
        center: [f64; 2],
        half: [f64; 2],
        angle: f64,
    },
}

impl Geometry {
    fn to_library(&self, horizon: usize, dt: f64) -> KeepOutGeometry {
        match self {
            Geometry::Point(p) => KeepOutGeometry::Point(*p),
            Geometry::Moving { .. } => {
                KeepOutGeometry::Trajectory((0..=horizon).map(|k| self.at(k, dt)).collect())
            }
            Geometry::Rectangle {
                center,
                half,
                angle,
            } => KeepOutGeometry::Shape {
                shape: SharedShape::cuboid(half[0], half[1]),
                pose: Pose::new(Vector::new(center[0], center[1]), *angle),
            },
        }
    }

    /// The reference point at step `k` (points and moving points).
    fn at(&self, k: usize, dt: f64) -> [f64; 2] {
        match self {
            Geometry::Point(p) => *p,
            Geometry::Moving { start, velocity } => {
                let t = k as f64 * dt;
                [start[0] + velocity[0] * t, start[1] + velocity[1] * t]
            }
            Geometry::Rectangle { center, .. } => *center,
        }
    }

    /// The signed squared distance `f(p)` the keep-out `f(p) ≥ margin² − ξ` is written with:
    /// `‖p − o‖²` for points, `sd·|sd|` with the signed distance to the surface for shapes.
    fn signed_squared_distance(&self, k: usize, dt: f64, p: [f64; 2]) -> f64 {
        match self {
            Geometry::Point(_) | Geometry::Moving { .. } => {
                let o = self.at(k, dt);
                (p[0] - o[0]).powi(2) + (p[1] - o[1]).powi(2)
            }
            Geometry::Rectangle {
                center,
                half,
                angle,
            } => {
                // Into the rectangle's frame.
                let d = [p[0] - center[0], p[1] - center[1]];
                let (s, c) = angle.sin_cos();
                let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
                let excess = [local[0].abs() - half[0], local[1].abs() - half[1]];
                let sd = if excess[0] > 0.0 || excess[1] > 0.0 {
                    excess[0].max(0.0).hypot(excess[1].max(0.0))
                } else {
                    excess[0].max(excess[1])
                };
                sd * sd.abs()
            }
        }
    }
}

#[derive(Debug, Clone)]
struct Case {
    shielding: bool,
    params: DoubleIntegratorParams,
    x0: [f64; 4],
    reference: [f64; 2],
    neighbours: Vec<Geometry>,
    obstacles: Vec<Geometry>,
    /// Unused slots per class (switched off by the solver).
    spare: [usize; 2],
}

fn polar(radius: f64, angle: f64) -> [f64; 2] {
    [radius * angle.cos(), radius * angle.sin()]
}

/// A point within `radius` of `center`, uniform in area.
fn near(center: [f64; 2], radius: f64) -> impl Strategy<Value = [f64; 2]> {
    (0.0..1.0f64, 0.0..TAU).prop_map(move |(r, a)| {
        let d = polar(radius * r.sqrt(), a);
        [center[0] + d[0], center[1] + d[1]]
    })
}

fn base_case() -> impl Strategy<Value = (bool, DoubleIntegratorParams, [f64; 4], [f64; 2])> {
    (
        any::<bool>(),
        any::<bool>(),
        0.5..=1.5f64,
        1usize..=8,
        near([0.0, 0.0], 18.0),
        (0.0..=1.0f64, 0.0..TAU),
        (0.0..1.0f64, 0.0..TAU, -1.0..1.0f64, -1.0..1.0f64),
    )
        .prop_map(|(shielding, prey, dt, horizon, p, (speed, heading), r)| {
            let bounds = if prey {
                DoubleIntegratorParams::prey()
            } else {
                DoubleIntegratorParams::predator()
            };
            let params = DoubleIntegratorParams {
                dt,
                horizon,
                ..bounds
            };
            let v = polar(speed * params.v_max, heading);
            let reference = if shielding {
                // Proposed accelerations up to twice the bound, so that some are clipped.
                [2.0 * params.u_max * r.2, 2.0 * params.u_max * r.3]
            } else {
                // Targets up to 25 m from the centre: some outside the 20 m world.
                polar(25.0 * r.0.sqrt(), r.1)
            };
            (shielding, params, [p[0], p[1], v[0], v[1]], reference)
        })
}

fn point_case() -> impl Strategy<Value = Case> {
    base_case().prop_flat_map(|(shielding, params, x0, reference)| {
        let agent = [x0[0], x0[1]];
        let neighbour = prop_oneof![
            near(agent, 8.0).prop_map(Geometry::Point),
            (near(agent, 8.0), near([0.0, 0.0], 1.5))
                .prop_map(|(start, velocity)| Geometry::Moving { start, velocity }),
        ];
        (
            prop::collection::vec(neighbour, 0..=2),
            prop::collection::vec(near(agent, 8.0).prop_map(Geometry::Point), 0..=3),
            (0usize..=1, 0usize..=1),
        )
            .prop_map(move |(neighbours, obstacles, spare)| Case {
                shielding,
                params,
                x0,
                reference,
                neighbours,
                obstacles,
                spare: [spare.0, spare.1],
            })
    })
}

fn shape_case() -> impl Strategy<Value = Case> {
    base_case().prop_flat_map(|(shielding, params, x0, reference)| {
        let agent = [x0[0], x0[1]];
        let rectangle = (near(agent, 7.0), 0.1..3.0f64, 0.1..3.0f64, 0.0..TAU).prop_map(
            |(center, hx, hy, angle)| Geometry::Rectangle {
                center,
                half: [hx, hy],
                angle,
            },
        );
        (prop::collection::vec(rectangle, 1..=3), 0usize..=1).prop_map(move |(obstacles, spare)| {
            Case {
                shielding,
                params,
                x0,
                reference,
                neighbours: Vec::new(),
                obstacles,
                spare: [0, spare],
            }
        })
    })
}

/// The double integrator, written out: `p⁺ = p + v dt + ½ u dt²`, `v⁺ = v + u dt`.
fn step(x: &[f64], u: &[f64], dt: f64) -> [f64; 4] {
    [
        x[0] + x[2] * dt + 0.5 * u[0] * dt * dt,
        x[1] + x[3] * dt + 0.5 * u[1] * dt * dt,
        x[2] + u[0] * dt,
        x[3] + u[1] * dt,
    ]
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn penalty(weight: f64, scale: f64, power: f64, slack: f64) -> f64 {
    if slack > 0.0 {
        weight * (slack / scale).powf(power)
    } else {
        0.0
    }
}

/// The true objective and the largest keep-out slack of a plan, from the case's own numbers.
fn true_objective(case: &Case, inputs: &[f64], states: &[f64]) -> (f64, f64) {
    let p = &case.params;
    let n = p.horizon;
    let u = |k: usize| &inputs[2 * k..2 * k + 2];
    let x = |k: usize| &states[4 * k..4 * k + 4];
    let mut cost = 0.0;
    if case.shielding {
        let d = [case.reference[0] - u(0)[0], case.reference[1] - u(0)[1]];
        cost += p.r0[0] * d[0] * d[0] + p.r0[1] * d[1] * d[1];
        for k in 1..n {
            cost += p.rs[0] * u(k)[0].powi(2) + p.rs[1] * u(k)[1].powi(2);
        }
    } else {
        for k in 0..n {
            let e = [x(k)[0] - case.reference[0], x(k)[1] - case.reference[1]];
            cost += p.q[0] * e[0] * e[0] + p.q[1] * e[1] * e[1];
            cost += p.r[0] * u(k)[0].powi(2) + p.r[1] * u(k)[1].powi(2);
        }
    }
    let mut max_slack: f64 = 0.0;
    let classes = [
        (&case.neighbours, p.d_safe, p.w_sep, p.eps_sep),
        (&case.obstacles, p.r_obs, p.w_obs, p.eps_obs),
    ];
    for (geometries, margin, weight, scale) in classes {
        for g in geometries {
            for k in 0..=n {
                let f = g.signed_squared_distance(k, p.dt, [x(k)[0], x(k)[1]]);
                let slack = (margin * margin - f).max(0.0);
                max_slack = max_slack.max(slack);
                cost += penalty(weight, scale, p.q_power, slack);
            }
        }
    }
    (cost, max_slack)
}

fn solve(case: &Case) -> Result<MpcSolution, TestCaseError> {
    let n_neighbours = case.neighbours.len() + case.spare[0];
    let n_obstacles = case.obstacles.len() + case.spare[1];
    let spec = if case.shielding {
        case.params.shielding_spec(n_neighbours, n_obstacles)
    } else {
        case.params.tracking_spec(n_neighbours, n_obstacles)
    }
    .map_err(|e| TestCaseError::fail(format!("valid params rejected: {e}")))?;
    let mut mpc =
        ClarabelMpc::new(spec).map_err(|e| TestCaseError::fail(format!("setup failed: {e}")))?;
    let (n, dt) = (case.params.horizon, case.params.dt);
    let keep_outs: Vec<KeepOut> = case
        .neighbours
        .iter()
        .map(|g| (SEPARATION_CLASS, g))
        .chain(case.obstacles.iter().map(|g| (OBSTACLE_CLASS, g)))
        .map(|(class, g)| KeepOut {
            class,
            geometry: g.to_library(n, dt),
        })
        .collect();
    let solution = mpc
        .solve(&MpcInput {
            initial_state: &case.x0,
            reference: &case.reference,
            keep_outs: &keep_outs,
            warm_start: WarmStart::Cold,
        })
        .map_err(|e| TestCaseError::fail(format!("valid input rejected: {e}")))?;
    let stats = mpc.stats();
    prop_assert_eq!(stats.solves, 1);
    prop_assert_eq!(
        stats.fallbacks,
        u64::from(matches!(solution.status, MpcStatus::Fallback(_)))
    );
    Ok(solution)
}

/// The checks every solution must pass; `has_plan` solutions also the hard constraints.
fn check(case: &Case, s: &MpcSolution) -> Result<(), TestCaseError> {
    let p = &case.params;
    let (n, dt) = (p.horizon, p.dt);
    prop_assert_eq!(s.horizon, n);
    prop_assert_eq!(s.inputs.len(), 2 * n);
    prop_assert_eq!(s.states.len(), 4 * (n + 1));
    prop_assert!(
        s.inputs.iter().chain(&s.states).all(|v| v.is_finite()),
        "non-finite plan: {:?}",
        s
    );
    prop_assert!(
        s.objective.is_finite() && s.objective >= 0.0,
        "objective {}",
        s.objective
    );
    prop_assert!(s.max_slack.is_finite() && s.max_slack >= 0.0);
    for k in 0..n {
        let u = &s.inputs[2 * k..2 * k + 2];
        prop_assert!(
            norm(u) <= p.u_max + 1e-9,
            "‖u_{}‖ = {} > u_max = {} ({:?})",
            k,
            norm(u),
            p.u_max,
            s.status
        );
    }
    // The states are x_0 and the exact simulation of the inputs, whatever the status.
    let mut x = case.x0;
    prop_assert_eq!(&s.states[..4], &x[..]);
    for k in 0..n {
        x = step(&x, &s.inputs[2 * k..2 * k + 2], dt);
        let reported = &s.states[4 * (k + 1)..4 * (k + 2)];
        let err = x
            .iter()
            .zip(reported)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        prop_assert!(err <= 1e-6, "dynamics residual {} at k = {}", err, k + 1);
        // One-step residual from the reported state too.
        let one = step(&s.states[4 * k..4 * k + 4], &s.inputs[2 * k..2 * k + 2], dt);
        let err = one
            .iter()
            .zip(reported)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        prop_assert!(err <= 1e-6, "one-step residual {} at k = {}", err, k + 1);
    }
    // The reported objective and slack are the true ones.
    let (objective, max_slack) = true_objective(case, &s.inputs, &s.states);
    prop_assert!(
        (s.objective - objective).abs() <= 1e-9 * objective.abs().max(1.0),
        "reported objective {} but the plan's true objective is {}",
        s.objective,
        objective
    );
    prop_assert!(
        (s.max_slack - max_slack).abs() <= 1e-9 * max_slack.max(1.0),
        "reported max_slack {} but the plan's is {}",
        s.max_slack,
        max_slack
    );
    if s.status.has_plan() {
        for k in 1..=n {
            let xk = &s.states[4 * k..4 * k + 4];
            let speed = norm(&xk[2..]);
            let radius = norm(&xk[..2]);
            prop_assert!(
                speed <= p.v_max + 1e-6,
                "‖v_{}‖ = {} > v_max = {}",
                k,
                speed,
                p.v_max
            );
            prop_assert!(
                radius <= p.r_world + 1e-6,
                "‖p_{}‖ = {} > r_world = {}",
                k,
                radius,
                p.r_world
            );
        }
    } else {
        // The fallback is the braking plan: u_k = −v_k/dt scaled into the input disk.
        for k in 0..n {
            let v = &s.states[4 * k + 2..4 * k + 4];
            let mut brake = [-v[0] / dt, -v[1] / dt];
            let m = norm(&brake);
            if m > p.u_max {
                brake = [brake[0] * p.u_max / m, brake[1] * p.u_max / m];
            }
            let u = &s.inputs[2 * k..2 * k + 2];
            prop_assert!(
                (u[0] - brake[0]).abs() <= 1e-12 && (u[1] - brake[1]).abs() <= 1e-12,
                "fallback u_{} = {:?}, braking is {:?}",
                k,
                u,
                brake
            );
        }
    }
    Ok(())
}

/// Whether coasting (zero input) meets every hard constraint with room to spare.
fn coasting_is_feasible(case: &Case) -> bool {
    let p = &case.params;
    let mut x = case.x0;
    (0..p.horizon).all(|_| {
        x = step(&x, &[0.0, 0.0], p.dt);
        norm(&x[2..]) <= p.v_max - 1e-3 && norm(&x[..2]) <= p.r_world - 1e-3
    })
}

proptest! {
    #![proptest_config(config())]

    /// Point and moving-point keep-outs: the hard constraints hold on every plan, and
    /// the plan is no worse than coasting when coasting is feasible (every SCP iterate is
    /// feasible for the true problem and the first one improves on its linearisation point).
    #[test]
    fn plans_meet_dynamics_and_hard_constraints(case in point_case()) {
        let solution = solve(&case)?;
        check(&case, &solution)?;
        if solution.status.has_plan() && coasting_is_feasible(&case) {
            let zeros = vec![0.0; 2 * case.params.horizon];
            let mut states = case.x0.to_vec();
            let mut x = case.x0;
            for _ in 0..case.params.horizon {
                x = step(&x, &[0.0, 0.0], case.params.dt);
                states.extend_from_slice(&x);
            }
            let (coast, _) = true_objective(&case, &zeros, &states);
            prop_assert!(
                solution.objective <= coast * (1.0 + 1e-5) + 1e-6,
                "objective {} worse than coasting {}", solution.objective, coast
            );
        }
    }

    /// Rotated rectangles (parry cuboids) as keep-outs: the same checks.
    #[test]
    fn plans_around_shapes_meet_hard_constraints(case in shape_case()) {
        let solution = solve(&case)?;
        check(&case, &solution)?;
    }
}

/// The failure-persistence file exists where the config points (it is committed).
#[test]
fn regressions_file_is_in_place() {
    let text = std::fs::read_to_string("proptest-regressions/constraints.txt").unwrap();
    assert!(text.starts_with("# Seeds for failure cases proptest has generated"));
}
