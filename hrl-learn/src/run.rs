//! The training loop: rollout and PPO update until the step budget is spent, one curve row
//! per update, with the curve, checkpoints and plot written into a [`RunDir`] and each row
//! handed to a [`TrainObserver`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use hrl_core::MultiAgentEnv;

use crate::curve::{self, CurveRow};
use crate::{LearnError, Mappo, MappoConfig};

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

impl<E: MultiAgentEnv + Send> Mappo<E> {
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
}
