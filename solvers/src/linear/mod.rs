//! Linear solvers implementing the graph crate's [`LinearSolver`] / [`Factorization`] traits:
//! faer sparse LU (general and transposed systems), faer sparse Cholesky (SPD matrices, lower
//! triangle read), sparse symmetric-indefinite `LBLᵀ` of the symmetric part with refined solves
//! (symmetric and nearly symmetric matrices, e.g. finite-element tangents), and dense LU for
//! small systems.
//!
//! Every solver analyses a pattern once ([`LinearSolver::analyze`]: validation, structural rank,
//! fill-reducing ordering and symbolic factorization), after which
//! [`Factorization::factor`] refactorizes new values reusing the symbolic structure, the
//! numeric storage and the workspace. All faer calls run sequentially (`Par::Seq`).
//!
//! # Failure modes
//! - a malformed pattern or wrong lengths: [`LinearError::Dimension`];
//! - a structurally singular pattern (empty row or column, structural rank deficit, a missing
//!   diagonal for Cholesky): [`LinearError::Singular`] from `analyze`;
//! - a numerically singular matrix (zero pivot) or a non-positive Cholesky pivot:
//!   [`LinearError::Singular`] from `factor`, naming the column;
//! - non-finite input values or a non-finite solution: [`LinearError::NonFinite`];
//! - a panic inside faer: caught and returned as [`LinearError::Singular`] carrying its message.
//!
//! # Choosing a kind
//! [`LinearKind::Auto`] uses dense LU for patterns below [`DENSE_THRESHOLD`] unknowns, and for
//! patterns with at least half of their entries stored at every size (a dense influence matrix
//! of a few thousand unknowns stays dense: sparse LU on it stores the same fill with index
//! overhead and runs slower); sparse LU otherwise. The numbers come from `examples/linear_crossover.rs` (release mode,
//! this project's 2-core machine, time of one refactorization plus one solve): sparse LU
//! overtakes dense LU at n ≈ 16 on a tridiagonal chain and at n ≈ 36 on a 2-D five-point grid
//! (faer's sparse machinery costs a few microseconds per refactorization whatever the size),
//! while on fully coupled and half-filled random patterns dense LU stays 1.6–11× faster at
//! every size measured (up to 512).

mod dense;
mod krylov;
mod ordering;
mod sparse;
mod structure;
mod symmetric;

use anguilla_graph::{Factorization, LinearError, LinearKind, LinearSolver, SparsityPattern};
use dense::DenseLu;
use sparse::{SparseLlt, SparseLu};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use symmetric::SparseLblt;

/// Below this many unknowns [`LinearKind::Auto`] uses dense LU whatever the pattern.
pub const DENSE_THRESHOLD: usize = 32;

/// The largest size at which the crossover of dense and sparse LU on half-filled patterns was
/// measured (dense LU was faster at every size up to it). [`LinearKind::Auto`] no longer
/// limits dense LU to it: half-filled patterns get dense LU at every size.
pub const DENSE_FILL_MAX_N: usize = 512;

/// The faer-backed linear solver for every [`LinearKind`].
///
/// Clones share one factorization counter, so [`total_factorizations`](Self::total_factorizations)
/// counts the numeric factorizations of every [`Factorization`] created through any clone.
///
/// # Examples
/// ```
/// use anguilla_graph::{LinearKind, LinearSolver, SparsityPattern};
/// use anguilla_solvers::FaerLinearSolver;
///
/// // [[4, 1], [1, 3]] in CSC order.
/// let pattern = SparsityPattern::from_entries(2, 2, &[(0, 0), (1, 0), (0, 1), (1, 1)]);
/// let solver = FaerLinearSolver::new(LinearKind::SparseLu);
/// let mut lu = solver.analyze(&pattern)?;
/// lu.factor(&[4.0, 1.0, 1.0, 3.0])?;
/// let mut x = vec![1.0, 2.0];
/// lu.solve_in_place(&mut x)?;
/// assert!((4.0 * x[0] + x[1] - 1.0).abs() < 1e-14 && (x[0] + 3.0 * x[1] - 2.0).abs() < 1e-14);
/// assert_eq!(solver.total_factorizations(), 1);
/// # Ok::<(), anguilla_graph::LinearError>(())
/// ```
#[derive(Clone, Debug)]
pub struct FaerLinearSolver {
    kind: LinearKind,
    dense_threshold: usize,
    threads: usize,
    counter: Arc<AtomicUsize>,
}

impl FaerLinearSolver {
    /// A solver of the given kind (with [`DENSE_THRESHOLD`] for `Auto`).
    pub fn new(kind: LinearKind) -> Self {
        FaerLinearSolver { kind, dense_threshold: DENSE_THRESHOLD, threads: 1, counter: Arc::new(AtomicUsize::new(0)) }
    }

    /// Sets the size below which [`LinearKind::Auto`] uses dense LU.
    pub fn with_dense_threshold(mut self, dense_threshold: usize) -> Self {
        self.dense_threshold = dense_threshold;
        self
    }

    /// Runs the numeric factorizations of [`LinearKind::SparseLblt`] on `threads` threads
    /// (default 1). Faster on large 3-D problems; the factor may differ from the sequential one
    /// in the last bits, so runs that must be bitwise reproducible keep one thread.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// The configured kind.
    pub fn kind(&self) -> LinearKind {
        self.kind
    }

    /// The kind `analyze` uses for `pattern` (`Auto` resolved by size and fill).
    pub fn resolve(&self, pattern: &SparsityPattern) -> LinearKind {
        let n = pattern.ncols;
        let half_filled = 2 * pattern.nnz() >= n * n;
        match self.kind {
            LinearKind::Auto if n < self.dense_threshold || half_filled => LinearKind::DenseLu,
            LinearKind::Auto => LinearKind::SparseLu,
            kind => kind,
        }
    }

    /// Numeric factorizations performed by every factorization this solver (or a clone) created.
    pub fn total_factorizations(&self) -> usize {
        self.counter.load(Ordering::Relaxed)
    }
}

impl Default for FaerLinearSolver {
    fn default() -> Self {
        Self::new(LinearKind::Auto)
    }
}

fn kind_name(kind: LinearKind) -> &'static str {
    match kind {
        LinearKind::Auto => "auto",
        LinearKind::DenseLu => "dense_lu",
        LinearKind::SparseLu => "sparse_lu",
        LinearKind::SparseLlt => "sparse_llt",
        LinearKind::SparseLblt => "sparse_lblt",
    }
}

impl LinearSolver for FaerLinearSolver {
    fn name(&self) -> &'static str {
        kind_name(self.kind)
    }

    fn analyze(&self, pattern: &SparsityPattern) -> Result<Box<dyn Factorization>, LinearError> {
        let kind = self.resolve(pattern);
        let name = kind_name(kind);
        structure::validate_pattern(name, pattern)?;
        structure::check_structural_rank(name, pattern)?;
        let counter = Arc::clone(&self.counter);
        Ok(match kind {
            LinearKind::DenseLu => Box::new(DenseLu::new(pattern, counter)),
            LinearKind::SparseLlt => {
                structure::check_diagonal(name, pattern)?;
                Box::new(SparseLlt::new(pattern, counter)?)
            }
            LinearKind::SparseLblt => Box::new(SparseLblt::with_threads(pattern, counter, self.threads)?),
            _ => Box::new(SparseLu::new(pattern, counter)?),
        })
    }
}

/// A shared linear solver of the given kind (a [`FaerLinearSolver`]).
pub fn linear_solver(kind: LinearKind) -> Arc<dyn LinearSolver> {
    Arc::new(FaerLinearSolver::new(kind))
}
