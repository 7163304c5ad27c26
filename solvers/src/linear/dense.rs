//! Dense LU with partial pivoting (faer) for small systems: the values of a sparse pattern are
//! scattered into a preallocated column-major matrix and factorized in place.

use super::structure::{check_rhs, check_solution, check_values, guarded};
use anguilla_graph::{Factorization, LinearError, SparsityPattern};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::perm::PermRef;
use faer::{Conj, Mat, MatMut, Par};
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

const NAME: &str = "dense_lu";

/// A dense LU factorization of matrices with one sparsity pattern.
///
/// All storage (the `n × n` matrix, the row permutation and faer's workspace) is allocated in
/// [`DenseLu::new`]; [`factor`](Factorization::factor) and the solves do not allocate.
pub(crate) struct DenseLu {
    pattern: SparsityPattern,
    lu: Mat<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    buffer: MemBuffer,
    valid: bool,
    n_factorizations: usize,
    counter: Arc<AtomicUsize>,
}

impl fmt::Debug for DenseLu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DenseLu")
            .field("n", &self.pattern.ncols)
            .field("nnz", &self.pattern.nnz())
            .field("valid", &self.valid)
            .field("n_factorizations", &self.n_factorizations)
            .finish()
    }
}

impl DenseLu {
    /// Allocates the storage for a validated square `pattern`.
    pub(crate) fn new(pattern: &SparsityPattern, counter: Arc<AtomicUsize>) -> Self {
        let n = pattern.ncols;
        let par = Par::Seq;
        let req = factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default())
            .or(solve::solve_in_place_scratch::<usize, f64>(n, 1, par))
            .or(solve::solve_transpose_in_place_scratch::<usize, f64>(n, 1, par));
        DenseLu {
            pattern: pattern.clone(),
            lu: Mat::zeros(n, n),
            perm: vec![0; n],
            perm_inv: vec![0; n],
            buffer: MemBuffer::new(req),
            valid: false,
            n_factorizations: 0,
            counter,
        }
    }

    fn solve_impl(&mut self, rhs: &mut [f64], transpose: bool) -> Result<(), LinearError> {
        let n = self.pattern.ncols;
        check_rhs(NAME, n, rhs)?;
        if !self.valid {
            return Err(not_factorized());
        }
        let (lu, perm, perm_inv, buffer) = (&self.lu, &self.perm, &self.perm_inv, &mut self.buffer);
        guarded(NAME, "the solve", || {
            let row_perm = PermRef::new_checked(perm, perm_inv, n);
            let rhs = MatMut::from_column_major_slice_mut(rhs, n, 1);
            let stack = MemStack::new(buffer);
            if transpose {
                solve::solve_transpose_in_place_with_conj(
                    lu.as_ref(),
                    lu.as_ref(),
                    row_perm,
                    Conj::No,
                    rhs,
                    Par::Seq,
                    stack,
                );
            } else {
                solve::solve_in_place_with_conj(lu.as_ref(), lu.as_ref(), row_perm, Conj::No, rhs, Par::Seq, stack);
            }
            Ok(())
        })?;
        check_solution(NAME, rhs)
    }
}

pub(crate) fn not_factorized() -> LinearError {
    LinearError::Singular("no usable factorization: factor was not called, or its last call failed".to_string())
}

impl Factorization for DenseLu {
    fn factor(&mut self, values: &[f64]) -> Result<(), LinearError> {
        self.valid = false;
        check_values(NAME, &self.pattern, values)?;
        self.n_factorizations += 1;
        self.counter.fetch_add(1, Ordering::Relaxed);
        let n = self.pattern.ncols;
        let mut a = self.lu.as_mut();
        a.fill(0.0);
        for c in 0..n {
            for k in self.pattern.col_starts[c]..self.pattern.col_starts[c + 1] {
                a[(self.pattern.row_indices[k], c)] = values[k];
            }
        }
        let (lu, perm, perm_inv, buffer) = (&mut self.lu, &mut self.perm, &mut self.perm_inv, &mut self.buffer);
        guarded(NAME, "the factorization", || {
            factor::lu_in_place(lu.as_mut(), perm, perm_inv, Par::Seq, MemStack::new(buffer), Default::default());
            Ok(())
        })?;
        // Partial pivoting leaves a zero pivot exactly when the leading columns are linearly
        // dependent; near-singular matrices are caught by the solution check instead (a pivot
        // threshold would misjudge badly scaled but regular Jacobians).
        if let Some(j) = (0..n).find(|&j| self.lu[(j, j)] == 0.0 || !self.lu[(j, j)].is_finite()) {
            return Err(LinearError::Singular(format!(
                "{NAME}: pivot {j} is {} after partial pivoting: the first {} columns are linearly dependent",
                self.lu[(j, j)],
                j + 1
            )));
        }
        self.valid = true;
        Ok(())
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.solve_impl(rhs, false)
    }

    fn solve_transpose_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.solve_impl(rhs, true)
    }

    fn n_factorizations(&self) -> usize {
        self.n_factorizations
    }
}
