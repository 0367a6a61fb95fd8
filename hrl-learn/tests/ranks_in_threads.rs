//! Data-parallel MAPPO (issue 25) without MPI: two ranks that are two threads of this process,
//! on a [`Communicator`] of the test's own, against one process on the same copies. The same
//! checks as the MPI equivalence test (`tests/mpi_equivalence.rs`, feature `mpi`), on the
//! small waypoint environment, so that every `cargo test` runs the layer's logic: the
//! rollout's samples bit for bit, the parameters after one update within float reduction
//! order, rank 0 alone writing the run, and more ranks than copies refused.

mod common;

use std::sync::{Arc, Barrier, Mutex};

use common::{Env, make_env, temp_dir};
use hrl_learn::{
    Communicator, DeviceChoice, LearnError, Mappo, MappoConfig, Preset, Quiet, RunDir,
};

/// Ranks that are threads of one process: every collective writes each rank's values into
/// its slot, waits for all, and reduces the slots in rank order (the same sum on every rank).
#[derive(Debug, Clone)]
struct ThreadRanks {
    rank: usize,
    size: usize,
    shared: Arc<Shared>,
}

#[derive(Debug)]
struct Shared {
    barrier: Barrier,
    slots: Mutex<Vec<Vec<f64>>>,
}

impl ThreadRanks {
    fn group(size: usize) -> Vec<Self> {
        let shared = Arc::new(Shared {
            barrier: Barrier::new(size),
            slots: Mutex::new(vec![Vec::new(); size]),
        });
        (0..size)
            .map(|rank| Self {
                rank,
                size,
                shared: Arc::clone(&shared),
            })
            .collect()
    }

    /// Every rank's `values`, in rank order.
    fn gather(&self, values: Vec<f64>) -> Vec<Vec<f64>> {
        self.shared.slots.lock().expect("no rank panicked")[self.rank] = values;
        self.shared.barrier.wait();
        let all = self.shared.slots.lock().expect("no rank panicked").clone();
        self.shared.barrier.wait();
        all
    }

    fn reduce(&self, values: &mut [f64], op: fn(f64, f64) -> f64) {
        let all = self.gather(values.to_vec());
        for (i, v) in values.iter_mut().enumerate() {
            *v = all[1..].iter().fold(all[0][i], |acc, r| op(acc, r[i]));
        }
    }
}

impl Communicator for ThreadRanks {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn all_reduce_sum_f32(&self, values: &mut [f32]) {
        let all = self.gather(values.iter().map(|v| f64::from(*v)).collect());
        for (i, v) in values.iter_mut().enumerate() {
            // In f32, as MPI sums f32 buffers.
            *v = all[1..]
                .iter()
                .fold(all[0][i] as f32, |acc, r| acc + r[i] as f32);
        }
    }
    fn all_reduce_sum_f64(&self, values: &mut [f64]) {
        self.reduce(values, |a, b| a + b);
    }
    fn all_reduce_max_f64(&self, values: &mut [f64]) {
        self.reduce(values, f64::max);
    }
    fn broadcast_f64(&self, values: &mut [f64]) {
        let all = self.gather(values.to_vec());
        values.copy_from_slice(&all[0]);
    }
    fn barrier(&self) {
        self.shared.barrier.wait();
    }
    fn abort(&self, code: i32) -> ! {
        eprintln!("rank {} aborts with {code}", self.rank);
        std::process::abort()
    }
}

fn config() -> MappoConfig {
    MappoConfig {
        rollout_torch_threads: 1,
        learn_torch_threads: 1,
        n_envs: 4,
        steps_per_update: 240,
        total_steps: 480,
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        seed: 3,
        device: DeviceChoice::Cpu,
        ..MappoConfig::preset(Preset::Fast)
    }
}

/// What one rank saw: its copies, its first rollout's sampled indices and log-probabilities,
/// and its parameters after the first update.
struct RankRun {
    copies: std::ops::Range<usize>,
    index: Vec<i64>,
    log_prob_bits: Vec<u32>,
    params: Vec<f32>,
}

fn run_rank(comm: ThreadRanks) -> Result<RankRun, LearnError> {
    let mut learner = Mappo::new_on(Box::new(comm), config(), make_env, serde_json::Value::Null)?;
    let rollout = learner.collect()?;
    let columns = rollout.columns();
    let (index, log_prob_bits) = (
        columns.index.to_vec(),
        columns.log_prob.iter().map(|x| x.to_bits()).collect(),
    );
    learner.update_with(rollout)?;
    Ok(RankRun {
        copies: learner.env_range(),
        index,
        log_prob_bits,
        params: learner.parameters()?,
    })
}

#[test]
fn two_ranks_in_threads_give_one_process_s_rollout_and_first_update() {
    let ranks: Vec<RankRun> = std::thread::scope(|s| {
        let handles: Vec<_> = ThreadRanks::group(2)
            .into_iter()
            .map(|comm| s.spawn(move || run_rank(comm)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .expect("no rank panicked")
                    .expect("the rank trains")
            })
            .collect()
    });
    let mut single: Mappo<Env> =
        Mappo::new(config(), make_env, serde_json::Value::Null).expect("the learner builds");
    let rollout = single.collect().expect("the rollout runs");
    let whole = rollout.columns();
    let (n_envs, steps) = (4, 240 / 4);
    let n_agents = whole.index.len() / (n_envs * steps);
    for rank in &ranks {
        let local = rank.copies.len();
        assert_eq!(local, 2, "copies {:?}", rank.copies);
        for (s, (index, lp)) in rank.index.iter().zip(&rank.log_prob_bits).enumerate() {
            let (a, step) = (s % n_agents, s / n_agents);
            let (t, e) = (step / local, step % local);
            let g = (t * n_envs + rank.copies.start + e) * n_agents + a;
            assert_eq!(*index, whole.index[g], "sampled index of sample {s}");
            assert_eq!(
                *lp,
                whole.log_prob[g].to_bits(),
                "log-probability of sample {s}"
            );
        }
    }
    single.update_with(rollout).expect("the update runs");
    let params = single.parameters().expect("the parameters copy");
    assert_eq!(
        ranks[0].params, ranks[1].params,
        "the ranks hold the same parameters"
    );
    let max_diff = params
        .iter()
        .zip(&ranks[0].params)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0_f32, f32::max);
    assert!(
        max_diff < 1e-5,
        "parameters differ by {max_diff:e} after one update"
    );
}

#[test]
fn rank_zero_alone_writes_the_run_and_too_many_ranks_are_refused() {
    let dirs = [temp_dir("ranks-root"), temp_dir("ranks-other")];
    std::thread::scope(|s| {
        for (comm, dir) in ThreadRanks::group(2).into_iter().zip(&dirs) {
            s.spawn(move || {
                let mut learner =
                    Mappo::new_on(Box::new(comm), config(), make_env, serde_json::Value::Null)
                        .expect("the learner builds");
                learner
                    .train(Some(&RunDir::new(dir)), &mut Quiet)
                    .expect("training runs");
                assert_eq!(learner.counters().updates, 2);
            });
        }
    });
    assert!(
        RunDir::new(&dirs[0])
            .checkpoint()
            .join("checkpoint.json")
            .exists()
    );
    assert!(RunDir::new(&dirs[0]).curve().exists());
    assert!(!dirs[1].exists(), "rank 1 wrote into its run directory");
    let _ = std::fs::remove_dir_all(&dirs[0]);
    let mut ranks = ThreadRanks::group(5);
    let err = Mappo::new_on(
        Box::new(ranks.remove(0)),
        config(),
        make_env,
        serde_json::Value::Null,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("5 ranks for 4 environment copies"), "{err}");
}
