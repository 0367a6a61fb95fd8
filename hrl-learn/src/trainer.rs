//! The MAPPO learner: the parameter-shared actor, the centralised critic, their optimisers,
//! the value normaliser and the environment copies, built new or resumed from a checkpoint,
//! and saved. Its rollout is in [`rollout`](crate::rollout), its PPO update in
//! [`ppo`](crate::ppo) and its training loop in [`run`](crate::run).

use std::path::Path;

use hrl_core::{ActionSpec, MultiAgentEnv};
use tch::Device;
use tch::nn;

use crate::adam::Adam;
use crate::checkpoint::{self, Checkpoint, Counters, PolicyMeta, TrainingState};
use crate::comm::{Communicator, SingleProcess, env_shard};
use crate::dist::head_width;
use crate::nets::{Init, Mlp};
use crate::seeds::{self, mix};
use crate::{LearnError, MappoConfig, ValueNorm, WeightInit};

/// One environment copy with its episode bookkeeping.
pub(crate) struct Slot<E> {
    pub(crate) env: E,
    pub(crate) episode_idx: u64,
    pub(crate) episode_return: Vec<f64>,
    pub(crate) episode_len: usize,
    pub(crate) episode_collisions: usize,
}

impl<E: MultiAgentEnv> Slot<E> {
    /// Resets the environment with `seed` and starts the bookkeeping of its episode
    /// `episode_idx`.
    pub(crate) fn start_episode(&mut self, episode_idx: u64, seed: u64) {
        self.env.reset(seed);
        self.episode_idx = episode_idx;
        self.episode_return.fill(0.0);
        self.episode_len = 0;
        self.episode_collisions = 0;
    }
}

/// MAPPO on environments of type `E`.
pub struct Mappo<E> {
    pub(crate) config: MappoConfig,
    pub(crate) device: Device,
    pub(crate) spec: ActionSpec,
    pub(crate) n_agents: usize,
    pub(crate) obs_len: usize,
    pub(crate) state_len: usize,
    pub(crate) actor_vs: nn::VarStore,
    pub(crate) actor: Mlp,
    pub(crate) critic_vs: nn::VarStore,
    pub(crate) critic: Mlp,
    pub(crate) actor_opt: Adam,
    pub(crate) critic_opt: Adam,
    pub(crate) value_norm: ValueNorm,
    pub(crate) kl_coef: f64,
    /// This rank's environment copies: copy `first_env + i` of the `n_envs` is `slots[i]`.
    pub(crate) slots: Vec<Slot<E>>,
    pub(crate) first_env: usize,
    /// The ranks that train this learner together ([`SingleProcess`] by default).
    pub(crate) comm: Box<dyn Communicator>,
    pub(crate) counters: Counters,
    pub(crate) meta: serde_json::Value,
}

impl<E> std::fmt::Debug for Mappo<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mappo")
            .field("config", &self.config)
            .field("spec", &self.spec)
            .field("counters", &self.counters)
            .field("comm", &self.comm)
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
        make_env: impl FnMut(usize) -> Result<E, LearnError>,
        meta: serde_json::Value,
    ) -> Result<Self, LearnError> {
        Self::new_on(Box::new(SingleProcess), config, make_env, meta)
    }

    /// [`new`](Self::new) as one rank of the ranks of `comm`: this rank builds and steps its
    /// share ([`env_shard`](crate::env_shard)) of the `config.n_envs` copies, `make_env`
    /// called with their indices among all copies.
    ///
    /// # Errors
    /// As [`new`](Self::new), or more ranks than copies.
    pub fn new_on(
        comm: Box<dyn Communicator>,
        config: MappoConfig,
        mut make_env: impl FnMut(usize) -> Result<E, LearnError>,
        meta: serde_json::Value,
    ) -> Result<Self, LearnError> {
        config.validate()?;
        let shard = env_shard(config.n_envs, comm.rank(), comm.size())?;
        crate::retain_freed_memory();
        let device = config.device.device()?;
        let mut slots = Vec::with_capacity(shard.len());
        for e in shard.clone() {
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
        for (e, slot) in shard.clone().zip(&slots) {
            let env = &slot.env;
            if env.action_spec() != spec
                || env.n_agents() != n_agents
                || env.observation_len() != obs_len
                || env.global_state_len() != state_len
            {
                return Err(LearnError::EnvMismatch(format!(
                    "environment copy {e} differs from copy {} in its agents, observation, state or action sizes",
                    shard.start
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
            first_env: shard.start,
            comm,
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
        Self::resume_on(Box::new(SingleProcess), dir, make_env, total_steps)
    }

    /// [`resume`](Self::resume) as one rank of the ranks of `comm` (as
    /// [`new_on`](Self::new_on)): every rank reads the checkpoint in `dir` (on a file system
    /// they share), and they check that they read the same one.
    ///
    /// # Errors
    /// As [`resume`](Self::resume), or ranks that read different checkpoints.
    pub fn resume_on(
        comm: Box<dyn Communicator>,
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
        let mut learner = Self::new_on(comm, config, make_env, ckpt.meta.clone())?;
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
        learner.check_same_checkpoint(dir, &ckpt)?;
        Ok(learner)
    }

    /// Checks that every rank resumed from the same checkpoint: its update and the CRC-32 of
    /// its tensors, as rank 0 read them. Collective; nothing to check for one rank.
    fn check_same_checkpoint(&self, dir: &Path, ckpt: &Checkpoint) -> Result<(), LearnError> {
        if self.comm.size() == 1 {
            return Ok(());
        }
        let mine = [self.counters.updates as f64, f64::from(ckpt.tensors_crc32)];
        let (differing, root) = crate::comm::differ_from_root(self.comm.as_ref(), mine);
        if differing > 0 {
            return Err(LearnError::Distributed(format!(
                "{} of {} ranks read another checkpoint from {} than rank 0 (rank {} read \
                 update {} with tensors CRC {:08x}, rank 0 update {} with CRC {:08x}): every \
                 rank must see the same run directory (a shared file system)",
                differing,
                self.comm.size(),
                dir.display(),
                self.comm.rank(),
                mine[0],
                ckpt.tensors_crc32,
                root[0],
                root[1] as u32,
            )));
        }
        Ok(())
    }

    /// The ranks this learner trains on (one [`SingleProcess`] unless built with
    /// [`new_on`](Self::new_on) or [`resume_on`](Self::resume_on)).
    pub fn communicator(&self) -> &dyn Communicator {
        self.comm.as_ref()
    }

    /// The environment copies this rank steps, among all `n_envs`.
    pub fn env_range(&self) -> std::ops::Range<usize> {
        self.first_env..self.first_env + self.slots.len()
    }

    /// The actor's and then the critic's parameters, flattened in the optimisers' order (by
    /// name), e.g. to compare two learners.
    ///
    /// # Errors
    /// libtorch failed to copy them.
    pub fn parameters(&self) -> Result<Vec<f32>, LearnError> {
        let mut out = self.actor_opt.flat_params()?;
        out.extend(self.critic_opt.flat_params()?);
        Ok(out)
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

    /// Width of one critic input row.
    pub(crate) fn critic_width(&self) -> usize {
        critic_width(&self.config, self.state_len, self.n_agents, &self.spec)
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

/// The small learners the unit tests of the rollout and the update train.
#[cfg(test)]
pub(crate) mod testing {
    use hrl_core::testing::Waypoints;
    use hrl_core::{DiskRoi, Hierarchical, PassThrough, RoiTargets};

    use crate::{DeviceChoice, Mappo, MappoConfig};

    /// Two waypoint-seeking agents with a disk ROI.
    pub(crate) type RoiEnv = Hierarchical<Waypoints, RoiTargets<DiskRoi>, PassThrough>;

    /// The ROI test environment.
    pub(crate) fn roi_env() -> RoiEnv {
        Hierarchical::new(
            Waypoints::new(2),
            RoiTargets(DiskRoi::new(1.0).unwrap()),
            |_| PassThrough::default(),
        )
    }

    /// A small CPU learner on two copies of the ROI test environment, 40 steps per update.
    pub(crate) fn roi_learner(config: MappoConfig) -> Mappo<RoiEnv> {
        Mappo::new(
            MappoConfig {
                n_envs: 2,
                steps_per_update: 40,
                actor_hidden: vec![16],
                critic_hidden: vec![16],
                device: DeviceChoice::Cpu,
                ..config
            },
            |_| Ok(roi_env()),
            serde_json::Value::Null,
        )
        .unwrap()
    }
}
