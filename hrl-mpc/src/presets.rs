//! The paper's planar double-integrator MPCs and their parameters.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{MpcError, positive};
use crate::plan::CheckedSpec;
use crate::spec::{
    Fallback, HardConstraint, KeepOutClass, LinearDynamics, MAX_PENALTY_POWER, MpcSpec, Objective,
    SlackPenalty,
};

/// Index of the separation (agent–agent) keep-out class in the preset specs.
pub const SEPARATION_CLASS: usize = 0;
/// Index of the obstacle keep-out class in the preset specs.
pub const OBSTACLE_CLASS: usize = 1;

/// Parameters of the paper's per-agent MPC (planar double integrator, state
/// `[px, py, vx, vy]`, input `[ax, ay]`). Every field has the paper's value (predator bounds)
/// as default; the penalty weights and scales, which the paper does not give, default to
/// `W_sep = 1000`, `W_obs = 100,000` (obstacles first: with 1000 a far tracking target
/// outweighed the obstacle keep-out, docs/mpc.md) and `ε = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DoubleIntegratorParams {
    /// Horizon `N`.
    pub horizon: usize,
    /// Time step \[s\].
    pub dt: f64,
    /// Agent–agent safety distance `d_safe` \[m\].
    pub d_safe: f64,
    /// Agent–obstacle distance `r_obs` \[m\] (to the obstacle's reference point).
    pub r_obs: f64,
    /// World radius `r_world` \[m\] (world centred at the origin).
    pub r_world: f64,
    /// Acceleration bound `‖u‖ ≤ u_max`.
    pub u_max: f64,
    /// Speed bound `‖v‖ ≤ v_max`.
    pub v_max: f64,
    /// Diagonal of `Q` (tracking).
    pub q: [f64; 2],
    /// Diagonal of `R` (tracking).
    pub r: [f64; 2],
    /// Diagonal of `R0` (shielding, first input).
    pub r0: [f64; 2],
    /// Diagonal of `R_S` (shielding, later inputs).
    pub rs: [f64; 2],
    /// `W_sep`.
    pub w_sep: f64,
    /// `W_obs`.
    pub w_obs: f64,
    /// `ε_sep` (squared-distance units).
    pub eps_sep: f64,
    /// `ε_obs` (squared-distance units).
    pub eps_obs: f64,
    /// Penalty exponent `q` (the paper's 4).
    pub q_power: f64,
}

/// The paper's predator bounds: `‖u‖ ≤ 0.75`, `‖v‖ ≤ 1.5`.
pub const PREDATOR_BOUNDS: (f64, f64) = (0.75, 1.5);
/// The paper's prey bounds: `‖u‖ ≤ 1.0`, `‖v‖ ≤ 2.5`.
pub const PREY_BOUNDS: (f64, f64) = (1.0, 2.5);

impl Default for DoubleIntegratorParams {
    fn default() -> Self {
        Self::predator()
    }
}

fn diag(d: [f64; 2]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&d))
}

impl DoubleIntegratorParams {
    /// The paper's parameters with predator bounds.
    pub fn predator() -> Self {
        Self {
            horizon: 5,
            dt: 1.0,
            d_safe: 3.5,
            r_obs: 2.5,
            r_world: 20.0,
            u_max: PREDATOR_BOUNDS.0,
            v_max: PREDATOR_BOUNDS.1,
            q: [100.0, 100.0],
            r: [0.1, 0.1],
            r0: [100.0, 100.0],
            rs: [1.0, 1.0],
            w_sep: 1000.0,
            w_obs: 100_000.0,
            eps_sep: 1.0,
            eps_obs: 1.0,
            q_power: 4.0,
        }
    }

    /// The paper's parameters with prey bounds.
    pub fn prey() -> Self {
        Self {
            u_max: PREY_BOUNDS.0,
            v_max: PREY_BOUNDS.1,
            ..Self::predator()
        }
    }

    fn base(
        &self,
        objective: Objective,
        n_neighbours: usize,
        n_obstacles: usize,
    ) -> Result<CheckedSpec, MpcError> {
        positive("r_world", self.r_world)?;
        positive("u_max", self.u_max)?;
        positive("v_max", self.v_max)?;
        positive("d_safe", self.d_safe)?;
        positive("r_obs", self.r_obs)?;
        positive("w_sep", self.w_sep)?;
        positive("w_obs", self.w_obs)?;
        positive("eps_sep", self.eps_sep)?;
        positive("eps_obs", self.eps_obs)?;
        if !(1.0..=MAX_PENALTY_POWER).contains(&self.q_power) {
            return Err(MpcError::InvalidParameter {
                name: "q_power".into(),
                value: self.q_power,
                expected: format!("a number in [1, {MAX_PENALTY_POWER}]"),
            });
        }
        let spec = MpcSpec {
            dynamics: LinearDynamics::double_integrator_2d(self.dt)?,
            horizon: self.horizon,
            objective,
            hard: vec![
                HardConstraint::InputNorm { max: self.u_max },
                HardConstraint::StateNorm {
                    indices: vec![2, 3],
                    center: vec![0.0, 0.0],
                    radius: self.v_max,
                },
                HardConstraint::StateNorm {
                    indices: vec![0, 1],
                    center: vec![0.0, 0.0],
                    radius: self.r_world,
                },
            ],
            position: [0, 1],
            keep_outs: vec![
                KeepOutClass {
                    name: "separation".into(),
                    margin: self.d_safe,
                    penalty: SlackPenalty {
                        weight: self.w_sep,
                        scale: self.eps_sep,
                        power: self.q_power,
                    },
                    capacity: n_neighbours,
                },
                KeepOutClass {
                    name: "obstacle".into(),
                    margin: self.r_obs,
                    penalty: SlackPenalty {
                        weight: self.w_obs,
                        scale: self.eps_obs,
                        power: self.q_power,
                    },
                    capacity: n_obstacles,
                },
            ],
            fallback: Fallback::Brake {
                velocity: vec![2, 3],
            },
        };
        spec.check()
    }

    /// The tracking MPC: `Σ_{k<N} ‖p_k − τ‖²_Q + ‖u_k‖²_R` plus separation and obstacle
    /// keep-outs, room for `n_neighbours` and `n_obstacles` of them.
    ///
    /// # Errors
    /// Invalid parameters (named).
    pub fn tracking_spec(
        &self,
        n_neighbours: usize,
        n_obstacles: usize,
    ) -> Result<CheckedSpec, MpcError> {
        let output = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        self.base(
            Objective::Tracking {
                output,
                output_weight: diag(self.q),
                input_weight: diag(self.r),
                terminal_weight: None,
            },
            n_neighbours,
            n_obstacles,
        )
    }

    /// The shielding MPC: `‖u_ref − u_0‖²_{R0} + Σ_{k=1}^{N−1} ‖u_k‖²_{RS}` with the same
    /// constraints as [`tracking_spec`](Self::tracking_spec).
    ///
    /// # Errors
    /// Invalid parameters (named).
    pub fn shielding_spec(
        &self,
        n_neighbours: usize,
        n_obstacles: usize,
    ) -> Result<CheckedSpec, MpcError> {
        self.base(
            Objective::Shielding {
                first_input_weight: diag(self.r0),
                input_weight: diag(self.rs),
            },
            n_neighbours,
            n_obstacles,
        )
    }
}
