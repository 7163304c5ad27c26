//! Structured quadrilateral panel surfaces: an `n_chord × n_span` node grid (node `(i, j)` at
//! index `i·n_span + j`, panel `(i, j)` with grid corners `(i, j)`, `(i+1, j)`, `(i+1, j+1)`,
//! `(i, j+1)` as in `geometry::PanelMesh`), its validation, its live panels, their
//! neighbours across shared edges and an optional trailing edge.
//!
//! The topology is constant; the node coordinates are a graph variable. A [`Surface`] is built
//! once from reference coordinates, which fix what cannot change under smooth motion:
//! which nodes coincide (seams, collapsed rows, the centre lines of a "body as a vertical
//! wing"), which edges are collapsed (triangular panels), which panels are neighbours.
//!
//! Neighbours are found by shared edges between coincident nodes, so a closed ring's seam and
//! a zipped end row (nodes `(i, 0)` and `(n_chord − 1 − i, 0)` coinciding) connect panels
//! without special cases. A trailing edge cuts the links across it: the doublet strength jumps
//! there (by the wake's), so least-squares gradients must not difference across it.
// Checks are written `!(x > tol)` on purpose so NaN fails them, and node loops index the
// canonical-node table they update.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use super::error::FluidError;
use super::influence::PanelTopology;
use super::kernel::{V3, add, cross, dot, norm, scale, sub};
use std::sync::Arc;

/// Which way the grid-order normal `(R3 − R1) × (R4 − R2)` of panel `(i, j)` points.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Orientation {
    /// Out of the body (or to the declared upper side of an open sheet).
    GridOrderOutward,
    /// Into the body (as in `geometry::PanelMesh`).
    GridOrderInward,
}

/// Closed or open: whether the surface must enclose a volume.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Closure {
    /// A closed body: every boundary edge of the grid must be matched or collapsed.
    Closed,
    /// An open sheet (a wake, a thin surface).
    Open,
}

/// The trailing edge of a lifting body: the chordwise seam between ring column
/// `n_chord − 1` and column 0. For each spanwise strip `j`, the lower panel is `(0, j)` and
/// the upper panel `(n_chord − 2, j)` (the grid's chordwise direction runs lower side → leading
/// edge → upper side).
#[derive(Clone, Debug, PartialEq)]
pub struct TrailingEdge {
    /// Spanwise strips `j` that shed a wake (those whose TE edge is not collapsed and whose
    /// two TE panels are live).
    pub strips: Vec<usize>,
    /// Live-panel index of the lower TE panel of each strip.
    pub lower: Vec<usize>,
    /// Live-panel index of the upper TE panel of each strip.
    pub upper: Vec<usize>,
    /// Node indices `(i = 0, j)` of the TE line, `j = 0..n_span` (the first ring column).
    pub nodes: Vec<usize>,
}

/// Neighbour slot order in [`Surface::neighbours`].
pub const NEIGHBOUR_SLOTS: [&str; 4] = ["-chord", "+chord", "-span", "+span"];

/// A validated structured panel surface with constant topology.
#[derive(Clone, Debug)]
pub struct Surface {
    name: String,
    n_chord: usize,
    n_span: usize,
    orientation: Orientation,
    closure: Closure,
    /// Live-panel index of each grid panel `(i, j)` (row-major), `None` for a dead panel.
    grid_to_live: Vec<Option<usize>>,
    /// Grid `(i, j)` of each live panel.
    live_to_grid: Vec<(usize, usize)>,
    topology: Arc<PanelTopology>,
    /// Per live panel: the live neighbours across its −chord, +chord, −span, +span edges.
    neighbours: Vec<[Option<usize>; 4]>,
    trailing_edge: Option<TrailingEdge>,
    reference_volume_m3: Option<f64>,
}

/// Options of [`Surface::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceOptions {
    /// Name used in error messages.
    pub name: String,
    /// Node grid size along the ring (chordwise).
    pub n_chord: usize,
    /// Node grid size spanwise.
    pub n_span: usize,
    /// Which way the grid-order normals point.
    pub orientation: Orientation,
    /// Closed body or open sheet.
    pub closure: Closure,
    /// Whether the ring's seam (columns 0 and `n_chord − 1`) is a trailing edge.
    pub trailing_edge: bool,
}

/// Relative tolerance for coincident nodes (of the surface's bounding-box diagonal).
const COINCIDENT: f64 = 1e-9;
/// Panels with area below this fraction of the mean panel area are zero-area.
const ZERO_AREA: f64 = 1e-8;
/// Neighbouring normals with a cosine below this are a fold.
const FOLD_COSINE: f64 = -0.5;

fn node(x: &[f64], k: usize) -> V3 {
    [x[3 * k], x[3 * k + 1], x[3 * k + 2]]
}

/// Volume enclosed by the panels with kernel-order corners, by the divergence theorem on the
/// triangles (R1, R2, R3), (R1, R3, R4) (m³).
pub(crate) fn enclosed_volume(corners: &[[usize; 4]], x: &[f64], origin: V3) -> f64 {
    let tet = |a: V3, b: V3, c: V3| dot(a, cross(b, c)) / 6.0;
    corners
        .iter()
        .map(|c| {
            let r = c.map(|k| sub(node(x, k), origin));
            tet(r[0], r[1], r[2]) + tet(r[0], r[2], r[3])
        })
        .sum()
}

impl Surface {
    /// Validates the surface at reference node coordinates `x` (row-major `[n_nodes, 3]`, m)
    /// and fixes its topology.
    ///
    /// # Errors
    /// [`FluidError::NonFiniteNode`], [`FluidError::ZeroAreaPanel`] (a zero-area panel not on a
    /// collapsed row, i.e. without a collapsed edge), [`FluidError::FoldedPanel`],
    /// [`FluidError::OpenSurface`] for an unmatched boundary edge of a closed surface,
    /// [`FluidError::InsideOut`] for a non-positive or origin-dependent enclosed volume, and
    /// [`FluidError::InvalidInput`] for sizes that do not fit or a panel whose neighbours
    /// cannot span a least-squares gradient.
    pub fn new(options: SurfaceOptions, x: &[f64]) -> Result<Surface, FluidError> {
        let SurfaceOptions { name, n_chord, n_span, orientation, closure, trailing_edge } = options;
        let n_nodes = n_chord * n_span;
        if n_chord < 2 || n_span < 2 || x.len() != 3 * n_nodes {
            return Err(FluidError::InvalidInput(format!(
                "panel surface '{name}': a {n_chord} × {n_span} grid needs {} coordinates, got {}",
                3 * n_nodes,
                x.len()
            )));
        }
        for k in 0..n_nodes {
            let p = node(x, k);
            if p.iter().any(|v| !v.is_finite()) {
                return Err(FluidError::NonFiniteNode {
                    surface: name,
                    i: k / n_span,
                    j: k % n_span,
                    index: k,
                    value: p,
                });
            }
        }
        let (lo, hi) = (0..n_nodes).fold(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]), |(lo, hi), k| {
            let p = node(x, k);
            (std::array::from_fn(|d| lo[d].min(p[d])), std::array::from_fn(|d| hi[d].max(p[d])))
        });
        let diag = norm(sub(hi, lo));
        let tol = COINCIDENT * diag.max(f64::MIN_POSITIVE);
        // Canonical node of each coincidence class (the lowest index).
        let mut canon: Vec<usize> = (0..n_nodes).collect();
        for a in 0..n_nodes {
            if canon[a] != a {
                continue;
            }
            for b in a + 1..n_nodes {
                if canon[b] == b && norm(sub(node(x, a), node(x, b))) <= tol {
                    canon[b] = a;
                }
            }
        }
        let id = |i: usize, j: usize| i * n_span + j;
        let grid_corners = |i: usize, j: usize| [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
        let n_grid = (n_chord - 1) * (n_span - 1);
        let mut areas = Vec::with_capacity(n_grid);
        let mut normals = Vec::with_capacity(n_grid);
        let flip = if orientation == Orientation::GridOrderOutward { 1.0 } else { -1.0 };
        for i in 0..n_chord - 1 {
            for j in 0..n_span - 1 {
                let r = grid_corners(i, j).map(|k| node(x, k));
                let c = scale(cross(sub(r[2], r[0]), sub(r[3], r[1])), flip);
                let a = 0.5 * norm(c);
                areas.push(a);
                normals.push(if a > 0.0 { scale(c, 0.5 / a) } else { [0.0; 3] });
            }
        }
        let mean_area = areas.iter().sum::<f64>() / n_grid as f64;
        let mut grid_to_live = vec![None; n_grid];
        let mut live_to_grid = Vec::new();
        for i in 0..n_chord - 1 {
            for j in 0..n_span - 1 {
                let p = i * (n_span - 1) + j;
                if areas[p] > ZERO_AREA * mean_area {
                    grid_to_live[p] = Some(live_to_grid.len());
                    live_to_grid.push((i, j));
                    continue;
                }
                // A dead panel is allowed only on a collapsed row: one of its spanwise edges
                // (along the row) has coincident ends.
                let g = grid_corners(i, j);
                let collapsed_row = canon[g[0]] == canon[g[1]] || canon[g[2]] == canon[g[3]];
                if !collapsed_row {
                    return Err(FluidError::ZeroAreaPanel { surface: name, i, j, area_m2: areas[p] });
                }
            }
        }
        // Edges keyed by canonical endpoints → (grid panel, slot).
        let slot_edges = |i: usize, j: usize| {
            let g = grid_corners(i, j);
            // −chord: (i, j+1)–(i, j); +chord: (i+1, j)–(i+1, j+1); −span: (i, j)–(i+1, j);
            // +span: (i+1, j+1)–(i, j+1).
            [(g[3], g[0]), (g[1], g[2]), (g[0], g[1]), (g[2], g[3])]
        };
        let key = |a: usize, b: usize| {
            let (ca, cb) = (canon[a], canon[b]);
            if ca < cb { (ca, cb) } else { (cb, ca) }
        };
        let mut edges: std::collections::BTreeMap<(usize, usize), Vec<(usize, usize)>> = Default::default();
        for (lp, &(i, j)) in live_to_grid.iter().enumerate() {
            for (s, (a, b)) in slot_edges(i, j).into_iter().enumerate() {
                if canon[a] != canon[b] {
                    edges.entry(key(a, b)).or_default().push((lp, s));
                }
            }
        }
        let is_te_edge = |i: usize, s: usize| trailing_edge && ((i == 0 && s == 0) || (i == n_chord - 2 && s == 1));
        let mut neighbours = vec![[None; 4]; live_to_grid.len()];
        for (lp, &(i, j)) in live_to_grid.iter().enumerate() {
            for (s, (a, b)) in slot_edges(i, j).into_iter().enumerate() {
                if canon[a] == canon[b] {
                    continue;
                }
                let others: Vec<usize> = edges[&key(a, b)].iter().filter(|(q, _)| *q != lp).map(|(q, _)| *q).collect();
                if closure == Closure::Closed && others.is_empty() {
                    return Err(FluidError::OpenSurface {
                        surface: name,
                        reason: format!(
                            "the {} edge of panel ({i}, {j}) between nodes {a} and {b} is not shared with another panel",
                            NEIGHBOUR_SLOTS[s]
                        ),
                    });
                }
                if others.len() == 1 && !is_te_edge(i, s) {
                    neighbours[lp][s] = Some(others[0]);
                }
            }
        }
        // Folds: a live panel whose normal turns more than 120° to a neighbour's.
        for (lp, &(i, j)) in live_to_grid.iter().enumerate() {
            let n_p = normals[i * (n_span - 1) + j];
            for nb in neighbours[lp].iter().flatten() {
                let (ni, nj) = live_to_grid[*nb];
                let cosine = dot(n_p, normals[ni * (n_span - 1) + nj]);
                if cosine < FOLD_COSINE {
                    return Err(FluidError::FoldedPanel { surface: name, i, j, ni, nj, cosine });
                }
            }
        }
        // Kernel-order corners: outward-normal counter-clockwise.
        let corners: Vec<[usize; 4]> = live_to_grid
            .iter()
            .map(|&(i, j)| {
                let g = grid_corners(i, j);
                match orientation {
                    Orientation::GridOrderOutward => g,
                    Orientation::GridOrderInward => [g[0], g[3], g[2], g[1]],
                }
            })
            .collect();
        let topology = Arc::new(PanelTopology::new(n_nodes, corners)?);
        let reference_volume_m3 = if closure == Closure::Closed {
            let v0 = enclosed_volume(topology.corners(), x, lo);
            let v1 = enclosed_volume(topology.corners(), x, add(hi, scale(sub(hi, lo), 0.5)));
            if !(v0 > 0.0) || (v1 - v0).abs() > 1e-9 * v0.abs().max(diag.powi(3) * 1e-12) {
                return Err(FluidError::InsideOut {
                    surface: name,
                    reason: format!("enclosed volume {v0:.6e} m³ about one origin, {v1:.6e} m³ about another"),
                });
            }
            Some(v0)
        } else {
            None
        };
        // Gradient stencils: the neighbours' offsets must span two directions.
        let surface_te = if trailing_edge {
            let (mut strips, mut lower, mut upper) = (Vec::new(), Vec::new(), Vec::new());
            for j in 0..n_span - 1 {
                if canon[id(0, j)] == canon[id(0, j + 1)] {
                    continue;
                }
                if let (Some(lo), Some(up)) = (grid_to_live[j], grid_to_live[(n_chord - 2) * (n_span - 1) + j]) {
                    strips.push(j);
                    lower.push(lo);
                    upper.push(up);
                }
            }
            Some(TrailingEdge { strips, lower, upper, nodes: (0..n_span).collect() })
        } else {
            None
        };
        let s = Surface {
            name,
            n_chord,
            n_span,
            orientation,
            closure,
            grid_to_live,
            live_to_grid,
            topology,
            neighbours,
            trailing_edge: surface_te,
            reference_volume_m3,
        };
        s.check_stencils(x)?;
        Ok(s)
    }

    fn check_stencils(&self, x: &[f64]) -> Result<(), FluidError> {
        let centre = |p: usize| {
            let c = self.topology.corners()[p].map(|k| node(x, k));
            scale(add(add(c[0], c[1]), add(c[2], c[3])), 0.25)
        };
        for (p, nb) in self.neighbours.iter().enumerate() {
            let f = self.topology.frame(x, p);
            let c = centre(p);
            let (mut a, mut b, mut d) = (0.0, 0.0, 0.0);
            for q in nb.iter().flatten() {
                let o = sub(centre(*q), c);
                let (ol, om) = (dot(o, f.l), dot(o, f.m));
                a += ol * ol;
                b += ol * om;
                d += om * om;
            }
            let det = a * d - b * b;
            if !(det > 1e-6 * (a + d) * (a + d)) {
                let (i, j) = self.live_to_grid[p];
                return Err(FluidError::InvalidInput(format!(
                    "panel surface '{}': panel ({i}, {j}) has neighbours in fewer than two directions; its gradient of μ is undetermined",
                    self.name
                )));
            }
        }
        Ok(())
    }

    /// The surface's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Node grid size along the ring.
    pub fn n_chord(&self) -> usize {
        self.n_chord
    }
    /// Node grid size spanwise.
    pub fn n_span(&self) -> usize {
        self.n_span
    }
    /// Number of nodes, `n_chord·n_span`.
    pub fn n_nodes(&self) -> usize {
        self.n_chord * self.n_span
    }
    /// Number of live panels (the unknowns of a solve).
    pub fn n_panels(&self) -> usize {
        self.live_to_grid.len()
    }
    /// Orientation of the grid-order normals.
    pub fn orientation(&self) -> Orientation {
        self.orientation
    }
    /// Closed or open.
    pub fn closure(&self) -> Closure {
        self.closure
    }
    /// The live panels in kernel order (outward normals), for [`super::influence`].
    pub fn topology(&self) -> &Arc<PanelTopology> {
        &self.topology
    }
    /// Live-panel index of grid panel `(i, j)`, `None` for a dead (zero-area, collapsed-row) panel.
    pub fn live_index(&self, i: usize, j: usize) -> Option<usize> {
        self.grid_to_live[i * (self.n_span - 1) + j]
    }
    /// Grid `(i, j)` of live panel `p`.
    pub fn grid_index(&self, p: usize) -> (usize, usize) {
        self.live_to_grid[p]
    }
    /// Live neighbours of each live panel across its −chord, +chord, −span and +span edges
    /// ([`NEIGHBOUR_SLOTS`]); `None` where the edge is collapsed, on an open boundary or on
    /// the trailing edge.
    pub fn neighbours(&self) -> &[[Option<usize>; 4]] {
        &self.neighbours
    }
    /// The trailing edge, for a lifting body.
    pub fn trailing_edge(&self) -> Option<&TrailingEdge> {
        self.trailing_edge.as_ref()
    }
    /// Enclosed volume at the reference coordinates (m³), for a closed surface.
    pub fn reference_volume_m3(&self) -> Option<f64> {
        self.reference_volume_m3
    }
    /// Enclosed volume at node coordinates `x` (m³).
    pub fn enclosed_volume_m3(&self, x: &[f64]) -> f64 {
        enclosed_volume(self.topology.corners(), x, [0.0; 3])
    }
}
