//! The sectional parametrization of FFD control points (reference study §2.4): sections along
//! a principal axis, each stretched along the other axes about its own midpoint or translated,
//! and the paper's low-level width variables δ₁..δ₄ (mirrored over the height rows, applied ±
//! to the two outer width sections; the inner sections bracketing the septum never move).
//!
//! Every map is linear in its variables and stored as a constant sparse matrix acting on the
//! flattened FFD control points (`3·n + axis` is coordinate `axis` of point `n`), so that
//! `vec(Q) = vec(Q₀) + A_p·p + A_δ·δ`.

use super::bspline::BSplineVolume;
use super::error::GeometryError;

/// A constant sparse linear map from `n_cols` variables to `n_rows` displacement components.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearMap {
    /// Number of outputs (three per control point).
    pub n_rows: usize,
    /// Number of variables.
    pub n_cols: usize,
    /// Nonzero entries `(row, column, value)`.
    pub triplets: Vec<(usize, usize, f64)>,
}

impl LinearMap {
    /// `A·x`.
    ///
    /// # Panics
    /// If `x` has the wrong length (a caller bug).
    #[track_caller]
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        assert_eq!(x.len(), self.n_cols, "linear map has {} columns, got {} values", self.n_cols, x.len());
        let mut y = vec![0.0; self.n_rows];
        for &(r, c, v) in &self.triplets {
            y[r] += v * x[c];
        }
        y
    }

    /// The columns side by side: `[self, other]`.
    ///
    /// # Panics
    /// If the row counts differ (a caller bug).
    #[track_caller]
    pub fn hstack(&self, other: &LinearMap) -> LinearMap {
        assert_eq!(self.n_rows, other.n_rows, "hstack of maps with different row counts");
        let mut triplets = self.triplets.clone();
        triplets.extend(other.triplets.iter().map(|&(r, c, v)| (r, c + self.n_cols, v)));
        LinearMap { n_rows: self.n_rows, n_cols: self.n_cols + other.n_cols, triplets }
    }
}

/// Sections of an FFD control net along a principal axis (the paper: width, 4 sections).
#[derive(Clone, Debug, PartialEq)]
pub struct SectionalParametrization {
    counts: [usize; 3],
    principal: usize,
    baseline: Vec<[f64; 3]>,
}

impl SectionalParametrization {
    /// Sections of `ffd`'s control net along `principal_axis` (0 = u, 1 = v, 2 = w): section
    /// `s` holds the control points with index `s` along that axis.
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when the axis is not 0, 1 or 2.
    pub fn new(ffd: &BSplineVolume, principal_axis: usize) -> Result<Self, GeometryError> {
        if principal_axis > 2 {
            return Err(GeometryError::InvalidInput(format!("sections: axis {principal_axis} is not 0, 1 or 2")));
        }
        Ok(SectionalParametrization {
            counts: ffd.counts(),
            principal: principal_axis,
            baseline: ffd.control_points().to_vec(),
        })
    }

    /// Number of sections.
    pub fn n_sections(&self) -> usize {
        self.counts[self.principal]
    }

    /// Number of rows of every map (three per FFD control point).
    pub fn n_rows(&self) -> usize {
        3 * self.baseline.len()
    }

    fn index_of(&self, n: usize) -> [usize; 3] {
        let [_, nv, nw] = self.counts;
        [n / (nv * nw), (n / nw) % nv, n % nw]
    }

    /// The control point indices of section `s`.
    pub fn section_points(&self, s: usize) -> Vec<usize> {
        (0..self.baseline.len()).filter(|&n| self.index_of(n)[self.principal] == s).collect()
    }

    /// Per-section stretch along coordinate `axis`: column `s` moves each point of section `s`
    /// by `((p − c_s)·ê / L_s)·ê` per unit stretch, with `c_s` the section's midpoint and `L_s` its
    /// extent along `ê` (so its ends move by ±½ per unit: a stretch is a change of length, m).
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when a section has no extent along `axis`.
    pub fn stretch(&self, axis: usize) -> Result<LinearMap, GeometryError> {
        let mut triplets = Vec::new();
        for s in 0..self.n_sections() {
            let pts = self.section_points(s);
            let lo = pts.iter().map(|&n| self.baseline[n][axis]).fold(f64::INFINITY, f64::min);
            let hi = pts.iter().map(|&n| self.baseline[n][axis]).fold(f64::NEG_INFINITY, f64::max);
            if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
                return Err(GeometryError::InvalidInput(format!("section {s} has no extent along axis {axis}")));
            }
            let (mid, len) = (0.5 * (lo + hi), hi - lo);
            for &n in &pts {
                let v = (self.baseline[n][axis] - mid) / len;
                if v != 0.0 {
                    triplets.push((3 * n + axis, s, v));
                }
            }
        }
        Ok(LinearMap { n_rows: self.n_rows(), n_cols: self.n_sections(), triplets })
    }

    /// Per-section translation along coordinate `axis`: column `s` moves section `s` by 1 m.
    pub fn translation(&self, axis: usize) -> LinearMap {
        let mut triplets = Vec::new();
        for s in 0..self.n_sections() {
            for n in self.section_points(s) {
                triplets.push((3 * n + axis, s, 1.0));
            }
        }
        LinearMap { n_rows: self.n_rows(), n_cols: self.n_sections(), triplets }
    }

    /// One scalar applied to every section (the driver expands a scalar to all sections).
    pub fn broadcast(map: &LinearMap) -> LinearMap {
        LinearMap { n_rows: map.n_rows, n_cols: 1, triplets: map.triplets.iter().map(|&(r, _, v)| (r, 0, v)).collect() }
    }

    /// The paper's low-level width map for `principal_axis = 2`: `ceil(n_v/2)` variables δ
    /// mirrored over the height rows (`[δ₁, δ₂, δ₃, δ₄, δ₃, δ₂, δ₁]` for 7 rows; δ₁ at the
    /// top/bottom rows, the last at mid-height), added to the width coordinate of the last
    /// section and subtracted from the first (double symmetry). Inner sections do not move.
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when the principal axis is not the width (2) or there
    /// are fewer than 2 sections.
    pub fn mirrored_width(&self) -> Result<LinearMap, GeometryError> {
        if self.principal != 2 || self.n_sections() < 2 {
            return Err(GeometryError::InvalidInput(
                "mirrored width variables need at least two sections along the width axis".into(),
            ));
        }
        let nv = self.counts[1];
        let n_vars = nv.div_ceil(2);
        let last = self.n_sections() - 1;
        let mut triplets = Vec::new();
        for n in 0..self.baseline.len() {
            let [_, j, k] = self.index_of(n);
            let var = j.min(nv - 1 - j);
            if k == last {
                triplets.push((3 * n + 2, var, 1.0));
            } else if k == 0 {
                triplets.push((3 * n + 2, var, -1.0));
            }
        }
        Ok(LinearMap { n_rows: self.n_rows(), n_cols: n_vars, triplets })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ffd::Ffd;

    fn ffd() -> Ffd {
        let mut pts = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                for k in 0..5 {
                    pts.push([-0.17 + 0.1 * i as f64, -0.03 + 0.015 * j as f64, -0.02 + 0.01 * k as f64]);
                }
            }
        }
        Ffd::paper(&pts).unwrap()
    }

    #[test]
    fn stretches_change_extents_by_their_value_and_width_map_is_doubly_symmetric() {
        let f = ffd();
        let sec = SectionalParametrization::new(f.volume(), 2).unwrap();
        assert_eq!(sec.n_sections(), 4);
        let q0: Vec<f64> = f.volume().control_points().iter().flatten().copied().collect();
        for axis in [0, 1] {
            let a = SectionalParametrization::broadcast(&sec.stretch(axis).unwrap());
            let dq = a.apply(&[0.013]);
            for s in 0..4 {
                let pts = sec.section_points(s);
                let ext = |q: &dyn Fn(usize) -> f64| {
                    let v: Vec<f64> = pts.iter().map(|&n| q(n)).collect();
                    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                        - v.iter().copied().fold(f64::INFINITY, f64::min)
                };
                let before = ext(&|n| q0[3 * n + axis]);
                let after = ext(&|n| q0[3 * n + axis] + dq[3 * n + axis]);
                assert!((after - before - 0.013).abs() < 1e-15);
            }
        }
        let w = sec.mirrored_width().unwrap();
        assert_eq!(w.n_cols, 4);
        let dq = w.apply(&[0.001, -0.002, 0.003, -0.004]);
        let [_, nv, nw] = f.volume().counts();
        for n in 0..f.volume().n_ctrl() {
            let (j, k) = ((n / nw) % nv, n % nw);
            // Mirror partners: (j, k) ↔ (nv-1-j, k) equal; (j, k) ↔ (j, nw-1-k) opposite.
            let top = n - j * nw + (nv - 1 - j) * nw;
            let side = n - k + (nw - 1 - k);
            assert_eq!(dq[3 * n + 2], dq[3 * top + 2]);
            assert_eq!(dq[3 * n + 2], -dq[3 * side + 2]);
            if k == 1 || k == 2 {
                assert_eq!(dq[3 * n + 2], 0.0);
            }
            assert_eq!(dq[3 * n], 0.0);
            assert_eq!(dq[3 * n + 1], 0.0);
        }
        assert_eq!(sec.translation(1).apply(&[1.0, 0.0, 0.0, 0.0]).iter().filter(|&&v| v != 0.0).count(), 14);
        assert!(SectionalParametrization::new(f.volume(), 3).is_err());
        assert!(SectionalParametrization::new(f.volume(), 0).unwrap().mirrored_width().is_err());
    }
}
