//! Geometry: B-spline volumes as the one truth every discipline's mesh lives in, free-form
//! deformation, the sectional parametrization with its nested optimality solve, and the eel
//! body and actuator-module meshes (paper §II.B; reference study §1–2, §5.1).
//!
//! - `bspline`: knot vectors, basis functions with derivatives, [`BSplineVolume`].
//! - `basis`: constant sparse [`BasisMatrix`] for fixed parametric points (`X = B·P`).
//! - `fit`: regularized least-squares fitting ([`fit_volume`]).
//! - `project`: projection of physical points to parametric coordinates ([`project_points`]).
//! - `error`: [`GeometryError`].

mod basis;
mod bspline;
mod error;
mod fit;
mod project;

pub use basis::{BasisMatrix, basis_matrix, basis_matrix_derivative};
pub use bspline::{BSplineVolume, KnotVector};
pub use error::GeometryError;
pub use fit::{FitOptions, FitReport, fit_volume, parametric_grid, solve_normal_equations};
pub use project::{ProjectOptions, Projection, project_points};
