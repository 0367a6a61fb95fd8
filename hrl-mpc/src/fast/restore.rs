//! Feasibility restoration: moving a start into the hard constraints' strict interior by
//! Gauss–Newton on their shortfall.

use super::interior_point::ARMIJO_FRACTION;
use super::kernels::{cholesky_solve, dot};
use super::{FastMpc, Work};

/// The slacks (about distance units) a restored start aims for on every hard constraint, in
/// turn, and the most Gauss–Newton steps for each ([`FastMpc::restore_feasibility`]), each
/// with at most `FEASIBILITY_HALVINGS` halvings: an infeasible start costs at most a few hundred
/// slack evaluations.
const FEASIBILITY_MARGINS: [f64; 3] = [1e-3, 1e-5, 1e-7];
const FEASIBILITY_ITERATIONS: usize = 30;
const FEASIBILITY_HALVINGS: usize = 8;

impl FastMpc {
    /// Whether every constraint holds strictly (with its back-off) at `u`.
    pub(super) fn strictly_feasible(&self, u: &[f64], w: &mut Work) -> bool {
        self.simulate(self.dims(), u, &mut w.x, &w.x0);
        self.slacks(self.dims(), u, &w.x, &w.backoff, &mut w.s, None);
        w.s.iter().all(|s| *s > 1e-12)
    }

    /// Moves `u` into the strict interior of the hard constraints (with their back-off), if it
    /// can: Gauss–Newton on `Σ_i max(0, margin − s_i(U))²`, the squared shortfall of
    /// each slack from a small margin. The constraints are convex (balls and half-spaces of
    /// affine functions of `U`), so this has no local minima but the interior, when there is
    /// one with room for the margin (the margins 1e-3, 1e-5, 1e-7 in turn); each step passes
    /// an Armijo test on the shortfall. `true` when `u` ends strictly feasible.
    pub(super) fn restore_feasibility(&self, u: &mut [f64], w: &mut Work) -> bool {
        let d = self.dims();
        let (nv, m) = (d.nv, d.m);
        // The shortfall at `u` (its states into `x`, its slacks into `s`, with `grad` their
        // gradients).
        let (x0, backoff) = (&w.x0, &w.backoff);
        let shortfall =
            |u: &[f64], x: &mut [f64], s: &mut [f64], grad: Option<&mut [f64]>, margin: f64| {
                self.simulate(d, u, x, x0);
                self.slacks(d, u, x, backoff, s, grad);
                s[..m]
                    .iter()
                    .map(|s| (margin - s).max(0.0).powi(2))
                    .sum::<f64>()
            };
        let interior = |s: &[f64]| s[..m].iter().all(|s| *s > 1e-12);
        // A smaller margin where the interior is too thin for the larger (a plan that must turn
        // at full input).
        for margin in FEASIBILITY_MARGINS {
            let grad = Some(&mut w.con_grad[..]);
            let mut merit = shortfall(u, &mut w.x, &mut w.s, grad, margin);
            for _ in 0..FEASIBILITY_ITERATIONS {
                if interior(&w.s) {
                    return true;
                }
                // (Jₐᵀ Jₐ + ε I) Δ = Jₐᵀ r on the constraints short of the margin (∇s = −∇c).
                self.jacobian(&w.con_grad, &mut w.jac);
                w.factor.fill(0.0);
                w.du.fill(0.0);
                for i in 0..m {
                    let r = (margin - w.s[i]).max(0.0);
                    if r == 0.0 {
                        continue;
                    }
                    let row = &w.jac[i * nv..(i + 1) * nv];
                    for a in 0..nv {
                        w.du[a] -= r * row[a];
                        for b in 0..=a {
                            w.factor[a * nv + b] += row[a] * row[b];
                        }
                    }
                }
                let scale = (0..nv).fold(0.0_f64, |t, a| t.max(w.factor[a * nv + a]));
                for a in 0..nv {
                    w.factor[a * nv + a] += 1e-10 * scale.max(1e-300);
                }
                // The right-hand side −Jᵀr, kept for the slope of the shortfall along Δ,
                // 2 rᵀJΔ = −2 (−Jᵀr)·Δ (negative): the Armijo test below.
                w.grad_b[..nv].copy_from_slice(&w.du[..nv]);
                if !cholesky_solve(&mut w.factor, nv, &mut w.du) {
                    break;
                }
                let slope = -2.0 * dot(&w.du[..nv], &w.grad_b[..nv]);
                let (mut alpha, mut improved) = (1.0, false);
                for _ in 0..FEASIBILITY_HALVINGS {
                    for ((t, v), dv) in w.u_try.iter_mut().zip(u.iter()).zip(&w.du) {
                        *t = v + alpha * dv;
                    }
                    let value = shortfall(&w.u_try, &mut w.x, &mut w.s, None, margin);
                    if value <= merit + ARMIJO_FRACTION * alpha * slope && value < merit {
                        u.copy_from_slice(&w.u_try);
                        merit = value;
                        improved = true;
                        break;
                    }
                    alpha *= 0.5;
                }
                // The slacks and gradients at `u` (a trial's came without gradients).
                shortfall(u, &mut w.x, &mut w.s, Some(&mut w.con_grad), margin);
                if !improved {
                    break;
                }
            }
            if interior(&w.s) {
                return true;
            }
        }
        false
    }
}
