//! Goal pads and a moving obstacle, the third tutorial domain (the code is in
//! `hrl_examples::pads`; `docs/tutorials/moving_obstacle.md` walks through it).
//!
//! ```text
//! cargo run --release --example pads -- eval --episodes 50           # scripted and random
//! cargo run --release --example pads -- train --steps 200000 --out runs/pads
//! cargo run --release --example pads -- eval --policy runs/pads/checkpoint --episodes 50
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args as ClapArgs, Parser, Subcommand};
use hrl_core::{EvalSettings, EvalSummary, Policy, RandomPolicy};
use hrl_examples::pads::{PadAssignment, PadsConfig, hierarchical};
use hrl_learn::{
    LearnError, Mappo, MappoConfig, PolicySnapshot, Preset, ProgressObserver, RunDir, TrainedPolicy,
};

/// Goal pads with a moving obstacle: evaluate policies, or train MAPPO on the task.
#[derive(Debug, Parser)]
#[command(about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Evaluate the scripted and random policies (or a trained one, `--policy`).
    Eval {
        #[command(flatten)]
        task: Task,
        /// Episodes per policy.
        #[arg(long, default_value_t = 50)]
        episodes: usize,
        /// Seed of the first episode.
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
        /// A trained policy's checkpoint folder (a run's `checkpoint`) to evaluate instead.
        #[arg(long)]
        policy: Option<PathBuf>,
    },
    /// Train MAPPO (the `fast` preset) on the task; the run folder gets the curve
    /// (`curve.jsonl`, `curve.svg`) and the checkpoint.
    Train {
        #[command(flatten)]
        task: Task,
        /// Environment steps to train.
        #[arg(long, default_value_t = 200_000)]
        steps: u64,
        /// Training seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The run folder.
        #[arg(long)]
        out: PathBuf,
    },
}

/// The task.
#[derive(Debug, ClapArgs)]
struct Task {
    /// Radius of the disk ROI around the chosen pad [m].
    #[arg(long, default_value_t = 2.0)]
    roi_radius: f64,
    /// The task as a JSON object of `PadsConfig` fields (the rest keep their defaults), e.g.
    /// '{"obstacle_speed": 1.2, "shaping": {"kind": "none"}}'.
    #[arg(long)]
    config: Option<String>,
}

impl Task {
    fn config(&self) -> Result<PadsConfig, String> {
        let config: PadsConfig = match &self.config {
            Some(json) => serde_json::from_str(json).map_err(|e| format!("--config: {e}"))?,
            None => PadsConfig::default(),
        };
        // Builds (and so validates) once before anything runs.
        hierarchical(config.clone(), self.roi_radius).map_err(|e| e.to_string())?;
        Ok(config)
    }
}

const HEADER: &str = "| policy | episodes | all pads occupied | mean steps to occupy them | obstacle contacts | robot–robot contacts / episode | MPC fallbacks | mean return |\n\
                      | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |";

fn row(name: &str, s: &EvalSummary) -> String {
    let n = s.episodes as f64;
    format!(
        "| {name} | {} | {:.0} % | {} | {:.0} | {:.2} | {} | {:.2} |",
        s.episodes,
        100.0 * s.success_rate.unwrap_or(0.0),
        s.mean_decisions_to_success
            .map_or("–".to_string(), |t| format!("{t:.1}")),
        s.obstacle_collisions_per_episode * n,
        // Both robots of a pair report the contact.
        s.agent_collisions_per_episode / 2.0,
        s.controller_fallbacks,
        s.mean_return,
    )
}

fn evaluate<P: Policy>(
    config: &PadsConfig,
    roi_radius: f64,
    make_policy: impl Fn() -> P + Sync,
    episodes: usize,
    seed: u64,
) -> Result<EvalSummary, String> {
    let records = hrl_core::evaluate(
        || hierarchical(config.clone(), roi_radius),
        make_policy,
        &EvalSettings::new(episodes, seed),
        |_, record| record,
    )
    .map_err(|e| e.to_string())?;
    Ok(EvalSummary::of(&records))
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Eval {
            task,
            episodes,
            seed,
            policy,
        } => {
            let config = task.config()?;
            println!("{HEADER}");
            if let Some(dir) = policy {
                let snapshot = PolicySnapshot::load(&dir).map_err(|e| e.to_string())?;
                TrainedPolicy::new(&snapshot, true).map_err(|e| e.to_string())?;
                let trained = evaluate(
                    &config,
                    task.roi_radius,
                    || TrainedPolicy::new(&snapshot, true).expect("built once above"),
                    episodes,
                    seed,
                )?;
                println!("{}", row(&format!("trained ({})", dir.display()), &trained));
            } else {
                let scripted = evaluate(
                    &config,
                    task.roi_radius,
                    || PadAssignment::new(&config),
                    episodes,
                    seed,
                )?;
                println!("{}", row("pad assignment (scripted)", &scripted));
                let random = evaluate(&config, task.roi_radius, || RandomPolicy, episodes, seed)?;
                println!("{}", row("random", &random));
            }
            Ok(())
        }
        Command::Train {
            task,
            steps,
            seed,
            out,
        } => {
            let config = task.config()?;
            let mappo = MappoConfig {
                total_steps: steps,
                seed,
                ..MappoConfig::preset(Preset::Fast)
            };
            let roi_radius = task.roi_radius;
            let meta =
                serde_json::json!({"domain": "pads", "task": config, "roi_radius": roi_radius});
            let mut learner = Mappo::new(
                mappo,
                |_| {
                    hierarchical(config.clone(), roi_radius)
                        .map_err(|e| LearnError::InvalidConfig(e.to_string()))
                },
                meta,
            )
            .map_err(|e| e.to_string())?;
            learner
                .train(
                    Some(&RunDir::new(&out)),
                    &mut ProgressObserver::new(steps, 0, 1),
                )
                .map_err(|e| e.to_string())?;
            println!(
                "trained {steps} env steps into {} (curve.jsonl, curve.svg, checkpoint/)",
                out.display()
            );
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    hrl_examples::finish(run(Cli::parse()))
}
