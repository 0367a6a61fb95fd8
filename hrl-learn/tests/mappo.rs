//! MAPPO behaviour on a small real environment (hrl-core's `Waypoints`): the first minibatch
//! sees ratio 1, checkpoints round-trip, a resumed run continues exactly, bad checkpoints are
//! clear errors.

mod common;

use common::{Env, comparable, make_env, temp_dir};
use hrl_core::testing::Waypoints;
use hrl_core::{
    AccelerationBox, ActionSpec, CoreError, Episodic, Hierarchical, HybridAction, MultiAgentEnv,
    PassThrough, Policy, StepOutcome,
};
use hrl_learn::{
    Checkpoint, LearnError, Mappo, MappoConfig, PolicySnapshot, Preset, Quiet, RunDir,
    TrainedPolicy, curve,
};

fn config() -> MappoConfig {
    MappoConfig {
        n_envs: 4,
        steps_per_update: 400,
        total_steps: 1_600,
        actor_hidden: vec![32, 32],
        critic_hidden: vec![32, 32],
        checkpoint_every: 2,
        seed: 7,
        device: hrl_learn::DeviceChoice::Cpu,
        ..MappoConfig::preset(Preset::Fast)
    }
}

#[test]
fn the_first_minibatch_sees_ratio_one_and_losses_are_finite() {
    let mut learner = Mappo::new(config(), make_env, serde_json::Value::Null).unwrap();
    for _ in 0..2 {
        let row = learner.update().unwrap();
        assert!(
            row.first_minibatch_ratio_dev < 1e-4,
            "ratio deviates by {} before any step",
            row.first_minibatch_ratio_dev
        );
        for v in [row.policy_loss, row.value_loss, row.entropy, row.approx_kl] {
            assert!(v.is_finite(), "{row:?}");
        }
        assert!(row.episodes > 0 && row.mean_reward.is_some(), "{row:?}");
        assert!((0.0..=1.0).contains(&row.clip_fraction));
        // Accelerations only: no reference index, so no index entropy.
        assert_eq!(row.index_entropy, None);
    }
    assert_eq!(learner.counters().updates, 2);
    assert_eq!(learner.counters().env_steps, 800);
}

#[test]
fn a_resumed_run_gives_the_same_curve_as_an_uninterrupted_one() {
    // Uninterrupted: 4 updates.
    let straight = RunDir::new(temp_dir("straight"));
    let mut learner =
        Mappo::new(config(), make_env, serde_json::json!({"env": "waypoints"})).unwrap();
    learner.train(Some(&straight), &mut Quiet).unwrap();
    let full = curve::read_curve(&straight.curve()).unwrap();
    assert_eq!(full.len(), 4);

    // Interrupted after 3 updates (checkpoint at 2), then resumed from the checkpoint.
    let resumed = RunDir::new(temp_dir("resumed"));
    let mut first = Mappo::new(
        MappoConfig {
            total_steps: 1_200,
            checkpoint_every: 2,
            ..config()
        },
        make_env,
        serde_json::json!({"env": "waypoints"}),
    )
    .unwrap();
    // Killed after update 3: the last checkpoint is the one of update 2, the curve has 3 rows.
    std::fs::create_dir_all(resumed.root()).unwrap();
    for _ in 0..2 {
        let row = first.update().unwrap();
        curve::append_row(&resumed.curve(), &row).unwrap();
    }
    first.save(&resumed.checkpoint()).unwrap();
    let row = first.update().unwrap();
    curve::append_row(&resumed.curve(), &row).unwrap();
    drop(first);

    let mut second = Mappo::resume(&resumed.checkpoint(), make_env, Some(1_600)).unwrap();
    assert_eq!(second.counters().updates, 2);
    second.train(Some(&resumed), &mut Quiet).unwrap();
    let again = curve::read_curve(&resumed.curve()).unwrap();
    assert_eq!(
        comparable(&again),
        comparable(&full),
        "resume must be exact"
    );

    // The final checkpoints hold the same policy.
    let a = PolicySnapshot::load(&straight.checkpoint()).unwrap();
    let b = PolicySnapshot::load(&resumed.checkpoint()).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.meta, serde_json::json!({"env": "waypoints"}));
    assert!(straight.plot().exists());
    let _ = std::fs::remove_dir_all(straight.root());
    let _ = std::fs::remove_dir_all(resumed.root());
}

/// A learner after one update, saved in full to `dir/full` and as a policy to `dir/policy`.
fn saved_learner(name: &str) -> (std::path::PathBuf, Mappo<Env>, PolicySnapshot) {
    let dir = temp_dir(name);
    let mut learner =
        Mappo::new(config(), make_env, serde_json::Value::Null).expect("a valid learner");
    learner.update().expect("one update");
    learner.save(&dir.join("full")).expect("a full checkpoint");
    let snapshot = learner.snapshot().expect("a policy snapshot");
    snapshot
        .save(&dir.join("policy"))
        .expect("a policy checkpoint");
    (dir, learner, snapshot)
}

/// `checkpoint.json` in `dir` with the value at `pointer` replaced.
fn edit_checkpoint(dir: &std::path::Path, pointer: &str, value: serde_json::Value) {
    let path = dir.join("checkpoint.json");
    let text = std::fs::read_to_string(&path).expect("a checkpoint.json");
    let mut json: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    *json.pointer_mut(pointer).expect("the field to edit") = value;
    std::fs::write(&path, json.to_string()).expect("the edited checkpoint.json");
}

#[test]
fn a_saved_policy_acts_like_the_learner() {
    let (dir, _learner, snapshot) = saved_learner("policy");
    let loaded = PolicySnapshot::load(&dir.join("policy")).unwrap();
    assert_eq!(loaded.policy, snapshot.policy);
    // Same deterministic actions from the snapshot and from the saved policy.
    let env = make_env(0).unwrap();
    let mut obs = vec![0.0_f32; env.observation_len()];
    let mut env = env;
    env.reset(3);
    env.observe(0, &mut obs);
    let spec = env.action_spec();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let a = TrainedPolicy::new(&snapshot, true)
        .unwrap()
        .act(0, &obs, &spec, &mut rng);
    let b = TrainedPolicy::new(&loaded, true)
        .unwrap()
        .act(0, &obs, &spec, &mut rng);
    assert_eq!(a, b);
    assert!(
        snapshot
            .check_compatible(env.observation_len() + 1, &spec)
            .is_err()
    );

    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_checkpoints_are_clear_errors() {
    let (dir, learner, _snapshot) = saved_learner("bad-checkpoints");
    // A policy-only checkpoint cannot be resumed.
    let err = Mappo::resume(&dir.join("policy"), make_env, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("policy only"), "{err}");
    // A missing one.
    let err = PolicySnapshot::load(&dir.join("nope"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no such directory"), "{err}");
    // A corrupted tensor file.
    let full = dir.join("full");
    let ckpt = Checkpoint::load(&full).unwrap();
    let tensors = full.join(&ckpt.tensors_file);
    let mut bytes = std::fs::read(&tensors).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&tensors, bytes).unwrap();
    let err = Mappo::resume(&full, make_env, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("corrupt"), "{err}");
    // A JSON that is not a checkpoint.
    std::fs::write(full.join("checkpoint.json"), "{\"format\": \"other\"}").unwrap();
    let err = PolicySnapshot::load(&full).unwrap_err().to_string();
    assert!(err.contains("not an hrl-learn checkpoint"), "{err}");
    // A checkpoint for another environment size.
    learner.save(&dir.join("two")).unwrap();
    let three = |_: usize| -> Result<Env, LearnError> {
        Ok(Hierarchical::new(
            Waypoints::new(3),
            AccelerationBox,
            |_| PassThrough::default(),
        ))
    };
    let err = Mappo::resume(&dir.join("two"), three, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("made for 2 agents"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn edited_sizes_are_refused_before_a_network_is_built() {
    let (dir, learner, snapshot) = saved_learner("edited-sizes");
    // Issue 23: sizes edited in checkpoint.json are refused before a network is built from
    // them (hidden [1000000, 1000000] made eval panic in tch on a 4 TB allocation); widths the
    // training configs allow but that the tensor file cannot hold are refused too.
    for (name, pointer, value, expected) in [
        (
            "huge",
            "/policy/hidden",
            serde_json::json!([1_000_000, 1_000_000]),
            "1..=65536",
        ),
        (
            "wide",
            "/policy/hidden",
            serde_json::json!([65_536, 65_536]),
            "parameters",
        ),
        (
            "empty",
            "/policy/action_spec/n_params",
            serde_json::json!(0),
            "parameters",
        ),
        (
            "obs",
            "/policy/observation_len",
            serde_json::json!(1u64 << 40),
            "parameters",
        ),
    ] {
        let copy = dir.join(name);
        snapshot.save(&copy).unwrap();
        edit_checkpoint(&copy, pointer, value);
        let err = PolicySnapshot::load(&copy).unwrap_err().to_string();
        assert!(err.contains(expected), "{name}: {err}");
    }
    learner.save(&dir.join("critic")).unwrap();
    edit_checkpoint(
        &dir.join("critic"),
        "/training/config/critic_hidden",
        serde_json::json!([65_536, 65_536]),
    );
    let err = Mappo::resume(&dir.join("critic"), make_env, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("parameters"), "{err}");
    edit_checkpoint(
        &dir.join("critic"),
        "/training/config/n_envs",
        serde_json::json!(100_000),
    );
    let err = Mappo::resume(&dir.join("critic"), make_env, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("n_envs"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_same_seed_gives_the_same_run_and_another_seed_another() {
    let run = |seed| {
        let mut learner = Mappo::new(
            MappoConfig { seed, ..config() },
            make_env,
            serde_json::Value::Null,
        )
        .unwrap();
        comparable(&[learner.update().unwrap(), learner.update().unwrap()])
    };
    assert_eq!(run(1), run(1));
    assert_ne!(run(1), run(2));
}

/// `Env` with agent 1's rewards replaced by `agent_1_reward` and, when `agent_1_done`, agent 1
/// reported done throughout.
struct PaidSecondAgent {
    inner: Env,
    agent_1_reward: f64,
    agent_1_done: bool,
}

impl Episodic for PaidSecondAgent {
    fn n_agents(&self) -> usize {
        self.inner.n_agents()
    }

    fn observation_len(&self) -> usize {
        self.inner.observation_len()
    }

    fn global_state_len(&self) -> usize {
        self.inner.global_state_len()
    }

    fn reset(&mut self, seed: u64) {
        self.inner.reset(seed);
    }

    fn observe(&self, agent_idx: usize, out: &mut [f32]) {
        self.inner.observe(agent_idx, out);
    }

    fn global_state(&self, out: &mut [f32]) {
        self.inner.global_state(out);
    }

    fn agent_done(&self, agent_idx: usize) -> bool {
        self.agent_1_done && agent_idx == 1
    }
}

impl MultiAgentEnv for PaidSecondAgent {
    fn action_spec(&self) -> ActionSpec {
        self.inner.action_spec()
    }

    fn step(&mut self, actions: &[HybridAction]) -> Result<StepOutcome, CoreError> {
        let mut outcome = self.inner.step(actions)?;
        outcome.rewards[1] = self.agent_1_reward;
        Ok(outcome)
    }
}

/// Two updates with agent 1 paid `agent_1_reward`: the losses, the value normaliser and the
/// actor.
fn train_paid(
    agent_1_reward: f64,
    agent_1_done: bool,
) -> (Vec<(f64, f64, f64)>, hrl_learn::ValueNorm, PolicySnapshot) {
    let make = |e: usize| {
        Ok(PaidSecondAgent {
            inner: make_env(e)?,
            agent_1_reward,
            agent_1_done,
        })
    };
    let mut learner = Mappo::new(config(), make, serde_json::Value::Null).expect("learner");
    let losses = (0..2)
        .map(|_| {
            let row = learner.update().expect("update");
            (row.policy_loss, row.value_loss, row.entropy)
        })
        .collect();
    (
        losses,
        learner.value_norm().clone(),
        learner.snapshot().expect("snapshot"),
    )
}

#[test]
fn agents_that_are_done_are_masked_out_of_every_loss() {
    let (losses, norm, actor) = train_paid(0.0, true);
    let (big_losses, big_norm, big_actor) = train_paid(250.0, true);
    assert_eq!(
        losses, big_losses,
        "a done agent's rewards leaked into the losses"
    );
    assert_eq!(
        norm, big_norm,
        "a done agent's returns leaked into the value normaliser"
    );
    assert!(
        actor == big_actor,
        "a done agent's rewards changed the actor"
    );
    // With agent 1 active, what it is paid must matter (so the test can fail).
    let (active, _, active_actor) = train_paid(0.0, false);
    let (big_active, _, big_active_actor) = train_paid(250.0, false);
    assert_ne!(active, big_active);
    assert!(active_actor != big_active_actor);
}
