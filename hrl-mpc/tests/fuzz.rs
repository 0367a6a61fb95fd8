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
