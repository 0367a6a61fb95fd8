//! Invariants of the predator–prey benchmark.

use hrl_core::{
    AgentState, CollisionWith, Command, Environment, Episodic, Event, HybridAction, MultiAgentEnv,
    RandomPolicy, Vec2, conformance::check_environment,
};
use hrl_envs::predator_prey::{
    Layout, PredatorPrey, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings, ScriptedPincer,
    evaluate, run_episode,
};

fn env(layout: Layout) -> PredatorPrey {
    PredatorPrey::new(PredatorPreyConfig::layout(layout)).expect("the paper configuration is valid")
}

#[test]
fn every_layout_passes_the_environment_conformance_check() {
    for layout in [Layout::One, Layout::Two, Layout::Three] {
        check_environment(|| env(layout), 80).unwrap();
    }
    // With the prey's velocities in the observation too.
    let config = PredatorPreyConfig {
        observe_prey_velocity: true,
        ..PredatorPreyConfig::layout(Layout::Two)
    };
    check_environment(|| PredatorPrey::new(config.clone()).unwrap(), 80).unwrap();
}

#[test]
fn spawns_respect_the_separations() {
    for layout in [Layout::One, Layout::Two] {
        let mut e = env(layout);
        let c = e.config().clone();
        for seed in 0..200 {
            e.reset(seed);
            let agents: Vec<(bool, Vec2)> = e
                .predators()
                .iter()
                .map(|a| (true, a.position))
                .chain(e.prey().iter().map(|a| (false, a.position)))
                .collect();
            for (i, (pi, a)) in agents.iter().enumerate() {
                assert!(a.norm() <= c.agent_spawn_radius + 1e-9);
                for o in e.obstacles() {
                    // Separations may be relaxed by 10 % steps when crowded; never below 50 %.
                    assert!(
                        (a - o).norm() - c.obstacle_radius >= 0.5 * c.agent_obstacle_clearance,
                        "seed {seed}"
                    );
                }
                for (pj, b) in agents.iter().skip(i + 1) {
                    let need = if pi != pj {
                        c.predator_prey_separation
                    } else {
                        c.agent_separation
                    };
                    assert!((a - b).norm() >= 0.5 * need, "seed {seed}: {a} {b}");
                }
            }
            assert_eq!(e.obstacles().len(), c.obstacle_count());
            for (k, o) in e.obstacles().iter().enumerate() {
                for q in &e.obstacles()[k + 1..] {
                    assert!((o - q).norm() >= 0.5 * c.obstacle_separation);
                }
            }
            assert!(e.caught().iter().all(|c| !c), "no prey starts caught");
        }
    }
}

#[test]
fn long_random_rollouts_keep_agents_in_the_world_and_within_speed_bounds() {
    for scheme in [Scheme::EndToEnd, Scheme::Shielding, Scheme::Roi] {
        let config = PredatorPreyConfig::layout(Layout::Two);
        let mut env = SchemeEnv::new(scheme, config.clone(), SchemeSettings::default()).unwrap();
        let mut policy = RandomPolicy;
        for seed in 0..3 {
            run_episode(&mut env, &mut policy, seed, |env, _| {
                let e = env.env();
                for p in e.predators() {
                    assert!(p.position.norm() <= config.world_radius + 1e-9);
                    assert!(p.velocity.norm() <= config.predator_max_speed + 1e-9);
                    for o in e.obstacles() {
                        assert!(
                            (p.position - o).norm()
                                >= config.obstacle_radius + config.body_radius - 1e-9
                        );
                    }
                }
                for p in e.prey() {
                    assert!(p.position.norm() <= config.world_radius + 1e-9);
                    assert!(p.velocity.norm() <= config.prey_max_speed + 1e-9);
                }
            })
            .unwrap();
        }
    }
}

#[test]
fn capture_and_termination_rules() {
    let mut e = env(Layout::One);
    e.reset(1);
    // Drive predator 0 straight at prey 0 each step (pure pursuit with full acceleration); the
    // episode must report captures as events, caught prey must stay caught and frozen.
    let mut caught_at: Vec<Option<(usize, Vec2)>> = vec![None; 3];
    let mut done = false;
    for t in 0..400 {
        let target = e
            .prey()
            .iter()
            .zip(e.caught())
            .find(|(_, c)| !**c)
            .map(|(p, _)| p.position);
        let controls: Vec<Vec2> = e
            .predators()
            .iter()
            .map(|p| target.map_or(Vec2::zeros(), |q| (q - p.position).normalize() * 0.75))
            .collect();
        let commands = vec![Command::Acceleration(Vec2::zeros()); 2];
        let out = e.step(&controls, &commands);
        assert_eq!(out.rewards, vec![-0.1, -0.1]);
        for ev in &out.events {
            if let Event::Capture {
                agent_idx,
                target_idx,
            } = ev
            {
                let d =
                    (e.predators()[*agent_idx].position - e.prey()[*target_idx].position).norm();
                assert!(d <= 2.0 + 1e-9, "capture at distance {d}");
                assert!(caught_at[*target_idx].is_none(), "caught twice");
                caught_at[*target_idx] = Some((t, e.prey()[*target_idx].position));
            }
        }
        for (k, c) in caught_at.iter().enumerate() {
            if let Some((_, p)) = c {
                assert!(e.caught()[k]);
                assert_eq!(
                    e.prey()[k].position,
                    *p,
                    "caught prey stay where they were caught"
                );
            }
        }
        if out.done() {
            assert_eq!(out.terminated, e.caught().iter().all(|c| *c));
            assert_eq!(out.truncated, !out.terminated);
            assert!(out.truncated == (t + 1 == 400));
            done = true;
            break;
        }
    }
    assert!(done, "an episode ends within T steps");
}

#[test]
fn layout_three_collision_ends_the_episode_with_the_worst_return() {
    let mut e = env(Layout::Three);
    e.reset(5);
    let obstacle = e.obstacles()[0];
    let mut total = 0.0;
    let mut ended = false;
    for _ in 0..400 {
        // Both predators drive into obstacle 0.
        let controls: Vec<Vec2> = e
            .predators()
            .iter()
            .map(|p| (obstacle - p.position).normalize() * 0.75)
            .collect();
        let out = e.step(&controls, &[Command::Acceleration(Vec2::zeros()); 2]);
        total += out.rewards[0];
        if out.done() {
            assert!(out.terminated && !out.truncated);
            assert!(out.events.iter().any(|ev| matches!(
                ev,
                Event::Collision {
                    with: CollisionWith::Obstacle(_) | CollisionWith::Agent(_),
                    ..
                }
            )));
            ended = true;
            break;
        }
    }
    assert!(ended);
    assert!(
        (total - (-40.0)).abs() < 1e-9,
        "return {total}, expected the worst, -40"
    );
    // Layout 2: the same collision is an event, not the end.
    let mut e2 = env(Layout::Two);
    e2.reset(5);
    let obstacle = e2.obstacles()[0];
    let mut collisions = 0;
    for _ in 0..60 {
        let controls: Vec<Vec2> = e2
            .predators()
            .iter()
            .map(|p| (obstacle - p.position).normalize() * 0.75)
            .collect();
        let out = e2.step(&controls, &[Command::Acceleration(Vec2::zeros()); 2]);
        collisions += out
            .events
            .iter()
            .filter(|ev| {
                matches!(
                    ev,
                    Event::Collision {
                        with: CollisionWith::Obstacle(_),
                        ..
                    }
                )
            })
            .count();
        assert!(!out.terminated || e2.caught().iter().all(|c| *c));
    }
    assert!(collisions > 0);
}

#[test]
fn observations_have_the_documented_length_and_ranges() {
    for (layout, len, state_len) in [
        (Layout::One, 33, 24),
        (Layout::Two, 42, 30),
        (Layout::Three, 42, 30),
    ] {
        let mut env = SchemeEnv::new(
            Scheme::Roi,
            PredatorPreyConfig::layout(layout),
            SchemeSettings::default(),
        )
        .unwrap();
        assert_eq!(env.observation_len(), len);
        assert_eq!(env.global_state_len(), state_len);
        let mut obs = vec![0.0; len];
        let mut state = vec![0.0; state_len];
        let mut policy = RandomPolicy;
        let config = env.env().config().clone();
        run_episode(&mut env, &mut policy, 3, |env, _| {
            for i in 0..2 {
                env.observe(i, &mut obs);
                for (j, v) in obs.iter().enumerate() {
                    assert!(
                        v.is_finite() && (-1.0..=1.0 + 1e-6).contains(v),
                        "obs[{j}] = {v}"
                    );
                }
            }
            env.global_state(&mut state);
            assert!(state.iter().all(|v| v.is_finite() && v.abs() <= 1.0 + 1e-6));
        })
        .unwrap();
        assert_eq!(config.layout, layout);
    }
}

#[test]
fn same_seed_gives_the_same_episode() {
    let config = PredatorPreyConfig::layout(Layout::Two);
    let record = |seed| {
        let mut env =
            SchemeEnv::new(Scheme::Roi, config.clone(), SchemeSettings::default()).unwrap();
        let mut policy = ScriptedPincer::new(&config);
        let mut frames = Vec::new();
        run_episode(&mut env, &mut policy, seed, |env, actions| {
            frames.push(env.frame(actions))
        })
        .unwrap();
        frames
    };
    assert_eq!(record(11), record(11));
    assert_ne!(record(11), record(12));
}

#[test]
fn evaluation_is_deterministic_and_independent_of_threads() {
    let config = PredatorPreyConfig::layout(Layout::One);
    let run = || {
        evaluate(
            || SchemeEnv::new(Scheme::EndToEnd, config.clone(), SchemeSettings::default()),
            || RandomPolicy,
            6,
            100,
        )
        .unwrap()
    };
    let (a, ea) = run();
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (b, eb) = single.install(run);
    assert_eq!(a, b);
    assert_eq!(ea, eb);
    assert_eq!(a.episodes, 6);
}

#[test]
fn a_bad_configuration_or_action_is_a_clear_error() {
    let bad = PredatorPreyConfig {
        world_radius: -1.0,
        ..PredatorPreyConfig::default()
    };
    let err = PredatorPrey::new(bad).unwrap_err().to_string();
    assert!(err.contains("world_radius"), "{err}");
    let err = serde_json::from_str::<PredatorPreyConfig>(r#"{"layout": 4}"#)
        .unwrap_err()
        .to_string();
    assert!(err.contains("layout 4"), "{err}");
    let mut env = SchemeEnv::new(
        Scheme::Roi,
        PredatorPreyConfig::default(),
        SchemeSettings::default(),
    )
    .unwrap();
    env.reset(0);
    let err = env
        .step(&[
            HybridAction::new(7, [0.5, 0.5]),
            HybridAction::new(0, [0.5, 0.5]),
        ])
        .unwrap_err();
    assert!(err.to_string().contains("index 7"), "{err}");
    let _ = AgentState::default();
}

#[test]
fn the_scripted_pincer_captures_everything_in_most_layout_one_episodes() {
    let config = PredatorPreyConfig::layout(Layout::One);
    let (metrics, _) = evaluate(
        || SchemeEnv::new(Scheme::Roi, config.clone(), SchemeSettings::default()),
        || ScriptedPincer::new(&config),
        16,
        0,
    )
    .unwrap();
    // Measured over 1,000 episodes: see docs/predator_prey.md.
    assert!(metrics.full_capture_rate > 0.75, "{metrics:?}");
    let (random, _) = evaluate(
        || SchemeEnv::new(Scheme::Roi, config.clone(), SchemeSettings::default()),
        || RandomPolicy,
        16,
        0,
    )
    .unwrap();
    // Measured: 0.629 against 0.432 over these 16 episodes (0.636 / 0.374 over 200); a broken
    // pincer scores near the random policy.
    assert!(
        metrics.mean_normalized_reward > random.mean_normalized_reward + 0.15,
        "{metrics:?} vs {random:?}"
    );
}

#[test]
fn the_tracking_mpc_keeps_the_scripted_pincer_off_the_obstacles() {
    // Layout-2 episodes in which the pincer hit an obstacle when the tracking MPC had
    // W_obs = 1000 (docs/results.md): the far ROI targets behind obstacles outweighed the
    // keep-outs' penalty.
    let config = PredatorPreyConfig::layout(Layout::Two);
    let seeds = [1_000_017_u64, 1_000_018, 1_000_025, 1_000_047];
    let obstacle_hits = |settings: &SchemeSettings| -> (usize, usize) {
        let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), settings.clone()).unwrap();
        let mut policy = ScriptedPincer::new(&config);
        let summaries: Vec<_> = seeds
            .iter()
            .map(|&seed| run_episode(&mut env, &mut policy, seed, |_, _| {}).unwrap())
            .collect();
        (
            summaries.iter().map(|s| s.obstacle_collisions).sum(),
            summaries.iter().map(|s| s.collisions).sum(),
        )
    };
    let (hits, all) = obstacle_hits(&SchemeSettings::default());
    assert_eq!(hits, 0, "{hits} obstacle collisions ({all} in all)");
    let mut weak = SchemeSettings::default();
    weak.mpc.w_obs = 1000.0;
    let (weak_hits, weak_all) = obstacle_hits(&weak);
    assert!(weak_hits > 0, "the same episodes with W_obs = 1000");
    assert!(weak_all >= weak_hits);
}
