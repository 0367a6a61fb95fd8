//! The training loop: rollout and PPO update until the step budget is spent, one curve row
//! per update, with the curve, checkpoints and plot written into a [`RunDir`] and each row
//! handed to a [`TrainObserver`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use hrl_core::MultiAgentEnv;

use crate::curve::{self, CurveRow};
use crate::rollout::{EpisodeStats, Rollout};
use crate::{Communicator, LearnError, Mappo, MappoConfig};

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
    ///
    /// With several ranks ([`new_on`](Self::new_on)), every rank calls it; rank 0 alone
    /// writes into `run` and tells `observer`, and all ranks return together once it has
    /// written. A rank that gets an error must [`abort`](crate::Communicator::abort) the job.
    pub fn train(
        &mut self,
        run: Option<&RunDir>,
        observer: &mut dyn TrainObserver,
    ) -> Result<(), LearnError> {
        let root = self.comm.rank() == 0;
        let run = run.filter(|_| root);
        let observer: &mut dyn TrainObserver = if root { observer } else { &mut Quiet };
        if let Some(run) = run {
            std::fs::create_dir_all(run.root()).map_err(|e| LearnError::io(run.root(), e))?;
            curve::truncate_curve(&run.curve(), self.counters.updates)?;
        }
        let result = self.train_loop(run, observer);
        observer.on_finish();
        if result.is_ok() {
            self.comm.barrier();
        }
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
        self.finish_update(batch, started)
    }

    /// The second half of [`update`](Self::update): the PPO update on `batch` (this
    /// learner's [`collect`](Self::collect) of the next update), the counters advanced and
    /// the curve row (its wall time counted from now).
    ///
    /// # Errors
    /// libtorch failed, or (with several ranks) the ranks' parameters diverged.
    pub fn update_with(&mut self, batch: Rollout) -> Result<CurveRow, LearnError> {
        self.finish_update(batch, Instant::now())
    }

    fn finish_update(&mut self, batch: Rollout, started: Instant) -> Result<CurveRow, LearnError> {
        let losses = self.learn_losses(&batch)?;
        self.check_ranks_agree()?;
        let stats = EpisodeSums::over_ranks(&batch.stats, self.comm.as_ref());
        let steps = self.config.steps_per_update as u64;
        self.counters.updates += 1;
        self.counters.env_steps += steps;
        self.counters.episodes += stats.episodes;
        let elapsed = started.elapsed().as_secs_f64();
        self.counters.wall_time_s += elapsed;
        let has_index = self.spec.n_choices.is_some();
        Ok(CurveRow {
            update: self.counters.updates,
            env_steps: self.counters.env_steps,
            wall_time_s: self.counters.wall_time_s,
            episodes: stats.episodes,
            mean_reward: stats.mean(EpisodeSums::RETURN),
            mean_normalized_reward: stats.mean(EpisodeSums::NORMALIZED),
            success_rate: stats.mean(EpisodeSums::SUCCESS),
            collisions_per_episode: stats.mean(EpisodeSums::COLLISIONS),
            mean_episode_len: stats.mean(EpisodeSums::LENGTH),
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
            index_agreement: stats.index_agreement(),
            steps_per_s: steps as f64 / elapsed.max(1e-9),
        })
    }

    /// With several ranks, checks that every rank holds rank 0's parameters after an update
    /// (their sums, in f64, are equal): the summed gradients and the Adam step are the same on
    /// every rank, so they differ only if the MPI library's sums did. Collective.
    fn check_ranks_agree(&self) -> Result<(), LearnError> {
        if self.comm.size() == 1 {
            return Ok(());
        }
        let mine = [self.actor_opt.param_sum(), self.critic_opt.param_sum()];
        let (differing, root) = crate::comm::differ_from_root(self.comm.as_ref(), mine);
        if differing > 0 {
            return Err(LearnError::Distributed(format!(
                "after update {}, {} of {} ranks hold other parameters than rank 0 (rank {}: \
                 actor and critic sums {:?}, rank 0: {:?})",
                self.counters.updates + 1,
                differing,
                self.comm.size(),
                self.comm.rank(),
                mine,
                root
            )));
        }
        Ok(())
    }
}

/// The sums and counts of the statistics of a rollout's finished episodes, over all ranks.
struct EpisodeSums {
    /// (sum, count) of each statistic, indexed by the constants below.
    sums: [(f64, f64); 5],
    episodes: u64,
    hinted: f64,
    agreed: f64,
}

impl EpisodeSums {
    const RETURN: usize = 0;
    const NORMALIZED: usize = 1;
    const SUCCESS: usize = 2;
    const COLLISIONS: usize = 3;
    const LENGTH: usize = 4;

    /// The sums of this rank's `stats`, summed over the ranks of `comm`.
    fn over_ranks(stats: &EpisodeStats, comm: &dyn Communicator) -> Self {
        let sum = |v: &[f64]| (v.iter().sum::<f64>(), v.len() as f64);
        let success: Vec<f64> = stats
            .successes
            .iter()
            .map(|s| f64::from(u8::from(*s)))
            .collect();
        let collisions: Vec<f64> = stats.collisions.iter().map(|c| *c as f64).collect();
        let lengths: Vec<f64> = stats.lengths.iter().map(|c| *c as f64).collect();
        let sums = [
            sum(&stats.returns),
            sum(&stats.normalized),
            sum(&success),
            sum(&collisions),
            sum(&lengths),
        ];
        let mut flat: Vec<f64> = sums.iter().flat_map(|(s, n)| [*s, *n]).collect();
        flat.extend([stats.hinted as f64, stats.agreed as f64]);
        comm.all_reduce_sum_f64(&mut flat);
        let pair = |i: usize| (flat[2 * i], flat[2 * i + 1]);
        Self {
            sums: [pair(0), pair(1), pair(2), pair(3), pair(4)],
            episodes: flat[2 * Self::RETURN + 1] as u64,
            hinted: flat[10],
            agreed: flat[11],
        }
    }

    /// The mean of statistic `which` over the episodes that have it (none without).
    fn mean(&self, which: usize) -> Option<f64> {
        let (sum, n) = self.sums[which];
        (n > 0.0).then(|| sum / n)
    }

    /// The fraction of the active decisions with an index hint that chose it.
    fn index_agreement(&self) -> Option<f64> {
        (self.hinted > 0.0).then(|| self.agreed / self.hinted)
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
