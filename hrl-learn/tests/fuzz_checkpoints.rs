//! The fuzz harness of checkpoint directories (issue 23): a real checkpoint (one update on a
//! small environment), then one to three mutations of its `checkpoint.json` (a value replaced
//! by an extreme number, a wrong type, a huge size; a key removed or added) or of its tensor
//! file (bytes flipped, cut or appended, with the JSON's length and CRC-32 updated to match
//! half of the time, so that the safetensors reader sees the corrupt bytes). Loading it as a
//! policy, building and running that policy, and resuming it as a training run must each
//! give a result or an error, never a panic or an abort.
//!
//! The case count is small by default; a long run sets it:
//!
//! ```sh
//! HRL_FUZZ_CASES=100000 cargo test --release -p hrl-learn --test fuzz_checkpoints
//! ```
//!
//! Failures are persisted to `hrl-learn/proptest-regressions/fuzz_checkpoints.txt`.

// The harness builds its fixtures outside `#[test]` functions, where a failure is a bug of the
// harness itself: unwrapping is the clearest report.
#![allow(clippy::unwrap_used)]
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;

use common::make_env;
use hrl_core::{Episodic, MultiAgentEnv, Policy};
use hrl_learn::{Mappo, MappoConfig, PolicySnapshot, Preset, TrainedPolicy};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use serde_json::{Value, json};

/// The pristine checkpoint: its JSON and its tensor file's name and bytes.
struct Pristine {
    json: Value,
    tensors_file: String,
    tensors: Vec<u8>,
}

fn pristine() -> &'static Pristine {
    static PRISTINE: OnceLock<Pristine> = OnceLock::new();
    PRISTINE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("hrl-fuzz-ckpt-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let config = MappoConfig {
            n_envs: 2,
            steps_per_update: 64,
            total_steps: 64,
            actor_hidden: vec![8],
            critic_hidden: vec![8],
            device: hrl_learn::DeviceChoice::Cpu,
            ..MappoConfig::preset(Preset::Fast)
        };
        let mut learner = Mappo::new(config, make_env, Value::Null).unwrap();
        learner.update().unwrap();
        learner.save(&dir).unwrap();
        let json: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("checkpoint.json")).unwrap())
                .unwrap();
        let tensors_file = json["tensors_file"].as_str().unwrap().to_string();
        let tensors = std::fs::read(dir.join(&tensors_file)).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        Pristine {
            json,
            tensors_file,
            tensors,
        }
    })
}

fn config() -> ProptestConfig {
    let cases = std::env::var("HRL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(48);
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/fuzz_checkpoints.txt",
        ))),
        ..ProptestConfig::default()
    }
}

fn hostile(idx: usize) -> Value {
    let values = [
        json!(0),
        json!(-1),
        json!(1),
        json!(3),
        json!(65_536),
        json!(1_000_000),
        json!(u64::MAX),
        json!(i64::MIN),
        json!(1e308),
        json!(-0.0),
        json!(0.5),
        Value::Null,
        json!(true),
        json!(""),
        json!("relu"),
        json!("clipped_gaussian"),
        json!("../../etc/passwd"),
        json!([]),
        json!([0]),
        json!([1_000_000, 1_000_000]),
        json!([65_536, 65_536]),
        json!({}),
        json!({"n_choices": 1_000_000_000_000u64, "n_params": 1}),
        json!({"n_choices": null, "n_params": 0}),
    ];
    values[idx % values.len()].clone()
}

/// Every path to a leaf or a container in `value`.
fn paths(value: &Value, prefix: String, out: &mut Vec<String>) {
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                let p = format!("{prefix}/{k}");
                out.push(p.clone());
                paths(v, p, out);
            }
        }
        Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                let p = format!("{prefix}/{i}");
                out.push(p.clone());
                paths(v, p, out);
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum Mutation {
    /// Replace the value at the `n`-th path.
    Replace { path: usize, value: usize },
    /// Remove the key at the `n`-th path (when its parent is an object).
    Remove { path: usize },
    /// Flip the byte at a position of the tensor file.
    Flip { at: usize, mask: u8 },
    /// Cut the tensor file at a position.
    Cut { at: usize },
    /// Append bytes to the tensor file.
    Append { len: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<usize>(), any::<usize>()).prop_map(|(path, value)| Mutation::Replace { path, value }),
        1 => any::<usize>().prop_map(|path| Mutation::Remove { path }),
        2 => (any::<usize>(), 1..=255u8).prop_map(|(at, mask)| Mutation::Flip { at, mask }),
        1 => any::<usize>().prop_map(|at| Mutation::Cut { at }),
        1 => (1..64usize).prop_map(|len| Mutation::Append { len }),
    ]
}

fn write_mutated(dir: &Path, mutations: &[Mutation], fix_crc: bool) {
    let p = pristine();
    let mut json = p.json.clone();
    let mut tensors = p.tensors.clone();
    for m in mutations {
        let mut all = Vec::new();
        paths(&json, String::new(), &mut all);
        match *m {
            Mutation::Replace { path, value } => {
                if let Some(slot) = json.pointer_mut(&all[path % all.len()]) {
                    *slot = hostile(value);
                }
            }
            Mutation::Remove { path } => {
                let path = &all[path % all.len()];
                let (parent, key) = path.rsplit_once('/').unwrap();
                let parent = if parent.is_empty() {
                    Some(&mut json)
                } else {
                    json.pointer_mut(parent)
                };
                if let Some(Value::Object(map)) = parent {
                    map.remove(key);
                }
            }
            Mutation::Flip { at, mask } => {
                let at = at % tensors.len().max(1);
                if let Some(b) = tensors.get_mut(at) {
                    *b ^= mask;
                }
            }
            Mutation::Cut { at } => tensors.truncate(at % (tensors.len() + 1)),
            Mutation::Append { len } => tensors.extend((0..len).map(|i| i as u8)),
        }
    }
    if fix_crc {
        json["tensors_len"] = json!(tensors.len());
        json["tensors_crc32"] = json!(crc32fast::hash(&tensors));
    }
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("checkpoint.json"), json.to_string()).unwrap();
    std::fs::write(dir.join(&p.tensors_file), tensors).unwrap();
}

fn case_dir() -> PathBuf {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    std::env::temp_dir().join(format!("hrl-fuzz-case-{}-{n}", std::process::id()))
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn mutated_checkpoints_load_or_are_refused_never_panic(
        mutations in proptest::collection::vec(mutation(), 1..4),
        fix_crc in any::<bool>(),
    ) {
        let dir = case_dir();
        write_mutated(&dir, &mutations, fix_crc);
        if let Ok(snapshot) = PolicySnapshot::load(&dir) {
            let mut policy = TrainedPolicy::new(&snapshot, true).unwrap();
            let env = make_env(0).unwrap();
            if snapshot.check_compatible(env.observation_len(), &env.action_spec()).is_ok() {
                let obs = vec![0.5_f32; env.observation_len()];
                let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
                let _ = policy.act(0, &obs, &env.action_spec(), &mut rng);
            }
        }
        let _ = Mappo::resume(&dir, make_env, None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
