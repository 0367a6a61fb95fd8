//! The rollout of one update: `steps_per_update` environment steps of `n_envs` copies with
//! the current policy, one batched actor forward per step, actions sampled in Rust from
//! per-copy seeded generators, the copies stepped in parallel while the critic's values and
//! the sampled actions' log-probabilities are computed, and truncated episodes bootstrapped
//! from the critic.

use std::ops::Range;

use hrl_core::{CollisionWith, CoreError, Event, HybridAction, MultiAgentEnv, StepOutcome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use tch::Tensor;
use tch::nn::Module;

use crate::dist::{ActionDist, RowParams, head_width};
use crate::gae::StepEnd;
use crate::nets::{TorchThreads, matrix, to_vec};
use crate::seeds::{self, mix};
use crate::{LearnError, Mappo, MappoConfig, ParamDist};

/// Statistics of the episodes that ended in one rollout.
#[derive(Debug, Default)]
pub(crate) struct EpisodeStats {
    pub(crate) returns: Vec<f64>,
    pub(crate) normalized: Vec<f64>,
    pub(crate) successes: Vec<bool>,
    pub(crate) collisions: Vec<usize>,
    pub(crate) lengths: Vec<usize>,
    /// Active decisions with an index hint, and how many of them chose the hinted index.
    pub(crate) hinted: u64,
    pub(crate) agreed: u64,
}

/// The rollout of one update (from [`Mappo::collect`]), flattened sample-major: sample
/// `s = (t · n_envs + e) · n_agents + a`.
#[derive(Debug, Default)]
pub struct Rollout {
    pub(crate) stats: EpisodeStats,
    pub(crate) obs: Vec<f32>,
    pub(crate) critic_in: Vec<f32>,
    pub(crate) index: Vec<i64>,
    pub(crate) params: Vec<f32>,
    pub(crate) log_prob: Vec<f32>,
    /// The index's part of `log_prob` (empty without a discrete part).
    pub(crate) index_log_prob: Vec<f32>,
    /// The continuous parameters' part of `log_prob`.
    pub(crate) params_log_prob: Vec<f32>,
    /// Which indices were available per sample (`n_choices` flags each; empty without
    /// [`MappoConfig::mask_indices`]).
    pub(crate) available: Vec<bool>,
    /// The rollout policy's raw head output per sample (for the KL penalty; empty without).
    pub(crate) dist_in: Vec<f32>,
    pub(crate) value_raw: Vec<f32>,
    pub(crate) value: Vec<f32>,
    pub(crate) reward: Vec<f32>,
    pub(crate) end: Vec<StepEnd>,
    pub(crate) active: Vec<f32>,
}

/// A read-only view of a [`Rollout`]'s samples (sample-major, as the rollout stores them),
/// e.g. to compare the rollouts of two runs bit for bit.
#[derive(Debug, Clone, Copy)]
pub struct RolloutColumns<'a> {
    /// Each sample's observation.
    pub obs: &'a [f32],
    /// Each sample's critic input.
    pub critic_in: &'a [f32],
    /// Each sample's sampled index.
    pub index: &'a [i64],
    /// Each sample's sampled continuous parameters (raw, as the distribution drew them).
    pub params: &'a [f32],
    /// Each sample's log-probability under the rollout policy.
    pub log_prob: &'a [f32],
    /// Each sample's value (de-normalised).
    pub value: &'a [f32],
    /// Each sample's reward.
    pub reward: &'a [f32],
    /// The mean return over agents of every episode that ended, in the order they ended.
    pub episode_returns: &'a [f64],
    /// The length of every episode that ended.
    pub episode_lengths: &'a [usize],
}

impl Rollout {
    /// The samples' columns.
    pub fn columns(&self) -> RolloutColumns<'_> {
        RolloutColumns {
            obs: &self.obs,
            critic_in: &self.critic_in,
            index: &self.index,
            params: &self.params,
            log_prob: &self.log_prob,
            value: &self.value,
            reward: &self.reward,
            episode_returns: &self.stats.returns,
            episode_lengths: &self.stats.lengths,
        }
    }
}

impl<E: MultiAgentEnv + Send> Mappo<E> {
    /// Resets this rank's environment copy `env_idx` for its episode `episode_idx` of this
    /// update, seeded by (seed, update, env, episode) with the copy's index among all copies.
    fn start_episode(&mut self, env_idx: usize, episode_idx: u64) {
        let seed = mix(
            self.config.seed,
            &[
                seeds::EPISODE,
                self.counters.updates,
                (self.first_env + env_idx) as u64,
                episode_idx,
            ],
        );
        self.slots[env_idx].start_episode(episode_idx, seed);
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
        let mut heads = tch::no_grad(|| {
            let out = self
                .actor
                .forward(&matrix(&obs, n_agents, obs_len, self.device));
            Heads::of(&ActionDist::from_output(&out, &self.spec, kind))
        })?;
        let (k, p) = (self.spec.n_choices.unwrap_or(0), self.spec.n_params);
        if self.config.mask_indices && k > 0 {
            let mut available = vec![true; k];
            for (a, row) in heads.logits.chunks_exact_mut(k).enumerate() {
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
            heads.row(kind, a, k, p).choose(true, &mut unused, action);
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
        // This rank's copies (all of them in one process).
        let (n_envs, n_agents, t_len) =
            (self.slots.len(), self.n_agents, self.config.rollout_len());
        let rows = n_envs * n_agents;
        let width = self.critic_width();
        let mut batch = self.empty_rollout(t_len * rows);
        let mut stats = EpisodeStats::default();
        // Every rollout starts fresh episodes, seeded by (seed, update, env, episode): a
        // checkpoint at an update boundary then holds everything an exact resume needs.
        for e in 0..n_envs {
            self.start_episode(e, 0);
        }
        let copies = self.env_range();
        let mut sampler = Sampler::new(&self.config, self.counters.updates, copies, rows);
        let mut actions = vec![HybridAction::default(); rows];
        for t in 0..t_len {
            let base = t * rows;
            self.observe(&mut batch, base);
            // One batched forward of the actor for all envs × agents; the rollout policy's
            // distribution is kept for the sampled actions' log-probabilities.
            let (dist, heads) = self.rollout_policy(&mut batch, base)?;
            self.sample_actions(
                &heads,
                &mut sampler,
                &mut batch,
                base,
                &mut actions,
                &mut stats,
            );
            // The critic on the state (and, as configured, the teammates' sampled actions).
            for e in 0..n_envs {
                let s = base + e * n_agents;
                self.write_teammate_actions(
                    &actions[e * n_agents..(e + 1) * n_agents],
                    &mut batch.critic_in[s * width..(s + n_agents) * width],
                );
            }
            let outcomes = self.step_envs(&mut batch, &dist, &actions, base)?;
            let last_step = t + 1 == t_len;
            let truncated =
                self.record_outcomes(outcomes, &mut batch, base, last_step, &mut stats)?;
            if !truncated.is_empty() {
                self.bootstrap_truncated(&truncated, &mut batch, base)?;
            }
            // New episodes where the old ones ended.
            for e in 0..n_envs {
                if batch.end[base + e * n_agents] != StepEnd::Continues && !last_step {
                    self.start_episode(e, self.slots[e].episode_idx + 1);
                }
            }
        }
        batch.stats = stats;
        Ok(batch)
    }

    /// A rollout of `n_samples` samples, zeroed, with room for the available indices and the
    /// rollout policy's head output where the settings keep them.
    fn empty_rollout(&self, n_samples: usize) -> Rollout {
        let (obs_len, n_params, width) = (self.obs_len, self.spec.n_params, self.critic_width());
        let k = self.spec.n_choices.unwrap_or(0);
        let mask = self.config.mask_indices && k > 0;
        let keep_dist_in = self.config.kl_coef > 0.0;
        Rollout {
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
            dist_in: if keep_dist_in {
                vec![0.0; n_samples * head_width(&self.spec)]
            } else {
                Vec::new()
            },
            available: if mask {
                vec![true; n_samples * k]
            } else {
                Vec::new()
            },
            value_raw: vec![0.0; n_samples],
            value: vec![0.0; n_samples],
            reward: vec![0.0; n_samples],
            end: vec![StepEnd::Continues; n_samples],
            active: vec![0.0; n_samples],
        }
    }

    /// Observations, critic inputs (state and one-hot index), activity and, with masks, the
    /// available indices of every (env, agent) of the step that starts at sample `base`.
    fn observe(&self, batch: &mut Rollout, base: usize) {
        let (n_agents, obs_len, width) = (self.n_agents, self.obs_len, self.critic_width());
        let k = self.spec.n_choices.unwrap_or(0);
        let mask = !batch.available.is_empty();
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
    }

    /// The actor's distribution on the observations of the step that starts at sample `base`
    /// (masked as configured) and its heads on the host; keeps the raw head output in
    /// `batch` for the KL penalty.
    fn rollout_policy(
        &self,
        batch: &mut Rollout,
        base: usize,
    ) -> Result<(ActionDist, Heads), LearnError> {
        let rows = self.slots.len() * self.n_agents;
        let (obs_len, head) = (self.obs_len, head_width(&self.spec));
        let k = self.spec.n_choices.unwrap_or(0);
        let obs = &batch.obs[base * obs_len..(base + rows) * obs_len];
        tch::no_grad(|| -> Result<_, LearnError> {
            let out = self.actor.forward(&matrix(obs, rows, obs_len, self.device));
            if !batch.dist_in.is_empty() {
                batch.dist_in[base * head..(base + rows) * head].copy_from_slice(&to_vec(&out)?);
            }
            let mut dist = ActionDist::from_output(&out, &self.spec, self.config.param_dist);
            if !batch.available.is_empty() {
                let available = Tensor::from_slice(&batch.available[base * k..(base + rows) * k])
                    .view([rows as i64, k as i64])
                    .to_device(self.device);
                dist = dist.masked(&available);
            }
            let heads = Heads::of(&dist)?;
            Ok((dist, heads))
        })
    }

    /// Samples every (env, agent)'s action of the step that starts at sample `base` from
    /// `heads` into `actions` and `batch` (index and raw parameters), and counts the active
    /// decisions that agree with the environment's index hint.
    fn sample_actions(
        &self,
        heads: &Heads,
        sampler: &mut Sampler,
        batch: &mut Rollout,
        base: usize,
        actions: &mut [HybridAction],
        stats: &mut EpisodeStats,
    ) {
        let (n_agents, n_params) = (self.n_agents, self.spec.n_params);
        let (k, kind) = (self.spec.n_choices.unwrap_or(0), self.config.param_dist);
        let hold = sampler.hold;
        for (e, rng) in sampler.rngs.iter_mut().enumerate() {
            let held = hold > 1;
            if held && self.slots[e].episode_len % hold == 0 {
                for a in 0..n_agents {
                    sampler.index_draws[e * n_agents + a] = sampler.draw_rngs[e].random::<f64>();
                }
            }
            for a in 0..n_agents {
                let r = e * n_agents + a;
                let row = heads.row(kind, r, k, n_params);
                let s = base + r;
                let raw = &mut batch.params[s * n_params..(s + 1) * n_params];
                let draw = held.then_some(sampler.index_draws[r]);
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
    }

    /// Steps every environment copy with its agents' `actions` in parallel (rayon's workers)
    /// while this thread runs the critic and the sampled actions' log-probabilities
    /// (libtorch) of the step that starts at sample `base`, which the step does not need: the
    /// same computations as one after the other, overlapped. Returns each copy's outcome.
    fn step_envs(
        &mut self,
        batch: &mut Rollout,
        dist: &ActionDist,
        actions: &[HybridAction],
        base: usize,
    ) -> Result<Vec<Result<StepOutcome, CoreError>>, LearnError> {
        let n_agents = self.n_agents;
        let rows = self.slots.len() * n_agents;
        let mut slots = std::mem::take(&mut self.slots);
        let mut outcomes = Vec::new();
        let torch_part = rayon::in_place_scope(|scope| {
            let (slots, outcomes) = (&mut slots, &mut outcomes);
            scope.spawn(move |_| {
                *outcomes = slots
                    .par_iter_mut()
                    .zip(actions.par_chunks(n_agents))
                    .map(|(slot, acts)| slot.env.step(acts))
                    .collect::<Vec<Result<StepOutcome, CoreError>>>();
            });
            self.rollout_torch_part(batch, dist, base, rows)
        });
        self.slots = slots;
        torch_part?;
        Ok(outcomes)
    }

    /// Rewards, episode ends and the statistics of the episodes that ended, from the
    /// `outcomes` of the step that starts at sample `base`. Returns the copies whose episodes
    /// were cut (by the time limit, or by the rollout's end after its `last_step`), which
    /// bootstrap from their final state.
    fn record_outcomes(
        &mut self,
        outcomes: Vec<Result<StepOutcome, CoreError>>,
        batch: &mut Rollout,
        base: usize,
        last_step: bool,
        stats: &mut EpisodeStats,
    ) -> Result<Vec<usize>, LearnError> {
        let n_agents = self.n_agents;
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
        Ok(truncated)
    }

    /// Marks the `truncated` copies' steps that start at sample `base` as cut, with the
    /// critic's values of their final states (and, as configured, the teammates' most likely
    /// actions there) to bootstrap from.
    fn bootstrap_truncated(
        &self,
        truncated: &[usize],
        batch: &mut Rollout,
        base: usize,
    ) -> Result<(), LearnError> {
        let (n_agents, width) = (self.n_agents, self.critic_width());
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
        Ok(())
    }
}

/// The actor's heads of one batch on the host: index logits (empty without a discrete part)
/// and the two parameters of each continuous parameter's distribution.
struct Heads {
    logits: Vec<f32>,
    first: Vec<f32>,
    second: Vec<f32>,
}

impl Heads {
    /// The heads of `dist`, copied off the device.
    fn of(dist: &ActionDist) -> Result<Self, LearnError> {
        let logits = match &dist.logits {
            Some(l) => to_vec(l)?,
            None => Vec::new(),
        };
        Ok(Self {
            logits,
            first: to_vec(&dist.first)?,
            second: to_vec(&dist.second)?,
        })
    }

    /// Row `r`'s distribution, for `k` indices and `p` parameters.
    fn row(&self, kind: ParamDist, r: usize, k: usize, p: usize) -> RowParams<'_> {
        RowParams {
            kind,
            logits: &self.logits[r * k..(r + 1) * k],
            first: &self.first[r * p..(r + 1) * p],
            second: &self.second[r * p..(r + 1) * p],
        }
    }
}

/// The generators of one rollout, one per environment copy: the action samples and, with
/// held index draws (`index_draw_hold` > 1), the held draws, from generators of their own so
/// that the parameters' samples are those of independent draws.
struct Sampler {
    rngs: Vec<ChaCha8Rng>,
    draw_rngs: Vec<ChaCha8Rng>,
    /// The current held draw of each (env, agent).
    index_draws: Vec<f64>,
    hold: usize,
}

impl Sampler {
    /// The generators of update `updates`' rollout of the environment `copies` (indices
    /// among all copies), for `rows` (env, agent) pairs.
    fn new(config: &MappoConfig, updates: u64, copies: Range<usize>, rows: usize) -> Self {
        let stream = |salt: u64, e: usize| {
            ChaCha8Rng::seed_from_u64(mix(config.seed, &[salt, updates, e as u64]))
        };
        let hold = config.index_draw_hold;
        Self {
            rngs: copies
                .clone()
                .map(|e| stream(seeds::ACTION_SAMPLING, e))
                .collect(),
            draw_rngs: copies
                .filter(|_| hold > 1)
                .map(|e| stream(seeds::HELD_INDEX_DRAW, e))
                .collect(),
            index_draws: vec![0.0_f64; rows],
            hold,
        }
    }
}

#[cfg(test)]
mod tests {
    use hrl_core::{ActionSpec, Episodic, HybridAction, MultiAgentEnv};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use crate::trainer::testing::{RoiEnv, roi_env, roi_learner};
    use crate::{DeviceChoice, Mappo, MappoConfig, ParamDist, Preset};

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

    /// The ROI test environment with index 0 never available.
    struct NoFirstIndex(RoiEnv);

    impl Episodic for NoFirstIndex {
        fn n_agents(&self) -> usize {
            self.0.n_agents()
        }

        fn observation_len(&self) -> usize {
            self.0.observation_len()
        }

        fn global_state_len(&self) -> usize {
            self.0.global_state_len()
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
    }

    impl MultiAgentEnv for NoFirstIndex {
        fn action_spec(&self) -> ActionSpec {
            self.0.action_spec()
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
                |_| Ok(NoFirstIndex(roi_env())),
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
