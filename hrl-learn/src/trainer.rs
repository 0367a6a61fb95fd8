//! MAPPO: parallel rollouts with batched inference, GAE, and the clipped PPO update of a
//! parameter-shared actor and a centralised critic.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hrl_core::{ActionSpec, CollisionWith, Event, HybridAction, MultiAgentEnv};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::adam::Adam;
use crate::checkpoint::{self, Checkpoint, Counters, PolicyMeta, TrainingState};
use crate::curve::{self, CurveRow};
use crate::dist::{ActionDist, RowParams, head_width};
use crate::gae::{StepEnd, gae};
use crate::nets::{Init, Mlp, TorchThreads, matrix, to_vec};
use crate::seeds::{self, mix};
use crate::{LearnError, MappoConfig, ValueNorm, WeightInit};

/// Called after every update (progress bars, loggers): a cold, configurable edge, so `dyn`.
pub trait TrainObserver {
    /// The row just added to the curve.
    fn on_update(&mut self, row: &CurveRow, config: &MappoConfig);
    /// Training stopped (finished or failed).
    fn on_finish(&mut self) {}
}

/// An observer that does nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Quiet;

impl TrainObserver for Quiet {
    fn on_update(&mut self, _row: &CurveRow, _config: &MappoConfig) {}
}

/// Where a training run writes: `curve.jsonl`, `curve.svg` and `checkpoint/`.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// A run directory at `root` (created when training starts).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }
    /// The directory.
    pub fn root(&self) -> &Path {
        &self.root
    }
    /// The curve, one JSON row per update.
    pub fn curve(&self) -> PathBuf {
        self.root.join("curve.jsonl")
    }
    /// The curve's plot.
    pub fn plot(&self) -> PathBuf {
        self.root.join("curve.svg")
    }
    /// The latest checkpoint.
    pub fn checkpoint(&self) -> PathBuf {
        self.root.join("checkpoint")
    }
}

/// One environment copy with its episode bookkeeping.
struct Slot<E> {
    env: E,
    episode_idx: u64,
    episode_return: Vec<f64>,
    episode_len: usize,
    episode_collisions: usize,
}

/// Statistics of the episodes that ended in one rollout.
#[derive(Debug, Default)]
struct EpisodeStats {
    returns: Vec<f64>,
    normalized: Vec<f64>,
    successes: Vec<bool>,
    collisions: Vec<usize>,
    lengths: Vec<usize>,
    /// Active decisions with an index hint, and how many of them chose the hinted index.
    hinted: u64,
    agreed: u64,
}

/// The rollout of one update (from [`Mappo::collect`]), flattened sample-major: sample
/// `s = (t · n_envs + e) · n_agents + a`.
#[derive(Debug, Default)]
pub struct Rollout {
    stats: EpisodeStats,
    obs: Vec<f32>,
    critic_in: Vec<f32>,
    index: Vec<i64>,
    params: Vec<f32>,
    log_prob: Vec<f32>,
    /// The index's part of `log_prob` (empty without a discrete part).
    index_log_prob: Vec<f32>,
    /// The continuous parameters' part of `log_prob`.
    params_log_prob: Vec<f32>,
    /// Which indices were available per sample (`n_choices` flags each; empty without
    /// [`MappoConfig::mask_indices`]).
    available: Vec<bool>,
    /// The rollout policy's raw head output per sample (for the KL penalty; empty without).
    dist_in: Vec<f32>,
    value_raw: Vec<f32>,
    value: Vec<f32>,
    reward: Vec<f32>,
    end: Vec<StepEnd>,
    active: Vec<f32>,
}

/// MAPPO on environments of type `E`.
pub struct Mappo<E> {
    config: MappoConfig,
    device: Device,
    spec: ActionSpec,
    n_agents: usize,
    obs_len: usize,
    state_len: usize,
    actor_vs: nn::VarStore,
    actor: Mlp,
    critic_vs: nn::VarStore,
    critic: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    value_norm: ValueNorm,
    kl_coef: f64,
    slots: Vec<Slot<E>>,
    counters: Counters,
    meta: serde_json::Value,
}

impl<E> std::fmt::Debug for Mappo<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mappo")
            .field("config", &self.config)
            .field("spec", &self.spec)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl<E: MultiAgentEnv + Send> Mappo<E> {
    /// A new learner on `config.n_envs` environments from `make_env(env_idx)`; `meta` is
    /// stored in checkpoints for whoever loads them (e.g. the scheme and layout).
    ///
    /// # Errors
    /// Invalid settings, environments that disagree on their sizes, or an unavailable device.
    pub fn new(
        config: MappoConfig,
        mut make_env: impl FnMut(usize) -> Result<E, LearnError>,
        meta: serde_json::Value,
    ) -> Result<Self, LearnError> {
        config.validate()?;
        crate::retain_freed_memory();
        let device = config.device.device()?;
        let mut slots = Vec::with_capacity(config.n_envs);
        for e in 0..config.n_envs {
            let env = make_env(e)?;
            slots.push(Slot {
                episode_return: vec![0.0; env.n_agents()],
                env,
                episode_idx: 0,
                episode_len: 0,
                episode_collisions: 0,
            });
        }
        let first = &slots[0].env;
        let (spec, n_agents) = (first.action_spec(), first.n_agents());
        let (obs_len, state_len) = (first.observation_len(), first.global_state_len());
        if n_agents == 0 || obs_len == 0 {
            return Err(LearnError::EnvMismatch(format!(
                "{n_agents} agents with observations of length {obs_len}, expected at least one of each"
            )));
        }
        for (e, slot) in slots.iter().enumerate() {
            let env = &slot.env;
            if env.action_spec() != spec
                || env.n_agents() != n_agents
                || env.observation_len() != obs_len
                || env.global_state_len() != state_len
            {
                return Err(LearnError::EnvMismatch(format!(
                    "environment copy {e} differs from copy 0 in its agents, observation, state or action sizes"
                )));
            }
        }
        let actor_vs = nn::VarStore::new(device);
        let actor = Mlp::new(
            &actor_vs.root(),
            obs_len,
            &config.actor_hidden,
            head_width(&spec),
            config.activation,
            Init {
                weights: config.weight_init,
                out_gain: 0.01,
                seed: mix(config.seed, &[seeds::ACTOR_INIT]),
            },
        );
        let critic_vs = nn::VarStore::new(device);
        let critic = Mlp::new(
            &critic_vs.root(),
            critic_width(&config, state_len, n_agents, &spec),
            &config.critic_hidden,
            1,
            config.activation,
            Init {
                weights: config.weight_init,
                out_gain: match config.weight_init {
                    WeightInit::Orthogonal => 1.0,
                    WeightInit::Normc => 0.01,
                },
                seed: mix(config.seed, &[seeds::CRITIC_INIT]),
            },
        );
        let named = |vs: &nn::VarStore| vs.variables().into_iter().collect::<Vec<_>>();
        let actor_opt = Adam::new(named(&actor_vs), config.actor_lr, config.adam_eps);
        let critic_opt = Adam::new(named(&critic_vs), config.critic_lr, config.adam_eps);
        Ok(Self {
            value_norm: ValueNorm::new(config.value_norm_beta),
            kl_coef: config.kl_coef,
            config,
            device,
            spec,
            n_agents,
            obs_len,
            state_len,
            actor_vs,
            actor,
            critic_vs,
            critic,
            actor_opt,
            critic_opt,
            slots,
            counters: Counters::default(),
            meta,
        })
    }

    /// Continues the run saved in the checkpoint directory `dir`, on environments from
    /// `make_env`; `total_steps` (when given) replaces the saved step budget.
    ///
    /// # Errors
    /// A missing, corrupt or mismatched checkpoint (one that holds no training state, or was
    /// made for environments of other sizes), described.
    pub fn resume(
        dir: &Path,
        make_env: impl FnMut(usize) -> Result<E, LearnError>,
        total_steps: Option<u64>,
    ) -> Result<Self, LearnError> {
        let ckpt = Checkpoint::load(dir)?;
        let training = ckpt.training.clone().ok_or_else(|| {
            LearnError::checkpoint(
                dir,
                "holds a policy only (no training state), so it cannot be resumed",
            )
        })?;
        let mut config = training.config.clone();
        if let Some(steps) = total_steps {
            config.total_steps = steps;
        }
        let mut learner = Self::new(config, make_env, ckpt.meta.clone())?;
        if learner.n_agents != training.n_agents
            || learner.state_len != training.global_state_len
            || learner.obs_len != ckpt.policy.observation_len
            || learner.spec != ckpt.policy.action_spec
        {
            return Err(LearnError::checkpoint(
                dir,
                format!(
                    "made for {} agents, observations of {}, states of {} and actions {:?}; \
                     this environment has {}, {}, {} and {:?}",
                    training.n_agents,
                    ckpt.policy.observation_len,
                    training.global_state_len,
                    ckpt.policy.action_spec,
                    learner.n_agents,
                    learner.obs_len,
                    learner.state_len,
                    learner.spec
                ),
            ));
        }
        let tensors = ckpt.tensors(dir)?;
        let bad = |reason: String| LearnError::checkpoint(dir, reason);
        checkpoint::load_vars(&mut learner.actor_vs, "actor", &tensors).map_err(bad)?;
        checkpoint::load_vars(&mut learner.critic_vs, "critic", &tensors).map_err(bad)?;
        learner
            .actor_opt
            .load_state("actor_adam", &tensors)
            .map_err(bad)?;
        learner
            .critic_opt
            .load_state("critic_adam", &tensors)
            .map_err(bad)?;
        learner.value_norm = training.value_norm;
        if let Some(kl_coef) = training.kl_coef {
            learner.kl_coef = kl_coef;
        }
        learner.counters = training.counters;
        Ok(learner)
    }

    /// The settings.
    pub fn config(&self) -> &MappoConfig {
        &self.config
    }

    /// The counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The value normaliser.
    pub fn value_norm(&self) -> &ValueNorm {
        &self.value_norm
    }

    /// What inference needs to know about the actor.
    pub fn policy_meta(&self) -> PolicyMeta {
        PolicyMeta {
            observation_len: self.obs_len,
            action_spec: self.spec,
            hidden: self.config.actor_hidden.clone(),
            activation: self.config.activation,
            param_dist: self.config.param_dist,
            mask_indices: self.config.mask_indices,
        }
    }

    /// The current actor as plain data, for [`TrainedPolicy`](crate::TrainedPolicy).
    ///
    /// # Errors
    /// libtorch failed to copy the weights.
    pub fn snapshot(&self) -> Result<crate::PolicySnapshot, LearnError> {
        crate::PolicySnapshot::from_var_store(self.policy_meta(), &self.actor_vs)
    }

    /// Writes a checkpoint (training state and policy) into `dir`, atomically.
    ///
    /// # Errors
    /// The files cannot be written.
    pub fn save(&self, dir: &Path) -> Result<(), LearnError> {
        let mut tensors = checkpoint::var_tensors(&self.actor_vs, "actor");
        tensors.extend(checkpoint::var_tensors(&self.critic_vs, "critic"));
        tensors.extend(self.actor_opt.state("actor_adam"));
        tensors.extend(self.critic_opt.state("critic_adam"));
        let training = TrainingState {
            config: self.config.clone(),
            n_agents: self.n_agents,
            global_state_len: self.state_len,
            counters: self.counters,
            value_norm: self.value_norm.clone(),
            kl_coef: (self.config.kl_coef > 0.0).then_some(self.kl_coef),
        };
        checkpoint::save(
            dir,
            &self.policy_meta(),
            Some(&training),
            &self.meta,
            &tensors,
            self.counters.updates,
        )
    }

    /// Trains until `config.total_steps`, writing the curve, checkpoints (every
    /// `checkpoint_every` updates and at the end) and the plot into `run` when given.
    /// A resumed learner first drops the curve rows after its checkpoint.
    ///
    /// # Errors
    /// An environment error, or files that cannot be written.
    pub fn train(
        &mut self,
        run: Option<&RunDir>,
        observer: &mut dyn TrainObserver,
    ) -> Result<(), LearnError> {
        if let Some(run) = run {
            std::fs::create_dir_all(run.root()).map_err(|e| LearnError::io(run.root(), e))?;
            curve::truncate_curve(&run.curve(), self.counters.updates)?;
        }
        let result = self.train_loop(run, observer);
        observer.on_finish();
        result
    }

    fn train_loop(
        &mut self,
        run: Option<&RunDir>,
        observer: &mut dyn TrainObserver,
    ) -> Result<(), LearnError> {
        while self.counters.env_steps < self.config.total_steps {
            let row = self.update()?;
            if let Some(run) = run {
                curve::append_row(&run.curve(), &row)?;
                let every = self.config.checkpoint_every;
                let last = self.counters.env_steps >= self.config.total_steps;
                if last || (every > 0 && self.counters.updates % every == 0) {
                    self.save(&run.checkpoint())?;
                }
            }
            observer.on_update(&row, &self.config);
        }
        if let Some(run) = run {
            if self.counters.updates == 0 {
                self.save(&run.checkpoint())?;
            }
            let rows = curve::read_curve(&run.curve())?;
            curve::plot_curves(&run.plot(), "training curve", &[("MAPPO".into(), rows)])?;
        }
        Ok(())
    }

    /// One rollout of `steps_per_update` environment steps and one PPO update on it.
    ///
    /// # Errors
    /// An environment error (e.g. a rejected action).
    pub fn update(&mut self) -> Result<CurveRow, LearnError> {
        let started = Instant::now();
        let batch = self.collect()?;
        let losses = self.learn_losses(&batch)?;
        let stats = batch.stats;
        let steps = self.config.steps_per_update as u64;
        self.counters.updates += 1;
        self.counters.env_steps += steps;
        self.counters.episodes += stats.returns.len() as u64;
        let elapsed = started.elapsed().as_secs_f64();
        self.counters.wall_time_s += elapsed;
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let has_index = self.spec.n_choices.is_some();
        let index_agreement = (stats.hinted > 0).then(|| stats.agreed as f64 / stats.hinted as f64);
        let success: Vec<f64> = stats
            .successes
            .iter()
            .map(|s| f64::from(u8::from(*s)))
            .collect();
        let collisions: Vec<f64> = stats.collisions.iter().map(|c| *c as f64).collect();
        let lengths: Vec<f64> = stats.lengths.iter().map(|c| *c as f64).collect();
        Ok(CurveRow {
            update: self.counters.updates,
            env_steps: self.counters.env_steps,
            wall_time_s: self.counters.wall_time_s,
            episodes: stats.returns.len() as u64,
            mean_reward: mean(&stats.returns),
            mean_normalized_reward: mean(&stats.normalized),
            success_rate: mean(&success),
            collisions_per_episode: mean(&collisions),
            mean_episode_len: mean(&lengths),
            policy_loss: losses.policy_loss,
            value_loss: losses.value_loss,
            entropy: losses.entropy,
            index_entropy: self
                .spec
                .n_choices
                .is_some()
                .then_some(losses.index_entropy),
            approx_kl: losses.approx_kl,
            clip_fraction: losses.clip_fraction,
            first_minibatch_ratio_dev: losses.first_ratio_dev,
            actor_grad_norm: losses.actor_grad_norm,
            critic_grad_norm: losses.critic_grad_norm,
            params_entropy: Some(losses.params_entropy),
            params_approx_kl: Some(losses.params_approx_kl),
            params_clip_fraction: Some(losses.params_clip_fraction),
            index_approx_kl: has_index.then_some(losses.index_approx_kl),
            index_clip_fraction: has_index.then_some(losses.index_clip_fraction),
            kl: (self.config.kl_coef > 0.0).then_some(losses.kl),
            kl_coef: (self.config.kl_coef > 0.0).then_some(losses.kl_coef),
            index_agreement,
            steps_per_s: steps as f64 / elapsed.max(1e-9),
        })
    }

    fn episode_seed(&self, env_idx: usize, episode_idx: u64) -> u64 {
        mix(
            self.config.seed,
            &[
                seeds::EPISODE,
                self.counters.updates,
                env_idx as u64,
                episode_idx,
            ],
        )
    }

    /// Values (de-normalised) of the critic on `critic_in` rows.
    fn values(&self, critic_in: &[f32], rows: usize) -> Result<(Vec<f32>, Vec<f32>), LearnError> {
        let width = self.critic_width();
        let raw = tch::no_grad(|| {
            self.critic
                .forward(&matrix(critic_in, rows, width, self.device))
        });
        let raw = to_vec(&raw)?;
        let value = raw
            .iter()
            .map(|v| {
                if self.config.value_norm {
                    self.value_norm.denormalize(*v)
                } else {
                    *v
                }
            })
            .collect();
        Ok((raw, value))
    }

    /// The libtorch part of rollout step `base / rows` after the actions are sampled: the
    /// critic's values of the step's critic inputs and the log-probabilities of its sampled
    /// actions under `dist`, written into `batch`.
    fn rollout_torch_part(
        &self,
        batch: &mut Rollout,
        dist: &ActionDist,
        base: usize,
        rows: usize,
    ) -> Result<(), LearnError> {
        let (width, n_params) = (self.critic_width(), self.spec.n_params);
        let (raw, value) =
            self.values(&batch.critic_in[base * width..(base + rows) * width], rows)?;
        batch.value_raw[base..base + rows].copy_from_slice(&raw);
        batch.value[base..base + rows].copy_from_slice(&value);
        let (params_lp, index_lp) = tch::no_grad(|| -> Result<_, LearnError> {
            let index = Tensor::from_slice(&batch.index[base..base + rows]).to_device(self.device);
            let params = matrix(
                &batch.params[base * n_params..(base + rows) * n_params],
                rows,
                n_params,
                self.device,
            );
            let index_lp = dist
                .index_log_prob(&index)
                .map(|t| to_vec(&t))
                .transpose()?;
            Ok((to_vec(&dist.params_log_prob(&params))?, index_lp))
        })?;
        // The joint log-density is the parts' f32 sum, as the tensor sum would give.
        batch.params_log_prob[base..base + rows].copy_from_slice(&params_lp);
        match &index_lp {
            Some(index_lp) => {
                batch.index_log_prob[base..base + rows].copy_from_slice(index_lp);
                for (i, out) in batch.log_prob[base..base + rows].iter_mut().enumerate() {
                    *out = params_lp[i] + index_lp[i];
                }
            }
            None => batch.log_prob[base..base + rows].copy_from_slice(&params_lp),
        }
        Ok(())
    }

    /// Width of one critic input row.
    fn critic_width(&self) -> usize {
        critic_width(&self.config, self.state_len, self.n_agents, &self.spec)
    }

    /// Writes the teammates' actions of one environment copy (`actions`, one per agent) into
    /// its `n_agents` critic rows `out`, after the state and the one-hot agent index: for each
    /// other agent in order, its index one-hot and its parameters as the environment receives
    /// them. Nothing without [`MappoConfig::critic_teammate_actions`].
    fn write_teammate_actions(&self, actions: &[HybridAction], out: &mut [f32]) {
        if !self.config.critic_teammate_actions {
            return;
        }
        let width = self.critic_width();
        let (k, p) = (self.spec.n_choices.unwrap_or(0), self.spec.n_params);
        for (a, row) in out.chunks_exact_mut(width).enumerate() {
            let mut at = self.state_len + self.n_agents;
            for (j, action) in actions.iter().enumerate() {
                if j == a {
                    continue;
                }
                let slot = &mut row[at..at + k + p];
                slot.fill(0.0);
                if k > 0 {
                    slot[action.index.min(k - 1)] = 1.0;
                }
                for (x, v) in slot[k..].iter_mut().zip(&action.params) {
                    *x = *v as f32;
                }
                at += k + p;
            }
        }
    }

    fn write_critic_in(&self, env: &E, out: &mut [f32]) {
        let width = self.critic_width();
        let (first, rest) = out.split_at_mut(width);
        env.global_state(&mut first[..self.state_len]);
        first[self.state_len..].fill(0.0);
        first[self.state_len] = 1.0;
        for (a, row) in rest.chunks_exact_mut(width).enumerate() {
            row[..self.state_len].copy_from_slice(&first[..self.state_len]);
            row[self.state_len..].fill(0.0);
            row[self.state_len + a + 1] = 1.0;
        }
    }

    /// The current policy's most likely action of every agent of `env` (arg-max index, Beta
    /// modes or Gaussian means), as the environment would receive them.
    fn most_likely_actions(&self, env: &E) -> Result<Vec<HybridAction>, LearnError> {
        let (n_agents, obs_len) = (self.n_agents, self.obs_len);
        let mut obs = vec![0.0; n_agents * obs_len];
        for (a, chunk) in obs.chunks_exact_mut(obs_len).enumerate() {
            env.observe(a, chunk);
        }
        let kind = self.config.param_dist;
        let (logits, first, second) = tch::no_grad(|| -> Result<_, LearnError> {
            let out = self
                .actor
                .forward(&matrix(&obs, n_agents, obs_len, self.device));
            let dist = ActionDist::from_output(&out, &self.spec, kind);
            let logits = match &dist.logits {
                Some(l) => to_vec(l)?,
                None => Vec::new(),
            };
            Ok((logits, to_vec(&dist.first)?, to_vec(&dist.second)?))
        })?;
        let (k, p) = (self.spec.n_choices.unwrap_or(0), self.spec.n_params);
        let mut logits = logits;
        if self.config.mask_indices && k > 0 {
            let mut available = vec![true; k];
            for (a, row) in logits.chunks_exact_mut(k).enumerate() {
                env.available_indices(a, &mut available);
                for (l, ok) in row.iter_mut().zip(&available) {
                    if !ok {
                        *l = -1e9;
                    }
                }
            }
        }
        // The most likely action draws nothing; the generator is only a placeholder.
        let mut unused = ChaCha8Rng::seed_from_u64(0);
        let mut actions = vec![HybridAction::default(); n_agents];
        for (a, action) in actions.iter_mut().enumerate() {
            RowParams {
                kind,
                logits: &logits[a * k..(a + 1) * k],
                first: &first[a * p..(a + 1) * p],
                second: &second[a * p..(a + 1) * p],
            }
            .choose(true, &mut unused, action);
        }
        Ok(actions)
    }

    /// Runs the rollout of the next update: `steps_per_update` environment steps with the
    /// current policy. [`update`](Self::update) is `collect` then the PPO step on its result;
    /// the two halves are public for benchmarks.
    ///
    /// # Errors
    /// An environment error.
    pub fn collect(&mut self) -> Result<Rollout, LearnError> {
        // On one of rayon's workers, so that the thread running libtorch between the
        // environment steps is one of the pool's (two threads on two cores, not three). The
        // thread count is set here too, not only on the worker: libtorch's setter also fixes
        // this thread's MKL settings (`mkl_set_dynamic(false)`, per thread), which the update
        // that follows on this thread depends on, bit for bit.
        let _threads = TorchThreads::limit(self.config.rollout_torch_threads);
        rayon::scope(|_| self.collect_on_worker())
    }

    fn collect_on_worker(&mut self) -> Result<Rollout, LearnError> {
        let _threads = TorchThreads::limit(self.config.rollout_torch_threads);
        let (n_envs, n_agents, t_len) =
            (self.config.n_envs, self.n_agents, self.config.rollout_len());
        let rows = n_envs * n_agents;
        let width = self.critic_width();
        let (obs_len, n_params) = (self.obs_len, self.spec.n_params);
        let n_samples = t_len * rows;
        let mut batch = Rollout {
            stats: EpisodeStats::default(),
            obs: vec![0.0; n_samples * obs_len],
            critic_in: vec![0.0; n_samples * width],
            index: vec![0; n_samples],
            params: vec![0.0; n_samples * n_params],
            log_prob: vec![0.0; n_samples],
            index_log_prob: if self.spec.n_choices.is_some() {
                vec![0.0; n_samples]
            } else {
                Vec::new()
            },
            params_log_prob: vec![0.0; n_samples],
            dist_in: Vec::new(),
            available: Vec::new(),
            value_raw: vec![0.0; n_samples],
            value: vec![0.0; n_samples],
            reward: vec![0.0; n_samples],
            end: vec![StepEnd::Continues; n_samples],
            active: vec![0.0; n_samples],
        };
        let mut stats = std::mem::take(&mut batch.stats);
        // Every rollout starts fresh episodes, seeded by (seed, update, env, episode): a
        // checkpoint at an update boundary then holds everything an exact resume needs.
        for e in 0..n_envs {
            let seed = self.episode_seed(e, 0);
            let slot = &mut self.slots[e];
            slot.env.reset(seed);
            slot.episode_idx = 0;
            slot.episode_return.fill(0.0);
            slot.episode_len = 0;
            slot.episode_collisions = 0;
        }
        let mut rngs: Vec<ChaCha8Rng> = (0..n_envs)
            .map(|e| {
                ChaCha8Rng::seed_from_u64(mix(
                    self.config.seed,
                    &[seeds::ACTION_SAMPLING, self.counters.updates, e as u64],
                ))
            })
            .collect();
        // Held index draws (`index_draw_hold` > 1) come from generators of their own, so the
        // parameters' samples are those of independent draws.
        let hold = self.config.index_draw_hold;
        let mut draw_rngs: Vec<ChaCha8Rng> = (0..if hold > 1 { n_envs } else { 0 })
            .map(|e| {
                ChaCha8Rng::seed_from_u64(mix(
                    self.config.seed,
                    &[seeds::HELD_INDEX_DRAW, self.counters.updates, e as u64],
                ))
            })
            .collect();
        let mut index_draws = vec![0.0_f64; rows];
        let mut actions = vec![HybridAction::default(); rows];
        let k = self.spec.n_choices.unwrap_or(0);
        let (kind, head) = (self.config.param_dist, head_width(&self.spec));
        let keep_dist_in = self.config.kl_coef > 0.0;
        let mask = self.config.mask_indices && k > 0;
        if mask {
            batch.available = vec![true; n_samples * k];
        }
        if keep_dist_in {
            batch.dist_in = vec![0.0; n_samples * head];
        }
        for t in 0..t_len {
            let base = t * rows;
            // Observations, critic inputs and activity of every (env, agent).
            for (e, slot) in self.slots.iter().enumerate() {
                for a in 0..n_agents {
                    let s = base + e * n_agents + a;
                    slot.env
                        .observe(a, &mut batch.obs[s * obs_len..(s + 1) * obs_len]);
                    batch.active[s] = if slot.env.agent_done(a) { 0.0 } else { 1.0 };
                    if mask {
                        slot.env
                            .available_indices(a, &mut batch.available[s * k..(s + 1) * k]);
                    }
                }
                let s = base + e * n_agents;
                self.write_critic_in(
                    &slot.env,
                    &mut batch.critic_in[s * width..(s + n_agents) * width],
                );
            }
            // One batched forward of the actor and the critic for all envs × agents.
            let obs = &batch.obs[base * obs_len..(base + rows) * obs_len];
            // The rollout policy's distribution, kept for the sampled actions' log-probabilities.
            let (dist, logits, first, second) = tch::no_grad(|| -> Result<_, LearnError> {
                let out = self.actor.forward(&matrix(obs, rows, obs_len, self.device));
                if keep_dist_in {
                    batch.dist_in[base * head..(base + rows) * head]
                        .copy_from_slice(&to_vec(&out)?);
                }
                let mut dist = ActionDist::from_output(&out, &self.spec, kind);
                if mask {
                    let available =
                        Tensor::from_slice(&batch.available[base * k..(base + rows) * k])
                            .view([rows as i64, k as i64])
                            .to_device(self.device);
                    dist = dist.masked(&available);
                }
                let logits = match &dist.logits {
                    Some(l) => to_vec(l)?,
                    None => Vec::new(),
                };
                let (first, second) = (to_vec(&dist.first)?, to_vec(&dist.second)?);
                Ok((dist, logits, first, second))
            })?;
            for (e, rng) in rngs.iter_mut().enumerate() {
                let held = hold > 1;
                if held && self.slots[e].episode_len % hold == 0 {
                    for a in 0..n_agents {
                        index_draws[e * n_agents + a] = draw_rngs[e].random::<f64>();
                    }
                }
                for a in 0..n_agents {
                    let r = e * n_agents + a;
                    let row = RowParams {
                        kind,
                        logits: &logits[r * k..(r + 1) * k],
                        first: &first[r * n_params..(r + 1) * n_params],
                        second: &second[r * n_params..(r + 1) * n_params],
                    };
                    let s = base + r;
                    let raw = &mut batch.params[s * n_params..(s + 1) * n_params];
                    let draw = held.then_some(index_draws[r]);
                    row.choose_raw_with(false, draw, rng, &mut actions[r], |p, x| {
                        raw[p] = x as f32;
                    });
                    batch.index[s] = actions[r].index as i64;
                    if batch.active[s] > 0.0
                        && let Some(hint) = self.slots[e].env.index_hint(a)
                    {
                        stats.hinted += 1;
                        stats.agreed += u64::from(hint == actions[r].index);
                    }
                }
            }
            // The critic on the state (and, as configured, the teammates' sampled actions).
            for e in 0..n_envs {
                let s = base + e * n_agents;
                self.write_teammate_actions(
                    &actions[e * n_agents..(e + 1) * n_agents],
                    &mut batch.critic_in[s * width..(s + n_agents) * width],
                );
            }
            // Step every environment copy in parallel (rayon's workers) while this thread
            // runs the critic and the sampled actions' log-probabilities (libtorch), which the
            // step does not need: the same computations as one after the other, overlapped.
            let mut slots = std::mem::take(&mut self.slots);
            let mut outcomes = Vec::new();
            let torch_part = rayon::in_place_scope(|scope| {
                let (slots, outcomes, actions) = (&mut slots, &mut outcomes, &actions);
                scope.spawn(move |_| {
                    *outcomes = slots
                        .par_iter_mut()
                        .zip(actions.par_chunks(n_agents))
                        .map(|(slot, acts)| slot.env.step(acts))
                        .collect::<Vec<Result<hrl_core::StepOutcome, hrl_core::CoreError>>>();
                });
                self.rollout_torch_part(&mut batch, &dist, base, rows)
            });
            self.slots = slots;
            torch_part?;
            // Rewards and episode ends; truncated episodes bootstrap from their final state.
            let mut truncated: Vec<usize> = Vec::new();
            for (e, outcome) in outcomes.into_iter().enumerate() {
                let outcome = outcome?;
                let slot = &mut self.slots[e];
                slot.episode_len += 1;
                slot.episode_collisions += outcome
                    .events
                    .iter()
                    .filter(|ev| {
                        matches!(
                            ev,
                            Event::Collision {
                                with: CollisionWith::Agent(_) | CollisionWith::Obstacle(_),
                                ..
                            }
                        )
                    })
                    .count();
                for a in 0..n_agents {
                    let r = outcome.rewards.get(a).copied().unwrap_or(0.0);
                    batch.reward[base + e * n_agents + a] = r as f32;
                    slot.episode_return[a] += r;
                }
                let last_step = t + 1 == t_len;
                if outcome.terminated {
                    for a in 0..n_agents {
                        batch.end[base + e * n_agents + a] = StepEnd::Terminated;
                    }
                } else if outcome.truncated || last_step {
                    truncated.push(e);
                }
                if outcome.done() {
                    let mean_return = slot.episode_return.iter().sum::<f64>() / n_agents as f64;
                    stats.returns.push(mean_return);
                    if let Some((worst, best)) = slot.env.return_bounds()
                        && best > worst
                    {
                        stats
                            .normalized
                            .push((mean_return - worst) / (best - worst));
                    }
                    if let Some(done) = slot.env.task_completed() {
                        stats.successes.push(done);
                    }
                    stats.collisions.push(slot.episode_collisions);
                    stats.lengths.push(slot.episode_len);
                }
            }
            if !truncated.is_empty() {
                let mut critic_in = vec![0.0; truncated.len() * n_agents * width];
                for (i, e) in truncated.iter().enumerate() {
                    let chunk = &mut critic_in[i * n_agents * width..(i + 1) * n_agents * width];
                    self.write_critic_in(&self.slots[*e].env, chunk);
                    if self.config.critic_teammate_actions {
                        // The teammates' most likely actions in the final state.
                        let final_actions = self.most_likely_actions(&self.slots[*e].env)?;
                        self.write_teammate_actions(&final_actions, chunk);
                    }
                }
                let (_, bootstrap) = self.values(&critic_in, truncated.len() * n_agents)?;
                for (i, e) in truncated.iter().enumerate() {
                    for a in 0..n_agents {
                        batch.end[base + e * n_agents + a] =
                            StepEnd::Truncated(bootstrap[i * n_agents + a]);
                    }
                }
            }
            // New episodes where the old ones ended.
            for e in 0..n_envs {
                if batch.end[base + e * n_agents] != StepEnd::Continues && t + 1 < t_len {
                    let idx = self.slots[e].episode_idx + 1;
                    let seed = self.episode_seed(e, idx);
                    let slot = &mut self.slots[e];
                    slot.episode_idx = idx;
                    slot.env.reset(seed);
                    slot.episode_return.fill(0.0);
                    slot.episode_len = 0;
                    slot.episode_collisions = 0;
                }
            }
        }
        batch.stats = stats;
        Ok(batch)
    }

    /// The PPO step (epochs × minibatches on both networks) on `rollout`, without advancing
    /// the counters; returns the mean policy loss.
    ///
    /// # Errors
    /// libtorch failed.
    pub fn learn(&mut self, rollout: &Rollout) -> Result<f64, LearnError> {
        Ok(self.learn_losses(rollout)?.policy_loss)
    }

    fn learn_losses(&mut self, batch: &Rollout) -> Result<Losses, LearnError> {
        let _threads = TorchThreads::limit(self.config.learn_torch_threads);
        let (n_envs, n_agents, t_len) =
            (self.config.n_envs, self.n_agents, self.config.rollout_len());
        let n_samples = t_len * n_envs * n_agents;
        // GAE along each (env, agent) sequence.
        let mut advantages = vec![0.0_f32; n_samples];
        let mut returns = vec![0.0_f32; n_samples];
        let (mut r, mut v, mut ends) = (
            vec![0.0; t_len],
            vec![0.0; t_len],
            vec![StepEnd::Continues; t_len],
        );
        let (mut adv, mut ret) = (vec![0.0; t_len], vec![0.0; t_len]);
        for seq in 0..n_envs * n_agents {
            for t in 0..t_len {
                let s = t * n_envs * n_agents + seq;
                r[t] = batch.reward[s];
                v[t] = batch.value[s];
                ends[t] = batch.end[s];
            }
            gae(
                &r,
                &v,
                &ends,
                self.config.gamma,
                self.config.gae_lambda,
                &mut adv,
                &mut ret,
            );
            for t in 0..t_len {
                let s = t * n_envs * n_agents + seq;
                advantages[s] = adv[t];
                returns[s] = ret[t];
            }
        }
        let active_returns: Vec<f32> = returns
            .iter()
            .zip(&batch.active)
            .filter(|(_, m)| **m > 0.0)
            .map(|(r, _)| *r)
            .collect();
        if self.config.value_norm {
            self.value_norm.update(&active_returns);
        }
        let targets: Vec<f32> = if self.config.value_norm {
            returns
                .iter()
                .map(|r| self.value_norm.normalize(*r))
                .collect()
        } else {
            returns.clone()
        };
        if self.config.normalize_advantages {
            let (mut sum, mut sum_sq, mut n) = (0.0_f64, 0.0_f64, 0.0_f64);
            for (a, m) in advantages.iter().zip(&batch.active) {
                if *m > 0.0 {
                    sum += f64::from(*a);
                    sum_sq += f64::from(*a).powi(2);
                    n += 1.0;
                }
            }
            let mean = sum / n.max(1.0);
            let std = (sum_sq / n.max(1.0) - mean * mean).max(0.0).sqrt();
            for a in &mut advantages {
                *a = ((f64::from(*a) - mean) / (std + 1e-5)) as f32;
            }
        }
        let dev = self.device;
        let width = self.critic_width();
        let n = n_samples;
        let obs = matrix(&batch.obs, n, self.obs_len, dev);
        let critic_in = matrix(&batch.critic_in, n, width, dev);
        let index = Tensor::from_slice(&batch.index).to_device(dev);
        let params = matrix(&batch.params, n, self.spec.n_params, dev);
        let old_lp = Tensor::from_slice(&batch.log_prob).to_device(dev);
        let old_v = Tensor::from_slice(&batch.value_raw).to_device(dev);
        let targets = Tensor::from_slice(&targets).to_device(dev);
        let adv_t = Tensor::from_slice(&advantages).to_device(dev);
        let active = Tensor::from_slice(&batch.active).to_device(dev);

        let mut rng = ChaCha8Rng::seed_from_u64(mix(
            self.config.seed,
            &[seeds::MINIBATCH_ORDER, self.counters.updates],
        ));
        let mut order: Vec<i64> = (0..n as i64).collect();
        let mb_size = n / self.config.minibatches;
        let mut totals = Losses::default();
        let mut count = 0.0;
        let eps = self.config.clip_range;
        let kind = self.config.param_dist;
        let old_params_lp = Tensor::from_slice(&batch.params_log_prob).to_device(dev);
        let old_index_lp = (!batch.index_log_prob.is_empty())
            .then(|| Tensor::from_slice(&batch.index_log_prob).to_device(dev));
        let old_out = (!batch.dist_in.is_empty())
            .then(|| matrix(&batch.dist_in, n, head_width(&self.spec), dev));
        let n_choices = self.spec.n_choices.unwrap_or(0) as i64;
        let available = (!batch.available.is_empty()).then(|| {
            Tensor::from_slice(&batch.available)
                .view([n as i64, n_choices])
                .to_device(dev)
        });
        let masked = |dist: ActionDist, idx: &Tensor| match &available {
            Some(available) => dist.masked(&available.index_select(0, idx)),
            None => dist,
        };
        // The mean KL of the last epoch, to adapt the penalty's weight (RLlib's `update_kl`).
        let (mut last_epoch_kl, mut last_epoch_count) = (0.0, 0.0);
        totals.kl_coef = self.kl_coef;
        for epoch in 0..self.config.epochs {
            order.shuffle(&mut rng);
            (last_epoch_kl, last_epoch_count) = (0.0, 0.0);
            for mb in 0..self.config.minibatches {
                let lo = mb * mb_size;
                let hi = if mb + 1 == self.config.minibatches {
                    n
                } else {
                    lo + mb_size
                };
                let idx = Tensor::from_slice(&order[lo..hi]).to_device(dev);
                let mask = active.index_select(0, &idx);
                let denom = mask.sum(Kind::Float).clamp_min(1.0);
                let masked_mean = |x: &Tensor| (x * &mask).sum(Kind::Float) / &denom;
                // Actor.
                let out = self.actor.forward(&obs.index_select(0, &idx));
                let dist = masked(ActionDist::from_output(&out, &self.spec, kind), &idx);
                let params_lp = dist.params_log_prob(&params.index_select(0, &idx));
                let index_lp = dist.index_log_prob(&index.index_select(0, &idx));
                let lp = match &index_lp {
                    Some(index_lp) => &params_lp + index_lp,
                    None => params_lp.shallow_clone(),
                };
                let log_ratio = &lp - old_lp.index_select(0, &idx);
                let ratio = log_ratio.exp();
                let a = adv_t.index_select(0, &idx);
                let clipped_surrogate = |ratio: &Tensor| {
                    (ratio * &a).minimum(&(ratio.clamp(1.0 - eps, 1.0 + eps) * &a))
                };
                // Per-head log-ratios, for the per-head surrogate and the statistics.
                let params_log_ratio = &params_lp - old_params_lp.index_select(0, &idx);
                let index_log_ratio = index_lp
                    .as_ref()
                    .zip(old_index_lp.as_ref())
                    .map(|(lp, old)| lp - old.index_select(0, &idx));
                let surr = if self.config.per_head_clip {
                    let params_surr = clipped_surrogate(&params_log_ratio.exp());
                    match &index_log_ratio {
                        Some(index_log_ratio) => {
                            params_surr + clipped_surrogate(&index_log_ratio.exp())
                        }
                        None => params_surr,
                    }
                } else {
                    clipped_surrogate(&ratio)
                };
                let policy_loss = -masked_mean(&surr);
                let (entropy, index_entropy) = dist.entropy_and_index_entropy();
                let entropy = masked_mean(&entropy);
                let actor_loss = &policy_loss - &entropy * self.config.entropy_coef;
                let kl = old_out.as_ref().map(|old_out| {
                    let old = masked(
                        ActionDist::from_output(&old_out.index_select(0, &idx), &self.spec, kind),
                        &idx,
                    );
                    masked_mean(&old.kl(&dist))
                });
                let actor_loss = match &kl {
                    Some(kl) => actor_loss + kl * self.kl_coef,
                    None => actor_loss,
                };
                self.actor_opt.zero_grad();
                actor_loss.backward();
                let actor_grad_norm = self.actor_opt.clip_grad_norm(self.config.max_grad_norm);
                self.actor_opt.step();
                // Critic.
                let value = self
                    .critic
                    .forward(&critic_in.index_select(0, &idx))
                    .squeeze_dim(1);
                let target = targets.index_select(0, &idx);
                let loss_of = |err: &Tensor| match self.config.huber_delta {
                    Some(d) => {
                        let abs = err.abs();
                        let quadratic = abs.clamp_max(d);
                        &quadratic * &quadratic * 0.5 + (abs - &quadratic) * d
                    }
                    None => err * err * 0.5,
                };
                let mut value_loss = loss_of(&(&value - &target));
                if let Some(c) = self.config.value_clip_range {
                    let old = old_v.index_select(0, &idx);
                    let clipped = &old + (&value - &old).clamp(-c, c);
                    value_loss = value_loss.maximum(&loss_of(&(clipped - &target)));
                }
                let value_loss = masked_mean(&value_loss);
                self.critic_opt.zero_grad();
                (&value_loss * self.config.value_loss_coef).backward();
                let critic_grad_norm = self.critic_opt.clip_grad_norm(self.config.max_grad_norm);
                self.critic_opt.step();
                // Statistics.
                tch::no_grad(|| {
                    let ratio_dev = (&ratio - 1.0).abs();
                    if epoch == 0 && mb == 0 {
                        totals.first_ratio_dev = (&ratio_dev * &mask).max().double_value(&[]);
                    }
                    totals.policy_loss += policy_loss.double_value(&[]);
                    totals.value_loss += value_loss.double_value(&[]);
                    totals.entropy += entropy.double_value(&[]);
                    if let Some(h) = &index_entropy {
                        totals.index_entropy += masked_mean(h).double_value(&[]);
                    }
                    totals.approx_kl +=
                        masked_mean(&((&ratio - 1.0) - &log_ratio)).double_value(&[]);
                    let approx_kl = |log_ratio: &Tensor| {
                        masked_mean(&(log_ratio.exp() - 1.0 - log_ratio)).double_value(&[])
                    };
                    let clip_fraction = |log_ratio: &Tensor| {
                        masked_mean(&(log_ratio.exp() - 1.0).abs().gt(eps).to_kind(Kind::Float))
                            .double_value(&[])
                    };
                    totals.clip_fraction +=
                        masked_mean(&ratio_dev.gt(eps).to_kind(Kind::Float)).double_value(&[]);
                    totals.params_entropy += masked_mean(&dist.params_entropy()).double_value(&[]);
                    totals.params_approx_kl += approx_kl(&params_log_ratio);
                    totals.params_clip_fraction += clip_fraction(&params_log_ratio);
                    if let Some(index_log_ratio) = &index_log_ratio {
                        totals.index_approx_kl += approx_kl(index_log_ratio);
                        totals.index_clip_fraction += clip_fraction(index_log_ratio);
                    }
                    if let Some(kl) = &kl {
                        let kl = kl.double_value(&[]);
                        totals.kl += kl;
                        last_epoch_kl += kl;
                        last_epoch_count += 1.0;
                    }
                    totals.actor_grad_norm += actor_grad_norm;
                    totals.critic_grad_norm += critic_grad_norm;
                });
                count += 1.0;
            }
        }
        for x in [
            &mut totals.policy_loss,
            &mut totals.value_loss,
            &mut totals.entropy,
            &mut totals.index_entropy,
            &mut totals.approx_kl,
            &mut totals.clip_fraction,
            &mut totals.actor_grad_norm,
            &mut totals.critic_grad_norm,
            &mut totals.params_entropy,
            &mut totals.params_approx_kl,
            &mut totals.params_clip_fraction,
            &mut totals.index_approx_kl,
            &mut totals.index_clip_fraction,
            &mut totals.kl,
        ] {
            *x /= count;
        }
        if self.config.kl_coef > 0.0 && last_epoch_count > 0.0 {
            self.kl_coef = adapt_kl_coef(
                self.kl_coef,
                last_epoch_kl / last_epoch_count,
                self.config.kl_target,
            );
        }
        Ok(totals)
    }
}

/// Width of one critic input row: the global state, the agent's one-hot index and, with
/// [`MappoConfig::critic_teammate_actions`], each teammate's action (index one-hot and
/// parameters).
fn critic_width(
    config: &MappoConfig,
    state_len: usize,
    n_agents: usize,
    spec: &ActionSpec,
) -> usize {
    let teammates = if config.critic_teammate_actions {
        n_agents.saturating_sub(1) * (spec.n_choices.unwrap_or(0) + spec.n_params)
    } else {
        0
    };
    state_len + n_agents + teammates
}

/// RLlib's `update_kl`: the KL penalty's weight after an update whose mean KL was `kl`, ×1.5
/// above twice the target, ×0.5 below half of it, unchanged between.
pub(crate) fn adapt_kl_coef(coef: f64, kl: f64, target: f64) -> f64 {
    if kl > 2.0 * target {
        coef * 1.5
    } else if kl < 0.5 * target {
        coef * 0.5
    } else {
        coef
    }
}

#[derive(Debug, Default)]
struct Losses {
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    index_entropy: f64,
    approx_kl: f64,
    clip_fraction: f64,
    first_ratio_dev: f64,
    actor_grad_norm: f64,
    critic_grad_norm: f64,
    params_entropy: f64,
    params_approx_kl: f64,
    params_clip_fraction: f64,
    index_approx_kl: f64,
    index_clip_fraction: f64,
    kl: f64,
    kl_coef: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DeviceChoice, ParamDist, Preset};
    use hrl_core::testing::Waypoints;
    use hrl_core::{DiskRoi, Hierarchical, PassThrough, RoiTargets};

    type RoiEnv = Hierarchical<Waypoints, RoiTargets<DiskRoi>, PassThrough>;

    fn roi_learner(config: MappoConfig) -> Mappo<RoiEnv> {
        Mappo::new(
            MappoConfig {
                n_envs: 2,
                steps_per_update: 40,
                actor_hidden: vec![16],
                critic_hidden: vec![16],
                device: DeviceChoice::Cpu,
                ..config
            },
            |_| {
                Ok(Hierarchical::new(
                    Waypoints::new(2),
                    RoiTargets(DiskRoi::new(1.0).unwrap()),
                    |_| PassThrough::default(),
                ))
            },
            serde_json::Value::Null,
        )
        .unwrap()
    }

    #[test]
    fn the_critic_sees_each_teammates_sampled_action() {
        let config = MappoConfig {
            critic_teammate_actions: true,
            param_dist: ParamDist::ClippedGaussian,
            ..MappoConfig::preset(Preset::Fast)
        };
        let mut learner = roi_learner(config);
        let rollout = learner.collect().unwrap();
        let (n_agents, state_len) = (learner.n_agents, learner.state_len);
        let k = learner.spec.n_choices.unwrap();
        let p = learner.spec.n_params;
        let width = learner.critic_width();
        assert_eq!(width, state_len + n_agents + (n_agents - 1) * (k + p));
        let n_samples = rollout.index.len();
        let mut clipped = 0;
        for s in 0..n_samples {
            let (group, a) = (s - s % n_agents, s % n_agents);
            let row = &rollout.critic_in[s * width..(s + 1) * width];
            assert_eq!(row[state_len + a], 1.0, "own one-hot index");
            let teammate = group + (1 - a);
            let slot = &row[state_len + n_agents..];
            let mut expected = vec![0.0_f32; k + p];
            expected[rollout.index[teammate] as usize] = 1.0;
            for q in 0..p {
                let raw = f64::from(rollout.params[teammate * p + q]);
                let unit = ParamDist::ClippedGaussian.to_unit(raw);
                clipped += usize::from(unit == 0.0 || unit == 1.0);
                expected[k + q] = unit as f32;
            }
            // The one-hot exactly; the parameters up to the f32 rounding of the stored raw sample.
            assert_eq!(slot[..k], expected[..k], "sample {s}");
            for q in 0..p {
                assert!(
                    (slot[k + q] - expected[k + q]).abs() < 1e-6,
                    "sample {s}: {slot:?} vs {expected:?}"
                );
            }
        }
        // The rollout keeps the raw Gaussian samples: some lie past the bounds.
        assert!(clipped > 0);
        // Without the setting, the critic sees the state and the one-hot index only.
        let plain = roi_learner(MappoConfig::preset(Preset::Fast));
        assert_eq!(plain.critic_width(), state_len + n_agents);
    }

    #[test]
    fn the_kl_weight_follows_rllibs_rule() {
        assert_eq!(adapt_kl_coef(0.2, 0.03, 0.01), 0.2 * 1.5);
        assert_eq!(adapt_kl_coef(0.2, 0.0201, 0.01), 0.2 * 1.5);
        assert_eq!(
            adapt_kl_coef(0.2, 0.02, 0.01),
            0.2,
            "exactly twice the target: unchanged"
        );
        assert_eq!(adapt_kl_coef(0.2, 0.01, 0.01), 0.2);
        assert_eq!(
            adapt_kl_coef(0.2, 0.005, 0.01),
            0.2,
            "exactly half: unchanged"
        );
        assert_eq!(adapt_kl_coef(0.2, 0.004, 0.01), 0.1);
        assert_eq!(adapt_kl_coef(0.2, 0.0, 0.01), 0.1);
    }

    #[test]
    fn a_held_index_draw_keeps_the_sampled_index_within_its_segments() {
        // Fraction of consecutive steps of one (env, agent) within an episode segment of
        // `hold` steps that sample the same index.
        let same_within_segments = |hold: usize| {
            let mut learner = roi_learner(MappoConfig {
                index_draw_hold: hold,
                steps_per_update: 200,
                ..MappoConfig::preset(Preset::Fast)
            });
            let rollout = learner.collect().unwrap();
            let rows = learner.config.n_envs * learner.n_agents;
            let t_len = rollout.index.len() / rows;
            let (mut same, mut pairs) = (0, 0);
            for r in 0..rows {
                for t in 1..t_len {
                    // Waypoints episodes outlast this rollout: step t is episode step t.
                    if t % 5 != 0 {
                        pairs += 1;
                        same += usize::from(
                            rollout.index[t * rows + r] == rollout.index[(t - 1) * rows + r],
                        );
                    }
                }
            }
            same as f64 / pairs as f64
        };
        let held = same_within_segments(5);
        let independent = same_within_segments(1);
        assert!(held > 0.9, "held draws: {held}");
        assert!(independent < 0.7, "independent draws: {independent}");
    }

    #[test]
    fn a_full_batch_epoch_is_one_adam_step_and_the_kl_weight_adapts() {
        // MARLlib's `sgd_minibatch_size` = the batch: `epochs` Adam steps per update.
        let mut learner = roi_learner(MappoConfig {
            minibatches: 1,
            epochs: 5,
            max_grad_norm: 0.0,
            ..MappoConfig::preset(Preset::Marllib)
        });
        let row = learner.update().unwrap();
        assert_eq!(learner.actor_opt.steps(), 5);
        assert_eq!(learner.critic_opt.steps(), 5);
        learner.update().unwrap();
        assert_eq!(learner.actor_opt.steps(), 10);
        // With the KL penalty on, the row reports the exact KL and the weight it used, and
        // the weight then follows RLlib's rule (its first update's KL is far below 0.01).
        assert_eq!(row.kl_coef, Some(0.2));
        assert!(
            row.kl.is_some_and(|kl| kl.is_finite() && kl >= 0.0),
            "{row:?}"
        );
        assert!(learner.kl_coef < 0.2, "{}", learner.kl_coef);
        // The default: 5 epochs × 4 minibatches.
        let mut fast = roi_learner(MappoConfig::preset(Preset::Fast));
        fast.update().unwrap();
        assert_eq!(fast.actor_opt.steps(), 20);
    }

    /// The ROI test environment with index 0 never available.
    struct NoFirstIndex(RoiEnv);

    impl MultiAgentEnv for NoFirstIndex {
        fn n_agents(&self) -> usize {
            self.0.n_agents()
        }
        fn observation_len(&self) -> usize {
            self.0.observation_len()
        }
        fn global_state_len(&self) -> usize {
            self.0.global_state_len()
        }
        fn action_spec(&self) -> ActionSpec {
            self.0.action_spec()
        }
        fn reset(&mut self, seed: u64) {
            self.0.reset(seed);
        }
        fn observe(&self, agent_idx: usize, out: &mut [f32]) {
            self.0.observe(agent_idx, out);
        }
        fn global_state(&self, out: &mut [f32]) {
            self.0.global_state(out);
        }
        fn available_indices(&self, _agent_idx: usize, out: &mut [bool]) {
            out.fill(true);
            out[0] = false;
        }
        fn step(
            &mut self,
            actions: &[HybridAction],
        ) -> Result<hrl_core::StepOutcome, hrl_core::CoreError> {
            self.0.step(actions)
        }
    }

    #[test]
    fn masked_indices_are_never_sampled_nor_chosen_by_the_trained_policy() {
        let make = |mask_indices: bool| {
            Mappo::new(
                MappoConfig {
                    n_envs: 2,
                    steps_per_update: 80,
                    actor_hidden: vec![16],
                    critic_hidden: vec![16],
                    device: DeviceChoice::Cpu,
                    mask_indices,
                    kl_coef: 0.2,
                    ..MappoConfig::preset(Preset::Fast)
                },
                |_| {
                    Ok(NoFirstIndex(Hierarchical::new(
                        Waypoints::new(2),
                        RoiTargets(DiskRoi::new(1.0).unwrap()),
                        |_| PassThrough::default(),
                    )))
                },
                serde_json::Value::Null,
            )
            .unwrap()
        };
        let mut learner = make(true);
        let rollout = learner.collect().unwrap();
        assert!(
            rollout.index.iter().all(|i| *i != 0),
            "a masked index was sampled"
        );
        assert!(rollout.log_prob.iter().all(|lp| lp.is_finite()));
        let row = learner.update().unwrap();
        assert!(
            row.policy_loss.is_finite() && row.kl.is_some_and(f64::is_finite),
            "{row:?}"
        );
        // Without the mask, index 0 is sampled about as often as the others.
        let mut plain = make(false);
        let rollout = plain.collect().unwrap();
        assert!(rollout.index.contains(&0));
        // The trained policy masks too (and only when it learned with masks).
        let snapshot = learner.snapshot().unwrap();
        assert!(snapshot.policy.mask_indices);
        let k = learner.spec.n_choices.unwrap();
        let obs_len = learner.obs_len;
        let mut obs = vec![0.0_f32; 2 * obs_len];
        let env = &learner.slots[0].env;
        env.observe(0, &mut obs[..obs_len]);
        env.observe(1, &mut obs[obs_len..]);
        let mut available = vec![true; 2 * k];
        available[0] = false;
        available[k] = false;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut out = vec![HybridAction::default(); 2];
        for deterministic in [true, false] {
            let mut policy = crate::TrainedPolicy::new(&snapshot, deterministic).unwrap();
            for _ in 0..50 {
                hrl_core::Policy::act_batch_masked(
                    &mut policy,
                    &obs,
                    &available,
                    &learner.spec,
                    &mut rng,
                    &mut out,
                );
                assert!(out.iter().all(|a| a.index != 0), "{out:?}");
            }
        }
        let unmasked = crate::TrainedPolicy::new(&plain.snapshot().unwrap(), false).unwrap();
        assert!(!unmasked.meta().mask_indices);
    }
}
