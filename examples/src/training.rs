//! Training an [`Experiment`]: in one process, or as one rank of the ranks of a
//! [`Communicator`] (with the `mpi` feature, an MPI job: rank 0 alone writes the run
//! directory and draws the progress bar).

use std::path::Path;

use hrl_learn::{Communicator, SingleProcess};

use crate::experiment::Experiment;

/// What a training run produced.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The run directory (curve, plot, checkpoint).
    pub run: hrl_learn::RunDir,
    /// The curve (empty on every rank but rank 0, which alone writes it).
    pub curve: Vec<hrl_learn::CurveRow>,
    /// Seconds of training in total.
    pub wall_time_s: f64,
}

impl Experiment {
    /// Trains (or with `resume`, continues the run in `out` up to `total_env_steps`
    /// environment steps when given, else to the learner's `total_steps` decisions), with a
    /// progress bar, writing curve, plot and checkpoints into `out`.
    ///
    /// # Errors
    /// An `out` that already holds a run (without `resume`), a missing or mismatched
    /// checkpoint (with it), or a failure during training.
    pub fn train(
        &self,
        out: &Path,
        resume: bool,
        total_env_steps: Option<u64>,
    ) -> Result<TrainOutcome, String> {
        self.train_on(Box::new(SingleProcess), out, resume, total_env_steps)
    }

    /// [`train`](Self::train) as one rank of the ranks of `comm`, which step their shares of
    /// the `n_envs` copies; rank 0 alone writes into `out` (which every rank must see to
    /// resume) and draws the progress bar.
    ///
    /// # Errors
    /// As [`train`](Self::train); a rank that gets one must abort the job
    /// ([`Communicator::abort`]).
    pub fn train_on(
        &self,
        comm: Box<dyn Communicator>,
        out: &Path,
        resume: bool,
        total_env_steps: Option<u64>,
    ) -> Result<TrainOutcome, String> {
        if total_env_steps == Some(0) {
            return Err("0 training steps: expected at least 1 environment step".into());
        }
        let root = comm.rank() == 0;
        let total_steps = total_env_steps.map(|steps| self.decisions_for(steps));
        let run = hrl_learn::RunDir::new(out);
        let make_env = |_| {
            self.make_env()
                .map_err(hrl_learn::LearnError::InvalidConfig)
        };
        let mut learner = if resume {
            hrl_learn::Mappo::resume_on(comm, &run.checkpoint(), make_env, total_steps)
                .map_err(|e| format!("--resume: {e}"))?
        } else {
            if run.checkpoint().join("checkpoint.json").exists() {
                return Err(format!(
                    "{} already holds a training run: pass --resume to continue it, or choose another --out",
                    out.display()
                ));
            }
            let mut mappo = self.mappo.clone();
            if let Some(steps) = total_steps {
                mappo.total_steps = steps;
            }
            hrl_learn::Mappo::new_on(comm, mappo, make_env, self.to_meta())
                .map_err(|e| e.to_string())?
        };
        let total = learner.config().total_steps;
        let mut quiet = hrl_learn::Quiet;
        let mut progress;
        let observer: &mut dyn hrl_learn::TrainObserver = if root {
            self.write_experiment_file(out, total)?;
            progress = hrl_learn::ProgressObserver::new(total, learner.counters().env_steps, 1)
                .with_decision_hold(self.decision_hold());
            &mut progress
        } else {
            &mut quiet
        };
        learner
            .train(Some(&run), observer)
            .map_err(|e| e.to_string())?;
        let curve = if root {
            hrl_learn::curve::read_curve(&run.curve()).map_err(|e| e.to_string())?
        } else {
            Vec::new()
        };
        Ok(TrainOutcome {
            wall_time_s: learner.counters().wall_time_s,
            run,
            curve,
        })
    }

    /// Writes `out/experiment.toml`: what this invocation trains, its budget the learner's
    /// `total` (which a `--steps` given here overrides).
    fn write_experiment_file(&self, out: &Path, total: u64) -> Result<(), String> {
        std::fs::create_dir_all(out)
            .map_err(|e| format!("cannot create {}: {e}", out.display()))?;
        let mut written = self.clone();
        written.mappo.total_steps = total;
        let text = toml::to_string(&written).map_err(|e| e.to_string())?;
        std::fs::write(out.join("experiment.toml"), text)
            .map_err(|e| format!("cannot write {}: {e}", out.display()))
    }
}

/// The ranks `predator_prey train` runs on: with the `mpi` feature, this process's rank of
/// the MPI job it was started in (started alone, a job of one), else this process alone.
#[cfg(feature = "mpi")]
pub type Job = hrl_learn::MpiCommunicator;
/// The ranks `predator_prey train` runs on: with the `mpi` feature, this process's rank of
/// the MPI job it was started in (started alone, a job of one), else this process alone.
#[cfg(not(feature = "mpi"))]
pub type Job = SingleProcess;

/// Joins the job this process was started in (with the `mpi` feature: initialises MPI and
/// shares the host's cores among its ranks there).
///
/// # Errors
/// MPI cannot be initialised.
pub fn start_job() -> Result<Job, String> {
    #[cfg(feature = "mpi")]
    {
        let job = hrl_learn::MpiCommunicator::init().map_err(|e| e.to_string())?;
        job.share_host_cores().map_err(|e| e.to_string())?;
        Ok(job)
    }
    #[cfg(not(feature = "mpi"))]
    Ok(SingleProcess)
}

/// What rank 0 says of the job before training: ranks, hosts and copies per rank (nothing
/// for one process without MPI).
///
/// # Errors
/// More ranks than `n_envs` copies.
pub fn describe_job(job: &Job, n_envs: usize) -> Result<Option<String>, String> {
    if !cfg!(feature = "mpi") {
        return Ok(None);
    }
    let copies = hrl_learn::copies_per_rank(n_envs, job.size()).map_err(|e| e.to_string())?;
    let copies: Vec<String> = copies.iter().map(ToString::to_string).collect();
    Ok(Some(format!(
        "MPI: {} rank(s), environment copies per rank: {} (of n_envs = {n_envs}); rank 0, on \
         {}, writes the run",
        job.size(),
        copies.join(", "),
        host_name(job)
    )))
}

#[cfg(feature = "mpi")]
fn host_name(job: &Job) -> String {
    job.host_name()
}

#[cfg(not(feature = "mpi"))]
fn host_name(_job: &Job) -> String {
    "this host".into()
}

/// A communicator of `job` for a learner.
// (`Job` is `Copy` without the `mpi` feature, a shared handle with it.)
#[allow(clippy::clone_on_copy)]
pub fn communicator(job: &Job) -> Box<dyn Communicator> {
    Box::new(job.clone())
}
