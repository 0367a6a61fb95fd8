//! The JSON problem format of `hrl_mpc::problem_file`: parsing with paper defaults, errors that
//! name the bad field's path, solving (also as a warm-started sequence), the deterministic
//! random generator, and the independent solution check.

use hrl_mpc::DoubleIntegratorParams;
use hrl_mpc::problem_file::{
    ProblemFile, ProblemKind, SolutionRecord, check_solution, parse, random_problems, solve_all,
};

const MINIMAL: &str = r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[5,0]}]}"#;

fn parse_err(json: &str) -> String {
    parse(json).expect_err("malformed file must be rejected")
}

fn solve_err(json: &str) -> String {
    let file = parse(json).expect("valid file");
    solve_all(&file).expect_err("invalid problem must be rejected")
}

fn assert_mentions(text: &str, words: &[&str]) {
    for w in words {
        assert!(text.contains(w), "{text:?} does not mention {w:?}");
    }
}

#[test]
fn minimal_problem_parses_and_solves_with_paper_defaults() {
    let file = parse(MINIMAL).unwrap();
    assert_eq!(file.problems.len(), 1);
    assert!(!file.sequence);
    let problem = &file.problems[0];
    assert_eq!(problem.kind, ProblemKind::Tracking);
    assert_eq!(problem.params(), DoubleIntegratorParams::predator());
    assert!(problem.others.is_empty() && problem.obstacles.is_empty());

    let out = solve_all(&file).unwrap();
    assert_eq!(out.solutions.len(), 1);
    let s = &out.solutions[0];
    assert_eq!(s.status, "solved");
    assert_eq!(s.detail, None);
    assert_eq!(s.u.len(), 5);
    assert_eq!(s.x.len(), 6);
    assert_eq!(s.x[0], [0.0; 4]);
    assert!(
        s.u[0][0] > 0.0 && s.u[0][1].abs() < 1e-6,
        "u_0 = {:?}",
        s.u[0]
    );
    assert!(s.iterations >= 1 && s.solver_iterations >= 1);
    assert_eq!(s.max_slack, 0.0);
    assert!(s.solve_time_us.is_finite() && s.solve_time_us >= 0.0);
    // The objective is the paper's tracking cost of the plan, recomputed here.
    let objective: f64 = (0..5)
        .map(|k| {
            let [px, py, _, _] = s.x[k];
            let [ux, uy] = s.u[k];
            100.0 * ((px - 5.0).powi(2) + py * py) + 0.1 * (ux * ux + uy * uy)
        })
        .sum();
    assert!(
        (s.objective - objective).abs() <= 1e-9 * objective,
        "{} vs {objective}",
        s.objective
    );
    let (dynamics, hard) = check_solution(problem, s);
    assert!(dynamics < 1e-9, "dynamics residual {dynamics}");
    assert!(hard <= 1e-6, "hard violation {hard}");

    // The output file has the documented fields.
    let json = serde_json::to_value(&out).unwrap();
    let record = &json["solutions"][0];
    for field in [
        "status",
        "u",
        "x",
        "objective",
        "iterations",
        "solver_iterations",
        "max_slack",
        "solve_time_us",
    ] {
        assert!(record.get(field).is_some(), "missing {field} in {record}");
    }
    assert!(record.get("detail").is_none(), "{record}");
}

#[test]
fn given_fields_override_the_defaults() {
    let json = r#"{"problems":[{"kind":"shield","x0":[1,2,0,0],"u_ref":[2,0],
        "horizon":3,"dt":0.5,"u_max":1.0,"v_max":2.0,"r0":[10,10],"q_power":2,
        "others":[[1,-6]],"obstacles":[[8,8],[-8,8]]}]}"#;
    let file = parse(json).unwrap();
    let p = &file.problems[0];
    let params = p.params();
    let expected = DoubleIntegratorParams {
        horizon: 3,
        dt: 0.5,
        u_max: 1.0,
        v_max: 2.0,
        r0: [10.0, 10.0],
        q_power: 2.0,
        ..DoubleIntegratorParams::predator()
    };
    assert_eq!(params, expected);
    assert_eq!(p.others, vec![[1.0, -6.0]]);
    assert_eq!(p.obstacles.len(), 2);
    let out = solve_all(&file).unwrap();
    let s = &out.solutions[0];
    assert_eq!(s.status, "solved");
    assert_eq!((s.u.len(), s.x.len()), (3, 4));
    // u_ref = (2, 0) is beyond u_max = 1: the shield saturates it.
    assert!(
        (s.u[0][0].hypot(s.u[0][1]) - 1.0).abs() < 1e-3,
        "u_0 = {:?}",
        s.u[0]
    );
    let (dynamics, hard) = check_solution(p, s);
    assert!(dynamics < 1e-9 && hard <= 1e-6, "{dynamics} {hard}");
}

#[test]
fn malformed_files_name_the_field_path() {
    let err = parse_err(r#"{"problems":[{"kind":"tracking","x0":[0,0,0],"target":[5,0]}]}"#);
    assert_mentions(&err, &["problems[0].x0", "3", "4"]);

    let err = parse_err(
        r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[5,0]},
                        {"kind":"foo","x0":[0,0,0,0],"target":[5,0]}]}"#,
    );
    assert_mentions(&err, &["problems[1].kind", "foo", "tracking", "shield"]);

    let err =
        parse_err(r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[5,0],"bogus":1}]}"#);
    assert_mentions(&err, &["problems[0].bogus", "unknown field"]);

    let err = parse_err(r#"{"problems":[{"kind":"tracking","x0":[0,"a",0,0],"target":[5,0]}]}"#);
    assert_mentions(&err, &["problems[0].x0"]);

    let err = parse_err(r#"{"problems":[{"kind":"tracking","target":[5,0]}]}"#);
    assert_mentions(&err, &["x0"]);

    let err = parse_err(r#"{"problems":[],"sequense":true}"#);
    assert_mentions(&err, &["sequense"]);

    let err = parse_err(r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"dt":"fast"}]}"#);
    assert_mentions(&err, &["problems[0].dt"]);

    assert!(!parse_err("{not json").is_empty());
    assert!(!parse_err("").is_empty());
}

#[test]
fn invalid_problems_are_rejected_when_solved() {
    let err = solve_err(r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0]}]}"#);
    assert_mentions(&err, &["problems[0]", "target"]);

    let err = solve_err(
        r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[1,1]},
                        {"kind":"shield","x0":[0,0,0,0],"target":[1,1]}]}"#,
    );
    assert_mentions(&err, &["problems[1]", "u_ref"]);

    let err =
        solve_err(r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[5,0],"dt":-1}]}"#);
    assert_mentions(&err, &["problems[0]", "dt"]);

    let err = solve_err(
        r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[5,0],"horizon":0}]}"#,
    );
    assert_mentions(&err, &["problems[0]", "horizon"]);

    let err = solve_err(
        r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[5,0],"q_power":0.5}]}"#,
    );
    assert_mentions(&err, &["problems[0]", "q_power"]);

    let err = solve_err(
        r#"{"problems":[{"kind":"tracking","x0":[0,0,0,0],"target":[5,0],"r_obs":-2.5,
            "obstacles":[[3,0]]}]}"#,
    );
    assert_mentions(&err, &["problems[0]", "r_obs"]);
}

/// A receding-horizon closed loop, one solve at a time: the problems and their solutions.
fn closed_loop_problems(steps: usize) -> (ProblemFile, Vec<SolutionRecord>) {
    let mut x0 = [-8.0, 1.0, 0.0, 0.0];
    let mut file = ProblemFile {
        problems: Vec::new(),
        sequence: false,
    };
    let mut solutions = Vec::new();
    for _ in 0..steps {
        let json = format!(
            r#"{{"problems":[{{"kind":"tracking","x0":{x0:?},"target":[8,0],
                "others":[[0,-3]],"obstacles":[[-2,0.5],[4,3]]}}]}}"#
        );
        let one = parse(&json).expect("valid file");
        let s = solve_all(&one).expect("valid problem").solutions.remove(0);
        assert_ne!(s.status, "fallback");
        x0 = s.x[1];
        file.problems.push(one.problems[0].clone());
        solutions.push(s);
    }
    (file, solutions)
}

#[test]
fn sequences_warm_start_and_agree_with_independent_solves() {
    let (mut file, cold) = closed_loop_problems(12);
    file.sequence = true;
    // Through JSON, as a user would write it.
    let json = serde_json::to_string(&file).unwrap();
    assert!(json.contains(r#""sequence":true"#), "{json}");
    let file = parse(&json).unwrap();
    assert!(file.sequence);
    let warm = solve_all(&file).unwrap();
    assert_eq!(warm.solutions.len(), cold.len());
    let mut warm_iterations = 0;
    let mut cold_iterations = 0;
    for (i, ((w, c), p)) in warm
        .solutions
        .iter()
        .zip(&cold)
        .zip(&file.problems)
        .enumerate()
    {
        assert_ne!(w.status, "fallback", "problem {i}");
        // The problems are non-convex: a warm start may find a better local optimum than the
        // cold start (it does here, at step 4), but it never does noticeably worse.
        assert!(
            w.objective <= c.objective * (1.0 + 1e-4),
            "problem {i}: warm {} vs cold {}",
            w.objective,
            c.objective
        );
        let (dynamics, hard) = check_solution(p, w);
        assert!(
            dynamics < 1e-9 && hard <= 1e-6,
            "problem {i}: {dynamics} {hard}"
        );
        warm_iterations += w.iterations;
        cold_iterations += c.iterations;
    }
    assert!(
        warm_iterations <= cold_iterations,
        "warm {warm_iterations} vs cold {cold_iterations}"
    );
    // Without `sequence` every problem is solved cold: the same as one at a time.
    let mut cold_file = file.clone();
    cold_file.sequence = false;
    let again = solve_all(&cold_file).unwrap();
    for (a, c) in again.solutions.iter().zip(&cold) {
        assert_eq!(a.u, c.u);
        assert_eq!(a.iterations, c.iterations);
    }
}

#[test]
fn random_problems_are_deterministic_in_their_seed() {
    for kind in [ProblemKind::Tracking, ProblemKind::Shield] {
        let a = random_problems(kind, 16, 7);
        let b = random_problems(kind, 16, 7);
        let c = random_problems(kind, 16, 8);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.problems.len(), 16);
        assert!(!a.sequence);
        // A shorter list is a prefix of a longer one with the same seed.
        assert_eq!(random_problems(kind, 5, 7).problems, a.problems[..5]);
        for p in &a.problems {
            assert_eq!(p.kind, kind);
            assert_eq!(p.params(), DoubleIntegratorParams::predator());
            assert_eq!(p.others.len(), 1);
            assert_eq!(p.obstacles.len(), 3);
            assert!(p.x0[0].hypot(p.x0[1]) <= 20.0);
            assert!(p.x0[2].hypot(p.x0[3]) <= 1.5);
            match kind {
                ProblemKind::Tracking => assert!(p.target.is_some() && p.u_ref.is_none()),
                ProblemKind::Shield => assert!(p.u_ref.is_some() && p.target.is_none()),
            }
        }
        // JSON round trip.
        let json = serde_json::to_string(&a).unwrap();
        assert_eq!(parse(&json).unwrap(), a);
    }
}

#[test]
fn check_solution_accepts_solver_output_and_flags_tampering() {
    for (kind, seed) in [(ProblemKind::Tracking, 3), (ProblemKind::Shield, 4)] {
        let file = random_problems(kind, 12, seed);
        let out = solve_all(&file).unwrap();
        let mut plans = 0;
        for (p, s) in file.problems.iter().zip(&out.solutions) {
            let (dynamics, hard) = check_solution(p, s);
            assert!(dynamics < 1e-9, "dynamics residual {dynamics}");
            if s.status != "fallback" {
                plans += 1;
                assert!(hard <= 1e-6, "{kind:?}: hard violation {hard} on {s:?}");
            } else {
                assert!(s.detail.is_some());
            }
        }
        assert!(plans >= 10, "{kind:?}: only {plans} plans");

        // Tampered copies of the first plan with a clearly nonzero input.
        let (p, s) = file
            .problems
            .iter()
            .zip(&out.solutions)
            .find(|(_, s)| s.status != "fallback" && s.u[0][0].hypot(s.u[0][1]) > 0.1)
            .unwrap();
        let mut scaled = s.clone();
        scaled.u.iter_mut().flatten().for_each(|v| *v *= 10.0);
        let (dynamics, hard) = check_solution(p, &scaled);
        assert!(
            dynamics > 0.1,
            "scaled inputs: dynamics residual {dynamics}"
        );
        assert!(hard > 0.1, "scaled inputs: hard violation {hard}");

        let mut moved = s.clone();
        moved.x[2][0] += 1.0;
        assert!(check_solution(p, &moved).0 >= 1.0 - 1e-9);

        let mut wrong_start = s.clone();
        wrong_start.x[0][1] += 0.5;
        assert!(check_solution(p, &wrong_start).0 >= 0.5 - 1e-9);

        let mut short = s.clone();
        short.u.pop();
        assert_eq!(check_solution(p, &short), (f64::INFINITY, f64::INFINITY));

        let mut nan = s.clone();
        nan.x[3][2] = f64::NAN;
        assert_eq!(check_solution(p, &nan), (f64::INFINITY, f64::INFINITY));
    }
}
