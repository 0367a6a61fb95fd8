//! The fast path's extra starts ([`Starts::Sidesteps`](crate::Starts::Sidesteps)).
//!
//! A local method started once finds the best of the problem's homotopy classes (which side of
//! each keep-out the plan passes) only when its start lies in that class. The sidestep starts
//! steer the velocity, as the braking fallback steers it to zero, towards 0.9 of the speed
//! bound at ±90° from the direction the objective pulls in: the tracking target's direction from
//! the position, or for shielding the velocity three steps of the proposed input would give. The
//! set (the braking start and these two) was chosen on 500 + 500 random problems among zero
//! inputs, 24 headings and the keep-out tangents, and checked on 500 + 500 others
//! (docs/mpc.md, "Sidestep starts"). The reverse start steers against the pull; it runs only
//! where a sidestep converged to a local optimum of its own or failed, and reaches the plans
//! that brake and back away from an obstacle driven at (docs/mpc.md, "The reverse start").

use nalgebra::{DMatrix, DVector};

use crate::plan::{CheckedSpec, mul_add};
use crate::{Fallback, HardConstraint, MpcSpec, Objective};

/// Fraction of the speed bound the sidestep starts steer to.
const SPEED_FRACTION: f64 = 0.9;
/// Fraction of the input bound the sidestep starts use at most.
const INPUT_FRACTION: f64 = 0.95;
/// Shielding: the pull is the velocity after this many steps of the proposed input.
const SHIELD_LOOKAHEAD: f64 = 3.0;
/// An extra start stops once every input of its iterate is within this fraction of the input
/// bound of the best plan so far (it would end there): on the 500 + 500 problems it halves the
/// extra starts' iterations and changes the best known in one case of 2,000 (docs/mpc.md).
const MERGE_FRACTION: f64 = 0.4;

/// Where an extra start steers the velocity, relative to the direction the objective pulls in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Heading {
    /// 90° to the left of the pull (counter-clockwise).
    Left,
    /// 90° to the right.
    Right,
    /// Against the pull: the reverse start, run only where a sidestep found another local
    /// optimum or failed (`FastMpc`'s plan).
    Back,
}

/// What the objective pulls towards.
#[derive(Debug, Clone)]
enum Pull {
    /// The tracking reference is the position: pull towards it.
    Target,
    /// Shielding: the velocity the proposed input would give (`B_v` maps an input to it).
    ProposedInput { input_to_velocity: DMatrix<f64> },
}

/// Everything the sidestep starts need from a spec, checked once.
#[derive(Debug, Clone)]
pub(crate) struct Sidesteps {
    position: [usize; 2],
    velocity: [usize; 2],
    /// `u = gain · x + pinv · w` steers the next velocity to `w` (least squares).
    gain: DMatrix<f64>,
    pinv: DMatrix<f64>,
    speed: f64,
    pull: Pull,
    /// [`MERGE_FRACTION`] of the largest input bound.
    pub(crate) merge_distance: f64,
}

impl Sidesteps {
    /// The sidestep data of `spec`, or why it has none: a planar velocity (the braking
    /// fallback's two indices) with a speed bound (a state-norm ball about zero on them), and a
    /// tracking objective whose output is the position or a shielding objective.
    pub(crate) fn new(spec: &MpcSpec) -> Result<Self, String> {
        let velocity: [usize; 2] = match &spec.fallback {
            Fallback::Brake { velocity } => velocity.as_slice().try_into().map_err(|_| {
                format!(
                    "the braking fallback names {} velocity indices, expected 2 (a planar velocity)",
                    velocity.len()
                )
            })?,
            other => return Err(format!("the fallback is {other:?}, expected Brake")),
        };
        let speed = spec
            .hard
            .iter()
            .find_map(|h| match h {
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } if indices.as_slice() == velocity && center.iter().all(|c| *c == 0.0) => {
                    Some(*radius)
                }
                _ => None,
            })
            .ok_or(
                "no speed bound: a state-norm ball about zero on the braking velocity indices",
            )?;
        let a_v = spec.dynamics.state_matrix().select_rows(velocity.iter());
        let b_v = spec.dynamics.input_matrix().select_rows(velocity.iter());
        let pinv = b_v
            .clone()
            .pseudo_inverse(1e-12)
            .map_err(|e| format!("the velocity's input matrix: {e}"))?;
        let gain = -(&pinv * a_v);
        let position = spec.position;
        let pull = match &spec.objective {
            Objective::Tracking { output, .. } => {
                let nx = spec.dynamics.n_states();
                let selects_position = output.nrows() == 2
                    && (0..2).all(|r| {
                        (0..nx).all(|c| output[(r, c)] == if c == position[r] { 1.0 } else { 0.0 })
                    });
                if !selects_position {
                    return Err("the tracking output is not the position".into());
                }
                Pull::Target
            }
            Objective::Shielding { .. } => Pull::ProposedInput {
                input_to_velocity: b_v,
            },
        };
        let input_bound = spec
            .hard
            .iter()
            .filter_map(|h| match h {
                HardConstraint::InputNorm { max } => Some(*max),
                HardConstraint::InputBox { lower, upper } => lower
                    .iter()
                    .chain(upper)
                    .map(|v| v.abs())
                    .filter(|v| v.is_finite())
                    .reduce(f64::max),
                _ => None,
            })
            .reduce(f64::max)
            .ok_or("no input bound (an input norm or box), which sets the merge distance")?;
        Ok(Self {
            position,
            velocity,
            gain,
            pinv,
            speed,
            pull,
            merge_distance: MERGE_FRACTION * input_bound,
        })
    }

    /// The extra start that steers the velocity to `heading` from the pull at `x0`.
    pub(crate) fn inputs(
        &self,
        model: &CheckedSpec,
        x0: &[f64],
        reference: &[f64],
        heading: Heading,
    ) -> Vec<f64> {
        let (nx, nu, n) = (model.nx, model.nu, model.n);
        let [px, py] = self.position;
        let [vx, vy] = self.velocity;
        let pull = match &self.pull {
            Pull::Target => [reference[0] - x0[px], reference[1] - x0[py]],
            Pull::ProposedInput { input_to_velocity } => {
                let dv = input_to_velocity * DVector::from_column_slice(reference);
                [
                    x0[vx] + SHIELD_LOOKAHEAD * dv[0],
                    x0[vy] + SHIELD_LOOKAHEAD * dv[1],
                ]
            }
        };
        let norm = pull[0].hypot(pull[1]);
        let unit = if norm > 1e-9 {
            [pull[0] / norm, pull[1] / norm]
        } else {
            [1.0, 0.0]
        };
        let speed = SPEED_FRACTION * self.speed;
        let velocity = match heading {
            Heading::Left | Heading::Right => {
                let side = if heading == Heading::Left { 1.0 } else { -1.0 };
                [-side * speed * unit[1], side * speed * unit[0]]
            }
            Heading::Back => [-speed * unit[0], -speed * unit[1]],
        };
        let target = DVector::from_column_slice(&velocity);
        let steer = &self.pinv * target;
        let (a, b) = (
            model.spec.dynamics.state_matrix(),
            model.spec.dynamics.input_matrix(),
        );
        // `u_k = gain · x_k + steer`, `x_{k+1} = A x_k + B u_k`, in a few buffers (each product
        // accumulated from zero, then the sums, as nalgebra's operators would).
        let mut inputs = vec![0.0; n * nu];
        let (mut x, mut ax, mut bu) = (x0.to_vec(), vec![0.0; nx], vec![0.0; nx]);
        for u in inputs.chunks_exact_mut(nu) {
            mul_add(&self.gain, &x, u);
            for (v, s) in u.iter_mut().zip(steer.iter()) {
                // At most INPUT_FRACTION of the bound: project the stretched input, then shrink.
                *v = (*v + s) / INPUT_FRACTION;
            }
            model.project_inputs(u);
            for v in u.iter_mut() {
                *v *= INPUT_FRACTION;
            }
            ax.fill(0.0);
            bu.fill(0.0);
            mul_add(a, &x, &mut ax);
            mul_add(b, u, &mut bu);
            for ((x, ax), bu) in x.iter_mut().zip(&ax).zip(&bu) {
                *x = ax + bu;
            }
        }
        inputs
    }
}
