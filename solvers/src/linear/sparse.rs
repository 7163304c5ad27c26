//! Sparse LU and Cholesky (LLT) factorizations on faer's low-level API: the symbolic analysis
//! (fill-reducing ordering, elimination structure) is done once per pattern, and every numeric
//! refactorization reuses it together with the numeric storage and the workspace.

use super::dense::not_factorized;
use super::structure::{check_rhs, check_solution, check_values, guarded};
use anguilla_graph::{Factorization, LinearError, SparsityPattern};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::LuError;
use faer::sparse::linalg::cholesky::{
    LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::linalg::lu::{LuRef, NumericLu, SymbolicLu, factorize_symbolic_lu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Converts a validated [`SparsityPattern`] to faer's symbolic CSC matrix.
fn faer_pattern(name: &str, pattern: &SparsityPattern) -> Result<SymbolicSparseColMat<usize>, LinearError> {
    guarded(name, "the pattern conversion", || {
        Ok(SymbolicSparseColMat::new_checked(
            pattern.nrows,
            pattern.ncols,
            pattern.col_starts.clone(),
            None,
            pattern.row_indices.clone(),
        ))
    })
}

/// Sparse LU with partial (threshold) pivoting and a COLAMD column ordering.
///
/// `analyze` runs `factorize_symbolic_lu`; `factor` runs `factorize_numeric_lu` into the same
/// [`NumericLu`] and workspace every time. After each numeric factorization one probe solve (of
/// a vector of ones) checks the factor: faer signals an exactly zero pivot by producing `inf`
/// and `NaN` rather than an error, and the probe turns that into [`LinearError::Singular`] at
/// factorization time, where Newton reports it as a singular Jacobian. The probe costs one
/// triangular solve pair, a few percent of a factorization.
pub(crate) struct SparseLu {
    source: SparsityPattern,
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    buffer: MemBuffer,
    probe: Vec<f64>,
    valid: bool,
    n_factorizations: usize,
    counter: Arc<AtomicUsize>,
}

const LU: &str = "sparse_lu";
const LLT: &str = "sparse_llt";

impl fmt::Debug for SparseLu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SparseLu")
            .field("n", &self.pattern.ncols())
            .field("nnz", &self.pattern.row_idx().len())
            .field("valid", &self.valid)
            .field("n_factorizations", &self.n_factorizations)
            .finish()
    }
}

impl SparseLu {
    /// Symbolic analysis of a validated square pattern.
    ///
    /// # Errors
    /// [`LinearError::Dimension`] if faer rejects the pattern, [`LinearError::Singular`] if the
    /// analysis fails or panics.
    pub(crate) fn new(pattern: &SparsityPattern, counter: Arc<AtomicUsize>) -> Result<Self, LinearError> {
        let faer_pattern = faer_pattern(LU, pattern)?;
        let symbolic = guarded(LU, "the symbolic analysis", || {
            factorize_symbolic_lu(faer_pattern.as_ref(), Default::default())
                .map_err(|e| LinearError::Singular(format!("{LU}: symbolic analysis failed: {e:?}")))
        })?;
        let par = Par::Seq;
        let req = symbolic
            .factorize_numeric_lu_scratch::<f64>(par, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, par))
            .or(symbolic.solve_transpose_in_place_scratch::<f64>(1, par));
        Ok(SparseLu {
            source: pattern.clone(),
            pattern: faer_pattern,
            symbolic,
            numeric: NumericLu::new(),
            buffer: MemBuffer::new(req),
            probe: vec![0.0; pattern.ncols],
            valid: false,
            n_factorizations: 0,
            counter,
        })
    }

    fn solve_impl(&mut self, rhs: &mut [f64], transpose: bool) -> Result<(), LinearError> {
        let n = self.pattern.ncols();
        check_rhs(LU, n, rhs)?;
        if !self.valid {
            return Err(not_factorized());
        }
        lu_solve(&self.symbolic, &self.numeric, &mut self.buffer, rhs, transpose)?;
        check_solution(LU, rhs)
    }
}

fn lu_solve(
    symbolic: &SymbolicLu<usize>,
    numeric: &NumericLu<usize, f64>,
    buffer: &mut MemBuffer,
    rhs: &mut [f64],
    transpose: bool,
) -> Result<(), LinearError> {
    let n = rhs.len();
    guarded(LU, "the solve", || {
        let lu = LuRef::new_unchecked(symbolic, numeric);
        let rhs = MatMut::from_column_major_slice_mut(rhs, n, 1);
        let stack = MemStack::new(buffer);
        if transpose {
            lu.solve_transpose_in_place_with_conj(Conj::No, rhs, Par::Seq, stack);
        } else {
            lu.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, stack);
        }
        Ok(())
    })
}

impl Factorization for SparseLu {
    fn factor(&mut self, values: &[f64]) -> Result<(), LinearError> {
        self.valid = false;
        let n = self.pattern.ncols();
        check_values(LU, &self.source, values)?;
        self.n_factorizations += 1;
        self.counter.fetch_add(1, Ordering::Relaxed);
        let (symbolic, numeric, buffer, a_pattern) =
            (&self.symbolic, &mut self.numeric, &mut self.buffer, &self.pattern);
        guarded(LU, "the numeric factorization", || {
            let a = SparseColMatRef::new(a_pattern.as_ref(), values);
            match symbolic.factorize_numeric_lu(numeric, a, Par::Seq, MemStack::new(buffer), Default::default()) {
                Ok(_) => Ok(()),
                Err(LuError::SymbolicSingular { index }) => {
                    let column = symbolic.col_perm().arrays().0.get(index).copied().unwrap_or(index);
                    Err(LinearError::Singular(format!(
                        "{LU}: no nonzero pivot for column {column} (elimination step {index} of {n}): the matrix is numerically singular"
                    )))
                }
                Err(LuError::Generic(e)) => {
                    Err(LinearError::Singular(format!("{LU}: numeric factorization failed: {e:?}")))
                }
            }
        })?;
        self.probe.fill(1.0);
        lu_solve(&self.symbolic, &self.numeric, &mut self.buffer, &mut self.probe, false)?;
        if let Some(i) = self.probe.iter().position(|v| !v.is_finite()) {
            let bad = self.probe.iter().filter(|v| !v.is_finite()).count();
            return Err(LinearError::Singular(format!(
                "{LU}: zero pivot: the matrix is numerically singular (a probe solve with its factor gives NaN or inf in {bad} of {n} entries, first x[{i}] = {})",
                self.probe[i]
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

/// Sparse Cholesky `A = L Lᵀ` with an AMD ordering, for symmetric positive definite matrices.
///
/// **Only the lower triangle is read** (entries with row ≥ column); entries above the diagonal
/// may be stored in the pattern but their values are ignored, and the matrix is taken to be the
/// symmetric one with that lower triangle. A transposed solve is therefore the same as a plain
/// solve. A pivot that is not positive (an indefinite or singular matrix) is reported as
/// [`LinearError::Singular`] naming the column.
pub(crate) struct SparseLlt {
    source: SparsityPattern,
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    buffer: MemBuffer,
    valid: bool,
    n_factorizations: usize,
    counter: Arc<AtomicUsize>,
}

impl fmt::Debug for SparseLlt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SparseLlt")
            .field("n", &self.pattern.ncols())
            .field("nnz", &self.pattern.row_idx().len())
            .field("nnz_factor", &self.l_values.len())
            .field("valid", &self.valid)
            .field("n_factorizations", &self.n_factorizations)
            .finish()
    }
}

impl SparseLlt {
    /// Symbolic analysis of a validated square pattern (its lower triangle).
    ///
    /// # Errors
    /// As [`SparseLu::new`].
    pub(crate) fn new(pattern: &SparsityPattern, counter: Arc<AtomicUsize>) -> Result<Self, LinearError> {
        let faer_pattern = faer_pattern(LLT, pattern)?;
        let symbolic = guarded(LLT, "the symbolic analysis", || {
            factorize_symbolic_cholesky(faer_pattern.as_ref(), Side::Lower, SymmetricOrdering::Amd, Default::default())
                .map_err(|e| LinearError::Singular(format!("{LLT}: symbolic analysis failed: {e:?}")))
        })?;
        let par = Par::Seq;
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(par, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, par));
        Ok(SparseLlt {
            source: pattern.clone(),
            pattern: faer_pattern,
            l_values: vec![0.0; symbolic.len_val()],
            symbolic,
            buffer: MemBuffer::new(req),
            valid: false,
            n_factorizations: 0,
            counter,
        })
    }

    fn solve_impl(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        let n = self.pattern.ncols();
        check_rhs(LLT, n, rhs)?;
        if !self.valid {
            return Err(not_factorized());
        }
        let (symbolic, l_values, buffer) = (&self.symbolic, &self.l_values, &mut self.buffer);
        guarded(LLT, "the solve", || {
            let llt = LltRef::new(symbolic, l_values);
            llt.solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(rhs, n, 1),
                Par::Seq,
                MemStack::new(buffer),
            );
            Ok(())
        })?;
        check_solution(LLT, rhs)
    }
}

impl Factorization for SparseLlt {
    fn factor(&mut self, values: &[f64]) -> Result<(), LinearError> {
        self.valid = false;
        let n = self.pattern.ncols();
        check_values(LLT, &self.source, values)?;
        self.n_factorizations += 1;
        self.counter.fetch_add(1, Ordering::Relaxed);
        let (symbolic, l_values, buffer, a_pattern) =
            (&self.symbolic, &mut self.l_values, &mut self.buffer, &self.pattern);
        guarded(LLT, "the numeric factorization", || {
            let a = SparseColMatRef::new(a_pattern.as_ref(), values);
            let result = symbolic.factorize_numeric_llt(
                l_values,
                a,
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(buffer),
                Default::default(),
            );
            match result {
                Ok(_) => Ok(()),
                Err(LltError::NonPositivePivot { index }) => {
                    // faer 0.24's simplicial kernel reports the step one-based, the supernodal
                    // kernel zero-based.
                    let index = match symbolic.raw() {
                        SymbolicCholeskyRaw::Simplicial(_) => index.saturating_sub(1),
                        SymbolicCholeskyRaw::Supernodal(_) => index,
                    };
                    let column = symbolic.perm().and_then(|p| p.arrays().0.get(index).copied()).unwrap_or(index);
                    Err(LinearError::Singular(format!(
                        "{LLT}: the matrix is not positive definite: pivot for column {column} (elimination step {index} of {n}) is not positive"
                    )))
                }
            }
        })?;
        self.valid = true;
        Ok(())
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.solve_impl(rhs)
    }

    /// The matrix is symmetric (only its lower triangle is read), so this is a plain solve.
    fn solve_transpose_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.solve_impl(rhs)
    }

    fn n_factorizations(&self) -> usize {
        self.n_factorizations
    }

    fn factor_nnz(&self) -> Option<usize> {
        Some(self.l_values.len())
    }
}
