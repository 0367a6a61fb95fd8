//! The fuzz harness of `mpc_solve`'s input (issue 23): property tests that feed the problem
//! file parser and solver with hostile input and check what the project promises for any file,
//! however malformed or extreme:
//!
//! - **Malformed files** (`mutated_problem_files_never_panic`): valid random problems with one
//!   to four mutations each (a value replaced by an extreme number, a wrong type, an empty or
//!   over-long array, a key removed or an unknown one added). Every file is either refused
//!   with an error, or solved with finite plans and objectives of the stated sizes.
//! - **Extreme valid problems** (`extreme_valid_problems_solve_within_the_hard_constraints`):
//!   weights spanning 1e-8 … 1e8, short and long time steps, tight and loose bounds, starts
//!   inside and outside the world, crowded keep-outs. Every solution is finite, its status is
//!   one of the three, and a plan reported `solved` meets the dynamics and every hard
//!   constraint (checked from the problem's own numbers by `check_solution`).
//! - **Clearly feasible extreme problems** (issue 23, item 7; `feasible_extreme_problem`):
//!   extreme weights, but a start from which braking keeps every hard constraint; `auto` must
//!   return a plan that keeps them (`clearly_feasible_extreme_problems_get_a_plan_under_auto`),
//!   clarabel alone must rarely fall back, and the ignored `feasible_extreme_outcomes` counts
//!   each backend's outcomes (docs/reliability.md).
//!
//! A panic anywhere (parser, spec validation, either backend) fails the property. The case
//! count is small by default so that CI runs these in seconds; a long run sets it:
//!
//! ```sh
//! HRL_FUZZ_CASES=500000 cargo test --release -p hrl-mpc --test fuzz
//! ```
//!
//! (docs/reliability.md records the long runs). Failures are persisted to
//! `hrl-mpc/proptest-regressions/fuzz.txt` (committed) and replayed first.

// The harness builds its fixtures outside `#[test]` functions, where a failure is a bug of the
// harness itself: unwrapping is the clearest report.
#![allow(clippy::unwrap_used)]
use hrl_mpc::problem_file::{
    ProblemKind, SolutionFile, check_solution, parse, random_problems, solve_all,
};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use serde_json::{Value, json};

fn config(default_cases: u32) -> ProptestConfig {
    let cases = std::env::var("HRL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default_cases);
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/fuzz.txt",
        ))),
        ..ProptestConfig::default()
    }
}

/// Values a hostile file puts where a number, a list or a name is expected. No horizon in
/// 1..=1000 above 60 is among them, so that a case stays fast (long horizons are valid and
/// merely slow).
fn hostile(idx: usize, len: usize) -> Value {
    let numbers = [
        json!(0),
        json!(-0.0),
        json!(-1),
        json!(1),
        json!(2),
        json!(0.5),
        json!(7),
        json!(60),
        json!(1001),
        json!(1e12),
        json!(1.000001e12),
        json!(1e308),
        json!(-1e308),
        json!(1e-308),
        json!(5e-324),
        json!(-5e-324),
        json!(9_007_199_254_740_993_u64),
        json!(u64::MAX),
        json!(i64::MIN),
        json!(1e-7),
        json!(1e-9),
        json!(16.000001),
        json!(1000),
    ];
    let others = [
        Value::Null,
        json!(true),
        json!("tracking"),
        json!("shield"),
        json!("NaN"),
        json!(""),
        json!([]),
        json!({}),
        json!([1e308, 1e308]),
        json!([0, 0, 0]),
        json!([[0, 0], [1e12, -1e12]]),
        json!([[0, 0, 0]]),
    ];
    if idx < numbers.len() {
        numbers[idx].clone()
    } else if idx < numbers.len() + others.len() {
        others[idx - numbers.len()].clone()
    } else {
        // A list of `len` numbers, each hostile: arrays of the wrong length.
        Value::Array(
            (0..len)
                .map(|i| numbers[(idx + 3 * i) % numbers.len()].clone())
                .collect(),
        )
    }
}

const FIELDS: [&str; 22] = [
    "kind",
    "x0",
    "target",
    "u_ref",
    "others",
    "obstacles",
    "horizon",
    "dt",
    "d_safe",
    "r_obs",
    "r_world",
    "u_max",
    "v_max",
    "q",
    "r",
    "r0",
    "rs",
    "w_sep",
    "w_obs",
    "eps_sep",
    "eps_obs",
    "q_power",
];

/// One mutation: where (a field of a problem, then an element of it), what.
#[derive(Debug, Clone)]
struct Mutation {
    problem: usize,
    field: usize,
    element: Option<usize>,
    op: u8,
    value: usize,
    len: usize,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (
        0..3usize,
        0..FIELDS.len(),
        proptest::option::of(0..4usize),
        0..8u8,
        0..48usize,
        0..6usize,
    )
        .prop_map(|(problem, field, element, op, value, len)| Mutation {
            problem,
            field,
            element,
            op,
            value,
            len,
        })
}

fn apply(file: &mut Value, m: &Mutation) {
    let problems = file["problems"].as_array_mut().unwrap();
    let n = problems.len();
    let problem = problems[m.problem % n].as_object_mut().unwrap();
    let field = FIELDS[m.field];
    match m.op {
        // Remove the field.
        0 => {
            problem.remove(field);
        }
        // An unknown key.
        1 => {
            problem.insert(format!("{field}_x"), json!(1));
        }
        // Replace one element of a list, or the whole value.
        _ => {
            let value = hostile(m.value, m.len);
            match (m.element, problem.get_mut(field)) {
                (Some(i), Some(Value::Array(items))) if !items.is_empty() => {
                    let i = i % items.len();
                    items[i] = value;
                }
                _ => {
                    problem.insert(field.to_string(), value);
                }
            }
        }
    }
}

/// What every solved file must satisfy: one finite solution per problem, plans of the
/// problem's horizon, a status of the three.
fn check_output(file: &hrl_mpc::problem_file::ProblemFile, out: &SolutionFile) {
    assert_eq!(out.solutions.len(), file.problems.len());
    for (problem, s) in file.problems.iter().zip(&out.solutions) {
        assert!(
            ["solved", "not_converged", "fallback"].contains(&s.status.as_str()),
            "status {}",
            s.status
        );
        let horizon = problem.params().horizon;
        assert_eq!(s.u.len(), horizon);
        assert_eq!(s.x.len(), horizon + 1);
        assert!(
            s.u.iter()
                .flatten()
                .chain(s.x.iter().flatten())
                .all(|v| v.is_finite()),
            "non-finite plan for {problem:?}: {s:?}"
        );
        assert!(
            s.objective.is_finite(),
            "objective {} for {problem:?}",
            s.objective
        );
        assert!(s.max_slack.is_finite(), "max_slack {}", s.max_slack);
        if let Some(gap) = s.optimality_gap {
            assert!(!gap.is_nan(), "optimality gap NaN");
        }
    }
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn mutated_problem_files_never_panic(
        seed in any::<u64>(),
        shield in any::<bool>(),
        sequence in any::<bool>(),
        mutations in proptest::collection::vec(mutation(), 1..5),
    ) {
        let kind = if shield { ProblemKind::Shield } else { ProblemKind::Tracking };
        let mut file = serde_json::to_value(random_problems(kind, 3, seed)).unwrap();
        file["sequence"] = json!(sequence);
        for m in &mutations {
            apply(&mut file, m);
        }
        let text = file.to_string();
        if let Ok(parsed) = parse(&text)
            && let Ok(out) = solve_all(&parsed)
        {
            check_output(&parsed, &out);
        }
    }
}

/// A log-uniform number in `[lo, hi]` from `u ∈ [0, 1]`.
fn log_uniform(u: f64, lo: f64, hi: f64) -> f64 {
    (lo.ln() + u * (hi.ln() - lo.ln())).exp()
}

proptest! {
    #![proptest_config(config(32))]

    #[test]
    fn extreme_valid_problems_solve_within_the_hard_constraints(
        seed in any::<u64>(),
        shield in any::<bool>(),
        weights in proptest::array::uniform8(0.0..1.0f64),
        bounds in proptest::array::uniform4(0.0..1.0f64),
        horizon in 1usize..=12,
        power in prop_oneof![Just(2.0), Just(4.0), Just(8.0), Just(16.0), Just(3.3), Just(1.0)],
        start in proptest::array::uniform4(-1.2..1.2f64),
        n_others in 0usize..4,
        n_obstacles in 0usize..4,
    ) {
        let kind = if shield { ProblemKind::Shield } else { ProblemKind::Tracking };
        let mut file = random_problems(kind, 1, seed);
        let p = &mut file.problems[0];
        let w = |i: usize| log_uniform(weights[i], 1e-8, 1e8);
        p.q = Some([w(0), w(0)]);
        p.r = Some([w(1), w(1)]);
        p.r0 = Some([w(2), w(2)]);
        p.rs = Some([w(3), w(3)]);
        p.w_sep = Some(w(4));
        p.w_obs = Some(w(5));
        p.eps_sep = Some(log_uniform(weights[6], 1e-3, 1e3));
        p.eps_obs = Some(log_uniform(weights[7], 1e-3, 1e3));
        p.q_power = Some(power);
        p.horizon = Some(horizon);
        p.dt = Some(log_uniform(bounds[0], 0.01, 5.0));
        p.u_max = Some(log_uniform(bounds[1], 0.01, 100.0));
        p.v_max = Some(log_uniform(bounds[2], 0.01, 100.0));
        let r_world = log_uniform(bounds[3], 1.0, 1e4);
        p.r_world = Some(r_world);
        // A start up to 20 % outside the world, at up to 1.2 times the speed bound.
        let v_max = p.v_max.unwrap();
        p.x0 = [
            start[0] * r_world,
            start[1] * r_world * 0.5,
            start[2] * v_max,
            start[3] * v_max * 0.5,
        ];
        let spread = |i: usize, k: f64| {
            [
                (start[i % 4] * 0.7 + 0.1 * k) * r_world,
                (start[(i + 1) % 4] * 0.3 - 0.2 * k) * r_world,
            ]
        };
        p.others = (0..n_others).map(|k| spread(k, k as f64)).collect();
        p.obstacles = (0..n_obstacles).map(|k| spread(k + 2, -(k as f64))).collect();
        // Power 1 keep-outs are valid but not for the fast path: `auto` goes to clarabel.
        let out = solve_all(&file).unwrap();
        check_output(&file, &out);
        let problem = &file.problems[0];
        let s = &out.solutions[0];
        if s.status == "solved" {
            let (dynamics, hard) = check_solution(problem, s);
            let params = problem.params();
            let scale = 1.0 + params.r_world + params.v_max + params.u_max;
            prop_assert!(dynamics <= 1e-6 * scale, "dynamics residual {dynamics} for {problem:?}");
            prop_assert!(hard <= 1e-6 * scale, "hard violation {hard} for {problem:?}");
        }
    }
}

/// A clearly feasible extreme problem (issue 23, item 7), deterministic in `seed`: the
/// weights of the objective and the keep-out penalties log-uniform in 1e-8 … 1e8 (ε in
/// 1e-3 … 1e3), any penalty power, time step, bounds and world radius of the fuzz above, but a
/// start inside the world (within 90 % of its radius) at rest or slow, from which braking (the
/// spec's fallback plan) keeps every hard constraint with room to spare. So a plan that meets
/// every hard constraint exists, and a solver that reports none is wrong.
fn feasible_extreme_problem(seed: u64) -> hrl_mpc::problem_file::Problem {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let kind = if rng.random::<bool>() {
        ProblemKind::Shield
    } else {
        ProblemKind::Tracking
    };
    let mut p = random_problems(kind, 1, rng.random()).problems.remove(0);
    let mut w = |lo: f64, hi: f64| log_uniform(rng.random::<f64>(), lo, hi);
    p.q = Some([w(1e-8, 1e8), w(1e-8, 1e8)]);
    p.r = Some([w(1e-8, 1e8), w(1e-8, 1e8)]);
    p.r0 = Some([w(1e-8, 1e8), w(1e-8, 1e8)]);
    p.rs = Some([w(1e-8, 1e8), w(1e-8, 1e8)]);
    p.w_sep = Some(w(1e-8, 1e8));
    p.w_obs = Some(w(1e-8, 1e8));
    p.eps_sep = Some(w(1e-3, 1e3));
    p.eps_obs = Some(w(1e-3, 1e3));
    let dt = w(0.01, 5.0);
    let u_max = w(0.01, 100.0);
    let v_max = w(0.01, 100.0);
    let r_world = w(1.0, 1e4);
    p.dt = Some(dt);
    p.u_max = Some(u_max);
    p.v_max = Some(v_max);
    p.r_world = Some(r_world);
    p.q_power = Some([2.0, 4.0, 8.0, 16.0, 3.3, 1.0][rng.random_range(0..6)]);
    p.horizon = Some(rng.random_range(1..=12));
    let h = p.horizon.unwrap();
    let mut in_disk = |radius: f64| {
        let r = radius * rng.random::<f64>().sqrt();
        let a = std::f64::consts::TAU * rng.random::<f64>();
        [r * a.cos(), r * a.sin()]
    };
    let position = in_disk(0.9 * r_world);
    let others: Vec<[f64; 2]> = (0..3).map(|_| in_disk(r_world)).collect();
    let obstacles: Vec<[f64; 2]> = (0..3).map(|_| in_disk(r_world)).collect();
    let slow = in_disk(0.1 * v_max);
    let n_others = rng.random_range(0..4);
    let n_obstacles = rng.random_range(0..4);
    let at_rest = rng.random::<bool>();
    // At rest, or slow enough that braking stops well inside the world.
    let velocity = if at_rest { [0.0, 0.0] } else { slow };
    let (mut pos, mut vel) = (position, velocity);
    let mut braking_stays_inside = true;
    for _ in 0..h {
        let speed = vel[0].hypot(vel[1]);
        let gain = if speed > u_max * dt {
            u_max / speed
        } else {
            1.0 / dt
        };
        let u = [-vel[0] * gain, -vel[1] * gain];
        for i in 0..2 {
            pos[i] += vel[i] * dt + 0.5 * u[i] * dt * dt;
            vel[i] += u[i] * dt;
        }
        braking_stays_inside &= pos[0].hypot(pos[1]) <= 0.95 * r_world;
    }
    let velocity = if braking_stays_inside {
        velocity
    } else {
        [0.0, 0.0]
    };
    p.x0 = [position[0], position[1], velocity[0], velocity[1]];
    p.others = others[..n_others].to_vec();
    p.obstacles = obstacles[..n_obstacles].to_vec();
    p
}

/// Counts, per backend, how the clearly feasible extreme problems of
/// [`feasible_extreme_problem`] end (docs/reliability.md, issue 23 item 7):
///
/// ```sh
/// HRL_FEASIBLE_CASES=2000 cargo test --release -p hrl-mpc --test fuzz -- --ignored --nocapture feasible_extreme_outcomes
/// ```
#[test]
#[ignore = "a measurement: prints counts"]
fn feasible_extreme_outcomes() {
    use hrl_mpc::problem_file::{ProblemFile, solve_all_with};
    use hrl_mpc::{Backend, MpcSettings};
    use std::collections::BTreeMap;
    let cases: u64 = std::env::var("HRL_FEASIBLE_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    for backend in [Backend::Fast, Backend::Clarabel, Backend::Auto] {
        let mut outcomes: BTreeMap<String, u64> = BTreeMap::new();
        let mut broken = 0;
        let mut failing = Vec::new();
        let mut dumped = Vec::new();
        for seed in 0..cases {
            let file = ProblemFile {
                problems: vec![feasible_extreme_problem(seed)],
                sequence: false,
            };
            let Ok(out) = solve_all_with(&file, &MpcSettings::default(), backend) else {
                *outcomes.entry("unsupported".into()).or_default() += 1;
                continue;
            };
            let s = &out.solutions[0];
            // The failure's kind, without its numbers.
            let key = match &s.detail {
                Some(d) if s.status != "solved" => {
                    format!("{} ({})", s.status, d.split(" {").next().unwrap_or(d))
                }
                _ => s.status.clone(),
            };
            *outcomes.entry(key).or_default() += 1;
            if s.status == "fallback" {
                failing.push(seed);
                dumped.push(file.problems[0].clone());
            }
            let (dynamics, hard) = check_solution(&file.problems[0], s);
            let params = file.problems[0].params();
            let scale = 1.0 + params.r_world + params.v_max + params.u_max;
            if s.status != "fallback" && (dynamics > 1e-6 * scale || hard > 1e-6 * scale) {
                broken += 1;
            }
        }
        failing.truncate(12);
        println!(
            "{backend:?}: {cases} problems: {outcomes:?}; plans breaking a hard constraint: \
             {broken}; first fallbacks (seeds): {failing:?}"
        );
        // The problems that fell back, as a problem file for `mpc_solve`.
        if let Ok(folder) = std::env::var("HRL_FEASIBLE_DUMP") {
            let file = ProblemFile {
                problems: dumped,
                sequence: false,
            };
            let path = format!("{folder}/fallbacks_{backend:?}.json");
            std::fs::write(&path, serde_json::to_string_pretty(&file).unwrap()).unwrap();
        }
    }
}

/// Issue 23, item 7: problems where braking keeps every hard constraint get a plan that keeps
/// them under `auto` (these seeds fell back before: 22 of them to clarabel alone, power-1
/// keep-outs, and clarabel reported `PrimalInfeasible`, `DualInfeasible` or stalled on the
/// badly scaled data).
#[test]
fn clearly_feasible_extreme_problems_get_a_plan_under_auto() {
    use hrl_mpc::problem_file::{ProblemFile, solve_all_with};
    use hrl_mpc::{Backend, MpcSettings};
    for seed in [17, 24, 118, 214, 326, 354, 478, 595, 597, 660, 704, 793] {
        let file = ProblemFile {
            problems: vec![feasible_extreme_problem(seed)],
            sequence: false,
        };
        let out = solve_all_with(&file, &MpcSettings::default(), Backend::Auto).unwrap();
        let s = &out.solutions[0];
        assert_ne!(s.status, "fallback", "seed {seed}: {:?}", s.detail);
        let (dynamics, hard) = check_solution(&file.problems[0], s);
        assert!(
            dynamics <= 1e-6 && hard <= 1e-6,
            "seed {seed}: {dynamics} {hard}"
        );
    }
}

/// Issue 23, item 7: clarabel alone, on the first 100 clearly feasible extreme problems,
/// falls back far less often with a failed subproblem solved again on scaled data (before
/// scaling: 17 of 100; with it: the count asserted).
#[test]
fn clarabel_solves_most_clearly_feasible_extreme_problems() {
    use hrl_mpc::problem_file::{ProblemFile, solve_all_with};
    use hrl_mpc::{Backend, MpcSettings};
    let file = ProblemFile {
        problems: (0..100).map(feasible_extreme_problem).collect(),
        sequence: false,
    };
    let out = solve_all_with(&file, &MpcSettings::default(), Backend::Clarabel).unwrap();
    let fallbacks = out
        .solutions
        .iter()
        .filter(|s| s.status == "fallback")
        .count();
    println!("clarabel fallbacks: {fallbacks} of 100");
    assert!(fallbacks <= 10, "{fallbacks} of 100 fell back");
}
