//! The structured surface panel mesh of the body ("body as a vertical wing", reference study
//! §5.1), defined directly in the body's parametric space.
//!
//! Chordwise ring of `n_c = 2·N + 9` nodes (N = 15 by default → 39): tail face half (u = 0,
//! w = ½ → 0; 2 nodes), left side (w = 0, u ascending, N interior u), nose face (u = 1,
//! w = 0, ¼, ½, ¾, 1), right side (w = 1, u descending), tail face other half (w = 1 → ½;
//! 2 nodes). The first and last ring nodes coincide on the trailing edge (the vertical line
//! u = 0, w = ½ at the tail tip); the leading edge is ring node `(n_c − 1)/2`, the nose centre.
//!
//! Spanwise `n_s = S + 2` rows (S = 11 by default → 13), bottom → top: row 0 is collapsed onto
//! the bottom centre line (v = 0, w = ½), rows 1..=S are at `v = (j − 1)/(S − 1)` on the side
//! and end faces (rows 1 and S on the edges where the sides meet the bottom and top faces, so
//! that with the body's 75° corners the ring is an equal-angle 24-gon), and row S + 1 is
//! collapsed onto the top centre line (v = 1, w = ½). The collapsed rows make degenerate
//! (triangular) panels at the top and bottom; the surface is closed.
//!
//! Storage: node `(i, j)` (chordwise `i`, spanwise `j`) is at index `i·n_s + j`; panel `(i, j)`
//! has corners R1..R4 = nodes `(i, j)`, `(i + 1, j)`, `(i + 1, j + 1)`, `(i, j + 1)`. With this
//! ordering `(R3 − R1) × (R4 − R2)` points **into** the body.

use super::error::GeometryError;

/// Sizes of the panel mesh.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PanelMeshOptions {
    /// Interior chordwise stations on each side (N; the paper's 15).
    pub n_side_chordwise: usize,
    /// Spanwise rows on the sides (S; the paper's 11).
    pub n_side_spanwise: usize,
}

impl Default for PanelMeshOptions {
    fn default() -> Self {
        PanelMeshOptions { n_side_chordwise: 15, n_side_spanwise: 11 }
    }
}

/// A structured panel mesh stored as constant parametric coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelMesh {
    n_chordwise: usize,
    n_spanwise: usize,
    params: Vec<[f64; 3]>,
}

impl PanelMesh {
    /// The mesh for the given sizes.
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when `n_side_chordwise < 1` or `n_side_spanwise < 2`.
    pub fn new(options: PanelMeshOptions) -> Result<Self, GeometryError> {
        let (n, s) = (options.n_side_chordwise, options.n_side_spanwise);
        if n < 1 || s < 2 {
            return Err(GeometryError::InvalidInput(format!(
                "panel mesh: need at least 1 chordwise and 2 spanwise side stations, got {n} and {s}"
            )));
        }
        // Ring: (u, w) of each chordwise node.
        let mut ring: Vec<(f64, f64)> = vec![(0.0, 0.5), (0.0, 0.0)];
        ring.extend((1..=n).map(|k| (k as f64 / (n + 1) as f64, 0.0)));
        ring.extend([0.0, 0.25, 0.5, 0.75, 1.0].map(|w| (1.0, w)));
        ring.extend((1..=n).rev().map(|k| (k as f64 / (n + 1) as f64, 1.0)));
        ring.extend([(0.0, 1.0), (0.0, 0.5)]);
        let n_s = s + 2;
        let mut params = Vec::with_capacity(ring.len() * n_s);
        for &(u, w) in &ring {
            params.push([u, 0.0, 0.5]);
            for j in 0..s {
                params.push([u, j as f64 / (s - 1) as f64, w]);
            }
            params.push([u, 1.0, 0.5]);
        }
        Ok(PanelMesh { n_chordwise: ring.len(), n_spanwise: n_s, params })
    }

    /// Chordwise node count `n_c`.
    pub fn n_chordwise(&self) -> usize {
        self.n_chordwise
    }

    /// Spanwise node count `n_s`.
    pub fn n_spanwise(&self) -> usize {
        self.n_spanwise
    }

    /// Number of panels, `(n_c − 1)(n_s − 1)`.
    pub fn n_panels(&self) -> usize {
        (self.n_chordwise - 1) * (self.n_spanwise - 1)
    }

    /// Index of the leading-edge (nose centre) ring node.
    pub fn leading_edge(&self) -> usize {
        (self.n_chordwise - 1) / 2
    }

    /// Parametric coordinates of the nodes, index `i·n_s + j`.
    pub fn params(&self) -> &[[f64; 3]] {
        &self.params
    }

    /// The four corner node indices of every panel, row-major over `(i, j)`.
    pub fn panels(&self) -> Vec<[usize; 4]> {
        let ns = self.n_spanwise;
        let mut out = Vec::with_capacity(self.n_panels());
        for i in 0..self.n_chordwise - 1 {
            for j in 0..ns - 1 {
                out.push([i * ns + j, (i + 1) * ns + j, (i + 1) * ns + j + 1, i * ns + j + 1]);
            }
        }
        out
    }

    /// The volume enclosed by the panels at physical nodes `x` (m³), by the divergence theorem
    /// on the surface split into triangles (R1, R2, R3) and (R1, R3, R4); positive for this
    /// mesh's inward-pointing panel normals.
    ///
    /// # Panics
    /// If `x` has the wrong length (a caller bug).
    #[track_caller]
    pub fn enclosed_volume_m3(&self, x: &[[f64; 3]]) -> f64 {
        assert_eq!(x.len(), self.params.len(), "panel mesh has {} nodes, got {}", self.params.len(), x.len());
        let tet = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| -> f64 {
            (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
                / 6.0
        };
        // Inward normals: the outward-oriented sum is the negative.
        -self.panels().iter().map(|p| tet(x[p[0]], x[p[1]], x[p[2]]) + tet(x[p[0]], x[p[2]], x[p[3]])).sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_mesh_has_the_papers_sizes_and_a_closed_trailing_edge() {
        let m = PanelMesh::new(PanelMeshOptions::default()).unwrap();
        assert_eq!((m.n_chordwise(), m.n_spanwise(), m.n_panels()), (39, 13, 456));
        let p = m.params();
        let ns = m.n_spanwise();
        for j in 0..ns {
            assert_eq!(p[j], p[38 * ns + j], "trailing edge row {j}");
            assert_eq!(p[j][0], 0.0);
        }
        assert_eq!(m.leading_edge(), 19);
        assert_eq!(p[19 * ns + 6], [1.0, 0.5, 0.5]);
        assert!(PanelMesh::new(PanelMeshOptions { n_side_chordwise: 0, n_side_spanwise: 11 }).is_err());
    }
}
