//! Issue 25: data-parallel MAPPO over MPI gives the run of one process. Two ranks with
//! `n_envs` = 8 (four copies each) against one process with the same 8 copies, on the
//! predator–prey ROI scheme (layout 1, the fast learner on small nets):
//!
//! - the first rollout is bit for bit the same: every rank's samples (observations, critic
//!   inputs, sampled indices and parameters, log-probabilities, values, rewards) equal the
//!   single process's samples of the same copies, and so do the episodes that ended;
//! - after the first update, the parameters agree to within [`FIRST_UPDATE_TOLERANCE`] (the
//!   gradients are summed in another order: the minibatch's samples split by rank, then
//!   MPI's sum);
//! - the drift after 10 updates is printed (not asserted: once a parameter differs in its
//!   last bit, an action sample can flip and the runs' episodes part).
//!
//! `cargo test --release -p hrl-learn --features mpi --test mpi_equivalence` starts the binary
//! under `mpirun --allow-run-as-root --oversubscribe -np 2` itself (when it is not already one
//! rank of an MPI job); without `mpirun` it fails, saying so.

use std::process::{Command, ExitCode};

use hrl_envs::predator_prey::{Layout, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings};
use hrl_learn::{
    Communicator, DeviceChoice, LearnError, Mappo, MappoConfig, MpiCommunicator, Preset,
    RolloutColumns,
};

/// The largest difference of a parameter after the first update that counts as the same
/// update: f32 gradients summed in another order differ in their last bits (≈ 1e-7 of their
/// size), and Adam's first steps move each parameter by about the learning rate (1e-3) times
/// a ratio of moments that such a difference changes in its last bits too.
const FIRST_UPDATE_TOLERANCE: f32 = 1e-5;

const RANKS: usize = 2;
const UPDATES: usize = 10;

fn main() -> ExitCode {
    if std::env::var_os("OMPI_COMM_WORLD_SIZE").is_none() && std::env::var_os("PMI_SIZE").is_none()
    {
        return launch_under_mpirun();
    }
    let comm = match MpiCommunicator::init() {
        Ok(comm) => comm,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    match compare(&comm) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rank {}: FAILED: {e}", comm.rank());
            comm.abort(1)
        }
    }
}

/// Runs this binary as `RANKS` ranks of an MPI job on this host.
fn launch_under_mpirun() -> ExitCode {
    let exe = match std::env::current_exe() {
        Ok(exe) => exe,
        Err(e) => {
            eprintln!("error: cannot find this test's binary: {e}");
            return ExitCode::FAILURE;
        }
    };
    let status = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "-np"])
        .arg(RANKS.to_string())
        .arg(exe)
        .status();
    match status {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(s) => {
            eprintln!("error: mpirun -np {RANKS} of the equivalence test ended with {s}");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!(
                "error: cannot run mpirun ({e}); this test needs Open MPI \
                 (Debian: apt-get install openmpi-bin libopenmpi-dev)"
            );
            ExitCode::FAILURE
        }
    }
}

fn make_env(_: usize) -> Result<SchemeEnv, LearnError> {
    SchemeEnv::new(
        Scheme::Roi,
        PredatorPreyConfig::layout(Layout::One),
        SchemeSettings::default(),
    )
    .map_err(|e| LearnError::InvalidConfig(e.to_string()))
}

/// 8 copies of 250 steps per update (episodes end and new ones start within a rollout),
/// 32-unit nets, one libtorch thread.
fn config() -> MappoConfig {
    MappoConfig {
        rollout_torch_threads: 1,
        learn_torch_threads: 1,
        n_envs: 8,
        steps_per_update: 2_000,
        total_steps: 20_000,
        actor_hidden: vec![32, 32],
        critic_hidden: vec![32, 32],
        seed: 7,
        device: DeviceChoice::Cpu,
        ..MappoConfig::preset(Preset::Fast)
    }
}

fn compare(comm: &MpiCommunicator) -> Result<(), String> {
    let text = |e: LearnError| e.to_string();
    if comm.size() != RANKS {
        return Err(format!("expected {RANKS} ranks, got {}", comm.size()));
    }
    let mut single = Mappo::new(config(), make_env, serde_json::Value::Null).map_err(text)?;
    let mut ranked = Mappo::new_on(
        Box::new(comm.clone()),
        config(),
        make_env,
        serde_json::Value::Null,
    )
    .map_err(text)?;
    let copies = ranked.env_range();
    let whole = single.collect().map_err(text)?;
    let part = ranked.collect().map_err(text)?;
    let n_agents = hrl_core::Episodic::n_agents(&make_env(0).map_err(text)?);
    same_samples(&whole.columns(), &part.columns(), copies, 8, n_agents)?;
    let single_row = single.update_with(whole).map_err(text)?;
    let ranked_row = ranked.update_with(part).map_err(text)?;
    let (ra, rb) = (single_row.mean_reward, ranked_row.mean_reward);
    let same_reward =
        matches!((ra, rb), (Some(a), Some(b)) if (a - b).abs() <= 1e-9 * a.abs().max(1.0));
    if single_row.episodes != ranked_row.episodes || single_row.episodes == 0 || !same_reward {
        return Err(format!(
            "episodes that ended in the first rollout: {} with mean reward {ra:?} in one \
             process, {} with {rb:?} over the ranks",
            single_row.episodes, ranked_row.episodes
        ));
    }
    let (first, first_relative) = difference(&single, &ranked)?;
    if comm.rank() == 0 {
        println!(
            "rollout 1: rank samples bit-identical to one process ({} episodes ended; mean \
             reward {:?} vs {:?})",
            single_row.episodes, single_row.mean_reward, ranked_row.mean_reward
        );
        println!(
            "update 1: parameters differ by at most {first:e} (tolerance \
             {FIRST_UPDATE_TOLERANCE:e}), relative L2 {first_relative:e}"
        );
    }
    if first > FIRST_UPDATE_TOLERANCE {
        return Err(format!(
            "after the first update the parameters differ by up to {first:e}, more than \
             {FIRST_UPDATE_TOLERANCE:e}"
        ));
    }
    for update in 2..=UPDATES {
        let a = single.update().map_err(text)?;
        let b = ranked.update().map_err(text)?;
        let (drift, relative) = difference(&single, &ranked)?;
        if comm.rank() == 0 {
            println!(
                "update {update}: parameters differ by at most {drift:e}, relative L2 \
                 {relative:e}; episodes {} vs {}, mean reward {:?} vs {:?}",
                a.episodes, b.episodes, a.mean_reward, b.mean_reward
            );
        }
    }
    Ok(())
}

/// The largest absolute difference between the two learners' parameters and the norm of
/// the difference relative to the single process's parameters' (both are the same on every
/// rank: the single process on each, and the ranks' learner after its summed step).
fn difference<E: hrl_core::MultiAgentEnv + Send>(
    a: &Mappo<E>,
    b: &Mappo<E>,
) -> Result<(f32, f64), String> {
    let (pa, pb) = (
        a.parameters().map_err(|e| e.to_string())?,
        b.parameters().map_err(|e| e.to_string())?,
    );
    if pa.len() != pb.len() {
        return Err(format!("{} parameters vs {}", pa.len(), pb.len()));
    }
    let max = pa
        .iter()
        .zip(&pb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0_f32, f32::max);
    let norm = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>().sqrt();
    let diff = norm(&mut pa.iter().zip(&pb).map(|(x, y)| f64::from(x - y)));
    Ok((
        max,
        diff / norm(&mut pa.iter().map(|x| f64::from(*x))).max(1e-30),
    ))
}

/// Every sample of `part` (this rank's copies `copies` of `n_envs`) is bit for bit the
/// sample of the same copy, step and agent in `whole`.
fn same_samples(
    whole: &RolloutColumns<'_>,
    part: &RolloutColumns<'_>,
    copies: std::ops::Range<usize>,
    n_envs: usize,
    n_agents: usize,
) -> Result<(), String> {
    let n_whole = whole.index.len();
    let n_part = part.index.len();
    if n_part * n_envs != n_whole * copies.len() {
        return Err(format!(
            "{n_part} samples on this rank for copies {copies:?}, {n_whole} in one process"
        ));
    }
    // Sample (t · n + e) · A + a of the whole is (t · m + e − first) · A + a of the part.
    let local_envs = copies.len();
    let map = |s: usize| {
        let (a, step) = (s % n_agents, s / n_agents);
        let (t, e) = (step / local_envs, step % local_envs);
        (t * n_envs + e + copies.start) * n_agents + a
    };
    let check = |name: &str, w: &[u32], p: &[u32], width: usize| -> Result<(), String> {
        for s in 0..n_part {
            let g = map(s);
            if w[g * width..(g + 1) * width] != p[s * width..(s + 1) * width] {
                return Err(format!(
                    "{name} of sample {s} of this rank (copy {}, one process's sample {g}) differs",
                    copies.start + (s / n_agents) % local_envs
                ));
            }
        }
        Ok(())
    };
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    let width = |v: &[f32], w: &[f32]| (v.len() / n_part, w.len() / n_whole);
    for (name, w, p) in [
        ("observation", whole.obs, part.obs),
        ("critic input", whole.critic_in, part.critic_in),
        ("sampled parameters", whole.params, part.params),
        ("log-probability", whole.log_prob, part.log_prob),
        ("value", whole.value, part.value),
        ("reward", whole.reward, part.reward),
    ] {
        let (wp, ww) = width(p, w);
        if wp != ww {
            return Err(format!(
                "{name}: {wp} numbers a sample here, {ww} in one process"
            ));
        }
        check(name, &bits(w), &bits(p), wp)?;
    }
    let index = |v: &[i64]| v.iter().map(|x| *x as u32).collect::<Vec<u32>>();
    check("sampled index", &index(whole.index), &index(part.index), 1)
}
