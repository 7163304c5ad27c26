//! The linear-solver interface implicit operations use: a sparse pattern analysed once, then
//! numeric factorizations of new values and (transposed) solves. Implemented in the solvers
//! crate (faer sparse LLT/LU, dense LU for small systems).

use std::fmt;

/// A sparsity pattern in compressed sparse column form (rows sorted within each column).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SparsityPattern {
    /// Number of rows.
    pub nrows: usize,
    /// Number of columns.
    pub ncols: usize,
    /// Offsets of each column's entries in `row_indices` (`ncols + 1` values).
    pub col_starts: Vec<usize>,
    /// Row index of each stored entry.
    pub row_indices: Vec<usize>,
}

impl SparsityPattern {
    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_indices.len()
    }

    /// A pattern from (row, col) pairs (duplicates merged).
    pub fn from_entries(nrows: usize, ncols: usize, entries: &[(usize, usize)]) -> Self {
        let mut cols: Vec<Vec<usize>> = vec![Vec::new(); ncols];
        for &(r, c) in entries {
            cols[c].push(r);
        }
        let mut col_starts = Vec::with_capacity(ncols + 1);
        let mut row_indices = Vec::with_capacity(entries.len());
        col_starts.push(0);
        for mut c in cols {
            c.sort_unstable();
            c.dedup();
            row_indices.extend(c);
            col_starts.push(row_indices.len());
        }
        SparsityPattern { nrows, ncols, col_starts, row_indices }
    }

    /// The dense pattern of an `n × m` matrix.
    pub fn dense(nrows: usize, ncols: usize) -> Self {
        let entries: Vec<(usize, usize)> = (0..ncols).flat_map(|c| (0..nrows).map(move |r| (r, c))).collect();
        Self::from_entries(nrows, ncols, &entries)
    }

    /// Position of entry (row, col) in the value array, if stored.
    pub fn position(&self, row: usize, col: usize) -> Option<usize> {
        let (a, b) = (self.col_starts[col], self.col_starts[col + 1]);
        self.row_indices[a..b].binary_search(&row).ok().map(|k| a + k)
    }

    /// Whether the pattern is structurally symmetric.
    pub fn is_symmetric(&self) -> bool {
        self.nrows == self.ncols
            && (0..self.ncols).all(|c| {
                self.row_indices[self.col_starts[c]..self.col_starts[c + 1]]
                    .iter()
                    .all(|&r| self.position(c, r).is_some())
            })
    }
}

/// A failed factorization or solve.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LinearError {
    /// The matrix is (numerically or structurally) singular, or not positive definite for a
    /// Cholesky factorization.
    #[error("singular matrix: {0}")]
    Singular(String),
    /// A solve produced non-finite values (faer reports numerical singularity this way).
    #[error("solve produced non-finite values{0}")]
    NonFinite(String),
    /// Sizes do not match the analysed pattern.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// The factorization does not offer the requested operation.
    #[error("not supported: {0}")]
    Unsupported(String),
}

/// How many eigenvalues of a symmetric matrix are negative, zero and positive, read off a
/// symmetric factorization `P A Pᵀ = L D Lᵀ` (`D` block diagonal with 1×1 and 2×2 blocks):
/// by Sylvester's law of inertia `A` and `D` have the same counts. For a tangent stiffness it
/// says whether an equilibrium is stable (no negative eigenvalue) without computing one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Inertia {
    /// Negative eigenvalues.
    pub negative: usize,
    /// Zero eigenvalues (exactly zero pivots).
    pub zero: usize,
    /// Positive eigenvalues.
    pub positive: usize,
}

/// Which factorization a linear solver uses.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub enum LinearKind {
    /// Dense LU for small patterns and for patterns with at least half of their entries stored
    /// (at any size: a dense matrix stays dense), sparse LU otherwise.
    #[default]
    Auto,
    /// Dense LU with partial pivoting.
    DenseLu,
    /// Sparse LU (for general and transposed systems).
    SparseLu,
    /// Sparse Cholesky (symmetric positive definite matrices only; transposed solves are plain
    /// solves).
    SparseLlt,
    /// Sparse symmetric-indefinite `LBLᵀ` of the symmetric part `(A + Aᵀ)/2` with a symmetric
    /// ordering (AMD, or nested dissection when its factor is smaller); plain and transposed
    /// solves with `A` itself are refined to a backward error near machine precision (GMRES preconditioned by the factor), with a fallback to
    /// sparse LU for matrices the factor cannot serve. For matrices that are symmetric or
    /// nearly so (finite-element tangents, with or without follower loads).
    SparseLblt,
}

/// Creates factorizations for matrices of a fixed pattern.
pub trait LinearSolver: Send + Sync + fmt::Debug {
    /// A readable name (`"sparse_lu"`, ...).
    fn name(&self) -> &'static str;
    /// Symbolic analysis of `pattern`, reused by every numeric factorization.
    ///
    /// # Errors
    /// If the pattern is structurally singular or not square.
    fn analyze(&self, pattern: &SparsityPattern) -> Result<Box<dyn Factorization>, LinearError>;
}

/// Numeric factorizations of matrices with one pattern, and solves with the latest one.
pub trait Factorization: Send + fmt::Debug {
    /// Factorizes the matrix whose stored entries (in the pattern's CSC order) are `values`.
    ///
    /// # Errors
    /// [`LinearError::Singular`] when the factorization fails.
    fn factor(&mut self, values: &[f64]) -> Result<(), LinearError>;
    /// Overwrites `rhs` with `A⁻¹ rhs` for the last factorized `A`.
    ///
    /// # Errors
    /// [`LinearError::NonFinite`] when the solution is not finite.
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError>;
    /// Overwrites `rhs` with `A⁻ᵀ rhs` for the last factorized `A`.
    ///
    /// # Errors
    /// As [`solve_in_place`](Self::solve_in_place).
    fn solve_transpose_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError>;
    /// How many numeric factorizations this object has performed.
    fn n_factorizations(&self) -> usize;
    /// Stored entries of the factors (the fill: `L` and `U` for LU, `L` for the symmetric
    /// factorizations), when the factorization knows it.
    fn factor_nnz(&self) -> Option<usize> {
        None
    }
    /// The inertia of the last factorized matrix's symmetric part, for factorizations that
    /// factor it symmetrically (`None` otherwise, or before a factorization).
    fn inertia(&self) -> Option<Inertia> {
        None
    }
}
