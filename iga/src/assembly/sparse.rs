//! The sparse matrix of a fixed pattern (faer's CSC with the values refreshed in place) and
//! the pattern from node lists.

use super::*;

/// The dof-level pattern coupling every pair of nodes that share a list (an element's nodes, a
/// contact pair), `nc` components per node interleaved (dof = node·nc + c).
pub fn pattern_from_lists<'a>(
    num_nodes: usize,
    nc: usize,
    lists: impl IntoIterator<Item = &'a [usize]>,
) -> Arc<SymbolicSparseColMat<usize>> {
    let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); num_nodes];
    for list in lists {
        for &a in list {
            nbr[a].extend_from_slice(list);
        }
    }
    let n = num_nodes * nc;
    let mut col_ptr = Vec::with_capacity(n + 1);
    col_ptr.push(0);
    let mut row_idx = Vec::new();
    for row in &mut nbr {
        row.sort_unstable();
        row.dedup();
        for _c in 0..nc {
            for &m in row.iter() {
                for cm in 0..nc {
                    row_idx.push(m * nc + cm);
                }
            }
            col_ptr.push(row_idx.len());
        }
    }
    // SAFETY: per column the rows are sorted and unique (sorted unique nodes, contiguous
    // components), col_ptr is non-decreasing and ends at row_idx.len(), rows < n.
    Arc::new(unsafe { SymbolicSparseColMat::new_unchecked(n, n, col_ptr, None, row_idx) })
}

/// A sparse matrix in faer's compressed-column layout over a shared, fixed pattern.
#[derive(Clone, Debug)]
pub struct SparseMatrix {
    pub(super) pattern: Arc<SymbolicSparseColMat<usize>>,
    pub(super) values: Vec<f64>,
}

impl SparseMatrix {
    /// A zero matrix over `pattern`.
    pub fn zeros(pattern: Arc<SymbolicSparseColMat<usize>>) -> Self {
        let values = vec![0.0; pattern.row_idx().len()];
        Self { pattern, values }
    }

    /// Order of the (square) matrix.
    pub fn nrows(&self) -> usize {
        self.pattern.nrows()
    }

    /// The shared pattern.
    pub fn pattern(&self) -> &Arc<SymbolicSparseColMat<usize>> {
        &self.pattern
    }

    /// The stored values, in pattern order.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The stored values, mutable.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// A faer view.
    pub fn as_faer(&self) -> SparseColMatRef<'_, usize, f64> {
        SparseColMatRef::new((*self.pattern).as_ref(), &self.values)
    }

    /// y = A x.
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        let cp = self.pattern.col_ptr();
        let ri = self.pattern.row_idx();
        for (j, xj) in x.iter().enumerate() {
            for k in cp[j]..cp[j + 1] {
                y[ri[k]] += self.values[k] * xj;
            }
        }
    }

    /// Adds the dense block `ke` (row-major over `dofs`, global indices) into the matrix: the
    /// generic scatter (a binary search per column) for assemblers without a structured
    /// pattern, e.g. shells and contact pairs.
    ///
    /// # Panics
    /// If an entry lies outside the pattern.
    pub fn add_dense(&mut self, dofs: &[usize], ke: &[f64]) {
        let n = dofs.len();
        assert_eq!(ke.len(), n * n, "element matrix size");
        let cp = self.pattern.col_ptr();
        let ri = self.pattern.row_idx();
        for (b, &j) in dofs.iter().enumerate() {
            let rows = &ri[cp[j]..cp[j + 1]];
            for (a, &i) in dofs.iter().enumerate() {
                let v = ke[a * n + b];
                if v != 0.0 {
                    let k = rows
                        .binary_search(&i)
                        .unwrap_or_else(|_| panic!("entry ({i}, {j}) outside the pattern"));
                    self.values[cp[j] + k] += v;
                }
            }
        }
    }

    /// Entry (i, j), zero outside the pattern.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let cp = self.pattern.col_ptr();
        let rows = &self.pattern.row_idx()[cp[j]..cp[j + 1]];
        rows.binary_search(&i)
            .map(|k| self.values[cp[j] + k])
            .unwrap_or(0.0)
    }
}
