//! Crash safety (issue 23): a training run killed in the middle of a checkpoint write, at each
//! point where the files on disk are between two states, resumes from what it left and ends
//! with tensors byte-identical to those of a run never interrupted, and the same curve.
//!
//! The kill is real: the test runs itself again as a child process with
//! `HRL_FAULT_INJECT=POINT:2`, which makes hrl-learn abort (no destructor, no flush) the second
//! time it reaches `POINT` of a checkpoint write.

// Helpers outside `#[test]` functions unwrap too: a failure there is a bug of the test.
#![allow(clippy::unwrap_used)]
mod common;

use std::path::Path;

use common::{comparable, make_env, temp_dir};
use hrl_learn::{Checkpoint, CurveRow, Mappo, MappoConfig, Preset, Quiet, RunDir, curve};

/// Set in the child process: the run directory it trains into.
const CHILD: &str = "HRL_CRASH_TEST_RUN_DIR";
const TEST_NAME: &str = "a_run_killed_during_a_checkpoint_write_resumes_to_identical_tensors";

/// Four updates, a checkpoint after each.
fn config() -> MappoConfig {
    MappoConfig {
        n_envs: 4,
        steps_per_update: 400,
        total_steps: 1_600,
        actor_hidden: vec![16, 16],
        critic_hidden: vec![16, 16],
        checkpoint_every: 1,
        seed: 11,
        device: hrl_learn::DeviceChoice::Cpu,
        ..MappoConfig::preset(Preset::Fast)
    }
}

fn train(dir: &Path) {
    let run = RunDir::new(dir.to_path_buf());
    let mut learner = Mappo::new(config(), make_env, serde_json::Value::Null).unwrap();
    learner.train(Some(&run), &mut Quiet).unwrap();
}

/// The final checkpoint's tensor file, and the curve without its wall-clock fields.
fn outcome(dir: &Path) -> (Vec<u8>, Vec<CurveRow>) {
    let run = RunDir::new(dir.to_path_buf());
    let ckpt = Checkpoint::load(&run.checkpoint()).unwrap();
    let tensors = std::fs::read(run.checkpoint().join(&ckpt.tensors_file)).unwrap();
    (
        tensors,
        comparable(&curve::read_curve(&run.curve()).unwrap()),
    )
}

#[test]
fn a_run_killed_during_a_checkpoint_write_resumes_to_identical_tensors() {
    if let Ok(dir) = std::env::var(CHILD) {
        // The child: trains until the injected fault aborts it.
        train(Path::new(&dir));
        return;
    }
    let straight = temp_dir("straight");
    train(&straight);
    let expected = outcome(&straight);
    assert_eq!(expected.1.len(), 4);

    for point in ["tensors_written", "tensors_renamed", "json_renamed"] {
        let dir = temp_dir(point);
        let status = std::process::Command::new(std::env::current_exe().unwrap())
            .args([TEST_NAME, "--exact", "--test-threads=1", "--nocapture"])
            .env(CHILD, &dir)
            .env("HRL_FAULT_INJECT", format!("{point}:2"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .unwrap();
        assert!(!status.success(), "{point}: the child was not killed");
        let run = RunDir::new(dir.clone());
        // What the kill left: a readable checkpoint of update 1 (or 2 once its JSON is in
        // place), and at this point a curve of two rows.
        let left = Checkpoint::load(&run.checkpoint()).unwrap();
        let expected_update = if point == "json_renamed" { 2 } else { 1 };
        assert_eq!(
            left.training.as_ref().unwrap().counters.updates,
            expected_update,
            "{point}"
        );
        let mut learner = Mappo::resume(&run.checkpoint(), make_env, None).unwrap();
        learner.train(Some(&run), &mut Quiet).unwrap();
        let got = outcome(&dir);
        assert!(got.0 == expected.0, "{point}: the final tensors differ");
        assert_eq!(got.1, expected.1, "{point}: the curves differ");
        // The killed write's temporaries and superseded tensor files are gone.
        let files: Vec<String> = std::fs::read_dir(run.checkpoint())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(files.len(), 2, "{point}: {files:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
    let _ = std::fs::remove_dir_all(&straight);
}
