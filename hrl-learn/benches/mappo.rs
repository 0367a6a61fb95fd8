//! MAPPO costs on the predator–prey ROI scheme, layout 2:
//! - `ppo/paper_epoch`: one pass (4 minibatches) over one paper-preset batch (80,000 env
//!   steps, 160,000 agent samples, MLPs 512-512-256-256); a paper update is `epochs` of these;
//! - `rollout/fast_800_steps`: 800 env steps (8 copies × 100) with batched inference and the
//!   two tracking MPCs per step (throughput = 800 / time);
//! - `update/fast_4000_steps`: one whole update of the fast preset (a rollout of 4,000 env
//!   steps, 8 copies × 500, then its PPO epochs): the training run's throughput is
//!   4,000 / time;
//! - `inference/paper_actor_batch2`: one deterministic action pair from the paper-size actor.
//!
//! `cargo bench -p hrl-learn --bench mappo` (figures in docs/learning.md).

use criterion::{Criterion, criterion_group, criterion_main};
use hrl_core::{Episodic, MultiAgentEnv, Policy};
use hrl_envs::predator_prey::{Layout, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings};
use hrl_learn::{DeviceChoice, LearnError, Mappo, MappoConfig, Preset, TrainedPolicy};
use rand::SeedableRng;

fn make_env(_: usize) -> Result<SchemeEnv, LearnError> {
    SchemeEnv::new(
        Scheme::Roi,
        PredatorPreyConfig::layout(Layout::Two),
        SchemeSettings::default(),
    )
    .map_err(|e| LearnError::InvalidConfig(e.to_string()))
}

fn benches(c: &mut Criterion) {
    let paper = MappoConfig {
        epochs: 1,
        device: DeviceChoice::Cpu,
        ..MappoConfig::preset(Preset::Paper)
    };
    let mut learner = Mappo::new(paper, make_env, serde_json::Value::Null).expect("learner");
    let rollout = learner.collect().expect("rollout");
    let mut group = c.benchmark_group("ppo");
    group.sample_size(10);
    group.bench_function("paper_epoch", |b| {
        b.iter(|| learner.learn(&rollout).expect("learn"));
    });
    group.finish();

    let fast = MappoConfig {
        n_envs: 8,
        steps_per_update: 800,
        device: DeviceChoice::Cpu,
        ..MappoConfig::preset(Preset::Fast)
    };
    let mut fast_learner = Mappo::new(fast, make_env, serde_json::Value::Null).expect("learner");
    let mut group = c.benchmark_group("rollout");
    group.sample_size(10);
    group.bench_function("fast_800_steps", |b| {
        b.iter(|| fast_learner.collect().expect("rollout"));
    });
    group.finish();

    let whole = MappoConfig {
        device: DeviceChoice::Cpu,
        total_steps: u64::MAX / 2,
        ..MappoConfig::preset(Preset::Fast)
    };
    assert_eq!((whole.n_envs, whole.steps_per_update), (8, 4_000));
    let mut whole_learner = Mappo::new(whole, make_env, serde_json::Value::Null).expect("learner");
    let mut group = c.benchmark_group("update");
    group.sample_size(10);
    group.bench_function("fast_4000_steps", |b| {
        b.iter(|| whole_learner.update().expect("update"));
    });
    group.finish();

    let snapshot = learner.snapshot().expect("snapshot");
    let mut policy = TrainedPolicy::new(&snapshot, true).expect("policy");
    let mut env = make_env(0).expect("env");
    env.reset(1);
    let len = env.observation_len();
    let mut obs = vec![0.0_f32; 2 * len];
    env.observe(0, &mut obs[..len]);
    env.observe(1, &mut obs[len..]);
    let spec = env.action_spec();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut out = vec![hrl_core::HybridAction::default(); 2];
    c.bench_function("inference/paper_actor_batch2", |b| {
        b.iter(|| policy.act_batch(&obs, &spec, &mut rng, &mut out));
    });
}

criterion_group!(mappo, benches);
criterion_main!(mappo);
