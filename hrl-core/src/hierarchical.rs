//! The composition that turns an [`Environment`], a [`CommandMap`] (an ROI design, or an
//! acceleration box) and one [`LowLevelController`] per agent into the [`MultiAgentEnv`] a
//! learner steps.

use serde::{Deserialize, Serialize};

use crate::{
    ActionSpec, Command, ControlLimits, CoreError, Environment, Event, HybridAction,
    LowLevelController, MultiAgentEnv, RoiSpace, Scene, StepOutcome, Vec2,
};

/// Maps a policy action to a [`Command`] for the low-level controller.
pub trait CommandMap {
    /// What actions look like, given the number of reference points.
    fn action_spec(&self, n_references: usize) -> ActionSpec;

    /// The command for `action` (already checked against the spec).
    fn command(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Command;

    /// Called at the start of each episode. The default does nothing.
    fn reset(&mut self, _seed: u64) {}
}

/// ROI-guided actions: a reference index and the ROI's parameters, mapped to a target point.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RoiTargets<R>(pub R);

impl<R: RoiSpace> CommandMap for RoiTargets<R> {
    fn action_spec(&self, n_references: usize) -> ActionSpec {
        ActionSpec {
            n_choices: Some(n_references),
            n_params: self.0.n_params(),
        }
    }

    fn command(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Command {
        Command::Target(self.0.target(action, references, scene))
    }

    fn reset(&mut self, seed: u64) {
        self.0.reset(seed);
    }
}

/// An ROI design chosen at run time (e.g. named by an experiment file): the same mapping,
/// through one dynamic call per agent and step.
impl CommandMap for RoiTargets<Box<dyn RoiSpace>> {
    fn action_spec(&self, n_references: usize) -> ActionSpec {
        ActionSpec {
            n_choices: Some(n_references),
            n_params: self.0.n_params(),
        }
    }

    fn command(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Command {
        Command::Target(self.0.target(action, references, scene))
    }

    fn reset(&mut self, seed: u64) {
        self.0.reset(seed);
    }
}

/// End-to-end actions: two parameters in `[0, 1]` mapped to an acceleration in the box
/// `[−u_max, u_max]²` (component-wise, as in the paper), `u_max` being the agent's limit.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct AccelerationBox;

impl CommandMap for AccelerationBox {
    fn action_spec(&self, _n_references: usize) -> ActionSpec {
        ActionSpec {
            n_choices: None,
            n_params: 2,
        }
    }

    fn command(&self, action: &HybridAction, _references: &[Vec2], scene: &Scene) -> Command {
        let u_max = scene.limits.max_acceleration;
        Command::Acceleration(Vec2::new(
            (2.0 * action.params[0] - 1.0) * u_max,
            (2.0 * action.params[1] - 1.0) * u_max,
        ))
    }
}

/// An environment driven through a command map and per-agent low-level controllers: each
/// [`step`](MultiAgentEnv::step) maps every agent's action to a command, runs its controller
/// once on its scene, and steps the environment with the resulting accelerations.
#[derive(Debug)]
pub struct Hierarchical<E, M, C> {
    env: E,
    command_map: M,
    controllers: Vec<C>,
    scene: Scene,
    references: Vec<Vec2>,
    controls: Vec<Vec2>,
    commands: Vec<Command>,
}

impl<E: Environment, M: CommandMap, C: LowLevelController> Hierarchical<E, M, C> {
    /// Composes `env` with `command_map` and one controller per agent, made by
    /// `make_controller(agent_idx)`.
    pub fn new(env: E, command_map: M, make_controller: impl FnMut(usize) -> C) -> Self {
        let n = env.n_agents();
        // A placeholder: every step sets the agent's own limits before `Environment::scene`.
        let limits = ControlLimits {
            max_acceleration: 0.0,
            max_speed: 0.0,
        };
        Self {
            controllers: (0..n).map(make_controller).collect(),
            scene: Scene::new(0, Default::default(), limits, 1.0),
            references: Vec::with_capacity(env.n_references()),
            controls: vec![Vec2::zeros(); n],
            commands: vec![Command::Acceleration(Vec2::zeros()); n],
            env,
            command_map,
        }
    }

    /// The wrapped environment.
    pub fn env(&self) -> &E {
        &self.env
    }

    /// The wrapped environment, mutably (e.g. to change its configuration between episodes).
    pub fn env_mut(&mut self) -> &mut E {
        &mut self.env
    }

    /// The per-agent controllers.
    pub fn controllers(&self) -> &[C] {
        &self.controllers
    }

    /// The commands issued at the last step, one per agent.
    pub fn last_commands(&self) -> &[Command] {
        &self.commands
    }

    /// The command map.
    pub fn command_map(&self) -> &M {
        &self.command_map
    }
}

impl<E: Environment, M: CommandMap, C: LowLevelController> MultiAgentEnv for Hierarchical<E, M, C> {
    fn n_agents(&self) -> usize {
        self.env.n_agents()
    }

    fn observation_len(&self) -> usize {
        self.env.observation_len()
    }

    fn global_state_len(&self) -> usize {
        self.env.global_state_len()
    }

    fn action_spec(&self) -> ActionSpec {
        self.command_map.action_spec(self.env.n_references())
    }

    fn reset(&mut self, seed: u64) {
        self.env.reset(seed);
        self.command_map.reset(seed);
        for c in &mut self.controllers {
            c.reset();
        }
    }

    fn observe(&self, agent_idx: usize, out: &mut [f32]) {
        self.env.observe(agent_idx, out);
    }

    fn global_state(&self, out: &mut [f32]) {
        self.env.global_state(out);
    }

    fn return_bounds(&self) -> Option<(f64, f64)> {
        self.env.return_bounds()
    }

    fn task_completed(&self) -> Option<bool> {
        self.env.task_completed()
    }

    fn agent_done(&self, agent_idx: usize) -> bool {
        self.env.agent_done(agent_idx)
    }

    fn step(&mut self, actions: &[HybridAction]) -> Result<StepOutcome, CoreError> {
        let n = self.env.n_agents();
        if actions.len() != n {
            return Err(CoreError::WrongLength {
                what: "actions (one per agent)",
                expected: n,
                got: actions.len(),
            });
        }
        let spec = self.action_spec();
        for (agent_idx, action) in actions.iter().enumerate() {
            spec.check(agent_idx, action)?;
        }
        let mut fallbacks = Vec::new();
        for (agent_idx, action) in actions.iter().enumerate() {
            self.scene.limits = self.env.control_limits(agent_idx);
            self.env.scene(agent_idx, &mut self.scene);
            self.env.references(agent_idx, &mut self.references);
            let command = self
                .command_map
                .command(action, &self.references, &self.scene);
            let outcome = self.controllers[agent_idx].control(&self.scene, &command);
            if outcome.fell_back {
                fallbacks.push(Event::ControllerFallback { agent_idx });
            }
            self.commands[agent_idx] = command;
            self.controls[agent_idx] = outcome.acceleration;
        }
        let mut outcome = self.env.step(&self.controls, &self.commands);
        outcome.events.extend(fallbacks);
        Ok(outcome)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Waypoints;
    use crate::{DiskRoi, PassThrough};

    #[test]
    fn waypoints_pass_the_conformance_check() {
        crate::conformance::check_environment(|| Waypoints::new(3), 60).unwrap();
    }

    #[test]
    fn step_checks_actions_and_applies_roi_targets() {
        let mut env = Hierarchical::new(
            Waypoints::new(2),
            RoiTargets(DiskRoi::new(1.0).unwrap()),
            |_| PassThrough::default(),
        );
        env.reset(3);
        let err = env.step(&[HybridAction::new(0, [0.5, 0.5])]).unwrap_err();
        assert!(
            matches!(
                err,
                CoreError::WrongLength {
                    expected: 2,
                    got: 1,
                    ..
                }
            ),
            "{err}"
        );
        let err = env
            .step(&[
                HybridAction::new(0, [0.5, 0.5]),
                HybridAction::new(5, [0.5, 0.5]),
            ])
            .unwrap_err();
        assert!(
            matches!(err, CoreError::InvalidAction { agent_idx: 1, .. }),
            "{err}"
        );
        // r' = 0: the target is the waypoint itself; driving there for long enough reaches it.
        let actions = [
            HybridAction::new(0, [0.0, 0.0]),
            HybridAction::new(2, [0.0, 0.0]),
        ];
        let mut terminated = false;
        for _ in 0..100 {
            let out = env.step(&actions).unwrap();
            if out.terminated {
                terminated = true;
                break;
            }
        }
        assert!(
            terminated,
            "PD tracking of ROI targets never reached the waypoints"
        );
        let mut refs = Vec::new();
        env.env().references(0, &mut refs);
        assert_eq!(env.last_commands()[1], Command::Target(refs[2]));
    }

    #[test]
    fn acceleration_box_scales_unit_params_to_the_limit() {
        let scene = Scene::new(
            0,
            Default::default(),
            crate::ControlLimits {
                max_acceleration: 0.75,
                max_speed: 1.5,
            },
            1.0,
        );
        let c = AccelerationBox.command(&HybridAction::new(0, [1.0, 0.25]), &[], &scene);
        assert_eq!(c, Command::Acceleration(Vec2::new(0.75, -0.375)));
    }
}
