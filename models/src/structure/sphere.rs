//! A hexahedral mesh of one octant of a thick-walled hollow sphere (`x, y, z ≥ 0`,
//! `A ≤ |X| ≤ B`) with symmetry rollers on the three coordinate planes and a follower pressure
//! on the cavity wall: the inflated-sphere verification problem (issue 6).
//!
//! The octant of the unit sphere is the radial projection of the three faces of the unit cube
//! that meet at `(1, 1, 1)` (a "cubed sphere"), each an `n_arc × n_arc` grid with equiangular
//! spacing (cube coordinate `tan(π/4 · k/n_arc)`), so the three symmetry planes are meshed
//! exactly and no cell degenerates. Radially the `n_radial` layers are spaced geometrically,
//! `R_k = A (B/A)^{k/n_radial}`, which keeps the cells' aspect ratio the same through the wall.

use super::element::{CellShape, ElementKind};
use super::material::Material;
use super::mesh::{FemMesh, PressureLoad, StructureProblem};
use super::{MeshPart, StructureError};
use std::collections::HashMap;
use std::f64::consts::FRAC_PI_4;

/// The inflated sphere octant: inner radius `inner_radius_m`, outer radius `outer_radius_m`,
/// `n_arc × n_arc` cells on each of the three patches of a spherical layer and `n_radial`
/// layers; one region (neo-Hookean), the load `cavity` (sign +1, follower: the pump pressure
/// inflates the cavity) on the inner surface, and rollers (`u·e_i = 0` on `X_i = 0`) on the
/// symmetry planes. Nodes are numbered layer by layer from the cavity outward, so nodes
/// `0..n_arc_nodes` (`3 n_arc² + 3 n_arc + 1` of them) lie on the cavity wall.
///
/// # Errors
/// [`StructureError::Mesh`] unless `0 < inner_radius_m < outer_radius_m` (finite), both counts
/// are positive and `element` is hexahedral.
pub fn sphere_octant_problem(
    inner_radius_m: f64,
    outer_radius_m: f64,
    n_arc: usize,
    n_radial: usize,
    element: ElementKind,
) -> Result<StructureProblem, StructureError> {
    if !(inner_radius_m > 0.0 && outer_radius_m > inner_radius_m && outer_radius_m.is_finite()) {
        return Err(StructureError::mesh(
            MeshPart::Inputs("sphere"),
            format!("needs 0 < inner radius < outer radius, got {inner_radius_m} m and {outer_radius_m} m"),
        ));
    }
    if n_arc == 0 || n_radial == 0 {
        return Err(StructureError::mesh(
            MeshPart::Inputs("sphere"),
            format!("cell counts must be positive, got {n_arc} and {n_radial}"),
        ));
    }
    if element.shape() != CellShape::Hex8 {
        return Err(StructureError::mesh(
            MeshPart::Inputs("sphere"),
            format!("the mesh is hexahedral, {element} needs {:?}", element.shape()),
        ));
    }
    let n = n_arc;
    // Surface grid: integer cube points (i, j, k) ∈ [0, n]³ with max = n, each a direction.
    let mut surface: Vec<[usize; 3]> = Vec::new();
    let mut index: HashMap<[usize; 3], u32> = HashMap::new();
    let mut id = |p: [usize; 3]| -> u32 {
        *index.entry(p).or_insert_with(|| {
            surface.push(p);
            (surface.len() - 1) as u32
        })
    };
    // Quadrilaterals counter-clockwise seen from outside the sphere (s × t radially outward).
    let mut quads: Vec<[u32; 4]> = Vec::with_capacity(3 * n * n);
    for a in 0..n {
        for b in 0..n {
            // Face x = 1: s along y, t along z.
            quads.push([id([n, a, b]), id([n, a + 1, b]), id([n, a + 1, b + 1]), id([n, a, b + 1])]);
            // Face y = 1: s along z, t along x.
            quads.push([id([b, n, a]), id([b, n, a + 1]), id([b + 1, n, a + 1]), id([b + 1, n, a])]);
            // Face z = 1: s along x, t along y.
            quads.push([id([a, b, n]), id([a + 1, b, n]), id([a + 1, b + 1, n]), id([a, b + 1, n])]);
        }
    }
    let n_surface = surface.len();
    // Equiangular cube coordinate; tan(0) = 0 exactly, so the symmetry planes are exact.
    let cube = |k: usize| (FRAC_PI_4 * k as f64 / n as f64).tan();
    let directions: Vec<[f64; 3]> = surface
        .iter()
        .map(|p| {
            let v = [cube(p[0]), cube(p[1]), cube(p[2])];
            let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / len, v[1] / len, v[2] / len]
        })
        .collect();
    let ratio = outer_radius_m / inner_radius_m;
    let mut nodes_m = Vec::with_capacity(n_surface * (n_radial + 1));
    for l in 0..=n_radial {
        let r = if l == n_radial { outer_radius_m } else { inner_radius_m * ratio.powf(l as f64 / n_radial as f64) };
        nodes_m.extend(directions.iter().map(|d| [r * d[0], r * d[1], r * d[2]]));
    }
    let at = |l: usize, s: u32| (l * n_surface) as u32 + s;
    let mut cells = Vec::with_capacity(8 * quads.len() * n_radial);
    for l in 0..n_radial {
        for q in &quads {
            // VTK order: the inner quad (0–3, counter-clockwise seen from the outer one), then
            // the outer quad above it.
            cells.extend(q.iter().map(|&s| at(l, s)));
            cells.extend(q.iter().map(|&s| at(l + 1, s)));
        }
    }
    let n_cells = quads.len() * n_radial;
    let mesh = FemMesh { nodes_m, shape: CellShape::Hex8, cells, regions: vec![0; n_cells] };
    // The cavity wall: face 0 (`[0, 3, 2, 1]`, outward from the solid into the cavity) of the
    // innermost layer.
    let face = CellShape::Hex8.faces()[0];
    let cavity: Vec<Vec<u32>> = (0..quads.len())
        .map(|c| {
            let cell = mesh.cell(c);
            face.iter().map(|&k| cell[k]).collect()
        })
        .collect();
    let mut fixed_dofs = Vec::new();
    for (node, x) in mesh.nodes_m.iter().enumerate() {
        for (axis, &xi) in x.iter().enumerate() {
            if xi == 0.0 {
                fixed_dofs.push(3 * node as u32 + axis as u32);
            }
        }
    }
    Ok(StructureProblem {
        mesh,
        element,
        materials: vec![Material::NEO_HOOKEAN],
        constant_materials: vec![],
        loads: vec![PressureLoad { name: "cavity".into(), facets: cavity, sign: 1.0, follower: true }],
        clamped_nodes: vec![],
        fixed_dofs,
    })
}

/// The number of nodes on one spherical layer of [`sphere_octant_problem`] with `n_arc`
/// cells per patch side: `3 n_arc² + 3 n_arc + 1`.
pub fn sphere_layer_nodes(n_arc: usize) -> usize {
    3 * n_arc * n_arc + 3 * n_arc + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `det(∂x/∂ξ)` at each corner of each cell (the triple product of its three edges).
    fn corner_jacobians(mesh: &FemMesh) -> Vec<f64> {
        // Corner a's neighbours along ξ, η, ζ (VTK order) and the sign of each direction.
        const NB: [[usize; 3]; 8] =
            [[1, 3, 4], [0, 2, 5], [3, 1, 6], [2, 0, 7], [5, 7, 0], [4, 6, 1], [7, 5, 2], [6, 4, 3]];
        const SG: [[f64; 3]; 8] = [
            [1.0, 1.0, 1.0],
            [-1.0, 1.0, 1.0],
            [-1.0, -1.0, 1.0],
            [1.0, -1.0, 1.0],
            [1.0, 1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, -1.0],
            [1.0, -1.0, -1.0],
        ];
        let mut out = Vec::new();
        for c in 0..mesh.n_cells() {
            let cell = mesh.cell(c);
            let x = |k: usize| nalgebra::Vector3::from(mesh.nodes_m[cell[k] as usize]);
            for a in 0..8 {
                let e: Vec<_> = (0..3).map(|d| (x(NB[a][d]) - x(a)) * SG[a][d]).collect();
                out.push(e[0].cross(&e[1]).dot(&e[2]));
            }
        }
        out
    }

    #[test]
    fn octant_mesh_has_positive_cells_exact_symmetry_planes_and_an_inward_cavity_load() {
        let (a, b) = (0.01, 0.02);
        for (n_arc, n_radial) in [(1, 1), (3, 2), (4, 4)] {
            let p = sphere_octant_problem(a, b, n_arc, n_radial, ElementKind::Hex8MeanDilatation).unwrap();
            p.validate().unwrap();
            let m = &p.mesh;
            assert_eq!(m.n_cells(), 3 * n_arc * n_arc * n_radial);
            assert_eq!(m.n_nodes(), sphere_layer_nodes(n_arc) * (n_radial + 1));
            assert!(corner_jacobians(m).iter().all(|&j| j > 0.0), "inverted corner at {n_arc}x{n_radial}");
            for (k, x) in m.nodes_m.iter().enumerate() {
                let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                assert!(x.iter().all(|&v| v >= 0.0) && r > a * (1.0 - 1e-12) && r < b * (1.0 + 1e-12));
                if k < sphere_layer_nodes(n_arc) {
                    assert!((r - a).abs() < 1e-15, "node {k} should be on the cavity wall");
                }
            }
            // Each node on a symmetry plane has that component fixed, and only those.
            let on_planes: usize = m.nodes_m.iter().map(|x| x.iter().filter(|&&v| v == 0.0).count()).sum();
            assert_eq!(p.fixed_dofs.len(), on_planes);
            assert_eq!(on_planes, 3 * (n_radial + 1) * (2 * n_arc + 1));
            // Cavity facets: n·x < 0 (the outward normal of the solid points into the cavity),
            // and their projected areas add up to the octant's share of the cavity wall.
            let load = &p.loads[0];
            assert_eq!(load.facets.len(), 3 * n_arc * n_arc);
            let mut area = 0.0;
            for f in &load.facets {
                let x: Vec<nalgebra::Vector3<f64>> =
                    f.iter().map(|&k| nalgebra::Vector3::from(m.nodes_m[k as usize])).collect();
                let normal = (x[2] - x[0]).cross(&(x[3] - x[1])) * 0.5;
                let centre = (x[0] + x[1] + x[2] + x[3]) * 0.25;
                assert!(normal.dot(&centre) < 0.0, "cavity facet points out of the cavity");
                area += normal.norm();
            }
            let exact = 0.5 * std::f64::consts::PI * a * a;
            assert!(area < exact && area > 0.6 * exact, "cavity area {area} vs {exact}");
        }
        assert!(sphere_octant_problem(0.02, 0.01, 2, 2, ElementKind::Hex8MeanDilatation).is_err());
        assert!(sphere_octant_problem(0.01, 0.02, 0, 2, ElementKind::Hex8MeanDilatation).is_err());
        assert!(sphere_octant_problem(0.01, 0.02, 2, 2, ElementKind::Tet4).is_err());
    }
}
