//! The condensed form: the states as functions of the inputs (`x_k = A^k x_0 + S_k U`), the
//! simulation, the map of per-stage gradients to the inputs (`Σ S_kᵀ g_k`) and the Newton
//! matrix's sum `Σ S_kᵀ M_k S_k`.

use nalgebra::DMatrix;

use super::kernels::{mat_vec, simulate_into, to_flat};
use super::{Dims, FastMpc, PAPER_DIMS, Work};
use crate::plan::CheckedSpec;
use crate::problem::MpcInput;
use crate::spec::Objective;

/// The condensed problem's matrices, flat row-major, built once per spec.
pub(super) struct Condensed {
    /// `A` and `B`.
    pub(super) a: Vec<f64>,
    pub(super) b: Vec<f64>,
    /// `A^d B`, `d = 0..N−1`, `n_x × n_u` each.
    pub(super) powers_b: Vec<f64>,
    /// `S_k`, flat `(N + 1) × n_x × nv`.
    pub(super) sens_flat: Vec<f64>,
    /// The quadratic cost's Hessian in `U`, `nv × nv`.
    pub(super) hess_quad: Vec<f64>,
    /// Its gradient at `U = 0` as the linear map `grad0_state · x_0 + grad0_reference ·
    /// reference` (`nv × n_x`, `nv × n_ref`).
    pub(super) grad0_state: Vec<f64>,
    pub(super) grad0_reference: Vec<f64>,
}

impl Condensed {
    /// The condensed form of `model`'s dynamics and quadratic cost.
    pub(super) fn new(model: &CheckedSpec) -> Self {
        let (nx, nu, n) = (model.nx, model.nu, model.n);
        let nv = n * nu;
        let a = model.spec.dynamics.state_matrix().clone();
        let b = model.spec.dynamics.input_matrix().clone();
        let mut powers = vec![DMatrix::identity(nx, nx)];
        for k in 1..=n {
            let next = &a * &powers[k - 1];
            powers.push(next);
        }
        let mut sens = vec![DMatrix::zeros(nx, nv)];
        for k in 1..=n {
            // S_k = A S_{k−1} + B E_{k−1}.
            let mut s = &a * &sens[k - 1];
            for i in 0..nx {
                for j in 0..nu {
                    s[(i, (k - 1) * nu + j)] += b[(i, j)];
                }
            }
            sens.push(s);
        }
        let (hess_quad, grad0_state, grad0_reference) = quadratic_cost(model, &powers, &sens);
        Self {
            a: to_flat(&a),
            b: to_flat(&b),
            powers_b: powers[..n]
                .iter()
                .flat_map(|p| to_flat(&(p * &b)))
                .collect(),
            sens_flat: sens.iter().flat_map(to_flat).collect(),
            hess_quad: to_flat(&hess_quad),
            grad0_state: to_flat(&grad0_state),
            grad0_reference: to_flat(&grad0_reference),
        }
    }
}

/// The quadratic cost's Hessian in `U`, and its gradient at `U = 0` as maps of `x_0` and of the
/// reference, from the powers `A^k` and the sensitivities `S_k`, `k = 0..=N`.
fn quadratic_cost(
    model: &CheckedSpec,
    powers: &[DMatrix<f64>],
    sens: &[DMatrix<f64>],
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (nx, nu, n) = (model.nx, model.nu, model.n);
    let nv = n * nu;
    let mut hess_quad = DMatrix::zeros(nv, nv);
    // grad0 = Σ_k 2 S_kᵀ Cᵀ W_k (C A^k x_0 − τ) (tracking), −2 W_0 u_ref in the first input
    // (shielding).
    let n_ref = model.spec.objective.reference_len(nu);
    let mut grad0_state = DMatrix::zeros(nv, nx);
    let mut grad0_reference = DMatrix::zeros(nv, n_ref);
    let add_input_block = |h: &mut DMatrix<f64>, k: usize, w: &DMatrix<f64>| {
        let mut blk = h.view_mut((k * nu, k * nu), (nu, nu));
        blk += 2.0 * w;
    };
    match &model.spec.objective {
        Objective::Tracking {
            output,
            output_weight,
            input_weight,
            terminal_weight,
        } => {
            for k in 0..n {
                add_input_block(&mut hess_quad, k, input_weight);
            }
            let mut add_stage = |k: usize, weight: &DMatrix<f64>| {
                let weighted = 2.0 * sens[k].transpose() * output.transpose() * weight;
                hess_quad += &weighted * output * &sens[k];
                grad0_state += &weighted * output * &powers[k];
                grad0_reference -= weighted;
            };
            for k in 1..n {
                add_stage(k, output_weight);
            }
            if let Some(t) = terminal_weight {
                add_stage(n, t);
            }
        }
        Objective::Shielding {
            first_input_weight,
            input_weight,
        } => {
            add_input_block(&mut hess_quad, 0, first_input_weight);
            grad0_reference
                .view_mut((0, 0), (nu, nu))
                .copy_from(&(-2.0 * first_input_weight));
            for k in 1..n {
                add_input_block(&mut hess_quad, k, input_weight);
            }
        }
    }
    (hess_quad, grad0_state, grad0_reference)
}

impl FastMpc {
    /// The initial state and the cost gradient at zero for this solve.
    pub(super) fn prepare(&mut self, input: &MpcInput<'_>) {
        let nv = self.nv;
        let w = &mut self.work;
        w.x0.copy_from_slice(input.initial_state);
        let c = &mut w.cost;
        mat_vec(&self.grad0_state, nv, input.initial_state, &mut c.grad0);
        mat_vec(&self.grad0_reference, nv, input.reference, &mut c.tmp[..nv]);
        for (g, r) in c.grad0.iter_mut().zip(&c.tmp) {
            *g += r;
        }
    }

    /// `x` from `w.x0` and `u`.
    #[inline(always)]
    pub(super) fn simulate(&self, d: Dims, u: &[f64], x: &mut [f64], x0: &[f64]) {
        x[..d.nx].copy_from_slice(x0);
        self.simulate_from(d, u, x);
    }

    /// `x_{k+1} = A x_k + B u_k` for `k = 0..N−1`, `x` flat with `x_0` already set.
    #[inline(always)]
    pub(super) fn simulate_from(&self, d: Dims, u: &[f64], x: &mut [f64]) {
        if let Some(di) = &self.double_integrator {
            di.simulate(&u[..d.nv], &mut x[..(d.n + 1) * 4]);
        } else {
            simulate_into(&self.a, &self.b, d.nx, d.nu, u, x);
        }
    }

    /// `out[..k·n_u] += S_kᵀ g` for every stage `k` (`g` flat `(N + 1) × n_x`).
    #[inline(always)]
    pub(super) fn map_stages(&self, d: Dims, g: &[f64], out: &mut [f64]) {
        if let Some(di) = &self.double_integrator {
            return di.map_stages(d.n, g, out);
        }
        if d == PAPER_DIMS {
            return self.map_stages_fixed::<4, 2>(d.n, g, out);
        }
        let (nx, nu, nv) = (d.nx, d.nu, d.nv);
        for k in 1..=d.n {
            let cols = k * nu;
            let sk = &self.sens_flat[k * nx * nv..(k + 1) * nx * nv];
            for (r, &gr) in g[k * nx..(k + 1) * nx].iter().enumerate() {
                if gr != 0.0 {
                    for (o, s) in out[..cols].iter_mut().zip(&sk[r * nv..r * nv + cols]) {
                        *o += s * gr;
                    }
                }
            }
        }
    }

    /// [`Self::map_stages`] for compile-time sizes, by the adjoint recursion
    /// `λ_N = g_N`, `λ_k = g_k + Aᵀ λ_{k+1}`, `out_j += Bᵀ λ_{j+1}` (fixed-size loops).
    #[inline(always)]
    pub(super) fn map_stages_fixed<const NX: usize, const NU: usize>(
        &self,
        n: usize,
        g: &[f64],
        out: &mut [f64],
    ) {
        let a = &self.a[..NX * NX];
        let b = &self.b[..NX * NU];
        let mut adjoint = [0.0_f64; NX];
        for k in (1..=n).rev() {
            let gk = &g[k * NX..(k + 1) * NX];
            let mut next = [0.0_f64; NX];
            for (c, v) in next.iter_mut().enumerate() {
                *v = gk[c] + (0..NX).map(|r| a[r * NX + c] * adjoint[r]).sum::<f64>();
            }
            adjoint = next;
            for (c, o) in out[(k - 1) * NU..k * NU].iter_mut().enumerate() {
                *o += (0..NX).map(|r| b[r * NU + c] * adjoint[r]).sum::<f64>();
            }
        }
    }

    /// [`Self::stage_products`] for compile-time state and input sizes, by the backward
    /// recursion `V_{N−1} = M_N`, `V_j = M_{j+1} + Aᵀ V_{j+1} A`: the block of inputs `(j, i)`,
    /// `i ≤ j`, is `Bᵀ V_j A^{j−i} B`. About as many multiplications as the products with
    /// `S_k`, but in fixed-size loops that unroll (the short, zero-skipping loops of the generic
    /// form were mostly loop overhead).
    #[inline(always)]
    pub(super) fn stage_products_fixed<const NX: usize, const NU: usize>(
        &self,
        n: usize,
        gamma: f64,
        w: &mut Work,
    ) {
        let nv = n * NU;
        for (f, h) in w.factor.iter_mut().zip(&self.hess_quad) {
            *f = gamma * h;
        }
        let mut a = [[0.0_f64; NX]; NX];
        for (row, src) in a.iter_mut().zip(self.a.chunks_exact(NX)) {
            row.copy_from_slice(src);
        }
        let mut v = [[0.0_f64; NX]; NX];
        for j in (0..n).rev() {
            let mut next = [[0.0_f64; NX]; NX];
            if j + 1 < n {
                let mut va = [[0.0_f64; NX]; NX];
                for r in 0..NX {
                    for c in 0..NX {
                        va[r][c] = (0..NX).map(|q| v[r][q] * a[q][c]).sum();
                    }
                }
                for r in 0..NX {
                    for c in 0..NX {
                        next[r][c] = (0..NX).map(|q| a[q][r] * va[q][c]).sum();
                    }
                }
            }
            let m = &w.stage_m[(j + 1) * NX * NX..(j + 2) * NX * NX];
            for (r, row) in next.iter_mut().enumerate() {
                for (c, out) in row.iter_mut().enumerate() {
                    *out += m[r * NX + c];
                }
            }
            v = next;
            // y = V_jᵀ B, then the blocks (j, i) = yᵀ A^{j−i} B = Bᵀ V_j A^{j−i} B.
            let b = &self.b[..NX * NU];
            let mut y = [[0.0_f64; NU]; NX];
            for r in 0..NX {
                for c in 0..NU {
                    y[r][c] = (0..NX).map(|q| v[q][r] * b[q * NU + c]).sum();
                }
            }
            for i in 0..=j {
                let p = &self.powers_b[(j - i) * NX * NU..(j - i + 1) * NX * NU];
                for r in 0..NU {
                    let row =
                        &mut w.factor[(j * NU + r) * nv + i * NU..(j * NU + r) * nv + (i + 1) * NU];
                    for (c, out) in row.iter_mut().enumerate() {
                        *out += (0..NX).map(|q| y[q][r] * p[q * NU + c]).sum::<f64>();
                    }
                }
            }
        }
    }

    /// `w.factor = γ ∇²J_quad + Σ_k S_kᵀ M_k S_k` (lower triangle), skipping zero entries.
    #[inline(always)]
    pub(super) fn stage_products(&self, d: Dims, gamma: f64, w: &mut Work) {
        let (nx, nu, n, nv) = (d.nx, d.nu, d.n, d.nv);
        let nn = nx * nx;
        let k_mat = &mut w.factor;
        for (f, h) in k_mat.iter_mut().zip(&self.hess_quad) {
            *f = gamma * h;
        }
        for k in 1..=n {
            let cols = k * nu;
            let m = &w.stage_m[k * nn..(k + 1) * nn];
            if m.iter().all(|v| *v == 0.0) {
                continue;
            }
            let sk = &self.sens_flat[k * nx * nv..(k + 1) * nx * nv];
            // ms = M_k S_k (rows of nv, first `cols` columns).
            for r in 0..nx {
                let out = &mut w.ms[r * nv..r * nv + cols];
                out.fill(0.0);
                for q in 0..nx {
                    let mrq = m[r * nx + q];
                    if mrq != 0.0 {
                        for (o, s) in out.iter_mut().zip(&sk[q * nv..q * nv + cols]) {
                            *o += mrq * s;
                        }
                    }
                }
            }
            // K[a][..=a] += Σ_r S_k[r][a] ms[r][..=a].
            for a in 0..cols {
                let row = &mut k_mat[a * nv..a * nv + a + 1];
                for r in 0..nx {
                    let sra = sk[r * nv + a];
                    if sra != 0.0 {
                        for (o, v) in row.iter_mut().zip(&w.ms[r * nv..r * nv + a + 1]) {
                            *o += sra * v;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::fast::{FastMpc, PAPER_DIMS};
    use crate::{DoubleIntegratorParams, MpcSolver};

    /// The fixed-size recursions of the paper's sizes against the generic products with `S_k`.
    #[test]
    fn fixed_size_recursions_match_the_generic_products() {
        use rand::{Rng, SeedableRng};
        let spec = DoubleIntegratorParams::predator()
            .tracking_spec(1, 3)
            .unwrap();
        let mut fast = FastMpc::new(spec).unwrap();
        let d = fast.dims();
        assert_eq!(d, PAPER_DIMS);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut w = std::mem::take(&mut fast.work);
        for v in w.stage_m.iter_mut() {
            *v = rng.random_range(-2.0..2.0);
        }
        let g: Vec<f64> = (0..(d.n + 1) * d.nx)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        fast.stage_products(d, 0.7, &mut w);
        let generic = w.factor.clone();
        fast.stage_products_fixed::<4, 2>(d.n, 0.7, &mut w);
        let mut generic_map = vec![0.5; d.nv];
        let mut fixed_map = generic_map.clone();
        fast.map_stages_fixed::<4, 2>(d.n, &g, &mut fixed_map);
        // The generic form, without the dispatch to the fixed one.
        for k in 1..=d.n {
            for r in 0..d.nx {
                for c in 0..d.nv {
                    generic_map[c] += fast.sens_flat[(k * d.nx + r) * d.nv + c] * g[k * d.nx + r];
                }
            }
        }
        for a in 0..d.nv {
            for b in 0..=a {
                let (x, y) = (generic[a * d.nv + b], w.factor[a * d.nv + b]);
                assert!(
                    (x - y).abs() < 1e-12 * x.abs().max(1.0),
                    "K[{a}][{b}]: {x} vs {y}"
                );
            }
            let (x, y) = (generic_map[a], fixed_map[a]);
            assert!(
                (x - y).abs() < 1e-12 * x.abs().max(1.0),
                "map[{a}]: {x} vs {y}"
            );
        }
    }
}
