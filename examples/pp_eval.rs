//! Evaluates a scripted or random policy on the predator–prey benchmark and prints the paper's
//! metrics (the full CLI is the `predator_prey` example, still to come):
//!
//! ```text
//! cargo run --release --example pp_eval -- --layout 1 --scheme roi --policy scripted --episodes 1000
//! ```

use std::process::ExitCode;

use clap::Parser;
use hrl_core::RandomPolicy;
use hrl_envs::predator_prey::{
    Layout, PredatorPreyConfig, RandomRadiusDisk, Scheme, SchemeEnv, SchemeSettings,
    ScriptedPincer, evaluate,
};

/// Evaluate a scripted or random policy on the predator–prey benchmark.
#[derive(Debug, Parser)]
#[command(about)]
struct Args {
    /// Layout 1, 2 or 3.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=3))]
    layout: u8,
    /// Action scheme.
    #[arg(long, value_enum, default_value_t = SchemeArg::Roi)]
    scheme: SchemeArg,
    /// Policy.
    #[arg(long, value_enum, default_value_t = PolicyArg::Scripted)]
    policy: PolicyArg,
    /// Number of episodes.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Draw the ROI radius from [5, 15] m each episode (the paper's generalisation test).
    #[arg(long, conflicts_with = "roi")]
    random_roi: bool,
    /// The ROI design as JSON, e.g. '{"type":"voronoi_disk","radius":10,"margin":1}'
    /// (any design registered with typetag: disk, random_radius_disk, annulus_sector,
    /// voronoi_disk).
    #[arg(long)]
    roi: Option<String>,
    /// Write the metrics as JSON here.
    #[arg(long)]
    json: Option<std::path::PathBuf>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SchemeArg {
    Roi,
    E2e,
    Shield,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PolicyArg {
    Scripted,
    Random,
}

fn run(args: Args) -> Result<(), String> {
    let layout = Layout::try_from(args.layout).map_err(|e| e.to_string())?;
    let config = PredatorPreyConfig::layout(layout);
    let scheme = match args.scheme {
        SchemeArg::Roi => Scheme::Roi,
        SchemeArg::E2e => Scheme::EndToEnd,
        SchemeArg::Shield => Scheme::Shielding,
    };
    if matches!(args.policy, PolicyArg::Scripted) && scheme != Scheme::Roi {
        return Err("the scripted policy picks ROI targets: use --scheme roi".into());
    }
    let mut settings = SchemeSettings::default();
    if args.random_roi {
        settings.roi = Box::new(RandomRadiusDisk::new(5.0, 15.0).map_err(|e| e.to_string())?);
    }
    if let Some(json) = &args.roi {
        settings.roi = serde_json::from_str(json).map_err(|e| format!("--roi: {e}"))?;
    }
    let make_env = || SchemeEnv::new(scheme, config.clone(), settings.clone());
    let start = std::time::Instant::now();
    let (metrics, episodes) = match args.policy {
        PolicyArg::Scripted => evaluate(
            make_env,
            || ScriptedPincer::new(&config),
            args.episodes,
            args.seed,
        ),
        PolicyArg::Random => evaluate(make_env, || RandomPolicy, args.episodes, args.seed),
    }
    .map_err(|e| e.to_string())?;
    let elapsed = start.elapsed().as_secs_f64();
    let steps: usize = episodes.iter().map(|e| e.steps).sum();
    let fallbacks: u64 = episodes.iter().map(|e| e.controller_fallbacks).sum();
    println!(
        "layout {}, scheme {}, policy {:?}, {} episodes, seed {}{}\n",
        args.layout,
        scheme.short_name(),
        args.policy,
        args.episodes,
        args.seed,
        match (&args.roi, args.random_roi) {
            (Some(json), _) => format!(", ROI {json}"),
            (None, true) => ", ROI radius 5-15 m".to_string(),
            (None, false) => String::new(),
        }
    );
    println!("{}", metrics.to_markdown());
    println!(
        "{steps} env steps in {elapsed:.1} s ({:.0} steps/s on {} threads), {fallbacks} controller fallbacks",
        steps as f64 / elapsed,
        rayon::current_num_threads()
    );
    if let Some(path) = args.json {
        let json = serde_json::to_string_pretty(&metrics).map_err(|e| e.to_string())?;
        std::fs::write(&path, json).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("metrics written to {}", path.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    hrl_examples::finish(run(Args::parse()))
}
