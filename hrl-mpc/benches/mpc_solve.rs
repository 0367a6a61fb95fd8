//! Criterion benches of one MPC solve at the paper's size (N = 5, 1 neighbour, 3 obstacles):
//! tracking and shielding, cold start, cycling over 64 random instances from
//! `problem_file::random_problems` (seeds 1 and 2, as in docs/mpc.md), on each backend
//! (clarabel-SCP, the fast path, and `Auto`: fast with clarabel on its failures), and `Auto` with
//! the fast path's sidestep starts (`sidesteps/`).

use criterion::{Criterion, criterion_group, criterion_main};
use hrl_mpc::problem_file::{ProblemFile, ProblemKind, random_problems};
use hrl_mpc::{
    Backend, DoubleIntegratorParams, KeepOut, Mpc, MpcInput, MpcSettings, Starts, WarmStart,
};

fn bench_kind(
    c: &mut Criterion,
    name: &str,
    kind: ProblemKind,
    seed: u64,
    backend: Backend,
    starts: Starts,
) {
    let file: ProblemFile = random_problems(kind, 64, seed);
    let params = DoubleIntegratorParams::predator();
    let spec = match kind {
        ProblemKind::Tracking => params.tracking_spec(1, 3),
        ProblemKind::Shield => params.shielding_spec(1, 3),
    }
    .expect("paper spec is valid");
    let mut mpc =
        Mpc::new(spec, backend, &MpcSettings::with_starts(starts)).expect("solver builds");
    let data: Vec<([f64; 4], [f64; 2], Vec<KeepOut>)> = file
        .problems
        .iter()
        .map(|p| {
            let reference = p.reference().expect("generated problems have a reference");
            (p.x0, reference, p.keep_outs())
        })
        .collect();
    let mut i = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            let (x0, reference, keep_outs) = &data[i % data.len()];
            i += 1;
            let solution = mpc
                .solve(&MpcInput {
                    initial_state: x0,
                    reference,
                    keep_outs,
                    warm_start: WarmStart::Cold,
                })
                .expect("valid input");
            std::hint::black_box(solution.objective)
        })
    });
}

fn benches(c: &mut Criterion) {
    use Backend::{Auto, Clarabel, Fast};
    for (name, backend, starts) in [
        ("clarabel_scp", Clarabel, Starts::One),
        ("fast", Fast, Starts::One),
        ("auto", Auto, Starts::One),
        ("sidesteps", Auto, Starts::Sidesteps),
    ] {
        let tracking = format!("{name}/tracking_1nb_3obs");
        bench_kind(c, &tracking, ProblemKind::Tracking, 1, backend, starts);
        let shield = format!("{name}/shield_1nb_3obs");
        bench_kind(c, &shield, ProblemKind::Shield, 2, backend, starts);
    }
}

criterion_group!(mpc, benches);
criterion_main!(mpc);
