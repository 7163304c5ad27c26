//! Constant sparse matrices (compressed rows, with the transpose kept for the reverse rule)
//! times variables: `y = S·x` for `x` of shape (n,) or (n, k).

use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity,
};
use std::sync::Arc;

/// Compressed sparse rows: row `i` holds `cols[row_starts[i]..row_starts[i + 1]]` (sorted) and
/// the matching `values`.
#[derive(Clone, Debug, PartialEq)]
struct Csr {
    nrows: usize,
    ncols: usize,
    row_starts: Vec<usize>,
    cols: Vec<usize>,
    values: Vec<f64>,
}

impl Csr {
    /// From triplets already checked to be in range; duplicates are summed.
    fn from_sorted(nrows: usize, ncols: usize, mut t: Vec<(usize, usize, f64)>) -> Csr {
        t.sort_by_key(|e| (e.0, e.1));
        let mut row_starts = vec![0; nrows + 1];
        let mut cols: Vec<usize> = Vec::with_capacity(t.len());
        let mut values: Vec<f64> = Vec::with_capacity(t.len());
        let mut last: Option<(usize, usize)> = None;
        for (i, j, v) in t {
            if last == Some((i, j)) {
                *values.last_mut().expect("a previous entry exists") += v;
                continue;
            }
            last = Some((i, j));
            row_starts[i + 1] += 1;
            cols.push(j);
            values.push(v);
        }
        for i in 0..nrows {
            row_starts[i + 1] += row_starts[i];
        }
        Csr { nrows, ncols, row_starts, cols, values }
    }

    fn transpose(&self) -> Csr {
        let mut t = Vec::with_capacity(self.values.len());
        for i in 0..self.nrows {
            for p in self.row_starts[i]..self.row_starts[i + 1] {
                t.push((self.cols[p], i, self.values[p]));
            }
        }
        Csr::from_sorted(self.ncols, self.nrows, t)
    }

    /// `y = S·x` with `x` of shape (ncols, k) and `y` (nrows, k), row-major.
    fn apply(&self, x: &[f64], k: usize, y: &mut [f64]) {
        if k == 1 {
            for (i, o) in y.iter_mut().enumerate() {
                let r = self.row_starts[i]..self.row_starts[i + 1];
                *o = self.cols[r.clone()].iter().zip(&self.values[r]).map(|(&j, &v)| v * x[j]).sum();
            }
            return;
        }
        y.fill(0.0);
        for (i, yrow) in y.chunks_exact_mut(k).enumerate() {
            for p in self.row_starts[i]..self.row_starts[i + 1] {
                let (j, v) = (self.cols[p], self.values[p]);
                for (o, &xv) in yrow.iter_mut().zip(&x[j * k..(j + 1) * k]) {
                    *o += v * xv;
                }
            }
        }
    }
}

/// A constant sparse matrix, stored as compressed rows together with its transpose (so the
/// reverse rule is another product). Cloning is cheap: both parts are shared.
#[derive(Clone, Debug, PartialEq)]
pub struct SparseMatrix {
    s: Arc<Csr>,
    st: Arc<Csr>,
}

impl SparseMatrix {
    /// A `nrows × ncols` matrix from `(row, col, value)` triplets; duplicates are summed and
    /// explicit zeros are kept as structural entries.
    ///
    /// # Errors
    /// [`GraphError::Invalid`] naming the triplet when an index is out of range or a value is
    /// not finite.
    pub fn from_triplets(nrows: usize, ncols: usize, triplets: &[(usize, usize, f64)]) -> Result<Self, GraphError> {
        for (k, &(i, j, v)) in triplets.iter().enumerate() {
            if i >= nrows || j >= ncols || !v.is_finite() {
                return Err(GraphError::Invalid(format!(
                    "sparse matrix ({nrows}, {ncols}): triplet {k} is ({i}, {j}, {v}); expected row < {nrows}, \
                     column < {ncols} and a finite value"
                )));
            }
        }
        let s = Csr::from_sorted(nrows, ncols, triplets.to_vec());
        let st = s.transpose();
        Ok(SparseMatrix { s: Arc::new(s), st: Arc::new(st) })
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.s.nrows
    }

    /// Number of columns.
    pub fn ncols(&self) -> usize {
        self.s.ncols
    }

    /// Number of stored entries (after summing duplicates).
    pub fn nnz(&self) -> usize {
        self.s.values.len()
    }

    /// The transpose (shares storage; no copy).
    pub fn transpose(&self) -> SparseMatrix {
        SparseMatrix { s: self.st.clone(), st: self.s.clone() }
    }

    /// Column indices (sorted) and values of row `i`.
    ///
    /// # Panics
    /// If `i >= nrows()`.
    #[track_caller]
    pub fn row(&self, i: usize) -> (&[usize], &[f64]) {
        let r = self.s.row_starts[i]..self.s.row_starts[i + 1];
        (&self.s.cols[r.clone()], &self.s.values[r])
    }

    /// The dense matrix, row-major (for tests and small matrices).
    pub fn to_dense(&self) -> Vec<f64> {
        let mut d = vec![0.0; self.nrows() * self.ncols()];
        for i in 0..self.nrows() {
            let (cols, values) = self.row(i);
            for (&j, &v) in cols.iter().zip(values) {
                d[i * self.ncols() + j] = v;
            }
        }
        d
    }
}

/// Product of a constant sparse matrix and a variable: `y = S·x` for `x` of shape (n,) or
/// (n, k), `S` of shape (m, n); `y` has shape (m,) or (m, k).
///
/// # Rules
/// - evaluate: `y = S·x`
/// - jvp: `y_dot = S·x_dot`
/// - vjp: `x_bar = Sᵀ·y_bar` (a `sparse_mat_vec` with the stored transpose), so every higher
///   derivative is again a sparse product
/// - dependence and local Jacobian: the pattern and values of `S` (repeated per column of `x`)
#[derive(Clone, Debug, PartialEq)]
pub struct SparseMatVec {
    /// The matrix `S`.
    pub matrix: SparseMatrix,
}

impl Op for SparseMatVec {
    fn name(&self) -> &'static str {
        "sparse_mat_vec"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        let (m, n) = (self.matrix.nrows(), self.matrix.ncols());
        if x.rank() == 0 || x.rank() > 2 || x[0] != n {
            return Err(ShapeError::new(format!(
                "S is ({m}, {n}) but x is {x}: expected x of shape ({n},) or ({n}, k)"
            )));
        }
        let mut out = x.dims().to_vec();
        out[0] = m;
        Ok(vec![Shape::from(out)])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let k = if x[0].shape.len() == 2 { x[0].shape[1] } else { 1 };
        self.matrix.s.apply(x[0].data, k, y[0].data);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| g.apply1(self.clone(), &[t])).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        if !wanted[0] {
            return Ok(vec![None]);
        }
        let t = SparseMatVec { matrix: self.matrix.transpose() };
        Ok(vec![y_bar[0].map(|yb| g.apply1(t, &[yb])).transpose()?])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        let s = &self.matrix.s;
        let k = if inputs[0].rank() == 2 { inputs[0][1] } else { 1 };
        let mut row_starts = Vec::with_capacity(s.nrows * k + 1);
        let mut cols = Vec::with_capacity(s.values.len() * k);
        row_starts.push(0);
        for i in 0..s.nrows {
            for c in 0..k {
                cols.extend(s.cols[s.row_starts[i]..s.row_starts[i + 1]].iter().map(|&j| j * k + c));
                row_starts.push(cols.len());
            }
        }
        Dependence::Pattern { row_starts, cols }
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        let s = &self.matrix.s;
        let k = if x[0].shape.len() == 2 { x[0].shape[1] } else { 1 };
        let mut at = 0;
        for i in 0..s.nrows {
            let row = &s.values[s.row_starts[i]..s.row_starts[i + 1]];
            for _ in 0..k {
                values[at..at + row.len()].copy_from_slice(row);
                at += row.len();
            }
        }
        Some(Ok(()))
    }
    fn describe(&self) -> String {
        format!("({}, {}), {} entries", self.matrix.nrows(), self.matrix.ncols(), self.matrix.nnz())
    }
}

/// Adds `y = S·x` for a constant sparse `S` (m, n) and `x` of shape (n,) or (n, k).
///
/// # Errors
/// [`GraphError::Shape`] when `x` does not have `n` rows.
#[track_caller]
pub fn sparse_mat_vec(g: &mut Graph, s: &SparseMatrix, x: VarId) -> Result<VarId, GraphError> {
    g.apply1(SparseMatVec { matrix: s.clone() }, &[x])
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::testing::{Tol, check_op, random_values};
    use anguilla_graph::{Array, Program};

    fn example() -> SparseMatrix {
        let t = [(0, 0, 2.0), (0, 3, -1.0), (1, 1, 4.0), (2, 0, 1.0), (2, 2, 0.5), (2, 0, 1.5), (3, 3, 0.0)];
        SparseMatrix::from_triplets(4, 5, &t).unwrap()
    }

    #[test]
    fn triplets_sum_duplicates_and_products_match_dense() {
        let s = example();
        assert_eq!(s.nnz(), 6);
        assert_eq!(s.row(2), (&[0, 2][..], &[2.5, 0.5][..]));
        let d = s.to_dense();
        let st = s.transpose().to_dense();
        for i in 0..4 {
            for j in 0..5 {
                assert_eq!(d[i * 5 + j], st[j * 4 + i]);
            }
        }
        let mut g = Graph::new();
        let xv: Vec<f64> = (0..10).map(|v| v as f64 - 3.0).collect();
        let x = g.input_with("x", Array::new([5, 2], xv.clone()));
        let y = sparse_mat_vec(&mut g, &s, x).unwrap();
        let mut p = Program::compile(&g, &[y]).unwrap();
        p.run().unwrap();
        let got = p.get(y).unwrap();
        for i in 0..4 {
            for c in 0..2 {
                let want: f64 = (0..5).map(|j| d[i * 5 + j] * xv[j * 2 + c]).sum();
                assert_eq!(got[i * 2 + c], want);
            }
        }
    }

    #[test]
    fn sparse_mat_vec_passes_check_op() {
        let s = example();
        check_op(SparseMatVec { matrix: s.clone() }, &[Array::vector(random_values(5, 1))], Tol::default()).unwrap();
        check_op(SparseMatVec { matrix: s.clone() }, &[Array::new([5, 3], random_values(15, 2))], Tol::default())
            .unwrap();
        check_op(SparseMatVec { matrix: s.transpose() }, &[Array::new([4, 2], random_values(8, 3))], Tol::default())
            .unwrap();
    }

    #[test]
    fn pattern_and_local_jacobian_are_the_matrix() {
        let s = example();
        let op = SparseMatVec { matrix: s.clone() };
        let shape = [Shape::from([5, 2])];
        let Dependence::Pattern { row_starts, cols } = op.dependence(0, 0, &shape) else {
            panic!("expected a pattern")
        };
        let mut values = vec![0.0; cols.len()];
        let x = Array::zeros([5, 2]);
        let y = Array::zeros([4, 2]);
        op.local_jacobian(0, 0, &[x.view()], &[y.view()], &mut values).unwrap().unwrap();
        let d = s.to_dense();
        for r in 0..8 {
            let (i, c) = (r / 2, r % 2);
            for p in row_starts[r]..row_starts[r + 1] {
                assert_eq!(cols[p] % 2, c);
                assert_eq!(values[p], d[i * 5 + cols[p] / 2]);
            }
        }
        assert_eq!(row_starts[8], 2 * s.nnz());
    }

    #[test]
    fn bad_triplets_and_shapes_are_errors() {
        let e = SparseMatrix::from_triplets(2, 2, &[(0, 0, 1.0), (2, 1, 1.0)]).unwrap_err().to_string();
        assert!(e.contains("sparse matrix (2, 2): triplet 1 is (2, 1, 1)"), "{e}");
        let e = SparseMatrix::from_triplets(2, 2, &[(0, 0, f64::NAN)]).unwrap_err().to_string();
        assert!(e.contains("finite"), "{e}");
        let mut g = Graph::new();
        let x = g.input("x", [4]);
        let e = sparse_mat_vec(&mut g, &example(), x).unwrap_err().to_string();
        assert!(
            e.contains("sparse_mat_vec") && e.contains("S is (4, 5) but x is (4,): expected x of shape (5,)"),
            "{e}"
        );
    }
}
