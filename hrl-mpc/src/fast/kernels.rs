//! Dense kernels on flat row-major slices: products, a Cholesky solve (generic and of compile-time
//! size), the barrier's sum of logarithms and the dense simulation.
#![allow(clippy::needless_range_loop)] // step-indexed maths reads better with indices

use nalgebra::DMatrix;

/// `out[i] = Σ_j m[i·cols + j] v[j]` (row-major `rows × cols`).
#[inline(always)]
pub(super) fn mat_vec(m: &[f64], rows: usize, v: &[f64], out: &mut [f64]) {
    let cols = v.len();
    for i in 0..rows {
        out[i] = m[i * cols..(i + 1) * cols]
            .iter()
            .zip(v)
            .map(|(a, b)| a * b)
            .sum();
    }
}

#[inline(always)]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[inline(always)]
pub(super) fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

/// `Σ ln s_i` with one logarithm per ~10 terms: products are taken while they stay within
/// `1e±150` (each factor within `1e±100` goes into the product, others are logged alone).
#[inline(always)]
pub(super) fn log_sum(s: &[f64]) -> f64 {
    let (mut acc, mut prod) = (0.0, 1.0_f64);
    for &v in s {
        if (1e-100..=1e100).contains(&v) {
            prod *= v;
            if !(1e-150..=1e150).contains(&prod) {
                acc += prod.ln();
                prod = 1.0;
            }
        } else {
            acc += v.ln();
        }
    }
    acc + prod.ln()
}

/// `t^p` for the penalty powers, exact and cheap for the common small integers.
pub(super) fn pow_small(t: f64, p: f64) -> f64 {
    if p == 0.0 {
        1.0
    } else if p == 1.0 {
        t
    } else if p == 2.0 {
        t * t
    } else {
        t.powf(p)
    }
}

/// Solves `K x = b` in place (`b` becomes `x`) by a Cholesky factorisation of `K` (overwritten:
/// the factor's lower triangle, with the inverses of its diagonal on the diagonal); `false` if
/// `K` is not numerically positive definite (and then `b` is partly overwritten). Row `j` of
/// the forward substitution runs right after column `j` of the factorisation (all it reads is
/// final by then; the same operations as after the whole factorisation), so that the processor
/// may overlap the two chains of dependent operations, the factorisation's square roots and
/// divisions and the substitution's sums (level in time within the layout's noise, measured:
/// docs/mpc.md, "Where a solve's time goes").
#[inline(always)]
pub(super) fn cholesky_solve(k: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    for j in 0..n {
        let (row_j, rest) = k[j * n..].split_at_mut(n);
        let d0 = row_j[j];
        let d = d0 - dot(&row_j[..j], &row_j[..j]);
        if d.is_nan() || d <= 1e-14 * d0.abs().max(1e-300) || !d.is_finite() {
            return false;
        }
        let inv = 1.0 / d.sqrt();
        row_j[j] = inv;
        for row_i in rest.chunks_exact_mut(n) {
            let v = row_i[j] - dot(&row_i[..j], &row_j[..j]);
            row_i[j] = v * inv;
        }
        forward_row(k, n, b, j);
    }
    back_substitute(k, n, b);
    true
}

/// `b ← K⁻¹ b` from the factor [`cholesky_solve`] leaves in `k` (the lower triangle, the
/// inverses of the diagonal on the diagonal): the forward and the back substitution.
#[inline(always)]
pub(super) fn cholesky_substitute(k: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        forward_row(k, n, b, i);
    }
    back_substitute(k, n, b);
}

/// Row `i` of the forward substitution (rows `0..i` done): it reads only the factor's rows
/// and columns up to `i`. The sum written out (from `−0.0`, as `dot`'s), for loops of
/// constant trip count when `n` is a constant.
#[inline(always)]
fn forward_row(k: &[f64], n: usize, b: &mut [f64], i: usize) {
    let mut acc = -0.0;
    for q in 0..i {
        acc += k[i * n + q] * b[q];
    }
    b[i] = (b[i] - acc) * k[i * n + i];
}

/// The back substitution of [`cholesky_substitute`] (after the forward one).
#[inline(always)]
fn back_substitute(k: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        let mut v = b[i];
        for p in i + 1..n {
            v -= k[p * n + i] * b[p];
        }
        b[i] = v * k[i * n + i];
    }
}

/// [`cholesky_solve`] for a compile-time size: the same operations in the same order within
/// each sum (each from `−0.0`, as `dot`'s), the factorisation in loops of known trip counts on
/// a slice of known length (the substitutions are [`cholesky_substitute`]'s, the forward one
/// row by row between the columns). Where it fails, `b` is partly overwritten.
#[inline(always)]
pub(super) fn cholesky_solve_fixed<const N: usize>(k: &mut [f64], b: &mut [f64]) -> bool {
    let (k, b) = (&mut k[..N * N], &mut b[..N]);
    // One column at a time with its index a literal, so that every inner loop has a constant
    // trip count (unrolled); row `j` of the forward substitution right after column `j`, as
    // in `cholesky_solve`.
    macro_rules! column {
        ($($j:literal)*) => {$(
            if $j < N {
                if !cholesky_column::<N>(k, $j) {
                    return false;
                }
                forward_row(k, N, b, $j);
            }
        )*};
    }
    column!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
    for j in 16..N {
        if !cholesky_column::<N>(k, j) {
            return false;
        }
        forward_row(k, N, b, j);
    }
    back_substitute(k, N, b);
    true
}

/// Column `j` of [`cholesky_solve_fixed`]'s factorisation.
#[inline(always)]
pub(super) fn cholesky_column<const N: usize>(k: &mut [f64], j: usize) -> bool {
    let d0 = k[j * N + j];
    let mut sq = -0.0;
    for q in 0..j {
        sq += k[j * N + q] * k[j * N + q];
    }
    let d = d0 - sq;
    // `cholesky_solve`'s test (NaN, too small or infinite fails) as one condition.
    if !(d > 1e-14 * d0.abs().max(1e-300) && d < f64::INFINITY) {
        return false;
    }
    let inv = 1.0 / d.sqrt();
    k[j * N + j] = inv;
    for i in j + 1..N {
        let mut acc = -0.0;
        for q in 0..j {
            acc += k[i * N + q] * k[j * N + q];
        }
        k[i * N + j] = (k[i * N + j] - acc) * inv;
    }
    true
}

pub(super) fn to_flat(m: &DMatrix<f64>) -> Vec<f64> {
    // Row-major flattening (symmetric matrices are the same either way).
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

/// `x_{k+1} = A x_k + B u_k` for `k = 0..N−1`, `x` flat with `x_0` already set.
#[inline(always)]
pub(super) fn simulate_into(a: &[f64], b: &[f64], nx: usize, nu: usize, u: &[f64], x: &mut [f64]) {
    for (k, uk) in u.chunks_exact(nu).enumerate() {
        let (done, next) = x.split_at_mut((k + 1) * nx);
        let xk = &done[k * nx..];
        for (i, out) in next[..nx].iter_mut().enumerate() {
            *out = dot(&a[i * nx..(i + 1) * nx], xk) + dot(&b[i * nu..(i + 1) * nu], uk);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_small_system() {
        let mut k = vec![4.0, 2.0, 2.0, 3.0];
        let mut b = vec![2.0, 1.0];
        assert!(cholesky_solve(&mut k, 2, &mut b));
        assert!((b[0] - 0.5).abs() < 1e-12 && b[1].abs() < 1e-12, "{b:?}");
        let mut indefinite = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(&mut indefinite, 2, &mut [1.0, 1.0]));
    }

    /// The unrolled Cholesky of the paper's sizes (10, and 15 for the initial duals) against
    /// the generic one and against the substitutions run after the whole factorisation, to the
    /// bit, on random positive definite and indefinite matrices.
    #[test]
    fn fixed_size_cholesky_matches_the_generic_one() {
        use rand::{Rng, SeedableRng};
        fn check<const N: usize>(rng: &mut impl Rng, shift: f64) -> bool {
            // K = G Gᵀ + shift I: positive definite for shift > 0, indefinite for shift ≪ 0.
            let g: Vec<f64> = (0..N * N).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut k = vec![0.0; N * N];
            for i in 0..N {
                for j in 0..N {
                    k[i * N + j] = dot(&g[i * N..(i + 1) * N], &g[j * N..(j + 1) * N])
                        + if i == j { shift } else { 0.0 };
                }
            }
            let b: Vec<f64> = (0..N).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (mut k_fixed, mut b_fixed) = (k.clone(), b.clone());
            let (mut k_generic, mut b_generic) = (k, b.clone());
            let fixed = cholesky_solve_fixed::<N>(&mut k_fixed, &mut b_fixed);
            let generic = cholesky_solve(&mut k_generic, N, &mut b_generic);
            assert_eq!(fixed, generic);
            if fixed {
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&b_fixed), bits(&b_generic));
                assert_eq!(bits(&k_fixed), bits(&k_generic));
                // The forward substitution between the columns gives what it gives after the
                // whole factorisation.
                let mut b_after = b;
                cholesky_substitute(&k_generic, N, &mut b_after);
                assert_eq!(bits(&b_fixed), bits(&b_after));
            }
            fixed
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..50 {
            assert!(check::<10>(&mut rng, 0.1));
            assert!(check::<15>(&mut rng, 0.1));
            assert!(!check::<10>(&mut rng, -20.0));
            assert!(!check::<15>(&mut rng, -20.0));
        }
    }

    #[test]
    fn log_sum_matches_the_sum_of_logarithms() {
        let s: [f64; 10] = [
            1e-120, 3.0, 1e-90, 1e-90, 7e120, 0.5, 1e-12, 1e-12, 1e-12, 2.0,
        ];
        let direct: f64 = s.iter().map(|v| v.ln()).sum();
        assert!(
            (log_sum(&s) - direct).abs() < 1e-12 * direct.abs(),
            "{}",
            log_sum(&s)
        );
    }
}
