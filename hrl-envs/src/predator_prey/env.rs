//! The predator–prey environment itself.

use hrl_core::{
    AgentState, CollisionWith, Command, ControlLimits, Environment, Episodic, Event, Obstacle,
    Scene, StepOutcome, Vec2, WorldDisk, clamp_norm, kinematics,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::config::PredatorPreyConfig;
use super::observation::ObservationLayout;
use super::prey::{PreyDecision, PreyGrid};
use super::record::{EpisodeRecord, Frame, ObstacleRecord, PredatorFrame, PreyFrame};
use crate::EnvError;

/// The paper's benchmark: learned predators chase heuristic prey in a circular world.
#[derive(Debug, Clone)]
pub struct PredatorPrey {
    config: PredatorPreyConfig,
    predators: Vec<AgentState>,
    prey: Vec<AgentState>,
    caught: Vec<bool>,
    obstacles: Vec<Vec2>,
    obstacle_shapes: Vec<Obstacle>,
    last_commands: Vec<Option<Command>>,
    prey_decisions: Vec<Option<PreyDecision>>,
    /// The prey's candidate grid, of `config`.
    prey_grid: PreyGrid,
    collided: Vec<bool>,
    t: usize,
    over: bool,
    /// How far ahead \[s\] the references extrapolate each prey (0: where it is).
    reference_lead: f64,
    /// Whether a prey's reference is the candidate it is heading for.
    reference_goal: bool,
    /// Whether a last reference, the centroid of the uncaught prey's references, follows the
    /// prey's.
    reference_group: bool,
}

fn random_in_disk(rng: &mut ChaCha8Rng, radius: f64) -> Vec2 {
    let r = radius * rng.random::<f64>().sqrt();
    let a = std::f64::consts::TAU * rng.random::<f64>();
    Vec2::new(r * a.cos(), r * a.sin())
}

/// `(d / scale, cos θ, sin θ)` of a vector; `(0, 0, 0)` for the zero vector.
fn polar(v: Vec2, scale: f64, out: &mut [f32]) {
    let d = v.norm();
    let (c, s) = if d > 1e-12 {
        (v.x / d, v.y / d)
    } else {
        (0.0, 0.0)
    };
    out[0] = (d / scale) as f32;
    out[1] = c as f32;
    out[2] = s as f32;
}

impl PredatorPrey {
    /// A new environment (call [`Episodic::reset`](hrl_core::Episodic::reset) before stepping).
    ///
    /// # Errors
    /// An invalid configuration.
    pub fn new(config: PredatorPreyConfig) -> Result<Self, EnvError> {
        config.validate()?;
        let n_obs = config.obstacle_count();
        let mut env = Self {
            predators: vec![AgentState::default(); config.n_predators],
            prey: vec![AgentState::default(); config.n_prey],
            caught: vec![false; config.n_prey],
            obstacles: vec![Vec2::zeros(); n_obs],
            obstacle_shapes: Vec::with_capacity(n_obs),
            last_commands: vec![None; config.n_predators],
            prey_decisions: vec![None; config.n_prey],
            prey_grid: PreyGrid::new(&config),
            collided: vec![false; config.n_predators],
            t: 0,
            over: true,
            reference_lead: 0.0,
            reference_goal: false,
            reference_group: false,
            config,
        };
        env.reset(0);
        Ok(env)
    }

    /// The largest [`with_reference_lead`](Self::with_reference_lead) \[s\].
    pub const MAX_REFERENCE_LEAD: f64 = 60.0;

    /// With `lead > 0`, the reference points ([`Environment::references`], the centres of the
    /// ROI-guided predators' ROIs) are where each prey will be `lead` seconds from now at its
    /// current velocity (kept inside the world), instead of where it is (`lead = 0`, the
    /// default and the paper). Caught prey stand still, so theirs stay put.
    ///
    /// # Errors
    /// A lead that is not finite or not in `[0, MAX_REFERENCE_LEAD]`.
    pub fn with_reference_lead(mut self, lead: f64) -> Result<Self, EnvError> {
        if !(lead.is_finite() && (0.0..=Self::MAX_REFERENCE_LEAD).contains(&lead)) {
            return Err(EnvError::InvalidConfig(format!(
                "reference_lead = {lead}, expected a number of seconds in [0, {}]",
                Self::MAX_REFERENCE_LEAD
            )));
        }
        self.reference_lead = lead;
        Ok(self)
    }

    /// How far ahead the references look \[s\] ([`with_reference_lead`](Self::with_reference_lead)).
    pub fn reference_lead(&self) -> f64 {
        self.reference_lead
    }

    /// With `goal`, a prey's reference point is the candidate its rule last headed for
    /// ([`PreyDecision::Candidate`], the place it is going), where it has one; a prey that
    /// fled, is caught, or has not decided yet (at the start of an episode) keeps the
    /// reference of [`with_reference_lead`](Self::with_reference_lead). Off by default (the
    /// paper: where the prey is).
    #[must_use]
    pub fn with_reference_goal(mut self, goal: bool) -> Self {
        self.reference_goal = goal;
        self
    }

    /// Whether the references are the prey's goals ([`with_reference_goal`](Self::with_reference_goal)).
    pub fn reference_goal(&self) -> bool {
        self.reference_goal
    }

    /// With `group`, one more reference follows the prey's: the centroid of the references of
    /// the prey not yet caught (of all of them once every prey is caught), so that an
    /// ROI-guided predator can aim at a point relative to the group rather than to one prey
    /// (stand off from it, or go for its middle). [`Environment::n_references`] is then
    /// `n_prey + 1`. Off by default (the paper: the prey only).
    #[must_use]
    pub fn with_reference_group(mut self, group: bool) -> Self {
        self.reference_group = group;
        self
    }

    /// Whether the group's centroid is a reference ([`with_reference_group`](Self::with_reference_group)).
    pub fn reference_group(&self) -> bool {
        self.reference_group
    }

    /// The configuration.
    pub fn config(&self) -> &PredatorPreyConfig {
        &self.config
    }

    /// The predators' states.
    pub fn predators(&self) -> &[AgentState] {
        &self.predators
    }

    /// Where each part of a predator's observation lies.
    pub fn observation_layout(&self) -> ObservationLayout {
        ObservationLayout {
            n_obstacles: self.obstacles.len(),
            ..ObservationLayout::of(&self.config)
        }
    }

    /// The prey's states (caught prey stay where they were caught).
    pub fn prey(&self) -> &[AgentState] {
        &self.prey
    }

    /// Which prey are caught.
    pub fn caught(&self) -> &[bool] {
        &self.caught
    }

    /// The obstacles' centres.
    pub fn obstacles(&self) -> &[Vec2] {
        &self.obstacles
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.t
    }

    /// What each prey decided at the last step (`None` before the first step or once caught).
    pub fn prey_decisions(&self) -> &[Option<PreyDecision>] {
        &self.prey_decisions
    }

    /// The last command given to each predator's controller.
    pub fn last_commands(&self) -> &[Option<Command>] {
        &self.last_commands
    }

    fn limits_predator(&self) -> ControlLimits {
        ControlLimits {
            max_acceleration: self.config.predator_max_acceleration,
            max_speed: self.config.predator_max_speed,
        }
    }

    /// Spawns everything at random with the configured separations (rejection sampling, with
    /// a bounded number of tries per entity, after which the separation is relaxed by 10 %).
    fn spawn(&mut self, rng: &mut ChaCha8Rng) {
        let c = &self.config;
        let mut obstacles: Vec<Vec2> = Vec::new();
        for _ in 0..c.obstacle_count() {
            let mut separation = c.obstacle_separation;
            let mut tries = 0;
            loop {
                let o = random_in_disk(rng, c.obstacle_spawn_radius);
                if obstacles.iter().all(|q| (q - o).norm() >= separation) {
                    obstacles.push(o);
                    break;
                }
                tries += 1;
                if tries % 200 == 0 {
                    separation *= 0.9;
                }
            }
        }
        let mut agents: Vec<Vec2> = Vec::new();
        let n_pred = c.n_predators;
        for i in 0..(c.n_predators + c.n_prey) {
            let mut scale = 1.0;
            let mut tries = 0;
            loop {
                let p = random_in_disk(rng, c.agent_spawn_radius);
                let clear_of_obstacles = obstacles.iter().all(|o| {
                    (p - o).norm() - c.obstacle_radius >= scale * c.agent_obstacle_clearance
                });
                let clear_of_agents = agents.iter().enumerate().all(|(j, q)| {
                    let d = (p - q).norm();
                    let is_pair_pred_prey = (i < n_pred) != (j < n_pred);
                    let need = if is_pair_pred_prey {
                        c.predator_prey_separation.max(c.agent_separation)
                    } else {
                        c.agent_separation
                    };
                    d >= scale * need
                });
                if clear_of_obstacles && clear_of_agents {
                    agents.push(p);
                    break;
                }
                tries += 1;
                if tries % 200 == 0 {
                    scale *= 0.9;
                }
            }
        }
        for (i, p) in agents.iter().enumerate() {
            if i < n_pred {
                self.predators[i] = AgentState::new(*p, Vec2::zeros());
            } else {
                self.prey[i - n_pred] = AgentState::new(*p, Vec2::zeros());
            }
        }
        self.obstacle_shapes = obstacles
            .iter()
            .map(|o| Obstacle::disk(*o, c.obstacle_radius))
            .collect();
        self.obstacles = obstacles;
    }

    /// Moves one agent by the double integrator with its limits, keeps it inside the world and
    /// out of obstacles (projecting the position and removing the velocity into the wall).
    /// Returns whether it touched the wall.
    fn integrate(
        state: &mut AgentState,
        u: Vec2,
        limits: ControlLimits,
        dt: f64,
        world_radius: f64,
        obstacles: &[Vec2],
        obstacle_keep: f64,
    ) -> bool {
        *state = kinematics::double_integrator_step(*state, u, limits, dt);
        let world = WorldDisk {
            center: Vec2::zeros(),
            radius: world_radius,
        };
        kinematics::resolve_contacts(
            state,
            Some(&world),
            obstacles.iter().map(|o| (*o, obstacle_keep)),
        )
        .wall
    }

    /// Moves `state` out of every obstacle (centre closer than `keep`) onto its keep-out circle,
    /// removing the velocity into the obstacle.
    fn push_out_of_obstacles(state: &mut AgentState, obstacles: &[Vec2], keep: f64) {
        for o in obstacles {
            kinematics::push_out_of_disk(state, *o, keep);
        }
    }

    /// The state of the episode for a renderer; `rois` gives, per predator, the centre and
    /// radius of the region its target was drawn from, if any.
    pub fn frame(&self, rois: &[Option<([f64; 2], f64)>]) -> Frame {
        Frame {
            step: self.t,
            predators: self
                .predators
                .iter()
                .enumerate()
                .map(|(i, s)| PredatorFrame {
                    position: [s.position.x, s.position.y],
                    target: match self.last_commands[i] {
                        Some(Command::Target(t)) => Some([t.x, t.y]),
                        _ => None,
                    },
                    roi: rois.get(i).copied().flatten(),
                    collided: self.collided[i],
                })
                .collect(),
            prey: self
                .prey
                .iter()
                .zip(&self.caught)
                .map(|(s, c)| PreyFrame {
                    position: [s.position.x, s.position.y],
                    caught: *c,
                })
                .collect(),
        }
    }

    /// An empty record of this episode's static parts, to which frames are pushed.
    pub fn record(&self, title: impl Into<String>) -> EpisodeRecord {
        EpisodeRecord {
            world_radius: self.config.world_radius,
            body_radius: self.config.body_radius,
            capture_radius: self.config.capture_radius,
            obstacles: self
                .obstacles
                .iter()
                .map(|o| ObstacleRecord {
                    center: [o.x, o.y],
                    radius: self.config.obstacle_radius,
                })
                .collect(),
            frames: Vec::new(),
            title: title.into(),
        }
    }
}

impl Episodic for PredatorPrey {
    fn n_agents(&self) -> usize {
        self.config.n_predators
    }

    /// `(step_reward · T, 0)`: every step costs the step reward until every prey is caught, so
    /// the normalised reward is the paper's `1 + R / (|step reward| · T)`.
    fn return_bounds(&self) -> Option<(f64, f64)> {
        Some((self.config.worst_return(), 0.0))
    }

    fn task_completed(&self) -> Option<bool> {
        Some(self.caught().iter().all(|c| *c))
    }

    fn observation_len(&self) -> usize {
        self.observation_layout().len()
    }

    fn global_state_len(&self) -> usize {
        4 * self.config.n_predators + 5 * self.config.n_prey + 2 * self.obstacles.len() + 1
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.spawn(&mut rng);
        self.caught.iter_mut().for_each(|c| *c = false);
        self.last_commands.iter_mut().for_each(|c| *c = None);
        self.prey_decisions.iter_mut().for_each(|d| *d = None);
        self.collided.iter_mut().for_each(|c| *c = false);
        self.t = 0;
        self.over = false;
    }

    fn observe(&self, agent_idx: usize, out: &mut [f32]) {
        let c = &self.config;
        let (r, two_r) = (c.world_radius, 2.0 * c.world_radius);
        let me = self.predators[agent_idx];
        let command = |cmd: &Option<Command>, from: Vec2, out: &mut [f32]| match cmd {
            Some(Command::Target(t)) => {
                polar(t - from, two_r, out);
                // A target outside the world (an ROI point past the edge) can lie farther than
                // 2R away: it reads as 2R away, its direction exact, so observations stay in
                // [−1, 1].
                out[0] = out[0].min(1.0);
            }
            Some(Command::Acceleration(u)) => polar(*u, c.predator_max_acceleration, out),
            None => out.fill(0.0),
        };
        let layout = self.observation_layout();
        polar(me.position, r, &mut out[ObservationLayout::OWN_POSITION]);
        polar(
            me.velocity,
            c.predator_max_speed,
            &mut out[ObservationLayout::OWN_VELOCITY],
        );
        command(
            &self.last_commands[agent_idx],
            me.position,
            &mut out[ObservationLayout::OWN_COMMAND],
        );
        let others = self
            .predators
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != agent_idx);
        for (k, (j, other)) in others.enumerate() {
            let block = &mut out[layout.teammate(k)];
            command(&self.last_commands[j], other.position, &mut block[0..3]);
            polar(other.position - me.position, two_r, &mut block[3..6]);
            polar(
                other.velocity - me.velocity,
                2.0 * c.predator_max_speed,
                &mut block[6..9],
            );
        }
        for (k, (prey, caught)) in self.prey.iter().zip(&self.caught).enumerate() {
            let block = &mut out[layout.prey(k)];
            block[0] = if *caught { 0.0 } else { 1.0 };
            polar(prey.position - me.position, two_r, &mut block[1..4]);
            block[4] = (prey.velocity.norm() / c.prey_max_speed) as f32;
        }
        for (j, o) in self.obstacles.iter().enumerate() {
            polar(o - me.position, two_r, &mut out[layout.obstacle(j)]);
        }
        let scale = c.prey_max_speed + c.predator_max_speed;
        for (k, prey) in self.prey.iter().enumerate() {
            if let Some(at) = layout.prey_velocity(k) {
                polar(prey.velocity - me.velocity, scale, &mut out[at]);
            }
        }
    }

    fn global_state(&self, out: &mut [f32]) {
        let c = &self.config;
        let r = c.world_radius;
        let mut at = 0;
        for p in &self.predators {
            out[at] = (p.position.x / r) as f32;
            out[at + 1] = (p.position.y / r) as f32;
            out[at + 2] = (p.velocity.x / c.predator_max_speed) as f32;
            out[at + 3] = (p.velocity.y / c.predator_max_speed) as f32;
            at += 4;
        }
        for (p, caught) in self.prey.iter().zip(&self.caught) {
            out[at] = if *caught { 0.0 } else { 1.0 };
            out[at + 1] = (p.position.x / r) as f32;
            out[at + 2] = (p.position.y / r) as f32;
            out[at + 3] = (p.velocity.x / c.prey_max_speed) as f32;
            out[at + 4] = (p.velocity.y / c.prey_max_speed) as f32;
            at += 5;
        }
        for o in &self.obstacles {
            out[at] = (o.x / r) as f32;
            out[at + 1] = (o.y / r) as f32;
            at += 2;
        }
        out[at] = (self.t as f64 / c.max_steps as f64) as f32;
    }
}

impl Environment for PredatorPrey {
    fn scene(&self, agent_idx: usize, scene: &mut Scene) {
        let world = WorldDisk {
            center: Vec2::zeros(),
            radius: self.config.world_radius,
        };
        kinematics::fill_scene(
            scene,
            agent_idx,
            &self.predators,
            self.limits_predator(),
            self.config.dt,
            &self.obstacle_shapes,
            Some(world),
        );
    }

    fn references(&self, _agent_idx: usize, out: &mut Vec<Vec2>) {
        out.clear();
        let (lead, world) = (self.reference_lead, self.config.world_radius);
        out.extend(self.prey.iter().zip(&self.prey_decisions).map(
            |(p, decision)| match decision {
                Some(PreyDecision::Candidate(goal)) if self.reference_goal => *goal,
                // Inside the world: scaled back onto its boundary when beyond it.
                _ if lead > 0.0 => clamp_norm(p.position + lead * p.velocity, world),
                _ => p.position,
            },
        ));
        if self.reference_group {
            let n_prey = self.config.n_prey;
            let all = self.caught.iter().all(|c| *c);
            let (sum, count) = out[..n_prey]
                .iter()
                .zip(&self.caught)
                .filter(|(_, caught)| all || !**caught)
                .fold((Vec2::zeros(), 0.0), |(sum, n), (r, _)| (sum + r, n + 1.0));
            out.push(if count > 0.0 { sum / count } else { sum });
        }
    }

    fn n_references(&self) -> usize {
        self.config.n_prey + usize::from(self.reference_group)
    }

    fn control_limits(&self, _agent_idx: usize) -> ControlLimits {
        self.limits_predator()
    }

    fn step(&mut self, controls: &[Vec2], commands: &[Command]) -> StepOutcome {
        let c = &self.config;
        let n_pred = c.n_predators;
        let mut events = Vec::new();
        if self.over {
            return StepOutcome {
                rewards: vec![0.0; n_pred],
                terminated: true,
                truncated: false,
                events,
            };
        }
        // Prey decide on the state at the start of the step.
        // (The predators have not moved yet: the prey see the state at the start of the step.)
        let prey_controls: Vec<Option<Vec2>> = self
            .prey
            .iter()
            .zip(&self.caught)
            .enumerate()
            .map(|(k, (p, caught))| {
                if *caught {
                    self.prey_decisions[k] = None;
                    None
                } else {
                    let (u, decision) =
                        self.prey_grid
                            .action(c, p, &self.predators, &self.obstacles);
                    self.prey_decisions[k] = Some(decision);
                    Some(u)
                }
            })
            .collect();
        let keep = c.obstacle_radius + c.body_radius;
        self.move_predators(controls, commands, &mut events);
        self.move_prey(&prey_controls);
        self.count_captures(&mut events);
        let serious = self.count_predator_collisions(&mut events);
        let c = &self.config;
        // Out of the obstacles again (layouts 1 and 2 go on after a collision).
        for p in &mut self.predators {
            Self::push_out_of_obstacles(p, &self.obstacles, keep);
        }
        let t_before = self.t;
        self.t += 1;
        let all_caught = self.caught.iter().all(|x| *x);
        let collision_ends = serious && c.layout == super::config::Layout::Three;
        // A collision in layout 3 costs the rest of the episode: the return becomes the worst
        // possible, step_reward · T.
        let reward = if collision_ends {
            c.step_reward * (c.max_steps - t_before) as f64
        } else {
            c.step_reward
        };
        let terminated = all_caught || collision_ends;
        let truncated = !terminated && self.t >= c.max_steps;
        self.over = terminated || truncated;
        StepOutcome {
            rewards: vec![reward; n_pred],
            terminated,
            truncated,
            events,
        }
    }
}

impl PredatorPrey {
    /// Moves every predator by its acceleration (a non-finite one is zero), counting wall
    /// contacts, and records what the observation shows of its command. Predators are not
    /// pushed out of obstacles before their collisions are counted.
    fn move_predators(&mut self, controls: &[Vec2], commands: &[Command], events: &mut Vec<Event>) {
        let predator_limits = self.limits_predator();
        let c = &self.config;
        let keep = c.obstacle_radius + c.body_radius;
        for i in 0..c.n_predators {
            let u = controls.get(i).copied().unwrap_or_else(Vec2::zeros);
            let u = if u.x.is_finite() && u.y.is_finite() {
                u
            } else {
                Vec2::zeros()
            };
            let hit_wall = Self::integrate(
                &mut self.predators[i],
                u,
                predator_limits,
                c.dt,
                c.world_radius,
                &[],
                keep,
            );
            if hit_wall {
                events.push(Event::Collision {
                    agent_idx: i,
                    with: CollisionWith::Boundary,
                });
            }
            // What the observation shows of the command: a non-finite one as what it did (no
            // target; a zero acceleration, as applied above), never a NaN.
            self.last_commands[i] = commands.get(i).and_then(|c| match *c {
                Command::Target(t) if !(t.x.is_finite() && t.y.is_finite()) => None,
                Command::Acceleration(a) if !(a.x.is_finite() && a.y.is_finite()) => {
                    Some(Command::Acceleration(Vec2::zeros()))
                }
                c => Some(c),
            });
        }
    }

    /// Moves every prey not caught by the control its rule chose, inside the world (less a
    /// body radius) and out of the obstacles.
    fn move_prey(&mut self, prey_controls: &[Option<Vec2>]) {
        let c = &self.config;
        let keep = c.obstacle_radius + c.body_radius;
        let prey_limits = ControlLimits {
            max_acceleration: c.prey_max_acceleration,
            max_speed: c.prey_max_speed,
        };
        for (k, u) in prey_controls.iter().enumerate() {
            if let Some(u) = u {
                Self::integrate(
                    &mut self.prey[k],
                    *u,
                    prey_limits,
                    c.dt,
                    c.world_radius - c.body_radius,
                    &self.obstacles,
                    keep,
                );
            }
        }
    }

    /// Marks as caught (and stops) every prey within the capture radius of a predator, the
    /// first such predator credited.
    fn count_captures(&mut self, events: &mut Vec<Event>) {
        let c = &self.config;
        for k in 0..c.n_prey {
            if self.caught[k] {
                continue;
            }
            if let Some(i) = (0..c.n_predators).find(|&i| {
                (self.predators[i].position - self.prey[k].position).norm() <= c.capture_radius
            }) {
                self.caught[k] = true;
                self.prey[k].velocity = Vec2::zeros();
                events.push(Event::Capture {
                    agent_idx: i,
                    target_idx: k,
                });
            }
        }
    }

    /// Counts the predators' collisions with each other and with obstacles (marking
    /// `collided`); returns whether there was any.
    fn count_predator_collisions(&mut self, events: &mut Vec<Event>) -> bool {
        let c = &self.config;
        let n_pred = c.n_predators;
        self.collided.iter_mut().for_each(|x| *x = false);
        let mut serious = false;
        let body = parry2d_f64::shape::Ball::new(c.body_radius);
        let pose = |p: Vec2| parry2d_f64::math::Pose::from_translation(hrl_core::to_parry(p));
        for i in 0..n_pred {
            for j in (i + 1)..n_pred {
                let gap = parry2d_f64::query::distance(
                    &pose(self.predators[i].position),
                    &body,
                    &pose(self.predators[j].position),
                    &body,
                )
                .map_or(f64::INFINITY, |d| d.distance);
                // parry reports 0 for touching or overlapping bodies.
                if gap <= 0.0 {
                    events.push(Event::Collision {
                        agent_idx: i,
                        with: CollisionWith::Agent(j),
                    });
                    self.collided[i] = true;
                    self.collided[j] = true;
                    serious = true;
                }
            }
            for (o_idx, shape) in self.obstacle_shapes.iter().enumerate() {
                if shape.distance_to(self.predators[i].position) < c.body_radius {
                    events.push(Event::Collision {
                        agent_idx: i,
                        with: CollisionWith::Obstacle(o_idx),
                    });
                    self.collided[i] = true;
                    serious = true;
                }
            }
        }
        serious
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predator_prey::Layout;

    #[test]
    fn a_target_beyond_two_world_radii_reads_as_two_radii_in_its_direction() {
        let mut env = PredatorPrey::new(PredatorPreyConfig::layout(Layout::One)).unwrap();
        env.reset(0);
        let r = env.config.world_radius;
        env.predators[0].position = Vec2::new(-r, 0.0);
        // An ROI point past the opposite edge: 2.5 R away.
        env.last_commands[0] = Some(Command::Target(Vec2::new(1.5 * r, 0.0)));
        let mut obs = vec![0.0; env.observation_len()];
        env.observe(0, &mut obs);
        assert_eq!(&obs[6..9], &[1.0, 1.0, 0.0]);
        // Within 2R the distance is exact.
        env.last_commands[0] = Some(Command::Target(Vec2::new(0.0, 0.0)));
        env.observe(0, &mut obs);
        assert!((obs[6] - 0.5).abs() < 1e-6, "{}", obs[6]);
    }

    /// `observe_prey_velocity` appends each prey's velocity relative to the predator, in
    /// polar form over the largest closing speed, after the paper's observation, which keeps
    /// its values.
    #[test]
    fn prey_velocities_are_observed_after_the_papers_observation_when_asked() {
        let config = PredatorPreyConfig::layout(Layout::Two);
        let mut plain = PredatorPrey::new(config.clone()).unwrap();
        let mut with = PredatorPrey::new(PredatorPreyConfig {
            observe_prey_velocity: true,
            ..config
        })
        .unwrap();
        plain.reset(3);
        with.reset(3);
        let n_prey = plain.config.n_prey;
        assert_eq!(with.observation_len(), plain.observation_len() + 3 * n_prey);
        for env in [&mut plain, &mut with] {
            env.predators[1].velocity = Vec2::new(0.0, 1.0);
            env.prey[2].velocity = Vec2::new(-3.0, 1.0);
        }
        let mut a = vec![0.0; plain.observation_len()];
        let mut b = vec![0.0; with.observation_len()];
        plain.observe(1, &mut a);
        with.observe(1, &mut b);
        assert_eq!(&b[..a.len()], &a[..]);
        // Prey 2 closes at (−3, 0) relative to predator 1: 3 m/s of at most 2.5 + 1.5, due west.
        let prey2 = a.len() + 6;
        assert!((b[prey2] - 0.75).abs() < 1e-6, "{}", b[prey2]);
        assert!((b[prey2 + 1] + 1.0).abs() < 1e-6 && b[prey2 + 2].abs() < 1e-6);
    }
}
