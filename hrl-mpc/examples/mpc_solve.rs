//! Solves MPC problems from a JSON file with hrl-mpc (by default the fast path, clarabel-SCP for
//! its failures; `--backend fast|clarabel` for one alone), so that any solver can be compared on
//! the same problems. The format is documented in `docs/mpc.md` and in
//! `hrl_mpc::problem_file`.
//!
//! ```text
//! cargo run --release --example mpc_solve -- --input IN.json --output OUT.json
//! cargo run --release --example mpc_solve -- --generate tracking --count 500 --seed 1 --output IN.json
//! cargo run --release --example mpc_solve -- --generate tracking --count 50 --closed-loop 10 --output SEQ.json
//! cargo run --release --example mpc_solve -- --generate shield --near-contact --count 500 --output HARD.json
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use hrl_mpc::problem_file::{self, ProblemKind};
use hrl_mpc::problem_file::{ProblemFile, SolutionFile};
use hrl_mpc::{
    Backend, ClarabelSettings, FastSettings, MpcSettings, PenaltyEncoding, SolverProfile, Starts,
};

/// Solve MPC problems given as JSON (or generate random ones of the paper's size).
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// Input file: {"problems": [...], "sequence": false}.
    #[arg(long, required_unless_present = "generate")]
    input: Option<PathBuf>,
    /// Output file: {"solutions": [...]} (or, with --generate, the generated input file).
    #[arg(long)]
    output: PathBuf,
    /// Instead of solving, write COUNT random problems of this kind (paper size: 1 neighbour,
    /// 3 obstacles, predator bounds).
    #[arg(long, value_enum)]
    generate: Option<Kind>,
    /// Number of problems to generate.
    #[arg(long, default_value_t = 500)]
    count: usize,
    /// With --generate: problems near contact instead (fast agents, half of them near the
    /// wall, an obstacle on their way, a shielding proposal that drives into it;
    /// `problem_file::near_contact_problems`).
    #[arg(long)]
    near_contact: bool,
    /// Seed of the generator.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// With --generate: instead of COUNT independent problems, COUNT receding-horizon sequences
    /// of this many steps each (one file with `"sequence": true`, agent after agent): each next
    /// initial state is the x_1 of clarabel's plan (the reference closed loop).
    #[arg(long)]
    closed_loop: Option<usize>,
    /// Clarabel settings for each subproblem.
    #[arg(long, value_enum, default_value_t = Profile::Tuned)]
    solver_profile: Profile,
    /// Cone encoding of the slack penalties.
    #[arg(long, value_enum, default_value_t = Encoding::Auto)]
    penalty_encoding: Encoding,
    /// Which solver: the fast path where it fits (else or on failure clarabel), one of them only.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    backend: BackendArg,
    /// The fast path's starts: one (the warm start or braking), or also the two sidesteps and,
    /// where one finds another local optimum or fails, the reverse start (about twice the time,
    /// the best known objective more often; docs/mpc.md).
    #[arg(long, value_enum, default_value_t = StartsArg::One)]
    starts: StartsArg,
    /// With `--starts sidesteps`: skip the extra starts once the first plan's optimality-gap
    /// bound is at most this fraction of its objective (0: always run them).
    #[arg(long, default_value_t = FastSettings::default().certified_gap)]
    certified_gap: f64,
    /// Interior-point tolerance of each subproblem (tuned profile).
    #[arg(long, default_value_t = 1e-6)]
    solver_tolerance: f64,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum BackendArg {
    /// The fast path where the problem fits it, clarabel otherwise or on failure.
    Auto,
    /// The fast path only.
    Fast,
    /// Clarabel with sequential convex programming only.
    Clarabel,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum StartsArg {
    /// The warm start, else the braking plan.
    One,
    /// That start, two sidesteps and where needed the reverse start; the best plan is kept.
    Sidesteps,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Profile {
    /// Tolerance --solver-tolerance, iterative refinement off, equilibration on.
    Tuned,
    /// Clarabel's defaults.
    ClarabelDefault,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Encoding {
    /// Chained second-order cones for q = 2^m, power cone otherwise.
    Auto,
    /// The power cone for every q > 1.
    PowerCone,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Kind {
    Tracking,
    Shield,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[idx]
}

/// `steps` receding-horizon steps of each problem (clarabel's plans, x_0 ← x_1), as one
/// sequence file, agent after agent.
fn closed_loop(
    mut file: problem_file::ProblemFile,
    steps: usize,
) -> Result<problem_file::ProblemFile, String> {
    let mut sequences: Vec<Vec<problem_file::Problem>> = vec![Vec::new(); file.problems.len()];
    for _ in 0..steps {
        let solutions =
            problem_file::solve_all_with(&file, &MpcSettings::default(), Backend::Clarabel)?;
        for ((p, s), seq) in file
            .problems
            .iter_mut()
            .zip(&solutions.solutions)
            .zip(&mut sequences)
        {
            seq.push(p.clone());
            p.x0 = s.x[1];
        }
    }
    Ok(problem_file::ProblemFile {
        problems: sequences.into_iter().flatten().collect(),
        sequence: true,
    })
}

/// With `--generate`: writes the generated problems (or closed-loop sequences) to `--output`.
fn generate(kind: Kind, args: &Args) -> Result<(), String> {
    let kind = match kind {
        Kind::Tracking => ProblemKind::Tracking,
        Kind::Shield => ProblemKind::Shield,
    };
    let mut file = if args.near_contact {
        problem_file::near_contact_problems(kind, args.count, args.seed)
    } else {
        problem_file::random_problems(kind, args.count, args.seed)
    };
    if let Some(steps) = args.closed_loop {
        file = closed_loop(file, steps)?;
    }
    let json = serde_json::to_string_pretty(&file).map_err(|e| e.to_string())?;
    std::fs::write(&args.output, json)
        .map_err(|e| format!("cannot write {}: {e}", args.output.display()))?;
    eprintln!(
        "wrote {} problems to {}",
        file.problems.len(),
        args.output.display()
    );
    Ok(())
}

/// The solvers' settings the flags ask for.
fn settings(args: &Args) -> MpcSettings {
    let clarabel = ClarabelSettings {
        solver_profile: match args.solver_profile {
            Profile::Tuned => SolverProfile::Tuned,
            Profile::ClarabelDefault => SolverProfile::ClarabelDefault,
        },
        penalty_encoding: match args.penalty_encoding {
            Encoding::Auto => PenaltyEncoding::Auto,
            Encoding::PowerCone => PenaltyEncoding::PowerCone,
        },
        subproblem_tolerance: args.solver_tolerance,
        ..ClarabelSettings::default()
    };
    let fast = FastSettings {
        starts: match args.starts {
            StartsArg::One => Starts::One,
            StartsArg::Sidesteps => Starts::Sidesteps,
        },
        certified_gap: args.certified_gap,
        ..FastSettings::default()
    };
    MpcSettings { fast, clarabel }
}

/// Solves `--input` on the chosen backend and writes the solutions to `--output`.
fn solve(args: &Args) -> Result<(ProblemFile, SolutionFile), String> {
    let input = args
        .input
        .as_ref()
        .expect("clap requires --input without --generate");
    let text = std::fs::read_to_string(input)
        .map_err(|e| format!("cannot read {}: {e}", input.display()))?;
    let file = problem_file::parse(&text).map_err(|e| format!("{}: {e}", input.display()))?;
    let backend = match args.backend {
        BackendArg::Auto => Backend::Auto,
        BackendArg::Fast => Backend::Fast,
        BackendArg::Clarabel => Backend::Clarabel,
    };
    let solutions = problem_file::solve_all_with(&file, &settings(args), backend)?;
    let json = serde_json::to_string(&solutions).map_err(|e| e.to_string())?;
    std::fs::write(&args.output, json)
        .map_err(|e| format!("cannot write {}: {e}", args.output.display()))?;
    Ok((file, solutions))
}

/// `values` sorted.
fn sorted(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v
}

/// How many of `items` have each key.
fn tally<K: Ord>(items: impl Iterator<Item = K>) -> std::collections::BTreeMap<K, usize> {
    items.fold(std::collections::BTreeMap::new(), |mut m, k| {
        *m.entry(k).or_insert(0) += 1;
        m
    })
}

/// The summary on stderr: outcomes, work, times, optimality gaps and an independent check of
/// every plan.
fn print_summary(file: &ProblemFile, solutions: &SolutionFile, output: &std::path::Path) {
    let solutions = &solutions.solutions;
    let mut counts = std::collections::BTreeMap::new();
    let (mut worst_dynamics, mut worst_hard) = (0.0_f64, 0.0_f64);
    for (p, s) in file.problems.iter().zip(solutions) {
        *counts.entry(s.status.as_str()).or_insert(0) += 1;
        if s.status != "fallback" {
            let (d, h) = problem_file::check_solution(p, s);
            worst_dynamics = worst_dynamics.max(d);
            worst_hard = worst_hard.max(h);
        }
    }
    let times = sorted(solutions.iter().map(|s| s.solve_time_us));
    let lins = sorted(solutions.iter().map(|s| f64::from(s.iterations)));
    let ipm = sorted(
        solutions
            .iter()
            .map(|s| f64::from(s.solver_iterations) / f64::from(s.iterations.max(1))),
    );
    let per_socp = sorted(
        solutions
            .iter()
            .map(|s| s.solve_time_us / f64::from(s.iterations.max(1))),
    );
    eprintln!("{} problems -> {}", solutions.len(), output.display());
    eprintln!("  status: {counts:?}");
    let retried: u32 = solutions.iter().map(|s| s.retries).sum();
    let tightened: u32 = solutions.iter().map(|s| s.tightenings).sum();
    let details = tally(solutions.iter().filter_map(|s| s.detail.as_deref()));
    eprintln!(
        "  subproblems not solved at the first attempt (retried): {retried}; re-solved with tightened bounds: {tightened}; non-solved details: {details:?}"
    );
    let by = tally(
        solutions
            .iter()
            .filter_map(|s| s.converged_by.map(|c| format!("{c:?}"))),
    );
    eprintln!("  SCP converged by: {by:?}");
    eprintln!(
        "  linearisations: median {} p90 {} max {}",
        percentile(&lins, 0.5),
        percentile(&lins, 0.9),
        lins.last().copied().unwrap_or(f64::NAN)
    );
    eprintln!(
        "  solve time [us]: median {:.0} p90 {:.0}; per SOCP median {:.0}; IPM iterations per SOCP median {:.0}",
        percentile(&times, 0.5),
        percentile(&times, 0.9),
        percentile(&per_socp, 0.5),
        percentile(&ipm, 0.5)
    );
    // The fast path's bound on each plan's distance to the global optimum, relative.
    let gaps = sorted(
        solutions
            .iter()
            .filter_map(|s| s.optimality_gap.map(|g| g / s.objective.abs().max(1e-300))),
    );
    if !gaps.is_empty() {
        let within = |t: f64| gaps.iter().filter(|g| **g <= t).count();
        eprintln!(
            "  optimality-gap bound (relative) on {} plans: median {:.2e}; within 1e-4: {}, within 1e-3: {} (certified globally optimal to that)",
            gaps.len(),
            percentile(&gaps, 0.5),
            within(1e-4),
            within(1e-3)
        );
    }
    eprintln!(
        "  independent check of plans: max dynamics residual {worst_dynamics:.2e}, max hard-constraint violation {:.2e}",
        worst_hard.max(0.0)
    );
}

fn run(args: Args) -> Result<(), String> {
    if let Some(kind) = args.generate {
        return generate(kind, &args);
    }
    let (file, solutions) = solve(&args)?;
    print_summary(&file, &solutions, &args.output);
    Ok(())
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
