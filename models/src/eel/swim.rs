//! The swimming body from the design: design inputs (pressure `p`, frequency `f`, height H*,
//! width deltas δ₁..δ₄, swimming speed U) → geometry → the middle module's structure solve →
//! the displacement fit → the dynamic geometry → the panel nodes at every instant with their
//! mid-step positions and velocities, and the energy cost `CoT = W·f/U` — one graph, so every
//! derivative of what the fluid computes from the nodes reaches the design by traversal.

use super::design::{DesignGraph, ModuleDesign, module_design_graph};
use super::dynamic::{
    DynamicGeometry, DynamicOptions, Kinematics, displacement_fit, dynamic_body_points, dynamic_mesh_nodes, kinematics,
    nodal_displacement,
};
use super::energy::cost_of_transport;
use super::error::EelError;
use super::module::baseline_parameters;
use crate::geometry::{Design, PanelMesh, PanelMeshOptions, basis_matrix};
use crate::structure::{ElementKind, Material, OutputKind, SolveOptions};
use anguilla_graph::{Array, VarId};

/// How the swimming body is modelled: the module mesh level and element, the materials, the
/// dynamic geometry and the panel mesh.
#[derive(Clone, Debug)]
pub struct SwimSetup {
    /// Module mesh refinement level (0 for tests; see [`MAX_MODULE_LEVEL`](super::MAX_MODULE_LEVEL)).
    pub level: usize,
    /// The element: the locking-free mean-dilatation hex8 by default, or
    /// [`ElementKind::Hex8Full`] (full integration, which locks as the paper's P1 tetrahedra).
    pub element: ElementKind,
    /// Material parameters per region (soft, stiff), neo-Hookean; the paper's baseline by default.
    pub params: Vec<Vec<f64>>,
    /// Modules, phases and steps per cycle.
    pub dynamic: DynamicOptions,
    /// Panel mesh sizes.
    pub panel: PanelMeshOptions,
    /// How the structure is solved.
    pub solve: SolveOptions,
}

impl Default for SwimSetup {
    fn default() -> Self {
        SwimSetup {
            level: super::DEFAULT_MODULE_LEVEL,
            element: ElementKind::Hex8MeanDilatation,
            params: baseline_parameters(),
            dynamic: DynamicOptions::default(),
            panel: PanelMeshOptions::default(),
            solve: SolveOptions::default(),
        }
    }
}

/// A design and its control: the values the graph's inputs start at.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct SwimPoint {
    /// Height and width deltas.
    pub design: Design,
    /// Peak pump pressure (Pa).
    pub pressure_pa: f64,
    /// Actuation frequency (Hz).
    pub frequency_hz: f64,
    /// Swimming speed (m/s).
    pub speed_m_s: f64,
}

/// The swimming body's graph.
#[derive(Debug)]
pub struct SwimGraph {
    /// The design graph (inputs `height_m`, `width_deltas_m`, `pressure_pa`, `params_<k>`;
    /// the structure solve `u`).
    pub design: DesignGraph,
    /// Frequency input `frequency_hz` (Hz), scalar.
    pub frequency: VarId,
    /// Swimming speed input `swim_speed_m_s` (m/s), scalar.
    pub speed: VarId,
    /// The module's nodal displacement (m, module frame), shape (n_nodes, 3).
    pub nodal_displacement: VarId,
    /// The fitted control vectors `D⁺` (m), shape (5, 3).
    pub control_vectors: VarId,
    /// The body's control points at every instant (m), shape (N + 1, n_ctrl, 3).
    pub body_points: VarId,
    /// The panel nodes' motion (positions (N + 1, n_nodes, 3), mid-step positions and
    /// velocities (N, n_nodes, 3)).
    pub panels: Kinematics,
    /// The applied work at the peak pressure `W` (J), scalar.
    pub work: VarId,
    /// `CoT = W·f/U` (J/m), scalar.
    pub cost_of_transport: VarId,
    /// The dynamic geometry's constant data.
    pub dynamic: DynamicGeometry,
    /// The panel mesh (parametric nodes, connectivity).
    pub panel_mesh: PanelMesh,
    /// The module problem the structure solves.
    pub module: ModuleDesign,
}

impl SwimGraph {
    /// Builds the module problem of `setup` at `point.design` and the whole chain on it.
    ///
    /// # Errors
    /// [`EelError::Geometry`] for a design outside its bounds (naming the parameter) or
    /// invalid dynamic options; structure errors for invalid materials; graph errors.
    pub fn new(setup: &SwimSetup, point: &SwimPoint) -> Result<Self, EelError> {
        let md = ModuleDesign::new(setup.level, setup.element, [Material::NEO_HOOKEAN; 2], &point.design)?;
        Self::on_module(md, setup, point)
    }

    /// As [`new`](Self::new) on a module problem already built (its level, element and
    /// materials are used instead of `setup`'s).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn on_module(md: ModuleDesign, setup: &SwimSetup, point: &SwimPoint) -> Result<Self, EelError> {
        if !(point.speed_m_s > 0.0 && point.speed_m_s.is_finite()) {
            return Err(crate::geometry::GeometryError::InvalidInput(format!(
                "swimming speed: needs a positive speed, got {} m/s",
                point.speed_m_s
            ))
            .into());
        }
        let mut design = module_design_graph(&md, &setup.params, point.pressure_pa, &setup.solve)?;
        let work = design.structure.output(&OutputKind::AppliedWork)?;
        let dynamic = DynamicGeometry::new(&md.geometry, &setup.dynamic)?;
        let panel_mesh = md.geometry.panel_mesh(setup.panel)?;
        let panel_basis = basis_matrix(&md.geometry.body.volume, panel_mesh.params())?;
        let body_static = design.geometry.body_points;
        let g = &mut design.structure.graph;
        let frequency = g.input_with("frequency_hz", Array::scalar(point.frequency_hz));
        let speed = g.input_with("swim_speed_m_s", Array::scalar(point.speed_m_s));
        let nodal = nodal_displacement(g, &md.asm, design.structure.u)?;
        let control_vectors = displacement_fit(g, &md.module, nodal)?;
        let body_points = dynamic_body_points(g, &dynamic, body_static, control_vectors)?;
        let positions = dynamic_mesh_nodes(g, &dynamic, &panel_basis, body_static, control_vectors)?;
        let panels = kinematics(g, positions, frequency)?;
        let cot = cost_of_transport(g, work, frequency, speed)?;
        Ok(SwimGraph {
            design,
            frequency,
            speed,
            nodal_displacement: nodal,
            control_vectors,
            body_points,
            panels,
            work,
            cost_of_transport: cot,
            dynamic,
            panel_mesh,
            module: md,
        })
    }
}
