//! A short MAPPO run on the predator–prey ROI scheme (layout 1, preset `fast`) must beat the
//! random policy by a margin far outside the seed-to-seed and evaluation noise.
//!
//! It trains for about two minutes in release, so it is `#[ignore]`d in the debug test run;
//! `cargo xtask test` runs it in release:
//! `cargo test --release -p hrl-learn --test predator_prey_training -- --ignored`.
//!
//! Noise, measured (docs/learning.md, 300 deterministic evaluation episodes from seed
//! 1,000,000, 2-core VM): after 600 k steps seeds 0, 1, 2 reach a mean normalised reward of
//! 0.585, 0.591 and 0.616 (seed-to-seed standard deviation about 0.016); the random policy gets
//! 0.409. The per-episode standard deviation is about 0.25, so each mean has a standard error
//! of about 0.015 and a difference of two means about 0.02. After 300 k steps the seeds were
//! still far apart (0.593, 0.460, 0.524), which is why the budget is 600 k. The margin, 0.10,
//! is five standard errors of the evaluation difference, and the worst measured seed clears
//! it by 0.076 (about three combined standard deviations of seed spread and evaluation).

use hrl_core::{Episodic, MultiAgentEnv, RandomPolicy};
use hrl_envs::predator_prey::{
    Layout, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings, evaluate,
};
use hrl_learn::{CurveRow, LearnError, Mappo, MappoConfig, Preset, TrainObserver, TrainedPolicy};

const EPISODES: usize = 300;
const MARGIN: f64 = 0.10;

fn make_env() -> Result<SchemeEnv, hrl_envs::EnvError> {
    SchemeEnv::new(
        Scheme::Roi,
        PredatorPreyConfig::layout(Layout::One),
        SchemeSettings::default(),
    )
}

/// Keeps the entropies of every update.
#[derive(Default)]
struct Entropies(Vec<(f64, Option<f64>)>);

impl TrainObserver for Entropies {
    fn on_update(&mut self, row: &CurveRow, _config: &MappoConfig) {
        self.0.push((row.entropy, row.index_entropy));
    }
}

#[test]
#[ignore = "trains for about two minutes: run in release (cargo xtask test does)"]
fn a_short_fast_run_beats_the_random_policy() {
    let config = MappoConfig {
        total_steps: 600_000,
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
    let mut entropies = Entropies::default();
    learner.train(None, &mut entropies).unwrap();
    let snapshot = learner.snapshot().unwrap();
    let env = make_env().unwrap();
    // The reference index's entropy is logged apart: within [0, ln n_choices], and at least the
    // whole entropy (the Beta parts' entropies are ≤ 0 on [0, 1]).
    let max_index_entropy = (env.action_spec().n_choices.unwrap() as f64).ln();
    for &(total, index) in &entropies.0 {
        let index = index.expect("the ROI scheme's action has a reference index");
        assert!(
            (0.0..=max_index_entropy + 1e-6).contains(&index) && index >= total - 1e-6,
            "index entropy {index} against the whole {total} (at most {max_index_entropy})"
        );
    }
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
