//! The PPO update on one rollout: GAE(λ), the value normaliser and advantage normalisation,
//! then epochs × minibatches of the clipped surrogate (joint or per head) with the entropy
//! bonus and the optional adaptive KL penalty on the actor, and the clipped (Huber) value
//! loss on the critic, each an Adam step with gradient clipping.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::nn::Module;
use tch::{Kind, Tensor};

use hrl_core::MultiAgentEnv;

use crate::dist::{ActionDist, head_width};
use crate::gae::{StepEnd, gae};
use crate::nets::{TorchThreads, matrix};
use crate::rollout::Rollout;
use crate::seeds::{self, mix};
use crate::{Communicator, LearnError, Mappo, ValueNorm};

impl<E: MultiAgentEnv + Send> Mappo<E> {
    /// The PPO step (epochs × minibatches on both networks) on `rollout`, without advancing
    /// the counters; returns the mean policy loss.
    ///
    /// # Errors
    /// libtorch failed.
    pub fn learn(&mut self, rollout: &Rollout) -> Result<f64, LearnError> {
        Ok(self.learn_losses(rollout)?.policy_loss)
    }

    pub(crate) fn learn_losses(&mut self, batch: &Rollout) -> Result<Losses, LearnError> {
        let _threads = TorchThreads::limit(self.config.learn_torch_threads);
        let (advantages, targets) = self.advantages_and_targets(batch);
        let tensors = self.update_tensors(batch, &advantages, &targets);
        let plan = self.minibatch_plan(batch);
        let mut totals = Losses::default();
        let mut count = 0.0;
        // The mean KL of the last epoch, to adapt the penalty's weight (RLlib's `update_kl`).
        let (mut last_epoch_kl, mut last_epoch_count) = (0.0, 0.0);
        totals.kl_coef = self.kl_coef;
        for (epoch, minibatches) in plan.iter().enumerate() {
            (last_epoch_kl, last_epoch_count) = (0.0, 0.0);
            for (mb, minibatch) in minibatches.iter().enumerate() {
                let idx = Tensor::from_slice(&minibatch.local).to_device(self.device);
                let first = epoch == 0 && mb == 0;
                let mean = MaskedMean::new(tensors.active.index_select(0, &idx), minibatch.active);
                if let Some(kl) = self.minibatch_step(&tensors, &idx, &mean, first, &mut totals)? {
                    last_epoch_kl += kl;
                    last_epoch_count += 1.0;
                }
                count += 1.0;
            }
        }
        totals.average_over(count);
        if self.comm.size() > 1 {
            totals.sum_over_ranks(self.comm.as_ref(), &mut last_epoch_kl);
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

    /// The minibatches of every epoch: the seeded permutation of the global batch (the same
    /// on every rank), cut into `minibatches` parts, each as the local indices of the samples
    /// this rank holds, in the permutation's order, and (with more than one rank) the part's
    /// count of active samples over all ranks.
    fn minibatch_plan(&self, batch: &Rollout) -> Vec<Vec<Minibatch>> {
        let (n_envs, n_agents) = (self.config.n_envs, self.n_agents);
        let n = self.config.rollout_len() * n_envs * n_agents;
        let (first, local_envs) = (self.first_env, self.slots.len());
        // Global sample (t · n_envs + e) · n_agents + a is local (t · local_envs + e −
        // first) · n_agents + a when this rank holds copy e.
        let local = |s: i64| {
            let s = s as usize;
            let (a, step) = (s % n_agents, s / n_agents);
            let (t, e) = (step / n_envs, step % n_envs);
            (first..first + local_envs)
                .contains(&e)
                .then(|| ((t * local_envs + e - first) * n_agents + a) as i64)
        };
        let mut rng = ChaCha8Rng::seed_from_u64(mix(
            self.config.seed,
            &[seeds::MINIBATCH_ORDER, self.counters.updates],
        ));
        let mut order: Vec<i64> = (0..n as i64).collect();
        let mb_size = n / self.config.minibatches;
        let mut plan = Vec::with_capacity(self.config.epochs);
        for _ in 0..self.config.epochs {
            order.shuffle(&mut rng);
            let minibatches: Vec<Minibatch> = (0..self.config.minibatches)
                .map(|mb| {
                    let lo = mb * mb_size;
                    let hi = if mb + 1 == self.config.minibatches {
                        n
                    } else {
                        lo + mb_size
                    };
                    let local: Vec<i64> = order[lo..hi].iter().filter_map(|s| local(*s)).collect();
                    let active = (self.comm.size() > 1).then(|| {
                        local
                            .iter()
                            .map(|s| f64::from(batch.active[*s as usize]))
                            .sum()
                    });
                    Minibatch { local, active }
                })
                .collect();
            plan.push(minibatches);
        }
        if self.comm.size() > 1 {
            let mut active: Vec<f64> = plan.iter().flatten().filter_map(|m| m.active).collect();
            self.comm.all_reduce_sum_f64(&mut active);
            for (m, total) in plan.iter_mut().flatten().zip(active) {
                m.active = Some(total);
            }
        }
        plan
    }

    /// GAE along each (env, agent) sequence of `batch`: the advantages (normalised as
    /// configured) and the critic's targets (the returns, normalised by the value normaliser,
    /// which first learns the active samples' returns, as configured).
    fn advantages_and_targets(&mut self, batch: &Rollout) -> (Vec<f32>, Vec<f32>) {
        // This rank's copies: GAE runs along each copy's own sequences.
        let (n_envs, n_agents, t_len) =
            (self.slots.len(), self.n_agents, self.config.rollout_len());
        let n_samples = t_len * n_envs * n_agents;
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
            // The batch's moments over all ranks.
            let mut sums = ValueNorm::sums(&active_returns);
            self.comm.all_reduce_sum_f64(&mut sums);
            self.value_norm.update_with_sums(sums);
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
            let mut sums = [sum, sum_sq, n];
            self.comm.all_reduce_sum_f64(&mut sums);
            let [sum, sum_sq, n] = sums;
            let mean = sum / n.max(1.0);
            let std = (sum_sq / n.max(1.0) - mean * mean).max(0.0).sqrt();
            for a in &mut advantages {
                *a = ((f64::from(*a) - mean) / (std + 1e-5)) as f32;
            }
        }
        (advantages, targets)
    }

    /// The update's inputs on the device: `batch` with its `advantages` and `targets`.
    fn update_tensors(
        &self,
        batch: &Rollout,
        advantages: &[f32],
        targets: &[f32],
    ) -> UpdateTensors {
        let dev = self.device;
        let n = batch.index.len();
        let n_choices = self.spec.n_choices.unwrap_or(0) as i64;
        UpdateTensors {
            obs: matrix(&batch.obs, n, self.obs_len, dev),
            critic_in: matrix(&batch.critic_in, n, self.critic_width(), dev),
            index: Tensor::from_slice(&batch.index).to_device(dev),
            params: matrix(&batch.params, n, self.spec.n_params, dev),
            old_lp: Tensor::from_slice(&batch.log_prob).to_device(dev),
            old_v: Tensor::from_slice(&batch.value_raw).to_device(dev),
            targets: Tensor::from_slice(targets).to_device(dev),
            advantages: Tensor::from_slice(advantages).to_device(dev),
            active: Tensor::from_slice(&batch.active).to_device(dev),
            old_params_lp: Tensor::from_slice(&batch.params_log_prob).to_device(dev),
            old_index_lp: (!batch.index_log_prob.is_empty())
                .then(|| Tensor::from_slice(&batch.index_log_prob).to_device(dev)),
            old_out: (!batch.dist_in.is_empty())
                .then(|| matrix(&batch.dist_in, n, head_width(&self.spec), dev)),
            available: (!batch.available.is_empty()).then(|| {
                Tensor::from_slice(&batch.available)
                    .view([n as i64, n_choices])
                    .to_device(dev)
            }),
        }
    }

    /// One Adam step of the actor and one of the critic on the minibatch of samples `idx`,
    /// with its statistics added to `totals` (and its largest ratio deviation recorded when it
    /// is the `first`). Returns the minibatch's KL to the rollout policy, with the penalty on.
    fn minibatch_step(
        &mut self,
        t: &UpdateTensors,
        idx: &Tensor,
        mean: &MaskedMean,
        first: bool,
        totals: &mut Losses,
    ) -> Result<Option<f64>, LearnError> {
        let actor = self.actor_step(t, idx, mean)?;
        let (value_loss, critic_grad_norm) = self.critic_step(t, idx, mean)?;
        let eps = self.config.clip_range;
        // Statistics.
        Ok(tch::no_grad(|| {
            let ratio_dev = (&actor.ratio - 1.0).abs();
            // (A rank may hold none of a minibatch's samples.)
            if first && ratio_dev.numel() > 0 {
                totals.first_ratio_dev = (&ratio_dev * &mean.mask).max().double_value(&[]);
            }
            totals.policy_loss += actor.policy_loss.double_value(&[]);
            totals.value_loss += value_loss.double_value(&[]);
            totals.entropy += actor.entropy.double_value(&[]);
            if let Some(h) = &actor.index_entropy {
                totals.index_entropy += mean.of(h).double_value(&[]);
            }
            totals.approx_kl += mean
                .of(&((&actor.ratio - 1.0) - &actor.log_ratio))
                .double_value(&[]);
            let approx_kl = |log_ratio: &Tensor| {
                mean.of(&(log_ratio.exp() - 1.0 - log_ratio))
                    .double_value(&[])
            };
            let clip_fraction = |log_ratio: &Tensor| {
                mean.of(&(log_ratio.exp() - 1.0).abs().gt(eps).to_kind(Kind::Float))
                    .double_value(&[])
            };
            totals.clip_fraction += mean
                .of(&ratio_dev.gt(eps).to_kind(Kind::Float))
                .double_value(&[]);
            totals.params_entropy += mean.of(&actor.dist.params_entropy()).double_value(&[]);
            totals.params_approx_kl += approx_kl(&actor.params_log_ratio);
            totals.params_clip_fraction += clip_fraction(&actor.params_log_ratio);
            if let Some(index_log_ratio) = &actor.index_log_ratio {
                totals.index_approx_kl += approx_kl(index_log_ratio);
                totals.index_clip_fraction += clip_fraction(index_log_ratio);
            }
            let kl = actor.kl.as_ref().map(|kl| kl.double_value(&[]));
            if let Some(kl) = kl {
                totals.kl += kl;
            }
            totals.actor_grad_norm += actor.grad_norm;
            totals.critic_grad_norm += critic_grad_norm;
            kl
        }))
    }

    /// The actor's step on the minibatch `idx`: the clipped surrogate (joint or per head),
    /// the entropy bonus and, with the penalty on, the KL to the rollout policy.
    fn actor_step(
        &mut self,
        t: &UpdateTensors,
        idx: &Tensor,
        mean: &MaskedMean,
    ) -> Result<ActorStep, LearnError> {
        let (eps, kind) = (self.config.clip_range, self.config.param_dist);
        let out = self.actor.forward(&t.obs.index_select(0, idx));
        let dist = t.masked(ActionDist::from_output(&out, &self.spec, kind), idx);
        let params_lp = dist.params_log_prob(&t.params.index_select(0, idx));
        let index_lp = dist.index_log_prob(&t.index.index_select(0, idx));
        let lp = match &index_lp {
            Some(index_lp) => &params_lp + index_lp,
            None => params_lp.shallow_clone(),
        };
        let log_ratio = &lp - t.old_lp.index_select(0, idx);
        let ratio = log_ratio.exp();
        let a = t.advantages.index_select(0, idx);
        let clipped_surrogate =
            |ratio: &Tensor| (ratio * &a).minimum(&(ratio.clamp(1.0 - eps, 1.0 + eps) * &a));
        // Per-head log-ratios, for the per-head surrogate and the statistics.
        let params_log_ratio = &params_lp - t.old_params_lp.index_select(0, idx);
        let index_log_ratio = index_lp
            .as_ref()
            .zip(t.old_index_lp.as_ref())
            .map(|(lp, old)| lp - old.index_select(0, idx));
        let surr = if self.config.per_head_clip {
            let params_surr = clipped_surrogate(&params_log_ratio.exp());
            match &index_log_ratio {
                Some(index_log_ratio) => params_surr + clipped_surrogate(&index_log_ratio.exp()),
                None => params_surr,
            }
        } else {
            clipped_surrogate(&ratio)
        };
        let policy_loss = -mean.of(&surr);
        let (entropy, index_entropy) = dist.entropy_and_index_entropy();
        let entropy = mean.of(&entropy);
        let actor_loss = &policy_loss - &entropy * self.config.entropy_coef;
        let kl = t.old_out.as_ref().map(|old_out| {
            let old = t.masked(
                ActionDist::from_output(&old_out.index_select(0, idx), &self.spec, kind),
                idx,
            );
            mean.of(&old.kl(&dist))
        });
        let actor_loss = match &kl {
            Some(kl) => actor_loss + kl * self.kl_coef,
            None => actor_loss,
        };
        self.actor_opt.zero_grad();
        actor_loss.backward();
        if self.comm.size() > 1 {
            self.actor_opt.all_reduce_grads(self.comm.as_ref())?;
        }
        let grad_norm = self.actor_opt.clip_grad_norm(self.config.max_grad_norm);
        self.actor_opt.step();
        Ok(ActorStep {
            dist,
            log_ratio,
            ratio,
            params_log_ratio,
            index_log_ratio,
            policy_loss,
            entropy,
            index_entropy,
            kl,
            grad_norm,
        })
    }

    /// The critic's step on the minibatch `idx`: the (Huber, as configured) value loss on the
    /// normalised targets, clipped around the rollout's values as configured. Returns the
    /// loss and the gradient's norm before clipping.
    fn critic_step(
        &mut self,
        t: &UpdateTensors,
        idx: &Tensor,
        mean: &MaskedMean,
    ) -> Result<(Tensor, f64), LearnError> {
        let value = self
            .critic
            .forward(&t.critic_in.index_select(0, idx))
            .squeeze_dim(1);
        let target = t.targets.index_select(0, idx);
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
            let old = t.old_v.index_select(0, idx);
            let clipped = &old + (&value - &old).clamp(-c, c);
            value_loss = value_loss.maximum(&loss_of(&(clipped - &target)));
        }
        let value_loss = mean.of(&value_loss);
        self.critic_opt.zero_grad();
        (&value_loss * self.config.value_loss_coef).backward();
        if self.comm.size() > 1 {
            self.critic_opt.all_reduce_grads(self.comm.as_ref())?;
        }
        let grad_norm = self.critic_opt.clip_grad_norm(self.config.max_grad_norm);
        self.critic_opt.step();
        Ok((value_loss, grad_norm))
    }
}

/// A rollout's samples on the device, for the update.
struct UpdateTensors {
    obs: Tensor,
    critic_in: Tensor,
    index: Tensor,
    params: Tensor,
    old_lp: Tensor,
    old_v: Tensor,
    targets: Tensor,
    advantages: Tensor,
    active: Tensor,
    old_params_lp: Tensor,
    old_index_lp: Option<Tensor>,
    /// The rollout policy's head output (with the KL penalty).
    old_out: Option<Tensor>,
    /// The available indices (with masks).
    available: Option<Tensor>,
}

impl UpdateTensors {
    /// `dist` of the samples `idx`, with their unavailable indices masked out (with masks).
    fn masked(&self, dist: ActionDist, idx: &Tensor) -> ActionDist {
        match &self.available {
            Some(available) => dist.masked(&available.index_select(0, idx)),
            None => dist,
        }
    }
}

/// The mean over a minibatch's active samples.
struct MaskedMean {
    /// 1 for the active samples, 0 for the others.
    mask: Tensor,
    /// The number of active samples, at least 1.
    denom: Tensor,
}

impl MaskedMean {
    /// The mean over the samples of `mask`, of a minibatch with `active` active samples over
    /// all ranks (`None` for one rank: the mask holds all of them, and the mean counts them).
    fn new(mask: Tensor, active: Option<f64>) -> Self {
        let denom = match active {
            Some(active) => Tensor::from(active.max(1.0) as f32).to_device(mask.device()),
            None => mask.sum(Kind::Float).clamp_min(1.0),
        };
        Self { mask, denom }
    }

    /// The mean of `x` over the active samples.
    fn of(&self, x: &Tensor) -> Tensor {
        (x * &self.mask).sum(Kind::Float) / &self.denom
    }
}

/// One minibatch of an update, as one rank sees it.
struct Minibatch {
    /// The local indices of this rank's samples of the minibatch.
    local: Vec<i64>,
    /// The minibatch's active samples over all ranks; `None` with one rank (the mean counts
    /// them on the device, as it always has).
    active: Option<f64>,
}

/// What the actor's step leaves for the statistics.
struct ActorStep {
    dist: ActionDist,
    log_ratio: Tensor,
    ratio: Tensor,
    params_log_ratio: Tensor,
    index_log_ratio: Option<Tensor>,
    policy_loss: Tensor,
    entropy: Tensor,
    index_entropy: Option<Tensor>,
    kl: Option<Tensor>,
    grad_norm: f64,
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

/// The update's statistics: means over its minibatches, and the KL penalty's weight it used.
#[derive(Debug, Default)]
pub(crate) struct Losses {
    pub(crate) policy_loss: f64,
    pub(crate) value_loss: f64,
    pub(crate) entropy: f64,
    pub(crate) index_entropy: f64,
    pub(crate) approx_kl: f64,
    pub(crate) clip_fraction: f64,
    pub(crate) first_ratio_dev: f64,
    pub(crate) actor_grad_norm: f64,
    pub(crate) critic_grad_norm: f64,
    pub(crate) params_entropy: f64,
    pub(crate) params_approx_kl: f64,
    pub(crate) params_clip_fraction: f64,
    pub(crate) index_approx_kl: f64,
    pub(crate) index_clip_fraction: f64,
    pub(crate) kl: f64,
    pub(crate) kl_coef: f64,
}

impl Losses {
    /// The sums of `count` minibatches' statistics made their means (all but the first
    /// minibatch's ratio deviation and the KL weight).
    fn average_over(&mut self, count: f64) {
        for x in self.minibatch_means() {
            *x /= count;
        }
        self.actor_grad_norm /= count;
        self.critic_grad_norm /= count;
    }

    /// The statistics that are means over a minibatch's samples, summed over minibatches.
    fn minibatch_means(&mut self) -> [&mut f64; 12] {
        [
            &mut self.policy_loss,
            &mut self.value_loss,
            &mut self.entropy,
            &mut self.index_entropy,
            &mut self.approx_kl,
            &mut self.clip_fraction,
            &mut self.params_entropy,
            &mut self.params_approx_kl,
            &mut self.params_clip_fraction,
            &mut self.index_approx_kl,
            &mut self.index_clip_fraction,
            &mut self.kl,
        ]
    }

    /// The ranks' statistics made those of the whole batch: each rank's minibatch means are
    /// its samples' parts of the global means, so they add up (as does `last_epoch_kl`); the
    /// first minibatch's ratio deviation is the largest over ranks; the gradient norms, taken
    /// after the gradients were summed, are the same on every rank already.
    fn sum_over_ranks(&mut self, comm: &dyn Communicator, last_epoch_kl: &mut f64) {
        let mut fields = self.minibatch_means();
        let mut sums: Vec<f64> = fields.iter().map(|x| **x).collect();
        sums.push(*last_epoch_kl);
        comm.all_reduce_sum_f64(&mut sums);
        for (x, sum) in fields.iter_mut().zip(&sums) {
            **x = *sum;
        }
        *last_epoch_kl = sums[sums.len() - 1];
        let mut max = [self.first_ratio_dev];
        comm.all_reduce_max_f64(&mut max);
        self.first_ratio_dev = max[0];
    }
}

#[cfg(test)]
mod tests {
    use super::adapt_kl_coef;
    use crate::trainer::testing::roi_learner;
    use crate::{MappoConfig, Preset};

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
}
