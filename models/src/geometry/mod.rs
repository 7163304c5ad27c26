//! Geometry: B-spline volumes as the one truth every discipline's mesh lives in, free-form
//! deformation, the sectional parametrization with its nested optimality solve, and the eel
//! body and actuator-module meshes (paper §II.B; reference study §1–2, §5.1).
//!
//! - `bspline`: knot vectors, basis functions with derivatives, [`BSplineVolume`].
//! - `basis`: constant sparse [`BasisMatrix`] for fixed parametric points (`X = B·P`).
//! - `fit`: regularized least-squares fitting ([`fit_volume`]).
//! - `project`: projection of physical points to parametric coordinates ([`project_points`]).
//! - `ffd`: free-form deformation blocks ([`Ffd`]) with a constant embedding.
//! - `sections`: the sectional parametrization and the paper's width variables.
//! - `eel`: the baseline eel body built from the published stations ([`eel_body`]).
//! - `module`: the actuator module's dimensions with their sources ([`ModuleDimensions`]).
//! - `mesh_fem`: the module's hexahedral FEM mesh with tags ([`HexMesh`], [`module_mesh`]).
//! - `mesh_panel`: the structured surface panel mesh ([`PanelMesh`]).
//! - `design`: the assembled design chain ([`EelGeometry`]): FFD, sections, probes, bounds.
//! - `model`: the graph model ([`geometry_model`]) with the nested optimality solve.
//! - `run`: one evaluation as `anguilla geometry` reports it ([`run_geometry`]).
//! - `error`: [`GeometryError`].

mod basis;
mod bspline;
mod design;
mod eel;
mod error;
mod ffd;
mod fit;
mod mesh_fem;
mod mesh_panel;
mod model;
mod module;
mod project;
mod run;
mod sections;
#[cfg(test)]
mod tests;

pub use basis::{BasisMatrix, basis_matrix, basis_matrix_derivative};
pub use bspline::{BSplineVolume, KnotVector};
pub use design::{Design, DesignBounds, EelGeometry, MODULE_ORIGIN_M, Measures, ModuleMesh, Probes};
pub use eel::{
    BASELINE_STATIONS, BodyStation, CORNER_ANGLE_RAD, EelBody, EelBodyOptions, Pchip, eel_body, unit_section,
};
pub use error::GeometryError;
pub use ffd::{Ffd, FfdAxis};
pub use fit::{FitOptions, FitReport, fit_volume, parametric_grid, solve_normal_equations};
pub use mesh_fem::{
    CellTag, DEFAULT_MESH_BUDGET_BYTES, FacetTag, HexMesh, LevelCounts, MeshEstimate, TaggedFacet, clamp_edge_z_m,
    estimate_module_mesh, module_mesh, module_mesh_counts, module_mesh_divided, module_mesh_with_fill,
};
pub use mesh_panel::{PanelMesh, PanelMeshOptions};
pub use model::{
    GeometryVars, NestedOptions, basis_sparse, difference_matrix, geometry_model, mesh_nodes, module_nodes,
    nested_solve,
};
pub use module::{MEASURED_CHAMBER_VOLUME_M3, ModuleDimensions};
pub use project::{ProjectOptions, Projection, project_points};
pub use run::{GeometryRun, GeometrySummary, run_geometry};
pub use sections::{LinearMap, SectionalParametrization};
