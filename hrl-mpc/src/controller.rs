//! The MPCs as `hrl-core` low-level controllers.

use hrl_core::{
    Command, ControlLimits, ControlOutcome, ControllerConfig, ControllerStats, CoreError,
    LowLevelController, Scene, Vec2,
};
use parry2d_f64::math::Pose;
use serde::{Deserialize, Serialize};

use crate::{
    Backend, DoubleIntegratorParams, KeepOut, KeepOutGeometry, Mpc, MpcError, MpcInput,
    MpcSettings, OBSTACLE_CLASS, SEPARATION_CLASS, Starts, WarmStart,
};

/// Which of the paper's MPCs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MpcKind {
    /// Track a target point ([`Command::Target`]): the ROI-guided scheme.
    Tracking,
    /// Filter a proposed acceleration ([`Command::Acceleration`]): the shielding scheme.
    Shielding,
}

/// A per-agent MPC controller on the paper's double integrator, warm-started from its shifted
/// previous plan.
///
/// Neighbours become separation keep-outs (margin `d_safe`, weight `W_sep`: their shared plan
/// if it has `N + 1` points, else their current position), obstacles become obstacle keep-outs
/// (margin `r_obs`, weight `W_obs`): a disk obstacle by its centre (the paper's
/// `‖p − p_obs‖ ≥ r_obs`), any other shape by its surface. A moving obstacle (one with
/// [`Obstacle::planned_positions`](hrl_core::Obstacle::planned_positions)) is kept out of
/// where it is predicted to be at each step `k = 0..=N` of the horizon
/// ([`Obstacle::position_at`](hrl_core::Obstacle::position_at)), in the same obstacle class;
/// a static one is a fixed keep-out as before. Beyond a class's capacity the nearest (by their
/// current positions) are kept. A command of the wrong kind, bad scene data or a failed
/// solve gives the braking fallback, counted in [`stats`](LowLevelController::stats).
///
/// **The scene's model wins over the parameters it was built with.** Each call plans with the
/// scene's `dt`, the agent's `limits` and the radius of the scene's world: when one differs
/// from the controller's, the solver is rebuilt for it (a cost of one construction, then
/// the same speed), so one controller serves agents and worlds of any of these. A world whose
/// centre is not the origin is planned in a frame centred on it (positions, target and
/// keep-outs shifted, the plan shifted back); without a world the parameters' `r_world` around
/// the origin bounds the positions.
#[derive(Debug)]
pub struct MpcController {
    config: MpcControllerConfig,
    mpc: Mpc,
    keep_outs: Vec<KeepOut>,
    /// Reused buffers: trajectories and poses of the last call's keep-outs, and an ordering.
    spare_points: Vec<Vec<[f64; 2]>>,
    spare_poses: Vec<Vec<Pose>>,
    order: Vec<usize>,
    planned: Vec<Vec2>,
    stats: ControllerStats,
}

impl MpcController {
    /// The controller `config` describes (its kind, parameters, capacities, backend and the fast
    /// path's starts; [`MpcControllerConfig::new`] has the defaults).
    ///
    /// ```
    /// use hrl_mpc::{Backend, DoubleIntegratorParams, MpcController, MpcControllerConfig,
    ///               MpcKind, Starts};
    ///
    /// let config = MpcControllerConfig::new(MpcKind::Tracking, DoubleIntegratorParams::predator())
    ///     .with_capacity(0, 1)
    ///     .with_starts(Starts::Sidesteps);
    /// let controller = MpcController::new(config)?;
    /// assert_eq!(controller.solver().backend(), Backend::Auto);
    /// # Ok::<(), hrl_mpc::MpcError>(())
    /// ```
    ///
    /// # Errors
    /// Invalid parameters, or a backend or starts that do not fit them.
    pub fn new(config: MpcControllerConfig) -> Result<Self, MpcError> {
        let MpcControllerConfig {
            kind,
            params,
            max_neighbours,
            max_obstacles,
            backend,
            starts,
        } = config;
        let spec = match kind {
            MpcKind::Tracking => params.tracking_spec(max_neighbours, max_obstacles)?,
            MpcKind::Shielding => params.shielding_spec(max_neighbours, max_obstacles)?,
        };
        Ok(Self {
            mpc: Mpc::new(spec, backend, &MpcSettings::with_starts(starts))?,
            config,
            keep_outs: Vec::new(),
            spare_points: Vec::new(),
            spare_poses: Vec::new(),
            order: Vec::new(),
            planned: Vec::new(),
            stats: ControllerStats::default(),
        })
    }

    /// What the controller was built from (its parameters: the last scene's model).
    pub fn config(&self) -> &MpcControllerConfig {
        &self.config
    }

    /// Rebuilds the solver if the scene's time step, limits or world radius differ from the ones
    /// it was built for (the plan must use the scene's model); the world's centre is handled by
    /// the shift in `control`.
    fn adapt_to(&mut self, scene: &Scene) -> Result<(), MpcError> {
        let p = &self.config.params;
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(1.0);
        let r_world = scene.world.map_or(p.r_world, |w| w.radius);
        if same(p.dt, scene.dt)
            && same(p.u_max, scene.limits.max_acceleration)
            && same(p.v_max, scene.limits.max_speed)
            && same(p.r_world, r_world)
        {
            return Ok(());
        }
        let config = MpcControllerConfig {
            params: DoubleIntegratorParams {
                dt: scene.dt,
                u_max: scene.limits.max_acceleration,
                v_max: scene.limits.max_speed,
                r_world,
                ..self.config.params
            },
            ..self.config
        };
        let stats = self.stats;
        *self = Self::new(config)?;
        self.stats = stats;
        Ok(())
    }

    /// The underlying solver (its spec and detailed statistics).
    pub fn solver(&self) -> &Mpc {
        &self.mpc
    }

    /// Fills `keep_outs` from the scene: the nearest neighbours (separation class) and the
    /// nearest obstacles (obstacle class), up to each class's capacity. A moving obstacle is a
    /// trajectory of its predicted reference points for `k = 0..=N` (a disk by its centre, any
    /// other shape by its surface, translated with the point). Trajectory buffers and the
    /// orderings are reused between calls.
    fn fill_keep_outs(&mut self, scene: &Scene) {
        let horizon = self.mpc.spec().horizon;
        let p = scene.agent.position;
        for ko in self.keep_outs.drain(..) {
            match ko.geometry {
                KeepOutGeometry::Trajectory(points) => self.spare_points.push(points),
                KeepOutGeometry::ShapeTrajectory { poses, .. } => self.spare_poses.push(poses),
                _ => {}
            }
        }
        let order = &mut self.order;
        order.clear();
        order.extend(0..scene.neighbours.len());
        let neighbours = &scene.neighbours;
        order.sort_by(|&a, &b| {
            (neighbours[a].state.position - p)
                .norm()
                .total_cmp(&(neighbours[b].state.position - p).norm())
        });
        for &i in order.iter().take(self.config.max_neighbours) {
            let nb = &neighbours[i];
            let geometry = if nb.planned_positions.len() == horizon + 1 {
                let mut points = self.spare_points.pop().unwrap_or_default();
                points.clear();
                points.extend(nb.planned_positions.iter().map(|q| [q.x, q.y]));
                KeepOutGeometry::Trajectory(points)
            } else {
                KeepOutGeometry::Point([nb.state.position.x, nb.state.position.y])
            };
            self.keep_outs.push(KeepOut {
                class: SEPARATION_CLASS,
                geometry,
            });
        }
        order.clear();
        order.extend(0..scene.obstacles.len());
        let obstacles = &scene.obstacles;
        order.sort_by(|&a, &b| {
            obstacles[a]
                .distance_to(p)
                .total_cmp(&obstacles[b].distance_to(p))
        });
        for &i in order.iter().take(self.config.max_obstacles) {
            let ob = &obstacles[i];
            let geometry = match (ob.disk_radius().is_some(), ob.is_moving()) {
                (true, false) => {
                    let c = ob.center();
                    KeepOutGeometry::Point([c.x, c.y])
                }
                (false, false) => KeepOutGeometry::Shape {
                    shape: ob.shape.clone(),
                    pose: ob.pose,
                },
                (true, true) => {
                    let mut points = self.spare_points.pop().unwrap_or_default();
                    points.clear();
                    points.extend((0..=horizon).map(|k| {
                        let q = ob.position_at(k);
                        [q.x, q.y]
                    }));
                    KeepOutGeometry::Trajectory(points)
                }
                (false, true) => {
                    let mut poses = self.spare_poses.pop().unwrap_or_default();
                    poses.clear();
                    poses.extend((0..=horizon).map(|k| {
                        let mut pose = ob.pose;
                        pose.translation = hrl_core::to_parry(ob.position_at(k));
                        pose
                    }));
                    KeepOutGeometry::ShapeTrajectory {
                        shape: ob.shape.clone(),
                        poses,
                    }
                }
            };
            self.keep_outs.push(KeepOut {
                class: OBSTACLE_CLASS,
                geometry,
            });
        }
    }

    fn brake(&mut self, scene: &Scene) -> ControlOutcome {
        self.stats.fallbacks += 1;
        self.planned.clear();
        self.mpc.reset();
        let v = scene.agent.velocity;
        let u = if v.x.is_finite() && v.y.is_finite() && scene.dt > 0.0 {
            -v / scene.dt
        } else {
            Vec2::zeros()
        };
        ControlOutcome {
            acceleration: scene.limits.clamp_acceleration(u),
            fell_back: true,
        }
    }
}

impl LowLevelController for MpcController {
    fn control(&mut self, scene: &Scene, command: &Command) -> ControlOutcome {
        self.stats.calls += 1;
        let kind = self.config.kind;
        let reference = match (kind, command) {
            (MpcKind::Tracking, Command::Target(t))
            | (MpcKind::Shielding, Command::Acceleration(t)) => *t,
            _ => return self.brake(scene),
        };
        if self.adapt_to(scene).is_err() {
            return self.brake(scene);
        }
        self.fill_keep_outs(scene);
        let mut x0 = scene.agent.to_array();
        // The spec's world is a disk around the origin: plan in a frame centred on the
        // scene's world (no shift at all for a world centred at the origin, the paper's).
        let center = scene.world.map_or(Vec2::zeros(), |w| w.center);
        let shift = center != Vec2::zeros();
        let mut reference = reference;
        if shift {
            x0[0] -= center.x;
            x0[1] -= center.y;
            if kind == MpcKind::Tracking {
                reference -= center;
            }
            for ko in &mut self.keep_outs {
                ko.geometry.translate([-center.x, -center.y]);
            }
        }
        let result = self.mpc.solve(&MpcInput {
            initial_state: &x0,
            reference: &[reference.x, reference.y],
            keep_outs: &self.keep_outs,
            warm_start: WarmStart::ShiftPrevious,
        });
        let Ok(solution) = result else {
            return self.brake(scene);
        };
        self.stats.iterations += u64::from(solution.solver_iterations);
        let fell_back = !solution.status.has_plan();
        if fell_back {
            self.stats.fallbacks += 1;
        }
        self.planned.clear();
        self.planned.extend(
            (0..=solution.horizon).map(|k| Vec2::new(solution.state(k)[0], solution.state(k)[1])),
        );
        if shift {
            self.planned.iter_mut().for_each(|q| *q += center);
        }
        let u = solution.input(0);
        ControlOutcome {
            acceleration: scene.limits.clamp_acceleration(Vec2::new(u[0], u[1])),
            fell_back,
        }
    }

    fn reset(&mut self) {
        self.mpc.reset();
        self.planned.clear();
    }

    fn stats(&self) -> ControllerStats {
        self.stats
    }

    fn planned_positions(&self) -> &[Vec2] {
        &self.planned
    }
}

/// The serialisable recipe of an [`MpcController`]: `{"type": "mpc", "kind": "tracking", ...}`,
/// and the options of [`MpcController::new`]. As a [`ControllerConfig`], the agent's
/// [`ControlLimits`] override `params.u_max` and `params.v_max`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcControllerConfig {
    /// Tracking or shielding.
    pub kind: MpcKind,
    /// MPC parameters (paper defaults).
    #[serde(default)]
    pub params: DoubleIntegratorParams,
    /// Room for this many neighbours.
    #[serde(default = "one")]
    pub max_neighbours: usize,
    /// Room for this many obstacles.
    #[serde(default = "three")]
    pub max_obstacles: usize,
    /// Which solver (`auto`, `fast` or `clarabel`).
    #[serde(default)]
    pub backend: Backend,
    /// The fast path's starts (`one` or `sidesteps`).
    #[serde(default)]
    pub starts: Starts,
}

fn one() -> usize {
    1
}
fn three() -> usize {
    3
}

impl MpcControllerConfig {
    /// A controller of `kind` with `params`, room for one neighbour and three obstacles, on
    /// [`Backend::Auto`] (the fast path, with clarabel for anything it cannot finish) with one
    /// start: the defaults of the serialised form.
    pub fn new(kind: MpcKind, params: DoubleIntegratorParams) -> Self {
        Self {
            kind,
            params,
            max_neighbours: one(),
            max_obstacles: three(),
            backend: Backend::Auto,
            starts: Starts::One,
        }
    }

    /// Room for `max_neighbours` neighbours and `max_obstacles` obstacles (beyond them the
    /// nearest are kept).
    pub fn with_capacity(self, max_neighbours: usize, max_obstacles: usize) -> Self {
        Self {
            max_neighbours,
            max_obstacles,
            ..self
        }
    }

    /// On `backend`.
    pub fn with_backend(self, backend: Backend) -> Self {
        Self { backend, ..self }
    }

    /// With the fast path's `starts` (for example [`Starts::Sidesteps`]: 1.5–1.8 times the time
    /// on cold problems, the best plan more often).
    pub fn with_starts(self, starts: Starts) -> Self {
        Self { starts, ..self }
    }
}

#[typetag::serde(name = "mpc")]
impl ControllerConfig for MpcControllerConfig {
    fn build(
        &self,
        _agent_idx: usize,
        limits: ControlLimits,
    ) -> Result<Box<dyn LowLevelController + Send>, CoreError> {
        let params = DoubleIntegratorParams {
            u_max: limits.max_acceleration,
            v_max: limits.max_speed,
            ..self.params
        };
        MpcController::new(MpcControllerConfig { params, ..*self })
            .map(|c| Box::new(c) as Box<dyn LowLevelController + Send>)
            .map_err(|e| CoreError::Config {
                plugin: "controller",
                reason: e.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MpcSolver;
    use hrl_core::{AgentState, WorldDisk};

    #[test]
    fn controller_plans_within_the_scene_world() {
        let params = DoubleIntegratorParams::predator();
        let mut controller = MpcController::new(
            MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(0, 0),
        )
        .unwrap();
        let mut scene = Scene::new(
            0,
            AgentState::new(Vec2::new(4.0, 0.0), Vec2::new(1.0, 0.0)),
            ControlLimits {
                max_acceleration: params.u_max,
                max_speed: params.v_max,
            },
            params.dt,
        );
        scene.world = Some(WorldDisk {
            center: Vec2::zeros(),
            radius: 5.0,
        });
        let out = controller.control(&scene, &Command::Target(Vec2::new(12.0, 0.0)));
        assert!(!out.fell_back);
        let planned = controller.planned_positions();
        assert_eq!(planned.len(), params.horizon + 1);
        for p in &planned[1..] {
            assert!(p.norm() <= 5.0 + 1e-6, "planned {p} outside the 5 m world");
        }
        assert!(
            planned.iter().any(|p| p.norm() > 4.9),
            "the plan should press on the wall"
        );
    }

    /// Issue 24: a world centred away from the origin is planned around its own centre (it was
    /// taken as centred at the origin, so an agent inside it looked outside and braked), and
    /// the plan is the origin-centred one, shifted.
    #[test]
    fn a_world_off_the_origin_plans_as_the_same_world_at_the_origin() {
        let params = DoubleIntegratorParams::predator();
        let plan = |center: Vec2| {
            let mut controller = MpcController::new(
                MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(1, 1),
            )
            .unwrap();
            let mut scene = Scene::new(
                0,
                AgentState::new(center + Vec2::new(4.0, 0.0), Vec2::new(1.0, 0.0)),
                ControlLimits {
                    max_acceleration: params.u_max,
                    max_speed: params.v_max,
                },
                params.dt,
            );
            scene.world = Some(WorldDisk {
                center,
                radius: 5.0,
            });
            scene
                .obstacles
                .push(hrl_core::Obstacle::disk(center + Vec2::new(5.0, 3.0), 0.5));
            let out = controller.control(&scene, &Command::Target(center + Vec2::new(12.0, 1.0)));
            (out, controller.planned_positions().to_vec())
        };
        let (at_origin, planned_origin) = plan(Vec2::zeros());
        let center = Vec2::new(100.0, -50.0);
        let (shifted, planned) = plan(center);
        assert!(!at_origin.fell_back && !shifted.fell_back);
        assert!((at_origin.acceleration - shifted.acceleration).norm() < 1e-6);
        for (a, b) in planned_origin.iter().zip(&planned) {
            assert!((a + center - b).norm() < 1e-6, "{a} + {center} vs {b}");
            assert!((b - center).norm() <= 5.0 + 1e-6);
        }
    }

    #[test]
    fn the_starts_stay_through_a_rebuild() {
        let params = DoubleIntegratorParams::predator();
        let config = MpcControllerConfig::new(MpcKind::Tracking, params)
            .with_capacity(0, 1)
            .with_starts(Starts::Sidesteps);
        let mut controller = MpcController::new(config).unwrap();
        let starts = |c: &MpcController| c.solver().fast().map(|f| f.settings().starts);
        assert_eq!(starts(&controller), Some(Starts::Sidesteps));
        // A scene with other limits rebuilds the solver: the starts stay.
        let scene = Scene::new(
            0,
            AgentState::new(Vec2::new(0.0, 0.0), Vec2::new(0.5, 0.0)),
            ControlLimits {
                max_acceleration: 1.0,
                max_speed: 2.5,
            },
            params.dt,
        );
        let out = controller.control(&scene, &Command::Target(Vec2::new(10.0, 0.0)));
        assert!(!out.fell_back);
        let spec = controller.solver().spec();
        assert_eq!(starts(&controller), Some(Starts::Sidesteps));
        assert!(
            spec.hard
                .contains(&crate::HardConstraint::InputNorm { max: 1.0 })
        );
    }

    /// The agent of the crossing tests: at `(−1.5, 0)`, heading along +x at the top speed.
    fn crossing_scene(params: &DoubleIntegratorParams) -> Scene {
        Scene::new(
            0,
            AgentState::new(Vec2::new(-1.5, 0.0), Vec2::new(1.5, 0.0)),
            ControlLimits {
                max_acceleration: params.u_max,
                max_speed: params.v_max,
            },
            params.dt,
        )
    }

    /// The true motion of an obstacle crossing the agent's straight path: a disk centre
    /// starting at `(6, −5)`, moving at 1 m/s along +y, on the line `y = 0` at `t = 5 s`, about
    /// when an agent at full speed from `(−1.5, 0)` towards `(14, 0)` would be there too.
    fn crossing(t: f64) -> Vec2 {
        Vec2::new(6.0, -5.0 + t)
    }

    /// The obstacle of [`crossing`] at time `t` with its predicted motion for the horizon.
    fn moving(params: &DoubleIntegratorParams, t: f64) -> hrl_core::Obstacle {
        let (n, dt) = (params.horizon, params.dt);
        let prediction = (0..=n).map(|k| crossing(t + k as f64 * dt));
        hrl_core::Obstacle::moving_disk(crossing(t), 1.0, prediction)
    }

    /// Runs a tracking agent towards `(14, 0)` for 20 steps while the obstacle moves along
    /// [`crossing`]; `fill(t, scene)` puts the obstacle into the scene (as what it is, or as
    /// a stand-in) and `each(t, controller)` looks at each plan. Returns the closest the agent
    /// came to the obstacle's true centre.
    fn run_crossing(
        params: &DoubleIntegratorParams,
        capacity: [usize; 2],
        fill: impl Fn(f64, &mut Scene),
        mut each: impl FnMut(f64, &MpcController),
    ) -> f64 {
        let [max_neighbours, max_obstacles] = capacity;
        let mut controller = MpcController::new(
            MpcControllerConfig::new(MpcKind::Tracking, *params)
                .with_capacity(max_neighbours, max_obstacles),
        )
        .unwrap();
        let mut scene = crossing_scene(params);
        let mut closest = f64::INFINITY;
        let dt = params.dt;
        for step in 0..20 {
            let t = step as f64 * dt;
            scene.obstacles.clear();
            scene.neighbours.clear();
            fill(t, &mut scene);
            let out = controller.control(&scene, &Command::Target(Vec2::new(14.0, 0.0)));
            assert!(!out.fell_back, "step {step}");
            each(t, &controller);
            let (a, u) = (scene.agent, out.acceleration);
            scene.agent = AgentState::new(
                a.position + a.velocity * dt + 0.5 * u * dt * dt,
                a.velocity + u * dt,
            );
            closest = closest.min((scene.agent.position - crossing(t + dt)).norm());
        }
        closest
    }

    /// Issue 24: an obstacle moving across the agent's path is kept out of where it will be
    /// at each step of the horizon (it was always a fixed point at its current centre, and the
    /// agent ran into it).
    #[test]
    fn a_moving_obstacle_is_kept_out_of_where_it_will_be() {
        let params = DoubleIntegratorParams::predator();
        let tol = 0.05;
        let closest = run_crossing(
            &params,
            [0, 1],
            |t, scene| scene.obstacles.push(moving(&params, t)),
            |t, controller| {
                let [ko] = controller.keep_outs.as_slice() else {
                    panic!("one keep-out expected");
                };
                assert_eq!(ko.class, OBSTACLE_CLASS);
                let KeepOutGeometry::Trajectory(points) = &ko.geometry else {
                    panic!("a moving disk is a trajectory: {:?}", ko.geometry);
                };
                for (k, (q, planned)) in points
                    .iter()
                    .zip(controller.planned_positions())
                    .enumerate()
                {
                    let predicted = crossing(t + k as f64 * params.dt);
                    assert_eq!(Vec2::new(q[0], q[1]), predicted);
                    let d = (planned - predicted).norm();
                    assert!(
                        d >= params.r_obs - tol,
                        "t = {t}, k = {k}: plan {d} m from the obstacle"
                    );
                }
            },
        );
        assert!(closest >= params.r_obs - tol, "came within {closest} m");
        // The same obstacle seen only where it is now comes much closer: the test bites.
        let closest_static = run_crossing(
            &params,
            [0, 1],
            |t, scene| {
                scene
                    .obstacles
                    .push(hrl_core::Obstacle::disk(crossing(t), 1.0))
            },
            |_, _| {},
        );
        assert!(
            closest_static < params.r_obs - 1.0,
            "static: {closest_static} m"
        );
    }

    /// Issue 24: a moving obstacle is charged in the obstacle class (margin `r_obs`, weight
    /// `W_obs`), not the separation class a neighbour (the old workaround) is charged in.
    #[test]
    fn a_moving_obstacle_is_charged_in_the_obstacle_class() {
        let params = DoubleIntegratorParams {
            d_safe: 1.0,
            r_obs: 3.0,
            ..DoubleIntegratorParams::predator()
        };
        let tol = 0.05;
        let closest = run_crossing(
            &params,
            [1, 1],
            |t, scene| scene.obstacles.push(moving(&params, t)),
            |_, controller| {
                assert!(
                    controller
                        .keep_outs
                        .iter()
                        .all(|ko| ko.class == OBSTACLE_CLASS)
                );
            },
        );
        assert!(closest >= params.r_obs - tol, "came within {closest} m");
        // As a fake neighbour with the same predicted motion it only gets `d_safe`.
        let closest_as_neighbour = run_crossing(
            &params,
            [1, 1],
            |t, scene| {
                let ob = moving(&params, t);
                scene.neighbours.push(hrl_core::Neighbour {
                    state: AgentState::new(ob.center(), Vec2::new(0.0, 1.0)),
                    planned_positions: ob.planned_positions,
                    agent_idx: None,
                });
            },
            |_, controller| {
                assert!(
                    controller
                        .keep_outs
                        .iter()
                        .all(|ko| ko.class == SEPARATION_CLASS)
                );
            },
        );
        assert!(
            closest_as_neighbour < params.r_obs - 1.0,
            "neighbour: {closest_as_neighbour} m"
        );
    }

    /// A short prediction is extended at its last velocity (two points: constant velocity),
    /// and any other shape moves with its reference point, kept out of by its surface.
    #[test]
    fn moving_shapes_and_short_predictions_become_whole_horizon_trajectories() {
        let params = DoubleIntegratorParams::predator();
        let n = params.horizon;
        let two_points = [crossing(0.0), crossing(params.dt)];
        let mut boxed = hrl_core::Obstacle::moving_disk(crossing(0.0), 1.0, two_points);
        boxed.shape = parry2d_f64::shape::SharedShape::cuboid(1.0, 0.5);
        let mut scene = crossing_scene(&params);
        scene.obstacles.push(moving(&params, 0.0));
        scene.obstacles[0].planned_positions.truncate(2);
        scene.obstacles.push(boxed.clone());
        let mut controller = MpcController::new(
            MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(0, 2),
        )
        .unwrap();
        let out = controller.control(&scene, &Command::Target(Vec2::new(14.0, 0.0)));
        assert!(!out.fell_back);
        assert_eq!(controller.keep_outs.len(), 2);
        let points = controller
            .keep_outs
            .iter()
            .find_map(|ko| match &ko.geometry {
                KeepOutGeometry::Trajectory(points) => Some(points),
                _ => None,
            })
            .expect("the disk is a trajectory");
        let poses = controller
            .keep_outs
            .iter()
            .find_map(|ko| match &ko.geometry {
                KeepOutGeometry::ShapeTrajectory { poses, .. } => Some(poses),
                _ => None,
            })
            .expect("the box is a shape trajectory");
        assert!(
            controller
                .keep_outs
                .iter()
                .all(|ko| ko.class == OBSTACLE_CLASS)
        );
        assert_eq!((points.len(), poses.len()), (n + 1, n + 1));
        for k in 0..=n {
            let predicted = crossing(k as f64 * params.dt);
            assert!((Vec2::new(points[k][0], points[k][1]) - predicted).norm() < 1e-12);
            assert!((hrl_core::from_parry(poses[k].translation) - predicted).norm() < 1e-12);
            let planned = controller.planned_positions()[k];
            let mut at_k = boxed.clone();
            at_k.pose = poses[k];
            assert!(at_k.distance_to(planned) >= params.r_obs - 0.05, "k = {k}");
        }
        // A second call reuses the buffers of the first.
        let buffers = |c: &MpcController| {
            let mut ptrs: Vec<usize> = (c.keep_outs.iter())
                .filter_map(|ko| match &ko.geometry {
                    KeepOutGeometry::Trajectory(points) => Some(points.as_ptr() as usize),
                    KeepOutGeometry::ShapeTrajectory { poses, .. } => Some(poses.as_ptr() as usize),
                    _ => None,
                })
                .collect();
            ptrs.sort_unstable();
            ptrs
        };
        let first = buffers(&controller);
        controller.control(&scene, &Command::Target(Vec2::new(14.0, 0.0)));
        assert_eq!(buffers(&controller), first);
    }

    /// Static obstacles are fixed keep-outs, exactly as before moving obstacles: the
    /// controller's controls are bit for bit those of the solver given the points and shapes
    /// directly, step after step (warm starts included).
    #[test]
    fn static_obstacles_plan_as_fixed_keep_outs() {
        let params = DoubleIntegratorParams::predator();
        let mut controller = MpcController::new(
            MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(0, 3),
        )
        .unwrap();
        let mut direct = Mpc::new(
            params.tracking_spec(0, 3).unwrap(),
            Backend::Auto,
            &MpcSettings::default(),
        )
        .unwrap();
        let mut scene = Scene::new(
            0,
            AgentState::new(Vec2::new(-8.0, 0.2), Vec2::new(0.5, 0.0)),
            ControlLimits {
                max_acceleration: params.u_max,
                max_speed: params.v_max,
            },
            params.dt,
        );
        let mut boxed = hrl_core::Obstacle::disk(Vec2::new(6.0, -0.5), 1.0);
        boxed.shape = parry2d_f64::shape::SharedShape::cuboid(1.0, 0.6);
        scene.obstacles = vec![
            hrl_core::Obstacle::disk(Vec2::new(-2.0, 0.0), 1.0),
            hrl_core::Obstacle::disk(Vec2::new(2.0, 1.0), 1.5),
            boxed.clone(),
        ];
        let keep_outs = [
            KeepOutGeometry::Point([-2.0, 0.0]),
            KeepOutGeometry::Point([2.0, 1.0]),
            KeepOutGeometry::Shape {
                shape: boxed.shape,
                pose: boxed.pose,
            },
        ];
        let target = Vec2::new(12.0, 0.0);
        for step in 0..20 {
            let out = controller.control(&scene, &Command::Target(target));
            // The controller keeps the nearest first.
            let p = scene.agent.position;
            let mut order: Vec<usize> = (0..3).collect();
            order.sort_by(|&a, &b| {
                scene.obstacles[a]
                    .distance_to(p)
                    .total_cmp(&scene.obstacles[b].distance_to(p))
            });
            let direct_keep_outs: Vec<KeepOut> = order
                .iter()
                .map(|&i| KeepOut {
                    class: OBSTACLE_CLASS,
                    geometry: keep_outs[i].clone(),
                })
                .collect();
            let solution = direct
                .solve(&MpcInput {
                    initial_state: &scene.agent.to_array(),
                    reference: &[target.x, target.y],
                    keep_outs: &direct_keep_outs,
                    warm_start: WarmStart::ShiftPrevious,
                })
                .unwrap();
            assert!(!out.fell_back && solution.status.has_plan(), "step {step}");
            let u = scene
                .limits
                .clamp_acceleration(Vec2::new(solution.input(0)[0], solution.input(0)[1]));
            assert_eq!(out.acceleration, u, "step {step}");
            let a = scene.agent;
            scene.agent = AgentState::new(
                a.position + a.velocity * params.dt + 0.5 * u * params.dt.powi(2),
                a.velocity + u * params.dt,
            );
        }
    }
}
