//! Sparse symmetric-indefinite `LBLᵀ` of a matrix's symmetric part, with solves made exact for
//! the matrix itself by GMRES-accelerated iterative refinement (`krylov`).
//!
//! Why: the tangents of nearly incompressible solids are symmetric, or symmetric up to a small
//! follower-load stiffness, and indefinite away from equilibrium. A symmetric fill-reducing
//! ordering (AMD on `A + Aᵀ`) gives far less fill on 3-D finite-element patterns than the
//! COLAMD column ordering of sparse LU, and the symmetric factor stores one triangle. Measured
//! on the stand-in actuator module (`examples/fem_solve_timing.rs`, release, the shared 2-core
//! machine, CPU time of one factorization): 9 876 unknowns, factor 3.75e6 entries, 0.09 s
//! (sparse LU with COLAMD: 0.30 s); 67 974 unknowns, factor 7.3e7 entries, peak RSS 1.3 GB
//! for the whole solve (sparse LU: not finished after 16 minutes, 5.4 GB); 216 060 unknowns,
//! factor 4.1e8 entries (3.3 GB), 45 s, peak RSS 5.8 GB.
//!
//! Above [`ordering::LEAF`] unknowns the symbolic analysis is also run with a nested-dissection
//! ordering (`ordering`) and the smaller factor kept. On the module's level-2 tangent (179 130
//! unknowns) it gives 2.51e8 factor entries against AMD's 3.04e8 (17 % fewer), one
//! factorization 21.8 s (28.5 s with a 3.6 %-smaller dissection of coarser pieces); on level 1
//! (24 990 unknowns) AMD stays smaller (1.38e7 against 1.41e7) and is kept.

use super::dense::not_factorized;
use super::krylov::{RefineOptions, RefineReport, RefineWork, refine};
use super::ordering;
use super::sparse::SparseLu;
use super::structure::{check_rhs, check_solution, check_values, guarded};
use anguilla_graph::{Factorization, Inertia, LinearError, SparsityPattern};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, IntranodeLbltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

const LBLT: &str = "sparse_lblt";

/// The numeric factor and everything a solve with it needs.
struct Factor {
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    subdiag: Vec<f64>,
    perm_fwd: Vec<usize>,
    perm_inv: Vec<usize>,
    buffer: MemBuffer,
}

impl Factor {
    /// The inertia of the factorized symmetric part, from the block-diagonal factor `B` of
    /// `P M Pᵀ = L B Lᵀ`: faer keeps `B`'s diagonal on the diagonal of each supernode's
    /// column-major block of `l_values` and the subdiagonal of its 2×2 blocks in `subdiag`.
    fn inertia(&self) -> Inertia {
        let mut inertia = Inertia::default();
        let mut count = |d: f64| match d.partial_cmp(&0.0) {
            Some(std::cmp::Ordering::Less) => inertia.negative += 1,
            Some(std::cmp::Ordering::Greater) => inertia.positive += 1,
            _ => inertia.zero += 1,
        };
        let SymbolicCholeskyRaw::Supernodal(sn) = self.symbolic.raw() else {
            unreachable!("the symbolic analysis is always supernodal (see SparseLblt::new)")
        };
        let (begin, end, val_ptr) = (sn.supernode_begin(), sn.supernode_end(), sn.col_ptr_for_val());
        for s in 0..sn.n_supernodes() {
            let (start, ncols) = (begin[s], end[s] - begin[s]);
            let block = &self.l_values[val_ptr[s]..val_ptr[s + 1]];
            let nrows = block.len() / ncols;
            let diag = |j: usize| block[j * nrows + j];
            let mut j = 0;
            while j < ncols {
                let off = self.subdiag[start + j];
                if off == 0.0 {
                    count(diag(j));
                    j += 1;
                } else {
                    // A 2×2 pivot [[a, b], [b, c]]: eigenvalues of opposite signs when its
                    // determinant is negative, else both with the sign of its trace.
                    let (a, c) = (diag(j), diag(j + 1));
                    let det = a * c - off * off;
                    if det < 0.0 {
                        count(-1.0);
                        count(1.0);
                    } else {
                        count(a + c);
                        count(if det == 0.0 { 0.0 } else { a + c });
                    }
                    j += 2;
                }
            }
        }
        inertia
    }

    /// Overwrites `rhs` with `M⁻¹ rhs` for the factorized symmetric part `M`.
    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        let n = rhs.len();
        let Factor { symbolic, l_values, subdiag, perm_fwd, perm_inv, buffer } = self;
        guarded(LBLT, "the solve", || {
            // Checked (O(n)): the arrays are the numeric factorization's pivoting permutation.
            let perm = PermRef::new_checked(perm_fwd, perm_inv, n);
            let lblt = IntranodeLbltRef::new(symbolic, l_values, subdiag, perm);
            lblt.solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(rhs, n, 1),
                Par::Seq,
                MemStack::new(buffer),
            );
            Ok(())
        })?;
        if rhs.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(LinearError::NonFinite(format!(" ({LBLT}: a zero pivot in the factor of the symmetric part)")))
        }
    }
}

/// Sparse `LBLᵀ` (Bunch–Kaufman pivoting within supernodes, faer's intranode kernel) of the
/// symmetric part `M = (A + Aᵀ)/2` with an AMD or nested-dissection ordering (whichever
/// gives the smaller factor), and solves with `A` or `Aᵀ` to a
/// normwise backward error of ~32ε by GMRES-accelerated iterative refinement preconditioned
/// by `M⁻¹`.
///
/// For a symmetric `A` (bitwise), `M = A` and a solve is one triangular solve pair plus one
/// product `A x` to confirm the backward error (refinement steps only where the pivoting kept
/// within supernodes lost accuracy). For a nonsymmetric `A` the refinement converges when `A`
/// is close to its symmetric part (a follower-load stiffness small against the elastic one).
///
/// After each factorization a probe solve (of `A·1`) checks the factor; if it fails (a zero or
/// tiny pivot the intranode pivoting cannot avoid, or `A` too far from symmetric), this
/// factorization falls back to sparse LU of `A` (analysed on first use), and reports an error
/// only when that fails too.
pub(crate) struct SparseLblt {
    source: SparsityPattern,
    /// The numeric factorization's parallelism ([`Par::Seq`] unless threads were asked for).
    par: Par,
    /// Lower triangle (with the full diagonal) of the pattern of `A + Aᵀ`.
    lower: SymbolicSparseColMat<usize>,
    /// For each stored entry of `A`: its position in `lower_values` and weight (1 on the
    /// diagonal, ½ off it).
    scatter: Vec<(usize, f64)>,
    /// For each stored entry `(r, c)` of `A`: the index of `(c, r)`, when the pattern is
    /// structurally symmetric (to tell exactly symmetric values at each factorization).
    mirror: Option<Vec<usize>>,
    lower_values: Vec<f64>,
    a_values: Vec<f64>,
    /// `‖A‖∞` and `‖Aᵀ‖∞`.
    a_norms: [f64; 2],
    factor: Factor,
    work: RefineWork,
    probe: Vec<f64>,
    lu: Option<SparseLu>,
    using_lu: bool,
    valid: bool,
    n_factorizations: usize,
    n_fallbacks: usize,
    gmres_iterations: usize,
    counter: Arc<AtomicUsize>,
}

impl fmt::Debug for SparseLblt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SparseLblt")
            .field("n", &self.source.ncols)
            .field("nnz", &self.source.nnz())
            .field("nnz_factor", &self.factor.l_values.len())
            .field("valid", &self.valid)
            .field("using_lu", &self.using_lu)
            .field("n_factorizations", &self.n_factorizations)
            .field("n_fallbacks", &self.n_fallbacks)
            .field("gmres_iterations", &self.gmres_iterations)
            .finish()
    }
}

impl SparseLblt {
    /// [`with_threads`](Self::with_threads) on one thread.
    #[cfg(test)]
    pub(crate) fn new(pattern: &SparsityPattern, counter: Arc<AtomicUsize>) -> Result<Self, LinearError> {
        Self::with_threads(pattern, counter, 1)
    }

    /// Symbolic analysis of a validated square pattern (of `A + Aᵀ`), the numeric
    /// factorization's dense kernels (supernode updates and pivoted factorizations) to run on
    /// `threads` threads when above one.
    ///
    /// # Errors
    /// [`LinearError::Singular`] if the analysis fails or panics.
    pub(crate) fn with_threads(
        pattern: &SparsityPattern,
        counter: Arc<AtomicUsize>,
        threads: usize,
    ) -> Result<Self, LinearError> {
        let par = if threads > 1 { Par::rayon(threads) } else { Par::Seq };
        let n = pattern.ncols;
        let mut entries = Vec::with_capacity(pattern.nnz() + n);
        for c in 0..n {
            entries.push((c, c));
            for &r in &pattern.row_indices[pattern.col_starts[c]..pattern.col_starts[c + 1]] {
                entries.push((r.max(c), r.min(c)));
            }
        }
        let lower_pattern = SparsityPattern::from_entries(n, n, &entries);
        drop(entries);
        let mut scatter = Vec::with_capacity(pattern.nnz());
        for c in 0..n {
            for &r in &pattern.row_indices[pattern.col_starts[c]..pattern.col_starts[c + 1]] {
                let at = lower_pattern.position(r.max(c), r.min(c)).expect("entry of the lower pattern");
                scatter.push((at, if r == c { 1.0 } else { 0.5 }));
            }
        }
        let mut mirror = Some(Vec::with_capacity(pattern.nnz()));
        'entries: for c in 0..n {
            for &r in &pattern.row_indices[pattern.col_starts[c]..pattern.col_starts[c + 1]] {
                match (pattern.position(c, r), mirror.as_mut()) {
                    (Some(k), Some(m)) => m.push(k),
                    _ => {
                        mirror = None;
                        break 'entries;
                    }
                }
            }
        }
        let nnz_lower = lower_pattern.nnz();
        let SparsityPattern { col_starts, row_indices, .. } = lower_pattern;
        let lower = guarded(LBLT, "the pattern conversion", || {
            Ok(SymbolicSparseColMat::new_checked(n, n, col_starts, None, row_indices))
        })?;
        let symbolic = guarded(LBLT, "the symbolic analysis", || {
            // Supernodal always: faer's simplicial path of this kernel does not pivot.
            let params = CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            };
            let analyse = |ordering| {
                factorize_symbolic_cholesky(lower.as_ref(), Side::Lower, ordering, params)
                    .map_err(|e| LinearError::Singular(format!("{LBLT}: symbolic analysis failed: {e:?}")))
            };
            let amd = analyse(SymmetricOrdering::Amd)?;
            if n <= ordering::LEAF {
                return Ok(amd);
            }
            // Nested dissection as well, keeping the ordering with the smaller factor.
            let fwd = ordering::nested_dissection(&lower_pattern_of(lower.as_ref()));
            let mut inv = vec![0usize; n];
            fwd.iter().enumerate().for_each(|(k, &v)| inv[v] = k);
            let nd = analyse(SymmetricOrdering::Custom(PermRef::new_checked(&fwd, &inv, n)))?;
            Ok(if nd.len_val() < amd.len_val() { nd } else { amd })
        })?;
        let req = symbolic
            .factorize_numeric_intranode_lblt_scratch::<f64>(par, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, par));
        let factor = Factor {
            l_values: vec![0.0; symbolic.len_val()],
            subdiag: vec![0.0; n],
            perm_fwd: (0..n).collect(),
            perm_inv: (0..n).collect(),
            buffer: MemBuffer::new(req),
            symbolic,
        };
        Ok(SparseLblt {
            source: pattern.clone(),
            par,
            lower,
            scatter,
            mirror,
            lower_values: vec![0.0; nnz_lower],
            a_values: vec![0.0; pattern.nnz()],
            a_norms: [0.0; 2],
            factor,
            work: RefineWork::default(),
            probe: vec![0.0; n],
            lu: None,
            using_lu: false,
            valid: false,
            n_factorizations: 0,
            n_fallbacks: 0,
            gmres_iterations: 0,
            counter,
        })
    }

    /// How many factorizations fell back to sparse LU.
    #[cfg(test)]
    pub(crate) fn n_fallbacks(&self) -> usize {
        self.n_fallbacks
    }

    /// GMRES iterations spent in refinement over all solves.
    #[cfg(test)]
    pub(crate) fn gmres_iterations(&self) -> usize {
        self.gmres_iterations
    }

    /// Solves with `A` (or `Aᵀ`) through the symmetric factor (or the LU fallback) and
    /// refinement.
    fn refined(&mut self, rhs: &mut [f64], transpose: bool) -> Result<RefineReport, LinearError> {
        let SparseLblt { source, a_values, a_norms, factor, work, lu, using_lu, .. } = self;
        let mut precondition = |v: &mut [f64]| match (lu.as_mut(), *using_lu) {
            (Some(lu), true) if transpose => lu.solve_transpose_in_place(v),
            (Some(lu), true) => lu.solve_in_place(v),
            _ => factor.solve(v),
        };
        refine(
            LBLT,
            source,
            a_values,
            a_norms[transpose as usize],
            transpose,
            rhs,
            work,
            RefineOptions::default(),
            &mut precondition,
        )
    }

    /// Solves with the current factor for a fixed pseudo-random right-hand side and requires
    /// the refinement to reach its backward error. A random right-hand side is (generically)
    /// outside the range of a singular matrix, so this also catches singular matrices whose
    /// pivots are tiny rather than exactly zero.
    fn probe(&mut self) -> Result<(), LinearError> {
        let mut probe = std::mem::take(&mut self.probe);
        for (k, p) in probe.iter_mut().enumerate() {
            *p = 1.0 + 0.5 * (0.7 * k as f64).sin();
        }
        let result = self.refined(&mut probe, false);
        // ‖A‖‖x‖/‖b‖ bounds the condition number from below: at 1/(16ε) the matrix is
        // singular to working precision (a rounded zero pivot gives a huge but finite x).
        let x_norm = probe.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let kappa = self.a_norms[0] * x_norm / 1.5;
        self.probe = probe;
        result?;
        if kappa.is_nan() || kappa >= 1.0 / (16.0 * f64::EPSILON) {
            return Err(LinearError::Singular(format!(
                "{LBLT}: the matrix is numerically singular (condition number estimate {kappa:.2e})"
            )));
        }
        Ok(())
    }

    /// Factorizes the symmetric part of the values in `a_values` and probes the factor.
    fn factor_symmetric(&mut self) -> Result<(), LinearError> {
        self.lower_values.fill(0.0);
        for (&(at, w), &v) in self.scatter.iter().zip(&self.a_values) {
            self.lower_values[at] += w * v;
        }
        let (lower, lower_values, par) = (&self.lower, &self.lower_values, self.par);
        let Factor { symbolic, l_values, subdiag, perm_fwd, perm_inv, buffer } = &mut self.factor;
        guarded(LBLT, "the numeric factorization", || {
            let m = SparseColMatRef::new(lower.as_ref(), lower_values);
            symbolic.factorize_numeric_intranode_lblt(
                l_values,
                subdiag,
                perm_fwd,
                perm_inv,
                m,
                Side::Lower,
                par,
                MemStack::new(buffer),
                Default::default(),
            );
            Ok(())
        })?;
        self.probe()
    }
}

/// The lower-triangle pattern as a [`SparsityPattern`] (the orderings read `A + Aᵀ` from it).
fn lower_pattern_of(lower: faer::sparse::SymbolicSparseColMatRef<'_, usize>) -> SparsityPattern {
    let n = lower.ncols();
    SparsityPattern { nrows: n, ncols: n, col_starts: lower.col_ptr().to_vec(), row_indices: lower.row_idx().to_vec() }
}

fn norms(pattern: &SparsityPattern, values: &[f64]) -> [f64; 2] {
    let n = pattern.ncols;
    let mut rows = vec![0.0f64; n];
    let mut col_max = 0.0f64;
    for c in 0..n {
        let mut s = 0.0;
        for k in pattern.col_starts[c]..pattern.col_starts[c + 1] {
            rows[pattern.row_indices[k]] += values[k].abs();
            s += values[k].abs();
        }
        col_max = col_max.max(s);
    }
    [rows.iter().fold(0.0f64, |m, v| m.max(*v)), col_max]
}

impl Factorization for SparseLblt {
    fn factor(&mut self, values: &[f64]) -> Result<(), LinearError> {
        self.valid = false;
        check_values(LBLT, &self.source, values)?;
        self.n_factorizations += 1;
        self.counter.fetch_add(1, Ordering::Relaxed);
        self.a_values.copy_from_slice(values);
        self.a_norms = norms(&self.source, values);
        self.using_lu = false;
        if let Err(e) = self.factor_symmetric() {
            // For exactly symmetric values the symmetric factor is of `A` itself: when it fails
            // its probe, `A` is singular or too ill-conditioned to work with, and LU (with many
            // times the fill on 3-D patterns: gigabytes at 2.5e4 unknowns) would not rescue it.
            let symmetric =
                self.mirror.as_ref().is_some_and(|m| m.iter().enumerate().all(|(k, &t)| values[k] == values[t]));
            if symmetric {
                return Err(match e {
                    LinearError::NonFinite(why) => {
                        LinearError::Singular(format!("{LBLT}: the matrix is numerically singular{why}"))
                    }
                    other => other,
                });
            }
            // The symmetric factor cannot serve this matrix: LU of A itself (its own counter,
            // so this stays one factorization for the caller's count), checked the same way.
            self.n_fallbacks += 1;
            if self.lu.is_none() {
                self.lu = Some(SparseLu::new(&self.source, Arc::new(AtomicUsize::new(0)))?);
            }
            self.lu.as_mut().expect("created above").factor(values)?;
            self.using_lu = true;
            self.probe()?;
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

    fn factor_nnz(&self) -> Option<usize> {
        match (&self.lu, self.using_lu) {
            (Some(lu), true) => lu.factor_nnz(),
            _ => Some(self.factor.l_values.len()),
        }
    }

    fn inertia(&self) -> Option<Inertia> {
        (self.valid && !self.using_lu).then(|| self.factor.inertia())
    }
}

impl SparseLblt {
    fn solve_impl(&mut self, rhs: &mut [f64], transpose: bool) -> Result<(), LinearError> {
        check_rhs(LBLT, self.source.ncols, rhs)?;
        if !self.valid {
            return Err(not_factorized());
        }
        let report = self.refined(rhs, transpose)?;
        self.gmres_iterations += report.iterations;
        check_solution(LBLT, rhs)
    }
}

#[cfg(test)]
// Dense reference matrices are indexed as in the formulas.
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    /// Dense solve by Gaussian elimination with partial pivoting (the reference).
    fn dense_solve(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut m: Vec<Vec<f64>> = a.to_vec();
        let mut x = b.to_vec();
        for k in 0..n {
            let p = (k..n).max_by(|&i, &j| m[i][k].abs().total_cmp(&m[j][k].abs())).unwrap();
            m.swap(k, p);
            x.swap(k, p);
            for i in k + 1..n {
                let f = m[i][k] / m[k][k];
                for j in k..n {
                    m[i][j] -= f * m[k][j];
                }
                x[i] -= f * x[k];
            }
        }
        for k in (0..n).rev() {
            let s: f64 = (k + 1..n).map(|j| m[k][j] * x[j]).sum();
            x[k] = (x[k] - s) / m[k][k];
        }
        x
    }

    /// The CSC pattern and values of the stored entries of a dense matrix (zeros dropped, the
    /// diagonal always kept).
    fn csc(a: &[Vec<f64>]) -> (SparsityPattern, Vec<f64>) {
        let n = a.len();
        let entries: Vec<(usize, usize)> =
            (0..n).flat_map(|c| (0..n).map(move |r| (r, c))).filter(|&(r, c)| r == c || a[r][c] != 0.0).collect();
        let pattern = SparsityPattern::from_entries(n, n, &entries);
        let mut values = Vec::new();
        for c in 0..n {
            for &r in &pattern.row_indices[pattern.col_starts[c]..pattern.col_starts[c + 1]] {
                values.push(a[r][c]);
            }
        }
        (pattern, values)
    }

    /// A 2-D five-point Laplacian on an `m × m` grid, shifted by `shift` (indefinite when the
    /// shift exceeds the smallest eigenvalue), plus `skew` times an antisymmetric coupling of
    /// horizontal neighbours (a nonsymmetric perturbation like a follower-load stiffness).
    fn grid(m: usize, shift: f64, skew: f64) -> Vec<Vec<f64>> {
        let n = m * m;
        let mut a = vec![vec![0.0; n]; n];
        for i in 0..m {
            for j in 0..m {
                let k = i * m + j;
                a[k][k] = 4.0 - shift + 0.01 * (k % 7) as f64;
                if j + 1 < m {
                    a[k][k + 1] = -1.0 + skew;
                    a[k + 1][k] = -1.0 - skew;
                }
                if i + 1 < m {
                    a[k][k + m] = -1.0;
                    a[k + m][k] = -1.0;
                }
            }
        }
        a
    }

    fn transpose(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let n = a.len();
        (0..n).map(|i| (0..n).map(|j| a[j][i]).collect()).collect()
    }

    fn check_against_dense(a: &[Vec<f64>]) -> SparseLblt {
        let n = a.len();
        let (pattern, values) = csc(a);
        let mut f = SparseLblt::new(&pattern, Arc::new(AtomicUsize::new(0))).unwrap();
        f.factor(&values).unwrap();
        let b: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64 - 5.0) / 3.0).collect();
        for transposed in [false, true] {
            let reference = if transposed { dense_solve(&transpose(a), &b) } else { dense_solve(a, &b) };
            let mut x = b.clone();
            if transposed {
                f.solve_transpose_in_place(&mut x).unwrap();
            } else {
                f.solve_in_place(&mut x).unwrap();
            }
            let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = x.iter().zip(&reference).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
            assert!(err <= 1e-11 * scale, "transposed {transposed}: error {err:.3e} against |x| {scale:.3e}");
        }
        f
    }

    #[test]
    fn symmetric_positive_definite_matches_dense_without_refinement_or_fallback() {
        let f = check_against_dense(&grid(12, 0.0, 0.0));
        assert_eq!(f.n_fallbacks(), 0);
        assert_eq!(f.gmres_iterations(), 0, "a symmetric matrix needs no refinement here");
        assert!(f.factor_nnz().unwrap() >= 144);
    }

    #[test]
    fn symmetric_indefinite_matches_dense() {
        // Shifted into the interior of the spectrum: many negative pivots.
        let f = check_against_dense(&grid(12, 3.1, 0.0));
        assert_eq!(f.n_fallbacks(), 0);
    }

    #[test]
    fn nonsymmetric_forward_and_transposed_solves_match_dense() {
        let f = check_against_dense(&grid(12, 0.5, 0.05));
        assert_eq!(f.n_fallbacks(), 0);
        assert!(f.gmres_iterations() > 0, "the symmetric part is only a preconditioner here");
    }

    #[test]
    fn a_matrix_whose_symmetric_part_is_singular_falls_back_to_lu() {
        // Skew-symmetric 2×2 blocks: nonsingular, but the symmetric part is zero.
        let n = 10;
        let mut a = vec![vec![0.0; n]; n];
        for b in 0..n / 2 {
            a[2 * b][2 * b + 1] = 1.0 + 0.1 * b as f64;
            a[2 * b + 1][2 * b] = -(1.0 + 0.1 * b as f64);
        }
        let f = check_against_dense(&a);
        assert_eq!(f.n_fallbacks(), 1);
    }

    #[test]
    fn saddle_point_with_zero_diagonal_block_is_solved() {
        // [[K, Bᵀ], [B, 0]]: indefinite, zero diagonal entries.
        let (nk, nb) = (8, 3);
        let n = nk + nb;
        let mut a = vec![vec![0.0; n]; n];
        for i in 0..nk {
            a[i][i] = 2.0 + i as f64 * 0.1;
            if i + 1 < nk {
                a[i][i + 1] = -0.5;
                a[i + 1][i] = -0.5;
            }
        }
        for j in 0..nb {
            for i in 0..nk {
                let v = if i % nb == j { 1.0 } else { 0.0 };
                a[nk + j][i] = v;
                a[i][nk + j] = v;
            }
        }
        let f = check_against_dense(&a);
        // Sylvester: K positive definite and B of full rank give nk positive and nb negative
        // eigenvalues; the zero diagonal forces 2×2 pivots.
        assert_eq!(f.inertia(), Some(Inertia { negative: nb, zero: 0, positive: nk }));
    }

    /// Eigenvalue counts of the symmetric part of `a` (the reference for the inertia).
    fn eigen_inertia(a: &[Vec<f64>]) -> Inertia {
        let n = a.len();
        let m = nalgebra::DMatrix::from_fn(n, n, |i, j| 0.5 * (a[i][j] + a[j][i]));
        let eig = nalgebra::SymmetricEigen::new(m).eigenvalues;
        Inertia {
            negative: eig.iter().filter(|&&v| v < 0.0).count(),
            zero: eig.iter().filter(|&&v| v == 0.0).count(),
            positive: eig.iter().filter(|&&v| v > 0.0).count(),
        }
    }

    #[test]
    fn the_inertia_read_off_the_factor_counts_the_eigenvalues_of_the_symmetric_part() {
        // Shifts from definite to deep inside the spectrum, with and without a skew part.
        for (shift, skew) in [(0.0, 0.0), (0.3, 0.0), (1.7, 0.0), (3.1, 0.0), (5.0, 0.0), (1.2, 0.05)] {
            let a = grid(9, shift, skew);
            let f = check_against_dense(&a);
            let expected = eigen_inertia(&a);
            assert_eq!(f.inertia(), Some(expected), "shift {shift}, skew {skew}");
            if shift > 0.2 {
                assert!(expected.negative > 0, "the case tests negative pivots");
            }
        }
    }

    #[test]
    fn a_factorization_on_two_threads_solves_the_same_systems() {
        let a = grid(16, 3.1, 0.02);
        let (pattern, values) = csc(&a);
        let one = check_against_dense(&a);
        let mut two = SparseLblt::with_threads(&pattern, Arc::new(AtomicUsize::new(0)), 2).unwrap();
        two.factor(&values).unwrap();
        let b: Vec<f64> = (0..a.len()).map(|i| ((i * 37 % 11) as f64 - 5.0) / 3.0).collect();
        let reference = dense_solve(&a, &b);
        let mut x = b.clone();
        two.solve_in_place(&mut x).unwrap();
        let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = x.iter().zip(&reference).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(err <= 1e-11 * scale, "error {err:.3e} against |x| {scale:.3e}");
        assert_eq!(two.inertia(), one.inertia());
    }

    #[test]
    fn no_inertia_before_a_factorization_or_from_the_lu_fallback() {
        let (pattern, _) = csc(&grid(4, 0.0, 0.0));
        let f = SparseLblt::new(&pattern, Arc::new(AtomicUsize::new(0))).unwrap();
        assert_eq!(f.inertia(), None);
        let n = 4;
        let mut a = vec![vec![0.0; n]; n];
        for b in 0..n / 2 {
            a[2 * b][2 * b + 1] = 1.0;
            a[2 * b + 1][2 * b] = -1.0;
        }
        let f = check_against_dense(&a);
        assert_eq!(f.n_fallbacks(), 1);
        assert_eq!(f.inertia(), None, "LU does not factor the symmetric part");
    }

    #[test]
    fn a_singular_matrix_is_a_typed_error() {
        // [[1, 1], [1, 1]]: structurally fine, numerically singular.
        let a = vec![vec![1.0, 1.0], vec![1.0, 1.0]];
        let (pattern, values) = csc(&a);
        let mut f = SparseLblt::new(&pattern, Arc::new(AtomicUsize::new(0))).unwrap();
        let err = f.factor(&values).unwrap_err();
        assert!(matches!(err, LinearError::Singular(_)), "{err:?}");
        let mut x = vec![1.0, 2.0];
        assert!(matches!(f.solve_in_place(&mut x), Err(LinearError::Singular(_))));
        // A larger singular one: the Laplacian with its smallest eigenvalue shifted to zero
        // would be exact only in exact arithmetic, so use a duplicated row/column instead.
        let mut a = grid(6, 0.0, 0.0);
        let n = a.len();
        for j in 0..n {
            a[n - 1][j] = a[0][j];
        }
        for i in 0..n {
            a[i][n - 1] = a[i][0];
        }
        a[n - 1][n - 1] = a[0][0];
        a[0][n - 1] = a[0][0];
        a[n - 1][0] = a[0][0];
        let (pattern, values) = csc(&a);
        let mut f = SparseLblt::new(&pattern, Arc::new(AtomicUsize::new(0))).unwrap();
        assert!(matches!(f.factor(&values), Err(LinearError::Singular(_))));
        // Exactly symmetric: the symmetric factor is of A itself, so no LU is tried.
        assert_eq!(f.n_fallbacks(), 0);
    }

    #[test]
    fn non_finite_values_and_wrong_lengths_are_rejected() {
        let (pattern, mut values) = csc(&grid(3, 0.0, 0.0));
        let mut f = SparseLblt::new(&pattern, Arc::new(AtomicUsize::new(0))).unwrap();
        values[2] = f64::NAN;
        assert!(f.factor(&values).is_err());
        values[2] = -1.0;
        f.factor(&values).unwrap();
        let mut short = vec![1.0; 4];
        assert!(matches!(f.solve_in_place(&mut short), Err(LinearError::Dimension(_))));
    }
}
