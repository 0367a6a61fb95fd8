//! Criterion benches: one environment step per scheme on layout 2 (the MPC solves included),
//! and the prey heuristic alone (its grid computed per call, and kept as an environment keeps it).

use criterion::{Criterion, criterion_group, criterion_main};
use hrl_core::{AgentState, Episodic, HybridAction, MultiAgentEnv, Policy, RandomPolicy, Vec2};
use hrl_envs::predator_prey::{
    Layout, PredatorPreyConfig, PreyGrid, Scheme, SchemeEnv, SchemeSettings, ScriptedPincer,
    prey_action,
};
use rand::SeedableRng;

fn bench_scheme(c: &mut Criterion, scheme: Scheme) {
    let config = PredatorPreyConfig::layout(Layout::Two);
    let mut env = SchemeEnv::new(scheme, config.clone(), SchemeSettings::default()).expect("valid");
    let spec = env.action_spec();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut scripted = ScriptedPincer::new(&config);
    let n = env.n_agents();
    let mut obs = vec![0.0; env.observation_len()];
    let mut actions = vec![HybridAction::default(); n];
    let mut seed = 0;
    env.reset(seed);
    c.bench_function(&format!("env_step/{}_layout2", scheme.short_name()), |b| {
        b.iter(|| {
            for (i, a) in actions.iter_mut().enumerate() {
                env.observe(i, &mut obs);
                *a = if scheme == Scheme::Roi {
                    scripted.act(i, &obs, &spec, &mut rng)
                } else {
                    RandomPolicy.act(i, &obs, &spec, &mut rng)
                };
            }
            let out = env.step(&actions).expect("valid actions");
            if out.done() {
                seed += 1;
                env.reset(seed);
            }
        })
    });
}

fn benches(c: &mut Criterion) {
    for scheme in [Scheme::Roi, Scheme::EndToEnd, Scheme::Shielding] {
        bench_scheme(c, scheme);
    }
    let config = PredatorPreyConfig::layout(Layout::Two);
    let prey = AgentState::new(Vec2::new(5.0, 3.0), Vec2::new(1.0, -0.5));
    let predators = [
        AgentState::new(Vec2::new(-2.0, 1.0), Vec2::new(1.0, 0.0)),
        AgentState::new(Vec2::new(8.0, -4.0), Vec2::new(0.0, 1.0)),
    ];
    let obstacles = [
        Vec2::new(0.0, 6.0),
        Vec2::new(7.0, -7.0),
        Vec2::new(-6.0, -4.0),
    ];
    c.bench_function("prey_heuristic/layout2", |b| {
        b.iter(|| std::hint::black_box(prey_action(&config, &prey, &predators, &obstacles)))
    });
    // As an environment runs it: the candidate grid computed once.
    let grid = PreyGrid::new(&config);
    c.bench_function("prey_heuristic/layout2_kept_grid", |b| {
        b.iter(|| std::hint::black_box(grid.action(&config, &prey, &predators, &obstacles)))
    });
}

criterion_group!(envs, benches);
criterion_main!(envs);
