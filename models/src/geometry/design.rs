//! The eel's design chain, assembled numerically once: body volume, FFD block with the body's
//! control points embedded, sectional maps, probe points, baseline measures, design bounds,
//! and the meshes projected into the body (the graph model in `model` evaluates it).

use super::basis::{BasisMatrix, basis_matrix};
use super::eel::{EelBody, EelBodyOptions, eel_body};
use super::error::GeometryError;
use super::ffd::Ffd;
use super::mesh_fem::{HexMesh, module_mesh_divided, module_mesh_with_fill};
use super::mesh_panel::{PanelMesh, PanelMeshOptions};
use super::module::ModuleDimensions;
use super::project::{ProjectOptions, project_points};
use super::sections::{LinearMap, SectionalParametrization};

/// The reference's probe points (reference study §2.2), projected once into the body.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Probes {
    /// Nose centre (projection of (0.3, 0, 0) m).
    pub nose: [f64; 3],
    /// Tail-tip centre (projection of (−0.2, 0, 0) m).
    pub tail: [f64; 3],
    /// Top of the section at x = 0 (projection of (0, 0.1, 0) m).
    pub top: [f64; 3],
    /// Bottom at x = 0 (projection of (0, −0.09, 0) m).
    pub bottom: [f64; 3],
    /// Left side at x = 0 (projection of (0, 0, −0.05) m).
    pub left: [f64; 3],
    /// Right side at x = 0 (projection of (0, 0, 0.05) m).
    pub right: [f64; 3],
    /// The middle module's mid-plane centre (projection of (0.08, 0, 0) m).
    pub module_mid: [f64; 3],
}

/// Measured length, height and width of a body (m).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Measures {
    /// Nose-to-tail distance.
    pub length_m: f64,
    /// Top-to-bottom distance at x = 0.
    pub height_m: f64,
    /// Left-to-right distance at x = 0.
    pub width_m: f64,
}

/// A design: the high-level height and the four low-level width variables.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Design {
    /// Target mid-section height H* (m).
    pub height_m: f64,
    /// Width translations δ₁..δ₄ of the outer FFD sections (m; δ₁ top/bottom rows, δ₄ mid).
    pub width_deltas_m: [f64; 4],
}

/// Bounds of the design variables (CLI.md): `0.6·H₀ ≤ H ≤ 2.0·H₀`, `−0.4·w₀/2 ≤ δᵢ ≤ w₀/2`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct DesignBounds {
    /// Height bounds (m).
    pub height_m: (f64, f64),
    /// Bounds of each width delta (m).
    pub width_delta_m: (f64, f64),
}

/// Where the middle module's frame (x ∈ [0, 80 mm]) starts on the body (m): body x = 0.04 m
/// (the RoboSoft driver shifts the module mesh by +0.04 m).
pub const MODULE_ORIGIN_M: [f64; 3] = [0.04, 0.0, 0.0];

/// The eel's geometry and design chain.
#[derive(Clone, Debug)]
pub struct EelGeometry {
    /// The body volume (the one truth).
    pub body: EelBody,
    /// The FFD block (2 × 7 × 4, degree (1, 2, 1), layers at ±3 mm) with the body embedded.
    pub ffd: Ffd,
    /// Four sections along the width.
    pub sections: SectionalParametrization,
    /// Columns: length stretch, height stretch (each applied to all sections), m.
    pub stretch_map: LinearMap,
    /// Columns: δ₁..δ₄ (mirrored over the 7 rows, ± on the outer sections), m.
    pub width_map: LinearMap,
    /// Probe points.
    pub probes: Probes,
    /// Measures of the baseline body.
    pub baseline: Measures,
}

/// The middle module's mesh projected into the body.
#[derive(Clone, Debug, PartialEq)]
pub struct ModuleMesh {
    /// The mesh (nodes in the module frame, baseline).
    pub mesh: HexMesh,
    /// Body parametric coordinates of the nodes.
    pub params: Vec<[f64; 3]>,
    /// Module-frame origin in the body frame (m): body = module + origin.
    pub origin_m: [f64; 3],
    /// Largest distance between a node and its projection (m): nodes on the outer surface sit
    /// up to the body fit's error outside the B-spline surface and are clamped onto it.
    pub max_projection_distance_m: f64,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl EelGeometry {
    /// The baseline geometry from the published stations.
    ///
    /// # Errors
    /// Fitting, embedding or projection errors.
    pub fn baseline() -> Result<Self, GeometryError> {
        EelGeometry::from_body(eel_body(&EelBodyOptions::default())?)
    }

    /// The design chain around a body volume.
    ///
    /// # Errors
    /// Embedding or projection errors.
    pub fn from_body(body: EelBody) -> Result<Self, GeometryError> {
        let ffd = Ffd::paper(body.volume.control_points())?;
        let sections = SectionalParametrization::new(ffd.volume(), 2)?;
        let stretch_map = SectionalParametrization::broadcast(&sections.stretch(0)?)
            .hstack(&SectionalParametrization::broadcast(&sections.stretch(1)?));
        let width_map = sections.mirrored_width()?;
        let raw = [
            [0.3, 0.0, 0.0],
            [-0.2, 0.0, 0.0],
            [0.0, 0.1, 0.0],
            [0.0, -0.09, 0.0],
            [0.0, 0.0, -0.05],
            [0.0, 0.0, 0.05],
            [0.08, 0.0, 0.0],
        ];
        let opts = ProjectOptions { warm_start: false, ..ProjectOptions::default() };
        let p: Vec<[f64; 3]> = project_points(&body.volume, &raw, &opts)?.iter().map(|p| p.params).collect();
        let probes =
            Probes { nose: p[0], tail: p[1], top: p[2], bottom: p[3], left: p[4], right: p[5], module_mid: p[6] };
        let mut geo = EelGeometry {
            body,
            ffd,
            sections,
            stretch_map,
            width_map,
            probes,
            baseline: Measures { length_m: 0.0, height_m: 0.0, width_m: 0.0 },
        };
        geo.baseline = geo.measure(geo.body.volume.control_points());
        Ok(geo)
    }

    /// Measures a body with control points `ctrl` (same net as the baseline) at the probes.
    pub fn measure(&self, ctrl: &[[f64; 3]]) -> Measures {
        let b = self.probe_basis();
        let x = b.apply(ctrl);
        Measures { length_m: dist(x[0], x[1]), height_m: dist(x[2], x[3]), width_m: dist(x[4], x[5]) }
    }

    /// The basis rows of the probes in the order nose, tail, top, bottom, left, right, module mid.
    pub fn probe_basis(&self) -> BasisMatrix {
        let p = &self.probes;
        basis_matrix(&self.body.volume, &[p.nose, p.tail, p.top, p.bottom, p.left, p.right, p.module_mid])
            .expect("probe parameters are finite")
    }

    /// The design bounds from the baseline measures.
    pub fn bounds(&self) -> DesignBounds {
        let (h0, w0) = (self.baseline.height_m, self.baseline.width_m);
        DesignBounds { height_m: (0.6 * h0, 2.0 * h0), width_delta_m: (-0.4 * w0 / 2.0, w0 / 2.0) }
    }

    /// Checks a design against its bounds; names the offending CLI parameter.
    ///
    /// # Errors
    /// [`GeometryError::OutOfBounds`] for a value outside its bounds or not finite.
    pub fn check_design(&self, design: &Design) -> Result<(), GeometryError> {
        let b = self.bounds();
        let check = |name: String, v: f64, (lo, hi): (f64, f64)| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(GeometryError::OutOfBounds { name, value: v, lower: lo, upper: hi })
            }
        };
        check("--height-m".into(), design.height_m, b.height_m)?;
        for (k, &d) in design.width_deltas_m.iter().enumerate() {
            check(format!("--width-deltas-m[{}]", k + 1), d, b.width_delta_m)?;
        }
        Ok(())
    }

    /// FFD control points for stretches `p` (length, height; m) and width deltas (m).
    ///
    /// # Panics
    /// If `deltas` does not have four entries (a caller bug).
    #[track_caller]
    pub fn ffd_points(&self, p: [f64; 2], deltas: &[f64]) -> Vec<[f64; 3]> {
        let dp = self.stretch_map.apply(&p);
        let dd = self.width_map.apply(deltas);
        self.ffd
            .volume()
            .control_points()
            .iter()
            .enumerate()
            .map(|(n, q)| std::array::from_fn(|d| q[d] + dp[3 * n + d] + dd[3 * n + d]))
            .collect()
    }

    /// Body control points for FFD control points `q`.
    pub fn body_points(&self, q: &[[f64; 3]]) -> Vec<[f64; 3]> {
        self.ffd.deform(q)
    }

    /// The panel mesh with the given sizes.
    ///
    /// # Errors
    /// As [`PanelMesh::new`].
    pub fn panel_mesh(&self, options: PanelMeshOptions) -> Result<PanelMesh, GeometryError> {
        PanelMesh::new(options, self.body.band)
    }

    /// Parametric coordinates of points given in the body frame (m), for meshes brought from
    /// elsewhere (a Gmsh import): grid search plus bounded Gauss–Newton, then `X = B·P` holds
    /// them. Returns the parameters and the largest distance to the body (m).
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] for non-finite points.
    pub fn embed_points(&self, points: &[[f64; 3]]) -> Result<(Vec<[f64; 3]>, f64), GeometryError> {
        let proj = project_points(&self.body.volume, points, &ProjectOptions::default())?;
        let max = proj.iter().map(|p| p.distance_m).fold(0.0, f64::max);
        Ok((proj.iter().map(|p| p.params).collect(), max))
    }

    /// The middle module's FEM mesh at `level`, projected into the body.
    ///
    /// # Errors
    /// As [`module_mesh`](super::mesh_fem::module_mesh); [`GeometryError::InvalidMesh`] if a node lies farther than 0.1 mm
    /// from the body (the module does not fit it).
    pub fn module_mesh(
        &self,
        dims: &ModuleDimensions,
        level: u32,
        budget_bytes: f64,
    ) -> Result<ModuleMesh, GeometryError> {
        self.module_mesh_with_fill(dims, level, budget_bytes, false)
    }

    /// As [`module_mesh`](Self::module_mesh), with the chamber cavities meshed when `fill`
    /// ([`module_mesh_with_fill`]).
    ///
    /// # Errors
    /// As [`module_mesh`](Self::module_mesh).
    pub fn module_mesh_with_fill(
        &self,
        dims: &ModuleDimensions,
        level: u32,
        budget_bytes: f64,
        fill: bool,
    ) -> Result<ModuleMesh, GeometryError> {
        self.project_module(module_mesh_with_fill(dims, level, budget_bytes, fill)?)
    }

    /// As [`module_mesh_with_fill`](Self::module_mesh_with_fill) with `divisions` elements along
    /// every block edge ([`module_mesh_divided`]).
    ///
    /// # Errors
    /// As [`module_mesh_divided`] and [`module_mesh`](Self::module_mesh).
    pub fn module_mesh_divided(
        &self,
        dims: &ModuleDimensions,
        divisions: usize,
        budget_bytes: f64,
        fill: bool,
    ) -> Result<ModuleMesh, GeometryError> {
        self.project_module(module_mesh_divided(dims, divisions, budget_bytes, fill)?)
    }

    /// The module mesh placed in the eel and projected into the body.
    fn project_module(&self, mesh: HexMesh) -> Result<ModuleMesh, GeometryError> {
        let origin_m = MODULE_ORIGIN_M;
        let points: Vec<[f64; 3]> =
            mesh.nodes.iter().map(|p| [p[0] + origin_m[0], p[1] + origin_m[1], p[2] + origin_m[2]]).collect();
        let (params, max) = self.embed_points(&points)?;
        if max > 1e-4 {
            return Err(GeometryError::InvalidMesh(format!(
                "a module node lies {max:.3e} m from the body: the module does not fit the body's section"
            )));
        }
        Ok(ModuleMesh { mesh, params, origin_m, max_projection_distance_m: max })
    }
}
