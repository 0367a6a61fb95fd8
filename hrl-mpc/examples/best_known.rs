//! The "best known" objective of each problem in an `mpc_solve` problem file: the least
//! objective of any valid plan from clarabel-SCP and from the fast path started at the braking
//! plan, with its sidestep starts (`Starts::Sidesteps`), at zero inputs, at clarabel's plan and
//! at `STARTS` random inputs in the input disk (0.95 `u_max`, seeded). Writes a solutions file that `results/mpc_quality.py` compares other
//! runs against (docs/mpc.md, "Leaner iterations").
//!
//! ```text
//! cargo run --release -p hrl-mpc --example best_known -- track.json best_track.json 30
//! python3 results/mpc_quality.py track out_track_auto.json best_track.json
//! ```

use std::process::ExitCode;

use hrl_mpc::problem_file;
use hrl_mpc::{ClarabelMpc, FastMpc, FastSettings, MpcInput, MpcSolver, Starts, WarmStart};
use rand::{Rng, SeedableRng};

fn run(input: &str, output: &str, starts: usize) -> Result<(), String> {
    let text = std::fs::read_to_string(input).map_err(|e| format!("cannot read {input}: {e}"))?;
    let file = problem_file::parse(&text)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut records = Vec::with_capacity(file.problems.len());
    for (i, p) in file.problems.iter().enumerate() {
        let at = |e: String| format!("problems[{i}]: {e}");
        let params = p.params();
        let spec = p.spec().map_err(|e| at(e.to_string()))?;
        // Problem files are planar: two inputs (an acceleration) per step.
        let n_inputs = spec.horizon * 2;
        let mut fast = FastMpc::new(spec.clone()).map_err(|e| at(e.to_string()))?;
        let mut sidesteps =
            FastMpc::with_settings(spec.clone(), FastSettings::with_starts(Starts::Sidesteps))
                .map_err(|e| at(e.to_string()))?;
        let mut clarabel = ClarabelMpc::new(spec).map_err(|e| at(e.to_string()))?;
        let reference = p.reference().map_err(at)?;
        let keep_outs = p.keep_outs();
        let input = |warm_start| MpcInput {
            initial_state: &p.x0,
            reference: &reference,
            keep_outs: &keep_outs,
            warm_start,
        };
        let mut best = f64::INFINITY;
        let mut keep = |objective: f64, valid: bool| {
            if valid && objective < best {
                best = objective;
            }
        };
        let reference_plan = clarabel
            .solve(&input(WarmStart::Cold))
            .map_err(|e| at(e.to_string()))?;
        keep(reference_plan.objective, reference_plan.status.has_plan());
        let mut candidates = vec![vec![0.0; n_inputs], reference_plan.inputs.clone()];
        for _ in 0..starts {
            candidates.push(
                (0..n_inputs / 2)
                    .flat_map(|_| {
                        let radius = 0.95 * params.u_max * rng.random::<f64>().sqrt();
                        let angle = std::f64::consts::TAU * rng.random::<f64>();
                        [radius * angle.cos(), radius * angle.sin()]
                    })
                    .collect(),
            );
        }
        let cold = fast
            .solve(&input(WarmStart::Cold))
            .map_err(|e| at(e.to_string()))?;
        keep(cold.objective, cold.status.has_plan());
        let wide = sidesteps
            .solve(&input(WarmStart::Cold))
            .map_err(|e| at(e.to_string()))?;
        keep(wide.objective, wide.status.has_plan());
        for start in &candidates {
            fast.reset();
            let s = fast
                .solve(&input(WarmStart::Inputs(start)))
                .map_err(|e| at(e.to_string()))?;
            keep(s.objective, s.status.has_plan());
        }
        records.push(if best.is_finite() {
            serde_json::json!({"status": "solved", "objective": best})
        } else {
            serde_json::json!({"status": "fallback", "objective": null})
        });
    }
    let json = serde_json::to_string_pretty(&serde_json::json!({ "solutions": records }))
        .map_err(|e| e.to_string())?;
    std::fs::write(output, json).map_err(|e| format!("cannot write {output}: {e}"))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let starts = match args.get(2).map(|s| s.parse::<usize>()) {
        None => Ok(30),
        Some(parsed) => parsed.map_err(|e| format!("STARTS: {e} (expected a count, e.g. 30)")),
    };
    let result = match (args.len(), starts) {
        (2 | 3, Ok(starts)) => run(&args[0], &args[1], starts),
        (_, Err(e)) => Err(e),
        _ => Err("usage: best_known PROBLEMS.json OUT.json [STARTS]".into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
