//! A second domain, built on `hrl-core` and `hrl-mpc` alone: multi-robot waypoint coverage.
//!
//! `N` robots (planar double integrators) must visit `M` waypoints in a disk world with disk
//! obstacles; a waypoint counts as visited once any robot comes within
//! [`visit_radius`](CoverageConfig::visit_radius) of it. [`Coverage`] is the
//! [`Environment`]: its references are the *unvisited* waypoints, so an ROI action picks a
//! waypoint and a point around it. [`hierarchical`] composes it with the paper's disk ROI and
//! one tracking MPC per robot; [`NearestWaypoint`] is a scripted policy for it, and
//! [`run_episode`] / [`CoverageMetrics`] measure coverage time and success rate.
//! `docs/tutorials/new_domain.md` walks through this file.

use std::fmt;

use hrl_core::{
    ActionSpec, AgentState, CollisionWith, Command, ControlLimits, CoreError, DiskRoi, Environment,
    EpisodeRecord, Episodic, EvalSettings, Event, Hierarchical, HybridAction, Obstacle, Policy,
    RoiTargets, Scene, StepOutcome, Vec2, WorldDisk, kinematics, policy_rng,
};
use hrl_mpc::{DoubleIntegratorParams, MpcController, MpcControllerConfig, MpcError, MpcKind};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::tutorial_world::{
    RobotWorld, check, robot_states, robot_world, robots_view, sample, world_disk, write_f32,
};

/// Everything that defines a coverage task. The defaults give three robots, six waypoints and
/// two obstacles in a 12 m world, 120 steps of 1 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoverageConfig {
    /// Number of robots (learned agents), at least 1.
    pub n_robots: usize,
    /// Number of waypoints to visit, at least 1.
    pub n_waypoints: usize,
    /// Number of disk obstacles.
    pub n_obstacles: usize,
    /// Radius of the circular world, centred at the origin \[m\].
    pub world_radius: f64,
    /// Radius of each obstacle's body \[m\].
    pub obstacle_radius: f64,
    /// Radius of a robot's body \[m\]: robots closer than twice this collide, a robot closer
    /// than this to an obstacle's surface is pushed out and collides.
    pub body_radius: f64,
    /// A waypoint is visited when a robot's centre comes this close \[m\].
    pub visit_radius: f64,
    /// Time step \[s\].
    pub dt: f64,
    /// Acceleration bound `‖u‖ ≤ u_max` \[m/s²\].
    pub max_acceleration: f64,
    /// Speed bound `‖v‖ ≤ v_max` \[m/s\].
    pub max_speed: f64,
    /// Episode length limit (truncation) \[steps\].
    pub max_steps: usize,
    /// Shared reward per step (a time cost).
    pub step_reward: f64,
    /// Shared reward per waypoint visited.
    pub visit_reward: f64,
    /// Reward of a robot per collision it has (another robot, an obstacle, the boundary).
    pub collision_reward: f64,
    /// The MPC's robot–robot keep-out distance `d_safe` \[m\] (also the robots' spawn spacing).
    pub separation: f64,
    /// The MPC's robot–obstacle keep-out distance `r_obs`, to an obstacle's centre \[m\]; robots
    /// spawn and waypoints lie at least this far from obstacle centres, so every waypoint can be
    /// visited without entering the keep-out.
    pub obstacle_clearance: f64,
}

impl Default for CoverageConfig {
    fn default() -> Self {
        Self {
            n_robots: 3,
            n_waypoints: 12,
            n_obstacles: 4,
            world_radius: 20.0,
            obstacle_radius: 1.5,
            body_radius: 0.5,
            visit_radius: 1.0,
            dt: 1.0,
            max_acceleration: hrl_mpc::presets::PREDATOR_BOUNDS.0,
            max_speed: hrl_mpc::presets::PREDATOR_BOUNDS.1,
            max_steps: 150,
            step_reward: -0.1,
            visit_reward: 1.0,
            collision_reward: -1.0,
            separation: 2.0,
            obstacle_clearance: 2.5,
        }
    }
}

impl CoverageConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// The first invalid field, named, with what was expected.
    pub fn validate(&self) -> Result<(), CoreError> {
        let count = |name, n: usize, min: usize, expected| {
            check(name, n as f64, n >= min && n <= 64, expected)
        };
        count("n_robots", self.n_robots, 1, "an integer in 1..=64")?;
        count("n_waypoints", self.n_waypoints, 1, "an integer in 1..=64")?;
        count("n_obstacles", self.n_obstacles, 0, "an integer in 0..=64")?;
        check(
            "max_steps",
            self.max_steps as f64,
            self.max_steps >= 1,
            "an integer ≥ 1",
        )?;
        self.robot_world().validate(
            &[("visit_radius", self.visit_radius)],
            &[("visit_reward", self.visit_reward)],
        )?;
        check(
            "world_radius",
            self.world_radius,
            self.world_radius >= 4.0 * self.obstacle_clearance,
            "a finite number ≥ 4 × obstacle_clearance (room to spawn)",
        )?;
        Ok(())
    }

    /// The tracking MPC's parameters for this task (the paper's weights, this task's limits,
    /// world and keep-out distances).
    pub fn mpc_params(&self) -> DoubleIntegratorParams {
        self.robot_world().mpc_params()
    }

    /// The fields every robot-world tutorial task shares.
    pub(crate) fn robot_world(&self) -> RobotWorld {
        robot_world!(self)
    }

    /// Length of one robot's observation: own position and velocity (4); per other robot its
    /// relative position and velocity (4); per reference slot its relative position and whether
    /// the slot holds its own waypoint (3); per obstacle its relative position (2); the elapsed
    /// fraction of the episode (1).
    pub fn observation_len(&self) -> usize {
        4 + 4 * (self.n_robots - 1) + 3 * self.n_waypoints + 2 * self.n_obstacles + 1
    }
}

/// The coverage world (see the module docs). Build with [`Coverage::new`], then
/// [`reset`](hrl_core::Episodic::reset) before stepping.
#[derive(Debug, Clone)]
pub struct Coverage {
    config: CoverageConfig,
    robots: Vec<AgentState>,
    waypoints: Vec<Vec2>,
    visited: Vec<bool>,
    obstacles: Vec<Obstacle>,
    t: usize,
}

impl Coverage {
    /// A coverage world with `config`.
    ///
    /// # Errors
    /// An invalid configuration (see [`CoverageConfig::validate`]).
    pub fn new(config: CoverageConfig) -> Result<Self, CoreError> {
        config.validate()?;
        Ok(Self {
            robots: vec![AgentState::default(); config.n_robots],
            waypoints: vec![Vec2::zeros(); config.n_waypoints],
            visited: vec![false; config.n_waypoints],
            obstacles: Vec::new(),
            t: 0,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CoverageConfig {
        &self.config
    }

    /// The robots' states.
    pub fn robots(&self) -> &[AgentState] {
        &self.robots
    }

    /// The waypoints, in their fixed order.
    pub fn waypoints(&self) -> &[Vec2] {
        &self.waypoints
    }

    /// Which waypoints have been visited.
    pub fn visited(&self) -> &[bool] {
        &self.visited
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Steps taken this episode.
    pub fn steps(&self) -> usize {
        self.t
    }

    /// Which waypoint reference slot `k` points at: slot `k` is waypoint `k` while that is
    /// unvisited; once it is visited, the slot points at an unvisited waypoint instead (the
    /// unvisited ones taken in turn), so that every choice of an ROI action is still useful.
    pub fn slot_waypoint(&self, k: usize) -> usize {
        if !self.visited[k] {
            return k;
        }
        let unvisited = self.visited.iter().filter(|v| !**v).count();
        if unvisited == 0 {
            return k;
        }
        let visited_before = self.visited[..k].iter().filter(|v| **v).count();
        self.visited
            .iter()
            .enumerate()
            .filter(|(_, v)| !**v)
            .nth(visited_before % unvisited)
            .map_or(k, |(i, _)| i)
    }

    fn limits(&self) -> ControlLimits {
        ControlLimits {
            max_acceleration: self.config.max_acceleration,
            max_speed: self.config.max_speed,
        }
    }

    /// Moves one robot by one step and resolves its contacts with the world's wall, then with
    /// each obstacle (`hrl_core::kinematics`), one collision event per contact.
    fn advance(
        &self,
        state: AgentState,
        u: Vec2,
        idx: usize,
        events: &mut Vec<Event>,
    ) -> AgentState {
        let c = &self.config;
        let mut state = kinematics::double_integrator_step(state, u, self.limits(), c.dt);
        let world = WorldDisk {
            center: Vec2::zeros(),
            radius: c.world_radius,
        };
        if kinematics::keep_inside(&mut state, &world) {
            events.push(Event::Collision {
                agent_idx: idx,
                with: CollisionWith::Boundary,
            });
        }
        let contact = c.obstacle_radius + c.body_radius;
        for (k, obstacle) in self.obstacles.iter().enumerate() {
            if kinematics::push_out_of_disk(&mut state, obstacle.center(), contact) {
                events.push(Event::Collision {
                    agent_idx: idx,
                    with: CollisionWith::Obstacle(k),
                });
            }
        }
        state
    }
}

impl Episodic for Coverage {
    fn n_agents(&self) -> usize {
        self.config.n_robots
    }

    fn observation_len(&self) -> usize {
        self.config.observation_len()
    }

    fn global_state_len(&self) -> usize {
        let c = &self.config;
        4 * c.n_robots + 3 * c.n_waypoints + 2 * c.n_obstacles + 1
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = self.config.clone();
        let r = c.world_radius;
        let mut centers: Vec<Vec2> = Vec::with_capacity(c.n_obstacles);
        for _ in 0..c.n_obstacles {
            let p = sample(&mut rng, 0.6 * r, |p| {
                centers
                    .iter()
                    .all(|q| (p - q).norm() >= 2.0 * c.obstacle_clearance + 1.0)
            });
            centers.push(p);
        }
        let clear_of_obstacles = |p: Vec2| {
            centers
                .iter()
                .all(|q| (p - q).norm() >= c.obstacle_clearance + 0.3)
        };
        self.waypoints.clear();
        for _ in 0..c.n_waypoints {
            let p = sample(&mut rng, 0.85 * r, |p| {
                clear_of_obstacles(p)
                    && self
                        .waypoints
                        .iter()
                        .all(|w| (p - w).norm() >= 2.0 * c.visit_radius + 1.0)
            });
            self.waypoints.push(p);
        }
        self.robots.clear();
        for _ in 0..c.n_robots {
            let p = sample(&mut rng, 0.85 * r, |p| {
                clear_of_obstacles(p)
                    && self
                        .robots
                        .iter()
                        .all(|a| (p - a.position).norm() >= c.separation + 1.0)
                    && self
                        .waypoints
                        .iter()
                        .all(|w| (p - w).norm() > c.visit_radius)
            });
            self.robots.push(AgentState::new(p, Vec2::zeros()));
        }
        self.obstacles = centers
            .into_iter()
            .map(|q| Obstacle::disk(q, c.obstacle_radius))
            .collect();
        self.visited.iter_mut().for_each(|v| *v = false);
        self.t = 0;
    }

    fn observe(&self, agent_idx: usize, out: &mut [f32]) {
        let c = &self.config;
        let (r, two_r, v_max) = (c.world_radius, 2.0 * c.world_radius, c.max_speed);
        let me = self.robots[agent_idx];
        let mut values = Vec::with_capacity(out.len());
        robots_view(&self.robots, agent_idx, r, v_max, &mut values);
        for k in 0..c.n_waypoints {
            let w = self.slot_waypoint(k);
            let d = (self.waypoints[w] - me.position) / two_r;
            values.extend([d.x, d.y, if w == k && !self.visited[k] { 1.0 } else { 0.0 }]);
        }
        for obstacle in &self.obstacles {
            let d = (obstacle.center() - me.position) / two_r;
            values.extend([d.x, d.y]);
        }
        values.push(self.t as f64 / c.max_steps as f64);
        write_f32(out, values);
    }

    fn global_state(&self, out: &mut [f32]) {
        let c = &self.config;
        let (r, v_max) = (c.world_radius, c.max_speed);
        let values = robot_states(&self.robots, r, v_max)
            .chain(self.waypoints.iter().flat_map(|w| [w.x / r, w.y / r]))
            .chain(self.visited.iter().map(|v| f64::from(u8::from(*v))))
            .chain(self.obstacles.iter().flat_map(|o| {
                let q = o.center();
                [q.x / r, q.y / r]
            }))
            .chain([self.t as f64 / c.max_steps as f64]);
        write_f32(out, values);
    }

    fn task_completed(&self) -> Option<bool> {
        Some(self.visited.iter().all(|v| *v))
    }
}

impl Environment for Coverage {
    fn scene(&self, agent_idx: usize, scene: &mut Scene) {
        let world = world_disk(self.config.world_radius);
        kinematics::fill_scene(
            scene,
            agent_idx,
            &self.robots,
            self.limits(),
            self.config.dt,
            &self.obstacles,
            Some(world),
        );
    }

    fn references(&self, _agent_idx: usize, out: &mut Vec<Vec2>) {
        out.clear();
        out.extend((0..self.config.n_waypoints).map(|k| self.waypoints[self.slot_waypoint(k)]));
    }

    fn n_references(&self) -> usize {
        self.config.n_waypoints
    }

    fn control_limits(&self, _agent_idx: usize) -> ControlLimits {
        self.limits()
    }

    fn step(&mut self, controls: &[Vec2], _commands: &[Command]) -> StepOutcome {
        let c = self.config.clone();
        let mut events = Vec::new();
        let mut next = self.robots.clone();
        for (idx, state) in next.iter_mut().enumerate() {
            let u = controls.get(idx).copied().unwrap_or_else(Vec2::zeros);
            *state = self.advance(*state, u, idx, &mut events);
        }
        self.robots = next;
        for i in 0..c.n_robots {
            for j in i + 1..c.n_robots {
                let d = (self.robots[i].position - self.robots[j].position).norm();
                if d < 2.0 * c.body_radius {
                    events.push(Event::Collision {
                        agent_idx: i,
                        with: CollisionWith::Agent(j),
                    });
                    events.push(Event::Collision {
                        agent_idx: j,
                        with: CollisionWith::Agent(i),
                    });
                }
            }
        }
        let mut new_visits = 0;
        for (k, w) in self.waypoints.iter().enumerate() {
            if self.visited[k] {
                continue;
            }
            let nearest = self
                .robots
                .iter()
                .enumerate()
                .map(|(i, a)| (i, (a.position - w).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, d)) = nearest {
                if d <= c.visit_radius {
                    self.visited[k] = true;
                    new_visits += 1;
                    events.push(Event::Capture {
                        agent_idx: i,
                        target_idx: k,
                    });
                }
            }
        }
        self.t += 1;
        let shared = c.step_reward + c.visit_reward * f64::from(new_visits);
        let rewards = (0..c.n_robots)
            .map(|i| {
                let hits = events
                    .iter()
                    .filter(|e| matches!(e, Event::Collision { agent_idx, .. } if *agent_idx == i))
                    .count();
                shared + c.collision_reward * hits as f64
            })
            .collect();
        let terminated = self.visited.iter().all(|v| *v);
        StepOutcome {
            rewards,
            terminated,
            truncated: !terminated && self.t >= c.max_steps,
            events,
        }
    }
}

/// Errors of building the hierarchical coverage environment.
#[derive(Debug, Clone, PartialEq)]
pub enum CoverageError {
    /// A bad configuration or ROI.
    Core(CoreError),
    /// MPC parameters the solver rejects.
    Mpc(MpcError),
}

impl fmt::Display for CoverageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CoverageError::Core(e) => write!(f, "{e}"),
            CoverageError::Mpc(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CoverageError {}

impl From<CoreError> for CoverageError {
    fn from(e: CoreError) -> Self {
        CoverageError::Core(e)
    }
}

impl From<MpcError> for CoverageError {
    fn from(e: MpcError) -> Self {
        CoverageError::Mpc(e)
    }
}

/// The coverage task as a learner sees it: ROI actions (waypoint slot + a point in a disk
/// around it) tracked by one MPC per robot.
pub type CoverageMpcEnv = Hierarchical<Coverage, RoiTargets<DiskRoi>, MpcController>;

/// Composes [`Coverage`] with a disk ROI of `roi_radius` and one tracking MPC per robot
/// ([`CoverageConfig::mpc_params`], keep-outs for every other robot and every obstacle).
///
/// # Errors
/// An invalid configuration, ROI radius or MPC parameters.
pub fn hierarchical(
    config: CoverageConfig,
    roi_radius: f64,
) -> Result<CoverageMpcEnv, CoverageError> {
    let roi = DiskRoi::new(roi_radius)?;
    let env = Coverage::new(config)?;
    let c = env.config();
    let params = c.mpc_params();
    let (n_others, n_obstacles) = (c.n_robots - 1, c.n_obstacles);
    Ok(Hierarchical::try_new(env, RoiTargets(roi), |_| {
        MpcController::new(
            MpcControllerConfig::new(MpcKind::Tracking, params)
                .with_capacity(n_others, n_obstacles),
        )
    })?)
}

/// A scripted ROI policy: go to the nearest unvisited waypoint that no other robot is nearer
/// to, aiming at the waypoint itself (`r′ = 0`). If every unvisited waypoint is nearer to
/// another robot (at the end of an episode, say), wait at the edge of the ROI of the one where
/// this robot is least far behind, on its own side (`r′ = 1`, `θ′` pointing back at the
/// robot), instead of crowding the robot that will get there first. Everything is read from the
/// observation, as a learned policy would.
#[derive(Debug, Clone)]
pub struct NearestWaypoint {
    n_robots: usize,
    n_waypoints: usize,
    world_radius: f64,
}

impl NearestWaypoint {
    /// The policy for environments with `config`'s layout of observations.
    pub fn new(config: &CoverageConfig) -> Self {
        Self {
            n_robots: config.n_robots,
            n_waypoints: config.n_waypoints,
            world_radius: config.world_radius,
        }
    }
}

impl Policy for NearestWaypoint {
    fn act(
        &mut self,
        _agent_idx: usize,
        observation: &[f32],
        spec: &ActionSpec,
        _rng: &mut dyn RngCore,
    ) -> HybridAction {
        let two_r = 2.0 * self.world_radius;
        let at = |i: usize| f64::from(observation.get(i).copied().unwrap_or(0.0));
        let others: Vec<Vec2> = (0..self.n_robots - 1)
            .map(|j| two_r * Vec2::new(at(4 + 4 * j), at(5 + 4 * j)))
            .collect();
        let slots = 4 + 4 * (self.n_robots - 1);
        let mut mine: Option<(usize, f64)> = None;
        let mut least_behind: Option<(usize, f64, Vec2)> = None;
        for k in 0..self.n_waypoints {
            let base = slots + 3 * k;
            if at(base + 2) < 0.5 {
                continue; // not an unvisited waypoint of its own
            }
            let w = two_r * Vec2::new(at(base), at(base + 1));
            let d_me = w.norm();
            let d_other = others
                .iter()
                .map(|o| (w - o).norm())
                .fold(f64::INFINITY, f64::min);
            if d_me < d_other && mine.is_none_or(|(_, d)| d_me < d) {
                mine = Some((k, d_me));
            }
            let behind = d_me - d_other;
            if least_behind.is_none_or(|(_, b, _)| behind < b) {
                least_behind = Some((k, behind, w));
            }
        }
        let last = spec.n_choices.unwrap_or(1).saturating_sub(1);
        let mut params = vec![0.0; spec.n_params];
        let index = match (mine, least_behind) {
            (Some((k, _)), _) => k,
            (None, Some((k, _, w))) => {
                // The ROI point farthest from the waypoint towards this robot (at `−w`).
                let back = (-w.y).atan2(-w.x).rem_euclid(std::f64::consts::TAU);
                if let [r, theta, ..] = params.as_mut_slice() {
                    *r = 1.0;
                    *theta = back / std::f64::consts::TAU;
                }
                k
            }
            (None, None) => 0,
        };
        HybridAction::new(index.min(last), params)
    }
}

/// What one episode measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoverageSummary {
    /// Steps taken.
    pub steps: usize,
    /// Whether every waypoint was visited.
    pub completed: bool,
    /// Waypoints visited.
    pub visited: usize,
    /// Collision events (robot–robot counted once per pair, obstacles, boundary).
    pub collisions: usize,
    /// Controller fallbacks (braking instead of an MPC plan).
    pub fallbacks: usize,
    /// Return of robot 0.
    pub reward: f64,
}

impl CoverageSummary {
    /// The coverage summary of the episode `record` of `env` (in its final state).
    pub fn from_record(env: &CoverageMpcEnv, record: &EpisodeRecord) -> Self {
        Self {
            steps: record.decisions,
            completed: record.task_completed == Some(true),
            visited: env.env().visited().iter().filter(|v| **v).count(),
            // Each robot of a colliding pair reports the collision: count the pair once.
            collisions: record.agent_collisions / 2
                + record.obstacle_collisions
                + record.boundary_collisions,
            fallbacks: record.controller_fallbacks,
            reward: record.returns.first().copied().unwrap_or(0.0),
        }
    }
}

/// Runs one episode of `env` with `policy` from `seed` (hrl-core's episode loop; the policy's
/// random numbers from [`policy_rng`] of the seed).
///
/// # Errors
/// An action the environment rejects.
pub fn run_episode<P: Policy>(
    env: &mut CoverageMpcEnv,
    policy: &mut P,
    seed: u64,
) -> Result<CoverageSummary, CoreError> {
    let record = hrl_core::run_episode(env, policy, seed, &mut policy_rng(seed), |_, _, _| {})?;
    Ok(CoverageSummary::from_record(env, &record))
}

/// Evaluates `episodes` episodes of the task `config` (disk ROI of `roi_radius`) in parallel
/// ([`hrl_core::evaluate`]), episode `e` from seed `first_seed + e`; the result does not depend
/// on the number of threads.
///
/// # Errors
/// An invalid task, or an action the environment rejects.
pub fn evaluate<P: Policy>(
    config: &CoverageConfig,
    roi_radius: f64,
    make_policy: impl Fn() -> P + Sync,
    episodes: usize,
    first_seed: u64,
) -> Result<Vec<CoverageSummary>, CoverageError> {
    hrl_core::evaluate(
        || hierarchical(config.clone(), roi_radius),
        make_policy,
        &EvalSettings::new(episodes, first_seed),
        |env, record| CoverageSummary::from_record(env, &record),
    )
}

/// Metrics over episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoverageMetrics {
    /// Number of episodes.
    pub episodes: usize,
    /// Fraction of episodes in which every waypoint was visited.
    pub success_rate: f64,
    /// Mean steps to visit every waypoint, over the successful episodes (`None` if none).
    pub mean_coverage_time: Option<f64>,
    /// Mean fraction of waypoints visited.
    pub mean_visited_fraction: f64,
    /// Mean collisions per episode.
    pub collisions_per_episode: f64,
    /// Total controller fallbacks.
    pub fallbacks: usize,
    /// Mean return of robot 0.
    pub mean_reward: f64,
}

impl CoverageMetrics {
    /// Aggregates `episodes` of a task with `n_waypoints` waypoints.
    pub fn from_episodes(episodes: &[CoverageSummary], n_waypoints: usize) -> Self {
        let n = episodes.len().max(1) as f64;
        let successes: Vec<&CoverageSummary> = episodes.iter().filter(|e| e.completed).collect();
        Self {
            episodes: episodes.len(),
            success_rate: successes.len() as f64 / n,
            mean_coverage_time: (!successes.is_empty()).then(|| {
                successes.iter().map(|e| e.steps as f64).sum::<f64>() / successes.len() as f64
            }),
            mean_visited_fraction: episodes
                .iter()
                .map(|e| e.visited as f64 / n_waypoints.max(1) as f64)
                .sum::<f64>()
                / n,
            collisions_per_episode: episodes.iter().map(|e| e.collisions as f64).sum::<f64>() / n,
            fallbacks: episodes.iter().map(|e| e.fallbacks).sum(),
            mean_reward: episodes.iter().map(|e| e.reward).sum::<f64>() / n,
        }
    }

    /// The header of [`markdown_row`](Self::markdown_row)'s table.
    pub fn markdown_header() -> &'static str {
        "| policy | episodes | success rate | mean coverage time [steps] | waypoints visited | collisions / episode | fallbacks | mean return |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    }

    /// One Markdown table row, labelled `name`.
    pub fn markdown_row(&self, name: &str) -> String {
        format!(
            "| {name} | {} | {:.0} % | {} | {:.0} % | {:.2} | {} | {:.2} |",
            self.episodes,
            100.0 * self.success_rate,
            self.mean_coverage_time
                .map_or_else(|| "–".to_string(), |t| format!("{t:.1}")),
            100.0 * self.mean_visited_fraction,
            self.collisions_per_episode,
            self.fallbacks,
            self.mean_reward,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hrl_core::RandomPolicy;

    #[test]
    fn coverage_passes_the_conformance_check() {
        hrl_core::conformance::check_environment(
            || Coverage::new(CoverageConfig::default()).expect("default config is valid"),
            60,
        )
        .unwrap();
        let small = CoverageConfig {
            n_robots: 1,
            n_waypoints: 2,
            n_obstacles: 0,
            ..CoverageConfig::default()
        };
        hrl_core::conformance::check_environment(
            || Coverage::new(small.clone()).expect("valid config"),
            30,
        )
        .unwrap();
    }

    #[test]
    fn bad_configs_are_rejected_with_the_field_named() {
        for (config, field) in [
            (
                CoverageConfig {
                    n_robots: 0,
                    ..Default::default()
                },
                "n_robots",
            ),
            (
                CoverageConfig {
                    n_waypoints: 0,
                    ..Default::default()
                },
                "n_waypoints",
            ),
            (
                CoverageConfig {
                    dt: -1.0,
                    ..Default::default()
                },
                "dt",
            ),
            (
                CoverageConfig {
                    max_speed: f64::NAN,
                    ..Default::default()
                },
                "max_speed",
            ),
            (
                CoverageConfig {
                    obstacle_clearance: 1.0,
                    ..Default::default()
                },
                "obstacle_clearance",
            ),
            (
                CoverageConfig {
                    world_radius: 3.0,
                    ..Default::default()
                },
                "world_radius",
            ),
            (
                CoverageConfig {
                    max_steps: 0,
                    ..Default::default()
                },
                "max_steps",
            ),
        ] {
            let err = Coverage::new(config).unwrap_err().to_string();
            assert!(err.contains(field), "{field}: {err}");
        }
        let err = hierarchical(CoverageConfig::default(), 0.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("ROI radius"), "{err}");
        let err = serde_json::from_str::<CoverageConfig>(r#"{"n_robot": 2}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("n_robot"), "{err}");
    }

    #[test]
    fn reset_spawns_a_valid_world() {
        let mut env = Coverage::new(CoverageConfig::default()).unwrap();
        for seed in 0..20 {
            env.reset(seed);
            let c = env.config().clone();
            for a in env.robots() {
                assert!(a.position.norm() <= c.world_radius);
                for o in env.obstacles() {
                    assert!((a.position - o.center()).norm() >= c.obstacle_clearance);
                }
            }
            for w in env.waypoints() {
                for o in env.obstacles() {
                    assert!(
                        (w - o.center()).norm() >= c.obstacle_clearance,
                        "seed {seed}"
                    );
                }
            }
            assert!(env.visited().iter().all(|v| !v));
        }
    }

    #[test]
    fn references_are_the_unvisited_waypoints() {
        let config = CoverageConfig {
            n_waypoints: 6,
            ..CoverageConfig::default()
        };
        let mut env = Coverage::new(config).unwrap();
        env.reset(3);
        let mut refs = Vec::new();
        env.references(0, &mut refs);
        assert_eq!(refs, env.waypoints());
        env.visited[1] = true;
        env.visited[4] = true;
        env.references(0, &mut refs);
        let unvisited: Vec<Vec2> = [0, 2, 3, 5].iter().map(|k| env.waypoints()[*k]).collect();
        assert_eq!(refs.len(), 6);
        for (k, r) in refs.iter().enumerate() {
            assert!(
                unvisited.contains(r),
                "slot {k} points at a visited waypoint"
            );
            if ![1, 4].contains(&k) {
                assert_eq!(*r, env.waypoints()[k], "slot {k} moved");
            }
        }
        // Slots 1 and 4 point at different unvisited waypoints.
        assert_ne!(refs[1], refs[4]);
        let mut obs = vec![0.0; env.observation_len()];
        env.observe(0, &mut obs);
        let slots = 4 + 4 * 2;
        let flags: Vec<f32> = (0..6).map(|k| obs[slots + 3 * k + 2]).collect();
        assert_eq!(flags, [1.0, 0.0, 1.0, 1.0, 0.0, 1.0]);
    }

    #[test]
    fn a_robot_on_a_waypoint_visits_it_and_is_rewarded() {
        let config = CoverageConfig {
            n_obstacles: 0,
            ..CoverageConfig::default()
        };
        let mut env = Coverage::new(config.clone()).unwrap();
        env.reset(1);
        env.robots[0] = AgentState::new(env.waypoints[2], Vec2::zeros());
        let zeros = vec![Vec2::zeros(); 3];
        let commands = vec![Command::Acceleration(Vec2::zeros()); 3];
        let out = env.step(&zeros, &commands);
        assert!(env.visited()[2]);
        assert_eq!(env.visited().iter().filter(|v| **v).count(), 1);
        assert!(out.events.contains(&Event::Capture {
            agent_idx: 0,
            target_idx: 2
        }));
        assert!((out.rewards[1] - (config.step_reward + config.visit_reward)).abs() < 1e-12);
        // Visiting it again earns nothing.
        let out = env.step(&zeros, &commands);
        assert!((out.rewards[1] - config.step_reward).abs() < 1e-12);
        assert_eq!(env.task_completed(), Some(false));
    }

    #[test]
    fn obstacles_and_the_boundary_push_robots_out() {
        let mut env = Coverage::new(CoverageConfig::default()).unwrap();
        env.reset(2);
        let c = env.config().clone();
        let center = env.obstacles()[0].center();
        env.robots[0] = AgentState::new(
            center + Vec2::new(c.obstacle_radius + 0.6, 0.0),
            Vec2::new(-2.0, 0.0),
        );
        env.robots[1] = AgentState::new(Vec2::new(c.world_radius - 0.1, 0.0), Vec2::new(2.0, 0.0));
        let controls = vec![Vec2::zeros(); 3];
        let out = env.step(&controls, &[]);
        let r0 = env.robots()[0];
        assert!((r0.position - center).norm() >= c.obstacle_radius + c.body_radius - 1e-9);
        assert!(
            r0.velocity.x >= -1e-12,
            "still moving into the obstacle: {:?}",
            r0.velocity
        );
        assert!(env.robots()[1].position.norm() <= c.world_radius + 1e-9);
        assert!(out.events.contains(&Event::Collision {
            agent_idx: 0,
            with: CollisionWith::Obstacle(0)
        }));
        assert!(out.events.contains(&Event::Collision {
            agent_idx: 1,
            with: CollisionWith::Boundary
        }));
        assert!(out.rewards[0] < c.step_reward && out.rewards[1] < c.step_reward);
    }

    #[test]
    fn episodes_are_deterministic_per_seed() {
        let config = CoverageConfig::default();
        let run = |seed| {
            let mut env = hierarchical(config.clone(), 3.0).expect("valid");
            let a = run_episode(&mut env, &mut NearestWaypoint::new(&config), seed).expect("runs");
            let b = run_episode(&mut env, &mut RandomPolicy, seed).expect("runs");
            (a, b)
        };
        assert_eq!(run(4), run(4));
        assert_ne!(run(4), run(5));
    }

    #[test]
    fn the_scripted_policy_covers_faster_than_random() {
        let config = CoverageConfig::default();
        let mut env = hierarchical(config.clone(), 3.0).unwrap();
        let seeds = 0..4;
        let scripted: Vec<CoverageSummary> = seeds
            .clone()
            .map(|s| run_episode(&mut env, &mut NearestWaypoint::new(&config), s).unwrap())
            .collect();
        let random: Vec<CoverageSummary> = seeds
            .map(|s| run_episode(&mut env, &mut RandomPolicy, s).unwrap())
            .collect();
        let s = CoverageMetrics::from_episodes(&scripted, config.n_waypoints);
        let r = CoverageMetrics::from_episodes(&random, config.n_waypoints);
        assert!(s.success_rate >= 0.75, "scripted: {s:?}");
        assert!(
            s.success_rate > r.success_rate,
            "scripted {s:?} vs random {r:?}"
        );
        assert!(s.mean_visited_fraction > r.mean_visited_fraction);
        assert!(s.mean_reward > r.mean_reward);
        // Every scripted episode that succeeded did so well before the time limit.
        let t = s.mean_coverage_time.unwrap();
        assert!(t < 0.8 * config.max_steps as f64, "{t}");
    }
}
