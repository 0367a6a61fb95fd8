//! Multi-robot waypoint coverage, a domain built on `hrl-core` + `hrl-mpc` alone (the code is in
//! `hrl_examples::coverage`; `docs/tutorials/new_domain.md` walks through it). Runs the scripted
//! nearest-waypoint policy and the random policy through the disk ROI and per-robot tracking
//! MPCs and prints coverage time and success rate as a Markdown table:
//!
//! ```text
//! cargo run --example coverage -- --episodes 8
//! ```

use std::process::ExitCode;

use clap::Parser;
use hrl_core::RandomPolicy;
use hrl_examples::coverage::{
    CoverageConfig, CoverageMetrics, NearestWaypoint, evaluate, hierarchical,
};

/// Evaluate scripted and random policies on the waypoint-coverage task.
#[derive(Debug, Parser)]
#[command(about)]
struct Args {
    /// Episodes per policy.
    #[arg(long, default_value_t = 8)]
    episodes: u64,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Radius of the disk ROI around the chosen waypoint [m].
    #[arg(long, default_value_t = 3.0)]
    roi_radius: f64,
    /// The task as a JSON object of `CoverageConfig` fields (the rest keep their defaults),
    /// e.g. '{"n_robots": 4, "n_waypoints": 10}'.
    #[arg(long)]
    config: Option<String>,
}

fn run(args: Args) -> Result<(), String> {
    let config: CoverageConfig = match &args.config {
        Some(json) => serde_json::from_str(json).map_err(|e| format!("--config: {e}"))?,
        None => CoverageConfig::default(),
    };
    // Builds (and so validates) once before the workers do.
    hierarchical(config.clone(), args.roi_radius).map_err(|e| e.to_string())?;
    println!(
        "coverage: {} robots, {} waypoints, {} obstacles, world radius {} m, at most {} steps; \
         disk ROI {} m, tracking MPC per robot; {} episodes per policy from seed {}\n",
        config.n_robots,
        config.n_waypoints,
        config.n_obstacles,
        config.world_radius,
        config.max_steps,
        args.roi_radius,
        args.episodes,
        args.seed
    );
    let start = std::time::Instant::now();
    let scripted = evaluate(
        &config,
        args.roi_radius,
        || NearestWaypoint::new(&config),
        usize::try_from(args.episodes).map_err(|e| e.to_string())?,
        args.seed,
    )
    .map_err(|e| e.to_string())?;
    let random = evaluate(
        &config,
        args.roi_radius,
        || RandomPolicy,
        usize::try_from(args.episodes).map_err(|e| e.to_string())?,
        args.seed,
    )
    .map_err(|e| e.to_string())?;
    let elapsed = start.elapsed().as_secs_f64();
    println!("{}", CoverageMetrics::markdown_header());
    for (name, episodes) in [
        ("nearest waypoint (scripted)", &scripted),
        ("random", &random),
    ] {
        let metrics = CoverageMetrics::from_episodes(episodes, config.n_waypoints);
        println!("{}", metrics.markdown_row(name));
    }
    let steps: usize = scripted.iter().chain(&random).map(|e| e.steps).sum();
    println!(
        "\n{steps} env steps ({} MPC solves) in {elapsed:.1} s on {} threads",
        steps * config.n_robots,
        rayon::current_num_threads()
    );
    Ok(())
}

fn main() -> ExitCode {
    hrl_examples::finish(run(Args::parse()))
}
