//! The conformance check every [`Environment`] implementation must pass.
//!
//! Call [`check_environment`] from a test of your environment crate:
//!
//! ```
//! # use hrl_core::conformance::check_environment;
//! # fn make_env() -> hrl_core::testing::Waypoints { hrl_core::testing::Waypoints::new(2) }
//! check_environment(make_env, 50).expect("environment conforms");
//! ```

use crate::{Command, Environment, Neighbour, Obstacle, Scene, Vec2};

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
/// - scenes hold only the environment's own neighbours and obstacles (the check hands in a
///   scene holding a non-finite neighbour and obstacle), with finite states and centres; a
///   moving obstacle's predicted positions are finite and start where it is
///   ([`Obstacle::planned_positions`](crate::Obstacle::planned_positions)`[0]` within 1e-9 of
///   its centre);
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

/// The neighbours and obstacles of agent `i`'s scene at step `t`: finite, and each moving
/// obstacle's prediction starting at its centre.
fn check_scene_contents(scene: &Scene, t: usize, i: usize) -> Result<(), String> {
    let finite = |p: &Vec2| p.x.is_finite() && p.y.is_finite();
    for (k, n) in scene.neighbours.iter().enumerate() {
        if !n.state.is_finite() || !n.planned_positions.iter().all(finite) {
            return Err(format!(
                "step {t}: neighbour {k} of agent {i}'s scene is not finite (a neighbour the \
                 environment did not write?): {n:?}"
            ));
        }
    }
    for (k, o) in scene.obstacles.iter().enumerate() {
        let center = o.center();
        if !finite(&center) || !o.planned_positions.iter().all(finite) {
            return Err(format!(
                "step {t}: obstacle {k} of agent {i}'s scene is not finite (an obstacle the \
                 environment did not write?): centre {center}, predicted {:?}",
                o.planned_positions
            ));
        }
        if let Some(first) = o.planned_positions.first() {
            if (first - center).norm() > 1e-9 * center.norm().max(1.0) {
                return Err(format!(
                    "step {t}: obstacle {k} of agent {i}'s scene is at {center} but its \
                     predicted motion starts at {first} (planned_positions[0] is where it is now)"
                ));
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
        let nowhere = Vec2::new(f64::NAN, f64::NAN);
        scene.agent.position = nowhere;
        scene.agent.velocity = nowhere;
        scene.neighbours.push(Neighbour {
            state: scene.agent,
            planned_positions: vec![nowhere],
            agent_idx: None,
        });
        scene
            .obstacles
            .push(Obstacle::moving_disk(nowhere, 1.0, [nowhere]));
        a.scene(i, &mut scene);
        check_scene_contents(&scene, t, i)?;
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
    use crate::{ControlLimits, Episodic, StepOutcome};

    /// Waypoints with one contract broken.
    struct Broken {
        inner: Waypoints,
        /// `scene` leaves the limits as it found them.
        skip_limits: bool,
        /// `step` passes non-finite accelerations into the rewards.
        nan_rewards: bool,
        /// `scene` leaves the obstacles as it found them.
        skip_obstacles: bool,
        /// `scene` adds a moving obstacle whose prediction starts 1 m from its centre.
        stale_prediction: bool,
    }

    impl Episodic for Broken {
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
    }

    impl Environment for Broken {
        fn scene(&self, agent_idx: usize, scene: &mut Scene) {
            let (limits, obstacles) = (scene.limits, scene.obstacles.clone());
            self.inner.scene(agent_idx, scene);
            if self.skip_limits {
                scene.limits = limits;
            }
            if self.skip_obstacles {
                scene.obstacles = obstacles;
            }
            if self.stale_prediction {
                let c = Vec2::new(3.0, 0.0);
                let ahead = [c + Vec2::new(1.0, 0.0), c + Vec2::new(2.0, 0.0)];
                scene.obstacles.push(Obstacle::moving_disk(c, 1.0, ahead));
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
        let make = |skip_limits, nan_rewards, skip_obstacles, stale_prediction| {
            move || Broken {
                inner: Waypoints::new(2),
                skip_limits,
                nan_rewards,
                skip_obstacles,
                stale_prediction,
            }
        };
        assert!(check_environment(make(false, false, false, false), 20).is_ok());
        let err = check_environment(make(true, false, false, false), 20).unwrap_err();
        assert!(err.contains("scene of agent 0"), "{err}");
        let err = check_environment(make(false, true, false, false), 20).unwrap_err();
        assert!(err.contains("rewards"), "{err}");
        let err = check_environment(make(false, false, true, false), 20).unwrap_err();
        assert!(
            err.contains("obstacle 0 of agent 0's scene is not finite"),
            "{err}"
        );
        let err = check_environment(make(false, false, false, true), 20).unwrap_err();
        assert!(err.contains("predicted motion starts at"), "{err}");
    }
}
