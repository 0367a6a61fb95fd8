//! Trained policies for inference: a plain-data snapshot of the actor (shareable between
//! threads, savable as a policy-only checkpoint) and [`TrainedPolicy`], the
//! [`hrl_core::Policy`] that runs it.

use std::path::Path;

use hrl_core::{ActionSpec, HybridAction, Policy};
use rand::RngCore;
use tch::nn::{self, Module};
use tch::{Device, Tensor};

use crate::LearnError;
use crate::checkpoint::{self, Checkpoint, PolicyMeta};
use crate::dist::{ActionDist, RowParams, head_width};
use crate::nets::{Init, Mlp, matrix, to_vec};

/// The actor's weights as plain data (`Send + Sync`), with what inference needs to know.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicySnapshot {
    /// Observation length, action, network shape.
    pub policy: PolicyMeta,
    /// Metadata from training (e.g. scheme, layout).
    pub meta: serde_json::Value,
    tensors: Vec<(String, Vec<i64>, Vec<f32>)>,
}

impl PolicySnapshot {
    pub(crate) fn from_var_store(
        policy: PolicyMeta,
        vs: &nn::VarStore,
    ) -> Result<Self, LearnError> {
        let mut tensors = Vec::new();
        for (name, t) in checkpoint::var_tensors(vs, "actor") {
            tensors.push((name, t.size(), to_vec(&t)?));
        }
        Ok(Self {
            policy,
            meta: serde_json::Value::Null,
            tensors,
        })
    }

    /// Reads the actor of the checkpoint in `dir` (a training or a policy-only checkpoint).
    ///
    /// # Errors
    /// A missing, corrupt or foreign checkpoint, described.
    pub fn load(dir: &Path) -> Result<Self, LearnError> {
        let ckpt = Checkpoint::load(dir)?;
        let all = ckpt.tensors(dir)?;
        let mut tensors = Vec::new();
        let mut names: Vec<&String> = all.keys().filter(|k| k.starts_with("actor.")).collect();
        names.sort();
        for name in names {
            let t = &all[name];
            let data = to_vec(t)
                .map_err(|e| LearnError::checkpoint(dir, format!("tensor `{name}`: {e}")))?;
            tensors.push((name.clone(), t.size(), data));
        }
        let snapshot = Self {
            policy: ckpt.policy,
            meta: ckpt.meta,
            tensors,
        };
        // Building the network checks that every tensor is there with its shape.
        TrainedPolicy::new(&snapshot, true)
            .map_err(|e| LearnError::checkpoint(dir, e.to_string()))?;
        Ok(snapshot)
    }

    /// Writes a policy-only checkpoint (the actor and what inference needs) into `dir`.
    ///
    /// # Errors
    /// The files cannot be written.
    pub fn save(&self, dir: &Path) -> Result<(), LearnError> {
        let tensors: Vec<(String, Tensor)> = self
            .tensors
            .iter()
            .map(|(name, size, data)| {
                (name.clone(), Tensor::from_slice(data).view(size.as_slice()))
            })
            .collect();
        checkpoint::save_policy(dir, &self.policy, &self.meta, &tensors)
    }

    /// Checks that the policy fits an environment with these observation and action sizes.
    ///
    /// # Errors
    /// A mismatch, described.
    pub fn check_compatible(
        &self,
        observation_len: usize,
        spec: &ActionSpec,
    ) -> Result<(), LearnError> {
        if self.policy.observation_len != observation_len || self.policy.action_spec != *spec {
            return Err(LearnError::EnvMismatch(format!(
                "the policy was trained on observations of length {} with actions {:?}; this \
                 environment has observations of length {observation_len} and actions {spec:?} \
                 (another layout or scheme?)",
                self.policy.observation_len, self.policy.action_spec
            )));
        }
        Ok(())
    }
}

/// A trained actor as a [`Policy`]: one batched forward pass per call on the CPU, then the
/// most likely action (`deterministic`, for evaluation) or a sample.
#[derive(Debug)]
pub struct TrainedPolicy {
    _vs: nn::VarStore,
    actor: Mlp,
    meta: PolicyMeta,
    deterministic: bool,
}

impl TrainedPolicy {
    /// Builds the actor of `snapshot` on the CPU.
    ///
    /// # Errors
    /// A snapshot whose tensors do not fit its network shape.
    pub fn new(snapshot: &PolicySnapshot, deterministic: bool) -> Result<Self, LearnError> {
        let meta = snapshot.policy.clone();
        let mut vs = nn::VarStore::new(Device::Cpu);
        let actor = Mlp::new(
            &vs.root(),
            meta.observation_len,
            &meta.hidden,
            head_width(&meta.action_spec),
            meta.activation,
            // The weights are replaced by the snapshot's.
            Init {
                weights: crate::WeightInit::Orthogonal,
                out_gain: 0.01,
                seed: 0,
            },
        );
        let tensors = snapshot
            .tensors
            .iter()
            .map(|(name, size, data)| {
                (name.clone(), Tensor::from_slice(data).view(size.as_slice()))
            })
            .collect();
        checkpoint::load_vars(&mut vs, "actor", &tensors).map_err(LearnError::EnvMismatch)?;
        Ok(Self {
            _vs: vs,
            actor,
            meta,
            deterministic,
        })
    }

    /// What the policy was trained for.
    pub fn meta(&self) -> &PolicyMeta {
        &self.meta
    }
}

impl TrainedPolicy {
    /// The batch's actions; `available` (`n_choices` flags per row, or empty) masks indices
    /// when the actor learned with masks.
    fn act_rows(
        &mut self,
        observations: &[f32],
        available: &[bool],
        rng: &mut dyn RngCore,
        out: &mut [HybridAction],
    ) {
        let rows = out.len();
        let len = self.meta.observation_len;
        assert_eq!(
            observations.len(),
            rows * len,
            "{rows} observations of length {len} expected"
        );
        if rows == 0 {
            return;
        }
        let spec = self.meta.action_spec;
        let (k, p) = (spec.n_choices.unwrap_or(0), spec.n_params);
        let mask = self.meta.mask_indices && k > 0 && available.len() == rows * k;
        let params = tch::no_grad(|| -> Result<_, tch::TchError> {
            let output = self
                .actor
                .forward(&matrix(observations, rows, len, Device::Cpu));
            let mut dist = ActionDist::from_output(&output, &spec, self.meta.param_dist);
            if mask {
                dist = dist.masked(&Tensor::from_slice(available).view([rows as i64, k as i64]));
            }
            let logits = match &dist.logits {
                Some(l) => to_vec(l)?,
                None => Vec::new(),
            };
            Ok((logits, to_vec(&dist.first)?, to_vec(&dist.second)?))
        });
        let Ok((logits, first, second)) = params else {
            // Only reachable if libtorch fails on a CPU float tensor; act safely.
            for action in out {
                *action = HybridAction::new(0, vec![0.5; p]);
            }
            return;
        };
        for (r, action) in out.iter_mut().enumerate() {
            RowParams {
                kind: self.meta.param_dist,
                logits: &logits[r * k..(r + 1) * k],
                first: &first[r * p..(r + 1) * p],
                second: &second[r * p..(r + 1) * p],
            }
            .choose(self.deterministic, rng, action);
        }
    }
}

impl Policy for TrainedPolicy {
    fn act(
        &mut self,
        _agent_idx: usize,
        observation: &[f32],
        spec: &ActionSpec,
        rng: &mut dyn RngCore,
    ) -> HybridAction {
        let mut out = [HybridAction::default()];
        self.act_batch(observation, spec, rng, &mut out);
        let [action] = out;
        action
    }

    /// # Panics
    /// When `observations` are not `out.len()` observations of the length the policy was
    /// trained on (check with [`PolicySnapshot::check_compatible`] first).
    fn act_batch(
        &mut self,
        observations: &[f32],
        _spec: &ActionSpec,
        rng: &mut dyn RngCore,
        out: &mut [HybridAction],
    ) {
        self.act_rows(observations, &[], rng, out);
    }

    /// Masks the unavailable indices when the actor learned with masks
    /// ([`MappoConfig::mask_indices`](crate::MappoConfig::mask_indices)); the same as
    /// [`act_batch`](Policy::act_batch) otherwise.
    ///
    /// # Panics
    /// As [`act_batch`](Policy::act_batch).
    fn act_batch_masked(
        &mut self,
        observations: &[f32],
        available: &[bool],
        _spec: &ActionSpec,
        rng: &mut dyn RngCore,
        out: &mut [HybridAction],
    ) {
        self.act_rows(observations, available, rng, out);
    }
}
