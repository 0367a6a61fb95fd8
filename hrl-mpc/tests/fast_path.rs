//! The fast path against clarabel: agreement on convex instances, hard constraints on random
//! non-convex ones, determinism, and the `Mpc` front end's hand-over.

use hrl_mpc::{
    Backend, ClarabelMpc, DoubleIntegratorParams, FastMpc, FastSettings, KeepOut, KeepOutGeometry,
    Mpc, MpcInput, MpcSettings, MpcSolution, MpcSolver, OBSTACLE_CLASS, SEPARATION_CLASS,
    WarmStart,
};
use proptest::prelude::*;

fn solve(
    mpc: &mut impl FnMut(&MpcInput<'_>) -> MpcSolution,
    x0: &[f64; 4],
    reference: &[f64; 2],
    keep_outs: &[KeepOut],
) -> MpcSolution {
    mpc(&MpcInput {
        initial_state: x0,
        reference,
        keep_outs,
        warm_start: WarmStart::Cold,
    })
}

/// Independent check of the double-integrator dynamics and the paper's hard constraints.
fn assert_valid(s: &MpcSolution, p: &DoubleIntegratorParams) {
    for k in 0..s.horizon {
        let (x, u, next) = (s.state(k), s.input(k), s.state(k + 1));
        let dt = p.dt;
        let expected = [
            x[0] + x[2] * dt + 0.5 * u[0] * dt * dt,
            x[1] + x[3] * dt + 0.5 * u[1] * dt * dt,
            x[2] + u[0] * dt,
            x[3] + u[1] * dt,
        ];
        for (a, b) in expected.iter().zip(next) {
            assert!((a - b).abs() < 1e-9, "dynamics at k={k}");
        }
        assert!(u[0].hypot(u[1]) <= p.u_max + 1e-6, "input norm at k={k}");
        assert!(
            next[2].hypot(next[3]) <= p.v_max + 1e-6,
            "speed at k={}",
            k + 1
        );
        assert!(
            next[0].hypot(next[1]) <= p.r_world + 1e-6,
            "world at k={}",
            k + 1
        );
    }
}

/// The fast path's objective is at most 1e-3 (relative) above clarabel-SCP's.
fn assert_no_worse_than_clarabel(fast: &MpcSolution, clarabel: &MpcSolution) {
    assert!(
        fast.objective <= clarabel.objective * (1.0 + 1e-3),
        "fast {} vs clarabel {}",
        fast.objective,
        clarabel.objective
    );
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 96,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/fast_path.txt"),
        )),
        ..ProptestConfig::default()
    })]

    /// Without active keep-outs the problem is convex: both backends must find its optimum.
    #[test]
    fn fast_path_agrees_with_clarabel_on_convex_instances(
        radius in 0.0..16.0f64, angle in 0.0..6.3f64, speed in 0.0..1.4f64, heading in 0.0..6.3f64,
        tx in -14.0..14.0f64, ty in -14.0..14.0f64, shield in proptest::bool::ANY,
        ux in -0.75..0.75f64, uy in -0.75..0.75f64,
    ) {
        let params = DoubleIntegratorParams::predator();
        let spec = if shield { params.shielding_spec(0, 0) } else { params.tracking_spec(0, 0) }.unwrap();
        let mut fast = FastMpc::new(spec.clone()).unwrap();
        let mut clarabel = ClarabelMpc::new(spec).unwrap();
        // Inside the world with room to stop: every instance has a plan.
        let x0 = [radius * angle.cos(), radius * angle.sin(), speed * heading.cos(), speed * heading.sin()];
        let reference = if shield { [ux, uy] } else { [tx, ty] };
        let a = solve(&mut |i| fast.solve(i).unwrap(), &x0, &reference, &[]);
        let b = solve(&mut |i| clarabel.solve(i).unwrap(), &x0, &reference, &[]);
        prop_assert!(b.status.has_plan(), "{:?}", b.status);
        // A fast-path failure is a counted fallback (measured in `fast_path_solves_most_convex_
        // instances`); whenever it returns a plan, it is the optimum. The back-off on state
        // bounds (1e-4) is the same in both backends; objectives agree to 1e-5.
        if a.status.has_plan() {
            assert_valid(&a, &params);
            prop_assert!(relative(a.objective, b.objective) < 1e-5,
                "fast {} vs clarabel {}", a.objective, b.objective);
        }
    }

    /// On random non-convex instances every fast-path plan meets the hard constraints, and the
    /// front end never returns worse than the fallback.
    #[test]
    fn fast_path_plans_meet_hard_constraints(
        px in -17.0..17.0f64, py in -17.0..17.0f64, speed in 0.0..1.5f64, heading in 0.0..6.3f64,
        tx in -19.0..19.0f64, ty in -19.0..19.0f64,
        obstacles in proptest::collection::vec((-18.0..18.0f64, -18.0..18.0f64), 0..=3),
        neighbour in (-18.0..18.0f64, -18.0..18.0f64),
    ) {
        let params = DoubleIntegratorParams::predator();
        let spec = params.tracking_spec(1, 3).unwrap();
        let mut mpc = Mpc::new(spec, Backend::Auto, &MpcSettings::default()).unwrap();
        let keep_outs: Vec<KeepOut> = std::iter::once(KeepOut {
            class: SEPARATION_CLASS,
            geometry: KeepOutGeometry::Point([neighbour.0, neighbour.1]),
        })
        .chain(obstacles.iter().map(|o| KeepOut { class: OBSTACLE_CLASS, geometry: KeepOutGeometry::Point([o.0, o.1]) }))
        .collect();
        let x0 = [px, py, speed * heading.cos(), speed * heading.sin()];
        let s = solve(&mut |i| mpc.solve(i).unwrap(), &x0, &[tx, ty], &keep_outs);
        prop_assert!(s.objective.is_finite());
        if s.status.has_plan() {
            assert_valid(&s, &params);
        }
    }
}

/// Over a fixed sample of 300 convex instances (inside the world with room to stop), the fast
/// path returns a plan on at least 95 % (measured: see docs/mpc.md), and `Auto` on all.
#[test]
fn fast_path_solves_most_convex_instances() {
    use rand::{Rng, SeedableRng};
    let params = DoubleIntegratorParams::predator();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut fast_ok, mut auto_ok, total) = (0, 0, 300);
    for i in 0..total {
        let shield = i % 2 == 0;
        let spec = if shield {
            params.shielding_spec(0, 0)
        } else {
            params.tracking_spec(0, 0)
        }
        .unwrap();
        let mut fast = FastMpc::new(spec.clone()).unwrap();
        let mut auto = Mpc::new(spec, Backend::Auto, &MpcSettings::default()).unwrap();
        let (r, a, v, h): (f64, f64, f64, f64) = (
            rng.random_range(0.0..16.0),
            rng.random_range(0.0..6.3),
            rng.random_range(0.0..1.4),
            rng.random_range(0.0..6.3),
        );
        let x0 = [r * a.cos(), r * a.sin(), v * h.cos(), v * h.sin()];
        let reference = if shield {
            [rng.random_range(-0.75..0.75), rng.random_range(-0.75..0.75)]
        } else {
            [rng.random_range(-14.0..14.0), rng.random_range(-14.0..14.0)]
        };
        fast_ok += usize::from(
            solve(&mut |i| fast.solve(i).unwrap(), &x0, &reference, &[])
                .status
                .has_plan(),
        );
        auto_ok += usize::from(
            solve(&mut |i| auto.solve(i).unwrap(), &x0, &reference, &[])
                .status
                .has_plan(),
        );
    }
    eprintln!("fast path solved {fast_ok} of {total} convex instances");
    assert_eq!(auto_ok, total);
    assert!(
        fast_ok * 100 >= total * 95,
        "fast path solved {fast_ok} of {total}"
    );
}

#[test]
fn fast_path_is_deterministic() {
    let spec = DoubleIntegratorParams::predator()
        .tracking_spec(1, 1)
        .unwrap();
    let keep_outs = [
        KeepOut {
            class: SEPARATION_CLASS,
            geometry: KeepOutGeometry::Point([1.0, 1.0]),
        },
        KeepOut {
            class: OBSTACLE_CLASS,
            geometry: KeepOutGeometry::Point([3.0, -0.5]),
        },
    ];
    let run = || {
        let mut fast = FastMpc::new(spec.clone()).unwrap();
        solve(
            &mut |i| fast.solve(i).unwrap(),
            &[0.0, 0.0, 0.5, 0.0],
            &[8.0, 0.0],
            &keep_outs,
        )
    };
    let (a, b) = (run(), run());
    assert!(a.status.has_plan());
    assert_eq!(a.inputs, b.inputs);
}

#[test]
fn power_one_penalties_are_not_for_the_fast_path_and_auto_uses_clarabel() {
    let params = DoubleIntegratorParams {
        q_power: 1.0,
        ..DoubleIntegratorParams::predator()
    };
    let spec = params.tracking_spec(0, 1).unwrap();
    let err = FastMpc::new(spec.clone()).unwrap_err().to_string();
    assert!(err.contains("power"), "{err}");
    let mut auto = Mpc::new(spec, Backend::Auto, &MpcSettings::default()).unwrap();
    let keep_outs = [KeepOut {
        class: OBSTACLE_CLASS,
        geometry: KeepOutGeometry::Point([3.0, 0.2]),
    }];
    let s = solve(
        &mut |i| auto.solve(i).unwrap(),
        &[0.0; 4],
        &[6.0, 0.0],
        &keep_outs,
    );
    assert!(s.status.has_plan());
    let (fast, clarabel, _) = auto.backend_stats();
    assert!(fast.is_none());
    assert_eq!(clarabel.map(|c| c.solves), Some(1));
}

#[test]
fn infeasible_start_is_handed_to_clarabel_and_falls_back() {
    let spec = DoubleIntegratorParams::predator()
        .tracking_spec(0, 0)
        .unwrap();
    let mut auto = Mpc::new(spec, Backend::Auto, &MpcSettings::default()).unwrap();
    // Far too fast for the speed limit: no plan exists.
    let s = solve(
        &mut |i| auto.solve(i).unwrap(),
        &[0.0, 0.0, 10.0, 0.0],
        &[5.0, 0.0],
        &[],
    );
    assert!(!s.status.has_plan());
    assert_eq!(s.input(0), &[-0.75, 0.0]);
    let (fast, clarabel, handed_over) = auto.backend_stats();
    assert_eq!(fast.map(|f| f.fallbacks), Some(1));
    assert_eq!(clarabel.map(|c| c.fallbacks), Some(1));
    assert_eq!(handed_over, 1);
}

#[test]
fn a_start_deep_in_a_keep_out_is_still_solved_to_stationarity() {
    // Shielding instance 435 of `mpc_solve --generate shield --count 500 --seed 2`: the
    // braking-free start lies deep in an obstacle keep-out, so the scaled cost gradient is
    // dominated by the penalty. With the dual tolerance on that scale alone the fast path
    // stopped at 0.2220 (26 % above clarabel's 0.1761), a point from which a local method
    // still descends.
    let params = DoubleIntegratorParams::predator();
    let spec = params.shielding_spec(1, 3).unwrap();
    let point = |class, p: [f64; 2]| KeepOut {
        class,
        geometry: KeepOutGeometry::Point(p),
    };
    let keep_outs = [
        point(SEPARATION_CLASS, [8.201339652143558, 6.501236580222838]),
        point(OBSTACLE_CLASS, [9.537379315677033, 7.943075228239201]),
        point(OBSTACLE_CLASS, [7.489994779481203, 10.82931679237094]),
        point(OBSTACLE_CLASS, [11.382774982461806, 7.485811334825313]),
    ];
    let x0 = [
        7.783081723141522,
        15.33710129500423,
        0.11150426257890055,
        -0.5761508862347817,
    ];
    let u_ref = [0.22319528404703426, -0.5555599985220984];
    let mut fast = FastMpc::new(spec.clone()).unwrap();
    let mut clarabel = ClarabelMpc::new(spec).unwrap();
    let f = solve(&mut |i| fast.solve(i).unwrap(), &x0, &u_ref, &keep_outs);
    let c = solve(&mut |i| clarabel.solve(i).unwrap(), &x0, &u_ref, &keep_outs);
    assert!(f.status.has_plan() && c.status.has_plan());
    assert_valid(&f, &params);
    assert_no_worse_than_clarabel(&f, &c);
}

#[test]
fn a_cold_start_with_speed_begins_from_the_braking_plan() {
    // Tracking instances 40 and 24 of `mpc_solve --generate tracking --count 500 --seed 1`:
    // agents moving towards keep-outs. Started from zero inputs (coasting) the fast path ended
    // 23 % above clarabel-SCP on 40 and hit its iteration limit on 24; started from the braking
    // plan, as every cold solve now is, it matches or beats clarabel on both.
    let params = DoubleIntegratorParams::predator();
    let point = |class, p: [f64; 2]| KeepOut {
        class,
        geometry: KeepOutGeometry::Point(p),
    };
    let instances = [
        (
            [
                8.769648974355025,
                13.453617925205975,
                0.08590701019435043,
                0.6700916609841813,
            ],
            [10.623108350366326, 13.329195912271246],
            [
                point(SEPARATION_CLASS, [7.368618920000802, 13.542078999350883]),
                point(OBSTACLE_CLASS, [11.897781631417606, 14.637640714783586]),
                point(OBSTACLE_CLASS, [12.518120513654964, 14.186922981687356]),
                point(OBSTACLE_CLASS, [7.905706459007231, 15.851215732784581]),
            ],
        ),
        (
            [
                -15.165717775826021,
                8.87088743162613,
                1.1742195563508988,
                -0.56514478046513,
            ],
            [9.961050972984177, -15.687569215626793],
            [
                point(SEPARATION_CLASS, [-8.63026307024576, 4.645354009513372]),
                point(OBSTACLE_CLASS, [-10.774605728671292, 4.199760272148294]),
                point(OBSTACLE_CLASS, [-12.695036026603201, 4.713274772592687]),
                point(OBSTACLE_CLASS, [-8.447244616901019, 2.5063695074264234]),
            ],
        ),
    ];
    for (x0, target, keep_outs) in &instances {
        let spec = params.tracking_spec(1, 3).expect("paper tracking spec");
        let mut fast = FastMpc::new(spec.clone()).expect("fast path for the paper spec");
        let mut clarabel = ClarabelMpc::new(spec).expect("clarabel for the paper spec");
        let f = solve(
            &mut |i| fast.solve(i).expect("valid input"),
            x0,
            target,
            keep_outs,
        );
        let c = solve(
            &mut |i| clarabel.solve(i).expect("valid input"),
            x0,
            target,
            keep_outs,
        );
        assert!(f.status.has_plan(), "fast path: {:?}", f.status);
        assert!(c.status.has_plan());
        assert_valid(&f, &params);
        assert_no_worse_than_clarabel(&f, &c);
    }
}

/// Calls `check` with the parameters, the preset spec and the cold input of each of `count`
/// random problems of `kind` (`problem_file::random_problems`, `seed`).
fn for_random_problems(
    kind: hrl_mpc::problem_file::ProblemKind,
    count: usize,
    seed: u64,
    check: impl FnMut(&DoubleIntegratorParams, hrl_mpc::CheckedSpec, &MpcInput<'_>),
) {
    for_problems(
        &hrl_mpc::problem_file::random_problems(kind, count, seed),
        check,
    );
}

/// `check` on each problem of `file`, cold.
fn for_problems(
    file: &hrl_mpc::problem_file::ProblemFile,
    mut check: impl FnMut(&DoubleIntegratorParams, hrl_mpc::CheckedSpec, &MpcInput<'_>),
) {
    for p in &file.problems {
        let params = p.params();
        let spec = p.spec().expect("a preset spec");
        let reference = p.reference().expect("a generated problem's reference");
        let keep_outs = p.keep_outs();
        let input = MpcInput {
            initial_state: &p.x0,
            reference: &reference,
            keep_outs: &keep_outs,
            warm_start: WarmStart::Cold,
        };
        check(&params, spec, &input);
    }
}

/// The sidesteps' plan `wide` has a plan, valid, and is not worse than one start's `one`.
fn assert_no_worse(
    what: &str,
    one: &MpcSolution,
    wide: &MpcSolution,
    params: &DoubleIntegratorParams,
) {
    assert!(wide.status.has_plan(), "{what}: {:?}", wide.status);
    assert_valid(wide, params);
    assert!(
        wide.objective <= one.objective * (1.0 + 1e-12),
        "{what}: sidesteps {} worse than one start {}",
        wide.objective,
        one.objective
    );
}

/// `Starts::Sidesteps` keeps the best of its starts: never worse than one start, better on some
/// of the random problems where one start ends in another homotopy class, valid and
/// deterministic.
#[test]
fn sidestep_starts_keep_the_best_plan() {
    use hrl_mpc::Starts;
    use hrl_mpc::problem_file::ProblemKind;
    for (kind, seed) in [(ProblemKind::Tracking, 1), (ProblemKind::Shield, 2)] {
        let mut better = 0;
        for_random_problems(kind, 80, seed, |params, spec, input| {
            let (mut one, mut wide) = (
                FastMpc::new(spec.clone()).unwrap(),
                FastMpc::with_settings(spec, FastSettings::with_starts(Starts::Sidesteps)).unwrap(),
            );
            let a = one.solve(input).unwrap();
            let b = wide.solve(input).unwrap();
            assert_no_worse(&format!("{kind:?} seed {seed}"), &a, &b, params);
            if b.objective < a.objective * (1.0 - 1e-3) {
                better += 1;
            }
            wide.reset();
            let again = wide.solve(input).unwrap();
            assert_eq!(again.inputs, b.inputs, "not deterministic");
            assert!(b.solver_iterations >= a.solver_iterations);
        });
        assert!(
            better >= 1,
            "{kind:?}: the sidesteps never found a better plan"
        );
    }
}

/// How many of `keep_outs` (points, the preset classes) the plan presses: a stage `k = 1..N`
/// strictly inside the class's margin.
fn pressed_keep_outs(
    plan: &MpcSolution,
    keep_outs: &[KeepOut],
    params: &DoubleIntegratorParams,
) -> usize {
    keep_outs
        .iter()
        .filter(|ko| {
            let margin = match ko.class {
                OBSTACLE_CLASS => params.r_obs,
                SEPARATION_CLASS => params.d_safe,
                other => panic!("keep-out class {other}"),
            };
            let KeepOutGeometry::Point(o) = ko.geometry else {
                panic!("the generated keep-outs are points");
            };
            (1..=plan.horizon).any(|k| {
                let x = plan.state(k);
                (x[0] - o[0]).hypot(x[1] - o[1]) < margin
            })
        })
        .count()
}

/// `Starts::Sidesteps` runs the extra starts by the keep-outs the first plan (one start's)
/// presses: none where it presses none (the plan is one start's, to the bit), only the sidestep
/// farther from the plan where it presses one (it crosses to the keep-out's other side, and
/// improves some plans there), both where it presses more; every plan valid and no worse than
/// one start's. Each case occurs on these sets.
#[test]
fn sidesteps_run_by_the_keep_outs_the_first_plan_presses() {
    use hrl_mpc::problem_file::{ProblemKind, near_contact_problems, random_problems};
    use hrl_mpc::{MpcSolver, Starts};
    let files = [
        random_problems(ProblemKind::Tracking, 60, 3),
        random_problems(ProblemKind::Shield, 60, 4),
        near_contact_problems(ProblemKind::Tracking, 60, 5),
    ];
    // Solves by the number of keep-outs pressed (0, 1, more), the certified left out.
    let mut cases = [0; 3];
    // Solves pressing one keep-out whose plan the farther sidestep improved by more than 1e-3.
    let mut crossed = 0;
    for (file_index, file) in files.iter().enumerate() {
        let mut index = 0;
        for_problems(file, |params, spec, input| {
            let what = format!("file {file_index} problem {index}");
            index += 1;
            let mut one = FastMpc::new(spec.clone()).unwrap();
            let mut wide =
                FastMpc::with_settings(spec, FastSettings::with_starts(Starts::Sidesteps)).unwrap();
            let a = one.solve(input).unwrap();
            let b = wide.solve(input).unwrap();
            let stats = wide.stats();
            if !a.status.has_plan() || stats.certified == 1 {
                assert_eq!((stats.unpressed, stats.one_sidestep), (0, 0), "{what}");
                return;
            }
            assert_no_worse(&what, &a, &b, params);
            let pressed = pressed_keep_outs(&a, input.keep_outs, params);
            cases[pressed.min(2)] += 1;
            match pressed {
                0 => {
                    assert_eq!((stats.unpressed, stats.one_sidestep), (1, 0), "{what}");
                    assert_eq!(b.inputs, a.inputs, "{what}");
                    assert_eq!(b.solver_iterations, a.solver_iterations, "{what}");
                }
                1 => {
                    assert_eq!((stats.unpressed, stats.one_sidestep), (0, 1), "{what}");
                    crossed += usize::from(b.objective < a.objective * (1.0 - 1e-3));
                }
                _ => assert_eq!((stats.unpressed, stats.one_sidestep), (0, 0), "{what}"),
            }
        });
    }
    // Measured: [4, 71, 77], and 3 improved (none with the nearer sidestep instead).
    assert!(
        cases.iter().all(|&c| c >= 3),
        "solves pressing no, one and more keep-outs: {cases:?}"
    );
    assert!(
        crossed >= 2,
        "the farther sidestep improved {crossed} plans pressing one keep-out"
    );
}

/// Near contact (an agent driving fast at an obstacle), `Starts::Sidesteps` abandons extra
/// starts that cannot beat the best plan so far and runs the reverse start where a sidestep
/// converged elsewhere or failed; its plans are valid and never worse than one start's. On
/// problem 60 of the near-contact tracking set of seed 1 (in docs/mpc.md) one sidestep fails
/// and the other ends at one start's plan (286.2e6, deep in the keep-out); only the reverse
/// start, steering the velocity away from the target, reaches the best known (206.9e6).
#[test]
fn sidesteps_abandon_hopeless_starts_and_reverse_near_contact() {
    use hrl_mpc::problem_file::{ProblemKind, near_contact_problems};
    use hrl_mpc::{MpcSolver, Starts};
    let file = near_contact_problems(ProblemKind::Tracking, 61, 1);
    let (mut abandoned, mut reverse_starts, mut index) = (0, 0, 0);
    for_problems(&file, |params, spec, input| {
        let mut one = FastMpc::new(spec.clone()).unwrap();
        let mut wide =
            FastMpc::with_settings(spec, FastSettings::with_starts(Starts::Sidesteps)).unwrap();
        let a = one.solve(input).unwrap();
        let b = wide.solve(input).unwrap();
        if a.status.has_plan() {
            assert_no_worse(&format!("problem {index}"), &a, &b, params);
        }
        if index == 60 {
            assert_eq!(wide.stats().reverse_starts, 1, "problem 60");
            assert!(
                b.objective < 0.8 * a.objective,
                "problem 60: sidesteps {} against one start {}",
                b.objective,
                a.objective
            );
        }
        abandoned += wide.stats().abandoned;
        reverse_starts += wide.stats().reverse_starts;
        index += 1;
    });
    assert_eq!(index, 61);
    assert!(abandoned >= 1, "no extra start was abandoned");
    assert!(
        (1..=30).contains(&reverse_starts),
        "{reverse_starts} reverse starts in 61 solves (it should run where a sidestep left the \
         best plan, not always)"
    );
}

/// The fast path's optimality gap is a true bound: no plan found by any start is below a
/// plan's objective minus its gap. It is ~0 on convex instances, small on some random ones
/// (which the sidesteps then skip, with the same plans as running them all) and large where the
/// keep-outs bend the plan.
#[test]
fn optimality_gap_bounds_every_other_start() {
    use hrl_mpc::Starts;
    use hrl_mpc::problem_file::ProblemKind;
    for (kind, seed) in [(ProblemKind::Tracking, 3), (ProblemKind::Shield, 4)] {
        let (mut certified, mut loose, mut improved) = (0, 0, 0);
        for_random_problems(kind, 80, seed, |_, spec, input| {
            let with = |certified_gap| {
                let settings = FastSettings {
                    certified_gap,
                    ..FastSettings::with_starts(Starts::Sidesteps)
                };
                FastMpc::with_settings(spec.clone(), settings).unwrap()
            };
            let mut one = FastMpc::new(spec.clone()).unwrap();
            let mut all = with(0.0);
            let mut skipping = with(1e-4);
            let a = one.solve(input).unwrap();
            let b = all.solve(input).unwrap();
            let c = skipping.solve(input).unwrap();
            assert!(a.status.has_plan() && b.status.has_plan(), "{kind:?}");
            let gap = a.optimality_gap.expect("a plan has a gap bound");
            assert!(gap >= 0.0 && !gap.is_nan());
            assert!(
                a.objective - gap <= b.objective + 1e-9 * b.objective.abs(),
                "{kind:?}: one start {} with gap {gap} but the sidesteps found {}",
                a.objective,
                b.objective
            );
            if b.objective < a.objective * (1.0 - 1e-3) {
                improved += 1;
            }
            if gap <= 1e-4 * a.objective.abs() {
                certified += 1;
                assert_eq!(
                    c.solver_iterations, a.solver_iterations,
                    "{kind:?}: not skipped"
                );
            } else if gap > 1e-2 * a.objective.abs() {
                loose += 1;
            }
            // Skipping where certified keeps every plan (measured on 4,000 problems).
            assert_eq!(c.inputs, b.inputs, "{kind:?}: skipping changed the plan");
            assert!(c.solver_iterations <= b.solver_iterations);
            assert_eq!(
                skipping.stats().certified,
                u64::from(gap <= 1e-4 * a.objective.abs())
            );
        });
        assert!(
            certified >= 3 && loose >= 10 && improved >= 1,
            "{kind:?}: certified {certified}, loose {loose}, improved {improved}"
        );
    }
    // Convex instances: the bound is what the interior-point solution leaves, the duality gap
    // and the price of the state bounds' back-off (multiplier × 1e-4): within the 1e-5 of the
    // differential test against clarabel.
    let params = DoubleIntegratorParams::predator();
    for spec in [params.tracking_spec(0, 0), params.shielding_spec(0, 0)] {
        let mut fast = FastMpc::new(spec.unwrap()).unwrap();
        let s = solve(
            &mut |i| fast.solve(i).unwrap(),
            &[3.0, -2.0, 0.5, 0.2],
            &[0.3, -0.4],
            &[],
        );
        let gap = s.optimality_gap.unwrap();
        assert!(
            gap <= 1e-5 * s.objective.abs().max(1.0),
            "gap {gap} of {}",
            s.objective
        );
    }
}

/// An agent at the world's edge moving out: braking still crosses the edge, so no start
/// candidate is strictly feasible, but the problem has an interior (a hard turn inwards). The
/// fast path restores a start there and solves it, as well as clarabel-SCP: inside the state
/// bounds' back-off, inside the true bounds only (clarabel's own plan sits on the backed-off
/// one), and from a start outside the world. Where there is no interior at all (too fast to
/// turn), it still falls back, counted, with the braking plan.
#[test]
fn a_start_across_the_world_edge_is_restored_to_the_interior() {
    use hrl_mpc::{MpcStatus, SolveFailure, SubproblemStatus};
    let params = DoubleIntegratorParams::predator();
    let points = |neighbour: [f64; 2], obstacles: [[f64; 2]; 3]| -> Vec<KeepOut> {
        std::iter::once((SEPARATION_CLASS, neighbour))
            .chain(obstacles.map(|o| (OBSTACLE_CLASS, o)))
            .map(|(class, o)| KeepOut {
                class,
                geometry: KeepOutGeometry::Point(o),
            })
            .collect()
    };
    let cases = [
        // 19.46 from the centre of the world (radius 20), at the speed limit, heading out.
        (
            params.shielding_spec(1, 3).unwrap(),
            [
                -16.774924556356222,
                -9.858879211954823,
                0.048419688982538456,
                -1.4991155568848236,
            ],
            [-0.41687040024607136, 0.2636825559245548],
            points(
                [-16.929554269393623, -6.519931421578566],
                [
                    [-13.91780852267566, -6.1388866713813695],
                    [-13.869104496015527, -5.717435311295846],
                    [-14.655054167403396, -7.382687005938715],
                ],
            ),
        ),
        // 19.90 out, heading out: only a full turn at the first input keeps p_1 inside.
        (
            params.shielding_spec(1, 3).unwrap(),
            [
                11.11960441057225,
                -16.502866424790874,
                0.10901873184498156,
                -0.498738566887449,
            ],
            [0.5738408638310917, -0.35984784416804777],
            points(
                [17.64133415172274, -16.069300118885884],
                [
                    [14.72155960915601, -14.301414967414251],
                    [14.022907264567978, -10.798494246074561],
                    [13.057735895948168, -12.669231866891229],
                ],
            ),
        ),
        // At rest 20.19 from the centre, outside the world: back in at the first step.
        (
            params.tracking_spec(1, 3).unwrap(),
            [10.442720593436052, 17.278332076792584, 0.0, 0.0],
            [10.623108350366326, 13.329195912271246],
            points(
                [7.368618920000802, 13.542078999350883],
                [
                    [11.897781631417606, 14.637640714783586],
                    [12.518120513654964, 14.186922981687356],
                    [7.905706459007231, 15.851215732784581],
                ],
            ),
        ),
    ];
    for (spec, x0, reference, keep_outs) in &cases {
        let mut fast = FastMpc::new(spec.clone()).unwrap();
        let mut clarabel = ClarabelMpc::new(spec.clone()).unwrap();
        let a = solve(&mut |i| fast.solve(i).unwrap(), x0, reference, keep_outs);
        let b = solve(
            &mut |i| clarabel.solve(i).unwrap(),
            x0,
            reference,
            keep_outs,
        );
        assert_eq!(a.status, MpcStatus::Solved, "{x0:?}: {:?}", a.status);
        assert_eq!(fast.stats().restored, 1, "{x0:?}");
        assert_valid(&a, &params);
        assert!(b.status.has_plan(), "{x0:?}");
        assert_no_worse_than_clarabel(&a, &b);
    }
    // Too fast to turn: p_1 is beyond the edge whatever the input.
    let (spec, _, reference, keep_outs) = &cases[0];
    let mut fast = FastMpc::new(spec.clone()).unwrap();
    let out = solve(
        &mut |i| fast.solve(i).unwrap(),
        &[19.9, 0.0, 1.5, 0.0],
        reference,
        keep_outs,
    );
    assert_eq!(
        out.status,
        MpcStatus::Fallback(SolveFailure::Subproblem(SubproblemStatus::PrimalInfeasible))
    );
    assert_eq!((fast.stats().restored, fast.stats().fallbacks), (0, 1));
    assert!(out.objective.is_finite() && out.optimality_gap.is_none());
}

/// A negative or non-finite `certified_gap` is refused before any solve.
#[test]
fn certified_gap_is_validated() {
    use hrl_mpc::MpcError;
    let spec = DoubleIntegratorParams::predator()
        .tracking_spec(1, 3)
        .unwrap();
    for bad in [-1e-4, f64::NAN, f64::INFINITY] {
        let settings = FastSettings {
            certified_gap: bad,
            ..FastSettings::default()
        };
        match FastMpc::with_settings(spec.clone(), settings) {
            Err(MpcError::InvalidParameter { name, .. }) => assert_eq!(name, "certified_gap"),
            other => panic!("{bad}: expected InvalidParameter, got {other:?}"),
        }
    }
}

/// A spec the sidesteps do not fit is refused with the reason, not silently run with one start.
#[test]
fn sidestep_starts_need_a_braking_velocity() {
    use hrl_mpc::{Fallback, MpcSpec, Starts};
    let spec = DoubleIntegratorParams::predator()
        .tracking_spec(1, 3)
        .unwrap()
        .into_spec();
    let spec = MpcSpec {
        fallback: Fallback::ZeroInput,
        ..spec
    };
    let settings = FastSettings::with_starts(Starts::Sidesteps);
    let err = FastMpc::with_settings(spec.check().unwrap(), settings)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sidesteps") && err.contains("Brake"),
        "unexpected message: {err}"
    );
}

/// The fast path's general loops (hard constraints that are not all planar balls, dynamics
/// without the double integrator's sparsity) against clarabel on convex instances: the
/// specialised loops chosen for the paper's shapes must not be chosen here, or not wrongly.
#[test]
fn fast_path_matches_clarabel_beyond_the_paper_shapes() {
    use hrl_mpc::{Fallback, HardConstraint, LinearDynamics, MpcSpec, Objective};
    use nalgebra::DMatrix;
    let params = DoubleIntegratorParams::predator();
    // The double integrator with boxes instead of norm balls (its sparsity, no planar balls).
    let mut boxed = params.tracking_spec(0, 0).unwrap().into_spec();
    boxed.hard = vec![
        HardConstraint::InputBox {
            lower: vec![-0.8, -0.5],
            upper: vec![0.6, 0.9],
        },
        HardConstraint::StateBox {
            lower: vec![-30.0, -30.0, -1.2, -1.0],
            upper: vec![30.0, 30.0, 1.1, 1.3],
        },
    ];
    // A damped planar system with the paper's constraints (planar balls, other dynamics).
    let mut damped = params.tracking_spec(0, 0).unwrap().into_spec();
    let (a, b) = (
        damped.dynamics.state_matrix().clone(),
        damped.dynamics.input_matrix().clone(),
    );
    let mut a_damped = a.clone();
    a_damped[(2, 2)] = 0.9;
    a_damped[(3, 3)] = 0.9;
    a_damped[(0, 1)] = 0.01;
    damped.dynamics = LinearDynamics::new(a_damped, b).unwrap();
    // Three states, one input: neither.
    let three = MpcSpec {
        dynamics: LinearDynamics::new(
            DMatrix::from_row_slice(3, 3, &[1.0, 0.1, 0.0, 0.0, 1.0, 0.1, 0.0, -0.05, 0.95]),
            DMatrix::from_row_slice(3, 1, &[0.0, 0.005, 0.1]),
        )
        .unwrap(),
        horizon: 6,
        objective: Objective::Tracking {
            output: DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
            output_weight: DMatrix::from_diagonal_element(2, 2, 10.0),
            input_weight: DMatrix::from_element(1, 1, 0.2),
            terminal_weight: None,
        },
        hard: vec![
            HardConstraint::InputBox {
                lower: vec![-1.0],
                upper: vec![1.0],
            },
            HardConstraint::StateNorm {
                indices: vec![1, 2],
                center: vec![0.0, 0.0],
                radius: 2.0,
            },
        ],
        position: [0, 1],
        keep_outs: Vec::new(),
        fallback: Fallback::ZeroInput,
    };
    // Each case with the size of its first input that sits on a bound (box corner, norm ball).
    type Size = fn(&[f64]) -> f64;
    type Case = (&'static str, MpcSpec, Vec<f64>, Vec<f64>, Size, f64);
    let (first, norm): (Size, Size) = (|u| u[0], |u| u[0].hypot(u[1]));
    let cases: [Case; 3] = [
        (
            "boxed",
            boxed,
            vec![2.0, -1.0, 0.5, 0.2],
            vec![12.0, 6.0],
            first,
            0.6,
        ),
        (
            "damped",
            damped,
            vec![-3.0, 4.0, 0.3, -0.6],
            vec![9.0, -7.0],
            norm,
            params.u_max,
        ),
        (
            "three states",
            three,
            vec![0.5, 0.2, -0.3],
            vec![3.0, 0.4],
            first,
            1.0,
        ),
    ];
    for (name, spec, x0, reference, first_input, bound) in cases {
        let spec = spec.check().unwrap();
        let mut fast = FastMpc::new(spec.clone()).unwrap();
        let mut clarabel = ClarabelMpc::new(spec).unwrap();
        let input = MpcInput {
            initial_state: &x0,
            reference: &reference,
            keep_outs: &[],
            warm_start: WarmStart::Cold,
        };
        let (a, b) = (fast.solve(&input).unwrap(), clarabel.solve(&input).unwrap());
        assert!(
            a.status.has_plan() && b.status.has_plan(),
            "{name}: {:?} / {:?}",
            a.status,
            b.status
        );
        assert!(
            relative(a.objective, b.objective) < 1e-5,
            "{name}: fast {} vs clarabel {}",
            a.objective,
            b.objective
        );
        // The first input is on its bound, so the instance tests the constraint loops.
        assert!(
            (first_input(&a.inputs) - bound).abs() < 1e-3,
            "{name}: {:?}",
            a.inputs
        );
    }
}

/// `Starts::Sidesteps` merges an extra start with the best plan, near the extra start's central
/// path from the second barrier decrease on, where the cost descends along the straight line
/// between them: on cold problems of both kinds this ends many extra starts earlier (the
/// sidesteps' iterations fall from 1.91 to 1.76 times one start's on 60 tracking problems),
/// every plan still valid and no worse than one start's. On problems 336, 337 and 474 of the cold
/// tracking set of seed 1 (docs/mpc.md) a sidestep ends 0.2–0.8 % below the first plan,
/// which the same test at the first barrier decrease would have merged away.
#[test]
fn sidesteps_merge_where_the_cost_descends_along_the_line_to_the_best_plan() {
    use hrl_mpc::problem_file::{ProblemKind, random_problems};
    use hrl_mpc::{MpcSolver, Starts};
    let sidesteps =
        |spec| FastMpc::with_settings(spec, FastSettings::with_starts(Starts::Sidesteps)).unwrap();
    for (kind, seed) in [(ProblemKind::Tracking, 1), (ProblemKind::Shield, 2)] {
        let (mut one_iterations, mut wide_iterations, mut line_merges, mut index) = (0, 0, 0, 0);
        for_random_problems(kind, 60, seed, |params, spec, input| {
            let mut one = FastMpc::new(spec.clone()).unwrap();
            let mut wide = sidesteps(spec);
            let a = one.solve(input).unwrap();
            let b = wide.solve(input).unwrap();
            assert_no_worse(&format!("{kind:?} problem {index}"), &a, &b, params);
            one_iterations += a.solver_iterations;
            wide_iterations += b.solver_iterations;
            line_merges += wide.stats().line_merges;
            index += 1;
        });
        let ratio = f64::from(wide_iterations) / f64::from(one_iterations);
        // Measured: 35 and 55 line merges, 1.76 and 1.55 (tracking without them: 1.91).
        let most = if kind == ProblemKind::Tracking {
            1.85
        } else {
            1.65
        };
        assert!(
            line_merges >= 20 && ratio <= most,
            "{kind:?}: {line_merges} line merges in 60 solves, the sidesteps' iterations {ratio:.3} \
             of one start's (at most {most})"
        );
    }
    let file = random_problems(ProblemKind::Tracking, 475, 1);
    let problems = hrl_mpc::problem_file::ProblemFile {
        problems: [336, 337, 474].map(|i| file.problems[i].clone()).to_vec(),
        sequence: false,
    };
    let mut index = 0;
    for_problems(&problems, |params, spec, input| {
        let mut one = FastMpc::new(spec.clone()).unwrap();
        let a = one.solve(input).unwrap();
        let b = sidesteps(spec).solve(input).unwrap();
        assert_no_worse(&format!("problem {index}"), &a, &b, params);
        assert!(
            b.objective < a.objective * (1.0 - 1e-3),
            "problem {index}: sidesteps {} against one start {}",
            b.objective,
            a.objective
        );
        index += 1;
    });
    assert_eq!(index, 3);
}
