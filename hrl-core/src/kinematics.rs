//! Planar double-integrator worlds: the one step every domain of this workspace moves its agents
//! with, the contacts it resolves (the world's wall, then disk obstacles), and the scene filler
//! for agents that keep clear of each other.
//!
//! A domain's `Environment::step` moves each agent with [`double_integrator_step`] and then
//! [`resolve_contacts`]; its `Environment::scene` is [`fill_scene`]. Predator–prey, the coverage
//! tutorial, the moving-obstacle tutorial and [`testing::Waypoints`](crate::testing::Waypoints)
//! all do, so they move their agents the same way.
//!
//! ```
//! use hrl_core::kinematics::{Contacts, double_integrator_step, resolve_contacts};
//! use hrl_core::{AgentState, ControlLimits, Vec2, WorldDisk};
//!
//! let limits = ControlLimits { max_acceleration: 1.0, max_speed: 2.0 };
//! let world = WorldDisk { center: Vec2::zeros(), radius: 10.0 };
//! // At the wall, moving out: the step ends on the wall with the outward velocity removed.
//! let mut state = AgentState::new(Vec2::new(9.9, 0.0), Vec2::new(2.0, 0.0));
//! state = double_integrator_step(state, Vec2::new(5.0, 0.0), limits, 0.5);
//! let contacts = resolve_contacts(&mut state, Some(&world), std::iter::empty());
//! assert!(contacts.wall && contacts.obstacle.is_none());
//! assert_eq!(state.position, Vec2::new(10.0, 0.0));
//! assert_eq!(state.velocity, Vec2::zeros());
//! ```

use crate::{AgentState, ControlLimits, Neighbour, Obstacle, Scene, Vec2, WorldDisk, clamp_norm};

/// One step of length `dt` of a planar double integrator: the acceleration scaled into
/// `limits.max_acceleration` (a non-finite one is zero), the velocity into `limits.max_speed`,
/// and the position advanced by the mean of the old and new velocities (exact for a constant
/// acceleration below the speed bound). Contacts are not resolved ([`resolve_contacts`]).
pub fn double_integrator_step(
    state: AgentState,
    acceleration: Vec2,
    limits: ControlLimits,
    dt: f64,
) -> AgentState {
    let acceleration = limits.clamp_acceleration(acceleration);
    let velocity = clamp_norm(state.velocity + acceleration * dt, limits.max_speed);
    let position = state.position + 0.5 * (state.velocity + velocity) * dt;
    AgentState::new(position, velocity)
}

/// Keeps `state` inside `world`: a position beyond its radius is moved radially onto it and the
/// outward part of the velocity is removed. Returns whether the agent was beyond the wall.
pub fn keep_inside(state: &mut AgentState, world: &WorldDisk) -> bool {
    let offset = state.position - world.center;
    let distance = offset.norm();
    let beyond = distance > world.radius;
    if beyond {
        let normal = offset / distance;
        state.position = world.center + normal * world.radius;
        let outward = state.velocity.dot(&normal);
        if outward > 0.0 {
            state.velocity -= outward * normal;
        }
    }
    beyond
}

/// Moves `state` out of the disk of `radius` around `center`: a position inside it is moved
/// radially onto its circle (to the right of the centre if it is the centre) and the inward part
/// of the velocity is removed. Returns whether the agent was inside.
pub fn push_out_of_disk(state: &mut AgentState, center: Vec2, radius: f64) -> bool {
    let offset = state.position - center;
    let distance = offset.norm();
    let inside = distance < radius;
    if inside {
        let normal = if distance > 1e-12 {
            offset / distance
        } else {
            Vec2::new(1.0, 0.0)
        };
        state.position = center + normal * radius;
        let inward = state.velocity.dot(&normal);
        if inward < 0.0 {
            state.velocity -= inward * normal;
        }
    }
    inside
}

/// The contacts [`resolve_contacts`] resolved in one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Contacts {
    /// The agent was beyond the world's wall.
    pub wall: bool,
    /// The first obstacle (by its position in the list given) the agent was inside, if any.
    pub obstacle: Option<usize>,
}

/// Resolves an agent's contacts after a step: first the world's wall ([`keep_inside`]), then
/// each disk `(center, contact_radius)` in turn ([`push_out_of_disk`]; the contact radius is
/// the obstacle's radius plus the agent's). Pushing out of an obstacle near the wall can
/// leave the agent beyond it by up to the obstacle's overlap; a domain that must never allow
/// that keeps its obstacles clear of the wall.
pub fn resolve_contacts(
    state: &mut AgentState,
    world: Option<&WorldDisk>,
    disks: impl IntoIterator<Item = (Vec2, f64)>,
) -> Contacts {
    let wall = world.is_some_and(|w| keep_inside(state, w));
    let mut obstacle = None;
    for (k, (center, radius)) in disks.into_iter().enumerate() {
        if push_out_of_disk(state, center, radius) && obstacle.is_none() {
            obstacle = Some(k);
        }
    }
    Contacts { wall, obstacle }
}

/// Fills `scene` (reused, so it does not allocate once its buffers have grown) for agent
/// `agent_idx` of `agents`: its state, `limits` and `dt`, every other agent as a
/// [`Neighbour`] held still (no planned positions), `obstacles` (cloned into the scene's buffer,
/// moving ones with their predictions) and `world`.
///
/// # Panics
/// If `agent_idx` is not an index of `agents` (an `Environment::scene` is only called with its
/// own agents' indices).
pub fn fill_scene(
    scene: &mut Scene,
    agent_idx: usize,
    agents: &[AgentState],
    limits: ControlLimits,
    dt: f64,
    obstacles: &[Obstacle],
    world: Option<WorldDisk>,
) {
    scene.agent_idx = agent_idx;
    scene.agent = agents[agent_idx];
    scene.limits = limits;
    scene.dt = dt;
    scene.neighbours.clear();
    scene.neighbours.extend(
        agents
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != agent_idx)
            .map(|(j, state)| Neighbour {
                state: *state,
                planned_positions: Vec::new(),
                agent_idx: Some(j),
            }),
    );
    // As `Vec::clone_from`: the scene's obstacles are cloned into in place.
    scene.obstacles.truncate(obstacles.len());
    let kept = scene.obstacles.len();
    for (into, from) in scene.obstacles.iter_mut().zip(obstacles) {
        into.clone_from(from);
    }
    scene.obstacles.extend_from_slice(&obstacles[kept..]);
    scene.world = world;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ControlLimits {
        ControlLimits {
            max_acceleration: 1.0,
            max_speed: 2.0,
        }
    }

    #[test]
    fn the_step_clamps_the_input_and_the_speed_and_integrates_by_the_mean_velocity() {
        let start = AgentState::new(Vec2::new(1.0, 0.0), Vec2::new(0.5, 0.0));
        // 3 m/s² is scaled to 1: v = 0.5 + 0.5 = 1.0, p = 1 + 0.75 · 0.5.
        let next = double_integrator_step(start, Vec2::new(3.0, 0.0), limits(), 0.5);
        assert_eq!(next.velocity, Vec2::new(1.0, 0.0));
        assert_eq!(next.position, Vec2::new(1.375, 0.0));
        // The speed bound holds, and a non-finite input is no input.
        let fast = AgentState::new(Vec2::zeros(), Vec2::new(0.0, 1.9));
        let next = double_integrator_step(fast, Vec2::new(0.0, 1.0), limits(), 1.0);
        assert!((next.velocity.norm() - 2.0).abs() < 1e-15);
        let nan = double_integrator_step(start, Vec2::new(f64::NAN, 0.0), limits(), 0.5);
        assert_eq!(nan.velocity, start.velocity);
    }

    #[test]
    fn contacts_project_onto_the_wall_then_out_of_obstacles_removing_the_velocity_into_them() {
        let world = WorldDisk {
            center: Vec2::new(1.0, 1.0),
            radius: 5.0,
        };
        // Beyond an off-centre wall, moving out and along it: only the outward part goes.
        let mut s = AgentState::new(Vec2::new(7.0, 1.0), Vec2::new(1.0, 1.0));
        let c = resolve_contacts(&mut s, Some(&world), []);
        assert_eq!(
            c,
            Contacts {
                wall: true,
                obstacle: None
            }
        );
        assert_eq!(s.position, Vec2::new(6.0, 1.0));
        assert_eq!(s.velocity, Vec2::new(0.0, 1.0));
        // Inside the second of two disks, moving into it: pushed onto its circle, the inward
        // velocity removed, the tangential kept; the first disk is not touched.
        let mut s = AgentState::new(Vec2::new(0.5, 0.0), Vec2::new(-1.0, 2.0));
        let disks = [(Vec2::new(-3.0, 0.0), 1.0), (Vec2::zeros(), 1.0)];
        let c = resolve_contacts(&mut s, None, disks);
        assert_eq!(c.obstacle, Some(1));
        assert!(!c.wall);
        assert_eq!(s.position, Vec2::new(1.0, 0.0));
        assert_eq!(s.velocity, Vec2::new(0.0, 2.0));
        // Moving out of a disk already: the velocity is kept.
        let mut s = AgentState::new(Vec2::new(0.5, 0.0), Vec2::new(1.0, 0.0));
        assert!(push_out_of_disk(&mut s, Vec2::zeros(), 1.0));
        assert_eq!(s.velocity, Vec2::new(1.0, 0.0));
        // Outside everything: nothing moves.
        let mut s = AgentState::new(Vec2::new(2.0, 1.0), Vec2::new(1.0, 0.0));
        let before = s;
        assert_eq!(
            resolve_contacts(&mut s, Some(&world), disks),
            Contacts::default()
        );
        assert_eq!(s, before);
    }

    #[test]
    fn the_scene_holds_every_other_agent_as_a_neighbour() {
        let agents = [
            AgentState::new(Vec2::new(1.0, 0.0), Vec2::zeros()),
            AgentState::new(Vec2::new(2.0, 0.0), Vec2::zeros()),
            AgentState::new(Vec2::new(3.0, 0.0), Vec2::zeros()),
        ];
        let obstacles = [Obstacle::disk(Vec2::new(0.0, 4.0), 1.0)];
        let world = WorldDisk {
            center: Vec2::zeros(),
            radius: 9.0,
        };
        let mut scene = Scene::new(0, AgentState::default(), limits(), 0.1);
        fill_scene(
            &mut scene,
            1,
            &agents,
            limits(),
            0.5,
            &obstacles,
            Some(world),
        );
        assert_eq!(
            (scene.agent_idx, scene.agent, scene.dt),
            (1, agents[1], 0.5)
        );
        let others: Vec<_> = scene.neighbours.iter().map(|n| n.agent_idx).collect();
        assert_eq!(others, [Some(0), Some(2)]);
        assert_eq!(scene.neighbours[1].state, agents[2]);
        assert_eq!(scene.obstacles.len(), 1);
        assert_eq!(scene.world, Some(world));
    }
}
