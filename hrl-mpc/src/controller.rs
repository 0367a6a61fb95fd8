//! The MPCs as `hrl-core` low-level controllers.

use hrl_core::{
    Command, ControlLimits, ControlOutcome, ControllerConfig, ControllerStats, CoreError,
    LowLevelController, Scene, Vec2,
};
use serde::{Deserialize, Serialize};

use crate::{
    Backend, DoubleIntegratorParams, KeepOut, KeepOutGeometry, Mpc, MpcError, MpcInput,
    OBSTACLE_CLASS, SEPARATION_CLASS, Starts, WarmStart,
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
/// Neighbours become separation keep-outs (their shared plan if it has `N + 1` points, else
/// their current position), obstacles become obstacle keep-outs: a disk obstacle by its centre
/// (the paper's `‖p − p_obs‖ ≥ r_obs`), any other shape by its surface. Beyond a class's
/// capacity the nearest are kept. A command of the wrong kind, bad scene data or a failed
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
    kind: MpcKind,
    params: DoubleIntegratorParams,
    mpc: Mpc,
    capacity: [usize; 2],
    keep_outs: Vec<KeepOut>,
    planned: Vec<Vec2>,
    stats: ControllerStats,
    starts: Starts,
}

impl MpcController {
    /// A controller of `kind` with `params`, room for `max_neighbours` and `max_obstacles`, on
    /// [`Backend::Auto`] (the fast path, with clarabel for anything it cannot finish).
    ///
    /// # Errors
    /// Invalid parameters.
    pub fn new(
        kind: MpcKind,
        params: &DoubleIntegratorParams,
        max_neighbours: usize,
        max_obstacles: usize,
    ) -> Result<Self, MpcError> {
        Self::with_backend(kind, params, max_neighbours, max_obstacles, Backend::Auto)
    }

    /// As [`new`](Self::new), on the given backend.
    ///
    /// # Errors
    /// Invalid parameters, or a backend that does not support the parameters.
    pub fn with_backend(
        kind: MpcKind,
        params: &DoubleIntegratorParams,
        max_neighbours: usize,
        max_obstacles: usize,
        backend: Backend,
    ) -> Result<Self, MpcError> {
        Self::build(
            kind,
            params,
            [max_neighbours, max_obstacles],
            backend,
            Starts::One,
        )
    }

    /// The same controller with the fast path's [`Starts`] (for example
    /// [`Starts::Sidesteps`]: about twice the time, the best plan more often).
    ///
    /// # Errors
    /// As [`FastMpc::new`](crate::FastMpc::new) for a spec the starts do not fit.
    pub fn with_starts(self, starts: Starts) -> Result<Self, MpcError> {
        let stats = self.stats;
        let mut c = Self::build(
            self.kind,
            &self.params,
            self.capacity,
            self.mpc.backend(),
            starts,
        )?;
        c.stats = stats;
        Ok(c)
    }

    fn build(
        kind: MpcKind,
        params: &DoubleIntegratorParams,
        [max_neighbours, max_obstacles]: [usize; 2],
        backend: Backend,
        starts: Starts,
    ) -> Result<Self, MpcError> {
        let mut spec = match kind {
            MpcKind::Tracking => params.tracking_spec(max_neighbours, max_obstacles)?,
            MpcKind::Shielding => params.shielding_spec(max_neighbours, max_obstacles)?,
        };
        spec.settings.starts = starts;
        Ok(Self {
            starts,
            kind,
            params: *params,
            mpc: Mpc::new(spec, backend)?,
            capacity: [max_neighbours, max_obstacles],
            keep_outs: Vec::new(),
            planned: Vec::new(),
            stats: ControllerStats::default(),
        })
    }

    /// Rebuilds the solver if the scene's time step, limits or world radius differ from the ones
    /// it was built for (the plan must use the scene's model); the world's centre is handled by
    /// the shift in `control`.
    fn adapt_to(&mut self, scene: &Scene) -> Result<(), MpcError> {
        let p = &self.params;
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(1.0);
        let r_world = scene.world.map_or(p.r_world, |w| w.radius);
        if same(p.dt, scene.dt)
            && same(p.u_max, scene.limits.max_acceleration)
            && same(p.v_max, scene.limits.max_speed)
            && same(p.r_world, r_world)
        {
            return Ok(());
        }
        let params = DoubleIntegratorParams {
            dt: scene.dt,
            u_max: scene.limits.max_acceleration,
            v_max: scene.limits.max_speed,
            r_world,
            ..self.params
        };
        let backend = self.mpc.backend();
        *self =
            Self::build(self.kind, &params, self.capacity, backend, self.starts).map(|mut c| {
                c.stats = self.stats;
                c
            })?;
        Ok(())
    }

    /// The underlying solver (its spec and detailed statistics).
    pub fn solver(&self) -> &Mpc {
        &self.mpc
    }

    fn fill_keep_outs(&mut self, scene: &Scene) {
        let horizon = self.mpc.spec().horizon;
        let p = scene.agent.position;
        self.keep_outs.clear();
        let mut neighbours: Vec<_> = scene.neighbours.iter().collect();
        neighbours.sort_by(|a, b| {
            (a.state.position - p)
                .norm()
                .total_cmp(&(b.state.position - p).norm())
        });
        for nb in neighbours.into_iter().take(self.capacity[0]) {
            let geometry = if nb.planned_positions.len() == horizon + 1 {
                KeepOutGeometry::Trajectory(
                    nb.planned_positions.iter().map(|q| [q.x, q.y]).collect(),
                )
            } else {
                KeepOutGeometry::Point([nb.state.position.x, nb.state.position.y])
            };
            self.keep_outs.push(KeepOut {
                class: SEPARATION_CLASS,
                geometry,
            });
        }
        let mut obstacles: Vec<_> = scene.obstacles.iter().collect();
        obstacles.sort_by(|a, b| a.distance_to(p).total_cmp(&b.distance_to(p)));
        for ob in obstacles.into_iter().take(self.capacity[1]) {
            let geometry = if ob.disk_radius().is_some() {
                let c = ob.center();
                KeepOutGeometry::Point([c.x, c.y])
            } else {
                KeepOutGeometry::Shape {
                    shape: ob.shape.clone(),
                    pose: ob.pose,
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
        let reference = match (self.kind, command) {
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
            if self.kind == MpcKind::Tracking {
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

/// The serialisable recipe of an [`MpcController`]: `{"type": "mpc", "kind": "tracking", ...}`.
/// The agent's [`ControlLimits`] override `params.u_max` and `params.v_max`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
        MpcController::build(
            self.kind,
            &params,
            [self.max_neighbours, self.max_obstacles],
            self.backend,
            self.starts,
        )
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
    use hrl_core::{AgentState, WorldDisk};

    #[test]
    fn controller_plans_within_the_scene_world() {
        let params = DoubleIntegratorParams::predator();
        let mut controller = MpcController::new(MpcKind::Tracking, &params, 0, 0).unwrap();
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
            let mut controller = MpcController::new(MpcKind::Tracking, &params, 1, 1).unwrap();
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
    fn with_starts_keeps_the_settings_through_a_rebuild() {
        let params = DoubleIntegratorParams::predator();
        let mut controller = MpcController::new(MpcKind::Tracking, &params, 0, 1)
            .unwrap()
            .with_starts(Starts::Sidesteps)
            .unwrap();
        assert_eq!(
            controller.solver().spec().settings.starts,
            Starts::Sidesteps
        );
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
        assert_eq!(spec.settings.starts, Starts::Sidesteps);
        assert!(
            spec.hard
                .contains(&crate::HardConstraint::InputNorm { max: 1.0 })
        );
    }
}
