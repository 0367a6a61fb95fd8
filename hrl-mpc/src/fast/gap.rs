//! The certified optimality gap: an upper bound on a plan's distance to the global optimum from
//! the interior point's multipliers.

use super::kernels::{cholesky_substitute, dot};
use super::{Dims, FastMpc, PAPER_DIMS, Work};
use crate::problem::KeepOut;

impl FastMpc {
    /// An upper bound on how far the objective of the plan `(inputs, states)` is above the
    /// global optimum, from the multipliers `w.lambda` of the interior-point solve that ended
    /// there (infinite when the quadratic cost is not strictly convex).
    ///
    /// Every hard constraint `c_i` is convex in the inputs (balls and half-spaces of affine
    /// functions of `U`) and the cost is `J = Q(U) + P(U)` with `Q` a convex quadratic (Hessian
    /// `H`) and the keep-out penalties `P ≥ 0`. So for any multipliers `λ̃ ≥ 0` and any
    /// feasible `V`, `J(V) ≥ Q(V) + λ̃ᵀc(V) ≥ min_V L(V)` with the Lagrangian `L = Q + λ̃ᵀc`,
    /// and `L(V) ≥ L(U) + ∇L(U)ᵀ(V − U) + ½ (V − U)ᵀH(V − U)` (the constraint terms are
    /// convex), whose minimum is `L(U) − ½ ∇Lᵀ H⁻¹ ∇L`. The gap `J(U) − J*` is therefore at most
    /// `P(U) − λ̃ᵀc(U) + ½ ∇L(U)ᵀ H⁻¹ ∇L(U)`: with the interior-point multipliers (those of
    /// `γ J`, so `λ̃ = λ / γ`) this is small exactly when the keep-outs hardly bend the plan,
    /// and then no other start can do better by more than it. (The `k = 0` penalties are
    /// constants and cancel.)
    pub(super) fn optimality_gap(
        &self,
        keep_outs: &[KeepOut],
        inputs: &[f64],
        states: &[f64],
        w: &mut Work,
    ) -> f64 {
        let d = self.dims();
        if d == PAPER_DIMS {
            self.optimality_gap_in(PAPER_DIMS, keep_outs, inputs, states, w)
        } else {
            self.optimality_gap_in(d, keep_outs, inputs, states, w)
        }
    }

    #[inline(always)]
    pub(super) fn optimality_gap_in(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        inputs: &[f64],
        states: &[f64],
        w: &mut Work,
    ) -> f64 {
        let Some(factor) = &self.hess_quad_factor else {
            return f64::INFINITY;
        };
        let (nv, m) = (d.nv, d.m);
        // ∇Q, the penalties on k = 1..N, the slacks (into `w.s_try`: `w.s` and `w.inv_s` stay
        // the iterate's) and the constraint gradients at the plan.
        self.quadratic(nv, inputs, &mut w.cost);
        let penalties = self.cost(d, keep_outs, states, &mut w.cost, false, 0.0);
        let grads = Some(&mut w.con_grad[..]);
        self.slacks(d, inputs, states, &w.backoff, &mut w.s_try, grads);
        // ∇L = ∇Q + Jᵀλ̃ = (γ ∇Q + Jᵀλ) / γ, by the dual residual's pass with ∇J = ∇Q.
        let gamma = w.gamma;
        w.cost.grad.copy_from_slice(&w.cost.quad_grad);
        self.dual_combinations(d, gamma, w);
        let scale = 1.0 / gamma;
        let grad_l = &mut w.rhs[..nv];
        for g in grad_l.iter_mut() {
            *g *= scale;
        }
        // −λ̃ᵀc = λ̃ᵀ(s + backoff).
        let complementarity = scale
            * (w.lambda[..m].iter().zip(&w.s_try[..m]).zip(&w.backoff[..m]))
                .map(|((l, s), b)| l * (s + b))
                .sum::<f64>();
        let h_inv_grad = &mut w.grad_b[..nv];
        h_inv_grad.copy_from_slice(grad_l);
        cholesky_substitute(factor, nv, h_inv_grad);
        let gap = penalties + complementarity + 0.5 * dot(grad_l, h_inv_grad);
        // Round-off can take an exact 0 a little below; NaN (no bound) reads as infinite.
        if gap.is_nan() {
            f64::INFINITY
        } else {
            gap.max(0.0)
        }
    }
}
