//! A small, real environment for tests, examples and the conformance check: agents with
//! double-integrator dynamics in a disk world, rewarded for reaching waypoints; and a plain scene
//! for unit tests of ROI designs.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{
    AgentState, Command, ControlLimits, Environment, Episodic, Event, Scene, StepOutcome, Vec2,
    WorldDisk, kinematics,
};

/// A scene for agent 0 at rest at the origin with unit limits (acceleration and speed 1),
/// `dt = 1` and nothing around it: the plain scene of an ROI design's unit tests.
pub fn unit_scene() -> Scene {
    Scene::new(
        0,
        AgentState::default(),
        ControlLimits {
            max_acceleration: 1.0,
            max_speed: 1.0,
        },
        1.0,
    )
}

/// `n_agents` agents and three waypoints in a disk world of radius 10 m. Each step costs every
/// agent `0.1 × (distance to its nearest waypoint) / 10`; the episode terminates when every
/// agent is within 0.5 m of a waypoint and is truncated after 100 steps.
#[derive(Debug, Clone)]
pub struct Waypoints {
    pub(crate) agents: Vec<AgentState>,
    waypoints: [Vec2; 3],
    limits: ControlLimits,
    t: usize,
}

const WORLD_RADIUS: f64 = 10.0;
const DT: f64 = 1.0;

impl Waypoints {
    /// An environment with `n_agents` agents (call [`Episodic::reset`] before stepping).
    pub fn new(n_agents: usize) -> Self {
        Self {
            agents: vec![AgentState::default(); n_agents],
            waypoints: [Vec2::zeros(); 3],
            limits: ControlLimits {
                max_acceleration: 1.0,
                max_speed: 2.0,
            },
            t: 0,
        }
    }

    /// The agents' states.
    pub fn agents(&self) -> &[AgentState] {
        &self.agents
    }

    fn nearest_waypoint_distance(&self, p: Vec2) -> f64 {
        self.waypoints
            .iter()
            .map(|w| (w - p).norm())
            .fold(f64::INFINITY, f64::min)
    }
}

fn random_point(rng: &mut ChaCha8Rng, radius: f64) -> Vec2 {
    let r = radius * rng.random::<f64>().sqrt();
    let a = std::f64::consts::TAU * rng.random::<f64>();
    Vec2::new(r * a.cos(), r * a.sin())
}

impl Episodic for Waypoints {
    fn n_agents(&self) -> usize {
        self.agents.len()
    }

    fn observation_len(&self) -> usize {
        4 + 2 * self.waypoints.len()
    }

    fn global_state_len(&self) -> usize {
        4 * self.agents.len() + 2 * self.waypoints.len()
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for w in &mut self.waypoints {
            *w = random_point(&mut rng, 0.8 * WORLD_RADIUS);
        }
        for a in &mut self.agents {
            *a = AgentState::new(random_point(&mut rng, 0.8 * WORLD_RADIUS), Vec2::zeros());
        }
        self.t = 0;
    }

    fn observe(&self, agent_idx: usize, out: &mut [f32]) {
        let a = self.agents[agent_idx];
        let own = a.to_array();
        for (o, v) in out.iter_mut().zip(own) {
            *o = (v / WORLD_RADIUS) as f32;
        }
        for (i, w) in self.waypoints.iter().enumerate() {
            let d = (w - a.position) / (2.0 * WORLD_RADIUS);
            out[4 + 2 * i] = d.x as f32;
            out[5 + 2 * i] = d.y as f32;
        }
    }

    fn global_state(&self, out: &mut [f32]) {
        let mut values = self
            .agents
            .iter()
            .flat_map(|a| a.to_array())
            .chain(self.waypoints.iter().flat_map(|w| [w.x, w.y]));
        for o in out.iter_mut() {
            *o = (values.next().unwrap_or(0.0) / WORLD_RADIUS) as f32;
        }
    }
}

impl Environment for Waypoints {
    fn scene(&self, agent_idx: usize, scene: &mut Scene) {
        let world = WorldDisk {
            center: Vec2::zeros(),
            radius: WORLD_RADIUS,
        };
        kinematics::fill_scene(
            scene,
            agent_idx,
            &self.agents,
            self.limits,
            DT,
            &[],
            Some(world),
        );
    }

    fn references(&self, _agent_idx: usize, out: &mut Vec<Vec2>) {
        out.clear();
        out.extend_from_slice(&self.waypoints);
    }

    fn n_references(&self) -> usize {
        self.waypoints.len()
    }

    fn control_limits(&self, _agent_idx: usize) -> ControlLimits {
        self.limits
    }

    fn step(&mut self, controls: &[Vec2], _commands: &[Command]) -> StepOutcome {
        let mut events = Vec::new();
        let world = WorldDisk {
            center: Vec2::zeros(),
            radius: WORLD_RADIUS,
        };
        for (idx, (a, u)) in self.agents.iter_mut().zip(controls).enumerate() {
            *a = kinematics::double_integrator_step(*a, *u, self.limits, DT);
            if kinematics::keep_inside(a, &world) {
                events.push(Event::Collision {
                    agent_idx: idx,
                    with: crate::CollisionWith::Boundary,
                });
            }
        }
        self.t += 1;
        let distances: Vec<f64> = self
            .agents
            .iter()
            .map(|a| self.nearest_waypoint_distance(a.position))
            .collect();
        StepOutcome {
            rewards: distances.iter().map(|d| -0.1 * d / WORLD_RADIUS).collect(),
            terminated: distances.iter().all(|d| *d < 0.5),
            truncated: self.t >= 100,
            events,
        }
    }
}
