//! The predator–prey benchmark of the paper, end to end: train MAPPO on any scheme and layout,
//! evaluate checkpoints or baselines with the paper's metrics, render episodes, reproduce the
//! paper's tables.
//!
//! ```text
//! cargo run --release --example predator_prey                  # a short demo, end to end
//! cargo run --release --example predator_prey -- train --scheme roi --layout 2 --preset fast
//! cargo run --release --example predator_prey -- eval --policy runs/roi-layout2/checkpoint
//! cargo run --release --example predator_prey -- render --policy scripted --layout 3
//! cargo run --release --example predator_prey -- reproduce --steps 2000000
//! cargo run --release --example predator_prey -- help train
//! ```

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use hrl_envs::predator_prey::Scheme;
use hrl_examples::experiment::{
    Experiment, FileOverrides, PolicyChoice, parse_layout, parse_scheme,
};
use hrl_learn::{Communicator as _, Preset};

/// The predator–prey benchmark: ROI-guided, end-to-end and shielding MAPPO on three layouts.
///
/// Without a command, runs a short demo: about a minute of ROI-guided training on layout 1
/// (preset `hrl`), an evaluation against the random policy, and a rendered episode.
#[derive(Debug, Parser)]
#[command(about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train MAPPO; writes curve.jsonl, curve.svg, checkpoint/ and experiment.toml into --out.
    Train(TrainArgs),
    /// Evaluate a checkpoint or a baseline policy with the paper's metrics (Markdown table).
    Eval(EvalArgs),
    /// Render one episode as an animated SVG and a still summary (SVG and PNG).
    Render(RenderArgs),
    /// Train and evaluate every scheme × layout within a step budget; write the paper's
    /// Tables 1 and 2 side by side with ours, and the training-curve figures.
    Reproduce(ReproduceArgs),
    /// Write the policy of a checkpoint as a small policy-only checkpoint (the actor and what
    /// inference needs, no critic or optimiser state), e.g. to commit or share it.
    Export(ExportArgs),
}

#[derive(Debug, Args)]
struct ExportArgs {
    /// A training or policy-only checkpoint directory (e.g. runs/roi-layout1/checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// The policy-only checkpoint directory to write (replaced atomically if it exists).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct ExperimentArgs {
    /// Action scheme: roi (ROI-guided), e2e (end-to-end) or shield (shielding MPC).
    #[arg(long)]
    scheme: Option<String>,
    /// Layout: 1 (no obstacles), 2 (obstacles), 3 (obstacles, collisions end the episode).
    #[arg(long)]
    layout: Option<u8>,
    /// Learner preset: hrl (the default: the fast learner with caught prey masked out of the
    /// index and, for ROI-guided, each decision held 4 environment steps and each ROI centred
    /// 4 s ahead of its prey), fast (small nets,
    /// learns in minutes), paper (the paper's settings) or marllib (the paper's settings with
    /// MARLlib's MAPPO algorithm, the learner the paper ran). An experiment file without a
    /// `preset` key is on `fast`.
    #[arg(long)]
    preset: Option<String>,
    /// A TOML experiment file (see examples/configs/); --scheme, --layout and --preset
    /// override what it says.
    #[arg(long)]
    config: Option<PathBuf>,
}

impl ExperimentArgs {
    fn experiment(&self) -> Result<Experiment, String> {
        let overrides = FileOverrides {
            scheme: self.scheme.as_deref().map(parse_scheme).transpose()?,
            layout: self.layout.map(parse_layout).transpose()?,
            preset: self
                .preset
                .as_deref()
                .map(|p| p.parse().map_err(|e: hrl_learn::LearnError| e.to_string()))
                .transpose()?,
        };
        match &self.config {
            Some(path) => Experiment::from_file_with(path, overrides),
            None => Ok(Experiment::new(
                overrides.scheme.unwrap_or(Scheme::Roi),
                overrides.layout.unwrap_or(parse_layout(1)?),
                overrides.preset.unwrap_or(Preset::Hrl),
            )),
        }
    }
}

#[derive(Debug, Args)]
struct TrainArgs {
    #[command(flatten)]
    experiment: ExperimentArgs,
    /// Environment steps to train for (default: the preset's; with --resume, the new total).
    /// With decisions held k steps (`action_repeat`) the learner takes steps / k decisions.
    #[arg(long)]
    steps: Option<u64>,
    /// Seed of the run.
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder (default: runs/<scheme>-layout<n>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in --out from its checkpoint (exactly as if it had not stopped).
    #[arg(long)]
    resume: bool,
    /// Where tensors live: auto, cpu or cuda.
    #[arg(long, value_parser = ["auto", "cpu", "cuda"])]
    device: Option<String>,
    /// Evaluation episodes after training (0 to skip).
    #[arg(long, default_value_t = 200)]
    eval_episodes: usize,
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// scripted, random, or a checkpoint directory (e.g. runs/roi-layout1/checkpoint).
    #[arg(long, default_value = "scripted")]
    policy: String,
    /// Scheme (default: the checkpoint's, else roi).
    #[arg(long)]
    scheme: Option<String>,
    /// Layout (default: the checkpoint's, else 1).
    #[arg(long)]
    layout: Option<u8>,
    /// Number of episodes.
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Seed of the first episode (episode e uses seed + e).
    #[arg(long, default_value_t = 1_000_000)]
    seed: u64,
    /// Draw the ROI radius from [5, 15] m each episode (the paper's generalisation test).
    #[arg(long)]
    random_roi: bool,
    /// Also write the metrics as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Override the low-level settings (ROI design, MPC parameters, backend) with those of this
    /// TOML file, laid out as the [scheme_settings] section of an experiment file: e.g. another
    /// MPC tuning, `[mpc]` / `w_obs = 1000.0`; what the file leaves out stays as the
    /// checkpoint's.
    #[arg(long)]
    settings: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct RenderArgs {
    /// scripted, random, or a checkpoint directory.
    #[arg(long, default_value = "scripted")]
    policy: String,
    /// Scheme (default: the checkpoint's, else roi).
    #[arg(long)]
    scheme: Option<String>,
    /// Layout (default: the checkpoint's, else 2).
    #[arg(long)]
    layout: Option<u8>,
    /// Episode seed.
    #[arg(long, default_value_t = 3)]
    seed: u64,
    /// Output folder.
    #[arg(long, default_value = "runs/render")]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct ReproduceArgs {
    /// Environment steps per training run (the paper: 20,000,000).
    #[arg(long, default_value_t = 300_000)]
    steps: u64,
    /// Learner preset (hrl, fast, paper or marllib; see `train --help`).
    #[arg(long, default_value = "hrl")]
    preset: String,
    /// Evaluation episodes per run (the paper: 1,000).
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Seed of every run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder: one run folder per scheme × layout, results.md, curve figures.
    #[arg(long, default_value = "runs/reproduce")]
    out: PathBuf,
    /// Only these layouts (default: 1, 2, 3).
    #[arg(long, value_delimiter = ',')]
    layouts: Option<Vec<u8>>,
    /// Only these schemes (default: roi, e2e, shield).
    #[arg(long, value_delimiter = ',')]
    schemes: Option<Vec<String>>,
    /// Train nothing: evaluate every run in --out as far as it is trained (runs of different
    /// budgets side by side), skipping scheme × layout pairs without a run; --steps, --preset
    /// and --seed are then ignored.
    #[arg(long)]
    evaluate_only: bool,
}

fn print_metrics(title: &str, metrics: &hrl_envs::predator_prey::EvalMetrics) {
    println!("{title}\n\n{}", metrics.to_markdown());
}

/// `train` as one rank of this process's job (with the `mpi` feature an MPI job, else one
/// process): a rank whose training fails reports it and ends the whole job, so that no rank
/// waits for it.
fn train(args: TrainArgs) -> Result<(), String> {
    let job = hrl_examples::training::start_job()?;
    match train_rank(args, &job) {
        Ok(()) => Ok(()),
        Err(e) if job.size() > 1 => {
            eprintln!("error (rank {} of {}): {e}", job.rank(), job.size());
            job.abort(1)
        }
        Err(e) => Err(e),
    }
}

fn train_rank(args: TrainArgs, job: &hrl_examples::training::Job) -> Result<(), String> {
    let root = job.rank() == 0;
    let mut exp = args.experiment.experiment()?;
    if let Some(seed) = args.seed {
        exp.mappo.seed = seed;
    }
    if let Some(device) = &args.device {
        exp.mappo.device = serde_json::from_value(serde_json::Value::String(device.clone()))
            .map_err(|e| e.to_string())?;
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(exp.label()));
    if args.resume {
        // The run's own experiment, from its checkpoint.
        let ckpt = hrl_learn::Checkpoint::load(&out.join("checkpoint"))
            .map_err(|e| format!("--resume: {e}"))?;
        exp = Experiment::from_meta(&ckpt.meta)?;
    }
    let hold = exp.decision_hold();
    let decisions = args
        .steps
        .map_or(exp.mappo.total_steps, |s| exp.decisions_for(s));
    if !root {
        exp.train_on(
            hrl_examples::training::communicator(job),
            &out,
            args.resume,
            args.steps,
        )?;
        return Ok(());
    }
    if let Some(line) = hrl_examples::training::describe_job(job, exp.mappo.n_envs)? {
        println!("{line}");
    }
    println!(
        "training {} ({} env steps{}, {} envs, {} per update) into {}",
        exp.label(),
        decisions * hold,
        if hold > 1 {
            format!(" = {decisions} decisions held {hold} steps")
        } else {
            String::new()
        },
        exp.mappo.n_envs,
        exp.mappo.steps_per_update,
        out.display()
    );
    let outcome = exp.train_on(
        hrl_examples::training::communicator(job),
        &out,
        args.resume,
        args.steps,
    )?;
    println!(
        "trained in {:.0} s; curve {}, plot {}, checkpoint {}",
        outcome.wall_time_s,
        outcome.run.curve().display(),
        outcome.run.plot().display(),
        outcome.run.checkpoint().display()
    );
    if let Some(steps) = hrl_learn::curve::steps_to_fraction_of_final(&outcome.curve, 0.8, 5) {
        println!("env steps to 80 % of the final reward: {}", steps * hold);
    }
    if args.eval_episodes > 0 {
        let policy = PolicyChoice::parse(&outcome.run.checkpoint().to_string_lossy())?;
        let (metrics, _) = exp.evaluate(&policy, args.eval_episodes, 1_000_000, false)?;
        print_metrics(
            &format!(
                "{} · trained policy · {} episodes",
                exp.label(),
                args.eval_episodes
            ),
            &metrics,
        );
    }
    Ok(())
}

/// The experiment for eval/render: the checkpoint's, with --scheme/--layout overriding, or
/// the defaults.
fn experiment_for(
    policy: &PolicyChoice,
    scheme: Option<&str>,
    layout: Option<u8>,
    default_layout: u8,
) -> Result<Experiment, String> {
    let mut exp = match policy {
        PolicyChoice::Trained(snapshot) => Experiment::from_meta(&snapshot.meta)?,
        _ => Experiment::new(Scheme::Roi, parse_layout(default_layout)?, Preset::Fast),
    };
    if let Some(scheme) = scheme {
        exp.scheme = parse_scheme(scheme)?;
    }
    if let Some(layout) = layout {
        let layout = parse_layout(layout)?;
        exp.env = Experiment::new(exp.scheme, layout, Preset::Fast).env;
        exp.layout = layout;
    }
    Ok(exp)
}

fn eval(args: EvalArgs) -> Result<(), String> {
    let policy = PolicyChoice::parse(&args.policy)?;
    let mut exp = experiment_for(&policy, args.scheme.as_deref(), args.layout, 1)?;
    if let Some(path) = &args.settings {
        exp.scheme_settings = exp.scheme_settings_overridden_by(path)?;
    }
    // A --json that cannot be written fails now, not after the whole evaluation.
    if let Some(dir) = args.json.as_deref().and_then(Path::parent)
        && !dir.as_os_str().is_empty()
        && !dir.is_dir()
    {
        return Err(format!(
            "--json: the folder {} does not exist (create it first)",
            dir.display()
        ));
    }
    let start = std::time::Instant::now();
    let (metrics, episodes) = exp.evaluate(&policy, args.episodes, args.seed, args.random_roi)?;
    let steps: usize = episodes.iter().map(|e| e.steps).sum();
    print_metrics(
        &format!(
            "{} · {} policy{}{} · {} episodes from seed {}",
            exp.label(),
            policy.label(),
            if args.random_roi {
                " · ROI radius 5–15 m"
            } else {
                ""
            },
            args.settings
                .as_ref()
                .map_or_else(String::new, |p| format!(" · settings {}", p.display())),
            args.episodes,
            args.seed
        ),
        &metrics,
    );
    println!(
        "{steps} env steps in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    if let Some(path) = args.json {
        let json = serde_json::to_string_pretty(&metrics).map_err(|e| e.to_string())?;
        std::fs::write(&path, json).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("metrics written to {}", path.display());
    }
    Ok(())
}

fn render(args: RenderArgs) -> Result<(), String> {
    let policy = PolicyChoice::parse(&args.policy)?;
    let exp = experiment_for(&policy, args.scheme.as_deref(), args.layout, 2)?;
    let (animated, still) = exp.render(&policy, args.seed, &args.out)?;
    println!(
        "animated episode: {}\nsummary:          {} (and .svg)",
        animated.display(),
        still.display()
    );
    Ok(())
}

fn export(args: ExportArgs) -> Result<(), String> {
    let snapshot = hrl_learn::PolicySnapshot::load(&args.checkpoint)
        .map_err(|e| format!("--checkpoint: {e}"))?;
    snapshot
        .save(&args.out)
        .map_err(|e| format!("--out: {e}"))?;
    let bytes: u64 = std::fs::read_dir(&args.out)
        .map_err(|e| format!("cannot list {}: {e}", args.out.display()))?
        .filter_map(|entry| entry.ok()?.metadata().ok())
        .map(|m| m.len())
        .sum();
    println!(
        "policy of {} written to {} ({:.0} kB); use it with `eval --policy {}` or `render --policy {}`",
        args.checkpoint.display(),
        args.out.display(),
        bytes as f64 / 1e3,
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

fn demo() -> Result<(), String> {
    let out = Path::new("runs/demo");
    let mut exp = Experiment::new(Scheme::Roi, parse_layout(1)?, Preset::Hrl);
    let env_steps = 400_000;
    exp.mappo.total_steps = exp.decisions_for(env_steps);
    println!(
        "hrl predator–prey demo: ROI-guided MAPPO on layout 1, {env_steps} env steps (preset hrl: \
         {} decisions, each held {} steps, each ROI {} s ahead of its prey), then evaluation and a rendered episode. Outputs go to \
         {}. (`--help` lists the commands.)\n",
        exp.mappo.total_steps,
        exp.decision_hold(),
        exp.scheme_settings.reference_lead,
        out.display()
    );
    if out.join("checkpoint").exists() {
        std::fs::remove_dir_all(out).map_err(|e| format!("cannot clear {}: {e}", out.display()))?;
    }
    let outcome = exp.train(out, false, None)?;
    let checkpoint = outcome.run.checkpoint();
    let trained = PolicyChoice::parse(&checkpoint.to_string_lossy())?;
    let episodes = 200;
    let (ours, _) = exp.evaluate(&trained, episodes, 1_000_000, false)?;
    let (random, _) = exp.evaluate(&PolicyChoice::Random, episodes, 1_000_000, false)?;
    println!(
        "\n| policy | full capture [%] | avg. capture time | collision episodes per 1,000 | mean normalised reward |\n| --- | --- | --- | --- | --- |"
    );
    for (name, m) in [("trained (ROI-guided MAPPO)", &ours), ("random", &random)] {
        println!(
            "| {name} | {:.1} | {} | {:.0} | {:.3} |",
            100.0 * m.full_capture_rate,
            m.avg_capture_time.map_or("–".into(), |t| format!("{t:.1}")),
            m.collision_episodes_per_1000,
            m.mean_normalized_reward
        );
    }
    let (animated, still) = exp.render(&trained, 3, &out.join("render"))?;
    println!(
        "\noutputs:\n  training curve   {}\n  curve plot       {}\n  checkpoint       {}\n  animated episode {}\n  episode summary  {} (and .svg)\n\nnext: `cargo run --release --example predator_prey -- eval --policy {}` or `-- --help`",
        outcome.run.curve().display(),
        outcome.run.plot().display(),
        checkpoint.display(),
        animated.display(),
        still.display(),
        checkpoint.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    hrl_examples::finish(match cli.command {
        None => demo(),
        Some(Command::Train(args)) => train(args),
        Some(Command::Eval(args)) => eval(args),
        Some(Command::Render(args)) => render(args),
        Some(Command::Export(args)) => export(args),
        Some(Command::Reproduce(args)) => {
            hrl_examples::reproduce::run(&hrl_examples::reproduce::Options {
                steps: args.steps,
                evaluate_only: args.evaluate_only,
                preset: args.preset,
                episodes: args.episodes,
                seed: args.seed,
                out: args.out,
                layouts: args.layouts.unwrap_or_else(|| vec![1, 2, 3]),
                schemes: args
                    .schemes
                    .unwrap_or_else(|| vec!["roi".into(), "e2e".into(), "shield".into()]),
            })
        }
    })
}
