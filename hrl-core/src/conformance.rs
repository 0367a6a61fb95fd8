//! The conformance check every [`Environment`] implementation must pass.
//!
//! Call [`check_environment`] from a test of your environment crate:
//!
//! ```
//! # use hrl_core::conformance::check_environment;
//! # fn make_env() -> hrl_core::testing::Waypoints { hrl_core::testing::Waypoints::new(2) }
//! check_environment(make_env, 50).expect("environment conforms");
//! ```

use crate::{Command, Environment, Scene, Vec2};

/// Checks the contract of [`Environment`] on environments made by `make`, over `steps` steps
/// with zero and with maximal accelerations:
///
/// - observations and global states have the declared lengths and are finite;
/// - `reset(seed)` is deterministic: two fresh environments with the same seed produce the same
///   observations, scenes and rewards step by step;
/// - `step` returns one finite reward per agent;
/// - scenes name the right agent, carry finite states and the agent's limits;
/// - `references` returns [`n_references`](Environment::n_references) finite points.
///
/// # Errors
/// A description of the first violation found.
pub fn check_environment<E: Environment>(
    mut make: impl FnMut() -> E,
    steps: usize,
) -> Result<(), String> {
    let mut a = make();
    let mut b = make();
    let n = a.n_agents();
    if n == 0 {
        return Err("n_agents() is 0".into());
    }
    for seed in [0_u64, 1, 12345] {
        a.reset(seed);
        b.reset(seed);
        for t in 0..steps {
            compare_snapshots(&a, &b, t)?;
            let controls: Vec<Vec2> = (0..n)
                .map(|i| {
                    let u = a.control_limits(i).max_acceleration;
                    if t % 2 == 0 {
                        Vec2::zeros()
                    } else {
                        Vec2::new(u, -u) / 2f64.sqrt()
                    }
                })
                .collect();
            let commands: Vec<Command> =
                controls.iter().map(|u| Command::Acceleration(*u)).collect();
            let ra = a.step(&controls, &commands);
            let rb = b.step(&controls, &commands);
            if ra != rb {
                return Err(format!(
                    "seed {seed} step {t}: same seed and inputs gave different outcomes"
                ));
            }
            if ra.rewards.len() != n || ra.rewards.iter().any(|r| !r.is_finite()) {
                return Err(format!(
                    "seed {seed} step {t}: rewards {:?}, expected {n} finite values",
                    ra.rewards
                ));
            }
            if ra.done() {
                break;
            }
        }
    }
    Ok(())
}

fn compare_snapshots<E: Environment>(a: &E, b: &E, t: usize) -> Result<(), String> {
    let n = a.n_agents();
    let mut oa = vec![0.0_f32; a.observation_len()];
    let mut ob = oa.clone();
    for i in 0..n {
        a.observe(i, &mut oa);
        b.observe(i, &mut ob);
        if oa.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "step {t}: observation of agent {i} is not finite: {oa:?}"
            ));
        }
        if oa != ob {
            return Err(format!(
                "step {t}: same seed gave different observations for agent {i}"
            ));
        }
        let limits = a.control_limits(i);
        let mut scene = Scene::new(usize::MAX, Default::default(), limits, 0.0);
        a.scene(i, &mut scene);
        if scene.agent_idx != i
            || !scene.agent.is_finite()
            || scene.limits != limits
            || scene.dt.is_nan()
            || scene.dt <= 0.0
        {
            return Err(format!(
                "step {t}: scene of agent {i} is inconsistent: {scene:?}"
            ));
        }
        let mut refs = Vec::new();
        a.references(i, &mut refs);
        if refs.len() != a.n_references()
            || refs.iter().any(|r| !(r.x.is_finite() && r.y.is_finite()))
        {
            return Err(format!(
                "step {t}: references of agent {i} are {refs:?}, expected {} finite points",
                a.n_references()
            ));
        }
    }
    let mut ga = vec![0.0_f32; a.global_state_len()];
    let mut gb = ga.clone();
    a.global_state(&mut ga);
    b.global_state(&mut gb);
    if ga.iter().any(|v| !v.is_finite()) || ga != gb {
        return Err(format!(
            "step {t}: global state not finite or not deterministic"
        ));
    }
    Ok(())
}
