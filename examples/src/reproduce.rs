//! `predator_prey reproduce`: every scheme × layout trained within a step budget, evaluated
//! over the paper's 1,000 episodes, and written as the paper's Tables 1 and 2 side by side with
//! ours, plus one training-curve figure per layout (the paper's Fig. 5). Runs that already hold
//! a finished checkpoint are not trained again, and unfinished ones are resumed, so the job can
//! be continued across sessions. Each run's metrics are also written next to it, as
//! `eval-EPISODES.json`. With `evaluate_only`, runs of different budgets (as long runs
//! stand between sessions) are evaluated side by side without training any. `results.json`
//! holds what `results.md` shows, for tools.

use std::fmt::Write as _;
use std::path::PathBuf;

use hrl_envs::predator_prey::{EvalMetrics, Layout, Scheme};
use hrl_learn::{CurveRow, Preset};

use crate::experiment::{Experiment, PolicyChoice, parse_layout, parse_scheme};

/// What to reproduce.
#[derive(Debug, Clone)]
pub struct Options {
    /// Environment steps per run (ignored with `evaluate_only`).
    pub steps: u64,
    /// Train nothing: evaluate every run already in `out` as far as it is trained, and skip
    /// the scheme × layout pairs that have no run there.
    pub evaluate_only: bool,
    /// Learner preset (`hrl`, `fast`, `paper` or `marllib`).
    pub preset: String,
    /// Evaluation episodes per run.
    pub episodes: usize,
    /// Seed of every run.
    pub seed: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Layouts.
    pub layouts: Vec<u8>,
    /// Schemes (`roi`, `e2e`, `shield`).
    pub schemes: Vec<String>,
}

/// First seed of the evaluation episodes (the paper's 1,000 episodes are seeds from here on).
pub const EVAL_SEED: u64 = 1_000_000;

/// The paper's Table 1: millions of steps to 80 % of the final reward, averaged over layouts.
pub const PAPER_STEPS_TO_80: [(Scheme, f64); 3] = [
    (Scheme::Roi, 2.288),
    (Scheme::EndToEnd, 7.125),
    (Scheme::Shielding, 4.039),
];

/// The paper's randomised-radius test (layout 3, ROI-guided, r_ROI from [5, 15] m): full
/// capture %, avg. capture time, collision events in all 1,000 episodes.
pub const PAPER_RANDOM_ROI: (f64, f64, f64) = (99.5, 78.61, 5.0);

/// The paper's Table 2: (layout, scheme) → (full capture %, avg. capture time, collisions per
/// 1,000 episodes where reported).
pub fn paper_metrics(layout: u8, scheme: Scheme) -> (f64, Option<f64>, Option<f64>) {
    match (layout, scheme) {
        (1, Scheme::Roi) => (100.0, Some(65.02), None),
        (1, Scheme::EndToEnd) => (98.89, Some(98.45), None),
        (1, Scheme::Shielding) => (98.76, Some(96.21), None),
        (2, Scheme::Roi) => (99.98, Some(75.18), None),
        (2, Scheme::EndToEnd) => (81.41, Some(194.7), None),
        (2, Scheme::Shielding) => (93.13, Some(171.8), None),
        (3, Scheme::Roi) => (99.4, Some(75.25), Some(6.0)),
        (3, Scheme::EndToEnd) => (0.8, None, Some(986.0)),
        (_, _) => (96.57, Some(144.7), Some(6.0)),
    }
}

struct RunResult {
    exp: Experiment,
    curve: Vec<CurveRow>,
    /// Env steps to 80 % of the final reward (Table 1).
    steps_to_80: Option<u64>,
    metrics: EvalMetrics,
    wall_time_s: f64,
    env_steps: u64,
}

fn fmt_opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "–".into(), |v| format!("{v:.digits$}"))
}

/// Runs everything and writes `out/results.md` and `out/curves_layout<n>.svg`.
///
/// # Errors
/// Bad options, or a failing run.
pub fn run(options: &Options) -> Result<(), String> {
    let preset: Preset = options
        .preset
        .parse()
        .map_err(|e: hrl_learn::LearnError| e.to_string())?;
    let schemes: Vec<Scheme> = options
        .schemes
        .iter()
        .map(|s| parse_scheme(s))
        .collect::<Result<_, _>>()?;
    let mut results: Vec<RunResult> = Vec::new();
    for &layout_number in &options.layouts {
        let layout = parse_layout(layout_number)?;
        for &scheme in &schemes {
            if let Some(result) = run_one(options, scheme, layout, preset)? {
                results.push(result);
            }
        }
    }
    if results.is_empty() {
        return Err(format!(
            "no runs of the chosen schemes and layouts to evaluate in {}",
            options.out.display()
        ));
    }
    let random_roi = random_roi_metrics(options, &results)?;
    write_report(options, &results, random_roi.as_ref())
}

/// One scheme × layout: its run trained (or resumed) as far as the budget asks, then evaluated
/// and its metrics written beside it; `None` when `evaluate_only` finds no run.
fn run_one(
    options: &Options,
    scheme: Scheme,
    layout: Layout,
    preset: Preset,
) -> Result<Option<RunResult>, String> {
    let mut exp = Experiment::new(scheme, layout, preset);
    exp.mappo.seed = options.seed;
    exp.mappo.total_steps = exp.decisions_for(options.steps);
    let dir = options.out.join(exp.label());
    let ckpt = dir.join("checkpoint");
    let existing = hrl_learn::Checkpoint::load(&ckpt).ok();
    // A run that exists is continued and evaluated with the settings it was trained
    // with (stored in its checkpoint), not with today's defaults.
    if let Some(c) = &existing {
        exp = Experiment::from_meta(&c.meta).map_err(|e| format!("{}: {e}", ckpt.display()))?;
        if exp.scheme != scheme || exp.layout != layout {
            return Err(format!(
                "{} holds a {} run, expected {}",
                ckpt.display(),
                exp.label(),
                dir.file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
            ));
        }
    }
    // Learner steps (decisions) done, as the budget below.
    let done_steps = existing.and_then(|c| c.training.map(|t| t.counters.env_steps));
    let Some(trained_wall_time_s) = train_as_needed(options, &exp, &dir, done_steps)? else {
        return Ok(None);
    };
    evaluate_run(options, exp, &dir, trained_wall_time_s).map(Some)
}

/// Trains, resumes or skips the run in `dir` that has done `done_steps` decisions: `None` when
/// `evaluate_only` finds no run, else the wall time of this session's training, if any.
fn train_as_needed(
    options: &Options,
    exp: &Experiment,
    dir: &std::path::Path,
    done_steps: Option<u64>,
) -> Result<Option<Option<f64>>, String> {
    let env_steps_of = |decisions: u64| decisions * exp.decision_hold();
    let outcome = match done_steps {
        None if options.evaluate_only => {
            println!("{}: no run in {}, skipped", exp.label(), dir.display());
            return Ok(None);
        }
        Some(done) if options.evaluate_only => {
            println!(
                "{}: evaluating as trained ({} steps)",
                exp.label(),
                env_steps_of(done)
            );
            None
        }
        Some(done) if done >= exp.decisions_for(options.steps) => {
            println!(
                "{}: trained already ({} steps), evaluating",
                exp.label(),
                env_steps_of(done)
            );
            None
        }
        Some(done) => {
            println!("{}: resuming at {} steps", exp.label(), env_steps_of(done));
            Some(exp.train(dir, true, Some(options.steps))?)
        }
        None => {
            println!("{}: training {} steps", exp.label(), options.steps);
            Some(exp.train(dir, false, None)?)
        }
    };
    Ok(Some(outcome.map(|o| o.wall_time_s)))
}

/// Evaluates the run in `dir` over the options' episodes, writes `eval-EPISODES.json` beside
/// it and prints its figures.
fn evaluate_run(
    options: &Options,
    exp: Experiment,
    dir: &std::path::Path,
    trained_wall_time_s: Option<f64>,
) -> Result<RunResult, String> {
    let curve =
        hrl_learn::curve::read_curve(&dir.join("curve.jsonl")).map_err(|e| e.to_string())?;
    let wall_time_s = trained_wall_time_s
        .or_else(|| curve.last().map(|r| r.wall_time_s))
        .unwrap_or(0.0);
    // The curve counts decisions; a decision held k steps is k environment steps.
    let hold = exp.decision_hold();
    let env_steps = curve.last().map_or(0, |r| r.env_steps * hold);
    let policy = PolicyChoice::parse(&dir.join("checkpoint").to_string_lossy())?;
    let (metrics, _) = exp.evaluate(&policy, options.episodes, EVAL_SEED, false)?;
    let json_path = dir.join(format!("eval-{}.json", options.episodes));
    let json = serde_json::to_string_pretty(&metrics).map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json)
        .map_err(|e| format!("cannot write {}: {e}", json_path.display()))?;
    println!(
        "{}: full capture {:.1} %, avg. capture time {}, collision episodes per 1,000 {:.0}",
        exp.label(),
        100.0 * metrics.full_capture_rate,
        fmt_opt(metrics.avg_capture_time, 1),
        metrics.collision_episodes_per_1000
    );
    Ok(RunResult {
        exp,
        steps_to_80: hrl_learn::curve::steps_to_fraction_of_final(&curve, 0.8, 5)
            .map(|decisions| decisions * hold),
        curve,
        metrics,
        wall_time_s,
        env_steps,
    })
}

/// The generalisation test: ROI-guided on layout 3 with random ROI radii, if that run is here.
fn random_roi_metrics(
    options: &Options,
    results: &[RunResult],
) -> Result<Option<EvalMetrics>, String> {
    let Some(r) = results
        .iter()
        .find(|r| r.exp.scheme == Scheme::Roi && u8::from(r.exp.layout) == 3)
    else {
        return Ok(None);
    };
    let policy = PolicyChoice::parse(
        &options
            .out
            .join(r.exp.label())
            .join("checkpoint")
            .to_string_lossy(),
    )?;
    Ok(Some(
        r.exp
            .evaluate(&policy, options.episodes, EVAL_SEED, true)?
            .0,
    ))
}

/// `out/results.md` (the tables, the curve figures beside it), then `out/results.json`.
fn write_report(
    options: &Options,
    results: &[RunResult],
    random_roi: Option<&EvalMetrics>,
) -> Result<(), String> {
    std::fs::create_dir_all(&options.out)
        .map_err(|e| format!("cannot create {}: {e}", options.out.display()))?;
    let mut md = String::new();
    report_header(&mut md, options);
    steps_table(&mut md, results);
    metrics_table(&mut md, options, results);
    if let Some(m) = random_roi {
        random_roi_table(&mut md, m);
    }
    curve_figures(&mut md, options, results)?;
    let _ = writeln!(
        md,
        "Machine: {} threads (rayon).",
        rayon::current_num_threads()
    );
    let path = options.out.join("results.md");
    std::fs::write(&path, md).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    println!("results: {}", path.display());
    write_summary(options, results, random_roi)
}

/// The title and the command that generated the report, with its budget.
fn report_header(md: &mut String, options: &Options) {
    let (command, budget) = if options.evaluate_only {
        (
            format!(
                "reproduce --evaluate-only --episodes {} --out {}`: no training, every run in this folder evaluated as far as it is trained (its env steps are in Table 2, its settings in its checkpoint)",
                options.episodes,
                options.out.display()
            ),
            "\"final\" in Table 1 is each run's last update".to_string(),
        )
    } else {
        (
            format!(
                "reproduce --steps {} --preset {} --episodes {} --seed {} --out {}` (runs already trained to that budget are only evaluated again)",
                options.steps,
                options.preset,
                options.episodes,
                options.seed,
                options.out.display()
            ),
            format!(
                "these runs train {} steps with preset `{}`",
                options.steps, options.preset
            ),
        )
    };
    let _ = writeln!(
        md,
        "# Predator–prey: the paper's results and ours\n\nGenerated by `cargo run --release --example predator_prey -- {command}.\nThe paper trains 20 M steps per run with the paper preset; {budget}.\n"
    );
}

/// Table 1: environment steps to 80 % of the final reward, per scheme.
fn steps_table(md: &mut String, results: &[RunResult]) {
    let _ = writeln!(
        md,
        "## Table 1: environment steps to 80 % of the final reward [millions]\n"
    );
    let _ = writeln!(
        md,
        "| scheme | paper (mean of layouts) | ours, per layout | ours, mean |\n| --- | --- | --- | --- |"
    );
    for (scheme, paper) in PAPER_STEPS_TO_80 {
        let ours: Vec<(u8, Option<u64>)> = results
            .iter()
            .filter(|r| r.exp.scheme == scheme)
            .map(|r| (u8::from(r.exp.layout), r.steps_to_80))
            .collect();
        if ours.is_empty() {
            continue;
        }
        let per: Vec<String> = ours
            .iter()
            .map(|(l, s)| format!("L{l}: {}", fmt_opt(s.map(|s| s as f64 / 1e6), 3)))
            .collect();
        let known: Vec<f64> = ours
            .iter()
            .filter_map(|(_, s)| s.map(|s| s as f64 / 1e6))
            .collect();
        let mean = (!known.is_empty()).then(|| known.iter().sum::<f64>() / known.len() as f64);
        let _ = writeln!(
            md,
            "| {} | {paper:.3} | {} | {} |",
            scheme.short_name(),
            per.join(", "),
            fmt_opt(mean, 3)
        );
    }
}

/// Table 2: each run's evaluation beside the paper's.
fn metrics_table(md: &mut String, options: &Options, results: &[RunResult]) {
    let _ = writeln!(
        md,
        "\n## Table 2: {} evaluation episodes per run (paper: 1,000)\n\n| layout | scheme | full capture [%] paper / ours | avg. capture time paper / ours | collision episodes per 1,000 paper / ours | mean normalised reward (ours) | env steps trained [M] | training wall time [s] |\n| --- | --- | --- | --- | --- | --- | --- | --- |",
        options.episodes
    );
    for r in results {
        let layout = u8::from(r.exp.layout);
        let (capture, time, collisions) = paper_metrics(layout, r.exp.scheme);
        let m = &r.metrics;
        let _ = writeln!(
            md,
            "| {layout} | {} | {capture:.2} / {:.2} | {} / {} | {} / {:.0} | {:.3} | {:.2} | {:.0} |",
            r.exp.scheme.short_name(),
            100.0 * m.full_capture_rate,
            fmt_opt(time, 2),
            fmt_opt(m.avg_capture_time, 2),
            fmt_opt(collisions, 0),
            m.collision_episodes_per_1000,
            m.mean_normalized_reward,
            r.env_steps as f64 / 1e6,
            r.wall_time_s
        );
    }
}

/// The randomised-radius test beside the paper's.
fn random_roi_table(md: &mut String, m: &EvalMetrics) {
    let _ = writeln!(
        md,
        "\n## ROI radius drawn from [5, 15] m (layout 3, ROI-guided trained at 10 m)\n\n| | paper | ours |\n| --- | --- | --- |\n| full capture [%] | {:.1} | {:.2} |\n| avg. capture time | {:.2} | {} |\n| collision events in all episodes | {:.0} | {:.0} |",
        PAPER_RANDOM_ROI.0,
        100.0 * m.full_capture_rate,
        PAPER_RANDOM_ROI.1,
        fmt_opt(m.avg_capture_time, 2),
        PAPER_RANDOM_ROI.2,
        m.collision_events_per_1000 * m.episodes as f64 / 1000.0
    );
}

/// One training-curve figure per layout, written beside the report and linked from it.
fn curve_figures(md: &mut String, options: &Options, results: &[RunResult]) -> Result<(), String> {
    let _ = writeln!(md, "\n## Training curves\n");
    let mut layouts: Vec<u8> = results.iter().map(|r| u8::from(r.exp.layout)).collect();
    layouts.dedup();
    for layout in layouts {
        let series: Vec<(String, Vec<CurveRow>)> = results
            .iter()
            .filter(|r| u8::from(r.exp.layout) == layout)
            .map(|r| (r.exp.scheme.short_name().to_string(), r.curve.clone()))
            .collect();
        let path = options.out.join(format!("curves_layout{layout}.svg"));
        hrl_learn::curve::plot_curves(&path, &format!("layout {layout}"), &series)
            .map_err(|e| e.to_string())?;
        let _ = writeln!(md, "![layout {layout}](curves_layout{layout}.svg)\n");
    }
    Ok(())
}

/// `out/results.json`: what `results.md` shows, machine-readable (docs/results.md is built
/// from it by `results/results_page.py`).
fn write_summary(
    options: &Options,
    results: &[RunResult],
    random_roi: Option<&EvalMetrics>,
) -> Result<(), String> {
    let runs: Vec<serde_json::Value> = results
        .iter()
        .map(|r| {
            let (capture, time, collisions) = paper_metrics(u8::from(r.exp.layout), r.exp.scheme);
            serde_json::json!({
                "label": r.exp.label(),
                "layout": u8::from(r.exp.layout),
                "scheme": r.exp.scheme.short_name(),
                "env_steps": r.env_steps,
                "wall_time_s": r.wall_time_s,
                "steps_to_80_percent": r.steps_to_80,
                "metrics": r.metrics,
                "paper": {
                    "full_capture_percent": capture,
                    "avg_capture_time": time,
                    "collision_episodes_per_1000": collisions,
                },
            })
        })
        .collect();
    let summary = serde_json::json!({
        "evaluate_only": options.evaluate_only,
        "episodes": options.episodes,
        "eval_seed": EVAL_SEED,
        "runs": runs,
        "random_roi_layout3": random_roi,
        "paper_steps_to_80_percent_millions": PAPER_STEPS_TO_80
            .iter()
            .map(|(scheme, m)| (scheme.short_name().to_string(), *m))
            .collect::<std::collections::BTreeMap<_, _>>(),
        "paper_random_roi_layout3": {
            "full_capture_percent": PAPER_RANDOM_ROI.0,
            "avg_capture_time": PAPER_RANDOM_ROI.1,
            "collision_events": PAPER_RANDOM_ROI.2,
        },
    });
    let path = options.out.join("results.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?;
    std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}
