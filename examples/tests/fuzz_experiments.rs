//! The fuzz harness of experiment files (issue 23): every committed file of
//! `examples/configs`, with one to four mutations (a value replaced by an extreme number,
//! `inf` or `nan`, a wrong type, a huge size; a key removed or an unknown one added), read as
//! the CLI reads it and, when it is accepted, built into its environment and reset. Each step
//! gives a result or an error naming what was wrong, never a panic or an abort.
//!
//! The case count is small by default; a long run sets it:
//!
//! ```sh
//! HRL_FUZZ_CASES=100000 cargo test --release -p hrl-examples --test fuzz_experiments
//! ```
//!
//! Failures are persisted to `examples/proptest-regressions/fuzz_experiments.txt`.

// The harness builds its fixtures outside `#[test]` functions, where a failure is a bug of the
// harness itself: unwrapping is the clearest report.
#![allow(clippy::unwrap_used)]
use hrl_core::Episodic;
use hrl_examples::experiment::Experiment;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use toml::Value;

fn config() -> ProptestConfig {
    let cases = std::env::var("HRL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(48);
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/fuzz_experiments.txt",
        ))),
        ..ProptestConfig::default()
    }
}

/// The committed experiment files, as tables.
fn files() -> Vec<(String, toml::Table)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut out: Vec<(String, toml::Table)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p.display().to_string(), toml::from_str(&text).unwrap())
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn hostile(idx: usize) -> Value {
    let values = [
        Value::Integer(0),
        Value::Integer(-1),
        Value::Integer(1),
        Value::Integer(3),
        Value::Integer(1001),
        Value::Integer(100_000),
        Value::Integer(i64::MAX),
        Value::Integer(i64::MIN),
        Value::Float(f64::INFINITY),
        Value::Float(f64::NEG_INFINITY),
        Value::Float(f64::NAN),
        Value::Float(1e308),
        Value::Float(-0.0),
        Value::Float(5e-324),
        Value::Float(0.5),
        Value::Float(1e12),
        Value::Boolean(true),
        Value::String(String::new()),
        Value::String("roi".into()),
        Value::String("paper".into()),
        Value::String("../x".into()),
        Value::Array(vec![]),
        Value::Array(vec![Value::Integer(0)]),
        Value::Array(vec![Value::Integer(1_000_000), Value::Integer(1_000_000)]),
        Value::Table(toml::Table::new()),
        toml::from_str::<toml::Table>("type = \"disk\"\nradius = -1.0")
            .map(Value::Table)
            .unwrap(),
        toml::from_str::<toml::Table>("type = \"annulus_sector\"\ninner_radius = 5.0\nouter_radius = 1.0\nangular_width = 7.0\nheading = \"away_from_agent\"")
            .map(Value::Table)
            .unwrap(),
    ];
    values[idx % values.len()].clone()
}

/// Every key path in `table` (to leaves and to tables).
fn paths(table: &toml::Table, prefix: &[String], out: &mut Vec<Vec<String>>) {
    for (k, v) in table {
        let mut p = prefix.to_vec();
        p.push(k.clone());
        out.push(p.clone());
        if let Value::Table(t) = v {
            paths(t, &p, out);
        }
    }
}

fn table_at<'a>(table: &'a mut toml::Table, path: &[String]) -> Option<&'a mut toml::Table> {
    let mut t = table;
    for k in path {
        t = match t.get_mut(k) {
            Some(Value::Table(next)) => next,
            _ => return None,
        };
    }
    Some(t)
}

/// Keys a mutation may add: real ones at the wrong level, and made-up ones.
const KEYS: [&str; 12] = [
    "mappo",
    "env",
    "scheme_settings",
    "n_envs",
    "horizon",
    "hidden",
    "actor_hidden",
    "roi",
    "mpc",
    "action_repeat",
    "max_steps",
    "made_up",
];

#[derive(Debug, Clone)]
enum Mutation {
    Replace {
        path: usize,
        value: usize,
    },
    Remove {
        path: usize,
    },
    Add {
        path: usize,
        key: usize,
        value: usize,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), any::<usize>()).prop_map(|(path, value)| Mutation::Replace { path, value }),
        1 => any::<usize>().prop_map(|path| Mutation::Remove { path }),
        2 => (any::<usize>(), any::<usize>(), any::<usize>())
            .prop_map(|(path, key, value)| Mutation::Add { path, key, value }),
    ]
}

fn mutate(table: &mut toml::Table, m: &Mutation) {
    let mut all = Vec::new();
    paths(table, &[], &mut all);
    if all.is_empty() {
        table.insert("made_up".into(), hostile(0));
        return;
    }
    let (path, value, key) = match *m {
        Mutation::Replace { path, value } => (path, Some(value), None),
        Mutation::Remove { path } => (path, None, None),
        Mutation::Add { path, key, value } => (path, Some(value), Some(key)),
    };
    let path = &all[path % all.len()];
    let (last, parent) = path.split_last().unwrap();
    let Some(parent) = table_at(table, parent) else {
        return;
    };
    match (key, value) {
        (Some(key), Some(value)) => {
            let target = match parent.get_mut(last) {
                Some(Value::Table(t)) => t,
                _ => parent,
            };
            target.insert(KEYS[key % KEYS.len()].to_string(), hostile(value));
        }
        (None, Some(value)) => {
            parent.insert(last.clone(), hostile(value));
        }
        _ => {
            parent.remove(last);
        }
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn mutated_experiment_files_are_refused_or_run_never_panic(
        file in any::<usize>(),
        mutations in proptest::collection::vec(mutation(), 1..5),
        seed in any::<u64>(),
    ) {
        let all = files();
        let (_, mut table) = all[file % all.len()].clone();
        for m in &mutations {
            mutate(&mut table, m);
        }
        let text = toml::to_string(&table).unwrap();
        if let Ok(experiment) = Experiment::from_toml(&text)
            && let Ok(mut env) = experiment.make_env()
        {
            env.reset(seed);
            prop_assert!(env.n_agents() > 0);
        }
    }
}
