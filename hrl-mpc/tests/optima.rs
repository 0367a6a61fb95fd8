//! Tests with known answers: closed-form optima (unconstrained LQ, shielding, q-power slack
//! penalties against a brute-force search), saturation, a keep-out that must be gone around,
//! fallbacks, bad input, warm starts and determinism.

use hrl_core::{AgentState, Command, ControlLimits, LowLevelController, Obstacle, Scene, Vec2};
use hrl_mpc::{
    Backend, ClarabelMpc, ClarabelSettings, DoubleIntegratorParams, Fallback, FastMpc,
    HardConstraint, KeepOut, KeepOutClass, KeepOutGeometry, LinearDynamics, MAX_HORIZON, Mpc,
    MpcController, MpcControllerConfig, MpcError, MpcInput, MpcKind, MpcSettings, MpcSolution,
    MpcSolver, MpcSpec, MpcStatus, OBSTACLE_CLASS, Objective, SEPARATION_CLASS, SlackPenalty,
    SolveFailure, WarmStart,
};
use nalgebra::{DMatrix, DVector};

/// Clarabel for a hand-made spec, checked first.
fn clarabel(spec: MpcSpec) -> Result<ClarabelMpc, MpcError> {
    ClarabelMpc::new(spec.check()?)
}

/// The fast path for a hand-made spec, checked first.
fn fast(spec: MpcSpec) -> Result<FastMpc, MpcError> {
    FastMpc::new(spec.check()?)
}

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn solve_cold(
    mpc: &mut ClarabelMpc,
    x0: &[f64],
    reference: &[f64],
    keep_outs: &[KeepOut],
) -> MpcSolution {
    mpc.solve(&MpcInput {
        initial_state: x0,
        reference,
        keep_outs,
        warm_start: WarmStart::Cold,
    })
    .expect("valid input")
}

fn obstacle(p: [f64; 2]) -> KeepOut {
    KeepOut {
        class: OBSTACLE_CLASS,
        geometry: KeepOutGeometry::Point(p),
    }
}

fn relative_error(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// The unconstrained finite-horizon LQ tracking problem
/// `min Σ_{k<N} ‖C x_k − τ‖²_Q + ‖u_k‖²_R (+ ‖C x_N − τ‖²_{Q_N})`, `x_{k+1} = A x_k + B u_k`,
/// solved in closed form by condensing `x_k = A^k x_0 + Σ_{j<k} A^{k−1−j} B u_j` and solving
/// the normal equations. Returns `(U*, J(U*))`.
struct Lq<'a> {
    a: &'a DMatrix<f64>,
    b: &'a DMatrix<f64>,
    c: &'a DMatrix<f64>,
    q: &'a DMatrix<f64>,
    r: &'a DMatrix<f64>,
    q_terminal: Option<&'a DMatrix<f64>>,
    horizon: usize,
}

impl Lq<'_> {
    /// `(A^k x0, G_k)` with `x_k = A^k x0 + G_k U`, for `k = 0..=N`.
    fn condensed(&self, x0: &DVector<f64>) -> Vec<(DVector<f64>, DMatrix<f64>)> {
        let (nx, nu, n) = (self.a.nrows(), self.b.ncols(), self.horizon);
        let mut out = Vec::with_capacity(n + 1);
        let mut free = x0.clone();
        let mut g = DMatrix::zeros(nx, n * nu);
        out.push((free.clone(), g.clone()));
        for k in 0..n {
            free = self.a * free;
            let mut next = self.a * &g;
            next.view_mut((0, k * nu), (nx, nu)).copy_from(self.b);
            g = next;
            out.push((free.clone(), g.clone()));
        }
        out
    }

    fn cost(&self, x0: &DVector<f64>, target: &DVector<f64>, u: &DVector<f64>) -> f64 {
        let nu = self.b.ncols();
        let mut x = x0.clone();
        let mut cost = 0.0;
        for k in 0..self.horizon {
            let e = self.c * &x - target;
            let uk = u.rows(k * nu, nu);
            cost += (e.transpose() * self.q * &e)[(0, 0)] + (uk.transpose() * self.r * uk)[(0, 0)];
            x = self.a * x + self.b * uk;
        }
        if let Some(qn) = self.q_terminal {
            let e = self.c * &x - target;
            cost += (e.transpose() * qn * &e)[(0, 0)];
        }
        cost
    }

    fn optimum(&self, x0: &DVector<f64>, target: &DVector<f64>) -> (DVector<f64>, f64) {
        let (nu, n) = (self.b.ncols(), self.horizon);
        let mut h = DMatrix::zeros(n * nu, n * nu);
        let mut g = DVector::zeros(n * nu);
        for k in 0..n {
            h.view_mut((k * nu, k * nu), (nu, nu)).copy_from(self.r);
        }
        for (k, (free, gk)) in self.condensed(x0).into_iter().enumerate() {
            let weight = if k < n {
                self.q
            } else if let Some(qn) = self.q_terminal {
                qn
            } else {
                continue;
            };
            let cg = self.c * &gk;
            h += cg.transpose() * weight * &cg;
            g += cg.transpose() * weight * (self.c * free - target);
        }
        let u = h.cholesky().expect("H is positive definite").solve(&(-g));
        let cost = self.cost(x0, target, &u);
        (u, cost)
    }
}

/// Settings with every hard bound far from active.
fn loose_params() -> DoubleIntegratorParams {
    DoubleIntegratorParams {
        u_max: 1e3,
        v_max: 1e3,
        r_world: 1e4,
        ..DoubleIntegratorParams::predator()
    }
}

// ---------------------------------------------------------------------------------------------
// 1. Unconstrained LQ
// ---------------------------------------------------------------------------------------------

fn assert_matches_lq(spec: MpcSpec, x0: &[f64], target: &[f64], q_terminal: bool) {
    let Objective::Tracking {
        output,
        output_weight,
        input_weight,
        terminal_weight,
    } = &spec.objective
    else {
        panic!("tracking spec expected");
    };
    assert_eq!(terminal_weight.is_some(), q_terminal);
    let lq = Lq {
        a: spec.dynamics.state_matrix(),
        b: spec.dynamics.input_matrix(),
        c: output,
        q: output_weight,
        r: input_weight,
        q_terminal: terminal_weight.as_ref(),
        horizon: spec.horizon,
    };
    let x0v = DVector::from_column_slice(x0);
    let tv = DVector::from_column_slice(target);
    let (u_star, j_star) = lq.optimum(&x0v, &tv);
    let mut mpc = clarabel(spec.clone()).expect("valid spec");
    let s = solve_cold(&mut mpc, x0, target, &[]);
    assert_eq!(s.status, MpcStatus::Solved);
    assert_eq!(s.inputs.len(), u_star.len());
    let worst = s
        .inputs
        .iter()
        .zip(u_star.iter())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-5,
        "inputs differ from the LQ optimum by {worst}:\n{:?}\n{:?}",
        s.inputs,
        u_star.as_slice()
    );
    assert!(
        relative_error(s.objective, j_star) < 1e-6,
        "objective {} vs closed form {j_star}",
        s.objective
    );
    // Without keep-outs the problem is convex: one subproblem suffices.
    assert_eq!(s.linearisations, 1);
}

#[test]
fn unconstrained_double_integrator_tracking_is_the_lq_optimum() {
    for (dt, horizon, x0, target) in [
        (1.0, 5, [1.0, 2.0, 0.5, -0.3], [5.0, -3.0]),
        (0.7, 8, [-4.0, 0.0, 0.0, 1.0], [0.0, 0.0]),
        (1.3, 1, [0.0, 0.0, 0.0, 0.0], [2.0, 1.0]),
        (0.5, 3, [3.0, -2.0, -1.0, 2.0], [-6.0, 4.0]),
    ] {
        let params = DoubleIntegratorParams {
            dt,
            horizon,
            q: [100.0, 40.0],
            r: [0.1, 0.7],
            ..loose_params()
        };
        assert_matches_lq(
            params.tracking_spec(0, 0).unwrap().into_spec(),
            &x0,
            &target,
            false,
        );
    }
}

#[test]
fn unconstrained_tracking_with_full_weights_is_the_lq_optimum() {
    let mut spec = loose_params().tracking_spec(0, 0).unwrap().into_spec();
    spec.horizon = 6;
    spec.objective = Objective::Tracking {
        output: DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        output_weight: DMatrix::from_row_slice(2, 2, &[100.0, 30.0, 30.0, 50.0]),
        input_weight: DMatrix::from_row_slice(2, 2, &[0.1, 0.05, 0.05, 0.2]),
        terminal_weight: Some(DMatrix::from_row_slice(2, 2, &[20.0, -5.0, -5.0, 10.0])),
    };
    assert_matches_lq(spec, &[1.0, -1.0, 0.3, 0.2], &[-2.0, 4.0], true);
}

/// A non-double-integrator system of another size: 3 states, 1 input, 1 output.
fn three_state_spec(terminal: bool) -> MpcSpec {
    let a = DMatrix::from_row_slice(3, 3, &[1.0, 0.1, 0.0, 0.0, 1.0, 0.1, 0.0, -0.05, 0.95]);
    let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.005, 0.1]);
    MpcSpec {
        dynamics: LinearDynamics::new(a, b).expect("valid dynamics"),
        horizon: 7,
        objective: Objective::Tracking {
            output: DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]),
            output_weight: DMatrix::from_element(1, 1, 10.0),
            input_weight: DMatrix::from_element(1, 1, 0.2),
            terminal_weight: terminal.then(|| DMatrix::from_element(1, 1, 30.0)),
        },
        hard: vec![HardConstraint::InputNorm { max: 1e4 }],
        position: [0, 1],
        keep_outs: Vec::new(),
        fallback: Fallback::ZeroInput,
    }
}

#[test]
fn unconstrained_three_state_one_input_system_is_the_lq_optimum() {
    assert_matches_lq(three_state_spec(false), &[0.0, 0.5, -1.0], &[2.0], false);
    assert_matches_lq(three_state_spec(true), &[1.0, -0.5, 0.2], &[-1.5], true);
    // No hard constraints at all.
    let mut spec = three_state_spec(false);
    spec.hard.clear();
    assert_matches_lq(spec, &[0.3, 0.0, 0.0], &[1.0], false);
}

// ---------------------------------------------------------------------------------------------
// 2. Shielding with nothing active
// ---------------------------------------------------------------------------------------------

#[test]
fn shielding_without_active_constraints_passes_the_reference_through() {
    let params = DoubleIntegratorParams::predator();
    let mut mpc = ClarabelMpc::new(params.shielding_spec(1, 2).unwrap()).unwrap();
    // Neighbour and obstacles far away: present but inactive.
    let keep_outs = [
        KeepOut {
            class: SEPARATION_CLASS,
            geometry: KeepOutGeometry::Point([-15.0, 10.0]),
        },
        obstacle([12.0, -12.0]),
        obstacle([0.0, 15.0]),
    ];
    for (x0, u_ref) in [
        ([0.0, 0.0, 0.0, 0.0], [0.3, -0.2]),
        ([5.0, -3.0, 0.4, 0.2], [-0.6, 0.1]),
        ([0.0, 0.0, 0.0, 0.0], [0.0, 0.0]),
    ] {
        let s = solve_cold(&mut mpc, &x0, &u_ref, &keep_outs);
        assert!(s.status.has_plan(), "{:?}", s.status);
        assert!(
            (s.input(0)[0] - u_ref[0]).abs() < 1e-6 && (s.input(0)[1] - u_ref[1]).abs() < 1e-6,
            "u_0 = {:?}, u_ref = {u_ref:?}",
            s.input(0)
        );
        for k in 1..s.horizon() {
            assert!(
                s.input(k).iter().all(|v| v.abs() < 1e-6),
                "u_{k} = {:?}",
                s.input(k)
            );
        }
        assert!(s.objective.abs() < 1e-9, "objective {}", s.objective);
        assert_eq!(s.max_slack, 0.0);
    }
}

// ---------------------------------------------------------------------------------------------
// 3. Saturated input
// ---------------------------------------------------------------------------------------------

#[test]
fn far_target_saturates_the_first_input_along_the_way() {
    let params = DoubleIntegratorParams::predator();
    let spec = params.tracking_spec(0, 0).unwrap();
    let backoff = ClarabelSettings::default().shared.hard_backoff;
    let mut mpc = ClarabelMpc::new(spec.clone()).unwrap();
    let s = solve_cold(&mut mpc, &[0.0; 4], &[15.0, 0.0], &[]);
    assert!(s.status.has_plan(), "{:?}", s.status);
    let u0 = s.input(0);
    let norm = u0[0].hypot(u0[1]);
    // The solver plans against `u_max − hard_backoff` (documented).
    assert!(
        norm <= params.u_max && norm >= params.u_max - backoff - 1e-6,
        "‖u_0‖ = {norm}"
    );
    assert!(u0[0] > 0.0 && u0[1].abs() < 1e-6, "u_0 = {u0:?}");

    // Without the back-off the bound itself is reached.
    let mut settings = ClarabelSettings::default();
    settings.shared.hard_backoff = 0.0;
    let mut mpc = ClarabelMpc::with_settings(spec, settings).unwrap();
    let s = solve_cold(&mut mpc, &[0.0; 4], &[15.0, 0.0], &[]);
    assert!(s.status.has_plan(), "{:?}", s.status);
    let u0 = s.input(0);
    assert!(
        (u0[0].hypot(u0[1]) - params.u_max).abs() < 1e-6,
        "‖u_0‖ = {}",
        u0[0].hypot(u0[1])
    );
    assert!(u0[0] > 0.0 && u0[1].abs() < 1e-6, "u_0 = {u0:?}");
}

// ---------------------------------------------------------------------------------------------
// 4. Going around a keep-out
// ---------------------------------------------------------------------------------------------

/// Distance from `c` to the segment `a`–`b`.
fn segment_distance(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ac = [c[0] - a[0], c[1] - a[1]];
    let t = ((ac[0] * ab[0] + ac[1] * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
    (ac[0] - t * ab[0]).hypot(ac[1] - t * ab[1])
}

/// Runs the MPC in closed loop (apply `u_0`, move to `x_1`, warm start from the shifted plan).
/// Returns the visited positions.
fn closed_loop(
    mpc: &mut ClarabelMpc,
    start: [f64; 4],
    target: [f64; 2],
    keep_outs: &[KeepOut],
    steps: usize,
) -> Vec<[f64; 2]> {
    let mut x = start;
    let mut visited = vec![[x[0], x[1]]];
    for _ in 0..steps {
        let s = mpc
            .solve(&MpcInput {
                initial_state: &x,
                reference: &target,
                keep_outs,
                warm_start: WarmStart::ShiftPrevious,
            })
            .expect("valid input");
        assert!(s.status.has_plan(), "{:?} at {x:?}", s.status);
        x.copy_from_slice(s.state(1));
        visited.push([x[0], x[1]]);
    }
    visited
}

fn assert_goes_around(visited: &[[f64; 2]], target: [f64; 2], centre: [f64; 2], r_obs: f64) {
    let last = visited[visited.len() - 1];
    let miss = (last[0] - target[0]).hypot(last[1] - target[1]);
    assert!(miss < 0.5, "ended {miss} m from the target: {visited:?}");
    let closest = visited
        .iter()
        .map(|p| (p[0] - centre[0]).hypot(p[1] - centre[1]))
        .fold(f64::INFINITY, f64::min);
    assert!(
        closest >= r_obs - 0.15,
        "came within {closest} of the obstacle centre: {visited:?}"
    );
}

#[test]
fn closed_loop_goes_around_an_obstacle_on_the_straight_line() {
    let params = DoubleIntegratorParams::predator();
    let (start, target, centre) = ([-6.0, 0.0, 0.0, 0.0], [6.0, 0.0], [0.0, 0.0]);
    assert!(segment_distance([start[0], start[1]], target, centre) < params.r_obs);
    let mut mpc = ClarabelMpc::new(params.tracking_spec(0, 1).unwrap()).unwrap();
    let visited = closed_loop(&mut mpc, start, target, &[obstacle(centre)], 30);
    assert_goes_around(&visited, target, centre, params.r_obs);
}

#[test]
fn closed_loop_goes_around_a_slightly_offset_obstacle() {
    let params = DoubleIntegratorParams::predator();
    let (start, target, centre) = ([-6.0, 0.0, 0.0, 0.0], [6.0, 0.0], [0.0, 0.2]);
    assert!(segment_distance([start[0], start[1]], target, centre) < params.r_obs);
    let mut mpc = ClarabelMpc::new(params.tracking_spec(0, 1).unwrap()).unwrap();
    let visited = closed_loop(&mut mpc, start, target, &[obstacle(centre)], 30);
    assert_goes_around(&visited, target, centre, params.r_obs);

    // The same through the `LowLevelController` interface, with a disk obstacle in the scene.
    let mut controller =
        MpcController::new(MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(0, 1))
            .unwrap();
    let limits = ControlLimits {
        max_acceleration: params.u_max,
        max_speed: params.v_max,
    };
    let mut scene = Scene::new(
        0,
        AgentState::new(Vec2::new(start[0], start[1]), Vec2::zeros()),
        limits,
        params.dt,
    );
    scene
        .obstacles
        .push(Obstacle::disk(Vec2::new(centre[0], centre[1]), 1.0));
    let mut visited = vec![[start[0], start[1]]];
    for _ in 0..30 {
        let out = controller.control(&scene, &Command::Target(Vec2::new(target[0], target[1])));
        assert!(!out.fell_back);
        assert!(out.acceleration.norm() <= params.u_max + 1e-9);
        let a = scene.agent;
        let v = a.velocity + out.acceleration * params.dt;
        let p = a.position + a.velocity * params.dt + 0.5 * out.acceleration * params.dt.powi(2);
        scene.agent = AgentState::new(p, v);
        visited.push([p.x, p.y]);
        assert!(v.norm() <= params.v_max + 1e-6);
    }
    assert_goes_around(&visited, target, centre, params.r_obs);
    assert_eq!(controller.stats().fallbacks, 0);
    assert_eq!(controller.stats().calls, 30);
}

#[test]
fn a_single_plan_deviates_around_an_obstacle_ahead() {
    let params = DoubleIntegratorParams::predator();
    let mut mpc = ClarabelMpc::new(params.tracking_spec(0, 1).unwrap()).unwrap();
    // Moving at full speed towards an obstacle 4.5 m ahead, slightly off the line.
    let x0 = [-4.5, 0.0, 1.5, 0.0];
    let centre = [0.0, 0.3];
    let s = solve_cold(&mut mpc, &x0, &[10.0, 0.0], &[obstacle(centre)]);
    assert!(s.status.has_plan(), "{:?}", s.status);
    let states: Vec<&[f64]> = (0..=s.horizon()).map(|k| s.state(k)).collect();
    let widest = states.iter().map(|x| x[1].abs()).fold(0.0, f64::max);
    assert!(widest > 0.5, "plan does not deviate: {states:?}");
    let closest = states
        .iter()
        .map(|x| (x[0] - centre[0]).hypot(x[1] - centre[1]))
        .fold(f64::INFINITY, f64::min);
    assert!(
        closest >= params.r_obs - 0.15,
        "plan within {closest}: {states:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// 5. q-power slack penalties against their closed form
// ---------------------------------------------------------------------------------------------

/// One-step single integrator `p_1 = u_0` (x_0 = 0) with a shielding cost, an input disk of
/// radius 2 and one point keep-out: the whole objective is a function of `u_0` in the plane.
#[derive(Debug, Clone, Copy)]
struct PenaltyCase {
    /// `R0 = r I`.
    r: f64,
    margin: f64,
    weight: f64,
    scale: f64,
    power: f64,
    obstacle: [f64; 2],
    u_ref: [f64; 2],
}

const INPUT_RADIUS: f64 = 2.0;

impl PenaltyCase {
    /// `R0 = I`, margin 1, `w = 2`, `ε = 0.5`, with this power, obstacle and proposal.
    fn unit(power: f64, obstacle: [f64; 2], u_ref: [f64; 2]) -> Self {
        Self {
            r: 1.0,
            margin: 1.0,
            weight: 2.0,
            scale: 0.5,
            power,
            obstacle,
            u_ref,
        }
    }

    fn spec(&self) -> MpcSpec {
        MpcSpec {
            dynamics: LinearDynamics::new(DMatrix::identity(2, 2), DMatrix::identity(2, 2))
                .expect("valid dynamics"),
            horizon: 1,
            objective: Objective::Shielding {
                first_input_weight: DMatrix::identity(2, 2) * self.r,
                input_weight: DMatrix::identity(2, 2),
            },
            hard: vec![HardConstraint::InputNorm { max: INPUT_RADIUS }],
            position: [0, 1],
            keep_outs: vec![KeepOutClass {
                name: "point".into(),
                margin: self.margin,
                penalty: SlackPenalty {
                    weight: self.weight,
                    scale: self.scale,
                    power: self.power,
                },
                capacity: 1,
            }],
            fallback: Fallback::ZeroInput,
        }
    }

    fn penalty(&self, p: [f64; 2]) -> f64 {
        let d2 = (p[0] - self.obstacle[0]).powi(2) + (p[1] - self.obstacle[1]).powi(2);
        let slack = (self.margin * self.margin - d2).max(0.0);
        self.weight * (slack / self.scale).powf(self.power)
    }

    /// `J(u) = r‖u_ref − u‖² + w(ξ_1/ε)^q + w(ξ_0/ε)^q` with `p_0 = 0`, `p_1 = u`.
    fn objective(&self, u: [f64; 2]) -> f64 {
        let d = [self.u_ref[0] - u[0], self.u_ref[1] - u[1]];
        self.r * (d[0] * d[0] + d[1] * d[1]) + self.penalty(u) + self.penalty([0.0, 0.0])
    }

    /// Minimum of `J` over the disk `‖u‖ ≤ 2` by grid search with repeated zooming, in two
    /// parametrisations (Cartesian, and polar about the keep-out point, where the kink of the
    /// penalty at `‖u − o‖ = margin` is a coordinate line); the better of the two.
    fn brute_force(&self) -> ([f64; 2], f64) {
        let cartesian = self.zoom_search(|z| z, [-INPUT_RADIUS; 2], [INPUT_RADIUS; 2]);
        let o = self.obstacle;
        let polar = self.zoom_search(
            |[rho, phi]| [o[0] + rho * phi.cos(), o[1] + rho * phi.sin()],
            [0.0, -std::f64::consts::PI],
            [2.0 * INPUT_RADIUS + o[0].hypot(o[1]), std::f64::consts::PI],
        );
        if cartesian.1 <= polar.1 {
            cartesian
        } else {
            polar
        }
    }

    fn zoom_search(
        &self,
        to_u: impl Fn([f64; 2]) -> [f64; 2],
        lo: [f64; 2],
        hi: [f64; 2],
    ) -> ([f64; 2], f64) {
        let mut best = ([0.0, 0.0], [0.0, 0.0], self.objective([0.0, 0.0]));
        let visit = |z: [f64; 2], best: &mut ([f64; 2], [f64; 2], f64)| {
            let u = to_u(z);
            if u[0].hypot(u[1]) <= INPUT_RADIUS {
                let j = self.objective(u);
                if j < best.2 {
                    *best = (z, u, j);
                }
            }
        };
        let n = 400;
        let mut step = [
            (hi[0] - lo[0]) / f64::from(n),
            (hi[1] - lo[1]) / f64::from(n),
        ];
        for i in 0..=n {
            for j in 0..=n {
                let z = [
                    lo[0] + f64::from(i) * step[0],
                    lo[1] + f64::from(j) * step[1],
                ];
                visit(z, &mut best);
            }
        }
        while step[0].max(step[1]) > 1e-14 {
            let centre = best.0;
            step = [step[0] / 10.0, step[1] / 10.0];
            for i in -20..=20 {
                for j in -20..=20 {
                    let z = [
                        centre[0] + f64::from(i) * step[0],
                        centre[1] + f64::from(j) * step[1],
                    ];
                    visit(z, &mut best);
                }
            }
        }
        (best.1, best.2)
    }

    fn check(&self, expect_slack: Option<bool>) {
        let mut mpc = clarabel(self.spec()).expect("valid spec");
        let encoding = mpc.penalty_encodings()[0];
        let expected_encoding = match self.power {
            1.0 => "linear",
            2.0 => "quadratic",
            4.0 | 8.0 | 16.0 => "chained second-order cones",
            _ => "power cone",
        };
        assert_eq!(encoding, expected_encoding, "q = {}", self.power);
        let keep_out = [KeepOut {
            class: 0,
            geometry: KeepOutGeometry::Point(self.obstacle),
        }];
        let s = solve_cold(&mut mpc, &[0.0, 0.0], &self.u_ref, &keep_out);
        assert!(s.status.has_plan(), "{self:?}: {:?}", s.status);
        let u = [s.input(0)[0], s.input(0)[1]];
        // The reported objective is the true one of the returned plan.
        let j_plan = self.objective(u);
        assert!(
            (s.objective - j_plan).abs() <= 1e-9 * j_plan.abs().max(1e-12),
            "{self:?}: reported {} but J(u) = {j_plan}",
            s.objective
        );
        // And it is the global minimum.
        let (u_best, j_best) = self.brute_force();
        assert!(
            (s.objective - j_best).abs() <= 1e-5 * j_best.abs().max(1e-4),
            "{self:?}: solver {} at {u:?}, brute force {j_best} at {u_best:?} ({} linearisations)",
            s.objective,
            s.linearisations
        );
        let slack = (self.margin.powi(2)
            - (u[0] - self.obstacle[0]).powi(2)
            - (u[1] - self.obstacle[1]).powi(2))
        .max(0.0);
        match expect_slack {
            Some(true) => assert!(slack > 1e-3, "{self:?}: slack {slack} at the optimum"),
            Some(false) => assert!(slack < 1e-6, "{self:?}: slack {slack} at the optimum"),
            None => {}
        }
    }
}

const POWERS: [f64; 6] = [1.0, 2.0, 3.0, 4.0, 8.0, 1.5];

#[test]
fn slack_penalties_match_their_closed_form_when_active() {
    for power in POWERS {
        let case = PenaltyCase::unit(power, [1.2, 0.0], [1.0, 0.0]);
        // q = 1 is an exact penalty here (its slope at ξ = 0 beats the tracking gradient):
        // the optimum sits on the keep-out boundary. Every q > 1 has zero slope at ξ = 0.
        case.check(Some(power > 1.0));
        // Off the symmetry axis.
        let case = PenaltyCase {
            obstacle: [1.2, 0.3],
            u_ref: [1.0, -0.2],
            ..case
        };
        case.check(None);
    }
}

#[test]
fn slack_penalties_match_their_closed_form_when_inactive() {
    for power in POWERS {
        let far = PenaltyCase::unit(power, [3.5, 0.0], [1.0, 0.0]);
        far.check(Some(false));
        // Only the k = 0 term is active: ξ_0 = 1 − 0.8² = 0.36 enters as a constant.
        let start_inside = PenaltyCase {
            obstacle: [0.8, 0.0],
            u_ref: [-0.5, 0.0],
            ..far
        };
        start_inside.check(Some(false));
        let mut mpc = clarabel(start_inside.spec()).unwrap();
        let s = solve_cold(
            &mut mpc,
            &[0.0, 0.0],
            &start_inside.u_ref,
            &[KeepOut {
                class: 0,
                geometry: KeepOutGeometry::Point(start_inside.obstacle),
            }],
        );
        let constant = 2.0 * (0.36f64 / 0.5).powf(power);
        assert!(
            relative_error(s.objective, constant) < 1e-6,
            "q = {power}: {} vs {constant}",
            s.objective
        );
        assert!((s.max_slack - 0.36).abs() < 1e-12, "{}", s.max_slack);
    }
}

// ---------------------------------------------------------------------------------------------
// 6. Fallbacks
// ---------------------------------------------------------------------------------------------

fn braking_plan(x0: [f64; 4], dt: f64, u_max: f64, horizon: usize) -> Vec<f64> {
    let mut x = x0;
    let mut plan = Vec::new();
    for _ in 0..horizon {
        let mut u = [-x[2] / dt, -x[3] / dt];
        let norm = u[0].hypot(u[1]);
        if norm > u_max {
            u = [u[0] * u_max / norm, u[1] * u_max / norm];
        }
        plan.extend_from_slice(&u);
        x = [
            x[0] + x[2] * dt + 0.5 * u[0] * dt * dt,
            x[1] + x[3] * dt + 0.5 * u[1] * dt * dt,
            x[2] + u[0] * dt,
            x[3] + u[1] * dt,
        ];
    }
    plan
}

fn assert_braking_fallback(s: &MpcSolution, x0: [f64; 4], params: &DoubleIntegratorParams) {
    assert!(matches!(s.status, MpcStatus::Fallback(_)), "{:?}", s.status);
    assert!(!s.status.has_plan());
    assert_eq!(s.status.name(), "fallback");
    assert!(
        s.inputs.iter().chain(&s.states).all(|v| v.is_finite()) && s.objective.is_finite(),
        "{s:?}"
    );
    let expected = braking_plan(x0, params.dt, params.u_max, params.horizon);
    for (a, b) in s.inputs.iter().zip(&expected) {
        assert!(
            (a - b).abs() < 1e-12,
            "{:?} vs braking {expected:?}",
            s.inputs
        );
    }
    assert_eq!(&s.states[..4], &x0[..]);
}

#[test]
fn infeasible_speed_falls_back_to_braking() {
    let params = DoubleIntegratorParams::predator();
    let mut mpc = ClarabelMpc::new(params.tracking_spec(1, 3).unwrap()).unwrap();
    let x0 = [0.0, 0.0, 10.0, 0.0];
    let s = solve_cold(&mut mpc, &x0, &[5.0, 0.0], &[obstacle([3.0, 3.0])]);
    assert_braking_fallback(&s, x0, &params);
    assert_eq!(s.input(0), &[-0.75, 0.0]);
    assert!(matches!(
        s.status,
        MpcStatus::Fallback(SolveFailure::Subproblem(_))
    ));
    let stats = mpc.stats();
    assert_eq!((stats.solves, stats.fallbacks, stats.solved), (1, 1, 0));
    // A shifted warm start after a fallback is a cold start, and the solver recovers.
    let s = mpc
        .solve(&MpcInput {
            initial_state: &[0.0, 0.0, 1.0, 0.0],
            reference: &[5.0, 0.0],
            keep_outs: &[],
            warm_start: WarmStart::ShiftPrevious,
        })
        .unwrap();
    assert!(s.status.has_plan(), "{:?}", s.status);
    assert_eq!(mpc.stats().fallbacks, 1);

    // Shielding too, and a diagonal velocity.
    let mut mpc = ClarabelMpc::new(params.shielding_spec(0, 0).unwrap()).unwrap();
    let x0 = [1.0, 2.0, -6.0, 8.0];
    let s = solve_cold(&mut mpc, &x0, &[0.5, 0.5], &[]);
    assert_braking_fallback(&s, x0, &params);
    assert!((s.input(0)[0] - 0.45).abs() < 1e-12 && (s.input(0)[1] + 0.6).abs() < 1e-12);
}

#[test]
fn positions_outside_the_world_fall_back() {
    let params = DoubleIntegratorParams::predator();
    let mut mpc = ClarabelMpc::new(params.tracking_spec(0, 0).unwrap()).unwrap();
    // Outside and at rest: braking is zero input.
    let x0 = [25.0, 0.0, 0.0, 0.0];
    let s = solve_cold(&mut mpc, &x0, &[0.0, 0.0], &[]);
    assert_braking_fallback(&s, x0, &params);
    assert!(s.inputs.iter().all(|&u| u == 0.0), "{:?}", s.inputs);
    // Inside, but too fast outwards to stop before the boundary.
    let x0 = [19.9, 0.0, 1.5, 0.0];
    let s = solve_cold(&mut mpc, &x0, &[0.0, 0.0], &[]);
    assert_braking_fallback(&s, x0, &params);
    assert_eq!(mpc.stats().fallbacks, 2);
}

#[test]
fn controller_reports_the_fallback_with_a_bounded_acceleration() {
    let params = DoubleIntegratorParams::predator();
    let limits = ControlLimits {
        max_acceleration: params.u_max,
        max_speed: params.v_max,
    };
    let mut controller =
        MpcController::new(MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(1, 3))
            .unwrap();
    let scene = Scene::new(
        0,
        AgentState::new(Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0)),
        limits,
        1.0,
    );
    let out = controller.control(&scene, &Command::Target(Vec2::new(5.0, 0.0)));
    assert!(out.fell_back);
    assert!(out.acceleration.norm() <= params.u_max + 1e-12);
    assert!((out.acceleration - Vec2::new(-0.75, 0.0)).norm() < 1e-12);
    assert_eq!(controller.stats().fallbacks, 1);
    assert_eq!(controller.solver().stats().fallbacks, 1);
    // A command of the wrong kind also brakes, and is counted.
    let scene = Scene::new(
        0,
        AgentState::new(Vec2::new(0.0, 0.0), Vec2::new(0.4, -0.3)),
        limits,
        1.0,
    );
    let out = controller.control(&scene, &Command::Acceleration(Vec2::new(0.1, 0.0)));
    assert!(out.fell_back);
    assert!((out.acceleration - Vec2::new(-0.4, 0.3)).norm() < 1e-12);
    // A NaN state is bad scene data: braking from a non-finite velocity is zero.
    let scene = Scene::new(
        0,
        AgentState::new(Vec2::new(f64::NAN, 0.0), Vec2::new(0.0, 0.0)),
        limits,
        1.0,
    );
    let out = controller.control(&scene, &Command::Target(Vec2::new(5.0, 0.0)));
    assert!(out.fell_back);
    assert!(out.acceleration.iter().all(|v| v.is_finite()));
    assert_eq!(controller.stats().fallbacks, 3);
    assert_eq!(controller.stats().calls, 3);
    // A good step afterwards does not fall back.
    let scene = Scene::new(0, AgentState::default(), limits, 1.0);
    let out = controller.control(&scene, &Command::Target(Vec2::new(5.0, 0.0)));
    assert!(!out.fell_back);
    assert!(out.acceleration.x > 0.0);
    assert_eq!(controller.planned_positions().len(), params.horizon + 1);
}

// ---------------------------------------------------------------------------------------------
// 7. Bad input is an error naming the field
// ---------------------------------------------------------------------------------------------

fn err_text<T: std::fmt::Debug>(result: Result<T, MpcError>) -> String {
    result.expect_err("bad input must be an error").to_string()
}

fn assert_mentions(text: &str, words: &[&str]) {
    for w in words {
        assert!(text.contains(w), "{text:?} does not mention {w:?}");
    }
}

#[test]
fn bad_solve_inputs_are_errors_naming_the_field() {
    let params = DoubleIntegratorParams::predator();
    let mut mpc = ClarabelMpc::new(params.tracking_spec(1, 1).unwrap()).unwrap();
    let x0 = [0.0; 4];
    let target = [1.0, 0.0];
    let mut solve = |x0: &[f64], reference: &[f64], keep_outs: &[KeepOut], warm| {
        mpc.solve(&MpcInput {
            initial_state: x0,
            reference,
            keep_outs,
            warm_start: warm,
        })
    };
    let cold = WarmStart::Cold;
    assert_mentions(
        &err_text(solve(&[0.0; 3], &target, &[], cold)),
        &["initial state", "3", "4"],
    );
    assert_mentions(
        &err_text(solve(&[0.0, f64::NAN, 0.0, 0.0], &target, &[], cold)),
        &["initial state", "NaN"],
    );
    assert_mentions(
        &err_text(solve(&[0.0, 0.0, f64::INFINITY, 0.0], &target, &[], cold)),
        &["initial state"],
    );
    assert_mentions(
        &err_text(solve(&x0, &[f64::NAN, 0.0], &[], cold)),
        &["reference", "NaN"],
    );
    assert_mentions(
        &err_text(solve(&x0, &[1.0], &[], cold)),
        &["reference", "1", "2"],
    );
    let bad_class = [KeepOut {
        class: 2,
        geometry: KeepOutGeometry::Point([1.0, 1.0]),
    }];
    assert_mentions(
        &err_text(solve(&x0, &target, &bad_class, cold)),
        &["class", "2"],
    );
    let too_many = [obstacle([1.0, 1.0]), obstacle([2.0, 2.0])];
    assert_mentions(
        &err_text(solve(&x0, &target, &too_many, cold)),
        &["capacity", "obstacle"],
    );
    let short = [KeepOut {
        class: SEPARATION_CLASS,
        geometry: KeepOutGeometry::Trajectory(vec![[1.0, 1.0]; 3]),
    }];
    assert_mentions(
        &err_text(solve(&x0, &target, &short, cold)),
        &["trajectory", "3", "6"],
    );
    let nan_point = [obstacle([f64::NAN, 1.0])];
    assert_mentions(
        &err_text(solve(&x0, &target, &nan_point, cold)),
        &["geometry"],
    );
    assert_mentions(
        &err_text(solve(&x0, &target, &[], WarmStart::Inputs(&[0.0; 3]))),
        &["warm-start"],
    );
    assert_mentions(
        &err_text(solve(&x0, &target, &[], WarmStart::Inputs(&[f64::NAN; 10]))),
        &["warm-start"],
    );
    // Errors leave the solver usable and are not counted as solves.
    let s = solve(&x0, &target, &[], cold).unwrap();
    assert_eq!(s.status, MpcStatus::Solved);
    assert_eq!(mpc.stats().solves, 1);
}

#[test]
fn invalid_preset_parameters_are_errors_naming_the_field() {
    let p = DoubleIntegratorParams::predator();
    let tracking = |params: DoubleIntegratorParams| params.tracking_spec(1, 1);
    assert_mentions(
        &err_text(tracking(DoubleIntegratorParams { horizon: 0, ..p })),
        &["horizon"],
    );
    assert_mentions(
        &err_text(tracking(DoubleIntegratorParams { r_obs: -1.0, ..p })),
        &["r_obs"],
    );
    // Issue 23: finite magnitudes that overflow the objective are refused (they solved with
    // `"objective": null`), and shown in exponent form rather than as 309 digits.
    let shielding = |params: DoubleIntegratorParams| params.shielding_spec(1, 1);
    assert_mentions(
        &err_text(tracking(DoubleIntegratorParams {
            q: [1e308, 1.0],
            ..p
        })),
        &["Q", "1e308", "1e12"],
    );
    assert_mentions(
        &err_text(tracking(DoubleIntegratorParams { w_obs: 1e308, ..p })),
        &["w_obs", "1e308"],
    );
    assert_mentions(
        &err_text(shielding(DoubleIntegratorParams {
            r0: [1e308, 1e308],
            ..p
        })),
        &["R0", "1e308"],
    );
    assert_mentions(
        &err_text(tracking(DoubleIntegratorParams {
            q_power: 1000.0,
            ..p
        })),
        &["q_power", "1000", "[1, 16]"],
    );
    assert_mentions(
        &err_text(tracking(DoubleIntegratorParams { eps_obs: 1e-9, ..p })),
        &["scale", "1e-9"],
    );
    assert!(
        tracking(DoubleIntegratorParams {
            q_power: 16.0,
            w_obs: 1e12,
            ..p
        })
        .is_ok()
    );
}

#[test]
fn preset_parameters_out_of_range_are_errors_naming_the_field() {
    let p = DoubleIntegratorParams::predator();
    type Case = (DoubleIntegratorParams, &'static [&'static str]);
    let tracking: [Case; 11] = [
        (DoubleIntegratorParams { d_safe: 0.0, ..p }, &["d_safe"]),
        (
            DoubleIntegratorParams { q_power: 0.5, ..p },
            &["q_power", "0.5"],
        ),
        (
            DoubleIntegratorParams {
                q_power: f64::NAN,
                ..p
            },
            &["power"],
        ),
        (DoubleIntegratorParams { eps_obs: 0.0, ..p }, &["eps_obs"]),
        (DoubleIntegratorParams { w_sep: -1.0, ..p }, &["w_sep"]),
        (DoubleIntegratorParams { dt: 0.0, ..p }, &["dt"]),
        (DoubleIntegratorParams { dt: -1.0, ..p }, &["dt"]),
        (DoubleIntegratorParams { u_max: 0.0, ..p }, &["u_max"]),
        (DoubleIntegratorParams { v_max: -2.0, ..p }, &["v_max"]),
        (
            DoubleIntegratorParams {
                r_world: f64::INFINITY,
                ..p
            },
            &["r_world"],
        ),
        // Indefinite Q through the presets.
        (
            DoubleIntegratorParams {
                q: [1.0, -1.0],
                ..p
            },
            &["Q", "eigenvalue"],
        ),
    ];
    for (params, words) in tracking {
        assert_mentions(&err_text(params.tracking_spec(1, 1)), words);
    }
    // R0 through shielding.
    let shielding: [Case; 2] = [
        (DoubleIntegratorParams { dt: f64::NAN, ..p }, &["dt"]),
        (
            DoubleIntegratorParams {
                r0: [-1.0, 1.0],
                ..p
            },
            &["R0"],
        ),
    ];
    assert!(p.shielding_spec(0, 0).is_ok());
    for (params, words) in shielding {
        assert_mentions(&err_text(params.shielding_spec(0, 0)), words);
    }
}

/// Hand-edited specs are validated when checked, before any solver is built.
#[test]
fn invalid_specs_are_errors_naming_the_field() {
    let p = DoubleIntegratorParams::predator();
    let base = p.tracking_spec(1, 1).unwrap().into_spec();
    let with_objective = |q: DMatrix<f64>| MpcSpec {
        objective: Objective::Tracking {
            output: DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
            output_weight: q,
            input_weight: DMatrix::identity(2, 2),
            terminal_weight: None,
        },
        ..base.clone()
    };
    assert_mentions(
        &err_text(clarabel(with_objective(DMatrix::from_row_slice(
            2,
            2,
            &[1.0, 1.0, 0.0, 1.0],
        )))),
        &["Q", "symmetric"],
    );
    assert_mentions(
        &err_text(clarabel(with_objective(DMatrix::from_row_slice(
            2,
            2,
            &[1.0, 2.0, 2.0, 1.0],
        )))),
        &["Q", "eigenvalue"],
    );
    assert_mentions(
        &err_text(clarabel(with_objective(DMatrix::identity(3, 3)))),
        &["Q", "2×2", "3×3"],
    );
    assert_mentions(
        &err_text(clarabel(MpcSpec {
            horizon: 0,
            ..base.clone()
        })),
        &["horizon"],
    );
    // Issue 23: a horizon read from a file is bounded before anything is allocated by it
    // (usize::MAX drove the fast path's dense matrices to the OOM killer).
    for horizon in [MAX_HORIZON + 1, 100_000, usize::MAX] {
        let spec = MpcSpec {
            horizon,
            ..base.clone()
        };
        assert_mentions(&err_text(fast(spec.clone())), &["horizon", "1..=1000"]);
        assert_mentions(&err_text(clarabel(spec)), &["horizon", "1..=1000"]);
    }
    assert!(
        fast(MpcSpec {
            horizon: 40,
            ..base.clone()
        })
        .is_ok()
    );
    let mut spec = base.clone();
    spec.hard.push(HardConstraint::StateNorm {
        indices: vec![2, 7],
        center: vec![0.0, 0.0],
        radius: 1.0,
    });
    assert_mentions(&err_text(clarabel(spec)), &["state index 7", "4"]);
    assert_mentions(
        &err_text(clarabel(MpcSpec {
            position: [0, 9],
            ..base.clone()
        })),
        &["position", "9"],
    );
    let mut spec = base.clone();
    spec.keep_outs[1].penalty.power = 0.5;
    assert_mentions(&err_text(clarabel(spec)), &["obstacle", "power"]);
    let mut spec = base.clone();
    spec.keep_outs[0].margin = -3.5;
    assert_mentions(&err_text(clarabel(spec)), &["separation", "margin"]);
    let mut spec = base.clone();
    spec.hard.push(HardConstraint::InputBox {
        lower: vec![1.0, 0.0],
        upper: vec![0.0, 1.0],
    });
    assert_mentions(&err_text(clarabel(spec)), &["input box"]);
    let mut spec = base.clone();
    spec.hard.push(HardConstraint::StateBox {
        lower: vec![0.0; 3],
        upper: vec![1.0; 3],
    });
    assert_mentions(&err_text(clarabel(spec)), &["state box"]);
    let mut spec = base;
    spec.fallback = Fallback::Brake {
        velocity: vec![2, 4],
    };
    assert_mentions(&err_text(clarabel(spec)), &["brake", "4"]);
}

/// Each solver checks its settings once, when it is built.
#[test]
fn invalid_settings_are_errors_naming_the_field() {
    let spec = DoubleIntegratorParams::predator()
        .tracking_spec(1, 1)
        .unwrap();
    let settings = ClarabelSettings {
        step_tolerance: 0.0,
        ..ClarabelSettings::default()
    };
    assert_mentions(
        &err_text(ClarabelMpc::with_settings(spec.clone(), settings)),
        &["tolerance"],
    );
    let mut settings = ClarabelSettings::default();
    settings.shared.hard_backoff = -1.0;
    assert_mentions(
        &err_text(ClarabelMpc::with_settings(spec.clone(), settings)),
        &["hard_backoff"],
    );
    let settings = hrl_mpc::FastSettings {
        max_newton_iterations: 0,
        ..hrl_mpc::FastSettings::default()
    };
    assert_mentions(
        &err_text(FastMpc::with_settings(spec, settings)),
        &["max_newton_iterations", "≥ 1"],
    );
}

#[test]
fn invalid_dynamics_are_errors_naming_the_matrix() {
    assert_mentions(
        &err_text(LinearDynamics::new(
            DMatrix::identity(2, 3),
            DMatrix::identity(2, 1),
        )),
        &["state matrix A"],
    );
    assert_mentions(
        &err_text(LinearDynamics::new(
            DMatrix::identity(2, 2),
            DMatrix::identity(3, 1),
        )),
        &["input matrix B"],
    );
    assert_mentions(
        &err_text(LinearDynamics::new(
            DMatrix::from_element(2, 2, f64::NAN),
            DMatrix::identity(2, 1),
        )),
        &["A"],
    );
    assert_mentions(
        &err_text(LinearDynamics::double_integrator_2d(0.0)),
        &["dt"],
    );
}

// ---------------------------------------------------------------------------------------------
// 8. Warm start
// ---------------------------------------------------------------------------------------------

struct Sequence {
    warm_objectives: Vec<f64>,
    cold_objectives: Vec<f64>,
    warm_linearisations: u32,
    cold_linearisations: u32,
}

/// Follows the warm-started closed loop; at every step also solves the same problem cold
/// with a second solver.
fn receding_horizon(
    spec: &MpcSpec,
    start: [f64; 4],
    target: [f64; 2],
    keep_outs: &[KeepOut],
    steps: usize,
) -> Sequence {
    let mut warm = clarabel(spec.clone()).expect("valid spec");
    let mut cold = clarabel(spec.clone()).expect("valid spec");
    let mut x = start;
    let mut out = Sequence {
        warm_objectives: Vec::new(),
        cold_objectives: Vec::new(),
        warm_linearisations: 0,
        cold_linearisations: 0,
    };
    for _ in 0..steps {
        let w = warm
            .solve(&MpcInput {
                initial_state: &x,
                reference: &target,
                keep_outs,
                warm_start: WarmStart::ShiftPrevious,
            })
            .expect("valid input");
        let c = solve_cold(&mut cold, &x, &target, keep_outs);
        assert!(w.status.has_plan() && c.status.has_plan());
        out.warm_objectives.push(w.objective);
        out.cold_objectives.push(c.objective);
        out.warm_linearisations += w.linearisations;
        out.cold_linearisations += c.linearisations;
        x.copy_from_slice(w.state(1));
    }
    assert_eq!(
        u64::from(out.warm_linearisations),
        warm.stats().linearisations
    );
    out
}

#[test]
fn warm_starts_find_the_cold_optimum_on_a_convex_like_sequence() {
    let params = DoubleIntegratorParams::predator();
    let spec = params.tracking_spec(1, 2).unwrap();
    // Keep-outs near the path but (almost) never active.
    let keep_outs = [
        KeepOut {
            class: SEPARATION_CLASS,
            geometry: KeepOutGeometry::Point([0.0, -4.0]),
        },
        obstacle([2.0, 3.2]),
        obstacle([-5.0, 4.0]),
    ];
    let seq = receding_horizon(&spec, [-10.0, 0.0, 0.0, 0.0], [10.0, 0.0], &keep_outs, 20);
    for (k, (w, c)) in seq
        .warm_objectives
        .iter()
        .zip(&seq.cold_objectives)
        .enumerate()
    {
        assert!(
            relative_error(*w, *c) < 1e-4,
            "step {k}: warm {w} vs cold {c}"
        );
    }
}

#[test]
fn warm_starts_need_no_more_linearisations_with_active_keep_outs() {
    let params = DoubleIntegratorParams::predator();
    let spec = params.tracking_spec(1, 3).unwrap();
    let keep_outs = [
        KeepOut {
            class: SEPARATION_CLASS,
            geometry: KeepOutGeometry::Point([4.0, -2.0]),
        },
        obstacle([-3.0, 0.4]),
        obstacle([3.0, 2.5]),
        obstacle([8.0, -1.0]),
    ];
    let seq = receding_horizon(&spec, [-10.0, 0.0, 0.0, 0.0], [12.0, 0.0], &keep_outs, 30);
    assert!(
        seq.warm_linearisations <= seq.cold_linearisations,
        "warm {} > cold {}",
        seq.warm_linearisations,
        seq.cold_linearisations
    );
    // Both runs solve real SCP problems here.
    assert!(
        seq.cold_linearisations > 30 + 10,
        "{}",
        seq.cold_linearisations
    );
}

// ---------------------------------------------------------------------------------------------
// 9. Determinism
// ---------------------------------------------------------------------------------------------

#[test]
fn identical_inputs_give_bit_identical_plans() {
    let params = DoubleIntegratorParams::prey();
    let keep_outs = [
        KeepOut {
            class: SEPARATION_CLASS,
            geometry: KeepOutGeometry::Point([2.0, 1.0]),
        },
        obstacle([4.0, -0.5]),
        obstacle([-1.0, 3.0]),
    ];
    let x0 = [-1.0, -1.0, 1.0, 0.5];
    let target = [9.0, 1.0];
    let solve = || {
        let mut mpc = ClarabelMpc::new(params.tracking_spec(1, 2).unwrap()).unwrap();
        solve_cold(&mut mpc, &x0, &target, &keep_outs)
    };
    let (a, b) = (solve(), solve());
    assert!(a.status.has_plan());
    assert!(
        a.max_slack > 0.0 || a.linearisations > 1,
        "keep-outs matter"
    );
    assert_eq!(a.inputs, b.inputs);
    assert_eq!(a.states, b.states);
    assert_eq!(a.objective.to_bits(), b.objective.to_bits());
    assert_eq!(a.linearisations, b.linearisations);

    // The same solver, used in between for something else and solved cold again.
    let mut mpc = ClarabelMpc::new(params.tracking_spec(1, 2).unwrap()).unwrap();
    let first = solve_cold(&mut mpc, &x0, &target, &keep_outs);
    let _ = solve_cold(
        &mut mpc,
        &[5.0, 5.0, 0.0, 0.0],
        &[-3.0, 0.0],
        &keep_outs[..1],
    );
    let again = solve_cold(&mut mpc, &x0, &target, &keep_outs);
    assert_eq!(first.inputs, a.inputs);
    assert_eq!(again.inputs, a.inputs);
}

// ---------------------------------------------------------------------------------------------
// Further known behaviour: boxes, the iteration limit
// ---------------------------------------------------------------------------------------------

#[test]
fn box_constraints_hold_and_bind() {
    let mut spec = DoubleIntegratorParams::predator()
        .tracking_spec(0, 0)
        .unwrap()
        .into_spec();
    let inf = f64::INFINITY;
    spec.hard.push(HardConstraint::InputBox {
        lower: vec![-0.2, -inf],
        upper: vec![0.2, 0.1],
    });
    spec.hard.push(HardConstraint::StateBox {
        lower: vec![-inf, -1.0, -inf, -inf],
        upper: vec![2.0, inf, 0.5, inf],
    });
    let mut mpc = clarabel(spec).unwrap();
    let s = solve_cold(&mut mpc, &[0.0; 4], &[5.0, 3.0], &[]);
    assert!(s.status.has_plan(), "{:?}", s.status);
    for k in 0..s.horizon() {
        let u = s.input(k);
        assert!((-0.2 - 1e-9..=0.2 + 1e-9).contains(&u[0]), "u_{k} = {u:?}");
        assert!(u[1] <= 0.1 + 1e-9, "u_{k} = {u:?}");
        assert!(u[0].hypot(u[1]) <= 0.75 + 1e-9);
    }
    for k in 1..=s.horizon() {
        let x = s.state(k);
        assert!(
            x[0] <= 2.0 + 1e-6 && x[1] >= -1.0 - 1e-6 && x[2] <= 0.5 + 1e-6,
            "x_{k} = {x:?}"
        );
    }
    // The target lies beyond every bound: the box binds.
    assert!(
        s.input(0)[0] > 0.2 - 1e-3 && s.input(0)[1] > 0.1 - 1e-3,
        "{:?}",
        s.input(0)
    );
    // An initial state outside a state box is infeasible: fallback.
    let s = solve_cold(&mut mpc, &[0.0, 0.0, 3.0, 0.0], &[5.0, 3.0], &[]);
    assert!(matches!(s.status, MpcStatus::Fallback(_)), "{:?}", s.status);
}

#[test]
fn the_iteration_limit_returns_a_valid_plan_no_better_than_the_converged_one() {
    let params = DoubleIntegratorParams::predator();
    let spec = params.tracking_spec(0, 1).unwrap();
    let one_linearisation = ClarabelSettings {
        max_linearisations: 1,
        ..ClarabelSettings::default()
    };
    let x0 = [-5.0, 0.0, 1.5, 0.0];
    let keep_outs = [obstacle([0.0, 0.6])];
    let mut limited = ClarabelMpc::with_settings(spec.clone(), one_linearisation).unwrap();
    let first = solve_cold(&mut limited, &x0, &[6.0, 0.0], &keep_outs);
    assert!(
        matches!(
            first.status,
            MpcStatus::NotConverged(hrl_mpc::ScpStop::IterationLimit)
        ),
        "{:?}",
        first.status
    );
    assert!(first.status.has_plan());
    assert_eq!(first.status.name(), "not_converged");
    assert_eq!(first.linearisations, 1);
    assert_eq!(limited.stats().not_converged, 1);
    let mut full = ClarabelMpc::new(spec).unwrap();
    let converged = solve_cold(&mut full, &x0, &[6.0, 0.0], &keep_outs);
    assert_eq!(converged.status, MpcStatus::Solved);
    assert!(converged.linearisations > 1);
    // SCP never increases the true objective.
    assert!(
        converged.objective <= first.objective * (1.0 + 1e-9),
        "{} > {}",
        converged.objective,
        first.objective
    );
    for s in [&first, &converged] {
        for k in 1..=s.horizon() {
            let x = s.state(k);
            assert!(x[2].hypot(x[3]) <= params.v_max + 1e-6);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Known defects (ignored until fixed)
// ---------------------------------------------------------------------------------------------

#[test]
fn non_finite_shape_keep_outs_are_errors() {
    use parry2d_f64::math::{Pose, Vector};
    use parry2d_f64::shape::SharedShape;
    let params = DoubleIntegratorParams::predator();
    let mut mpc = ClarabelMpc::new(params.tracking_spec(0, 1).unwrap()).unwrap();
    for (shape, angle) in [
        (SharedShape::cuboid(1.0, 1.0), f64::NAN),
        (SharedShape::cuboid(f64::NAN, 1.0), 0.0),
    ] {
        let keep_out = [KeepOut {
            class: OBSTACLE_CLASS,
            geometry: KeepOutGeometry::Shape {
                shape,
                pose: Pose::new(Vector::new(2.0, 0.0), angle),
            },
        }];
        let result = mpc.solve(&MpcInput {
            initial_state: &[0.0; 4],
            reference: &[5.0, 0.0],
            keep_outs: &keep_out,
            warm_start: WarmStart::Cold,
        });
        assert_mentions(&err_text(result), &["geometry"]);
    }
}

#[test]
fn braking_fallback_survives_huge_finite_states() {
    let params = DoubleIntegratorParams::predator();
    let mut mpc = ClarabelMpc::new(params.tracking_spec(0, 0).unwrap()).unwrap();
    // Beyond 1e12 the data is numerically meaningless: a clear error naming the field.
    let err = mpc
        .solve(&MpcInput {
            initial_state: &[0.0, 0.0, 1e200, 0.0],
            reference: &[1.0, 0.0],
            keep_outs: &[],
            warm_start: WarmStart::Cold,
        })
        .unwrap_err()
        .to_string();
    assert_mentions(&err, &["initial state[2]"]);
    // Huge but accepted: full braking, finite objective.
    let s = solve_cold(&mut mpc, &[0.0, 0.0, 1e11, 0.0], &[1.0, 0.0], &[]);
    assert!(matches!(s.status, MpcStatus::Fallback(_)), "{:?}", s.status);
    assert_eq!(s.input(0), &[-0.75, 0.0]);
    assert!(s.objective.is_finite(), "objective {}", s.objective);
}

#[test]
fn controller_does_not_silently_use_another_time_step() {
    let params = DoubleIntegratorParams::predator();
    let mut controller =
        MpcController::new(MpcControllerConfig::new(MpcKind::Tracking, params).with_capacity(0, 0))
            .unwrap();
    let dt = 0.1;
    let scene = Scene::new(
        0,
        AgentState::new(Vec2::zeros(), Vec2::new(1.0, 0.0)),
        ControlLimits {
            max_acceleration: params.u_max,
            max_speed: params.v_max,
        },
        dt,
    );
    let out = controller.control(&scene, &Command::Target(Vec2::new(0.5, 0.0)));
    if !out.fell_back {
        // The plan's first step must be the scene's model: p_1 = p_0 + v dt + ½ u dt².
        let p1 = controller.planned_positions()[1];
        let expected = Vec2::new(dt, 0.0) + 0.5 * out.acceleration * dt * dt;
        assert!(
            (p1 - expected).norm() < 1e-6,
            "planned p_1 = {p1:?}, the scene's model gives {expected:?}"
        );
    }
}

/// Closest approach to the obstacle centre of the closed loop at full speed towards it, the
/// target far behind it.
fn closest_approach_at_full_speed(params: &DoubleIntegratorParams) -> f64 {
    let (start, target, centre) = ([-8.0, 0.0, params.v_max, 0.0], [20.0, 0.3], [0.0, 0.0]);
    let spec = params.tracking_spec(0, 1).expect("the preset is valid");
    let mut mpc = Mpc::new(spec, Backend::Auto, &MpcSettings::default())
        .expect("the fast path fits the preset");
    let mut x = start;
    let mut closest = f64::INFINITY;
    for _ in 0..30 {
        let s = mpc
            .solve(&MpcInput {
                initial_state: &x,
                reference: &target,
                keep_outs: &[obstacle(centre)],
                warm_start: WarmStart::ShiftPrevious,
            })
            .expect("valid input");
        assert!(s.status.has_plan(), "{:?} at {x:?}", s.status);
        x.copy_from_slice(s.state(1));
        closest = closest.min((x[0] - centre[0]).hypot(x[1] - centre[1]));
    }
    closest
}

#[test]
fn a_far_target_behind_an_obstacle_at_full_speed_keeps_the_agent_out_of_the_keep_out() {
    let params = DoubleIntegratorParams::predator();
    let closest = closest_approach_at_full_speed(&params);
    assert!(
        closest >= params.r_obs - 0.2,
        "came within {closest} m of the obstacle centre (keep-out {} m)",
        params.r_obs
    );
}
