//! The actuator module as a structural problem, on the geometry model's hexahedral module
//! mesh ([`crate::geometry::module_mesh`]: chambers as voids, tagged cells and chamber
//! facets, the mid-plane clamp); the virtual bending experiment on it is `bending`.
//!
//! The bridge ([`hex_mesh_problem`]) maps:
//! - cells: [`CellTag::Soft`](crate::geometry::CellTag::Soft) → [`SOFT_REGION`], septum and end walls → [`STIFF_REGION`];
//! - chamber facets: the geometry orders them counter-clockwise seen from the chamber, so
//!   their normal points out of the solid into the cavity — the convention of
//!   [`PressureLoad`] — and they are used as they are: the z < 0 (left) chamber carries `+P`
//!   (`sign = +1`, inflated), the z > 0 (right) chamber `−P` (`sign = −1`, under vacuum), the
//!   paper's push–pull (reference study §3.1). Both are follower loads (Nanson's formula);
//!   each chamber surface is closed, so the tangent is symmetric;
//! - the clamp: every node of the clamp facets (x = 40 mm, |z| ≤ 10 mm) fixed in all three
//!   components.
//!
//! Sign (CLI.md): `+P` in the z < 0 chamber bends the module toward `+z`, a positive angle.
//!
//! Refinement `k` is the geometry's level: 0 gives 3789 unknowns, 1 (the default) 25 305,
//! 2 180 297 (≈ the paper's 2×10⁵); each level halves every element edge (free unknowns after
//! the clamp: 3690, 24 990, …).
//!
//! # Load limit (paper's baseline, locking-free element)
//! The push–pull module at the paper's baseline (neo-Hookean, `E_s = 0.22 MPa`) cannot be
//! carried to 45 kPa by this model, and the reason is the model, not the solver
//! (`examples/module_diagnose.rs`, level 0, 1 kPa steps):
//! - Without contact the vacuum (−P) chamber collapses — its volume change reaches
//!   −16.4 cm³ of 17.34 cm³ at 40 kPa — and the vacuum pulls its walls through each other,
//!   so an element inverts at 40.9 kPa. The third-medium fill ([`CONTACT_FILL`],
//!   [`BendingOptions::contact`]) stops this: the vacuum chamber then shrinks by only
//!   −10.4 cm³ at 41.6 kPa, and the angle at 40 kPa is 38.7° instead of 47.2°.
//! - With contact the inflated chamber sets the limit: its volume grows ever faster
//!   (+1.23, +1.44, +1.70, +2.11, +3.16 cm³ per kPa from 36 to 41 kPa, then +5.95 cm³ over
//!   the last 0.65 kPa), its skin bulging next to the clamp plane, and no state beyond
//!   41.65 kPa converges — the neo-Hookean inflation limit point, which pressure control
//!   cannot pass.
//! - A strain-stiffening law removes that limit point: Gent with `J_m = 10` (same `E_s`, `ν_s`)
//!   with contact carries 45 kPa at 37.96° on level 0.
//! - The level-1 mesh stops near 27 kPa whatever the law: 27.10 kPa neo-Hookean (40.7° at
//!   25 kPa; dV/dP of the inflated chamber rising from 1.25 to 2.61 cm³/kPa over 20–27 kPa) and
//!   27.61 kPa with Gent `J_m = 10` (37.5° at 25 kPa), Newton stagnating at `‖R‖ ≈ 3·10⁻³ N`
//!   with decrements of 10⁻⁸ J — a nearly singular tangent.
//! - The tangent's eigenvalues say why (`examples/module_tangent_modes.rs`: the four
//!   eigenvalues nearest zero by subspace inverse iteration with the `LBLᵀ` factor, level 1,
//!   neo-Hookean). The softest global mode (the free ends swinging) stays near 0.25 N/m from
//!   20 to 29.5 kPa. Without contact, at 29.59 kPa (the last converged state) one eigenvalue has
//!   fallen to 0.033 N/m: a smooth mode (non-affine share 0.001 per cell, as smooth as the
//!   displacement itself, so not an hourglass mode of the element) in the inflated chamber's
//!   skin at x = 40.4 mm, z = −18.5 mm, next to the clamp plane. With the growing chamber
//!   compliance this is a limit point of a local bulge: a property of the model at this
//!   resolution, which pressure control cannot pass. Without contact the state at 20 kPa even
//!   has a negative eigenvalue (−0.010 N/m, a mode in the vacuum chamber's skin at
//!   z = +18.5 mm by the clamp plane): the walls sucked in by the vacuum buckle, and that
//!   equilibrium is unstable (by 26 kPa the path has moved to a stable state and the negative
//!   eigenvalue is gone; the 20 kPa convergence study therefore uses contact). With contact the fill supports those walls, every eigenvalue at
//!   20, 26 and 27 kPa is positive, and at the 27.10 kPa stop the mode nearest zero
//!   (0.035 N/m) lies in the fill of the vacuum chamber (x = 58.9 mm), where the squeezed fill
//!   and the wall it holds lose stiffness together.
//!
//! The paper's model differed in its element: P1 tetrahedra lock at ν = 0.499, and full
//! integration ([`ElementKind::Hex8Full`], which locks the same way) carries 45 kPa at only
//! 4.76° on level 0; `E_s = 0.22 MPa` was calibrated with that locking present. Its load
//! stepping also returned the last converged state after ten sub-steps instead of failing
//! (reference study §3.1).

use super::error::EelError;
use crate::geometry::{DEFAULT_MESH_BUDGET_BYTES, FacetTag, HexMesh, ModuleDimensions, module_mesh};
use crate::structure::{
    CellShape, ElementKind, FemMesh, Material, MeshPart, PressureLoad, StructureError, StructureProblem,
};

/// The module's reference height (m): the body's mid-section height, 66.7 mm
/// ([`ModuleDimensions`]).
pub const MODULE_HEIGHT_M: f64 = 0.0667;
/// Module width (m): the body's mid-section width, 40.2 mm.
pub const MODULE_WIDTH_M: f64 = 0.0402;
/// Module length (m).
pub const MODULE_LENGTH_M: f64 = 0.080;

/// Regions of the module mesh.
pub const SOFT_REGION: u16 = 0;
/// The stiff (constraint-layer and end-wall) region.
pub const STIFF_REGION: u16 = 1;
/// The chamber cavities' contact fill (present when the mesh has
/// [`fill_cells`](HexMesh::fill_cells)), with [`CONTACT_FILL`] as its constant material.
pub const FILL_REGION: u16 = 2;

/// The third-medium contact fill of the chamber cavities: compressible neo-Hookean with
/// `E = 220 Pa` (10⁻³ of the baseline soft `E_s`) and `ν = 0.3`.
///
/// Why a filled cavity: under the push–pull vacuum the `−P` chamber collapses, and without
/// contact its walls pass through each other (see the module docs). A very soft compressible
/// solid meshed in the cavity (third-medium contact, Wriggers, Schröder & Auricchio 2013)
/// costs nothing while the walls are apart — its stress is 10⁻³ of the elastomer's at equal
/// strain — and its `−μ ln J + λ/2 (ln J)²` energy grows without bound as the cavity closes
/// (`J → 0`), so the walls cannot meet or cross. It needs no contact search, keeps the
/// residual smooth and the tangent symmetric, and its derivatives are the same element code's.
/// With `E = 220 Pa` and `λ/μ = 1.5` the fill's pressure `≈ −λ ln J / J` reaches 45 kPa at
/// `J ≈ 0.012`: the walls stop about 1 % of the gap apart. Before contact the fill resists the
/// vacuum chamber's shrinking a little (the level-0 angle at 5 kPa is 0.4 % below the
/// unfilled one).
pub const CONTACT_FILL: (Material, [f64; 2]) = (Material::NEO_HOOKEAN, [220.0, 0.3]);

/// The default refinement level of the module mesh (25 305 unknowns).
pub const DEFAULT_MODULE_LEVEL: usize = 1;

/// Highest refinement level accepted: a level-2 solve (180 297 unknowns) reached 13.8 GB
/// resident in its first pressure step before the out-of-memory killer stopped it (23 GB
/// machine, shared); level 3 would have ≈ 1.4×10⁶ unknowns.
pub const MAX_MODULE_LEVEL: usize = 2;

/// Most elements per block edge accepted between levels
/// ([`BendingOptions::divisions`]): 5 lies between levels 2 and 3, with about 3.5×10⁵
/// unknowns, for a fourth and fifth mesh in convergence studies.
pub const MAX_MODULE_DIVISIONS: usize = 5;

/// The structural problem on a geometry module mesh (see the module docs for the mapping),
/// with neo-Hookean materials in both regions and node coordinates as in `mesh`.
///
/// # Errors
/// [`StructureError::Mesh`] if `element` is not hexahedral, the mesh has no chamber facets on
/// either side or no clamp nodes.
pub fn hex_mesh_problem(mesh: &HexMesh, element: ElementKind) -> Result<StructureProblem, StructureError> {
    if element.shape() != CellShape::Hex8 {
        return Err(StructureError::mesh(
            MeshPart::Inputs("module"),
            format!("the module mesh is hexahedral, element {element} needs {:?} cells", element.shape()),
        ));
    }
    let cells: Vec<u32> = mesh.cells.iter().chain(&mesh.fill_cells).flatten().map(|&n| n as u32).collect();
    let regions = mesh
        .cell_tags
        .iter()
        .map(|t| if t.is_stiff() { STIFF_REGION } else { SOFT_REGION })
        .chain(mesh.fill_cells.iter().map(|_| FILL_REGION))
        .collect();
    let fem = FemMesh { nodes_m: mesh.nodes.clone(), shape: CellShape::Hex8, cells, regions };
    let facets = |tag: FacetTag| -> Vec<Vec<u32>> {
        mesh.facets.iter().filter(|f| f.tag == tag).map(|f| f.nodes.iter().map(|&n| n as u32).collect()).collect()
    };
    let (left, right) = (facets(FacetTag::LeftChamber), facets(FacetTag::RightChamber));
    if left.is_empty() || right.is_empty() || mesh.clamp_nodes.is_empty() {
        return Err(StructureError::mesh(
            MeshPart::Inputs("module"),
            format!(
                "the mesh has {} left-chamber facets, {} right-chamber facets and {} clamp nodes; all are needed",
                left.len(),
                right.len(),
                mesh.clamp_nodes.len()
            ),
        ));
    }
    Ok(StructureProblem {
        mesh: fem,
        element,
        materials: vec![Material::NEO_HOOKEAN, Material::NEO_HOOKEAN],
        constant_materials: if mesh.fill_cells.is_empty() {
            vec![]
        } else {
            vec![(CONTACT_FILL.0, CONTACT_FILL.1.to_vec())]
        },
        loads: vec![
            PressureLoad { name: "left_chamber".into(), facets: left, sign: 1.0, follower: true },
            PressureLoad { name: "right_chamber".into(), facets: right, sign: -1.0, follower: true },
        ],
        clamped_nodes: mesh.clamp_nodes.iter().map(|&n| n as u32).collect(),
        fixed_dofs: vec![],
    })
}

/// The geometry model's module mesh at level `k` (baseline dimensions).
///
/// # Errors
/// [`StructureError::Mesh`] for a level above [`MAX_MODULE_LEVEL`]; geometry errors.
pub fn module_hex_mesh(k: usize) -> Result<HexMesh, EelError> {
    if k > MAX_MODULE_LEVEL {
        return Err(StructureError::mesh(
            MeshPart::Inputs("module"),
            format!("refinement level {k} is above {MAX_MODULE_LEVEL}"),
        )
        .into());
    }
    Ok(module_mesh(&ModuleDimensions::default(), k as u32, DEFAULT_MESH_BUDGET_BYTES)?)
}

/// Builds the module problem on the geometry's module mesh at refinement level `k` with
/// height `height_m`: the baseline mesh with its y coordinates scaled by
/// `height_m / MODULE_HEIGHT_M` (chambers and skin scale with it). The design path that moves
/// the mesh with the geometry model (height through the nested solve, width deltas through
/// the FFD) is [`module_design_graph`](super::module_design_graph).
///
/// # Errors
/// [`StructureError::Mesh`] for a non-positive height, a level above [`MAX_MODULE_LEVEL`] or
/// a non-hexahedral element.
pub fn module_problem(k: usize, height_m: f64, element: ElementKind) -> Result<StructureProblem, EelError> {
    if !(height_m > 0.0 && height_m.is_finite()) {
        return Err(StructureError::mesh(
            MeshPart::Inputs("module"),
            format!("needs a positive height, got {height_m} m"),
        )
        .into());
    }
    let mut problem = hex_mesh_problem(&module_hex_mesh(k)?, element)?;
    let scale_y = height_m / MODULE_HEIGHT_M;
    if scale_y != 1.0 {
        for x in &mut problem.mesh.nodes_m {
            x[1] *= scale_y;
        }
    }
    Ok(problem)
}

/// The paper's baseline parameters: soft `(E, ν) = (0.22 MPa, 0.499)`, stiff `(3.7 MPa, 0.12)`.
pub fn baseline_parameters() -> Vec<Vec<f64>> {
    vec![vec![0.22e6, 0.499], vec![3.7e6, 0.12]]
}
