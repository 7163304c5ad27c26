//! Free-form deformation: a bounding B-spline volume whose control points `Q` carry the
//! geometry's control points through a constant sparse embedding `vec(P) = B_ffd·vec(Q)`
//! (reference study §2.3), so the whole geometry chain is affine in `Q`.

use super::basis::{BasisMatrix, basis_matrix};
use super::bspline::{BSplineVolume, KnotVector, bounds};
use super::error::GeometryError;
use super::project::{ProjectOptions, project_points};

/// How the FFD block is divided along one axis.
#[derive(Clone, Debug, PartialEq)]
pub enum FfdAxis {
    /// `count` control points of degree `degree`, open uniform knots, placed at the Greville
    /// abscissae so the undeformed block maps parameters affinely onto the box.
    Uniform {
        /// Polynomial degree.
        degree: usize,
        /// Number of control points.
        count: usize,
    },
    /// Degree-1 layers at the box's two faces and at these interior coordinates (m, strictly
    /// inside the box, increasing): the paper's width layers at ±3 mm around the septum.
    Layers {
        /// Interior layer coordinates (m).
        interior_m: Vec<f64>,
    },
}

/// A free-form deformation block around a set of points, with those points embedded.
#[derive(Clone, Debug, PartialEq)]
pub struct Ffd {
    volume: BSplineVolume,
    params: Vec<[f64; 3]>,
    embedding: BasisMatrix,
}

impl Ffd {
    /// Builds the block on the bounding box of `points` with the given axes, and embeds the
    /// points by projecting them into its parametric space.
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] for an empty or flat point set, layers outside the box,
    /// or a point the projection cannot place (it would have to lie outside the box).
    pub fn around(points: &[[f64; 3]], axes: [FfdAxis; 3]) -> Result<Ffd, GeometryError> {
        if points.is_empty() {
            return Err(GeometryError::InvalidInput("ffd: no points to embed".into()));
        }
        let (lo, hi) = bounds(points);
        let mut knots = Vec::with_capacity(3);
        let mut coords = Vec::with_capacity(3);
        for (d, axis) in axes.iter().enumerate() {
            if hi[d].partial_cmp(&lo[d]) != Some(std::cmp::Ordering::Greater) {
                return Err(GeometryError::InvalidInput(format!(
                    "ffd: the points have no extent along axis {d} ({} to {})",
                    lo[d], hi[d]
                )));
            }
            let len = hi[d] - lo[d];
            match axis {
                FfdAxis::Uniform { degree, count } => {
                    let kv = KnotVector::open_uniform(*degree, *count)?;
                    coords.push(kv.greville().iter().map(|&t| lo[d] + t * len).collect::<Vec<f64>>());
                    knots.push(kv);
                }
                FfdAxis::Layers { interior_m } => {
                    let mut c = vec![lo[d]];
                    for &z in interior_m {
                        if !(z > *c.last().expect("starts with the lower face") && z < hi[d]) {
                            return Err(GeometryError::InvalidInput(format!(
                                "ffd: layer {z} m along axis {d} is not increasing inside ({}, {})",
                                lo[d], hi[d]
                            )));
                        }
                        c.push(z);
                    }
                    c.push(hi[d]);
                    let interior: Vec<f64> = interior_m.iter().map(|&z| (z - lo[d]) / len).collect();
                    knots.push(KnotVector::open_with_interior(1, &interior)?);
                    coords.push(c);
                }
            }
        }
        let mut ctrl = Vec::new();
        for &x in &coords[0] {
            for &y in &coords[1] {
                for &z in &coords[2] {
                    ctrl.push([x, y, z]);
                }
            }
        }
        let knots: [KnotVector; 3] = knots.try_into().expect("three axes");
        let volume = BSplineVolume::new(knots, ctrl)?;
        let proj = project_points(&volume, points, &ProjectOptions::default())?;
        let scale = (0..3).map(|d| hi[d] - lo[d]).fold(0.0, f64::max);
        if let Some((k, p)) = proj.iter().enumerate().find(|(_, p)| p.distance_m > 1e-12 * scale) {
            return Err(GeometryError::InvalidInput(format!(
                "ffd: point {k} could not be embedded (distance {:.3e} m)",
                p.distance_m
            )));
        }
        let params: Vec<[f64; 3]> = proj.iter().map(|p| p.params).collect();
        let embedding = basis_matrix(&volume, &params)?;
        Ok(Ffd { volume, params, embedding })
    }

    /// The paper's block: 2 × 7 × 4 control points, degree (1, 2, 1), width layers at ±3 mm.
    ///
    /// # Errors
    /// As [`Ffd::around`].
    pub fn paper(points: &[[f64; 3]]) -> Result<Ffd, GeometryError> {
        Ffd::around(
            points,
            [
                FfdAxis::Uniform { degree: 1, count: 2 },
                FfdAxis::Uniform { degree: 2, count: 7 },
                FfdAxis::Layers { interior_m: vec![-0.003, 0.003] },
            ],
        )
    }

    /// The FFD volume (its control points are the undeformed `Q₀`).
    pub fn volume(&self) -> &BSplineVolume {
        &self.volume
    }

    /// The embedded points' FFD parameters.
    pub fn params(&self) -> &[[f64; 3]] {
        &self.params
    }

    /// The constant embedding `B_ffd` (embedded points × FFD control points).
    pub fn embedding(&self) -> &BasisMatrix {
        &self.embedding
    }

    /// The embedded points for FFD control points `q`.
    ///
    /// # Panics
    /// If `q` has the wrong length (a caller bug).
    #[track_caller]
    pub fn deform(&self, q: &[[f64; 3]]) -> Vec<[f64; 3]> {
        self.embedding.apply(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        for i in 0..9 {
            for j in 0..6 {
                for k in 0..7 {
                    let (a, b, c) = (i as f64 / 8.0, j as f64 / 5.0, k as f64 / 6.0);
                    pts.push([
                        -0.17 + 0.45 * a,
                        0.033 * (2.0 * b - 1.0) * (1.0 - 0.2 * a),
                        0.02 * (2.0 * c - 1.0) + 0.001 * b,
                    ]);
                }
            }
        }
        pts
    }

    #[test]
    fn undeformed_ffd_is_the_identity_and_affine_maps_are_reproduced() {
        let pts = cloud();
        let ffd = Ffd::paper(&pts).unwrap();
        assert_eq!(ffd.volume().counts(), [2, 7, 4]);
        assert_eq!(ffd.volume().degree(), [1, 2, 1]);
        let back = ffd.deform(ffd.volume().control_points());
        let scale = 0.45;
        for (a, b) in back.iter().zip(&pts) {
            for d in 0..3 {
                assert!((a[d] - b[d]).abs() <= 4.0 * f64::EPSILON * scale, "{a:?} vs {b:?}");
            }
        }
        // An affine map of the control points moves every embedded point by the same map.
        let m = [[1.1, 0.2, -0.1], [0.05, 0.9, 0.3], [-0.2, 0.1, 1.3]];
        let t = [0.01, -0.02, 0.005];
        let f =
            |p: &[f64; 3]| -> [f64; 3] { std::array::from_fn(|r| t[r] + (0..3).map(|c| m[r][c] * p[c]).sum::<f64>()) };
        let q: Vec<[f64; 3]> = ffd.volume().control_points().iter().map(f).collect();
        let moved = ffd.deform(&q);
        for (a, p) in moved.iter().zip(&pts) {
            let e = f(p);
            for d in 0..3 {
                assert!((a[d] - e[d]).abs() <= 1e-15, "{a:?} vs {e:?}");
            }
        }
    }

    #[test]
    fn bad_layers_and_flat_sets_are_errors() {
        let pts = cloud();
        let e = Ffd::around(
            &pts,
            [
                FfdAxis::Uniform { degree: 1, count: 2 },
                FfdAxis::Uniform { degree: 2, count: 7 },
                FfdAxis::Layers { interior_m: vec![0.003, -0.003] },
            ],
        )
        .unwrap_err();
        assert!(e.to_string().contains("layer"), "{e}");
        let flat: Vec<[f64; 3]> = pts.iter().map(|p| [p[0], p[1], 0.0]).collect();
        assert!(Ffd::paper(&flat).is_err());
        assert!(Ffd::paper(&[]).is_err());
    }
}
