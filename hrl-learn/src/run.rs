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
        // The curve before the checkpoint: a checkpoint is never ahead of the curve, which a
        // resumed run truncates to it.
        let mut files: Vec<Box<dyn RunFile<E>>> = match run {
            Some(run) => vec![
                Box::new(CurveFile::new(run)),
                Box::new(Checkpoints::new(run, Every(self.config.checkpoint_every))),
            ],
            None => Vec::new(),
        };
        while self.counters.env_steps < self.config.total_steps {
            let row = self.update()?;
            let last = self.counters.env_steps >= self.config.total_steps;
            for file in &mut files {
                if file.every().due(self.counters.updates, last) {
                    file.after_update(self, &row)?;
                }
            }
            observer.on_update(&row, &self.config);
        }
        // In the reverse order, as scopes end: the last checkpoint before the plot.
        for file in files.iter_mut().rev() {
            file.finish(self)?;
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

/// How often an observer of the training loop acts: after every `n`-th update (none before
/// the last with 0) and always after the last.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Every(u64);

impl Every {
    /// Whether the observer acts after update `update`, the run's last when `last`.
    fn due(self, update: u64, last: bool) -> bool {
        last || (self.0 > 0 && update % self.0 == 0)
    }
}

/// What the training loop writes into its [`RunDir`], as an observer of the loop: after the
/// updates its [`Every`] names (in the order the observers were listed), and once when the
/// loop has ended (in the reverse order).
trait RunFile<E> {
    /// After which updates it writes.
    fn every(&self) -> Every;
    /// Writes after an update whose curve row is `row`.
    fn after_update(&mut self, learner: &Mappo<E>, row: &CurveRow) -> Result<(), LearnError>;
    /// Writes when the loop has ended.
    fn finish(&mut self, learner: &Mappo<E>) -> Result<(), LearnError>;
}

/// The curve: a row appended after every update, plotted when the loop has ended.
struct CurveFile {
    curve: PathBuf,
    plot: PathBuf,
}

impl CurveFile {
    fn new(run: &RunDir) -> Self {
        Self {
            curve: run.curve(),
            plot: run.plot(),
        }
    }
}

impl<E: MultiAgentEnv + Send> RunFile<E> for CurveFile {
    fn every(&self) -> Every {
        Every(1)
    }

    fn after_update(&mut self, _learner: &Mappo<E>, row: &CurveRow) -> Result<(), LearnError> {
        curve::append_row(&self.curve, row)
    }

    fn finish(&mut self, _learner: &Mappo<E>) -> Result<(), LearnError> {
        let rows = curve::read_curve(&self.curve)?;
        curve::plot_curves(&self.plot, "training curve", &[("MAPPO".into(), rows)])
    }
}

/// The checkpoint: saved after the updates `every` names, and when the loop has ended
/// without an update (so that every trained run directory holds one).
struct Checkpoints {
    dir: PathBuf,
    every: Every,
}

impl Checkpoints {
    fn new(run: &RunDir, every: Every) -> Self {
        Self {
            dir: run.checkpoint(),
            every,
        }
    }
}

impl<E: MultiAgentEnv + Send> RunFile<E> for Checkpoints {
    fn every(&self) -> Every {
        self.every
    }

    fn after_update(&mut self, learner: &Mappo<E>, _row: &CurveRow) -> Result<(), LearnError> {
        learner.save(&self.dir)
    }

    fn finish(&mut self, learner: &Mappo<E>) -> Result<(), LearnError> {
        if learner.counters.updates == 0 {
            learner.save(&self.dir)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::Every;

    #[test]
    fn an_observer_acts_every_n_updates_and_after_the_last() {
        let due = |every: u64, last: u64| -> Vec<u64> {
            (1..=last)
                .filter(|&u| Every(every).due(u, u == last))
                .collect()
        };
        assert_eq!(due(3, 7), [3, 6, 7]);
        assert_eq!(due(3, 6), [3, 6]);
        assert_eq!(due(0, 7), [7], "0: only after the last");
        assert_eq!(due(1, 3), [1, 2, 3]);
    }
}
