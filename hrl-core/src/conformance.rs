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
/// with zero, maximal and non-finite accelerations:
///
/// - observations and global states have the declared lengths and are finite;
/// - `reset(seed)` is deterministic: two fresh environments with the same seed produce the same
///   observations, scenes and rewards step by step;
/// - `step` returns one finite reward per agent, also for non-finite accelerations (NaN or
///   infinite: an environment must treat them as it documents, e.g. as zero, never pass them
///   into its state);
/// - scenes name the right agent, carry finite states, a positive `dt` and the agent's limits,
///   each written by the environment itself (the check hands `scene` a scene whose every field
///   holds a wrong value);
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
                    match t % 4 {
                        0 => Vec2::zeros(),
                        1 | 2 => Vec2::new(u, -u) / 2f64.sqrt(),
                        _ if i % 2 == 0 => Vec2::new(f64::NAN, u),
                        _ => Vec2::new(f64::INFINITY, f64::NEG_INFINITY),
                    }
                })
                .collect();
            let commands: Vec<Command> =
                controls.iter().map(|u| Command::Acceleration(*u)).collect();
            let ra = a.step(&controls, &commands);
            let rb = b.step(&controls, &commands);
            if ra.rewards.len() != n || ra.rewards.iter().any(|r| !r.is_finite()) {
                return Err(format!(
                    "seed {seed} step {t}: rewards {:?} for accelerations {controls:?}, expected \
                     {n} finite values",
                    ra.rewards
                ));
            }
            if ra != rb {
                return Err(format!(
                    "seed {seed} step {t}: same seed and inputs gave different outcomes"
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
        // Every field wrong, so that one the environment does not write is caught.
        let poison = crate::ControlLimits {
            max_acceleration: f64::NAN,
            max_speed: f64::NAN,
        };
        let mut scene = Scene::new(usize::MAX, Default::default(), poison, f64::NAN);
        scene.agent.position = Vec2::new(f64::NAN, f64::NAN);
        scene.agent.velocity = Vec2::new(f64::NAN, f64::NAN);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Waypoints;
    use crate::{ControlLimits, StepOutcome};

    /// Waypoints with one contract broken.
    struct Broken {
        inner: Waypoints,
        /// `scene` leaves the limits as it found them.
        skip_limits: bool,
        /// `step` passes non-finite accelerations into the rewards.
        nan_rewards: bool,
    }

    impl Environment for Broken {
        fn n_agents(&self) -> usize {
            self.inner.n_agents()
        }
        fn observation_len(&self) -> usize {
            self.inner.observation_len()
        }
        fn global_state_len(&self) -> usize {
            self.inner.global_state_len()
        }
        fn reset(&mut self, seed: u64) {
            self.inner.reset(seed);
        }
        fn observe(&self, agent_idx: usize, out: &mut [f32]) {
            self.inner.observe(agent_idx, out);
        }
        fn global_state(&self, out: &mut [f32]) {
            self.inner.global_state(out);
        }
        fn scene(&self, agent_idx: usize, scene: &mut Scene) {
            let given = scene.limits;
            self.inner.scene(agent_idx, scene);
            if self.skip_limits {
                scene.limits = given;
            }
        }
        fn references(&self, agent_idx: usize, out: &mut Vec<Vec2>) {
            self.inner.references(agent_idx, out);
        }
        fn n_references(&self) -> usize {
            self.inner.n_references()
        }
        fn control_limits(&self, agent_idx: usize) -> ControlLimits {
            self.inner.control_limits(agent_idx)
        }
        fn step(&mut self, controls: &[Vec2], commands: &[Command]) -> StepOutcome {
            let mut out = self.inner.step(controls, commands);
            if self.nan_rewards {
                for (r, u) in out.rewards.iter_mut().zip(controls) {
                    *r += u.x * 0.0;
                }
            }
            out
        }
    }

    #[test]
    fn the_check_catches_unwritten_limits_and_non_finite_accelerations() {
        let make = |skip_limits, nan_rewards| {
            move || Broken {
                inner: Waypoints::new(2),
                skip_limits,
                nan_rewards,
            }
        };
        assert!(check_environment(make(false, false), 20).is_ok());
        let err = check_environment(make(true, false), 20).unwrap_err();
        assert!(err.contains("scene of agent 0"), "{err}");
        let err = check_environment(make(false, true), 20).unwrap_err();
        assert!(err.contains("rewards"), "{err}");
    }
}
