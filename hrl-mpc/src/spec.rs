//! The generic finite-horizon MPC spec: dynamics, objective, hard constraints, soft keep-outs.
//!
//! Conventions (see also `docs/mpc.md`):
//! - the horizon has inputs `u_0 … u_{N−1}` and states `x_0 … x_N`, `x_0` fixed by the data;
//! - input constraints hold on `k = 0..N−1`, state constraints on `k = 1..N` (`x_0` is data);
//! - soft keep-outs are `dist(p_k, geometry)² ≥ margin² − ξ_k` on `k = 0..N`, each slack penalised
//!   `weight·(ξ_k/scale)^power`; the `k = 0` slack is fixed by the data, so it enters the reported
//!   objective as a constant and is not a decision variable.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{MpcError, bounded, positive, size};
use crate::plan::CheckedSpec;

/// Discrete-time linear dynamics `x⁺ = A x + B u`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearDynamics {
    state_matrix: DMatrix<f64>,
    input_matrix: DMatrix<f64>,
}

impl LinearDynamics {
    /// Dynamics with state matrix `a` (n×n) and input matrix `b` (n×m).
    ///
    /// # Errors
    /// Non-square `a`, mismatched `b`, empty or non-finite matrices.
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>) -> Result<Self, MpcError> {
        if a.nrows() == 0 || a.nrows() != a.ncols() {
            return Err(MpcError::WrongSize {
                what: "state matrix A".into(),
                expected: "n×n with n ≥ 1".into(),
                got: format!("{}×{}", a.nrows(), a.ncols()),
            });
        }
        if b.nrows() != a.nrows() || b.ncols() == 0 {
            return Err(MpcError::WrongSize {
                what: "input matrix B".into(),
                expected: format!("{}×m with m ≥ 1", a.nrows()),
                got: format!("{}×{}", b.nrows(), b.ncols()),
            });
        }
        bounded("A", a.as_slice())?;
        bounded("B", b.as_slice())?;
        Ok(Self {
            state_matrix: a,
            input_matrix: b,
        })
    }

    /// The planar double integrator with time step `dt`: state `[px, py, vx, vy]`, input
    /// `[ax, ay]`, `p⁺ = p + v dt + ½ u dt²`, `v⁺ = v + u dt` (the paper's model).
    ///
    /// # Errors
    /// `dt` not finite and positive.
    pub fn double_integrator_2d(dt: f64) -> Result<Self, MpcError> {
        positive("dt", dt)?;
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 0.0, dt, 0.0, //
                0.0, 1.0, 0.0, dt, //
                0.0, 0.0, 1.0, 0.0, //
                0.0, 0.0, 0.0, 1.0,
            ],
        );
        let h = 0.5 * dt * dt;
        let b = DMatrix::from_row_slice(4, 2, &[h, 0.0, 0.0, h, dt, 0.0, 0.0, dt]);
        Self::new(a, b)
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.state_matrix.nrows()
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.input_matrix.ncols()
    }

    /// The state matrix `A`.
    pub fn state_matrix(&self) -> &DMatrix<f64> {
        &self.state_matrix
    }

    /// The input matrix `B`.
    pub fn input_matrix(&self) -> &DMatrix<f64> {
        &self.input_matrix
    }

    /// `A x + B u`.
    pub fn step(&self, state: &DVector<f64>, input: &DVector<f64>) -> DVector<f64> {
        &self.state_matrix * state + &self.input_matrix * input
    }
}

/// What the MPC minimises.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Objective {
    /// `Σ_{k=0}^{N−1} ‖C x_k − target‖²_Q + ‖u_k‖²_R` (+ `‖C x_N − target‖²_{Q_N}` if a terminal
    /// weight is given). The reference passed at solve time is the target (length = rows of C).
    Tracking {
        /// The output matrix `C` (which combination of states is tracked; positions for the paper).
        output: DMatrix<f64>,
        /// `Q`, symmetric positive semidefinite.
        output_weight: DMatrix<f64>,
        /// `R`, symmetric positive semidefinite.
        input_weight: DMatrix<f64>,
        /// `Q_N` on the final state; the paper has none.
        terminal_weight: Option<DMatrix<f64>>,
    },
    /// The shielding cost `‖u_ref − u_0‖²_{R0} + Σ_{k=1}^{N−1} ‖u_k‖²_{RS}`: stay close to the
    /// proposed input now, and spend little afterwards. The reference at solve time is `u_ref`.
    Shielding {
        /// `R0`, symmetric positive semidefinite.
        first_input_weight: DMatrix<f64>,
        /// `RS`, symmetric positive semidefinite.
        input_weight: DMatrix<f64>,
    },
}

impl Objective {
    /// Length of the reference vector a solve must provide.
    pub fn reference_len(&self, n_inputs: usize) -> usize {
        match self {
            Objective::Tracking { output, .. } => output.nrows(),
            Objective::Shielding { .. } => n_inputs,
        }
    }
}

/// A hard constraint, enforced exactly (to solver tolerance plus a tiny back-off).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum HardConstraint {
    /// `‖u_k‖ ≤ max` on `k = 0..N−1` (a second-order cone).
    InputNorm {
        /// Largest input norm.
        max: f64,
    },
    /// `‖x_k[indices] − center‖ ≤ radius` on `k = 1..N`: a velocity limit (indices of the
    /// velocity, centre 0) or a world disk (indices of the position).
    StateNorm {
        /// Which states.
        indices: Vec<usize>,
        /// Centre of the ball (same length as `indices`).
        center: Vec<f64>,
        /// Radius of the ball.
        radius: f64,
    },
    /// `lower ≤ u_k ≤ upper` component-wise on `k = 0..N−1` (infinite bounds allowed).
    InputBox {
        /// Lower bounds.
        lower: Vec<f64>,
        /// Upper bounds.
        upper: Vec<f64>,
    },
    /// `lower ≤ x_k ≤ upper` component-wise on `k = 1..N` (infinite bounds allowed).
    StateBox {
        /// Lower bounds.
        lower: Vec<f64>,
        /// Upper bounds.
        upper: Vec<f64>,
    },
}

/// The penalty `weight·(ξ/scale)^power` on a keep-out's slack `ξ` (squared-distance units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlackPenalty {
    /// `w > 0`.
    pub weight: f64,
    /// `ε > 0`, the slack that costs exactly `w`.
    pub scale: f64,
    /// `q ≥ 1`. Powers 1, 2, 4, 8 and 16 are encoded with second-order cones, other values
    /// with a power cone; both are exact.
    pub power: f64,
}

/// The largest penalty power `q` a spec may have (higher powers overflow `(ξ/ε)^q` for
/// ordinary violations; the paper's is 4).
pub const MAX_PENALTY_POWER: f64 = 16.0;
/// The smallest penalty scale `ε` a spec may have.
pub const MIN_PENALTY_SCALE: f64 = 1e-6;

impl SlackPenalty {
    /// The paper's choice with the defaults we document: `W = 1000`, `ε = 1`, `q = 4`.
    pub const PAPER: SlackPenalty = SlackPenalty {
        weight: 1000.0,
        scale: 1.0,
        power: 4.0,
    };

    /// `weight·(slack/scale)^power` for `slack ≥ 0`.
    pub fn value(&self, slack: f64) -> f64 {
        if slack <= 0.0 {
            0.0
        } else {
            self.weight * (slack / self.scale).powf(self.power)
        }
    }

    pub(crate) fn validate(&self, what: &str) -> Result<(), MpcError> {
        positive(&format!("{what} weight"), self.weight)?;
        positive(&format!("{what} scale"), self.scale)?;
        if self.scale < MIN_PENALTY_SCALE {
            return Err(MpcError::InvalidParameter {
                name: format!("{what} scale"),
                value: self.scale,
                expected: format!("≥ {MIN_PENALTY_SCALE:e} (smaller ones overflow the penalty)"),
            });
        }
        if !(1.0..=MAX_PENALTY_POWER).contains(&self.power) {
            return Err(MpcError::InvalidParameter {
                name: format!("{what} power"),
                value: self.power,
                expected: format!("a number in [1, {MAX_PENALTY_POWER}]"),
            });
        }
        Ok(())
    }

    /// How the penalty is encoded: `Some(m)` for `q = 2^m` (chained cones), `None` for a power cone.
    pub(crate) fn power_of_two(&self) -> Option<u32> {
        (0..=4).find(|m| (self.power - f64::from(1u32 << m)).abs() < 1e-12)
    }
}

/// A class of soft keep-out constraints sharing a margin and a penalty (e.g. "separation from
/// other agents" or "clearance from obstacles"), with room for up to `capacity` geometries per
/// solve. The solver's structure is built for the capacity; unused slots are switched off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeepOutClass {
    /// A name for messages and statistics.
    pub name: String,
    /// Keep `dist(p, geometry) ≥ margin` (for a point: the distance to the point, e.g. `d_safe`).
    pub margin: f64,
    /// Penalty on the violation `ξ = margin² − dist²`.
    pub penalty: SlackPenalty,
    /// Largest number of geometries of this class in one solve.
    pub capacity: usize,
}

/// What happens when no acceptable plan can be computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Fallback {
    /// Inputs minimising the next velocity `‖(A x + B u)[velocity]‖` (braking), projected onto
    /// the input constraints, over the whole horizon.
    Brake {
        /// Indices of the velocity states.
        velocity: Vec<usize>,
    },
    /// Zero inputs, projected onto the input constraints.
    ZeroInput,
}

/// A complete MPC problem family: everything but the per-solve data (initial state,
/// reference, keep-out geometries), which [`MpcInput`](crate::MpcInput) carries, and the
/// solvers' settings ([`MpcSettings`](crate::MpcSettings)). Solvers are built from it once
/// checked ([`check`](Self::check)).
/// Deserialising refuses unknown fields, so a spec written before the solvers' settings moved out
/// of it (a `settings` key) is an error naming the key, not settings silently dropped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSpec {
    /// The dynamics.
    pub dynamics: LinearDynamics,
    /// Number of steps, `1 ≤ N ≤` [`MAX_HORIZON`].
    pub horizon: usize,
    /// What to minimise.
    pub objective: Objective,
    /// Constraints that must hold.
    pub hard: Vec<HardConstraint>,
    /// Which two states are the planar position that keep-outs apply to.
    pub position: [usize; 2],
    /// Soft keep-out classes.
    pub keep_outs: Vec<KeepOutClass>,
    /// What to do when no plan can be computed.
    pub fallback: Fallback,
}

fn check_psd(what: &str, m: &DMatrix<f64>, n: usize) -> Result<(), MpcError> {
    if m.nrows() != n || m.ncols() != n {
        return Err(MpcError::WrongSize {
            what: what.into(),
            expected: format!("{n}×{n}"),
            got: format!("{}×{}", m.nrows(), m.ncols()),
        });
    }
    bounded(what, m.as_slice())?;
    let asym = (m - m.transpose()).abs().max();
    if asym > 1e-12 * (1.0 + m.abs().max()) {
        return Err(MpcError::InvalidSpec(format!("{what} must be symmetric")));
    }
    let min_eig = m.clone().symmetric_eigen().eigenvalues.min();
    if min_eig < -1e-12 * (1.0 + m.abs().max()) {
        return Err(MpcError::InvalidParameter {
            name: format!("smallest eigenvalue of {what}"),
            value: min_eig,
            expected: "≥ 0 (positive semidefinite)".into(),
        });
    }
    Ok(())
}

fn check_indices(what: &str, indices: &[usize], n: usize) -> Result<(), MpcError> {
    match indices.iter().find(|&&i| i >= n) {
        Some(i) => Err(MpcError::InvalidSpec(format!(
            "{what}: state index {i} out of range, expected < {n}"
        ))),
        None => Ok(()),
    }
}

fn check_box(what: &str, lower: &[f64], upper: &[f64], n: usize) -> Result<(), MpcError> {
    size(&format!("{what} lower"), n, lower.len())?;
    size(&format!("{what} upper"), n, upper.len())?;
    for (i, (l, u)) in lower.iter().zip(upper).enumerate() {
        if l.is_nan() || u.is_nan() || l > u || *l == f64::INFINITY || *u == f64::NEG_INFINITY {
            return Err(MpcError::InvalidSpec(format!(
                "{what} component {i}: bounds [{l}, {u}], expected lower ≤ upper, not NaN"
            )));
        }
    }
    Ok(())
}

/// The longest horizon a spec may have. The fast path's condensed problem holds dense
/// matrices of `(horizon · n_inputs)²` numbers (about 100 MB per solver at this bound with two
/// inputs), so an unbounded horizon read from a file could exhaust memory before any solve;
/// the paper's is 5.
pub const MAX_HORIZON: usize = 1_000;

impl MpcSpec {
    /// The spec checked once, with its derived sizes: what solvers are built from.
    ///
    /// # Errors
    /// As [`validate`](Self::validate).
    pub fn check(self) -> Result<CheckedSpec, MpcError> {
        CheckedSpec::new(self)
    }

    /// Checks every field ([`check`](Self::check) calls it).
    ///
    /// # Errors
    /// The first problem found, naming the field and what was expected.
    pub fn validate(&self) -> Result<(), MpcError> {
        let nx = self.dynamics.n_states();
        let nu = self.dynamics.n_inputs();
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return Err(MpcError::InvalidParameter {
                name: "horizon".into(),
                value: self.horizon as f64,
                expected: format!("an integer in 1..={MAX_HORIZON}"),
            });
        }
        match &self.objective {
            Objective::Tracking {
                output,
                output_weight,
                input_weight,
                terminal_weight,
            } => {
                if output.ncols() != nx || output.nrows() == 0 {
                    return Err(MpcError::WrongSize {
                        what: "output matrix C".into(),
                        expected: format!("p×{nx} with p ≥ 1"),
                        got: format!("{}×{}", output.nrows(), output.ncols()),
                    });
                }
                bounded("C", output.as_slice())?;
                check_psd("Q (output weight)", output_weight, output.nrows())?;
                check_psd("R (input weight)", input_weight, nu)?;
                if let Some(t) = terminal_weight {
                    check_psd("Q_N (terminal weight)", t, output.nrows())?;
                }
            }
            Objective::Shielding {
                first_input_weight,
                input_weight,
            } => {
                check_psd("R0 (first input weight)", first_input_weight, nu)?;
                check_psd("RS (input weight)", input_weight, nu)?;
            }
        }
        for h in &self.hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    positive("input norm bound", *max)?;
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    check_indices("state norm constraint", indices, nx)?;
                    if indices.is_empty() {
                        return Err(MpcError::InvalidSpec(
                            "state norm constraint with no indices".into(),
                        ));
                    }
                    size("state norm centre", indices.len(), center.len())?;
                    bounded("state norm centre", center)?;
                    positive("state norm radius", *radius)?;
                }
                HardConstraint::InputBox { lower, upper } => {
                    check_box("input box", lower, upper, nu)?
                }
                HardConstraint::StateBox { lower, upper } => {
                    check_box("state box", lower, upper, nx)?
                }
            }
        }
        check_indices("position", &self.position, nx)?;
        if self.position[0] == self.position[1] && !self.keep_outs.is_empty() {
            return Err(MpcError::InvalidSpec(
                "position indices must be two different states".into(),
            ));
        }
        for class in &self.keep_outs {
            positive(&format!("keep-out '{}' margin", class.name), class.margin)?;
            class
                .penalty
                .validate(&format!("keep-out '{}'", class.name))?;
        }
        if let Fallback::Brake { velocity } = &self.fallback {
            check_indices("brake fallback velocity", velocity, nx)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DoubleIntegratorParams;

    /// A spec survives a JSON round trip, and one with a key it does not have (the `settings`
    /// of specs before the solver trait) is refused with the key named.
    #[test]
    fn specs_round_trip_and_unknown_keys_are_refused() {
        let spec = DoubleIntegratorParams::predator()
            .tracking_spec(1, 3)
            .expect("the paper's tracking spec")
            .into_spec();
        let json = serde_json::to_value(&spec).expect("a spec serialises");
        let back: MpcSpec = serde_json::from_value(json.clone()).expect("and reads back");
        assert_eq!(back, spec);
        let mut old = json;
        old["settings"] = serde_json::json!({"max_iterations": 50});
        let err = serde_json::from_value::<MpcSpec>(old)
            .expect_err("an unknown key is refused")
            .to_string();
        assert!(err.contains("settings"), "{err}");
    }
}
