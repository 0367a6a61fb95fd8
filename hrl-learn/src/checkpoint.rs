//! Checkpoints: a directory with `checkpoint.json` (what the weights are for, counters,
//! settings, the value normaliser) and one safetensors file of weights and optimiser moments,
//! named after the update and referenced from the JSON with its length and CRC-32.
//!
//! Writing is atomic: the tensor file is written under a new name and renamed into place, then
//! the JSON is replaced the same way, then older tensor files are removed. A crash at any point
//! leaves the previous checkpoint readable. A policy-only checkpoint (for inference, e.g. the
//! committed results) is the same format without the training state and optimiser tensors.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use hrl_core::ActionSpec;
use serde::{Deserialize, Serialize};
use tch::{Tensor, nn};

use crate::{Activation, LearnError, MappoConfig, ParamDist, ValueNorm};

/// The format name written into every checkpoint.
pub const FORMAT: &str = "hrl-learn checkpoint";
/// The format version this crate writes and reads.
pub const VERSION: u32 = 1;
const JSON_NAME: &str = "checkpoint.json";

/// Counters of a training run (saved in checkpoints).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Updates done.
    pub updates: u64,
    /// Environment steps done.
    pub env_steps: u64,
    /// Episodes ended.
    pub episodes: u64,
    /// Seconds spent training (summed over resumed runs).
    pub wall_time_s: f64,
}

/// What inference needs to know about an actor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    /// Length of one agent's observation.
    pub observation_len: usize,
    /// The action the actor produces.
    pub action_spec: ActionSpec,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Hidden activation.
    pub activation: Activation,
    /// Distribution of the continuous parameters (Beta in checkpoints written before it
    /// was a setting).
    #[serde(default)]
    pub param_dist: ParamDist,
    /// Whether the actor learned with unavailable indices masked out (then inference masks
    /// them too; false in checkpoints written before it was a setting).
    #[serde(default)]
    pub mask_indices: bool,
}

/// What a resumed run needs besides the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingState {
    /// The run's settings.
    pub config: MappoConfig,
    /// Agents per environment.
    pub n_agents: usize,
    /// Length of the global state.
    pub global_state_len: usize,
    /// Counters at the time of the checkpoint (every random stream derives from them and the
    /// seed, so they are the generators' state).
    pub counters: Counters,
    /// The value normaliser's statistics.
    pub value_norm: ValueNorm,
    /// The KL penalty's current (adapted) weight; absent in checkpoints written before the
    /// penalty existed, and for runs without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kl_coef: Option<f64>,
}

/// The contents of `checkpoint.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// The tensor file, relative to the checkpoint directory.
    pub tensors_file: String,
    /// Its length in bytes.
    pub tensors_len: u64,
    /// Its CRC-32.
    pub tensors_crc32: u32,
    /// The actor.
    pub policy: PolicyMeta,
    /// Free-form metadata from whoever trained it (e.g. scheme, layout, environment settings).
    pub meta: serde_json::Value,
    /// The training state; `None` in a policy-only checkpoint.
    pub training: Option<TrainingState>,
}

impl Checkpoint {
    /// Reads `dir/checkpoint.json` and checks its format and version.
    ///
    /// # Errors
    /// A missing directory or file, or a file that is not a checkpoint of this version.
    pub fn load(dir: &Path) -> Result<Self, LearnError> {
        let path = dir.join(JSON_NAME);
        if !dir.is_dir() {
            return Err(LearnError::checkpoint(
                dir,
                "no such directory (expected a checkpoint directory holding checkpoint.json)",
            ));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| {
            LearnError::checkpoint(
                &path,
                format!("cannot be read ({e}); is this a checkpoint directory?"),
            )
        })?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| LearnError::checkpoint(&path, format!("is not valid JSON: {e}")))?;
        if value.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(LearnError::checkpoint(
                &path,
                format!("is not an hrl-learn checkpoint (expected \"format\": \"{FORMAT}\")"),
            ));
        }
        let ckpt: Checkpoint = serde_path_to_error::deserialize(value).map_err(|e| {
            LearnError::checkpoint(&path, format!("field `{}`: {}", e.path(), e.inner()))
        })?;
        if ckpt.version != VERSION {
            return Err(LearnError::checkpoint(
                &path,
                format!(
                    "has version {}, this build reads version {VERSION}",
                    ckpt.version
                ),
            ));
        }
        ckpt.check_sizes()
            .map_err(|why| LearnError::checkpoint(&path, why))?;
        Ok(ckpt)
    }

    /// Checks the network sizes a checkpoint states before anything is built from them: the
    /// same bounds as a training config, and no more parameters than its tensor file can hold
    /// (4 bytes each), so that an edited `checkpoint.json` cannot make a loader allocate more
    /// memory than the checkpoint's own files take.
    fn check_sizes(&self) -> Result<(), String> {
        let policy = &self.policy;
        if policy.observation_len == 0 {
            return Err("field `policy.observation_len`: 0, expected at least 1".into());
        }
        check_widths("policy.hidden", &policy.hidden)?;
        let head = (policy.action_spec.n_params as u64)
            .checked_mul(2)
            .and_then(|p| p.checked_add(policy.action_spec.n_choices.unwrap_or(0) as u64))
            .filter(|&w| w >= 1)
            .ok_or("field `policy.action_spec`: no choices and no parameters, or too many")?;
        let mut params = mlp_params(policy.observation_len as u64, &policy.hidden, head);
        if let Some(training) = &self.training {
            training
                .config
                .validate()
                .map_err(|e| format!("field `training.config`: {e}"))?;
            if training.config.actor_hidden != policy.hidden {
                return Err(format!(
                    "field `training.config.actor_hidden`: {:?}, but the policy's hidden layers are {:?}",
                    training.config.actor_hidden, policy.hidden
                ));
            }
            // The critic sees at least the global state.
            params = params.and_then(|p| {
                p.checked_add(mlp_params(
                    training.global_state_len as u64,
                    &training.config.critic_hidden,
                    1,
                )?)
            });
        }
        match params {
            Some(p) if p.saturating_mul(4) <= self.tensors_len => Ok(()),
            _ => Err(format!(
                "states networks of {} parameters, more than its tensor file of {} bytes holds \
                 (edited sizes?)",
                params.map_or("too many".to_string(), |p| p.to_string()),
                self.tensors_len
            )),
        }
    }

    /// Reads and verifies the tensor file.
    ///
    /// # Errors
    /// A missing file, or one whose length or CRC-32 differs from the JSON's (corruption).
    pub fn tensors(&self, dir: &Path) -> Result<HashMap<String, Tensor>, LearnError> {
        if self.tensors_file.contains('/') || self.tensors_file.contains("..") {
            return Err(LearnError::checkpoint(
                dir,
                format!(
                    "tensors_file `{}` is not a plain file name",
                    self.tensors_file
                ),
            ));
        }
        let path = dir.join(&self.tensors_file);
        let bytes = std::fs::read(&path)
            .map_err(|e| LearnError::checkpoint(&path, format!("cannot be read: {e}")))?;
        if bytes.len() as u64 != self.tensors_len || crc32fast::hash(&bytes) != self.tensors_crc32 {
            return Err(LearnError::checkpoint(
                &path,
                "is corrupt: its length or CRC-32 differs from the one in checkpoint.json",
            ));
        }
        let tensors = Tensor::read_safetensors(&path).map_err(|e| {
            LearnError::checkpoint(&path, format!("is not a safetensors file: {e}"))
        })?;
        Ok(tensors.into_iter().collect())
    }
}

/// The crash-safety test's hook: with `HRL_FAULT_INJECT=NAME:K` in the environment, the
/// process aborts (as a kill would stop it, no destructor or flush running) the `K`-th time
/// it reaches the point `NAME` of a checkpoint write (`tensors_written`: the tensor file's
/// temporary is complete but not renamed; `tensors_renamed`: the new tensor file is in place,
/// the JSON still names the old one; `json_renamed`: the JSON names the new file, the old one
/// is not yet removed). Without the variable it costs one lookup per checkpoint.
fn fault_point(name: &str) {
    use std::sync::atomic::{AtomicU64, Ordering};
    static REACHED: AtomicU64 = AtomicU64::new(0);
    let Ok(spec) = std::env::var("HRL_FAULT_INJECT") else {
        return;
    };
    let Some((point, nth)) = spec.split_once(':') else {
        return;
    };
    if point == name
        && let Ok(nth) = nth.parse::<u64>()
        && REACHED.fetch_add(1, Ordering::SeqCst) + 1 == nth
    {
        std::process::abort();
    }
}

/// Hidden widths as a training config bounds them.
fn check_widths(name: &str, widths: &[usize]) -> Result<(), String> {
    if widths.is_empty() || widths.len() > 64 || widths.iter().any(|w| *w == 0 || *w > 1 << 16) {
        return Err(format!(
            "field `{name}`: {widths:?}, expected 1 to 64 layers, each 1..=65536 wide"
        ));
    }
    Ok(())
}

/// Weights and biases of a fully connected network, `None` on overflow.
fn mlp_params(input: u64, hidden: &[usize], output: u64) -> Option<u64> {
    let mut total = 0u64;
    let mut width = input;
    for next in hidden
        .iter()
        .map(|&h| h as u64)
        .chain(std::iter::once(output))
    {
        total = total.checked_add(width.checked_add(1)?.checked_mul(next)?)?;
        width = next;
    }
    Some(total)
}

/// The variables of `vs` as `prefix.NAME` tensors on the CPU.
pub(crate) fn var_tensors(vs: &nn::VarStore, prefix: &str) -> Vec<(String, Tensor)> {
    let mut vars: Vec<(String, Tensor)> = vs
        .variables()
        .into_iter()
        .map(|(name, t)| (format!("{prefix}.{name}"), t.to_device(tch::Device::Cpu)))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars
}

/// Copies `prefix.NAME` tensors into the variables of `vs`.
pub(crate) fn load_vars(
    vs: &mut nn::VarStore,
    prefix: &str,
    tensors: &HashMap<String, Tensor>,
) -> Result<(), String> {
    for (name, mut var) in vs.variables() {
        let key = format!("{prefix}.{name}");
        let src = tensors
            .get(&key)
            .ok_or_else(|| format!("missing tensor `{key}`"))?;
        if src.size() != var.size() {
            return Err(format!(
                "tensor `{key}` has shape {:?}, expected {:?} (another network size?)",
                src.size(),
                var.size()
            ));
        }
        tch::no_grad(|| var.f_copy_(src)).map_err(|e| format!("tensor `{key}`: {e}"))?;
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically (a temporary file in the same directory, synced, then
/// renamed over `path`).
///
/// # Errors
/// The file cannot be written.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), LearnError> {
    let tmp = tmp_path(path);
    let written = std::fs::File::create(&tmp)
        .and_then(|mut file| {
            file.write_all(bytes)?;
            file.sync_all()
        })
        .map_err(|e| LearnError::io(&tmp, e))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| LearnError::io(path, e)));
    if written.is_err() {
        // A half-written temporary (a full disk) must not stay behind and keep the disk full.
        let _ = std::fs::remove_file(&tmp);
    } else {
        sync_parent(path);
    }
    written
}

/// Makes a rename in `path`'s folder durable (Unix: the folder synced; elsewhere, and where
/// the folder cannot be opened, nothing).
fn sync_parent(path: &Path) {
    #[cfg(unix)]
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(dir) = std::fs::File::open(dir)
    {
        let _ = dir.sync_all();
    }
    #[cfg(not(unix))]
    let _ = path;
}

/// Whether `file` is a temporary of [`tmp_path`] (`NAME.tmpPID`) for `NAME` starting with
/// `prefix`.
fn is_temporary(file: &str, prefix: &str) -> bool {
    file.starts_with(prefix)
        && file
            .rsplit_once(".tmp")
            .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}

/// Removes from `dir` the tensor files other than `keep` and the temporaries that an
/// interrupted write (a kill, a full disk) of tensors, checkpoint JSON or curve left behind.
pub(crate) fn remove_stale(dir: &Path, keep: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        let old_tensors =
            file.starts_with("tensors-") && file.ends_with(".safetensors") && file != keep;
        let temporary = ["tensors-", JSON_NAME, "curve.jsonl"]
            .iter()
            .any(|prefix| is_temporary(&file, prefix));
        if old_tensors || temporary {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

/// Writes a checkpoint into `dir` (created if missing), atomically.
pub(crate) fn save(
    dir: &Path,
    policy: &PolicyMeta,
    training: Option<&TrainingState>,
    meta: &serde_json::Value,
    tensors: &[(String, Tensor)],
    update: u64,
) -> Result<(), LearnError> {
    std::fs::create_dir_all(dir).map_err(|e| LearnError::io(dir, e))?;
    let name = format!("tensors-{update:09}.safetensors");
    let path = dir.join(&name);
    let tmp = tmp_path(&path);
    let written = Tensor::write_safetensors(tensors, &tmp)
        .map_err(LearnError::from)
        .and_then(|()| std::fs::read(&tmp).map_err(|e| LearnError::io(&tmp, e)))
        .and_then(|bytes| {
            std::fs::File::open(&tmp)
                .and_then(|f| f.sync_all())
                .map_err(|e| LearnError::io(&tmp, e))?;
            fault_point("tensors_written");
            std::fs::rename(&tmp, &path).map_err(|e| LearnError::io(&path, e))?;
            fault_point("tensors_renamed");
            Ok(bytes)
        });
    let bytes = match written {
        Ok(bytes) => bytes,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let ckpt = Checkpoint {
        format: FORMAT.into(),
        version: VERSION,
        tensors_file: name.clone(),
        tensors_len: bytes.len() as u64,
        tensors_crc32: crc32fast::hash(&bytes),
        policy: policy.clone(),
        meta: meta.clone(),
        training: training.cloned(),
    };
    let json = serde_json::to_vec_pretty(&ckpt).map_err(|e| LearnError::io(dir, e.into()))?;
    write_atomically(&dir.join(JSON_NAME), &json)?;
    fault_point("json_renamed");
    // Older tensor files are no longer referenced; temporaries of interrupted writes are dead.
    remove_stale(dir, &name);
    if let Some(run_dir) = dir.parent() {
        remove_stale_curve_temporaries(run_dir);
    }
    Ok(())
}

/// Removes the temporaries of interrupted curve rewrites (`curve.jsonl.tmpPID`) from a run
/// folder.
fn remove_stale_curve_temporaries(run_dir: &Path) {
    let Ok(entries) = std::fs::read_dir(run_dir) else {
        return;
    };
    for entry in entries.flatten() {
        if is_temporary(&entry.file_name().to_string_lossy(), "curve.jsonl") {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Writes a policy-only checkpoint of the actor `prefix.*` tensors found in `tensors`.
pub(crate) fn save_policy(
    dir: &Path,
    policy: &PolicyMeta,
    meta: &serde_json::Value,
    tensors: &[(String, Tensor)],
) -> Result<(), LearnError> {
    save(dir, policy, None, meta, tensors, 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interrupted_writes_leave_no_temporaries() {
        let dir = std::env::temp_dir().join(format!("hrl-ckpt-tmp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("checkpoint")).unwrap();
        // A write that fails at the rename (the target is a folder) removes its temporary.
        let target = dir.join("checkpoint").join(JSON_NAME);
        std::fs::create_dir_all(&target).unwrap();
        assert!(write_atomically(&target, b"{}").is_err());
        assert!(!tmp_path(&target).exists(), "the temporary stayed behind");
        std::fs::remove_dir_all(&target).unwrap();
        write_atomically(&target, b"{}").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"{}");
        // Leftovers of killed writes (other process ids) go at the next checkpoint; what is
        // referenced, and files that only look alike, stay.
        let ckpt = dir.join("checkpoint");
        for stale in [
            "tensors-000000010.safetensors.tmp4242",
            "checkpoint.json.tmp17",
            "tensors-000000005.safetensors",
        ] {
            std::fs::write(ckpt.join(stale), b"x").unwrap();
        }
        for kept in [
            "tensors-000000010.safetensors",
            "notes.tmp",
            "checkpoint.json.tmpx",
        ] {
            std::fs::write(ckpt.join(kept), b"x").unwrap();
        }
        std::fs::write(dir.join("curve.jsonl.tmp99"), b"x").unwrap();
        std::fs::write(dir.join("curve.jsonl"), b"").unwrap();
        remove_stale(&ckpt, "tensors-000000010.safetensors");
        remove_stale_curve_temporaries(&dir);
        let mut left: Vec<String> = std::fs::read_dir(&ckpt)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                "checkpoint.json",
                "checkpoint.json.tmpx",
                "notes.tmp",
                "tensors-000000010.safetensors"
            ]
        );
        assert!(!dir.join("curve.jsonl.tmp99").exists());
        assert!(dir.join("curve.jsonl").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
