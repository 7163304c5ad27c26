//! Constant sparse basis matrices: for fixed parametric points, the rows of weights such that
//! the physical points are `X = B·P` (one sparse product per evaluation), and their products.

use super::bspline::BSplineVolume;
use super::error::GeometryError;

/// A constant sparse matrix in compressed rows: row `r` holds the columns
/// `cols[row_starts[r]..row_starts[r + 1]]` (sorted) with the matching `values`.
///
/// As a basis matrix it has one row per parametric point and one column per control point;
/// [`apply`](Self::apply) maps control points `(n_ctrl, 3)` to points `(n_points, 3)`.
#[derive(Clone, Debug, PartialEq)]
pub struct BasisMatrix {
    n_rows: usize,
    n_cols: usize,
    row_starts: Vec<usize>,
    cols: Vec<usize>,
    values: Vec<f64>,
}

impl BasisMatrix {
    /// A matrix from its rows, each a list of `(column, value)` pairs (duplicates summed,
    /// exact zeros dropped).
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when a column is out of range or a value not finite.
    pub fn from_rows(n_cols: usize, rows: Vec<Vec<(usize, f64)>>) -> Result<Self, GeometryError> {
        let mut row_starts = Vec::with_capacity(rows.len() + 1);
        row_starts.push(0);
        let mut cols = Vec::new();
        let mut values = Vec::new();
        for (r, mut row) in rows.into_iter().enumerate() {
            row.sort_by_key(|&(c, _)| c);
            let start = cols.len();
            for (c, v) in row {
                if c >= n_cols || !v.is_finite() {
                    return Err(GeometryError::InvalidInput(format!(
                        "basis matrix row {r}: entry ({c}, {v}) is out of range or not finite (columns: {n_cols})"
                    )));
                }
                if cols.len() > start && cols[cols.len() - 1] == c {
                    *values.last_mut().expect("an entry was pushed") += v;
                } else {
                    cols.push(c);
                    values.push(v);
                }
            }
            // Drop exact zeros (they carry no structure worth keeping).
            let mut keep = start;
            for p in start..cols.len() {
                if values[p] != 0.0 {
                    cols[keep] = cols[p];
                    values[keep] = values[p];
                    keep += 1;
                }
            }
            cols.truncate(keep);
            values.truncate(keep);
            row_starts.push(cols.len());
        }
        Ok(BasisMatrix { n_rows: row_starts.len() - 1, n_cols, row_starts, cols, values })
    }

    /// Number of rows (points).
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }

    /// Number of columns (control points).
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.values.len()
    }

    /// Row `r` as `(columns, values)`.
    pub fn row(&self, r: usize) -> (&[usize], &[f64]) {
        let range = self.row_starts[r]..self.row_starts[r + 1];
        (&self.cols[range.clone()], &self.values[range])
    }

    /// All entries as `(row, column, value)` triplets, row by row.
    pub fn triplets(&self) -> Vec<(usize, usize, f64)> {
        let mut t = Vec::with_capacity(self.nnz());
        for r in 0..self.n_rows {
            let (c, v) = self.row(r);
            t.extend(c.iter().zip(v).map(|(&c, &v)| (r, c, v)));
        }
        t
    }

    /// Triplets of `B ⊗ I₃`, acting on flattened `(n, 3)` arrays: entry `(3r + d, 3c + d)`.
    pub fn triplets_kron3(&self) -> Vec<(usize, usize, f64)> {
        let mut t = Vec::with_capacity(3 * self.nnz());
        for (r, c, v) in self.triplets() {
            for d in 0..3 {
                t.push((3 * r + d, 3 * c + d, v));
            }
        }
        t
    }

    /// `B·P` for points `P` with one row per column of `B`.
    ///
    /// # Panics
    /// If `ctrl.len()` differs from the number of columns (a caller bug).
    #[track_caller]
    pub fn apply(&self, ctrl: &[[f64; 3]]) -> Vec<[f64; 3]> {
        assert_eq!(ctrl.len(), self.n_cols, "basis matrix has {} columns, got {} points", self.n_cols, ctrl.len());
        (0..self.n_rows)
            .map(|r| {
                let (c, v) = self.row(r);
                let mut x = [0.0; 3];
                for (&c, &v) in c.iter().zip(v) {
                    for d in 0..3 {
                        x[d] += v * ctrl[c][d];
                    }
                }
                x
            })
            .collect()
    }

    /// `Bᵀ·y` for `y` with one row per row of `B`.
    ///
    /// # Panics
    /// If `y.len()` differs from the number of rows (a caller bug).
    #[track_caller]
    pub fn apply_transpose(&self, y: &[[f64; 3]]) -> Vec<[f64; 3]> {
        assert_eq!(y.len(), self.n_rows, "basis matrix has {} rows, got {} points", self.n_rows, y.len());
        let mut out = vec![[0.0; 3]; self.n_cols];
        for (r, yr) in y.iter().enumerate() {
            let (c, v) = self.row(r);
            for (&c, &v) in c.iter().zip(v) {
                for d in 0..3 {
                    out[c][d] += v * yr[d];
                }
            }
        }
        out
    }

    /// The product `self · other` (for example mesh basis × FFD embedding).
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when the inner dimensions differ.
    pub fn compose(&self, other: &BasisMatrix) -> Result<BasisMatrix, GeometryError> {
        if self.n_cols != other.n_rows {
            return Err(GeometryError::InvalidInput(format!(
                "basis product: inner dimensions differ ({} columns vs {} rows)",
                self.n_cols, other.n_rows
            )));
        }
        let rows = (0..self.n_rows)
            .map(|r| {
                let (c, v) = self.row(r);
                let mut row = Vec::new();
                for (&k, &a) in c.iter().zip(v) {
                    let (c2, v2) = other.row(k);
                    row.extend(c2.iter().zip(v2).map(|(&j, &b)| (j, a * b)));
                }
                row
            })
            .collect();
        BasisMatrix::from_rows(other.n_cols, rows)
    }

    /// Rows `rows` of this matrix, in that order.
    ///
    /// # Panics
    /// If a row index is out of range (a caller bug).
    #[track_caller]
    pub fn select_rows(&self, rows: &[usize]) -> BasisMatrix {
        let picked = rows
            .iter()
            .map(|&r| {
                let (c, v) = self.row(r);
                c.iter().copied().zip(v.iter().copied()).collect()
            })
            .collect();
        BasisMatrix::from_rows(self.n_cols, picked).expect("rows of a valid matrix are valid")
    }
}

/// The basis matrix of `volume` at the parametric points `params` (each clamped to [0, 1]³).
///
/// # Errors
/// [`GeometryError::InvalidInput`] when a parameter is not finite.
pub fn basis_matrix(volume: &BSplineVolume, params: &[[f64; 3]]) -> Result<BasisMatrix, GeometryError> {
    basis_matrix_derivative(volume, params, [0, 0, 0])
}

/// The matrix of the partial derivative of orders `deriv = [du, dv, dw]` at `params`, so that
/// `∂^{|d|}x/∂u^du∂v^dv∂w^dw = B_d·P`.
///
/// # Errors
/// [`GeometryError::InvalidInput`] when a parameter is not finite.
pub fn basis_matrix_derivative(
    volume: &BSplineVolume,
    params: &[[f64; 3]],
    deriv: [usize; 3],
) -> Result<BasisMatrix, GeometryError> {
    if let Some(k) = params.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(GeometryError::InvalidInput(format!("parametric point {k} is not finite: {:?}", params[k])));
    }
    let rows = params.iter().map(|&p| volume.basis_row(p, deriv)).collect();
    BasisMatrix::from_rows(volume.n_ctrl(), rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::bspline::KnotVector;

    fn sample_volume() -> BSplineVolume {
        let knots = [
            KnotVector::open_uniform(2, 5).unwrap(),
            KnotVector::open_uniform(2, 4).unwrap(),
            KnotVector::open_uniform(1, 3).unwrap(),
        ];
        let n: usize = knots.iter().map(KnotVector::n_ctrl).product();
        let ctrl = (0..n).map(|k| [k as f64 * 0.1, (k as f64).sin(), (k % 7) as f64]).collect();
        BSplineVolume::new(knots, ctrl).unwrap()
    }

    #[test]
    fn basis_matrix_times_control_points_is_evaluation() {
        let vol = sample_volume();
        let params = vec![[0.0, 0.0, 0.0], [0.3, 0.6, 0.2], [1.0, 1.0, 1.0], [0.77, 0.01, 0.5]];
        let b = basis_matrix(&vol, &params).unwrap();
        assert_eq!(b.n_rows(), 4);
        let x = b.apply(vol.control_points());
        for (p, xb) in params.iter().zip(&x) {
            let e = vol.evaluate(*p);
            for d in 0..3 {
                assert!((e[d] - xb[d]).abs() < 1e-13);
            }
        }
        // Each row sums to one (partition of unity) and has at most 3·3·2 entries.
        for r in 0..b.n_rows() {
            let (c, v) = b.row(r);
            assert!(c.len() <= 18);
            assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        }
        let bd = basis_matrix_derivative(&vol, &params, [0, 1, 0]).unwrap();
        let dx = bd.apply(vol.control_points());
        for (p, d) in params.iter().zip(&dx) {
            let (_, e) = vol.evaluate_with_derivatives(*p);
            for c in 0..3 {
                assert!((e[1][c] - d[c]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn compose_transpose_and_kron() {
        let vol = sample_volume();
        let b = basis_matrix(&vol, &[[0.2, 0.4, 0.6], [0.9, 0.1, 0.3]]).unwrap();
        // A second matrix mapping 3 "coarse" points to the control points.
        let rows = (0..vol.n_ctrl()).map(|k| vec![(k % 3, 0.5), ((k + 1) % 3, 0.5)]).collect();
        let e = BasisMatrix::from_rows(3, rows).unwrap();
        let q = [[1.0, 2.0, 3.0], [-1.0, 0.5, 0.0], [0.3, 0.3, 0.9]];
        let direct = b.apply(&e.apply(&q));
        let composed = b.compose(&e).unwrap().apply(&q);
        for (a, c) in direct.iter().zip(&composed) {
            for d in 0..3 {
                assert!((a[d] - c[d]).abs() < 1e-14);
            }
        }
        // ⟨B x, y⟩ = ⟨x, Bᵀ y⟩.
        let y = [[0.3, -0.2, 1.0], [2.0, 0.1, -0.7]];
        let bx = b.apply(vol.control_points());
        let bty = b.apply_transpose(&y);
        let lhs: f64 = bx.iter().zip(&y).map(|(a, c)| a[0] * c[0] + a[1] * c[1] + a[2] * c[2]).sum();
        let rhs: f64 =
            vol.control_points().iter().zip(&bty).map(|(a, c)| a[0] * c[0] + a[1] * c[1] + a[2] * c[2]).sum();
        assert!((lhs - rhs).abs() < 1e-12);
        assert_eq!(b.triplets_kron3().len(), 3 * b.nnz());
        assert!(b.compose(&b).is_err());
        assert!(basis_matrix(&vol, &[[f64::NAN, 0.0, 0.0]]).is_err());
        assert!(BasisMatrix::from_rows(2, vec![vec![(2, 1.0)]]).is_err());
    }
}
