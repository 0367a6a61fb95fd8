//! Renders one predator–prey episode (scripted pincer on the ROI scheme, or random on any
//! scheme) as an animated SVG and a static summary SVG:
//!
//! ```text
//! cargo run --release --example pp_render -- --layout 2 --seed 3 --out target/render
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use hrl_core::Episodic;
use hrl_envs::predator_prey::render::{RenderOptions, animated_svg, summary_svg};
use hrl_envs::predator_prey::{
    Layout, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings, ScriptedPincer, run_episode,
};

/// Render a predator–prey episode to SVG.
#[derive(Debug, Parser)]
#[command(about)]
struct Args {
    /// Layout 1, 2 or 3.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=3))]
    layout: u8,
    /// Episode seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long, default_value = "target/render")]
    out: PathBuf,
}

fn run(args: Args) -> Result<(), String> {
    let layout = Layout::try_from(args.layout).map_err(|e| e.to_string())?;
    let config = PredatorPreyConfig::layout(layout);
    let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), SchemeSettings::default())
        .map_err(|e| e.to_string())?;
    let mut policy = ScriptedPincer::new(&config);
    let mut frames = Vec::new();
    env.reset(args.seed);
    frames.push(env.frame(&[]));
    let summary = run_episode(&mut env, &mut policy, args.seed, |env, actions| {
        frames.push(env.frame(actions));
    })
    .map_err(|e| e.to_string())?;
    let caught = env.env().caught().iter().filter(|c| **c).count();
    let mut record = env.env().record(format!(
        "layout {} · ROI-guided · scripted pincer · seed {} · {} steps, {caught}/{} caught",
        args.layout, args.seed, summary.steps, config.n_prey
    ));
    record.frames = frames;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let options = RenderOptions::default();
    let animated = args.out.join(format!(
        "episode_layout{}_seed{}.svg",
        args.layout, args.seed
    ));
    let still = args.out.join(format!(
        "summary_layout{}_seed{}.svg",
        args.layout, args.seed
    ));
    std::fs::write(&animated, animated_svg(&record, &options)).map_err(|e| e.to_string())?;
    std::fs::write(&still, summary_svg(&record, &options)).map_err(|e| e.to_string())?;
    println!(
        "animated episode: {}\nsummary:          {}",
        animated.display(),
        still.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    hrl_examples::finish(run(Args::parse()))
}
