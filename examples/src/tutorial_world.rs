//! What the tutorial domains ([`coverage`](crate::coverage), [`pads`](crate::pads)) share:
//! the config fields every robot world has ([`RobotWorld`]) and their checks, the robots' part
//! of the observation and the global state, and seeded sampling of free points.

use hrl_core::{AgentState, CoreError, Vec2, WorldDisk};
use hrl_mpc::DoubleIntegratorParams;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

pub(crate) fn check(
    name: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), CoreError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(CoreError::InvalidParameter {
            name,
            value,
            expected,
        })
    }
}

/// [`check`] of every `(name, value)` of `fields` against `ok`, in order.
pub(crate) fn check_each(
    fields: &[(&'static str, f64)],
    ok: impl Fn(f64) -> bool,
    expected: &'static str,
) -> Result<(), CoreError> {
    fields
        .iter()
        .try_for_each(|&(name, value)| check(name, value, ok(value), expected))
}

/// The robots' part each tutorial task's observation starts with: the robot's own position (by
/// the world's radius) and velocity (by `max_speed`), then every other robot's position relative
/// to it (by the world's diameter) and velocity, in robot order.
pub(crate) fn robots_view(
    robots: &[AgentState],
    agent_idx: usize,
    world_radius: f64,
    max_speed: f64,
    values: &mut Vec<f64>,
) {
    let (r, two_r, v_max) = (world_radius, 2.0 * world_radius, max_speed);
    let me = robots[agent_idx];
    values.extend([
        me.position.x / r,
        me.position.y / r,
        me.velocity.x / v_max,
        me.velocity.y / v_max,
    ]);
    for (j, other) in robots.iter().enumerate() {
        if j != agent_idx {
            let d = (other.position - me.position) / two_r;
            values.extend([d.x, d.y, other.velocity.x / v_max, other.velocity.y / v_max]);
        }
    }
}

/// Every robot's position (by the world's radius) and velocity (by `max_speed`): the start of
/// each tutorial task's global state.
pub(crate) fn robot_states(
    robots: &[AgentState],
    world_radius: f64,
    max_speed: f64,
) -> impl Iterator<Item = f64> + '_ {
    robots.iter().flat_map(move |a| {
        [
            a.position.x / world_radius,
            a.position.y / world_radius,
            a.velocity.x / max_speed,
            a.velocity.y / max_speed,
        ]
    })
}

/// `values` written into `out` as `f32`, as many as both have.
pub(crate) fn write_f32(out: &mut [f32], values: impl IntoIterator<Item = f64>) {
    for (o, v) in out.iter_mut().zip(values) {
        *o = v as f32;
    }
}

/// The circular world of `radius` about the origin.
pub(crate) fn world_disk(radius: f64) -> WorldDisk {
    WorldDisk {
        center: Vec2::zeros(),
        radius,
    }
}

/// The [`RobotWorld`] of a task config: its fields of the same names.
macro_rules! robot_world {
    ($config:expr) => {
        $crate::tutorial_world::RobotWorld {
            world_radius: $config.world_radius,
            obstacle_radius: $config.obstacle_radius,
            body_radius: $config.body_radius,
            dt: $config.dt,
            max_acceleration: $config.max_acceleration,
            max_speed: $config.max_speed,
            separation: $config.separation,
            obstacle_clearance: $config.obstacle_clearance,
            step_reward: $config.step_reward,
            collision_reward: $config.collision_reward,
        }
    };
}
pub(crate) use robot_world;

/// The fields the tutorial tasks (coverage, pads) share: the world, the bodies, the robots'
/// limits, the MPC's keep-out distances and the two rewards every task has. Each config's
/// `validate` checks them through [`RobotWorld::validate`], and its `mpc_params` is
/// [`RobotWorld::mpc_params`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct RobotWorld {
    pub(crate) world_radius: f64,
    pub(crate) obstacle_radius: f64,
    pub(crate) body_radius: f64,
    pub(crate) dt: f64,
    pub(crate) max_acceleration: f64,
    pub(crate) max_speed: f64,
    pub(crate) separation: f64,
    pub(crate) obstacle_clearance: f64,
    pub(crate) step_reward: f64,
    pub(crate) collision_reward: f64,
}

impl RobotWorld {
    /// Checks the shared fields, with the task's own lengths (`more_positive`, each `> 0`) and
    /// rewards (`more_rewards`, each finite) beside them: lengths, then rewards, then the
    /// obstacle clearance.
    ///
    /// # Errors
    /// The first invalid field, named, with what was expected.
    pub(crate) fn validate(
        &self,
        more_positive: &[(&'static str, f64)],
        more_rewards: &[(&'static str, f64)],
    ) -> Result<(), CoreError> {
        let positive = [
            ("world_radius", self.world_radius),
            ("obstacle_radius", self.obstacle_radius),
            ("body_radius", self.body_radius),
            ("dt", self.dt),
            ("max_acceleration", self.max_acceleration),
            ("max_speed", self.max_speed),
            ("separation", self.separation),
        ];
        check_each(&positive, |v| v > 0.0, "a finite number > 0")?;
        check_each(more_positive, |v| v > 0.0, "a finite number > 0")?;
        let rewards = [
            ("step_reward", self.step_reward),
            ("collision_reward", self.collision_reward),
        ];
        check_each(&rewards, |_| true, "a finite number")?;
        check_each(more_rewards, |_| true, "a finite number")?;
        check(
            "obstacle_clearance",
            self.obstacle_clearance,
            self.obstacle_clearance >= self.obstacle_radius + self.body_radius,
            "a finite number ≥ obstacle_radius + body_radius",
        )
    }

    /// The tracking MPC's parameters: the paper's weights, these limits, world and keep-out
    /// distances.
    pub(crate) fn mpc_params(&self) -> DoubleIntegratorParams {
        DoubleIntegratorParams {
            dt: self.dt,
            u_max: self.max_acceleration,
            v_max: self.max_speed,
            r_world: self.world_radius,
            d_safe: self.separation,
            r_obs: self.obstacle_clearance,
            ..DoubleIntegratorParams::predator()
        }
    }
}

/// Draws a point uniformly in the disk of `radius` around the origin.
fn random_point(rng: &mut ChaCha8Rng, radius: f64) -> Vec2 {
    let r = radius * rng.random::<f64>().sqrt();
    let a = std::f64::consts::TAU * rng.random::<f64>();
    Vec2::new(r * a.cos(), r * a.sin())
}

/// Rejection sampling with a bounded number of tries: the first point in the disk of `radius`
/// that `ok` accepts, or the last one drawn (the task stays well defined, merely tighter).
pub(crate) fn sample(rng: &mut ChaCha8Rng, radius: f64, ok: impl Fn(Vec2) -> bool) -> Vec2 {
    let mut p = random_point(rng, radius);
    for _ in 0..10_000 {
        if ok(p) {
            break;
        }
        p = random_point(rng, radius);
    }
    p
}
