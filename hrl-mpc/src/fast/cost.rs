//! The cost: its quadratic part in the inputs and the keep-outs' hinge-power penalties, with
//! their gradients and per-stage Hessians.

use super::kernels::{dot, mat_vec, pow_small};
use super::{Dims, FastMpc};
use crate::problem::{KeepOut, KeepOutGeometry};

/// One keep-out class's penalty `weight · (ξ / scale)^power` on `ξ = margin² − f`.
#[derive(Debug, Clone, Copy)]
struct Penalty {
    weight: f64,
    scale: f64,
    power: f64,
    margin2: f64,
}

/// The buffers of [`FastMpc::cost`] and [`FastMpc::quadratic`]: what they write, apart from the
/// states and inputs they read (so that both can be borrowed at once).
#[derive(Debug, Clone, Default)]
pub(super) struct CostBuffers {
    /// Gradient of the cost in `U`.
    pub(super) grad: Vec<f64>,
    /// Per-stage state-space gradient of the penalties, `(N + 1) × n_x`.
    pub(super) stage_grad: Vec<f64>,
    /// Per-stage Hessians of the penalties in the position `(p_x, p_y)`, the only states they
    /// depend on: `(N + 1) × 4` (row-major 2 × 2 blocks), their convex part (`γ` not applied)
    /// and their negative curvature.
    pub(super) stage_hess: Vec<f64>,
    pub(super) stage_hess_neg: Vec<f64>,
    /// Scratch of at least `max(nv, n_x, 4)` entries.
    pub(super) tmp: Vec<f64>,
    /// Gradient of the quadratic cost at `U = 0`.
    pub(super) grad0: Vec<f64>,
    /// Gradient of the quadratic cost at the iterate.
    pub(super) quad_grad: Vec<f64>,
}

impl FastMpc {
    /// The quadratic part of the cost at `u` (without constants), and its gradient into
    /// `w.quad_grad`.
    #[inline(always)]
    pub(super) fn quadratic(&self, nv: usize, u: &[f64], w: &mut CostBuffers) -> f64 {
        mat_vec(&self.hess_quad, nv, u, &mut w.tmp[..nv]);
        for i in 0..nv {
            w.quad_grad[i] = w.tmp[i] + w.grad0[i];
        }
        0.5 * dot(u, &w.tmp[..nv]) + dot(&w.grad0, u)
    }

    /// The cost at the states `x` whose quadratic part (see [`Self::quadratic`]) is `quad`: that
    /// plus the penalties on `k = 1..N`; with `derivatives`, also its gradient `w.grad` (from
    /// `w.quad_grad`) and the per-stage Hessians.
    #[inline(always)]
    pub(super) fn cost(
        &self,
        d: Dims,
        keep_outs: &[KeepOut],
        x: &[f64],
        w: &mut CostBuffers,
        derivatives: bool,
        quad: f64,
    ) -> f64 {
        let mut cost = quad;
        if derivatives {
            w.grad[..d.nv].copy_from_slice(&w.quad_grad[..d.nv]);
            // Lengths from `d` (the buffers' own), so that at the paper's sizes the zeroing is
            // inline stores rather than `memset` calls.
            let stages = d.n + 1;
            w.stage_grad[..stages * d.nx].fill(0.0);
            w.stage_hess[..stages * 4].fill(0.0);
            w.stage_hess_neg[..stages * 4].fill(0.0);
        }
        for ko in keep_outs {
            let class = &self.model.spec.keep_outs[ko.class];
            let penalty = Penalty {
                weight: class.penalty.weight,
                scale: class.penalty.scale,
                power: class.penalty.power,
                margin2: class.margin * class.margin,
            };
            // One loop over the stages per kind of geometry (the point case inline: the same
            // formula as `value_and_gradient`).
            cost = match &ko.geometry {
                KeepOutGeometry::Point(o) => {
                    let o = *o;
                    let point = |_: usize, p: [f64; 2]| {
                        let e = [p[0] - o[0], p[1] - o[1]];
                        (e[0] * e[0] + e[1] * e[1], [2.0 * e[0], 2.0 * e[1]])
                    };
                    self.penalty_terms(d, x, w, derivatives, cost, penalty, false, point)
                }
                g @ (KeepOutGeometry::Shape { .. } | KeepOutGeometry::ShapeTrajectory { .. }) => {
                    let shape = |k, p| g.value_and_gradient(k, p);
                    self.penalty_terms(d, x, w, derivatives, cost, penalty, true, shape)
                }
                g => {
                    let other = |k, p| g.value_and_gradient(k, p);
                    self.penalty_terms(d, x, w, derivatives, cost, penalty, false, other)
                }
            };
        }
        if derivatives {
            self.map_stages(d, &w.stage_grad, &mut w.grad);
        }
        cost
    }

    /// `cost` plus one keep-out's penalties on `k = 1..N` (`geometry(k, p)` is its `f` and
    /// `∇f`; `shape`: `∇²f = 2 n nᵀ` instead of `2 I`), and with `derivatives` their gradient
    /// and Hessians into the per-stage buffers (see [`Self::cost`]).
    #[allow(clippy::too_many_arguments)] // the inlined body of `cost`'s loop
    #[inline(always)]
    fn penalty_terms(
        &self,
        d: Dims,
        x: &[f64],
        w: &mut CostBuffers,
        derivatives: bool,
        mut cost: f64,
        penalty: Penalty,
        shape: bool,
        geometry: impl Fn(usize, [f64; 2]) -> (f64, [f64; 2]),
    ) -> f64 {
        let nx = d.nx;
        let [px, py] = self.model.spec.position;
        let Penalty {
            weight,
            scale: eps,
            power: q,
            margin2: m2,
        } = penalty;
        let stages = x[..(d.n + 1) * nx].chunks_exact(nx);
        for (k, xk) in stages.enumerate().skip(1) {
            let p = [xk[px], xk[py]];
            let (f, gp) = geometry(k, p);
            let xi = m2 - f;
            if xi <= 0.0 {
                continue;
            }
            let t = xi / eps;
            let tq2 = pow_small(t, q - 2.0);
            cost += weight * tq2 * t * t;
            if !derivatives {
                continue;
            }
            let d1 = weight * q * tq2 * t / eps; // dφ/dξ
            let d2 = weight * q * (q - 1.0) * tq2 / (eps * eps); // d²φ/dξ²
            // ∇_x φ = −dφ/dξ ∇f; ∇²_x φ = d²φ/dξ² ∇f ∇fᵀ − dφ/dξ ∇²f, with ∇²_p f = 2 I for
            // points (exact), 2 n nᵀ for shapes.
            let g = &mut w.stage_grad[k * nx..(k + 1) * nx];
            g[px] -= d1 * gp[0];
            g[py] -= d1 * gp[1];
            let h = &mut w.stage_hess[k * 4..(k + 1) * 4];
            h[0] += d2 * gp[0] * gp[0];
            h[1] += d2 * gp[0] * gp[1];
            h[2] += d2 * gp[1] * gp[0];
            h[3] += d2 * gp[1] * gp[1];
            let hn = &mut w.stage_hess_neg[k * 4..(k + 1) * 4];
            if shape {
                let norm2 = (gp[0] * gp[0] + gp[1] * gp[1]).max(1e-24);
                let c = -2.0 * d1 / norm2;
                hn[0] += c * gp[0] * gp[0];
                hn[1] += c * gp[0] * gp[1];
                hn[2] += c * gp[1] * gp[0];
                hn[3] += c * gp[1] * gp[1];
            } else {
                hn[0] -= 2.0 * d1;
                hn[3] -= 2.0 * d1;
            }
        }
        cost
    }
}
