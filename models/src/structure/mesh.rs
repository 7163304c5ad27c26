//! The finite-element problem description: mesh, regions, pressure loads and clamps, and a
//! structured box mesh for verification and benchmarks.

use super::element::{CellShape, ElementKind};
use super::material::Material;
use super::{MeshPart, StructureError};

/// A mesh of one cell shape: node coordinates (m), cells (node indices, VTK order) and a
/// region index per cell (selecting the material).
#[derive(Clone, Debug, PartialEq)]
pub struct FemMesh {
    /// Reference node coordinates (m).
    pub nodes_m: Vec<[f64; 3]>,
    /// The cell shape.
    pub shape: CellShape,
    /// Cell node indices, `shape.n_nodes()` per cell.
    pub cells: Vec<u32>,
    /// Region of each cell (an index into the problem's materials).
    pub regions: Vec<u16>,
}

impl FemMesh {
    /// Number of cells.
    pub fn n_cells(&self) -> usize {
        self.cells.len() / self.shape.n_nodes()
    }
    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.nodes_m.len()
    }
    /// Node indices of cell `c`.
    pub fn cell(&self, c: usize) -> &[u32] {
        let n = self.shape.n_nodes();
        &self.cells[n * c..n * (c + 1)]
    }

    /// The outward-oriented faces (node lists; triangles use three) of the cells for which
    /// `select(face centroid)` holds, on the mesh boundary or not.
    pub fn faces_where(&self, select: impl Fn([f64; 3]) -> bool) -> Vec<Vec<u32>> {
        let mut out = Vec::new();
        let m = self.shape.face_nodes();
        for c in 0..self.n_cells() {
            let cell = self.cell(c);
            for face in self.shape.faces() {
                let nodes: Vec<u32> = face[..m].iter().map(|&a| cell[a]).collect();
                let mut centroid = [0.0; 3];
                for &n in &nodes {
                    for (i, ci) in centroid.iter_mut().enumerate() {
                        *ci += self.nodes_m[n as usize][i] / m as f64;
                    }
                }
                if select(centroid) {
                    out.push(nodes);
                }
            }
        }
        out
    }

    /// Indices of the nodes for which `select(x)` holds.
    pub fn nodes_where(&self, select: impl Fn([f64; 3]) -> bool) -> Vec<u32> {
        (0..self.nodes_m.len() as u32).filter(|&n| select(self.nodes_m[n as usize])).collect()
    }
}

/// A structured hexahedral mesh of the box `[0, lx] × [0, ly] × [0, lz]` (m) with
/// `nx × ny × nz` cells, nodes numbered x fastest, then y, then z; all cells in region 0.
///
/// # Panics
/// If a count is zero (a caller bug).
#[track_caller]
pub fn box_mesh(lengths_m: [f64; 3], counts: [usize; 3]) -> FemMesh {
    let [nx, ny, nz] = counts;
    assert!(nx > 0 && ny > 0 && nz > 0, "box_mesh: cell counts must be positive, got {counts:?}");
    let mut nodes_m = Vec::with_capacity((nx + 1) * (ny + 1) * (nz + 1));
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                nodes_m.push([
                    lengths_m[0] * i as f64 / nx as f64,
                    lengths_m[1] * j as f64 / ny as f64,
                    lengths_m[2] * k as f64 / nz as f64,
                ]);
            }
        }
    }
    let id = |i: usize, j: usize, k: usize| (i + (nx + 1) * (j + (ny + 1) * k)) as u32;
    let mut cells = Vec::with_capacity(8 * nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                cells.extend_from_slice(&[
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ]);
            }
        }
    }
    FemMesh { nodes_m, shape: CellShape::Hex8, cells, regions: vec![0; nx * ny * nz] }
}

/// A pressure `p = sign · P` on a set of facets, `P` being the problem's pressure input.
///
/// The facets are oriented with their normal pointing out of the solid (for a chamber: into
/// the cavity), so a positive `p` pushes on the solid: a chamber with `sign = +1` is inflated
/// by `P`, one with `sign = −1` is under the vacuum `−P` (the paper's push–pull).
#[derive(Clone, Debug, PartialEq)]
pub struct PressureLoad {
    /// A name for outputs (`left_chamber`, `top`).
    pub name: String,
    /// Facet node lists (3 or 4 nodes, counter-clockwise seen from outside the solid).
    pub facets: Vec<Vec<u32>>,
    /// `+1` or `−1` (dimensionless).
    pub sign: f64,
    /// Follower load on the deformed normal (Nanson, `J F⁻ᵀ N dA`); otherwise a dead load on
    /// the reference normal and area.
    pub follower: bool,
}

/// A structural problem: mesh, element, materials per region, loads and clamps.
#[derive(Clone, Debug)]
pub struct StructureProblem {
    /// The mesh.
    pub mesh: FemMesh,
    /// The element technology (its shape must match the mesh).
    pub element: ElementKind,
    /// One material per region whose parameters are inputs (regions `0..materials.len()`).
    pub materials: Vec<Material>,
    /// Materials with constant parameters for the regions after those (`materials.len() + k`
    /// takes `constant_materials[k]`): not inputs, no parameter derivatives — the module's
    /// third-medium contact fill is one.
    pub constant_materials: Vec<(Material, Vec<f64>)>,
    /// Pressure loads.
    pub loads: Vec<PressureLoad>,
    /// Nodes with all three displacement components fixed at zero.
    pub clamped_nodes: Vec<u32>,
    /// Further single displacement components fixed at zero, as full dof indices
    /// `3·node + component` (rollers, symmetry planes).
    pub fixed_dofs: Vec<u32>,
}

impl StructureProblem {
    /// Checks the problem's consistency.
    ///
    /// # Errors
    /// [`StructureError::Mesh`] naming what is wrong.
    pub fn validate(&self) -> Result<(), StructureError> {
        let m = &self.mesh;
        if self.element.shape() != m.shape {
            return Err(StructureError::mesh(
                MeshPart::Problem,
                format!("element {} needs {:?} cells, the mesh has {:?}", self.element, self.element.shape(), m.shape),
            ));
        }
        let n = m.nodes_m.len() as u32;
        if !m.cells.len().is_multiple_of(m.shape.n_nodes()) || m.regions.len() != m.n_cells() {
            return Err(StructureError::mesh(MeshPart::Problem, "cell and region arrays have inconsistent lengths"));
        }
        if let Some(k) = m.cells.iter().position(|&c| c >= n) {
            let cell = k / m.shape.n_nodes();
            return Err(StructureError::mesh(MeshPart::Cell(cell), format!("refers to node {} of {n}", m.cells[k])));
        }
        let n_regions = self.materials.len() + self.constant_materials.len();
        if let Some(c) = m.regions.iter().position(|&r| r as usize >= n_regions) {
            return Err(StructureError::mesh(
                MeshPart::Region(m.regions[c] as usize),
                format!("has no material ({n_regions} given; used by cell {c})"),
            ));
        }
        for (k, (material, params)) in self.constant_materials.iter().enumerate() {
            material.validate(params).map_err(|e| {
                StructureError::mesh(MeshPart::Region(self.materials.len() + k), format!("constant material: {e}"))
            })?;
        }
        if let Some(node) = m.nodes_m.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
            return Err(StructureError::mesh(
                MeshPart::Node(node),
                format!("node coordinates must be finite, got {:?} m", m.nodes_m[node]),
            ));
        }
        for load in &self.loads {
            for f in &load.facets {
                if !(f.len() == 3 || f.len() == 4) || f.iter().any(|&v| v >= n) {
                    return Err(StructureError::mesh(
                        MeshPart::Load(load.name.clone()),
                        format!("a facet has {} nodes or an unknown node ({f:?} of {n})", f.len()),
                    ));
                }
            }
            if load.sign != 1.0 && load.sign != -1.0 {
                return Err(StructureError::mesh(
                    MeshPart::Load(load.name.clone()),
                    format!("sign must be +1 or -1, got {}", load.sign),
                ));
            }
        }
        if let Some(&bad) = self.fixed_dofs.iter().find(|&&d| d >= 3 * n) {
            return Err(StructureError::mesh(
                MeshPart::Dof(bad as usize),
                format!("fixed, but the mesh has {} dofs", 3 * n),
            ));
        }
        if let Some(&bad) = self.clamped_nodes.iter().find(|&&c| c >= n) {
            return Err(StructureError::mesh(
                MeshPart::Node(bad as usize),
                format!("clamped, but the mesh has {n} nodes"),
            ));
        }
        Ok(())
    }
}
