//! Configuration of the predator–prey benchmark: the paper's numbers as defaults, and every
//! choice the paper leaves open as a documented field (see `docs/predator_prey.md`).

use serde::{Deserialize, Serialize};

use crate::EnvError;

/// The paper's three layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum Layout {
    /// Two predators, three prey, no obstacles.
    One,
    /// As 1, plus three circular obstacles.
    Two,
    /// As 2, and any predator–predator or predator–obstacle collision ends the episode with the
    /// maximal negative reward.
    Three,
}

impl Layout {
    /// The layout's number (1, 2 or 3).
    pub fn number(self) -> u8 {
        match self {
            Layout::One => 1,
            Layout::Two => 2,
            Layout::Three => 3,
        }
    }

    /// Whether the layout has obstacles.
    pub fn has_obstacles(self) -> bool {
        !matches!(self, Layout::One)
    }
}

impl TryFrom<u8> for Layout {
    type Error = EnvError;
    fn try_from(n: u8) -> Result<Self, EnvError> {
        match n {
            1 => Ok(Layout::One),
            2 => Ok(Layout::Two),
            3 => Ok(Layout::Three),
            _ => Err(EnvError::InvalidConfig(format!(
                "layout {n}, expected 1, 2 or 3"
            ))),
        }
    }
}

impl From<Layout> for u8 {
    fn from(l: Layout) -> u8 {
        l.number()
    }
}

/// Where the prey's candidate grid is centred.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PreyGridCenter {
    /// Around the world's centre: candidates are places in the arena.
    World,
    /// Around the prey: candidates are nearby points to move to.
    Prey,
}

/// Everything that defines a predator–prey environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredatorPreyConfig {
    /// Layout 1, 2 or 3.
    pub layout: Layout,
    /// World radius \[m\] (paper: 20).
    pub world_radius: f64,
    /// Number of learned predators (paper: 2).
    pub n_predators: usize,
    /// Number of heuristic prey (paper: 3).
    pub n_prey: usize,
    /// Number of obstacles in layouts 2 and 3 (paper: 3).
    pub n_obstacles: usize,
    /// Time step \[s\] (paper: 1).
    pub dt: f64,
    /// Episode length `T` (paper: 400).
    pub max_steps: usize,
    /// A prey is caught when a predator is within this distance \[m\] (paper: 2).
    pub capture_radius: f64,
    /// Predator acceleration bound `‖u‖` \[m/s²\] (paper: 0.75).
    pub predator_max_acceleration: f64,
    /// Predator speed bound `‖v‖` \[m/s\] (paper: 1.5).
    pub predator_max_speed: f64,
    /// Prey acceleration bound (paper: 1.0).
    pub prey_max_acceleration: f64,
    /// Prey speed bound (paper: 2.5).
    pub prey_max_speed: f64,
    /// Reward per step, shared by the predators (paper: −0.1).
    pub step_reward: f64,
    /// Not in the paper: radius of every agent's body \[m\]. Two predators collide when their
    /// centres are closer than twice this.
    pub body_radius: f64,
    /// Not in the paper: radius of an obstacle's body \[m\]. A predator collides with an
    /// obstacle when its centre is closer than `obstacle_radius + body_radius` to the
    /// obstacle's centre. The MPC's clearance `r_obs = 2.5 m` (to the centre) leaves a margin.
    pub obstacle_radius: f64,
    /// Not in the paper: obstacles' centres lie within this radius \[m\].
    pub obstacle_spawn_radius: f64,
    /// Not in the paper: least distance between obstacle centres at spawn \[m\].
    pub obstacle_separation: f64,
    /// Not in the paper: agents spawn within this radius \[m\].
    pub agent_spawn_radius: f64,
    /// Not in the paper: least distance between any two agents at spawn \[m\].
    pub agent_separation: f64,
    /// Not in the paper: least distance between an agent and an obstacle's surface at spawn \[m\].
    pub agent_obstacle_clearance: f64,
    /// Not in the paper: least distance between a predator and a prey at spawn (so that no prey
    /// starts caught) \[m\].
    pub predator_prey_separation: f64,
    /// Where the prey's polar grid of candidates is centred (the paper says only "a polar grid
    /// of candidate positions").
    pub prey_grid_center: PreyGridCenter,
    /// Not in the paper: the prey's candidate grid, radii \[m\] around its centre.
    pub prey_grid_radii: Vec<f64>,
    /// Not in the paper: the prey's candidate grid, number of directions.
    pub prey_grid_directions: usize,
    /// Not in the paper: a prey's path to its candidate is unsafe when it passes closer than
    /// this to a predator \[m\].
    pub prey_predator_margin: f64,
    /// Not in the paper: candidates and paths keep this clearance from walls and obstacle
    /// surfaces \[m\].
    pub prey_clearance: f64,
    /// Not in the paper: gains of the prey's saturated PD tracking of its chosen point
    /// `u = kp (τ − p) − kd v`.
    pub prey_gains: [f64; 2],
    /// Not in the paper (which observes each prey's speed only): each predator also observes
    /// each prey's velocity relative to its own, in normalised polar form, appended after the
    /// obstacles (so the paper's part of the observation keeps its layout). Off by default.
    pub observe_prey_velocity: bool,
}

impl Default for PredatorPreyConfig {
    fn default() -> Self {
        Self::layout(Layout::One)
    }
}

impl PredatorPreyConfig {
    /// The paper's configuration for `layout`, with our documented choices where it is silent.
    pub fn layout(layout: Layout) -> Self {
        Self {
            layout,
            world_radius: 20.0,
            n_predators: 2,
            n_prey: 3,
            n_obstacles: 3,
            dt: 1.0,
            max_steps: 400,
            capture_radius: 2.0,
            predator_max_acceleration: 0.75,
            predator_max_speed: 1.5,
            prey_max_acceleration: 1.0,
            prey_max_speed: 2.5,
            step_reward: -0.1,
            body_radius: 0.5,
            obstacle_radius: 1.0,
            obstacle_spawn_radius: 13.0,
            obstacle_separation: 7.0,
            agent_spawn_radius: 18.0,
            agent_separation: 4.0,
            agent_obstacle_clearance: 2.0,
            predator_prey_separation: 6.0,
            prey_grid_center: PreyGridCenter::World,
            prey_grid_radii: vec![4.0, 8.0, 12.0, 16.0],
            prey_grid_directions: 16,
            prey_predator_margin: 3.0,
            prey_clearance: 0.5,
            prey_gains: [0.5, 1.0],
            observe_prey_velocity: false,
        }
    }

    /// Number of obstacles actually placed (0 in layout 1).
    pub fn obstacle_count(&self) -> usize {
        if self.layout.has_obstacles() {
            self.n_obstacles
        } else {
            0
        }
    }

    /// The worst possible episode return per predator, `step_reward · T` (−40 in the paper).
    pub fn worst_return(&self) -> f64 {
        self.step_reward * self.max_steps as f64
    }

    /// Checks every field.
    ///
    /// # Errors
    /// The first invalid field, named, with what was expected.
    pub fn validate(&self) -> Result<(), EnvError> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(EnvError::InvalidConfig(format!(
                    "{name} = {v}, expected a finite number > 0"
                )))
            }
        };
        let non_negative = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(EnvError::InvalidConfig(format!(
                    "{name} = {v}, expected a finite number ≥ 0"
                )))
            }
        };
        positive("world_radius", self.world_radius)?;
        positive("dt", self.dt)?;
        positive("capture_radius", self.capture_radius)?;
        positive("predator_max_acceleration", self.predator_max_acceleration)?;
        positive("predator_max_speed", self.predator_max_speed)?;
        positive("prey_max_acceleration", self.prey_max_acceleration)?;
        positive("prey_max_speed", self.prey_max_speed)?;
        positive("body_radius", self.body_radius)?;
        positive("obstacle_radius", self.obstacle_radius)?;
        non_negative("obstacle_spawn_radius", self.obstacle_spawn_radius)?;
        non_negative("obstacle_separation", self.obstacle_separation)?;
        positive("agent_spawn_radius", self.agent_spawn_radius)?;
        non_negative("agent_separation", self.agent_separation)?;
        non_negative("agent_obstacle_clearance", self.agent_obstacle_clearance)?;
        non_negative("predator_prey_separation", self.predator_prey_separation)?;
        positive("prey_predator_margin", self.prey_predator_margin)?;
        non_negative("prey_clearance", self.prey_clearance)?;
        positive("prey_gains[0]", self.prey_gains[0])?;
        positive("prey_gains[1]", self.prey_gains[1])?;
        if !self.step_reward.is_finite() || self.step_reward > 0.0 {
            return Err(EnvError::InvalidConfig(format!(
                "step_reward = {}, expected a finite number ≤ 0",
                self.step_reward
            )));
        }
        if self.n_predators == 0 || self.n_prey == 0 {
            return Err(EnvError::InvalidConfig(
                "n_predators and n_prey must be ≥ 1".into(),
            ));
        }
        if self.max_steps == 0 {
            return Err(EnvError::InvalidConfig(
                "max_steps = 0, expected ≥ 1".into(),
            ));
        }
        if self.agent_spawn_radius >= self.world_radius
            || self.obstacle_spawn_radius + self.obstacle_radius >= self.world_radius
        {
            return Err(EnvError::InvalidConfig(
                "spawn radii must lie inside the world".into(),
            ));
        }
        if self.prey_grid_radii.is_empty()
            || self
                .prey_grid_radii
                .iter()
                .any(|r| !(r.is_finite() && *r > 0.0))
            || self.prey_grid_directions == 0
        {
            return Err(EnvError::InvalidConfig(
                "prey_grid_radii must be positive numbers and prey_grid_directions ≥ 1".into(),
            ));
        }
        Ok(())
    }
}
