//! The hexahedral FEM mesh of one actuator module, chambers as voids, with tagged cells and
//! facets, at a refinement level (0 coarsest; each level halves every element edge) or, between
//! levels, at any number of elements per block edge ([`module_mesh_divided`]).
//!
//! The cross-section is a multi-block structured quad mesh of the elliptical section built
//! per quarter (y ≥ 0, z ≥ 0) from eleven transfinite blocks whose edges follow the chamber
//! boundaries (septum, plenum, rib cavity, skin, the solid above the ribs), mirrored to the
//! full section and extruded along x through breakpoints at the stiff end walls, the end caps,
//! every rib slot and the clamp plane. Every block has `2^level` elements along each edge
//! (its *divisions*).
//!
//! Conventions, for the structure discipline:
//! - Hexahedra follow VTK's `VTK_HEXAHEDRON` order: nodes 0–3 the face at the smaller x,
//!   counter-clockwise seen from +x (so `(x₁ − x₀) × (x₃ − x₀)` points to +x), nodes 4–7 the
//!   face at the larger x in the same order; the Jacobian is positive.
//! - Chamber facets are faces of solid cells that border a chamber, ordered counter-clockwise
//!   seen from the chamber, so `(x₂ − x₀) × (x₃ − x₁)` is the normal **out of the solid, into the
//!   chamber** (a pressure p loads the solid with traction −p·n). The cavity volume is
//!   `V = −⅓ Σ ∫ x·n dA` over its facets.
//! - Clamp facets are the solid faces on the mid-plane x = 40 mm with |z| ≤ 8 mm, normal +x;
//!   [`HexMesh::clamp_nodes`] are their nodes. The paper clamps |z| ≤ 10 mm, but 10 mm falls
//!   inside the section's solid block above the rib cavity (z from 8 to 13.8 mm), so the faces
//!   within it would change with the mesh: 8.0, 8.0, 9.93 and 9.46 mm at 1, 2, 3 and 4
//!   divisions. That makes each refinement a different problem and spoils mesh convergence
//!   (the wider clamps of the finer meshes bend less and buckle the vacuum chamber's skin
//!   early). The clamp therefore ends at the nearest block line inside 10 mm, the plenum's
//!   outer wall z = 8 mm ([`clamp_edge_z_m`]), the region levels 0 and 1 clamp anyway.

use super::error::GeometryError;
use super::module::ModuleDimensions;
use std::collections::HashMap;

/// Material region of a hexahedron.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum CellTag {
    /// Soft elastomer.
    Soft,
    /// The stiff septum |z| ≤ 1.5 mm (holding the constraint layer), over the whole length.
    Septum,
    /// The stiff end walls |x| ≤ 6 mm and |x − 80 mm| ≤ 6 mm (outside the septum).
    EndWall,
}

impl CellTag {
    /// Whether the region takes the stiff material.
    pub fn is_stiff(self) -> bool {
        !matches!(self, CellTag::Soft)
    }

    /// The integer code written to files: 1 soft, 2 septum, 3 end wall.
    pub fn code(self) -> i32 {
        match self {
            CellTag::Soft => 1,
            CellTag::Septum => 2,
            CellTag::EndWall => 3,
        }
    }
}

/// What a facet belongs to.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum FacetTag {
    /// A wall of the left chamber (z < 0).
    LeftChamber,
    /// A wall of the right chamber (z > 0).
    RightChamber,
    /// The clamp region on the mid-plane.
    Clamp,
}

impl FacetTag {
    /// The integer code written to files: 11 left chamber, 12 right chamber, 20 clamp.
    pub fn code(self) -> i32 {
        match self {
            FacetTag::LeftChamber => 11,
            FacetTag::RightChamber => 12,
            FacetTag::Clamp => 20,
        }
    }
}

/// A quadrilateral face of a cell with a tag (orientation: see the module docs).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct TaggedFacet {
    /// Node indices, counter-clockwise seen from the side the normal points to.
    pub nodes: [usize; 4],
    /// The (solid) cell the facet is a face of.
    pub cell: usize,
    /// What the facet belongs to.
    pub tag: FacetTag,
}

/// A hexahedral mesh with tags.
#[derive(Clone, Debug, PartialEq)]
pub struct HexMesh {
    /// Node coordinates (m), in the module frame.
    pub nodes: Vec<[f64; 3]>,
    /// Hexahedra, eight node indices each (VTK order).
    pub cells: Vec<[usize; 8]>,
    /// One tag per cell.
    pub cell_tags: Vec<CellTag>,
    /// Chamber-wall and clamp facets.
    pub facets: Vec<TaggedFacet>,
    /// The nodes of the clamp facets, sorted.
    pub clamp_nodes: Vec<usize>,
    /// The chamber cavities as hexahedra (VTK order), for a third-medium contact model;
    /// empty unless asked for ([`module_mesh_with_fill`]). Their nodes are in `nodes`, those
    /// inside a cavity only when asked for.
    pub fill_cells: Vec<[usize; 8]>,
    /// Elements along each block edge it was built with (`2^level` at a refinement level).
    pub divisions: usize,
}

/// Memory budget for meshes: estimated bytes are checked against it before allocating.
pub const DEFAULT_MESH_BUDGET_BYTES: f64 = 2.0 * 1024.0 * 1024.0 * 1024.0;

/// Estimated bytes per node of the whole geometry pipeline (coordinates, parameters, the basis
/// row with 27 entries, graph buffers for nodes and their derivatives).
const BYTES_PER_NODE: f64 = 1024.0;
/// Estimated bytes per cell (connectivity, tags, facets, face lookups).
const BYTES_PER_CELL: f64 = 160.0;

/// Size estimate of the module mesh at a level, computed without building it.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct MeshEstimate {
    /// The refinement level.
    pub level: u32,
    /// Upper bound on nodes (all structured nodes, voids included).
    pub n_nodes: f64,
    /// Upper bound on cells.
    pub n_cells: f64,
    /// Estimated memory (bytes).
    pub bytes: f64,
}

const BLOCKS_PER_QUARTER: f64 = 11.0;

/// The size estimate at `level` (floating point, so absurd levels do not overflow).
pub fn estimate_module_mesh(dims: &ModuleDimensions, level: u32) -> MeshEstimate {
    estimate_divided(dims, level, 2f64.powi(level.min(1000) as i32))
}

/// The size estimate with `k` elements per block edge, reported as `level`.
fn estimate_divided(dims: &ModuleDimensions, level: u32, k: f64) -> MeshEstimate {
    let n_x = x_intervals(dims).len() as f64 * k + 1.0;
    let n2 = 4.0 * BLOCKS_PER_QUARTER * (k + 1.0) * (k + 1.0);
    let quads = 4.0 * BLOCKS_PER_QUARTER * k * k;
    let n_nodes = n2 * n_x;
    let n_cells = quads * (n_x - 1.0);
    MeshEstimate { level, n_nodes, n_cells, bytes: n_nodes * BYTES_PER_NODE + n_cells * BYTES_PER_CELL }
}

/// The x-intervals of the extrusion: `(start, end, kind)`.
fn x_intervals(dims: &ModuleDimensions) -> Vec<(f64, f64, XKind)> {
    let l = dims.length_m;
    let (c0, c1) = dims.chamber_x_m();
    let mut out = vec![(0.0, dims.stiff_end_wall_m, XKind::EndWall), (dims.stiff_end_wall_m, c0, XKind::EndCap)];
    let slots = dims.rib_slots_m();
    for (k, &(s0, s1)) in slots.iter().enumerate() {
        if k > 0 {
            out.push((slots[k - 1].1, s0, XKind::Wall));
        }
        if dims.clamp_x_m > s0 && dims.clamp_x_m < s1 {
            out.push((s0, dims.clamp_x_m, XKind::Slot));
            out.push((dims.clamp_x_m, s1, XKind::Slot));
        } else {
            out.push((s0, s1, XKind::Slot));
        }
    }
    out.push((c1, l - dims.stiff_end_wall_m, XKind::EndCap));
    out.push((l - dims.stiff_end_wall_m, l, XKind::EndWall));
    out.retain(|&(a, b, _)| b > a);
    out
}

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum XKind {
    EndWall,
    EndCap,
    Slot,
    Wall,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Region {
    Septum,
    Plenum,
    Rib,
    Solid,
}

/// A 2-D quad mesh of the cross-section, coordinates `[y, z]`.
#[derive(Default)]
struct Section {
    nodes: Vec<[f64; 2]>,
    quads: Vec<[usize; 4]>,
    regions: Vec<Region>,
}

impl Section {
    fn node(&mut self, p: [f64; 2]) -> usize {
        self.nodes.push(p);
        self.nodes.len() - 1
    }

    /// An edge from node `a` to node `b` with `n` elements; interior points from `f(s)`,
    /// `s = k/n`.
    fn edge(&mut self, a: usize, b: usize, n: usize, f: impl Fn(f64) -> [f64; 2]) -> Vec<usize> {
        let mut ids = vec![a];
        for k in 1..n {
            ids.push(self.node(f(k as f64 / n as f64)));
        }
        ids.push(b);
        ids
    }

    fn segment(&mut self, a: usize, b: usize, n: usize) -> Vec<usize> {
        let (pa, pb) = (self.nodes[a], self.nodes[b]);
        self.edge(a, b, n, |s| [pa[0] + s * (pb[0] - pa[0]), pa[1] + s * (pb[1] - pa[1])])
    }

    /// A transfinite block: `bottom` c00→c10, `top` c01→c11, `left` c00→c01, `right` c10→c11.
    fn block(&mut self, bottom: &[usize], top: &[usize], left: &[usize], right: &[usize], region: Region) {
        let (n, m) = (bottom.len() - 1, left.len() - 1);
        debug_assert_eq!(top.len(), n + 1);
        debug_assert_eq!(right.len(), m + 1);
        debug_assert_eq!(bottom[0], left[0]);
        debug_assert_eq!(bottom[n], right[0]);
        debug_assert_eq!(top[0], left[m]);
        debug_assert_eq!(top[n], right[m]);
        let p = |s: &Section, id: usize| s.nodes[id];
        let (c00, c10, c01, c11) = (p(self, bottom[0]), p(self, bottom[n]), p(self, top[0]), p(self, top[n]));
        let mut grid = vec![vec![0usize; m + 1]; n + 1];
        for i in 0..=n {
            for j in 0..=m {
                grid[i][j] = if j == 0 {
                    bottom[i]
                } else if j == m {
                    top[i]
                } else if i == 0 {
                    left[j]
                } else if i == n {
                    right[j]
                } else {
                    let (xi, eta) = (i as f64 / n as f64, j as f64 / m as f64);
                    let (b, t, l, r) = (p(self, bottom[i]), p(self, top[i]), p(self, left[j]), p(self, right[j]));
                    let q: [f64; 2] = std::array::from_fn(|d| {
                        (1.0 - eta) * b[d] + eta * t[d] + (1.0 - xi) * l[d] + xi * r[d]
                            - ((1.0 - xi) * (1.0 - eta) * c00[d]
                                + xi * (1.0 - eta) * c10[d]
                                + (1.0 - xi) * eta * c01[d]
                                + xi * eta * c11[d])
                    });
                    self.node(q)
                };
            }
        }
        for i in 0..n {
            for j in 0..m {
                self.quads.push([grid[i][j], grid[i + 1][j], grid[i + 1][j + 1], grid[i][j + 1]]);
                self.regions.push(region);
            }
        }
    }

    /// Adds the mirror image in coordinate `d` (nodes on the mirror line are shared).
    fn mirror(&mut self, d: usize) {
        let n0 = self.nodes.len();
        let mut map = vec![0usize; n0];
        for (k, m) in map.iter_mut().enumerate() {
            let p = self.nodes[k];
            *m = if p[d] == 0.0 {
                k
            } else {
                let mut q = p;
                q[d] = -q[d];
                self.node(q)
            };
        }
        let nq = self.quads.len();
        for k in 0..nq {
            let q = self.quads[k];
            self.quads.push([map[q[0]], map[q[3]], map[q[2]], map[q[1]]]);
            self.regions.push(self.regions[k]);
        }
    }

    /// Orders every quad counter-clockwise in the (y, z) plane (normal +x).
    fn orient(&mut self) {
        for q in &mut self.quads {
            let area: f64 = (0..4)
                .map(|k| {
                    let (a, b) = (self.nodes[q[k]], self.nodes[q[(k + 1) % 4]]);
                    a[0] * b[1] - b[0] * a[1]
                })
                .sum();
            if area < 0.0 {
                *q = [q[0], q[3], q[2], q[1]];
            }
        }
    }
}

/// Builds the quarter cross-section (y ≥ 0, z ≥ 0) with `k` elements per block edge.
fn quarter(d: &ModuleDimensions, k: usize) -> Section {
    let mut s = Section::default();
    let (a, zs, zp, hp, yr) =
        (d.half_height_m(), d.septum_half_thickness_m, d.plenum_outer_z_m, d.plenum_half_height_m, d.rib_half_height_m);
    let y_of = |z: f64| d.outer_half_height_m(z);
    let psi_h = d.inner_angle_at_height(hp);
    let psi_t = d.inner_angle_at_height(yr);
    let psi_8 = d.outer_angle_at_width(zp);
    let p00 = s.node([0.0, 0.0]);
    let p01 = s.node([hp, 0.0]);
    let p02 = s.node([yr, 0.0]);
    let p03 = s.node([a, 0.0]);
    let p10 = s.node([0.0, zs]);
    let p11 = s.node([hp, zs]);
    let p12 = s.node([yr, zs]);
    let p13 = s.node([y_of(zs), zs]);
    let p20 = s.node([0.0, zp]);
    let p21 = s.node([hp, zp]);
    let p22 = s.node([yr, zp]);
    let p23 = s.node([y_of(zp), zp]);
    let t_in = s.node(d.inner(0.0));
    let t_out = s.node(d.outer(0.0));
    let h_in = s.node(d.inner(psi_h));
    let h_out = s.node(d.outer(psi_h));
    let b_in = s.node(d.inner(psi_t));
    let b_out = s.node(d.outer(psi_t));

    // Lines of constant y (along z).
    let y0a = s.segment(p00, p10, k);
    let y0b = s.segment(p10, p20, k);
    let y0c = s.segment(p20, t_in, k);
    let y0d = s.segment(t_in, t_out, k);
    let hpa = s.segment(p01, p11, k);
    let hpb = s.segment(p11, p21, k);
    let hpc = s.segment(p21, h_in, k);
    let yra = s.segment(p02, p12, k);
    let yrb = s.segment(p12, p22, k);
    let yrc = s.segment(p22, b_in, k);
    let topa = s.edge(p03, p13, k, |t| [y_of(t * zs), t * zs]);
    let topb = s.edge(p13, p23, k, |t| {
        let z = zs + t * (zp - zs);
        [y_of(z), z]
    });
    // Lines of constant z (along y).
    let z0a = s.segment(p00, p01, k);
    let z0b = s.segment(p01, p02, k);
    let z0c = s.segment(p02, p03, k);
    let zsa = s.segment(p10, p11, k);
    let zsb = s.segment(p11, p12, k);
    let zsc = s.segment(p12, p13, k);
    let zpa = s.segment(p20, p21, k);
    let zpb = s.segment(p21, p22, k);
    let zpc = s.segment(p22, p23, k);
    // Skin surfaces and their normals.
    let ina = s.edge(t_in, h_in, k, |t| d.inner(t * psi_h));
    let inb = s.edge(h_in, b_in, k, |t| d.inner(psi_h + t * (psi_t - psi_h)));
    let outa = s.edge(t_out, h_out, k, |t| d.outer(t * psi_h));
    let outb = s.edge(h_out, b_out, k, |t| d.outer(psi_h + t * (psi_t - psi_h)));
    let outc = s.edge(p23, b_out, k, |t| d.outer(psi_8 + t * (psi_t - psi_8)));
    let nh = s.segment(h_in, h_out, k);
    let nt = s.segment(b_in, b_out, k);

    s.block(&y0a, &hpa, &z0a, &zsa, Region::Septum);
    s.block(&hpa, &yra, &z0b, &zsb, Region::Septum);
    s.block(&yra, &topa, &z0c, &zsc, Region::Septum);
    s.block(&y0b, &hpb, &zsa, &zpa, Region::Plenum);
    s.block(&hpb, &yrb, &zsb, &zpb, Region::Solid);
    s.block(&yrb, &topb, &zsc, &zpc, Region::Solid);
    s.block(&y0c, &hpc, &zpa, &ina, Region::Rib);
    s.block(&hpc, &yrc, &zpb, &inb, Region::Rib);
    s.block(&y0d, &nh, &ina, &outa, Region::Solid);
    s.block(&nh, &nt, &inb, &outb, Region::Solid);
    s.block(&yrc, &outc, &zpc, &nt, Region::Solid);
    s
}

/// Where the clamp ends across the width: the outermost line of constant z of the section's
/// blocks (the septum's and the plenum's walls) within the clamp's half-width, so that every
/// refinement clamps the same region (see the module documentation).
pub fn clamp_edge_z_m(dims: &ModuleDimensions) -> f64 {
    [0.0, dims.septum_half_thickness_m, dims.plenum_outer_z_m]
        .into_iter()
        .filter(|&z| z <= dims.clamp_half_width_m + 1e-12)
        .fold(0.0, f64::max)
}

/// The structured layout of a level: the section, the x planes and the classification of
/// every structured cell (element `e` along x, quad `q`: index `e·n_quads + q`).
struct Layout {
    sec: Section,
    xs: Vec<f64>,
    kinds: Vec<XKind>,
    void: Vec<bool>,
    tag: Vec<CellTag>,
}

fn layout(dims: &ModuleDimensions, k: usize) -> Layout {
    let mut sec = quarter(dims, k);
    sec.mirror(0);
    sec.mirror(1);
    sec.orient();
    let nq = sec.quads.len();

    // x planes and element kinds.
    let mut xs = vec![0.0];
    let mut kinds = Vec::new();
    for (x0, x1, kind) in x_intervals(dims) {
        for e in 1..=k {
            xs.push(if e == k { x1 } else { x0 + (x1 - x0) * e as f64 / k as f64 });
            kinds.push(kind);
        }
    }
    let n_el_x = kinds.len();

    // Classify every structured cell (element e along x, quad q).
    let (c0, c1) = dims.chamber_x_m();
    let cell_id = |e: usize, q: usize| e * nq + q;
    let mut void = vec![false; n_el_x * nq];
    let mut tag = vec![CellTag::Soft; n_el_x * nq];
    for e in 0..n_el_x {
        let xm = 0.5 * (xs[e] + xs[e + 1]);
        let in_chamber = xm > c0 && xm < c1;
        for q in 0..nq {
            let r = sec.regions[q];
            void[cell_id(e, q)] = (r == Region::Plenum && in_chamber) || (r == Region::Rib && kinds[e] == XKind::Slot);
            tag[cell_id(e, q)] = if r == Region::Septum {
                CellTag::Septum
            } else if kinds[e] == XKind::EndWall {
                CellTag::EndWall
            } else {
                CellTag::Soft
            };
        }
    }

    Layout { sec, xs, kinds, void, tag }
}

/// Node and element counts of the module mesh at a level, and its largest element edge.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize)]
pub struct LevelCounts {
    /// The refinement level.
    pub refine: u32,
    /// Nodes.
    pub n_fem_nodes: usize,
    /// Hexahedra.
    pub n_fem_elements: usize,
    /// Displacement unknowns (3 per node).
    pub n_fem_dofs: usize,
    /// The longest element edge (m).
    pub max_edge_m: f64,
}

/// Refuses a mesh whose estimated memory exceeds the budget, before it is built.
fn within_budget(est: &MeshEstimate, budget_bytes: f64) -> Result<(), GeometryError> {
    if est.bytes > budget_bytes {
        return Err(GeometryError::MeshTooLarge {
            level: est.level,
            n_nodes: est.n_nodes,
            needed_mib: est.bytes / 1048576.0,
            budget_mib: budget_bytes / 1048576.0,
        });
    }
    Ok(())
}

/// The counts of [`module_mesh`] at `level` without building the mesh.
///
/// # Errors
/// [`GeometryError::MeshTooLarge`] when the level exceeds the budget.
pub fn module_mesh_counts(
    dims: &ModuleDimensions,
    level: u32,
    budget_bytes: f64,
) -> Result<LevelCounts, GeometryError> {
    within_budget(&estimate_module_mesh(dims, level), budget_bytes)?;
    let Layout { sec, xs, kinds, void, .. } = layout(dims, 1 << level);
    let (n2, nq, n_el_x) = (sec.nodes.len(), sec.quads.len(), kinds.len());
    let mut n_nodes = 0;
    let mut used = vec![false; n2];
    for plane in 0..=n_el_x {
        used.fill(false);
        for e in [plane.checked_sub(1), Some(plane).filter(|&e| e < n_el_x)].into_iter().flatten() {
            for q in 0..nq {
                if !void[e * nq + q] {
                    for &n in &sec.quads[q] {
                        used[n] = true;
                    }
                }
            }
        }
        n_nodes += used.iter().filter(|&&u| u).count();
    }
    let n_cells = void.iter().filter(|&&v| !v).count();
    let mut max_edge: f64 = xs.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    for q in &sec.quads {
        for k in 0..4 {
            let (a, b) = (sec.nodes[q[k]], sec.nodes[q[(k + 1) % 4]]);
            max_edge = max_edge.max(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt());
        }
    }
    Ok(LevelCounts {
        refine: level,
        n_fem_nodes: n_nodes,
        n_fem_elements: n_cells,
        n_fem_dofs: 3 * n_nodes,
        max_edge_m: max_edge,
    })
}

/// Builds the module mesh at refinement level `level`, refusing levels whose estimated memory
/// exceeds `budget_bytes`.
///
/// # Errors
/// [`GeometryError::MeshTooLarge`] (checked before allocating); [`GeometryError::InvalidMesh`]
/// if a hexahedron comes out inverted (dimensions that do not fit the section).
pub fn module_mesh(dims: &ModuleDimensions, level: u32, budget_bytes: f64) -> Result<HexMesh, GeometryError> {
    module_mesh_with_fill(dims, level, budget_bytes, false)
}

/// As [`module_mesh`]; with `fill` the chamber cavities are also meshed, as
/// [`HexMesh::fill_cells`] (the structured void cells; solid cells, tags and facets are the
/// same as without).
///
/// # Errors
/// As [`module_mesh`].
pub fn module_mesh_with_fill(
    dims: &ModuleDimensions,
    level: u32,
    budget_bytes: f64,
    fill: bool,
) -> Result<HexMesh, GeometryError> {
    within_budget(&estimate_module_mesh(dims, level), budget_bytes)?;
    module_mesh_divided(dims, 1 << level, budget_bytes, fill)
}

/// As [`module_mesh_with_fill`] with `divisions` elements along every block edge, which need
/// not be a power of two: `divisions = 3` lies between levels 1 and 2, for mesh-convergence
/// studies with more than three meshes below a memory or time limit. A level `L` is
/// `divisions = 2^L`, and gives the same mesh.
///
/// # Errors
/// [`GeometryError::InvalidMesh`] for zero divisions; otherwise as [`module_mesh`] (the
/// budget error reports the level whose size the mesh reaches, rounded up).
pub fn module_mesh_divided(
    dims: &ModuleDimensions,
    divisions: usize,
    budget_bytes: f64,
    fill: bool,
) -> Result<HexMesh, GeometryError> {
    if divisions == 0 {
        return Err(GeometryError::InvalidMesh("a module mesh needs at least one division per block edge".into()));
    }
    let level = (divisions as f64).log2().ceil() as u32;
    within_budget(&estimate_divided(dims, level, divisions as f64), budget_bytes)?;
    let Layout { sec, xs, kinds, void, tag } = layout(dims, divisions);
    let (n2, nq, n_el_x) = (sec.nodes.len(), sec.quads.len(), kinds.len());
    let clamp_plane = xs.iter().position(|&x| (x - dims.clamp_x_m).abs() < 1e-12);
    let cell_id = |e: usize, q: usize| e * nq + q;

    // Structured node ids before compaction.
    let node_id = |plane: usize, n: usize| plane * n2 + n;
    let hex = |e: usize, q: usize| -> [usize; 8] {
        let c = sec.quads[q];
        std::array::from_fn(|i| if i < 4 { node_id(e, c[i]) } else { node_id(e + 1, c[i - 4]) })
    };

    // 2-D edge adjacency.
    let mut edges: HashMap<(usize, usize), Vec<(usize, usize)>> = HashMap::new();
    for (q, c) in sec.quads.iter().enumerate() {
        for le in 0..4 {
            let (a, b) = (c[le], c[(le + 1) % 4]);
            edges.entry((a.min(b), a.max(b))).or_default().push((q, le));
        }
    }
    let quad_centroid_z = |q: usize| sec.quads[q].iter().map(|&n| sec.nodes[n][1]).sum::<f64>() / 4.0;

    // Facets on structured ids, with their solid cell.
    let mut raw_facets: Vec<([usize; 4], usize, FacetTag)> = Vec::new();
    for e in 0..n_el_x {
        for q in 0..nq {
            if !void[cell_id(e, q)] {
                continue;
            }
            let chamber = if quad_centroid_z(q) < 0.0 { FacetTag::LeftChamber } else { FacetTag::RightChamber };
            // Along x.
            for (ne, top) in [(e.checked_sub(1), true), (Some(e + 1).filter(|&v| v < n_el_x), false)] {
                let ne = ne.ok_or_else(|| GeometryError::InvalidMesh("a chamber reaches the module's end".into()))?;
                if void[cell_id(ne, q)] {
                    continue;
                }
                let h = hex(ne, q);
                let nodes = if top { [h[4], h[5], h[6], h[7]] } else { [h[0], h[3], h[2], h[1]] };
                raw_facets.push((nodes, cell_id(ne, q), chamber));
            }
            // Across the section.
            let c = sec.quads[q];
            for le in 0..4 {
                let (a, b) = (c[le], c[(le + 1) % 4]);
                let other = edges[&(a.min(b), a.max(b))].iter().find(|&&(q2, _)| q2 != q).copied();
                let (q2, le2) =
                    other.ok_or_else(|| GeometryError::InvalidMesh("a chamber reaches the outer surface".into()))?;
                if void[cell_id(e, q2)] {
                    continue;
                }
                let h = hex(e, q2);
                let (i0, i1) = (le2, (le2 + 1) % 4);
                raw_facets.push(([h[i0], h[i1], h[i1 + 4], h[i0 + 4]], cell_id(e, q2), chamber));
            }
        }
    }
    if let Some(p) = clamp_plane.filter(|&p| p > 0) {
        let e = p - 1;
        let edge = clamp_edge_z_m(dims);
        for q in 0..nq {
            let clamp_ok = sec.quads[q].iter().all(|&n| sec.nodes[n][1].abs() <= edge + 1e-12);
            if clamp_ok && !void[cell_id(e, q)] {
                let h = hex(e, q);
                raw_facets.push(([h[4], h[5], h[6], h[7]], cell_id(e, q), FacetTag::Clamp));
            }
        }
    }

    // Compact: keep solid cells and the nodes they use.
    let mut new_cell = vec![usize::MAX; n_el_x * nq];
    let mut used = vec![false; (n_el_x + 1) * n2];
    let mut cells = Vec::new();
    let mut cell_tags = Vec::new();
    let mut fill_cells = Vec::new();
    for e in 0..n_el_x {
        for q in 0..nq {
            let id = cell_id(e, q);
            if void[id] {
                if fill {
                    let h = hex(e, q);
                    for &n in &h {
                        used[n] = true;
                    }
                    fill_cells.push(h);
                }
                continue;
            }
            let h = hex(e, q);
            for &n in &h {
                used[n] = true;
            }
            new_cell[id] = cells.len();
            cells.push(h);
            cell_tags.push(tag[id]);
        }
    }
    let mut new_node = vec![usize::MAX; used.len()];
    let mut nodes = Vec::new();
    for (id, &u) in used.iter().enumerate() {
        if u {
            new_node[id] = nodes.len();
            let (plane, n) = (id / n2, id % n2);
            let [y, z] = sec.nodes[n];
            nodes.push([xs[plane], y, z]);
        }
    }
    for c in cells.iter_mut().chain(fill_cells.iter_mut()) {
        for n in c.iter_mut() {
            *n = new_node[*n];
        }
    }
    let facets: Vec<TaggedFacet> = raw_facets
        .into_iter()
        .map(|(f, c, tag)| TaggedFacet { nodes: f.map(|n| new_node[n]), cell: new_cell[c], tag })
        .collect();
    let mut clamp_nodes: Vec<usize> =
        facets.iter().filter(|f| f.tag == FacetTag::Clamp).flat_map(|f| f.nodes).collect();
    clamp_nodes.sort_unstable();
    clamp_nodes.dedup();
    let mesh = HexMesh { nodes, cells, cell_tags, facets, clamp_nodes, fill_cells, divisions };
    let (worst, cell) = mesh.min_corner_jacobian();
    if worst.is_nan() || worst <= 0.0 {
        return Err(GeometryError::InvalidMesh(format!(
            "cell {cell} is inverted or degenerate (scaled corner Jacobian {worst:.3e})"
        )));
    }
    Ok(mesh)
}

impl HexMesh {
    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }

    /// Number of cells.
    pub fn n_cells(&self) -> usize {
        self.cells.len()
    }

    /// Displacement unknowns of a vector field on the nodes (3 per node).
    pub fn n_dofs(&self) -> usize {
        3 * self.nodes.len()
    }

    /// The smallest scaled corner Jacobian over all cells (det of the three edge vectors at a
    /// corner divided by their lengths; 1 for a cube) and the cell where it occurs.
    pub fn min_corner_jacobian(&self) -> (f64, usize) {
        self.min_corner_jacobian_at(&self.nodes)
    }

    /// As [`min_corner_jacobian`](Self::min_corner_jacobian) for other node positions.
    pub fn min_corner_jacobian_at(&self, x: &[[f64; 3]]) -> (f64, usize) {
        // For each corner: its three neighbours along the hex edges, in right-handed order.
        const NB: [[usize; 3]; 8] =
            [[1, 3, 4], [2, 0, 5], [3, 1, 6], [0, 2, 7], [7, 5, 0], [4, 6, 1], [5, 7, 2], [6, 4, 3]];
        let mut worst = (f64::INFINITY, 0);
        for (c, h) in self.cells.iter().enumerate() {
            for (k, nb) in NB.iter().enumerate() {
                let o = x[h[k]];
                let e: [[f64; 3]; 3] = std::array::from_fn(|i| {
                    let p = x[h[nb[i]]];
                    [p[0] - o[0], p[1] - o[1], p[2] - o[2]]
                });
                let len: f64 = e.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).product();
                let det = super::bspline::det3(e) / len;
                if det < worst.0 {
                    worst = (det, c);
                }
            }
        }
        worst
    }

    /// Total volume of the cells at node positions `x` (m³), by 2×2×2 Gauss quadrature of the
    /// trilinear map (exact for trilinear hexahedra).
    pub fn volume_m3_at(&self, x: &[[f64; 3]]) -> f64 {
        let g = 0.5 / 3f64.sqrt();
        let pts = [0.5 - g, 0.5 + g];
        let corner = [
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [1., 0., 1.],
            [1., 1., 1.],
            [0., 1., 1.],
        ];
        // VTK hex: local (r, s, t) with node 0 at (0,0,0), 1 (1,0,0), 2 (1,1,0), 3 (0,1,0), 4..7 at t = 1.
        let mut total = 0.0;
        for h in &self.cells {
            for &r in &pts {
                for &s in &pts {
                    for &t in &pts {
                        let mut j = [[0.0; 3]; 3];
                        for (n, c) in corner.iter().enumerate() {
                            let f = |a: f64, ca: f64| if ca == 1.0 { a } else { 1.0 - a };
                            let df = |ca: f64| if ca == 1.0 { 1.0 } else { -1.0 };
                            let dn = [
                                df(c[0]) * f(s, c[1]) * f(t, c[2]),
                                f(r, c[0]) * df(c[1]) * f(t, c[2]),
                                f(r, c[0]) * f(s, c[1]) * df(c[2]),
                            ];
                            let p = x[h[n]];
                            for a in 0..3 {
                                for d in 0..3 {
                                    j[a][d] += dn[a] * p[d];
                                }
                            }
                        }
                        total += 0.125 * super::bspline::det3(j);
                    }
                }
            }
        }
        total
    }

    /// The volume enclosed by the facets with `tag` at node positions `x` (m³): `−⅓ Σ ∫ x·n dA`
    /// with `n` into the chamber (each bilinear facet integrated exactly as two triangles of
    /// the same boundary would not be: the flux of `x` through a bilinear quad equals that
    /// through its two triangles (a, b, c) and (a, c, d) only when planar, so the quad is split
    /// along both diagonals and averaged, which is exact for the bilinear patch).
    pub fn enclosed_volume_m3_at(&self, x: &[[f64; 3]], tag: FacetTag) -> f64 {
        let tet = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| -> f64 { super::bspline::det3([a, b, c]) / 6.0 };
        -self
            .facets
            .iter()
            .filter(|f| f.tag == tag)
            .map(|f| {
                let [a, b, c, d] = f.nodes.map(|n| x[n]);
                0.5 * (tet(a, b, c) + tet(a, c, d) + tet(a, b, d) + tet(b, c, d))
            })
            .sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    }

    fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }

    #[test]
    fn facet_flux_volume_is_exact_for_a_warped_hexahedron() {
        // One trilinear cell with non-planar faces: its volume from the six outward faces
        // (the facet formula with the sign flipped) equals the Gauss volume.
        let nodes = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.1, 0.0],
            [1.2, 1.1, 0.2],
            [0.1, 0.9, -0.1],
            [0.0, 0.1, 1.0],
            [0.9, 0.0, 1.3],
            [1.1, 1.0, 1.1],
            [-0.1, 1.2, 0.9],
        ];
        let faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]];
        let mesh = HexMesh {
            nodes: nodes.clone(),
            cells: vec![[0, 1, 2, 3, 4, 5, 6, 7]],
            cell_tags: vec![CellTag::Soft],
            facets: faces.iter().map(|&f| TaggedFacet { nodes: f, cell: 0, tag: FacetTag::LeftChamber }).collect(),
            clamp_nodes: vec![],
            fill_cells: vec![],
            divisions: 1,
        };
        let v = mesh.volume_m3_at(&nodes);
        // Outward faces of the cell are "into the chamber" facets of a cavity with volume −V.
        let flux = mesh.enclosed_volume_m3_at(&nodes, FacetTag::LeftChamber);
        assert!((flux + v).abs() < 1e-14, "{flux} vs {v}");
        assert!(mesh.min_corner_jacobian().0 > 0.0);
    }

    #[test]
    fn facets_are_closed_oriented_and_tagged() {
        let d = ModuleDimensions::default();
        let m = module_mesh(&d, 1, DEFAULT_MESH_BUDGET_BYTES).unwrap();
        for tag in [FacetTag::LeftChamber, FacetTag::RightChamber] {
            // Closed: the area vectors sum to zero; every facet lies on the chamber's side.
            let mut sum = [0.0; 3];
            let mut area = 0.0;
            for f in m.facets.iter().filter(|f| f.tag == tag) {
                let x = f.nodes.map(|n| m.nodes[n]);
                let n = cross(sub(x[2], x[0]), sub(x[3], x[1]));
                for k in 0..3 {
                    sum[k] += 0.5 * n[k];
                }
                area += 0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let zc: f64 = x.iter().map(|p| p[2]).sum::<f64>() / 4.0;
                assert_eq!(zc < 0.0, tag == FacetTag::LeftChamber);
                // Each facet is a face of its solid cell.
                let cell = m.cells[f.cell];
                assert!(f.nodes.iter().all(|n| cell.contains(n)));
                assert_ne!(m.cell_tags[f.cell], CellTag::EndWall);
            }
            assert!(sum.iter().all(|s| s.abs() < 1e-12 * area), "{sum:?} (area {area})");
            let v = m.enclosed_volume_m3_at(&m.nodes, tag);
            assert!(v > 0.0 && (v - d.chamber_volume_m3()).abs() < 0.01 * d.chamber_volume_m3(), "{v}");
        }
        // Clamp facets: on x = 40 mm, |z| ≤ 10 mm, normal +x, nodes listed.
        let clamp: Vec<_> = m.facets.iter().filter(|f| f.tag == FacetTag::Clamp).collect();
        assert!(!clamp.is_empty());
        for f in &clamp {
            let x = f.nodes.map(|n| m.nodes[n]);
            assert!(x.iter().all(|p| (p[0] - 0.04).abs() < 1e-15 && p[2].abs() <= 0.01 + 1e-12));
            assert!(cross(sub(x[2], x[0]), sub(x[3], x[1]))[0] > 0.0);
        }
        assert!(m.clamp_nodes.iter().all(|&n| (m.nodes[n][0] - 0.04).abs() < 1e-15));
        // Cell tags follow their definitions.
        for (c, t) in m.cells.iter().zip(&m.cell_tags) {
            let centre: [f64; 3] = std::array::from_fn(|k| c.iter().map(|&n| m.nodes[n][k]).sum::<f64>() / 8.0);
            let septum = centre[2].abs() < d.septum_half_thickness_m;
            let end = centre[0] < d.stiff_end_wall_m || centre[0] > d.length_m - d.stiff_end_wall_m;
            assert_eq!(*t == CellTag::Septum, septum);
            assert_eq!(*t == CellTag::EndWall, end && !septum);
        }
        assert!(m.min_corner_jacobian().0 > 0.5);
    }

    #[test]
    fn counts_match_the_built_meshes_and_levels_halve_the_elements() {
        let d = ModuleDimensions::default();
        let mut last_edge = f64::INFINITY;
        for level in 0..=2 {
            let m = module_mesh(&d, level, DEFAULT_MESH_BUDGET_BYTES).unwrap();
            let c = module_mesh_counts(&d, level, DEFAULT_MESH_BUDGET_BYTES).unwrap();
            assert_eq!((c.n_fem_nodes, c.n_fem_elements, c.n_fem_dofs), (m.n_nodes(), m.n_cells(), m.n_dofs()));
            let est = estimate_module_mesh(&d, level);
            assert!(est.n_nodes >= m.n_nodes() as f64 && est.n_cells >= m.n_cells() as f64);
            assert!(c.max_edge_m < 0.6 * last_edge);
            last_edge = c.max_edge_m;
            if level > 0 {
                let prev = module_mesh_counts(&d, level - 1, DEFAULT_MESH_BUDGET_BYTES).unwrap();
                assert_eq!(c.n_fem_elements, 8 * prev.n_fem_elements);
            }
        }
        let c1 = module_mesh_counts(&d, 1, DEFAULT_MESH_BUDGET_BYTES).unwrap();
        let c2 = module_mesh_counts(&d, 2, DEFAULT_MESH_BUDGET_BYTES).unwrap();
        // The structure discipline's sizes: ~2e4 unknowns at the default, ~2e5 one level up.
        assert!((15_000..40_000).contains(&c1.n_fem_dofs), "{c1:?}");
        assert!((150_000..300_000).contains(&c2.n_fem_dofs), "{c2:?}");
        assert!(module_mesh_counts(&d, 9, DEFAULT_MESH_BUDGET_BYTES).is_err());
    }

    #[test]
    fn divided_meshes_match_the_levels_and_fill_in_between() {
        let d = ModuleDimensions::default();
        for (level, k) in [(0, 1), (1, 2)] {
            let by_level = module_mesh_with_fill(&d, level, DEFAULT_MESH_BUDGET_BYTES, true).unwrap();
            let divided = module_mesh_divided(&d, k, DEFAULT_MESH_BUDGET_BYTES, true).unwrap();
            assert_eq!(by_level.nodes, divided.nodes);
            assert_eq!(by_level.cells, divided.cells);
            assert_eq!(by_level.fill_cells, divided.fill_cells);
            assert_eq!(by_level.clamp_nodes, divided.clamp_nodes);
            assert_eq!(divided.divisions, k);
        }
        let m1 = module_mesh(&d, 0, DEFAULT_MESH_BUDGET_BYTES).unwrap();
        let m3 = module_mesh_divided(&d, 3, DEFAULT_MESH_BUDGET_BYTES, false).unwrap();
        // Three elements per block edge in all three directions: 27 cells for each coarse one.
        assert_eq!(m3.n_cells(), 27 * m1.n_cells());
        assert!(m3.min_corner_jacobian().0 > 0.3);
        // The same solid and chamber volumes to discretization accuracy.
        let (v1, v3) = (m1.volume_m3_at(&m1.nodes), m3.volume_m3_at(&m3.nodes));
        assert!((v3 - v1).abs() < 0.03 * v1, "{v1} vs {v3}");
        // Every refinement clamps the same region: out to the plenum's wall z = 8 mm.
        assert_eq!(clamp_edge_z_m(&d), d.plenum_outer_z_m);
        for k in 1..=4 {
            let m = module_mesh_divided(&d, k, DEFAULT_MESH_BUDGET_BYTES, false).unwrap();
            let widest = m.clamp_nodes.iter().map(|&n| m.nodes[n][2].abs()).fold(0.0, f64::max);
            let highest = m.clamp_nodes.iter().map(|&n| m.nodes[n][1].abs()).fold(0.0, f64::max);
            assert!((widest - d.plenum_outer_z_m).abs() < 1e-12, "{k} divisions: clamp to |z| = {widest}");
            assert!((highest - d.half_height_m()).abs() < 1e-9, "{k} divisions: clamp to |y| = {highest}");
        }
        let e = module_mesh_divided(&d, 0, DEFAULT_MESH_BUDGET_BYTES, false).unwrap_err();
        assert!(e.to_string().contains("at least one division"), "{e}");
        assert!(matches!(
            module_mesh_divided(&d, 300, DEFAULT_MESH_BUDGET_BYTES, false),
            Err(GeometryError::MeshTooLarge { level: 9, .. })
        ));
    }
}
