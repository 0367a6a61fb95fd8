//! A short MAPPO run on the predator–prey ROI scheme (layout 1, preset `fast`) must beat the
//! random policy by a margin far outside the evaluation noise.
//!
//! It trains for minutes even in release, so it is `#[ignore]`d:
//! `cargo test --release -p hrl-learn --test predator_prey_training -- --ignored`.
//! STATUS: it FAILS at this budget (measured in a fresh clone: trained 0.434 vs random 0.409
//! after 400 k steps); the fast preset needs tuning or a larger budget (1 M steps reached 0.643)
//! before this test can join CI. See docs/learning.md.
//!
//! Margin: the normalised episode reward has a per-episode standard deviation of about 0.25 on
//! layout 1, so the mean over 300 episodes has a standard error of about 0.015 for each policy
//! and 0.02 for their difference. Measured (docs/learning.md): random 0.391; after 100 k steps
//! 0.446; after 1 M steps 0.643. The test asks for 0.08 (four standard errors) after 400 k steps.

use hrl_core::{MultiAgentEnv, RandomPolicy};
use hrl_envs::predator_prey::{
    Layout, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings, evaluate,
};
use hrl_learn::{LearnError, Mappo, MappoConfig, Preset, Quiet, TrainedPolicy};

const EPISODES: usize = 300;
const MARGIN: f64 = 0.08;

fn make_env() -> Result<SchemeEnv, hrl_envs::EnvError> {
    SchemeEnv::new(
        Scheme::Roi,
        PredatorPreyConfig::layout(Layout::One),
        SchemeSettings::default(),
    )
}

#[test]
#[ignore = "trains for minutes: run in release (cargo xtask test does)"]
fn a_short_fast_run_beats_the_random_policy() {
    let config = MappoConfig {
        total_steps: 400_000,
        seed: 0,
        device: hrl_learn::DeviceChoice::Cpu,
        ..MappoConfig::preset(Preset::Fast)
    };
    let mut learner = Mappo::new(
        config,
        |_| make_env().map_err(|e| LearnError::InvalidConfig(e.to_string())),
        serde_json::Value::Null,
    )
    .unwrap();
    learner.train(None, &mut Quiet).unwrap();
    let snapshot = learner.snapshot().unwrap();
    let env = make_env().unwrap();
    snapshot
        .check_compatible(env.observation_len(), &env.action_spec())
        .unwrap();
    let (trained, _) = evaluate(
        make_env,
        || TrainedPolicy::new(&snapshot, true).expect("the snapshot builds"),
        EPISODES,
        1_000_000,
    )
    .unwrap();
    let (random, _) = evaluate(make_env, || RandomPolicy, EPISODES, 1_000_000).unwrap();
    eprintln!(
        "trained: {:.3} normalised ({:.1} % full capture); random: {:.3} ({:.1} %)",
        trained.mean_normalized_reward,
        100.0 * trained.full_capture_rate,
        random.mean_normalized_reward,
        100.0 * random.full_capture_rate
    );
    assert!(
        trained.mean_normalized_reward > random.mean_normalized_reward + MARGIN,
        "trained {:.3} does not beat random {:.3} by {MARGIN}",
        trained.mean_normalized_reward,
        random.mean_normalized_reward
    );
}
