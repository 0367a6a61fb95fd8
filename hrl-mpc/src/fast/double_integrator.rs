//! The planar double integrator's specialisation: its sparsity in `A` and `B`, and the
//! simulation, the adjoint map and the Newton matrix's recursion on the non-zero entries.

use super::{FastMpc, Work};

/// The sparsity of the planar double integrator (`x = (p, v)`): `A = [[I, T], [0, I]]` and
/// `B = [[P], [Q]]` with `T`, `P`, `Q` diagonal, so that every `A^d B = [[P_d], [Q]]` is
/// diagonal in its blocks too. With it the Newton matrix's stage recursion multiplies by the
/// non-zero entries alone: each sum is the dense one's without its exactly-zero terms (and a
/// product with an exact one is the factor itself), so the result is the same to the bit.
#[derive(Debug, Clone)]
pub(super) struct DoubleIntegrator {
    /// `T`'s diagonal (`A[0][2]`, `A[1][3]`).
    t: [f64; 2],
    /// `B`'s non-zero entries: `B[0][0]`, `B[1][1]` (`P`) and `B[2][0]`, `B[3][1]` (`Q`).
    b: [f64; 4],
    /// The same four entries of `A^d B`, `d = 0..N−1`.
    powers_b: Vec<[f64; 4]>,
}

impl DoubleIntegrator {
    /// `Some` when `a` (row-major 4 × 4), `b` (4 × 2) and `powers_b` (`A^d B`, each 4 × 2) have
    /// exactly this sparsity, with ones on `A`'s diagonal.
    pub(super) fn detect(a: &[f64], b: &[f64], powers_b: &[f64]) -> Option<Self> {
        let a_pattern = |r: usize, c: usize| r == c || (r < 2 && c == r + 2);
        let b_pattern = |r: usize, c: usize| r % 2 == c;
        let ok = a.len() == 16
            && b.len() == 8
            && (0..16).all(|i| {
                let (r, c) = (i / 4, i % 4);
                if r == c {
                    a[i] == 1.0
                } else {
                    a_pattern(r, c) || a[i] == 0.0
                }
            })
            && powers_b
                .chunks_exact(8)
                .chain(std::iter::once(b))
                .all(|m| (0..8).all(|i| b_pattern(i / 2, i % 2) || m[i] == 0.0));
        let entries = |m: &[f64]| [m[0], m[3], m[4], m[7]];
        ok.then(|| Self {
            t: [a[2], a[7]],
            b: entries(b),
            powers_b: powers_b.chunks_exact(8).map(entries).collect(),
        })
    }

    /// [`simulate_into`] on the non-zero entries (the same result).
    #[inline(always)]
    pub(super) fn simulate(&self, u: &[f64], x: &mut [f64]) {
        let ([t0, t1], [b00, b11, b20, b31]) = (self.t, self.b);
        let (first, rest) = x.split_at_mut(4);
        let mut xk = [first[0], first[1], first[2], first[3]];
        for (uk, next) in u.chunks_exact(2).zip(rest.chunks_exact_mut(4)) {
            xk = [
                (xk[0] + t0 * xk[2]) + b00 * uk[0],
                (xk[1] + t1 * xk[3]) + b11 * uk[1],
                xk[2] + b20 * uk[0],
                xk[3] + b31 * uk[1],
            ];
            next.copy_from_slice(&xk);
        }
    }

    /// [`FastMpc::map_stages_fixed`] on the non-zero entries (the same result): the adjoint
    /// `λ_k = g_k + Aᵀ λ_{k+1}`, `out_{k−1} += Bᵀ λ_k`.
    #[inline(always)]
    pub(super) fn map_stages(&self, n: usize, g: &[f64], out: &mut [f64]) {
        let ([t0, t1], [b00, b11, b20, b31]) = (self.t, self.b);
        let (g, out) = (&g[..(n + 1) * 4], &mut out[..2 * n]);
        let mut adjoint = [0.0_f64; 4];
        for k in (1..=n).rev() {
            let gk = &g[k * 4..(k + 1) * 4];
            adjoint = [
                gk[0] + adjoint[0],
                gk[1] + adjoint[1],
                gk[2] + (t0 * adjoint[0] + adjoint[2]),
                gk[3] + (t1 * adjoint[1] + adjoint[3]),
            ];
            let o = &mut out[(k - 1) * 2..k * 2];
            o[0] += b00 * adjoint[0] + b20 * adjoint[2];
            o[1] += b11 * adjoint[1] + b31 * adjoint[3];
        }
    }
}

impl FastMpc {
    /// [`Self::stage_products_fixed`] for the planar double integrator: the same recursion on
    /// the non-zero entries of `A`, `B` and `A^d B` ([`DoubleIntegrator`]; the same result).
    #[inline(always)]
    pub(super) fn stage_products_double_integrator(
        &self,
        di: &DoubleIntegrator,
        n: usize,
        gamma: f64,
        w: &mut Work,
    ) {
        let nv = n * 2;
        let factor = &mut w.factor[..nv * nv];
        for (f, h) in factor.iter_mut().zip(&self.hess_quad[..nv * nv]) {
            *f = gamma * h;
        }
        let (stage_m, powers_b) = (&w.stage_m[..(n + 1) * 16], &di.powers_b[..n]);
        let [t0, t1] = di.t;
        let [b00, b11, b20, b31] = di.b;
        let mut v = [[0.0_f64; 4]; 4];
        for j in (0..n).rev() {
            let mut next = [[0.0_f64; 4]; 4];
            if j + 1 < n {
                // V A: columns 0 and 1 are V's; column 2 is V·(t0 e0 + e2), column 3 likewise.
                let mut va = [[0.0_f64; 4]; 4];
                for (out, row) in va.iter_mut().zip(&v) {
                    *out = [row[0], row[1], row[0] * t0 + row[2], row[1] * t1 + row[3]];
                }
                // Aᵀ (V A): rows 0 and 1 are VA's; row 2 is t0 VA_0 + VA_2, row 3 likewise.
                for c in 0..4 {
                    next[0][c] = va[0][c];
                    next[1][c] = va[1][c];
                    next[2][c] = t0 * va[0][c] + va[2][c];
                    next[3][c] = t1 * va[1][c] + va[3][c];
                }
            }
            let m = &stage_m[(j + 1) * 16..(j + 2) * 16];
            for (row, m_row) in next.iter_mut().zip(m.chunks_exact(4)) {
                for (out, m) in row.iter_mut().zip(m_row) {
                    *out += m;
                }
            }
            v = next;
            // y = V_jᵀ B (4 × 2).
            let y: [[f64; 2]; 4] = std::array::from_fn(|r| {
                [v[0][r] * b00 + v[2][r] * b20, v[1][r] * b11 + v[3][r] * b31]
            });
            // Rows 2j and 2j + 1, columns 0..2j + 2: the blocks (j, i), i = 0..=j.
            let (row0, row1) = factor[j * 2 * nv..(j * 2 + 2) * nv].split_at_mut(nv);
            let blocks = row0[..2 * j + 2]
                .chunks_exact_mut(2)
                .zip(row1[..2 * j + 2].chunks_exact_mut(2));
            for (i, (f0, f1)) in blocks.enumerate() {
                let [p00, p11, p20, p31] = powers_b[j - i];
                f0[0] += y[0][0] * p00 + y[2][0] * p20;
                f0[1] += y[1][0] * p11 + y[3][0] * p31;
                f1[0] += y[0][1] * p00 + y[2][1] * p20;
                f1[1] += y[1][1] * p11 + y[3][1] * p31;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fast::FastMpc;
    use crate::fast::kernels::simulate_into;
    use crate::{DoubleIntegratorParams, MpcSolver};

    /// The double integrator's sparse kernels against the dense fixed-size ones, to the bit.
    #[test]
    fn double_integrator_kernels_match_the_dense_ones() {
        use rand::{Rng, SeedableRng};
        let spec = DoubleIntegratorParams::predator()
            .shielding_spec(1, 3)
            .unwrap();
        let mut fast = FastMpc::new(spec).unwrap();
        let d = fast.dims();
        let di = fast
            .double_integrator
            .clone()
            .expect("the presets are double integrators");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut w = std::mem::take(&mut fast.work);
        for _ in 0..20 {
            for v in w.stage_m.iter_mut() {
                *v = rng.random_range(-2.0..2.0);
            }
            fast.stage_products_fixed::<4, 2>(d.n, 0.7, &mut w);
            let dense = w.factor.clone();
            fast.stage_products_double_integrator(&di, d.n, 0.7, &mut w);
            for a in 0..d.nv {
                for b in 0..=a {
                    assert_eq!(dense[a * d.nv + b], w.factor[a * d.nv + b], "K[{a}][{b}]");
                }
            }
            let g: Vec<f64> = (0..(d.n + 1) * d.nx)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let (mut dense_map, mut sparse_map) = (vec![0.5; d.nv], vec![0.5; d.nv]);
            fast.map_stages_fixed::<4, 2>(d.n, &g, &mut dense_map);
            di.map_stages(d.n, &g, &mut sparse_map);
            assert_eq!(dense_map, sparse_map);
            let u: Vec<f64> = (0..d.nv).map(|_| rng.random_range(-2.0..2.0)).collect();
            let (mut dense_x, mut sparse_x) = (g.clone(), g.clone());
            simulate_into(&fast.a, &fast.b, d.nx, d.nu, &u, &mut dense_x);
            di.simulate(&u, &mut sparse_x);
            assert_eq!(dense_x, sparse_x);
        }
        // Dynamics of another sparsity (a damped velocity) keep the dense kernels.
        let mut a = fast.a.clone();
        a[10] = 0.9;
        assert!(DoubleIntegrator::detect(&a, &fast.b, &fast.powers_b).is_none());
        let mut b = fast.b.clone();
        b[1] = 0.1;
        assert!(DoubleIntegrator::detect(&fast.a, &b, &fast.powers_b).is_none());
    }
}
