//! Block-sparse symmetric normal equations (upper triangle, CSC) and their sparse Cholesky
//! factorisation with faer: fill-reducing ordering and symbolic analysis once per structure,
//! numeric factorisation per iteration into reused buffers.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::SymbolicSparseColMatRef;
use faer::{Conj, MatMut, Par, Side};

use crate::error::{PoseGraphError, Result};

/// Sparsity pattern of a symmetric matrix made of `d x d` blocks, stored as the upper
/// triangle in compressed sparse columns. For block column `c`, the row blocks `r < c` that are
/// coupled to it are stored first (sorted), then the upper part of the diagonal block.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BlockPattern {
    /// Block size.
    pub d: usize,
    /// Number of block rows / columns.
    pub blocks: usize,
    /// Scalar column pointers, `blocks * d + 1`.
    pub col_ptr: Vec<usize>,
    /// Scalar row indices.
    pub row_idx: Vec<usize>,
    /// For block column `c`, its coupled row blocks `r < c` are
    /// `above[above_ptr[c]..above_ptr[c + 1]]`, sorted.
    pub above_ptr: Vec<usize>,
    pub above: Vec<u32>,
}

impl BlockPattern {
    /// The pattern for `blocks` blocks of size `d` coupled by `pairs` (any order, duplicates
    /// allowed, `r != c`).
    pub fn new(d: usize, blocks: usize, pairs: &[(u32, u32)]) -> Self {
        let mut count = vec![0usize; blocks + 1];
        for &(a, b) in pairs {
            count[a.max(b) as usize + 1] += 1;
        }
        for k in 0..blocks {
            count[k + 1] += count[k];
        }
        let mut fill = count.clone();
        let mut above = vec![0u32; pairs.len()];
        for &(a, b) in pairs {
            let c = a.max(b) as usize;
            above[fill[c]] = a.min(b);
            fill[c] += 1;
        }
        // Sort and dedupe each column's list, compacting in place.
        let mut above_ptr = vec![0usize; blocks + 1];
        let mut write = 0;
        for c in 0..blocks {
            let list = &mut above[count[c]..count[c + 1]];
            list.sort_unstable();
            let mut last = u32::MAX;
            let start = write;
            for k in count[c]..count[c + 1] {
                let v = above[k];
                if v != last {
                    above[write] = v;
                    write += 1;
                    last = v;
                }
            }
            above_ptr[c] = start;
            above_ptr[c + 1] = write;
        }
        above.truncate(write);
        let n = blocks * d;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for c in 0..blocks {
            let rows = &above[above_ptr[c]..above_ptr[c + 1]];
            for b in 0..d {
                for &r in rows {
                    row_idx.extend((0..d).map(|a| r as usize * d + a));
                }
                row_idx.extend((0..=b).map(|a| c * d + a));
                col_ptr.push(row_idx.len());
            }
        }
        Self {
            d,
            blocks,
            col_ptr,
            row_idx,
            above_ptr,
            above,
        }
    }

    /// Number of stored (upper-triangle) entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Scalar dimension.
    pub fn dim(&self) -> usize {
        self.blocks * self.d
    }

    /// Position of row block `r` in block column `c`'s list (`r < c`; the pair must exist).
    pub fn slot(&self, r: u32, c: u32) -> u32 {
        let list = &self.above[self.above_ptr[c as usize]..self.above_ptr[c as usize + 1]];
        list.binary_search(&r).unwrap_or(0) as u32
    }

    /// Value index of entry `(r * d + a, c * d + b)` of the off-diagonal block `(r, c)`,
    /// `r < c`, whose slot is `slot`.
    #[inline]
    pub fn offdiag_index(&self, slot: u32, c: u32, a: usize, b: usize) -> usize {
        self.col_ptr[c as usize * self.d + b] + slot as usize * self.d + a
    }

    /// Value index of entry `(c * d + a, c * d + b)`, `a <= b`, of diagonal block `c`.
    #[inline]
    pub fn diag_index(&self, c: u32, a: usize, b: usize) -> usize {
        let c = c as usize;
        self.col_ptr[c * self.d + b] + (self.above_ptr[c + 1] - self.above_ptr[c]) * self.d + a
    }

    /// Value indices of the scalar diagonal, in order.
    pub fn diagonal_indices(&self) -> Vec<usize> {
        (0..self.dim()).map(|k| self.col_ptr[k + 1] - 1).collect()
    }

    fn symbolic(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(
            self.dim(),
            self.dim(),
            &self.col_ptr,
            None,
            &self.row_idx,
        )
    }

    /// Approximate minimum degree ordering of the block graph (one entry per block).
    pub fn block_amd(&self) -> Result<Vec<usize>> {
        let nb = self.blocks;
        let mut col_ptr = Vec::with_capacity(nb + 1);
        let mut row_idx = Vec::with_capacity(self.above.len() + nb);
        col_ptr.push(0);
        for c in 0..nb {
            row_idx.extend(
                self.above[self.above_ptr[c]..self.above_ptr[c + 1]]
                    .iter()
                    .map(|&r| r as usize),
            );
            row_idx.push(c);
            col_ptr.push(row_idx.len());
        }
        let sym = SymbolicSparseColMatRef::new_checked(nb, nb, &col_ptr, None, &row_idx);
        let mut perm = vec![0usize; nb];
        let mut perm_inv = vec![0usize; nb];
        let mut mem = MemBuffer::try_new(amd::order_scratch::<usize>(nb, row_idx.len()))
            .map_err(|e| PoseGraphError::Factorisation(format!("{e:?}")))?;
        amd::order(
            &mut perm,
            &mut perm_inv,
            sym,
            amd::Control::default(),
            MemStack::new(&mut mem),
        )
        .map_err(|e| PoseGraphError::Factorisation(format!("ordering: {e:?}")))?;
        Ok(perm)
    }
}

/// Sparse `L L^T` factorisation of a [`BlockPattern`] matrix: symbolic analysis once,
/// numeric factorisation and solves into buffers reused across iterations.
pub(crate) struct SparseCholesky {
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    buffer: MemBuffer,
    par: Par,
    /// The block ordering used (`order[k]` = block eliminated k-th).
    pub block_order: Vec<usize>,
}

impl std::fmt::Debug for SparseCholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseCholesky")
            .field("factor_nnz", &self.l_values.len())
            .finish()
    }
}

impl SparseCholesky {
    /// Symbolic analysis of `pattern` with the block elimination order `block_order`.
    pub fn new(pattern: &BlockPattern, block_order: Vec<usize>) -> Result<Self> {
        let d = pattern.d;
        let n = pattern.dim();
        let mut fwd = vec![0usize; n];
        for (k, &b) in block_order.iter().enumerate() {
            for a in 0..d {
                fwd[k * d + a] = b * d + a;
            }
        }
        let mut inv = vec![0usize; n];
        for (k, &f) in fwd.iter().enumerate() {
            inv[f] = k;
        }
        let perm = faer::perm::PermRef::new_checked(&fwd, &inv, n);
        let symbolic = factorize_symbolic_cholesky(
            pattern.symbolic(),
            Side::Upper,
            SymmetricOrdering::Custom(perm),
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| PoseGraphError::Factorisation(format!("symbolic analysis: {e:?}")))?;
        // Sequential: rayon measured no faster on the shared 2-core machine.
        let par = Par::Seq;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(d, par),
        ]);
        let buffer =
            MemBuffer::try_new(req).map_err(|e| PoseGraphError::Factorisation(format!("{e:?}")))?;
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Self {
            symbolic,
            l_values,
            buffer,
            par,
            block_order,
        })
    }

    /// Number of stored entries of the factor `L`.
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }

    /// Numeric factorisation of the matrix with `pattern` and `values`. Returns `false`
    /// when it is not numerically positive definite.
    pub fn factor(&mut self, pattern: &BlockPattern, values: &[f64]) -> bool {
        let mat = faer::sparse::SparseColMatRef::new(pattern.symbolic(), values);
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.l_values,
                mat,
                Side::Upper,
                LltRegularization::default(),
                self.par,
                MemStack::new(&mut self.buffer),
                Default::default(),
            )
            .is_ok()
    }

    /// Solves `A X = B` in place for `ncols` right-hand sides stored column-major in `rhs`
    /// (after a successful [`SparseCholesky::factor`]).
    pub fn solve_in_place(&mut self, rhs: &mut [f64], ncols: usize) {
        let n = self.symbolic.nrows();
        let llt = LltRef::<'_, usize, f64>::new(&self.symbolic, &self.l_values);
        let m = MatMut::from_column_major_slice_mut(rhs, n, ncols);
        llt.solve_in_place_with_conj(Conj::No, m, self.par, MemStack::new(&mut self.buffer));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_indices_and_solve() {
        // 3 blocks of size 2, couplings (0,2), (1,2) and a duplicate (2,0).
        let p = BlockPattern::new(2, 3, &[(0, 2), (2, 1), (2, 0)]);
        assert_eq!(p.above, vec![0, 1]);
        let mut vals = vec![0.0; p.nnz()];
        // Dense SPD matrix A = M^T M + I built blockwise.
        let a = nalgebra::DMatrix::<f64>::from_fn(6, 6, |i, j| {
            let bi = i / 2;
            let bj = j / 2;
            let coupled = bi == bj || (bi.max(bj) == 2);
            if !coupled {
                0.0
            } else if i == j {
                10.0 + i as f64
            } else {
                0.5 + 0.1 * (i + j) as f64
            }
        });
        for c in 0..3u32 {
            for b in 0..2 {
                for a_ in 0..=b {
                    vals[p.diag_index(c, a_, b)] = a[(c as usize * 2 + a_, c as usize * 2 + b)];
                }
            }
        }
        for r in 0..2u32 {
            let s = p.slot(r, 2);
            for a_ in 0..2 {
                for b in 0..2 {
                    vals[p.offdiag_index(s, 2, a_, b)] = a[(r as usize * 2 + a_, 4 + b)];
                }
            }
        }
        let order = p.block_amd().unwrap();
        let mut chol = SparseCholesky::new(&p, order).unwrap();
        assert!(chol.factor(&p, &vals));
        let x_true = nalgebra::DVector::from_fn(6, |i, _| i as f64 - 2.0);
        let b = &a * &x_true;
        let mut rhs: Vec<f64> = b.iter().copied().collect();
        chol.solve_in_place(&mut rhs, 1);
        for i in 0..6 {
            assert!((rhs[i] - x_true[i]).abs() < 1e-10);
        }
        // Not positive definite: negative diagonal.
        vals[p.diag_index(1, 0, 0)] = -1.0;
        assert!(!chol.factor(&p, &vals));
    }
}
