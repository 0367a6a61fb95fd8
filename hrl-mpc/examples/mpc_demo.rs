//! The MPC demo (`cargo xtask demo` until the predator–prey example lands): one predator of the
//! paper's benchmark tracks a target behind an obstacle, with its partner nearby. Prints the
//! first solved plan, then drives the agent in closed loop (receding horizon, warm-started)
//! and prints every step.

use hrl_mpc::{
    Backend, DoubleIntegratorParams, KeepOut, KeepOutGeometry, Mpc, MpcError, MpcInput,
    MpcSettings, OBSTACLE_CLASS, SEPARATION_CLASS, WarmStart,
};

fn main() -> Result<(), MpcError> {
    let params = DoubleIntegratorParams::predator();
    // The default backend: the fast path, with clarabel-SCP for anything it cannot finish.
    let mut mpc = Mpc::new(
        params.tracking_spec(1, 3)?,
        Backend::Auto,
        &MpcSettings::default(),
    )?;
    let target = [12.0, 0.0];
    let obstacles = [[0.0, 0.3], [5.0, -6.0], [-6.0, 8.0]];
    let partner = [-8.0, -3.0];
    let mut state = [-10.0, 0.0, 0.0, 0.0];
    println!(
        "hrl MPC demo: paper predator (|u| <= {}, |v| <= {}), N = {}, target {target:?}",
        params.u_max, params.v_max, params.horizon
    );
    println!(
        "obstacles (r_obs = {} m) at {obstacles:?}, partner (d_safe = {} m) at {partner:?}\n",
        params.r_obs, params.d_safe
    );
    let keep_outs: Vec<KeepOut> = std::iter::once(KeepOut {
        class: SEPARATION_CLASS,
        geometry: KeepOutGeometry::Point(partner),
    })
    .chain(obstacles.iter().map(|o| KeepOut {
        class: OBSTACLE_CLASS,
        geometry: KeepOutGeometry::Point(*o),
    }))
    .collect();
    for step in 0..40 {
        let solution = mpc.solve(&MpcInput {
            initial_state: &state,
            reference: &target,
            keep_outs: &keep_outs,
            warm_start: WarmStart::ShiftPrevious,
        })?;
        if step == 0 {
            println!(
                "first plan: status {:?}, objective {:.3}, {} linearisations, {} interior-point iterations",
                solution.status,
                solution.objective,
                solution.linearisations,
                solution.solver_iterations
            );
            println!("  k      px      py      vx      vy |     ax      ay");
            for k in 0..=solution.horizon {
                let x = solution.state(k);
                let u = if k < solution.horizon {
                    let u = solution.input(k);
                    format!("{:7.3} {:7.3}", u[0], u[1])
                } else {
                    String::new()
                };
                println!(
                    "  {k} {:7.3} {:7.3} {:7.3} {:7.3} | {u}",
                    x[0], x[1], x[2], x[3]
                );
            }
            println!("\nclosed loop (apply u_0, shift, re-solve):");
        }
        state.copy_from_slice(solution.state(1));
        let clearance = obstacles
            .iter()
            .map(|o| (state[0] - o[0]).hypot(state[1] - o[1]))
            .fold(f64::INFINITY, f64::min);
        println!(
            "  t={:2} p=({:6.2}, {:6.2}) |v|={:.2} nearest obstacle {:.2} m, {:?} after {} interior-point iterations",
            step + 1,
            state[0],
            state[1],
            state[2].hypot(state[3]),
            clearance,
            solution.status,
            solution.solver_iterations
        );
        if (state[0] - target[0]).hypot(state[1] - target[1]) < 0.05
            && state[2].hypot(state[3]) < 0.05
        {
            break;
        }
    }
    let (fast, clarabel, handed_over) = mpc.backend_stats();
    println!("\nsolver stats: {:?}", mpc.stats());
    println!("  fast path: {fast:?}");
    println!("  clarabel:  {clarabel:?} ({handed_over} solves handed over by the fast path)");
    Ok(())
}
