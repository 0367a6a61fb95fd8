//! Goal pads and a moving obstacle: the third tutorial domain
//! (`docs/tutorials/moving_obstacle.md`), built on the public API of `hrl-core` and `hrl-mpc`
//! alone.
//!
//! `n_robots` planar double integrators must occupy `n_pads` goal pads at the same time (a pad
//! is occupied while a robot's centre is within `pad_radius` of it) in a disk world, while one
//! disk obstacle circles the world's centre at a constant speed. The obstacle is a *moving*
//! [`Obstacle`]: the environment hands each robot's controller its predicted centre for the
//! next steps ([`Obstacle::planned_positions`]), and the tracking MPC keeps clear of where it
//! *will be*, in the obstacle class (`r_obs`, `W_obs`). A policy picks, for each robot, a pad
//! and a point in a disk around it ([`DiskRoi`]).
//!
//! The reward is the paper's time cost per step, plus (by default) a potential-based shaping
//! term ([`RewardShaping`]): the change, from one step to the next, of minus the pads' mean
//! distance to their nearest robot. A potential difference leaves the task's best policy as it
//! was (Ng, Harada and Russell, 1999) but tells a learner from its first steps which way is
//! better, where the time cost alone says only "finish sooner".

use hrl_core::{
    ActionSpec, AgentState, CollisionWith, Command, ControlLimits, CoreError, DiskRoi, Environment,
    Episodic, Event, Hierarchical, HybridAction, Obstacle, Policy, RoiTargets, Scene, StepOutcome,
    Vec2, WorldDisk, kinematics,
};
use hrl_mpc::{DoubleIntegratorParams, MpcController, MpcControllerConfig, MpcKind};
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::coverage::CoverageError;
use crate::tutorial_world::{
    RobotWorld, check, robot_states, robot_world, robots_view, sample, world_disk, write_f32,
};

/// How the per-step reward is shaped beyond the time cost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RewardShaping {
    /// The time cost alone (`step_reward` per step) and the collision costs.
    None,
    /// Plus `weight · (Φ(s′) − Φ(s))`, with `Φ = −(mean over pads of the distance to the
    /// nearest robot) / world_radius`: potential-based, so it moves no optimal policy.
    PadDistance {
        /// The shaping term's weight.
        weight: f64,
    },
}

/// Everything that defines a pads task. The defaults: three robots, three pads, a 12 m world,
/// an obstacle of radius 1.5 m circling at 6 m from the centre at 0.8 m/s, 200 steps of 1 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PadsConfig {
    /// Number of robots (learned agents), 1 to 8 (the scripted policy searches every assignment).
    pub n_robots: usize,
    /// Number of goal pads, at least 1 and at most `n_robots` (each robot occupies one).
    pub n_pads: usize,
    /// Radius of the circular world, centred at the origin \[m\].
    pub world_radius: f64,
    /// A pad is occupied while a robot's centre is this close \[m\].
    pub pad_radius: f64,
    /// Radius of the obstacle's body \[m\].
    pub obstacle_radius: f64,
    /// Radius of the circle the obstacle's centre moves on, about the world's centre \[m\].
    pub orbit_radius: f64,
    /// The obstacle's speed along its circle \[m/s\] (its direction is drawn per episode).
    pub obstacle_speed: f64,
    /// Radius of a robot's body \[m\]: robots closer than twice this collide; a robot closer
    /// than this to the obstacle's surface collides and is pushed out.
    pub body_radius: f64,
    /// Time step \[s\].
    pub dt: f64,
    /// Acceleration bound `‖u‖ ≤ u_max` \[m/s²\].
    pub max_acceleration: f64,
    /// Speed bound `‖v‖ ≤ v_max` \[m/s\].
    pub max_speed: f64,
    /// Episode length limit (truncation) \[steps\].
    pub max_steps: usize,
    /// Shared reward per step (the time cost).
    pub step_reward: f64,
    /// Reward of a robot per collision it has (another robot, the obstacle, the wall).
    pub collision_reward: f64,
    /// The shaping of the shared reward.
    pub shaping: RewardShaping,
    /// The MPC's robot–robot keep-out distance `d_safe` \[m\] (also the robots' spawn spacing).
    pub separation: f64,
    /// The MPC's robot–obstacle keep-out distance `r_obs`, to the obstacle's centre \[m\]. Pads
    /// lie at least this far (plus `pad_radius`) from the obstacle's circle, so a robot on a
    /// pad is never in its way.
    pub obstacle_clearance: f64,
    /// Steps of the obstacle's motion predicted for the controllers (at least the MPC's
    /// horizon, 5).
    pub prediction_steps: usize,
    /// Whether the controllers get the obstacle's predicted motion (a moving [`Obstacle`]);
    /// `false` hands them a static disk where it is now, as a controller without predictions
    /// would see it (the comparison of the tutorial).
    pub predict_obstacle: bool,
}

impl Default for PadsConfig {
    fn default() -> Self {
        Self {
            n_robots: 3,
            n_pads: 3,
            world_radius: 12.0,
            pad_radius: 1.0,
            obstacle_radius: 1.5,
            orbit_radius: 6.0,
            obstacle_speed: 0.8,
            body_radius: 0.5,
            dt: 1.0,
            max_acceleration: hrl_mpc::presets::PREDATOR_BOUNDS.0,
            max_speed: hrl_mpc::presets::PREDATOR_BOUNDS.1,
            max_steps: 200,
            step_reward: -0.1,
            collision_reward: -1.0,
            shaping: RewardShaping::PadDistance { weight: 10.0 },
            separation: 2.0,
            obstacle_clearance: 2.5,
            prediction_steps: 6,
            predict_obstacle: true,
        }
    }
}

impl PadsConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// The first invalid field, named, with what was expected.
    pub fn validate(&self) -> Result<(), CoreError> {
        let n = |v: usize| v as f64;
        check(
            "n_robots",
            n(self.n_robots),
            (1..=8).contains(&self.n_robots),
            "an integer in 1..=8",
        )?;
        check(
            "n_pads",
            n(self.n_pads),
            (1..=self.n_robots).contains(&self.n_pads),
            "an integer in 1..=n_robots",
        )?;
        check(
            "max_steps",
            n(self.max_steps),
            self.max_steps >= 1,
            "an integer ≥ 1",
        )?;
        check(
            "prediction_steps",
            n(self.prediction_steps),
            (5..=100).contains(&self.prediction_steps),
            "an integer in 5..=100 (at least the MPC's horizon)",
        )?;
        self.robot_world()
            .validate(&[("pad_radius", self.pad_radius)], &[])?;
        if let RewardShaping::PadDistance { weight } = self.shaping {
            check(
                "shaping.weight",
                weight,
                weight >= 0.0,
                "a finite number ≥ 0",
            )?;
        }
        check(
            "obstacle_speed",
            self.obstacle_speed,
            (0.0..self.max_speed).contains(&self.obstacle_speed),
            "a finite number in [0, max_speed) (robots must be able to get out of its way)",
        )?;
        check(
            "orbit_radius",
            self.orbit_radius,
            self.orbit_radius >= 0.0
                && self.orbit_radius + self.obstacle_radius + 2.0 * self.body_radius
                    < self.world_radius,
            "a finite number ≥ 0 that keeps the obstacle clear of the wall by a robot's width",
        )?;
        check(
            "world_radius",
            self.world_radius,
            self.pad_band().is_some(),
            "room for pads clear of the obstacle's circle: world_radius > orbit_radius + \
             obstacle_clearance + 2 · pad_radius, or orbit_radius > obstacle_clearance + 2 · pad_radius",
        )?;
        Ok(())
    }

    /// The radii `[inner, outer]` of the ring outside the obstacle's circle where pads are
    /// drawn, or of the disk inside it when there is no room outside (`None`: no room at all).
    fn pad_band(&self) -> Option<(f64, f64)> {
        let margin = self.obstacle_clearance + self.pad_radius;
        let outer = self.world_radius - self.pad_radius - self.body_radius;
        let outside = (self.orbit_radius + margin, outer);
        let inside = (0.0, self.orbit_radius - margin);
        [outside, inside].into_iter().find(|(lo, hi)| hi > lo)
    }

    /// The tracking MPC's parameters for this task (the paper's weights, this task's limits,
    /// world and keep-out distances).
    pub fn mpc_params(&self) -> DoubleIntegratorParams {
        self.robot_world().mpc_params()
    }

    /// The fields every robot-world tutorial task shares.
    fn robot_world(&self) -> RobotWorld {
        robot_world!(self)
    }

    /// Length of one robot's observation: own position and velocity (4); per other robot its
    /// relative position and velocity (4); per pad its relative position and whether it is
    /// occupied (3); the obstacle's relative position and velocity (4); the elapsed fraction of
    /// the episode (1). Positions are divided by the world's diameter (relative) or radius
    /// (own), velocities by `max_speed`.
    pub fn observation_len(&self) -> usize {
        4 + 4 * (self.n_robots - 1) + 3 * self.n_pads + 4 + 1
    }
}

/// The pads world (see the module docs). Build with [`Pads::new`], then
/// [`reset`](hrl_core::Episodic::reset) before stepping.
#[derive(Debug, Clone)]
pub struct Pads {
    config: PadsConfig,
    robots: Vec<AgentState>,
    pads: Vec<Vec2>,
    occupied: Vec<bool>,
    /// The obstacle's angle on its circle now \[rad\], and its angular velocity \[rad/s\].
    angle: f64,
    angular_velocity: f64,
    /// The obstacle with its prediction (rewritten in place each step), and the same as a
    /// static disk where it is now (for `predict_obstacle = false`).
    obstacle: [Obstacle; 1],
    still_obstacle: [Obstacle; 1],
    t: usize,
}

impl Pads {
    /// A pads world with `config`.
    ///
    /// # Errors
    /// An invalid configuration (see [`PadsConfig::validate`]).
    pub fn new(config: PadsConfig) -> Result<Self, CoreError> {
        config.validate()?;
        let obstacle =
            Obstacle::moving_disk(Vec2::zeros(), config.obstacle_radius, std::iter::empty());
        let mut env = Self {
            robots: vec![AgentState::default(); config.n_robots],
            pads: vec![Vec2::zeros(); config.n_pads],
            occupied: vec![false; config.n_pads],
            angle: 0.0,
            angular_velocity: 0.0,
            still_obstacle: [Obstacle::disk(Vec2::zeros(), config.obstacle_radius)],
            obstacle: [obstacle],
            t: 0,
            config,
        };
        env.place_obstacle();
        Ok(env)
    }

    /// The configuration.
    pub fn config(&self) -> &PadsConfig {
        &self.config
    }

    /// The robots' states.
    pub fn robots(&self) -> &[AgentState] {
        &self.robots
    }

    /// The pads.
    pub fn pads(&self) -> &[Vec2] {
        &self.pads
    }

    /// Which pads are occupied now.
    pub fn occupied(&self) -> &[bool] {
        &self.occupied
    }

    /// The obstacle, with its predicted motion.
    pub fn obstacle(&self) -> &Obstacle {
        &self.obstacle[0]
    }

    /// The obstacle's centre at time `t` \[steps\] from now.
    fn obstacle_center_in(&self, steps: f64) -> Vec2 {
        let a = self.angle + self.angular_velocity * self.config.dt * steps;
        self.config.orbit_radius * Vec2::new(a.cos(), a.sin())
    }

    /// The obstacle's velocity now.
    fn obstacle_velocity(&self) -> Vec2 {
        let w = self.angular_velocity * self.config.orbit_radius;
        w * Vec2::new(-self.angle.sin(), self.angle.cos())
    }

    /// Moves the obstacle's pose to its angle and rewrites its prediction in place.
    fn place_obstacle(&mut self) {
        let now = self.obstacle_center_in(0.0);
        let pose = hrl_core::parry::math::Pose::from_translation(hrl_core::to_parry(now));
        let (angle, step) = (self.angle, self.angular_velocity * self.config.dt);
        let (orbit, n) = (self.config.orbit_radius, self.config.prediction_steps);
        let obstacle = &mut self.obstacle[0];
        obstacle.pose = pose;
        obstacle.planned_positions.clear();
        // As `obstacle_center_in(k)`, written into the reused vector.
        obstacle.planned_positions.extend((0..=n).map(|k| {
            let a = angle + step * k as f64;
            orbit * Vec2::new(a.cos(), a.sin())
        }));
        self.still_obstacle[0].pose = pose;
    }

    fn limits(&self) -> ControlLimits {
        ControlLimits {
            max_acceleration: self.config.max_acceleration,
            max_speed: self.config.max_speed,
        }
    }

    /// The potential of the shaping term: minus the pads' mean distance to their nearest robot,
    /// in world radii.
    fn potential(&self) -> f64 {
        let total: f64 = self
            .pads
            .iter()
            .map(|pad| {
                self.robots
                    .iter()
                    .map(|r| (r.position - pad).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .sum();
        -total / (self.pads.len() as f64 * self.config.world_radius)
    }

    fn update_occupied(&mut self) {
        let radius = self.config.pad_radius;
        for (flag, pad) in self.occupied.iter_mut().zip(&self.pads) {
            *flag = self
                .robots
                .iter()
                .any(|r| (r.position - pad).norm() <= radius);
        }
    }
}

impl Episodic for Pads {
    fn n_agents(&self) -> usize {
        self.config.n_robots
    }

    fn observation_len(&self) -> usize {
        self.config.observation_len()
    }

    fn global_state_len(&self) -> usize {
        let c = &self.config;
        4 * c.n_robots + 3 * c.n_pads + 4 + 1
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = self.config.clone();
        self.angle = std::f64::consts::TAU * rng.random::<f64>();
        let direction = if rng.random::<bool>() { 1.0 } else { -1.0 };
        self.angular_velocity = if c.orbit_radius > 0.0 {
            direction * c.obstacle_speed / c.orbit_radius
        } else {
            0.0
        };
        let (inner, outer) = c.pad_band().unwrap_or((0.0, c.world_radius));
        self.pads.clear();
        for _ in 0..c.n_pads {
            let p = sample(&mut rng, outer, |p| {
                p.norm() >= inner
                    && self
                        .pads
                        .iter()
                        .all(|q| (p - q).norm() >= 2.0 * c.pad_radius + c.separation)
            });
            self.pads.push(p);
        }
        let start = self.obstacle_center_in(0.0);
        // With the pads outside the obstacle's circle the robots start inside it, so every
        // robot has to cross the obstacle's path.
        let inside = c.orbit_radius - c.obstacle_clearance - c.body_radius;
        let spawn = if inner > c.orbit_radius && inside > c.separation {
            inside
        } else {
            c.world_radius - 2.0 * c.body_radius
        };
        self.robots.clear();
        for _ in 0..c.n_robots {
            let p = sample(&mut rng, spawn, |p| {
                (p - start).norm() >= c.obstacle_clearance + 1.0
                    && self
                        .robots
                        .iter()
                        .all(|a| (p - a.position).norm() >= c.separation + 1.0)
                    && self.pads.iter().all(|q| (p - q).norm() > c.pad_radius)
            });
            self.robots.push(AgentState::new(p, Vec2::zeros()));
        }
        self.t = 0;
        self.place_obstacle();
        self.update_occupied();
    }

    fn observe(&self, agent_idx: usize, out: &mut [f32]) {
        let c = &self.config;
        let (r, two_r, v_max) = (c.world_radius, 2.0 * c.world_radius, c.max_speed);
        let me = self.robots[agent_idx];
        let mut values = Vec::with_capacity(out.len());
        robots_view(&self.robots, agent_idx, r, v_max, &mut values);
        for (pad, occupied) in self.pads.iter().zip(&self.occupied) {
            let d = (pad - me.position) / two_r;
            values.extend([d.x, d.y, f64::from(u8::from(*occupied))]);
        }
        let d = (self.obstacle_center_in(0.0) - me.position) / two_r;
        let v = self.obstacle_velocity() / v_max;
        values.extend([d.x, d.y, v.x, v.y]);
        values.push(self.t as f64 / c.max_steps as f64);
        write_f32(out, values);
    }

    fn global_state(&self, out: &mut [f32]) {
        let c = &self.config;
        let (r, v_max) = (c.world_radius, c.max_speed);
        let (q, v) = (self.obstacle_center_in(0.0), self.obstacle_velocity());
        let values = robot_states(&self.robots, r, v_max)
            .chain(self.pads.iter().flat_map(|p| [p.x / r, p.y / r]))
            .chain(self.occupied.iter().map(|o| f64::from(u8::from(*o))))
            .chain([q.x / r, q.y / r, v.x / v_max, v.y / v_max])
            .chain([self.t as f64 / c.max_steps as f64]);
        write_f32(out, values);
    }

    fn task_completed(&self) -> Option<bool> {
        Some(self.occupied.iter().all(|o| *o))
    }
}

impl Environment for Pads {
    fn scene(&self, agent_idx: usize, scene: &mut Scene) {
        let world = world_disk(self.config.world_radius);
        kinematics::fill_scene(
            scene,
            agent_idx,
            &self.robots,
            self.limits(),
            self.config.dt,
            if self.config.predict_obstacle {
                &self.obstacle
            } else {
                &self.still_obstacle
            },
            Some(world),
        );
    }

    fn references(&self, _agent_idx: usize, out: &mut Vec<Vec2>) {
        out.clear();
        out.extend_from_slice(&self.pads);
    }

    fn n_references(&self) -> usize {
        self.config.n_pads
    }

    fn control_limits(&self, _agent_idx: usize) -> ControlLimits {
        self.limits()
    }

    fn step(&mut self, controls: &[Vec2], _commands: &[Command]) -> StepOutcome {
        let c = self.config.clone();
        let before = self.potential();
        // The obstacle moves first: robots then resolve contacts with where it is now.
        self.angle += self.angular_velocity * c.dt;
        self.place_obstacle();
        let center = self.obstacle_center_in(0.0);
        let world = WorldDisk {
            center: Vec2::zeros(),
            radius: c.world_radius,
        };
        let mut events = Vec::new();
        let (contact, limits) = (c.obstacle_radius + c.body_radius, self.limits());
        for (idx, robot) in self.robots.iter_mut().enumerate() {
            let u = controls.get(idx).copied().unwrap_or_else(Vec2::zeros);
            *robot = kinematics::double_integrator_step(*robot, u, limits, c.dt);
            let contacts = kinematics::resolve_contacts(robot, Some(&world), [(center, contact)]);
            if contacts.wall {
                events.push(Event::Collision {
                    agent_idx: idx,
                    with: CollisionWith::Boundary,
                });
            }
            if contacts.obstacle.is_some() {
                events.push(Event::Collision {
                    agent_idx: idx,
                    with: CollisionWith::Obstacle(0),
                });
            }
        }
        for i in 0..c.n_robots {
            for j in i + 1..c.n_robots {
                if (self.robots[i].position - self.robots[j].position).norm() < 2.0 * c.body_radius
                {
                    for (a, b) in [(i, j), (j, i)] {
                        events.push(Event::Collision {
                            agent_idx: a,
                            with: CollisionWith::Agent(b),
                        });
                    }
                }
            }
        }
        self.update_occupied();
        self.t += 1;
        let shaping = match c.shaping {
            RewardShaping::None => 0.0,
            RewardShaping::PadDistance { weight } => weight * (self.potential() - before),
        };
        let shared = c.step_reward + shaping;
        let rewards = (0..c.n_robots)
            .map(|i| {
                let hits = events
                    .iter()
                    .filter(|e| matches!(e, Event::Collision { agent_idx, .. } if *agent_idx == i))
                    .count();
                shared + c.collision_reward * hits as f64
            })
            .collect();
        let terminated = self.occupied.iter().all(|o| *o);
        StepOutcome {
            rewards,
            terminated,
            truncated: !terminated && self.t >= c.max_steps,
            events,
        }
    }
}

/// The pads task as a learner sees it: ROI actions (a pad + a point in a disk around it)
/// tracked by one MPC per robot.
pub type PadsMpcEnv = Hierarchical<Pads, RoiTargets<DiskRoi>, MpcController>;

/// Composes [`Pads`] with a disk ROI of `roi_radius` and one tracking MPC per robot
/// ([`PadsConfig::mpc_params`]; keep-outs for every other robot, and for the obstacle in the
/// obstacle class along its predicted motion).
///
/// # Errors
/// An invalid configuration, ROI radius or MPC parameters.
pub fn hierarchical(config: PadsConfig, roi_radius: f64) -> Result<PadsMpcEnv, CoverageError> {
    let roi = DiskRoi::new(roi_radius)?;
    let env = Pads::new(config)?;
    let c = env.config();
    let params = c.mpc_params();
    let n_others = c.n_robots - 1;
    Ok(Hierarchical::try_new(env, RoiTargets(roi), |_| {
        MpcController::new(
            MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(n_others, 1),
        )
    })?)
}

/// A scripted ROI policy: the robots split the pads among themselves by the assignment of least
/// total distance (every robot computes the same one from its own observation), and each aims
/// at its pad's centre (`r′ = 0`); a robot without a pad (more robots than pads) aims at the
/// edge of the first pad's ROI (`r′ = θ′ = 1`), out of the way of the robot on that pad. The
/// MPC keeps it clear of the obstacle on the way.
#[derive(Debug, Clone)]
pub struct PadAssignment {
    n_robots: usize,
    n_pads: usize,
    world_radius: f64,
}

impl PadAssignment {
    /// The policy for environments with `config`'s layout of observations.
    pub fn new(config: &PadsConfig) -> Self {
        Self {
            n_robots: config.n_robots,
            n_pads: config.n_pads,
            world_radius: config.world_radius,
        }
    }
}

/// The assignment of robots to pads (`pad_of[robot]`) of least total distance, by search over
/// the permutations (`n_pads ≤ n_robots ≤ 8` here), ties to the first found.
fn least_total_assignment(robots: &[Vec2], pads: &[Vec2]) -> Vec<Option<usize>> {
    fn search(
        robots: &[Vec2],
        pads: &[Vec2],
        pad: usize,
        used: &mut Vec<bool>,
        cost: f64,
        current: &mut Vec<Option<usize>>,
        best: &mut (f64, Vec<Option<usize>>),
    ) {
        if cost >= best.0 {
            return;
        }
        if pad == pads.len() {
            *best = (cost, current.clone());
            return;
        }
        for r in 0..robots.len() {
            if !used[r] {
                used[r] = true;
                current[r] = Some(pad);
                let d = (robots[r] - pads[pad]).norm();
                search(robots, pads, pad + 1, used, cost + d, current, best);
                current[r] = None;
                used[r] = false;
            }
        }
    }
    let mut best = (f64::INFINITY, vec![None; robots.len()]);
    let mut current = vec![None; robots.len()];
    search(
        robots,
        pads,
        0,
        &mut vec![false; robots.len()],
        0.0,
        &mut current,
        &mut best,
    );
    best.1
}

impl Policy for PadAssignment {
    fn act(
        &mut self,
        agent_idx: usize,
        observation: &[f32],
        spec: &ActionSpec,
        _rng: &mut dyn RngCore,
    ) -> HybridAction {
        let (r, two_r) = (self.world_radius, 2.0 * self.world_radius);
        let at = |i: usize| f64::from(observation.get(i).copied().unwrap_or(0.0));
        let me = r * Vec2::new(at(0), at(1));
        // Robots in index order (the observation lists the others in index order, without me).
        let mut robots: Vec<Vec2> = (0..self.n_robots - 1)
            .map(|j| me + two_r * Vec2::new(at(4 + 4 * j), at(5 + 4 * j)))
            .collect();
        robots.insert(agent_idx.min(robots.len()), me);
        let first_pad = 4 + 4 * (self.n_robots - 1);
        let pads: Vec<Vec2> = (0..self.n_pads)
            .map(|k| me + two_r * Vec2::new(at(first_pad + 3 * k), at(first_pad + 3 * k + 1)))
            .collect();
        let assignment = least_total_assignment(&robots, &pads);
        let choices = spec.n_choices.unwrap_or(1).max(1);
        match assignment.get(agent_idx).copied().flatten() {
            Some(pad) => HybridAction::new(pad.min(choices - 1), vec![0.0; spec.n_params]),
            // No pad: the edge of the first pad's ROI.
            None => HybridAction::new(0, vec![1.0; spec.n_params]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hrl_core::conformance::check_environment;
    use hrl_core::{EvalSettings, EvalSummary, RandomPolicy};

    #[test]
    fn pads_pass_the_environment_conformance_check() {
        check_environment(|| Pads::new(PadsConfig::default()).unwrap(), 30).unwrap();
    }

    #[test]
    fn bad_settings_name_the_field() {
        let bad = PadsConfig {
            obstacle_speed: 5.0,
            ..PadsConfig::default()
        };
        let err = Pads::new(bad).unwrap_err().to_string();
        assert!(err.contains("obstacle_speed"), "{err}");
        let bad = PadsConfig {
            n_pads: 4,
            ..PadsConfig::default()
        };
        assert!(Pads::new(bad).unwrap_err().to_string().contains("n_pads"));
        let toml = "shaping = { kind = \"pad_distance\", weight = -1.0 }";
        let bad: PadsConfig = toml::from_str(toml).unwrap();
        assert!(
            Pads::new(bad)
                .unwrap_err()
                .to_string()
                .contains("shaping.weight")
        );
    }

    #[test]
    fn the_obstacle_circles_along_its_prediction_and_pads_stay_clear_of_it() {
        let mut env = Pads::new(PadsConfig::default()).unwrap();
        env.reset(7);
        let c = env.config().clone();
        let predicted = env.obstacle().planned_positions.clone();
        assert_eq!(predicted.len(), c.prediction_steps + 1);
        for pad in env.pads() {
            let off_orbit = (pad.norm() - c.orbit_radius).abs();
            assert!(
                off_orbit >= c.obstacle_clearance + c.pad_radius - 1e-9,
                "{pad}"
            );
        }
        let still = vec![Vec2::zeros(); c.n_robots];
        let commands = vec![Command::Acceleration(Vec2::zeros()); c.n_robots];
        for (k, expected) in predicted.iter().enumerate().skip(1).take(3) {
            env.step(&still, &commands);
            let now = env.obstacle().center();
            assert!(
                (now - expected).norm() < 1e-9,
                "step {k}: {now} vs {expected}"
            );
            assert!((now.norm() - c.orbit_radius).abs() < 1e-9);
        }
    }

    #[test]
    fn the_shaping_term_is_a_potential_difference() {
        let config = PadsConfig {
            shaping: RewardShaping::PadDistance { weight: 2.0 },
            ..PadsConfig::default()
        };
        let mut env = Pads::new(config.clone()).unwrap();
        env.reset(3);
        let before = env.potential();
        let push = vec![Vec2::new(0.3, -0.2); config.n_robots];
        let commands = vec![Command::Acceleration(Vec2::zeros()); config.n_robots];
        let out = env.step(&push, &commands);
        // No collision on this seed's first step, so the reward is the time cost and the shaping.
        assert!(out.events.is_empty(), "{:?}", out.events);
        let expected = config.step_reward + 2.0 * (env.potential() - before);
        assert!(
            expected != config.step_reward,
            "the step should move the potential"
        );
        for reward in &out.rewards {
            assert!((reward - expected).abs() < 1e-12, "{reward} vs {expected}");
        }
    }

    /// The scripted policy occupies every pad and (through the MPC's obstacle keep-out along
    /// the predicted motion) touches the moving obstacle rarely; random targets do far worse.
    #[test]
    fn the_scripted_assignment_beats_random_and_avoids_the_moving_obstacle() {
        let config = PadsConfig::default();
        let run = |scripted: bool| {
            let settings = EvalSettings::new(12, 0);
            let make_env = || hierarchical(config.clone(), 2.0);
            let records = if scripted {
                hrl_core::evaluate(
                    make_env,
                    || PadAssignment::new(&config),
                    &settings,
                    |_, r| r,
                )
            } else {
                hrl_core::evaluate(make_env, || RandomPolicy, &settings, |_, r| r)
            };
            EvalSummary::of(&records.unwrap())
        };
        let (scripted, random) = (run(true), run(false));
        assert_eq!(scripted.success_rate, Some(1.0), "{scripted:?}");
        assert!(
            scripted.obstacle_collisions_per_episode * 12.0 <= 1.0,
            "{scripted:?}"
        );
        assert!(random.success_rate.unwrap_or(0.0) < 0.5, "{random:?}");
    }
}
