//! `hrl-core`'s `Hierarchical` composition driving `hrl-mpc`'s MPC controllers on the
//! `Waypoints` test environment: ROI targets tracked by the tracking MPC, random accelerations
//! filtered by the shielding MPC, and controllers built from typetag configs.

use std::cell::RefCell;
use std::rc::Rc;

use hrl_core::testing::Waypoints;
use hrl_core::{
    AccelerationBox, Command, ControlLimits, ControlOutcome, ControllerConfig, ControllerStats,
    DiskRoi, Environment, Episodic, Event, Hierarchical, HybridAction, LowLevelController,
    MultiAgentEnv, Policy, RandomPolicy, RoiTargets, Scene, Vec2,
};
use hrl_mpc::{DoubleIntegratorParams, MpcController, MpcControllerConfig, MpcKind};
use rand::SeedableRng;

/// `Waypoints`' actuation limits and world.
const LIMITS: ControlLimits = ControlLimits {
    max_acceleration: 1.0,
    max_speed: 2.0,
};

fn params() -> DoubleIntegratorParams {
    DoubleIntegratorParams {
        u_max: 1.0,
        v_max: 2.0,
        r_world: 10.0,
        ..DoubleIntegratorParams::predator()
    }
}

/// What a controller was asked and answered at one step.
#[derive(Debug, Clone, Copy)]
struct Record {
    velocity: Vec2,
    dt: f64,
    outcome: ControlOutcome,
}

/// Wraps a controller and records every call, so that the test sees the speed the controller
/// intends (`v + u dt`) before the environment clamps anything.
struct Recording<C> {
    inner: C,
    log: Rc<RefCell<Vec<Record>>>,
}

impl<C: LowLevelController> LowLevelController for Recording<C> {
    fn control(&mut self, scene: &Scene, command: &Command) -> ControlOutcome {
        let outcome = self.inner.control(scene, command);
        self.log.borrow_mut().push(Record {
            velocity: scene.agent.velocity,
            dt: scene.dt,
            outcome,
        });
        outcome
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn stats(&self) -> ControllerStats {
        self.inner.stats()
    }
    fn planned_positions(&self) -> &[Vec2] {
        self.inner.planned_positions()
    }
}

/// The two waypoints farthest apart, so that two agents can sit on them without breaking
/// their 3.5 m separation.
fn farthest_pair(refs: &[Vec2]) -> (usize, usize, f64) {
    let mut best = (0, 1, 0.0);
    for i in 0..refs.len() {
        for j in i + 1..refs.len() {
            let d = (refs[i] - refs[j]).norm();
            if d > best.2 {
                best = (i, j, d);
            }
        }
    }
    best
}

/// Steps with fixed ROI actions (`r′ = 0`: the target is the waypoint itself) until the
/// episode ends; checks every step. Returns the number of steps.
fn run_to_waypoints<C: LowLevelController>(
    env: &mut Hierarchical<Waypoints, RoiTargets<DiskRoi>, C>,
    seed: u64,
    log: &[Rc<RefCell<Vec<Record>>>],
) -> usize {
    env.reset(seed);
    let mut refs = Vec::new();
    env.env().references(0, &mut refs);
    let (a, b, apart) = farthest_pair(&refs);
    assert!(apart > 5.0, "seed {seed}: waypoints only {apart} m apart");
    let actions = [
        HybridAction::new(a, [0.0, 0.0]),
        HybridAction::new(b, [0.0, 0.0]),
    ];
    for step in 1..=100 {
        let outcome = env.step(&actions).expect("valid actions");
        assert!(
            !outcome
                .events
                .iter()
                .any(|e| matches!(e, Event::ControllerFallback { .. })),
            "seed {seed}, step {step}: a controller fell back: {:?}",
            outcome.events
        );
        assert!(
            !outcome
                .events
                .iter()
                .any(|e| matches!(e, Event::Collision { .. })),
            "seed {seed}, step {step}: {:?}",
            outcome.events
        );
        for agent in env.env().agents() {
            assert!(agent.velocity.norm() <= LIMITS.max_speed + 1e-6);
            assert!(agent.position.norm() <= 10.0 + 1e-6);
        }
        assert_eq!(env.last_commands()[0], Command::Target(refs[a]));
        assert_eq!(env.last_commands()[1], Command::Target(refs[b]));
        if outcome.terminated {
            let agents = env.env().agents();
            assert!((agents[0].position - refs[a]).norm() < 0.5);
            assert!((agents[1].position - refs[b]).norm() < 0.5);
            check_log(log);
            return step;
        }
    }
    panic!("seed {seed}: the agents did not reach their waypoints in 100 steps");
}

/// Every recorded control was an optimised plan within the limits, including the speed it
/// leads to.
fn check_log(log: &[Rc<RefCell<Vec<Record>>>]) {
    for (agent, records) in log.iter().enumerate() {
        let records = records.borrow();
        assert!(!records.is_empty());
        for (i, r) in records.iter().enumerate() {
            assert!(!r.outcome.fell_back, "agent {agent}, call {i}");
            let u = r.outcome.acceleration;
            assert!(
                u.norm() <= LIMITS.max_acceleration + 1e-9,
                "‖u‖ = {}",
                u.norm()
            );
            let v = r.velocity + u * r.dt;
            assert!(
                v.norm() <= LIMITS.max_speed + 1e-6,
                "agent {agent}, call {i}: intended speed {}",
                v.norm()
            );
        }
    }
}

/// One recording MPC controller of `kind` per log, room for one neighbour.
fn recording_controllers(
    kind: MpcKind,
    p: DoubleIntegratorParams,
    logs: &[Rc<RefCell<Vec<Record>>>],
) -> Vec<Option<Recording<MpcController>>> {
    logs.iter()
        .map(|log| {
            Some(Recording {
                inner: MpcController::new(MpcControllerConfig::new(kind, p).with_capacity(1, 0))
                    .expect("valid MPC parameters"),
                log: Rc::clone(log),
            })
        })
        .collect()
}

#[test]
fn tracking_mpc_drives_roi_targets_to_the_waypoints() {
    let p = params();
    let logs: Vec<_> = (0..2).map(|_| Rc::new(RefCell::new(Vec::new()))).collect();
    let mut controllers = recording_controllers(MpcKind::Tracking, p, &logs);
    let mut env = Hierarchical::new(
        Waypoints::new(2),
        RoiTargets(DiskRoi::new(1.0).unwrap()),
        |i| controllers[i].take().unwrap(),
    );
    assert_eq!(env.action_spec().n_choices, Some(3));
    let mut episodes = 0;
    for seed in 0..8 {
        env.reset(seed);
        let mut refs = Vec::new();
        env.env().references(0, &mut refs);
        if farthest_pair(&refs).2 <= 5.0 {
            continue;
        }
        logs.iter().for_each(|l| l.borrow_mut().clear());
        let steps = run_to_waypoints(&mut env, seed, &logs);
        assert!(steps < 100);
        episodes += 1;
    }
    assert!(episodes >= 4, "only {episodes} usable seeds");
    for c in env.controllers() {
        let stats = c.stats();
        assert_eq!(stats.fallbacks, 0);
        assert!(stats.calls > 0 && stats.iterations > 0);
        assert_eq!(c.planned_positions().len(), p.horizon + 1);
    }
}

#[test]
fn shielding_mpc_filters_random_accelerations_within_the_limits() {
    let p = params();
    let logs: Vec<_> = (0..2).map(|_| Rc::new(RefCell::new(Vec::new()))).collect();
    let mut controllers = recording_controllers(MpcKind::Shielding, p, &logs);
    let mut env = Hierarchical::new(Waypoints::new(2), AccelerationBox, |i| {
        controllers[i].take().unwrap()
    });
    let spec = env.action_spec();
    assert_eq!((spec.n_choices, spec.n_params), (None, 2));
    env.reset(11);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut obs = vec![0.0; env.observation_len()];
    let mut fallbacks = 0;
    for _ in 0..60 {
        let actions: Vec<_> = (0..2)
            .map(|i| {
                env.observe(i, &mut obs);
                RandomPolicy.act(i, &obs, &spec, &mut rng)
            })
            .collect();
        let outcome = env.step(&actions).unwrap();
        fallbacks += outcome
            .events
            .iter()
            .filter(|e| matches!(e, Event::ControllerFallback { .. }))
            .count();
        for agent in env.env().agents() {
            assert!(agent.velocity.norm() <= LIMITS.max_speed + 1e-6);
        }
        if outcome.done() {
            env.reset(12);
        }
    }
    assert_eq!(fallbacks, 0);
    check_log(&logs);
    let calls: usize = logs.iter().map(|l| l.borrow().len()).sum();
    assert_eq!(calls, 120);
}

fn config(json: &str) -> Result<Box<dyn ControllerConfig>, String> {
    serde_json::from_str(json).map_err(|e| e.to_string())
}

#[test]
fn controllers_build_from_typetag_configs() {
    // Referencing hrl_mpc keeps it linked, so its typetag registration is present.
    let _ = hrl_mpc::MpcControllerConfig {
        kind: MpcKind::Tracking,
        params: params(),
        max_neighbours: 1,
        max_obstacles: 0,
        backend: hrl_mpc::Backend::Auto,
        starts: hrl_mpc::Starts::One,
    };
    let cfg = config(r#"{"type":"mpc","kind":"tracking"}"#).unwrap();
    // Every backend can be named.
    for backend in ["auto", "fast", "clarabel"] {
        let named = format!(r#"{{"type":"mpc","kind":"tracking","backend":"{backend}"}}"#);
        assert!(config(&named).is_ok(), "{backend}");
    }
    let err = config(r#"{"type":"mpc","kind":"tracking","backend":"gpu"}"#)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(err.contains("gpu") && err.contains("clarabel"), "{err}");
    // The fast path's starts can be named, and a config with the sidesteps builds.
    let sidesteps = config(r#"{"type":"mpc","kind":"shielding","starts":"sidesteps"}"#).unwrap();
    assert!(sidesteps.build(0, LIMITS).is_ok());
    let err = config(r#"{"type":"mpc","kind":"tracking","starts":"many"}"#)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(err.contains("many") && err.contains("sidesteps"), "{err}");
    // The config-built controllers run the same episodes.
    let mut built: Vec<_> = (0..2)
        .map(|i| Some(cfg.build(i, LIMITS).unwrap()))
        .collect();
    let logs: Vec<_> = (0..2).map(|_| Rc::new(RefCell::new(Vec::new()))).collect();
    let mut controllers: Vec<_> = built
        .iter_mut()
        .zip(&logs)
        .map(|(c, log)| {
            Some(Recording {
                inner: c.take().unwrap(),
                log: Rc::clone(log),
            })
        })
        .collect();
    let mut env = Hierarchical::new(
        Waypoints::new(2),
        RoiTargets(DiskRoi::new(1.0).unwrap()),
        |i| controllers[i].take().unwrap(),
    );
    let seed = (0..8)
        .find(|&seed| {
            env.reset(seed);
            let mut refs = Vec::new();
            env.env().references(0, &mut refs);
            farthest_pair(&refs).2 > 5.0
        })
        .unwrap();
    run_to_waypoints(&mut env, seed, &logs);

    // A shielding config with its own parameters and capacities.
    let cfg = config(
        r#"{"type":"mpc","kind":"shielding","params":{"horizon":3,"d_safe":2.0},
            "max_neighbours":2,"max_obstacles":1}"#,
    )
    .unwrap();
    let mut c = cfg.build(0, LIMITS).unwrap();
    let scene = Scene::new(0, Default::default(), LIMITS, 1.0);
    let out = c.control(&scene, &Command::Acceleration(Vec2::new(0.3, -0.4)));
    assert!(!out.fell_back);
    assert!((out.acceleration - Vec2::new(0.3, -0.4)).norm() < 1e-5);
    assert_eq!(c.planned_positions().len(), 4);
    // The agent's limits override the config's bounds: a 3 m/s² request is cut to 1.
    let out = c.control(&scene, &Command::Acceleration(Vec2::new(3.0, 0.0)));
    assert!(!out.fell_back);
    assert!(
        (out.acceleration.norm() - 1.0).abs() < 1e-3,
        "{}",
        out.acceleration
    );
}

#[test]
fn bad_controller_configs_are_clear_errors() {
    let _ = MpcKind::Tracking; // keep hrl_mpc linked
    let err = config(r#"{"type":"mpc","kind":"fly"}"#).unwrap_err();
    for word in ["fly", "tracking", "shielding"] {
        assert!(err.contains(word), "{err:?} does not mention {word:?}");
    }
    let err = config(r#"{"type":"mpc"}"#).unwrap_err();
    assert!(err.contains("kind"), "{err}");
    let err = config(r#"{"type":"mpc","kind":"tracking","bogus":1}"#).unwrap_err();
    assert!(err.contains("bogus"), "{err}");
    let err = config(r#"{"type":"mpc","kind":"tracking","params":{"horizn":5}}"#).unwrap_err();
    assert!(err.contains("horizn"), "{err}");
    let err = config(r#"{"type":"mpcc","kind":"tracking"}"#).unwrap_err();
    for word in ["mpcc", "mpc", "pass_through"] {
        assert!(err.contains(word), "{err:?} does not mention {word:?}");
    }
    // Values that parse but cannot be built.
    let cfg = config(r#"{"type":"mpc","kind":"tracking","params":{"horizon":0}}"#).unwrap();
    let err = cfg.build(0, LIMITS).err().unwrap().to_string();
    assert!(
        err.contains("horizon") && err.contains("controller"),
        "{err}"
    );
    let cfg = config(r#"{"type":"mpc","kind":"tracking"}"#).unwrap();
    let bad_limits = ControlLimits {
        max_acceleration: -1.0,
        max_speed: 2.0,
    };
    let err = cfg.build(0, bad_limits).err().unwrap().to_string();
    assert!(err.contains("u_max"), "{err}");
}
