//! The composition that turns an [`Environment`], a [`CommandMap`] (an ROI design, or an
//! acceleration box) and one [`LowLevelController`] per agent into the [`MultiAgentEnv`] a
//! learner steps.

use std::num::NonZeroUsize;

use serde::{Deserialize, Serialize};

use crate::{
    ActionSpec, Command, ControlLimits, CoreError, Environment, Episodic, Event, HybridAction,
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
/// `R` is a design known at compile time (`RoiTargets<DiskRoi>`, static dispatch) or one
/// chosen at run time (`RoiTargets<Box<dyn RoiSpace>>`, e.g. named by an experiment file: one
/// dynamic call per agent and step); both through [`AsRoiSpace`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RoiTargets<R>(pub R);

/// An ROI design, owned or boxed: implemented for every [`RoiSpace`] and for
/// `Box<dyn RoiSpace>`, so that one bound (`R: AsRoiSpace`) takes either. (A
/// `RoiSpace for Box<dyn RoiSpace>` impl would do the same, but typetag's attribute adds hidden
/// methods to every impl of the trait, which a hand-written forwarding impl would have to
/// spell.)
pub trait AsRoiSpace {
    /// The design itself (`dyn RoiSpace` for a boxed one).
    type Space: RoiSpace + ?Sized;

    /// The design.
    fn as_roi_space(&self) -> &Self::Space;

    /// The design, mutably (for [`RoiSpace::reset`]).
    fn as_roi_space_mut(&mut self) -> &mut Self::Space;
}

impl<R: RoiSpace> AsRoiSpace for R {
    type Space = R;
    fn as_roi_space(&self) -> &R {
        self
    }
    fn as_roi_space_mut(&mut self) -> &mut R {
        self
    }
}

impl AsRoiSpace for Box<dyn RoiSpace> {
    type Space = dyn RoiSpace;
    fn as_roi_space(&self) -> &Self::Space {
        self.as_ref()
    }
    fn as_roi_space_mut(&mut self) -> &mut Self::Space {
        self.as_mut()
    }
}

impl<R: AsRoiSpace> CommandMap for RoiTargets<R> {
    fn action_spec(&self, n_references: usize) -> ActionSpec {
        ActionSpec {
            n_choices: Some(n_references),
            n_params: self.0.as_roi_space().n_params(),
        }
    }

    fn command(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Command {
        Command::Target(self.0.as_roi_space().target(action, references, scene))
    }

    fn reset(&mut self, seed: u64) {
        self.0.as_roi_space_mut().reset(seed);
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

/// A rule that picks an agent's reference index in place of the policy's, once per decision:
/// `rule(env, agent_idx, chosen)` is the index used ([`Hierarchical::with_index_rule`]).
pub struct IndexRule<E>(Box<IndexRuleFn<E>>);

/// The function behind an [`IndexRule`].
type IndexRuleFn<E> = dyn Fn(&E, usize, usize) -> usize + Send + Sync;

impl<E> std::fmt::Debug for IndexRule<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("IndexRule(..)")
    }
}

/// An environment driven through a command map and per-agent low-level controllers: each
/// [`step`](MultiAgentEnv::step) maps every agent's action to a command, runs its controller
/// once on its scene, and steps the environment with the resulting accelerations (once, or
/// [`action_repeat`](Self::with_action_repeat) times with the same actions).
#[derive(Debug)]
pub struct Hierarchical<E, M, C> {
    env: E,
    command_map: M,
    controllers: Vec<C>,
    scene: Scene,
    references: Vec<Vec2>,
    controls: Vec<Vec2>,
    commands: Vec<Command>,
    share_plans: bool,
    /// Each controller's last plan shifted to start at the current step (when sharing).
    shared_plans: Vec<Vec<Vec2>>,
    /// Environment steps per [`step`](MultiAgentEnv::step) with the same actions.
    action_repeat: NonZeroUsize,
    /// Whether each agent's own position is one more reference, after the environment's.
    own_reference: bool,
    /// Who picks the reference index, if not the policy.
    index_rule: Option<IndexRule<E>>,
    /// The actions with the rule's indices (reused between steps).
    decided: Vec<HybridAction>,
}

impl<E: Environment, M: CommandMap, C: LowLevelController> Hierarchical<E, M, C> {
    /// Composes `env` with `command_map` and one controller per agent, made by
    /// `make_controller(agent_idx)`. For controllers whose construction can fail (an MPC
    /// validating its parameters), [`try_new`](Self::try_new).
    pub fn new(env: E, command_map: M, mut make_controller: impl FnMut(usize) -> C) -> Self {
        match Self::try_new(env, command_map, |i| {
            Ok::<C, std::convert::Infallible>(make_controller(i))
        }) {
            Ok(composed) => composed,
            Err(never) => match never {},
        }
    }

    /// As [`new`](Self::new), with a controller maker that can fail: the first error is
    /// returned (and nothing composed), so bad controller settings are an error at
    /// construction rather than a fallback at run time.
    ///
    /// # Errors
    /// The first error of `make_controller`.
    pub fn try_new<Err>(
        env: E,
        command_map: M,
        make_controller: impl FnMut(usize) -> Result<C, Err>,
    ) -> Result<Self, Err> {
        let n = env.n_agents();
        // A placeholder: `Environment::scene` writes the agent's own limits each step.
        let limits = ControlLimits {
            max_acceleration: 0.0,
            max_speed: 0.0,
        };
        Ok(Self {
            controllers: (0..n).map(make_controller).collect::<Result<_, _>>()?,
            scene: Scene::new(0, Default::default(), limits, 1.0),
            references: Vec::with_capacity(env.n_references() + 1),
            controls: vec![Vec2::zeros(); n],
            commands: vec![Command::Acceleration(Vec2::zeros()); n],
            share_plans: false,
            shared_plans: vec![Vec::new(); n],
            action_repeat: NonZeroUsize::MIN,
            own_reference: false,
            index_rule: None,
            decided: Vec::new(),
            env,
            command_map,
        })
    }

    /// With `share = true`, every agent's controller sees each neighbour's plan from the previous
    /// step (decentralised MPC with plan exchange: all agents plan simultaneously from what the
    /// others planned one step earlier), shifted to start now and extended by one step at
    /// constant velocity, as [`Neighbour::planned_positions`](crate::Neighbour); neighbours the
    /// environment does not identify ([`Neighbour::agent_idx`](crate::Neighbour) `None`),
    /// neighbours whose controller does not plan, and plans that do not start where the neighbour
    /// now is (its controller applied something else, or the environment clipped its motion)
    /// stay current positions.
    /// Off by default.
    #[must_use]
    pub fn with_shared_plans(mut self, share: bool) -> Self {
        self.share_plans = share;
        self
    }

    /// With `repeat = k`, every [`step`](MultiAgentEnv::step) holds the agents' actions for `k`
    /// environment steps (or until the episode ends): each of them maps the same actions to
    /// commands afresh (a target in an ROI follows its moving reference) and re-runs the
    /// controllers. The step's rewards are the sums over those environment steps, its events
    /// all of theirs, its end flags the last one's. One decision of the policy then spans `k`
    /// environment steps (temporal abstraction; the policy's discount applies per decision).
    /// The default is 1.
    #[must_use]
    pub fn with_action_repeat(mut self, repeat: NonZeroUsize) -> Self {
        self.action_repeat = repeat;
        self
    }

    /// With `own = true`, each agent's own position is one more reference point, after the
    /// environment's [`references`](Environment::references): the command map's discrete
    /// choice gains one option, the last, whose ROI is centred on the agent itself (a move
    /// within the ROI's reach of where the agent is; under an
    /// [`action_repeat`](Self::with_action_repeat) the target moves with the agent, so a zero
    /// offset holds the agent where it is). Lets an ROI-guided agent wait or reposition away
    /// from every task reference. Off by default.
    #[must_use]
    pub fn with_own_reference(mut self, own: bool) -> Self {
        self.own_reference = own;
        self
    }

    /// With a rule, each agent's reference index is `rule(env, agent_idx, chosen)` instead of
    /// the policy's `chosen`: computed once per decision, before its first environment step, and
    /// held with the rest of the action under an [`action_repeat`](Self::with_action_repeat)
    /// (for example the nearest reference not yet reached, an ablation in which the policy only
    /// places the point). The actions are checked against the action spec before the rule, and
    /// the rule must return an index within it. None by default: the policy's index.
    #[must_use]
    pub fn with_index_rule(
        mut self,
        rule: impl Fn(&E, usize, usize) -> usize + Send + Sync + 'static,
    ) -> Self {
        self.index_rule = Some(IndexRule(Box::new(rule)));
        self
    }

    /// Whether agents have their own position as a reference
    /// ([`with_own_reference`](Self::with_own_reference)).
    pub fn has_own_reference(&self) -> bool {
        self.own_reference
    }

    /// Environment steps per step ([`with_action_repeat`](Self::with_action_repeat)).
    pub fn action_repeat(&self) -> NonZeroUsize {
        self.action_repeat
    }

    /// Whether neighbours see each other's plans ([`with_shared_plans`](Self::with_shared_plans)).
    pub fn shares_plans(&self) -> bool {
        self.share_plans
    }

    /// Snapshots every controller's last plan, shifted by one step.
    fn snapshot_plans(&mut self) {
        for (shared, controller) in self.shared_plans.iter_mut().zip(&self.controllers) {
            shared.clear();
            let plan = controller.planned_positions();
            if plan.len() >= 2 {
                let (last, before) = (plan[plan.len() - 1], plan[plan.len() - 2]);
                shared.extend_from_slice(&plan[1..]);
                shared.push(last + (last - before));
            }
        }
    }

    /// Fills the scene's neighbours' plans from the snapshot (see `with_shared_plans`).
    fn fill_neighbour_plans(&mut self) {
        // A plan that starts farther than this from where the neighbour is was not followed.
        const START_TOLERANCE: f64 = 1e-6;
        for nb in &mut self.scene.neighbours {
            let Some(plan) = nb.agent_idx.and_then(|j| self.shared_plans.get(j)) else {
                continue;
            };
            if nb.planned_positions.is_empty()
                && plan
                    .first()
                    .is_some_and(|p0| (p0 - nb.state.position).norm() <= START_TOLERANCE)
            {
                nb.planned_positions.clone_from(plan);
            }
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

impl<E: Environment, M: CommandMap, C: LowLevelController> Episodic for Hierarchical<E, M, C> {
    fn n_agents(&self) -> usize {
        self.env.n_agents()
    }

    fn observation_len(&self) -> usize {
        self.env.observation_len()
    }

    fn global_state_len(&self) -> usize {
        self.env.global_state_len()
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
}

impl<E: Environment, M: CommandMap, C: LowLevelController> MultiAgentEnv for Hierarchical<E, M, C> {
    fn action_spec(&self) -> ActionSpec {
        self.command_map
            .action_spec(self.env.n_references() + usize::from(self.own_reference))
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
        let mut decided = std::mem::take(&mut self.decided);
        let actions = match &self.index_rule {
            Some(IndexRule(rule)) => {
                decided.resize_with(n, || HybridAction::new(0, Vec::new()));
                for (agent_idx, (to, from)) in decided.iter_mut().zip(actions).enumerate() {
                    to.index = rule(&self.env, agent_idx, from.index);
                    to.params.clone_from(&from.params);
                }
                &decided[..]
            }
            None => actions,
        };
        let mut total = self.step_once(actions);
        for _ in 1..self.action_repeat.get() {
            if total.done() {
                break;
            }
            let next = self.step_once(actions);
            for (sum, r) in total.rewards.iter_mut().zip(&next.rewards) {
                *sum += r;
            }
            total.events.extend(next.events);
            total.terminated = next.terminated;
            total.truncated = next.truncated;
        }
        self.decided = decided;
        Ok(total)
    }
}

impl<E: Environment, M: CommandMap, C: LowLevelController> Hierarchical<E, M, C> {
    /// One environment step with already checked actions.
    fn step_once(&mut self, actions: &[HybridAction]) -> StepOutcome {
        let mut fallbacks = Vec::new();
        if self.share_plans {
            self.snapshot_plans();
        }
        for (agent_idx, action) in actions.iter().enumerate() {
            // `Environment::scene` writes every field, the limits included (its contract,
            // which `check_environment` tests).
            self.env.scene(agent_idx, &mut self.scene);
            if self.share_plans {
                self.fill_neighbour_plans();
            }
            self.env.references(agent_idx, &mut self.references);
            if self.own_reference {
                self.references.push(self.scene.agent.position);
            }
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
        outcome
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Waypoints;
    use crate::{DiskRoi, PassThrough};

    /// Issue 24: a controller maker that can fail composes with `try_new`, which returns its
    /// first error.
    #[test]
    fn try_new_returns_the_first_controller_error() {
        let made = Hierarchical::try_new(Waypoints::new(3), AccelerationBox, |i| {
            if i >= 1 {
                Err(format!("agent {i}: bad settings"))
            } else {
                Ok(PassThrough::default())
            }
        });
        assert_eq!(made.err(), Some("agent 1: bad settings".to_string()));
        let made = Hierarchical::try_new(Waypoints::new(3), AccelerationBox, |_| {
            Ok::<_, String>(PassThrough::default())
        })
        .unwrap();
        assert_eq!(made.n_agents(), 3);
    }

    /// Issue 22 / 24: one `CommandMap` impl serves a design known at compile time and one
    /// chosen at run time, through the same bound, and both map alike.
    #[test]
    fn roi_targets_take_a_design_owned_or_boxed_through_one_bound() {
        fn spec_and_target<R: AsRoiSpace>(map: &mut RoiTargets<R>) -> (ActionSpec, Command) {
            map.reset(5);
            let scene = crate::testing::unit_scene();
            let refs = [Vec2::new(1.0, 0.0), Vec2::new(0.0, 3.0)];
            let action = HybridAction::new(1, [1.0, 0.25]);
            (
                map.action_spec(refs.len()),
                map.command(&action, &refs, &scene),
            )
        }
        let disk = DiskRoi::new(2.0).unwrap();
        let (spec, owned) = spec_and_target(&mut RoiTargets(disk));
        let boxed: Box<dyn RoiSpace> = Box::new(disk);
        let (boxed_spec, from_box) = spec_and_target(&mut RoiTargets(boxed));
        assert_eq!((spec.n_choices, spec.n_params), (Some(2), 2));
        assert_eq!((boxed_spec.n_choices, boxed_spec.n_params), (Some(2), 2));
        let (Command::Target(a), Command::Target(b)) = (owned, from_box) else {
            panic!("ROI targets map to target commands");
        };
        assert_eq!(a, b);
        assert!((a - Vec2::new(0.0, 5.0)).norm() < 1e-12, "{a}");
    }

    #[test]
    fn waypoints_pass_the_conformance_check() {
        crate::conformance::check_environment(|| Waypoints::new(3), 60).unwrap();
    }

    /// Issue 20: with the own reference, the choices gain one, the last, whose target is the
    /// agent's own position plus the ROI offset; a zero offset holds the agent still.
    #[test]
    fn own_reference_adds_a_choice_centred_on_the_agent() {
        let make = |own| {
            Hierarchical::new(
                Waypoints::new(2),
                RoiTargets(DiskRoi::new(1.0).unwrap()),
                |_| PassThrough::default(),
            )
            .with_own_reference(own)
        };
        let plain = make(false);
        let mut own = make(true);
        assert!(!plain.has_own_reference() && own.has_own_reference());
        assert_eq!(plain.action_spec().n_choices, Some(3));
        assert_eq!(own.action_spec().n_choices, Some(4));
        own.reset(5);
        let start = own.env().agents[1].position;
        // Agent 1 picks its own position with r' = 0 (the disk's centre): it stays put, at rest.
        let actions = [
            HybridAction::new(0, [0.0, 0.0]),
            HybridAction::new(3, [0.0, 0.0]),
        ];
        for _ in 0..5 {
            own.step(&actions).unwrap();
            assert_eq!(own.last_commands()[1], Command::Target(start));
        }
        assert!((own.env().agents[1].position - start).norm() < 1e-12);
        // r' = 1: one ROI radius from where the agent is now.
        own.step(&[
            HybridAction::new(0, [0.0, 0.0]),
            HybridAction::new(3, [1.0, 0.5]),
        ])
        .unwrap();
        let Command::Target(t) = own.last_commands()[1] else {
            panic!("not a target: {:?}", own.last_commands()[1]);
        };
        assert!((t - start).norm() > 0.5, "{t} vs {start}");
        // The index past the environment's references is out of range without it.
        let mut plain = plain;
        plain.reset(5);
        assert!(plain.step(&actions).is_err());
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
    fn action_repeat_holds_the_actions_sums_rewards_and_stops_at_the_end() {
        let make = |repeat: usize| {
            let mut env = Hierarchical::new(
                Waypoints::new(2),
                RoiTargets(DiskRoi::new(1.0).unwrap()),
                |_| PassThrough::default(),
            )
            .with_action_repeat(NonZeroUsize::new(repeat).unwrap());
            env.reset(11);
            env
        };
        let actions = [
            // 0.9 m from their waypoints: tracked, never within the 0.5 m that terminates.
            HybridAction::new(1, [0.9, 0.7]),
            HybridAction::new(2, [0.9, 0.1]),
        ];
        let (mut once, mut held) = (make(1), make(3));
        assert_eq!(held.action_repeat().get(), 3);
        let mut expected = vec![0.0; 2];
        let mut events = Vec::new();
        for _ in 0..3 {
            let out = once.step(&actions).unwrap();
            assert!(!out.done());
            expected
                .iter_mut()
                .zip(&out.rewards)
                .for_each(|(e, r)| *e += r);
            events.extend(out.events);
        }
        let out = held.step(&actions).unwrap();
        assert_eq!(out.events, events);
        for (a, b) in out.rewards.iter().zip(&expected) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        assert_eq!(held.env().agents(), once.env().agents());
        // Waypoints truncates after 100 steps: 100 = 33 · 3 + 1, so the 34th held step ends
        // after one environment step, and says so.
        let mut last = None;
        for k in 1..=40 {
            let out = held.step(&actions).unwrap();
            if out.done() {
                last = Some((k, out));
                break;
            }
        }
        let (k, out) = last.expect("the episode ends");
        assert!(out.truncated && !out.terminated, "{out:?}");
        assert_eq!(k, 33);
    }

    /// Issue 22: an index rule replaces the policy's index once per decision (not per held
    /// environment step), and the composed environment then moves exactly as if the policy
    /// had chosen the rule's index.
    #[test]
    fn an_index_rule_picks_the_reference_once_per_decision() {
        use std::sync::Arc;
        use std::sync::atomic::{AtomicUsize, Ordering};
        let make = || {
            Hierarchical::new(
                Waypoints::new(2),
                RoiTargets(DiskRoi::new(1.0).unwrap()),
                |_| PassThrough::default(),
            )
            .with_action_repeat(NonZeroUsize::new(3).unwrap())
        };
        let calls = Arc::new(AtomicUsize::new(0));
        let counted = Arc::clone(&calls);
        let mut ruled = make().with_index_rule(move |env: &Waypoints, agent_idx, chosen| {
            counted.fetch_add(1, Ordering::Relaxed);
            assert!(agent_idx < env.n_agents());
            (chosen + 1) % 3
        });
        let mut plain = make();
        ruled.reset(4);
        plain.reset(4);
        let chosen = [
            HybridAction::new(0, [0.9, 0.7]),
            HybridAction::new(2, [0.9, 0.1]),
        ];
        let as_ruled = [
            HybridAction::new(1, [0.9, 0.7]),
            HybridAction::new(0, [0.9, 0.1]),
        ];
        for step in 1..=4 {
            let a = ruled.step(&chosen).unwrap();
            let b = plain.step(&as_ruled).unwrap();
            assert_eq!(a.rewards, b.rewards);
            assert_eq!(ruled.env().agents(), plain.env().agents());
            assert_eq!(ruled.last_commands(), plain.last_commands());
            // Two agents, one call each per decision, whatever the repeat.
            assert_eq!(calls.load(Ordering::Relaxed), 2 * step);
        }
        // An index out of the spec is refused before the rule sees it.
        let bad = [
            HybridAction::new(0, [0.5, 0.5]),
            HybridAction::new(7, [0.5, 0.5]),
        ];
        assert!(ruled.step(&bad).is_err());
        assert_eq!(calls.load(Ordering::Relaxed), 8);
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

    /// Plans its positions at constant velocity over 3 steps; applies `accel` (so with a
    /// non-zero one it does not follow its plan); records the neighbour plans it was shown.
    #[derive(Debug, Default)]
    struct PlanSpy {
        accel: Vec2,
        planned: Vec<Vec2>,
        seen: Vec<Vec<Vec<Vec2>>>,
    }

    impl LowLevelController for PlanSpy {
        fn control(&mut self, scene: &Scene, _command: &Command) -> crate::ControlOutcome {
            self.seen.push(
                scene
                    .neighbours
                    .iter()
                    .map(|nb| nb.planned_positions.clone())
                    .collect(),
            );
            let a = scene.agent;
            self.planned = (0..=3)
                .map(|k| a.position + a.velocity * (k as f64 * scene.dt))
                .collect();
            crate::ControlOutcome {
                acceleration: self.accel,
                fell_back: false,
            }
        }
        fn reset(&mut self) {
            self.planned.clear();
        }
        fn planned_positions(&self) -> &[Vec2] {
            &self.planned
        }
    }

    fn spy_env(share: bool, accel: Vec2) -> Hierarchical<Waypoints, AccelerationBox, PlanSpy> {
        let mut env = Hierarchical::new(Waypoints::new(2), AccelerationBox, |_| PlanSpy {
            accel,
            ..PlanSpy::default()
        })
        .with_shared_plans(share);
        env.reset(5);
        env
    }

    fn coast(env: &mut Hierarchical<Waypoints, AccelerationBox, PlanSpy>) {
        // AccelerationBox maps 0.5 to zero; the spy ignores the command anyway.
        let actions = [
            HybridAction::new(0, [0.5, 0.5]),
            HybridAction::new(0, [0.5, 0.5]),
        ];
        env.step(&actions).unwrap();
    }

    #[test]
    fn shared_plans_reach_the_neighbours_shifted_by_one_step() {
        let mut env = spy_env(true, Vec2::zeros());
        assert!(env.shares_plans());
        // Give the agents some speed first, so that a shifted plan differs from an unshifted one.
        env.env_mut().agents[0].velocity = Vec2::new(0.3, -0.1);
        env.env_mut().agents[1].velocity = Vec2::new(-0.2, 0.2);
        coast(&mut env);
        let plan_of_1 = env.controllers()[1].planned.clone();
        let position_of_1 = env.env().agents[1].position;
        coast(&mut env);
        let seen = &env.controllers()[0].seen;
        // The first step has no plans to share yet.
        assert!(seen[0][0].is_empty());
        // The second: agent 1's plan of the first step, from k = 1 on, extended at constant
        // velocity, starting where agent 1 now is.
        let shown = &seen[1][0];
        assert_eq!(shown.len(), 4);
        assert_eq!(shown[..3], plan_of_1[1..]);
        let extended = plan_of_1[3] + (plan_of_1[3] - plan_of_1[2]);
        assert!((shown[3] - extended).norm() < 1e-12);
        assert!((shown[0] - position_of_1).norm() < 1e-9);
        // A reset forgets them.
        env.reset(6);
        coast(&mut env);
        assert!(env.controllers()[0].seen.last().unwrap()[0].is_empty());
    }

    #[test]
    fn plans_are_not_shared_unless_asked_or_when_not_followed() {
        let mut env = spy_env(false, Vec2::zeros());
        coast(&mut env);
        coast(&mut env);
        assert!(env.controllers()[0].seen[1][0].is_empty());
        // Accelerating off its constant-velocity plan, an agent's plan does not start where it is.
        let mut env = spy_env(true, Vec2::new(0.1, 0.0));
        coast(&mut env);
        coast(&mut env);
        assert!(env.controllers()[0].seen[1][0].is_empty());
    }
}
