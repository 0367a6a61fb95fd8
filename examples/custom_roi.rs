//! A custom ROI design, written here, registered with `typetag`, named from a settings file and
//! run on the predator–prey ROI scheme next to the shipped designs (the walk-through is
//! `docs/tutorials/custom_roi.md`):
//!
//! ```text
//! cargo run --example custom_roi -- --episodes 8
//! ```
//!
//! It evaluates the scripted pincer and the random policy through each design for a few
//! episodes and prints a Markdown table.

use std::process::ExitCode;

use clap::Parser;
// `#[typetag::serde]` through hrl-core's re-export: this crate needs no typetag dependency.
use hrl_core::typetag;
use hrl_core::{CoreError, HybridAction, RandomPolicy, RoiSpace, Scene, Vec2, disk_point};
use hrl_envs::predator_prey::{
    EvalMetrics, Layout, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings, ScriptedPincer,
    evaluate,
};
use serde::{Deserialize, Serialize};

// ---- 1. The design --------------------------------------------------------------------------

/// The paper's disk, with every target pulled inside the world: a target farther than
/// `radius_world − margin` from the world's centre is moved radially onto that circle. The MPC
/// keeps the agent inside the world anyway; the point is that the policy's action then names a
/// point the agent can actually reach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "InWorldDiskFields", deny_unknown_fields)]
pub struct InWorldDisk {
    radius: f64,
    margin: f64,
}

/// What a settings file holds, checked by `InWorldDisk::new` on the way in.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InWorldDiskFields {
    radius: f64,
    margin: f64,
}

impl TryFrom<InWorldDiskFields> for InWorldDisk {
    type Error = CoreError;
    fn try_from(f: InWorldDiskFields) -> Result<Self, CoreError> {
        InWorldDisk::new(f.radius, f.margin)
    }
}

impl InWorldDisk {
    /// A disk of `radius` \[m\] whose targets stay `margin` \[m\] inside the world.
    ///
    /// # Errors
    /// `radius` not finite and positive, `margin` not finite and non-negative.
    pub fn new(radius: f64, margin: f64) -> Result<Self, CoreError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "in_world_disk radius",
                value: radius,
                expected: "a finite number > 0",
            });
        }
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "in_world_disk margin",
                value: margin,
                expected: "a finite number ≥ 0",
            });
        }
        Ok(Self { radius, margin })
    }
}

#[typetag::serde(name = "in_world_disk")]
impl RoiSpace for InWorldDisk {
    fn n_params(&self) -> usize {
        2 // (r′, θ′), as the paper's disk
    }

    fn target(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Vec2 {
        let [r_unit, theta_unit] = [action.params[0], action.params[1]];
        let t = disk_point(references[action.index], self.radius, r_unit, theta_unit);
        let Some(world) = scene.world else {
            return t;
        };
        let limit = (world.radius - self.margin).max(0.0);
        let d = t - world.center;
        if d.norm() > limit {
            world.center + limit * d / d.norm()
        } else {
            t
        }
    }

    fn bounding_radius(&self) -> Option<f64> {
        Some(self.radius)
    }
}

// ---- 2. Settings files name it ---------------------------------------------------------------

/// The example's own design, as a settings file would name it.
const IN_WORLD_DISK_TOML: &str = r#"
[roi]
type = "in_world_disk"
radius = 10.0
margin = 2.0
"#;

/// A shipped design, from the file next to this example.
const ANNULUS_TOML: &str = include_str!("configs/roi_annulus.toml");

// ---- 3. Run the predator–prey ROI scheme with it --------------------------------------------

/// Evaluate ROI designs on the predator–prey ROI scheme.
#[derive(Debug, Parser)]
#[command(about)]
struct Args {
    /// Episodes per design and policy.
    #[arg(long, default_value_t = 8)]
    episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Layout 1, 2 or 3.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=3))]
    layout: u8,
    /// Episode length limit (the paper's 400 steps by default).
    #[arg(long, default_value_t = 400)]
    max_steps: usize,
}

fn settings(toml_text: &str, what: &str) -> Result<SchemeSettings, String> {
    toml::from_str(toml_text).map_err(|e| format!("{what}: {e}"))
}

fn row(design: &str, policy: &str, m: &EvalMetrics) -> String {
    format!(
        "| {design} | {policy} | {} | {:.0} % | {} | {:.0} | {:.3} |",
        m.episodes,
        100.0 * m.full_capture_rate,
        m.avg_capture_time
            .map_or_else(|| "–".to_string(), |t| format!("{t:.1}")),
        m.collision_events_per_1000,
        m.mean_normalized_reward
    )
}

fn run(args: Args) -> Result<(), String> {
    // A bad value is an error that names the field, not a panic.
    let bad = settings(
        "[roi]\ntype = \"in_world_disk\"\nradius = -1.0\nmargin = 0.0\n",
        "bad",
    );
    match bad {
        Err(e) => println!(
            "a bad value is rejected: {}",
            e.lines().last().unwrap_or(&e)
        ),
        Ok(_) => return Err("a negative radius was accepted".into()),
    }

    let designs = [
        ("disk (paper, default)", SchemeSettings::default()),
        (
            "in_world_disk (this example)",
            settings(IN_WORLD_DISK_TOML, "in_world_disk")?,
        ),
        (
            "annulus_sector (configs/roi_annulus.toml)",
            settings(ANNULUS_TOML, "configs/roi_annulus.toml")?,
        ),
        (
            "voronoi_disk",
            settings(
                "[roi]\ntype = \"voronoi_disk\"\nradius = 10.0\nmargin = 1.0\n",
                "voronoi_disk",
            )?,
        ),
    ];
    let layout = Layout::try_from(args.layout).map_err(|e| e.to_string())?;
    let config = PredatorPreyConfig {
        max_steps: args.max_steps,
        ..PredatorPreyConfig::layout(layout)
    };
    println!(
        "\npredator–prey layout {}, ROI scheme, {} episodes per row from seed {}, at most {} steps\n",
        args.layout, args.episodes, args.seed, args.max_steps
    );
    println!(
        "| ROI design | policy | episodes | full capture | avg. capture time [steps] | collisions / 1,000 episodes | mean normalised reward |"
    );
    println!("| --- | --- | ---: | ---: | ---: | ---: | ---: |");
    let start = std::time::Instant::now();
    for (name, settings) in &designs {
        let make_env = || SchemeEnv::new(Scheme::Roi, config.clone(), settings.clone());
        let (scripted, _) = evaluate(
            make_env,
            || ScriptedPincer::new(&config),
            args.episodes,
            args.seed,
        )
        .map_err(|e| e.to_string())?;
        println!("{}", row(name, "scripted pincer", &scripted));
        let (random, _) = evaluate(make_env, || RandomPolicy, args.episodes, args.seed)
            .map_err(|e| e.to_string())?;
        println!("{}", row(name, "random", &random));
    }
    println!(
        "\n(the scripted pincer's actions are written for the disk's (r′, θ′); through another \
         design they mean other points — a learned policy would learn the new mapping)\n\
         {:.1} s on {} threads",
        start.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    Ok(())
}

fn main() -> ExitCode {
    hrl_examples::finish(run(Args::parse()))
}
