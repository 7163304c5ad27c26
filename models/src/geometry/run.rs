//! One geometry evaluation for a design, as `anguilla geometry` reports it (CLI.md): the graph
//! model run once, the summary of `geometry.json`, the module and panel grids for ParaView and
//! the cross-section plot (baseline and design, like the paper's Fig. 5).

use super::basis::basis_matrix;
use super::design::{Design, EelGeometry};
use super::error::GeometryError;
use super::mesh_fem::{LevelCounts, module_mesh_counts};
use super::mesh_panel::PanelMeshOptions;
use super::model::{NestedOptions, geometry_model, mesh_nodes, module_nodes};
use super::module::ModuleDimensions;
use crate::io::{CellType, DataArray, DataValues, LinePlot, Series, UnstructuredGrid};
use anguilla_graph::{Graph, Program, Shape};
use serde::Serialize;

/// The summary written to `geometry.json` (CLI.md keys first; lengths in m).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GeometrySummary {
    /// Measured nose-to-tail length of the design.
    pub body_length_m: f64,
    /// Measured mid-section height (at x = 0).
    pub mid_height_m: f64,
    /// Measured mid-section width (at x = 0).
    pub mid_width_m: f64,
    /// The width variables δ₁..δ₄.
    pub width_deltas_m: [f64; 4],
    /// Length of the middle module along the body.
    pub module_length_m: f64,
    /// Volume of the module's solid (hexahedra) at the design (m³).
    pub module_solid_volume_m3: f64,
    /// Volumes of the left and right chambers at the design, from their wall facets (m³).
    pub chamber_volumes_m3: [f64; 2],
    /// FEM nodes.
    pub n_fem_nodes: usize,
    /// FEM hexahedra.
    pub n_fem_elements: usize,
    /// FEM displacement unknowns (3 per node).
    pub n_fem_dofs: usize,
    /// Surface panels.
    pub n_panels: usize,
    /// The FEM refinement level used.
    pub refine: u32,
    /// What each level gives (levels over the memory budget are left out).
    pub refine_levels: Vec<LevelCounts>,
    /// The target height H* (m).
    pub height_target_m: f64,
    /// The nested solve's stretches (length, height), m.
    pub stretches_m: [f64; 2],
    /// Baseline length, height and width (m).
    pub baseline_measures_m: [f64; 3],
    /// Volume enclosed by the panel surface at the design, by the divergence theorem (m³).
    pub panel_volume_m3: f64,
    /// Analytic chamber volume of the undeformed module (m³).
    pub chamber_volume_analytic_m3: f64,
    /// Smallest scaled corner Jacobian of the FEM mesh at the design (1 for cubes).
    pub min_scaled_jacobian: f64,
}

/// Everything `anguilla geometry` writes.
#[derive(Clone, Debug)]
pub struct GeometryRun {
    /// `geometry.json` without provenance.
    pub summary: GeometrySummary,
    /// The module mesh: hexahedra (cell data `tag` = cell tag code, `kind` = 0) then facets as
    /// quads (`tag` = facet tag code, `kind` = 1); point data `displacement_m` (design minus
    /// baseline) and `param` (body parametric coordinates). Module frame (as the finite
    /// elements solve it and `simulate bending`'s `peak.vtu` shows it: x from the module's
    /// start, the clamp plane fixed), m.
    pub module_grid: UnstructuredGrid,
    /// The panel surface: quads with cell data `chordwise`, `spanwise`. Body frame, m.
    pub panel_grid: UnstructuredGrid,
    /// The cross-section at the module mid-plane, baseline and design.
    pub cross_sections: LinePlot,
}

/// The design's levels to report in `refine_levels`.
const REPORTED_LEVELS: u32 = 4;

/// Evaluates the geometry for the target height (None: the baseline's measured height) and
/// the width deltas, with the module mesh at `refine`.
///
/// # Errors
/// [`GeometryError::OutOfBounds`] for design values outside their bounds,
/// [`GeometryError::MeshTooLarge`] for a refinement over the memory budget (checked before
/// building anything), [`GeometryError::InvalidMesh`] if the design inverts an element, and
/// solver errors.
pub fn run_geometry(
    height_m: Option<f64>,
    width_deltas_m: [f64; 4],
    refine: u32,
    budget_bytes: f64,
) -> Result<GeometryRun, GeometryError> {
    let dims = ModuleDimensions::default();
    // Refuse oversized meshes before the (slower) geometry build.
    let counts = module_mesh_counts(&dims, refine, budget_bytes)?;
    let geo = EelGeometry::baseline()?;
    let design = Design { height_m: height_m.unwrap_or(geo.baseline.height_m), width_deltas_m };
    geo.check_design(&design)?;
    let module = geo.module_mesh(&dims, refine, budget_bytes)?;
    let panels = geo.panel_mesh(PanelMeshOptions::default())?;
    let fem_basis = basis_matrix(&geo.body.volume, &module.params)?;
    let panel_basis = basis_matrix(&geo.body.volume, panels.params())?;

    let mut g = Graph::new();
    let h = g.input("height_m", Shape::scalar());
    let d = g.input("width_deltas_m", [4]);
    let vars = geometry_model(&mut g, &geo, h, d, &NestedOptions::default())?;
    let fem = mesh_nodes(&mut g, &fem_basis, vars.body_points)?;
    let pan = mesh_nodes(&mut g, &panel_basis, vars.body_points)?;
    // The module mesh as the finite elements solve it (and `simulate bending`'s peak.vtu
    // shows it): the module frame, clamp plane at x = 40 mm.
    let fem_module = module_nodes(&mut g, &geo, &module, vars.body_points)?;
    let mut prog = Program::compile(&g, &[vars.stretches, vars.measures, vars.body_points, fem, pan, fem_module])?;
    prog.set(h, &[design.height_m])?;
    prog.set(d, &design.width_deltas_m)?;
    prog.run()?;
    let triples = |v: &[f64]| -> Vec<[f64; 3]> { v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect() };
    let stretches = prog.get(vars.stretches)?.to_vec();
    let measures = prog.get(vars.measures)?.to_vec();
    let body_ctrl = triples(prog.get(vars.body_points)?);
    let fem_x = triples(prog.get(fem)?);
    let pan_x = triples(prog.get(pan)?);
    let module_x = triples(prog.get(fem_module)?);

    let base_ctrl = geo.body_points(geo.ffd.volume().control_points());
    let fem_x0 = fem_basis.apply(&base_ctrl);
    let mesh = &module.mesh;
    let (jac, cell) = mesh.min_corner_jacobian_at(&fem_x);
    if jac.is_nan() || jac <= 0.0 {
        return Err(GeometryError::InvalidMesh(format!(
            "the design inverts FEM cell {cell} (scaled corner Jacobian {jac:.3e})"
        )));
    }
    let xs = fem_x.iter().map(|p| p[0]);
    let module_length = xs.clone().fold(f64::NEG_INFINITY, f64::max) - xs.fold(f64::INFINITY, f64::min);
    let chambers = [
        mesh.enclosed_volume_m3_at(&fem_x, super::mesh_fem::FacetTag::LeftChamber),
        mesh.enclosed_volume_m3_at(&fem_x, super::mesh_fem::FacetTag::RightChamber),
    ];
    let refine_levels = (0..=REPORTED_LEVELS).filter_map(|l| module_mesh_counts(&dims, l, budget_bytes).ok()).collect();
    let summary = GeometrySummary {
        body_length_m: measures[0],
        mid_height_m: measures[1],
        mid_width_m: measures[2],
        width_deltas_m: design.width_deltas_m,
        module_length_m: module_length,
        module_solid_volume_m3: mesh.volume_m3_at(&fem_x),
        chamber_volumes_m3: chambers,
        n_fem_nodes: mesh.n_nodes(),
        n_fem_elements: mesh.n_cells(),
        n_fem_dofs: mesh.n_dofs(),
        n_panels: panels.n_panels(),
        refine,
        refine_levels,
        height_target_m: design.height_m,
        stretches_m: [stretches[0], stretches[1]],
        baseline_measures_m: [geo.baseline.length_m, geo.baseline.height_m, geo.baseline.width_m],
        panel_volume_m3: panels.enclosed_volume_m3(&pan_x),
        chamber_volume_analytic_m3: dims.chamber_volume_m3(),
        min_scaled_jacobian: jac,
    };
    debug_assert_eq!(counts.n_fem_nodes, mesh.n_nodes());

    // The module grid.
    let mut mg = UnstructuredGrid { points: module_x.clone(), ..Default::default() };
    let (mut tags, mut kinds) = (Vec::new(), Vec::new());
    for (c, t) in mesh.cells.iter().zip(&mesh.cell_tags) {
        mg.push_cell(CellType::Hexahedron, c);
        tags.push(t.code());
        kinds.push(0);
    }
    for f in &mesh.facets {
        mg.push_cell(CellType::Quad, &f.nodes);
        tags.push(f.tag.code());
        kinds.push(1);
    }
    mg.cell_data.push(DataArray { name: "tag".into(), components: 1, values: DataValues::Int32(tags) });
    mg.cell_data.push(DataArray { name: "kind".into(), components: 1, values: DataValues::Int32(kinds) });
    // The baseline in the module frame is the body-frame baseline less the module origin.
    let o = module.origin_m;
    let disp: Vec<f64> = module_x
        .iter()
        .zip(&fem_x0)
        .flat_map(|(a, b)| [a[0] - (b[0] - o[0]), a[1] - (b[1] - o[1]), a[2] - (b[2] - o[2])])
        .collect();
    mg.point_data.push(DataArray { name: "displacement_m".into(), components: 3, values: DataValues::Float64(disp) });
    mg.point_data.push(DataArray {
        name: "param".into(),
        components: 3,
        values: DataValues::Float64(module.params.iter().flatten().copied().collect()),
    });

    // The panel grid.
    let mut pg = UnstructuredGrid { points: pan_x, ..Default::default() };
    let (mut ci, mut si) = (Vec::new(), Vec::new());
    let ns = panels.n_spanwise();
    for p in panels.panels() {
        pg.push_cell(CellType::Quad, &p);
        ci.push((p[0] / ns) as i32);
        si.push((p[0] % ns) as i32);
    }
    pg.cell_data.push(DataArray { name: "chordwise".into(), components: 1, values: DataValues::Int32(ci) });
    pg.cell_data.push(DataArray { name: "spanwise".into(), components: 1, values: DataValues::Int32(si) });

    // Cross-sections at the module mid-plane: the section boundary w = 0 (bottom → top),
    // v = 1, w = 1 (top → bottom), v = 0, in millimetres (width horizontal, height vertical).
    let u = geo.probes.module_mid[0];
    let n = 48;
    let mut params = Vec::with_capacity(4 * n);
    for i in 0..n {
        let t = i as f64 / n as f64;
        params.push([u, t, 0.0]);
    }
    for i in 0..n {
        params.push([u, 1.0, i as f64 / n as f64]);
    }
    for i in 0..n {
        params.push([u, 1.0 - i as f64 / n as f64, 1.0]);
    }
    for i in 0..n {
        params.push([u, 0.0, 1.0 - i as f64 / n as f64]);
    }
    let ring = basis_matrix(&geo.body.volume, &params)?;
    let to_mm = |pts: Vec<[f64; 3]>| -> Vec<[f64; 2]> { pts.iter().map(|p| [1e3 * p[2], 1e3 * p[1]]).collect() };
    let cross_sections = LinePlot {
        title: format!(
            "Cross-section at the module mid-plane (x = {:.3} m)",
            geo.body.volume.evaluate([u, 0.5, 0.5])[0]
        ),
        x_label: "width z (mm)".into(),
        y_label: "height y (mm)".into(),
        series: vec![
            Series {
                name: "baseline".into(),
                points: to_mm(ring.apply(&base_ctrl)),
                color: "gray".into(),
                width: 2.5,
                dashed: false,
                closed: true,
            },
            Series {
                name: "design".into(),
                points: to_mm(ring.apply(&body_ctrl)),
                color: "#d62728".into(),
                width: 2.0,
                dashed: true,
                closed: true,
            },
        ],
        equal_aspect: true,
    };
    Ok(GeometryRun { summary, module_grid: mg, panel_grid: pg, cross_sections })
}
