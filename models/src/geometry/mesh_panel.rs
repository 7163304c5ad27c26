//! The structured surface panel mesh of the body ("body as a vertical wing", reference study
//! §5.1), defined directly in the body's parametric space.
//!
//! Chordwise ring of `n_c = 2·N + 9` nodes (N = 15 by default → 39): the trailing edge (the
//! tail face's vertical centre line, u = 0, w = ½), left side (w = 0, N + 1 stations
//! u = k/(N + 2)), nose face (u = 1; 5 columns), right side (w = 1, u descending), the
//! trailing edge again. The first and last ring nodes coincide on the trailing edge; the
//! leading edge is ring node `(n_c − 1)/2`, the nose centre column.
//!
//! The tail is a sharp wedge: the sides run from the last side station straight to the tail
//! face's centre line (half-angle ≈ 6° on the baseline), so a Kutta condition there sets the
//! circulation and least-squares gradients of μ never straddle a 90° corner. The blunt tail
//! face's rim is not a node line; the wedge cuts ~0.1 % of the body's volume.
//!
//! Spanwise `n_s = S + 2` rows (S = 11 by default → 13), bottom → top. On the sides, row 0 is
//! the bottom centre line (v = 0, w = ½), rows 1..=S are at `v = (j − 1)/(S − 1)` (rows 1 and
//! S on the edges where the sides meet the bottom and top faces, so that with the body's 75°
//! corners the ring is an equal-angle 24-gon), and row S + 1 is the top centre line. On the
//! flat nose face and on the trailing-edge line the rows are horizontal lines of the unit
//! section: row j of a nose column at the height of the rim's row j, at a fraction of the
//! rim's width at that height (the nose face is then a grid of trapezoids and, at the bottom
//! and top points, triangles — no slivers or folds), and the trailing edge at the same
//! heights. The collapsed rows meet at the bottom and top points of the nose (triangular
//! panels); the surface is closed.
//!
//! Storage: node `(i, j)` (chordwise `i`, spanwise `j`) is at index `i·n_s + j`; panel `(i, j)`
//! has corners R1..R4 = nodes `(i, j)`, `(i + 1, j)`, `(i + 1, j + 1)`, `(i, j + 1)`. With this
//! ordering `(R3 − R1) × (R4 − R2)` points **into** the body.

use super::eel::unit_section;
use super::error::GeometryError;

/// The parametric `(v, w)` whose unit-section image is `target` (Newton from `start`), or
/// `None` if it does not converge inside the unit square.
fn invert_unit_section(target: [f64; 2], band: f64, start: [f64; 2]) -> Option<(f64, f64)> {
    let (mut v, mut w) = (start[0], start[1]);
    let h = 1e-7;
    for _ in 0..60 {
        let f = unit_section(v, w, band);
        let r = [f[0] - target[0], f[1] - target[1]];
        if r[0].abs().max(r[1].abs()) < 1e-14 {
            return Some((v, w));
        }
        // Central differences stay inside the square near its edges by shifting the stencil.
        let (vc, wc) = (v.clamp(h, 1.0 - h), w.clamp(h, 1.0 - h));
        let fv = [unit_section(vc + h, w, band), unit_section(vc - h, w, band)];
        let fw = [unit_section(v, wc + h, band), unit_section(v, wc - h, band)];
        let j = [
            [(fv[0][0] - fv[1][0]) / (2.0 * h), (fw[0][0] - fw[1][0]) / (2.0 * h)],
            [(fv[0][1] - fv[1][1]) / (2.0 * h), (fw[0][1] - fw[1][1]) / (2.0 * h)],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if det.abs() < 1e-300 {
            return None;
        }
        let dv = (j[1][1] * r[0] - j[0][1] * r[1]) / det;
        let dw = (j[0][0] * r[1] - j[1][0] * r[0]) / det;
        v = (v - dv).clamp(0.0, 1.0);
        w = (w - dw).clamp(0.0, 1.0);
    }
    None
}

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
    /// The mesh for the given sizes, for a body whose unit cross-section map is
    /// [`unit_section`] with straight w-lines for `|2w − 1| ≤ band`.
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when `n_side_chordwise < 1` or `n_side_spanwise < 2`;
    /// [`GeometryError::InvalidMesh`] when a nose-face node cannot be placed.
    pub fn new(options: PanelMeshOptions, band: f64) -> Result<Self, GeometryError> {
        let (n, s) = (options.n_side_chordwise, options.n_side_spanwise);
        if n < 1 || s < 2 {
            return Err(GeometryError::InvalidInput(format!(
                "panel mesh: need at least 1 chordwise and 2 spanwise side stations, got {n} and {s}"
            )));
        }
        let n_s = s + 2;
        let v_side = |j: usize| (j - 1) as f64 / (s - 1) as f64;
        // Rim height of row j on the unit section (the sides' v is uniform in angle).
        let rim = |j: usize| unit_section(v_side(j), 0.0, band);
        let side_column = |u: f64, w: f64| -> Vec<[f64; 3]> {
            let mut c = vec![[u, 0.0, 0.5]];
            c.extend((1..=s).map(|j| [u, v_side(j), w]));
            c.push([u, 1.0, 0.5]);
            c
        };
        // A column of horizontal rows at `fraction` of the rim's signed width (0: left rim,
        // ½: centre line, 1: right rim).
        let section_column = |u: f64, fraction: f64| -> Result<Vec<[f64; 3]>, GeometryError> {
            let mut c = vec![[u, 0.0, 0.5]];
            for j in 1..=s {
                let [eta, zeta] = rim(j);
                let (v, w) = invert_unit_section([eta, (1.0 - 2.0 * fraction) * zeta], band, [v_side(j), fraction])
                    .ok_or_else(|| {
                        GeometryError::InvalidMesh(format!(
                            "panel mesh: no parametric point for row {j} at width fraction {fraction} of the face u = {u}"
                        ))
                    })?;
                c.push([u, v, w]);
            }
            c.push([u, 1.0, 0.5]);
            Ok(c)
        };
        let te = section_column(0.0, 0.5)?;
        let mut columns = vec![te.clone()];
        columns.extend((1..=n + 1).map(|k| side_column(k as f64 / (n + 2) as f64, 0.0)));
        columns.push(side_column(1.0, 0.0));
        for f in [0.25, 0.5, 0.75] {
            columns.push(section_column(1.0, f)?);
        }
        columns.push(side_column(1.0, 1.0));
        columns.extend((1..=n + 1).rev().map(|k| side_column(k as f64 / (n + 2) as f64, 1.0)));
        columns.push(te);
        let n_c = columns.len();
        Ok(PanelMesh { n_chordwise: n_c, n_spanwise: n_s, params: columns.into_iter().flatten().collect() })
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
        let m = PanelMesh::new(PanelMeshOptions::default(), 0.6).unwrap();
        assert_eq!((m.n_chordwise(), m.n_spanwise(), m.n_panels()), (39, 13, 456));
        let p = m.params();
        let ns = m.n_spanwise();
        for j in 0..ns {
            assert_eq!(p[j], p[38 * ns + j], "trailing edge row {j}");
            assert_eq!((p[j][0], p[j][2]), (0.0, 0.5), "the trailing edge is the tail face's centre line");
        }
        assert_eq!(m.leading_edge(), 19);
        assert_eq!(p[19 * ns + 6], [1.0, 0.5, 0.5]);
        // Nose rows are horizontal: every nose column's row j at the rim's height.
        for j in 1..ns - 1 {
            let eta = |i: usize| unit_section(p[i * ns + j][1], p[i * ns + j][2], 0.6)[0];
            for i in 18..=20 {
                assert!((eta(i) - eta(17)).abs() < 1e-12, "nose column {i} row {j}");
            }
        }
        assert!(PanelMesh::new(PanelMeshOptions { n_side_chordwise: 0, n_side_spanwise: 11 }, 0.6).is_err());
    }
}
