//! [`Triplets`], the sparse matrix builder of the problem's `P` and `A`.

use clarabel::algebra::CscMatrix;

/// Collects sparse entries and remembers where chosen ones end up in CSC order.
#[derive(Default)]
pub(super) struct Triplets {
    entries: Vec<(usize, usize, f64)>,
}

impl Triplets {
    /// Adds an entry; returns its handle for [`Triplets::build`]'s positions.
    pub(super) fn push(&mut self, row: usize, col: usize, value: f64) -> usize {
        self.entries.push((row, col, value));
        self.entries.len() - 1
    }

    /// Builds the CSC matrix; returns it and, for each pushed entry, its position in `nzval`.
    pub(super) fn build(self, m: usize, n: usize) -> (CscMatrix<f64>, Vec<usize>) {
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&i| (self.entries[i].1, self.entries[i].0));
        let mut position = vec![0; self.entries.len()];
        let mut colptr = vec![0; n + 1];
        let mut rowval = Vec::with_capacity(order.len());
        let mut nzval = Vec::with_capacity(order.len());
        for (nz, &i) in order.iter().enumerate() {
            let (r, c, v) = self.entries[i];
            debug_assert!(
                nz == 0 || {
                    let (pr, pc, _) = self.entries[order[nz - 1]];
                    (pc, pr) != (c, r)
                },
                "duplicate entry ({r}, {c})"
            );
            position[i] = nz;
            rowval.push(r);
            nzval.push(v);
            colptr[c + 1] += 1;
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        (CscMatrix::new(m, n, colptr, rowval, nzval), position)
    }
}
