//! The swimming body from the design: design inputs (pressure `p`, frequency `f`, height H*,
//! width deltas δ₁..δ₄, swimming speed U) → geometry → the middle module's structure solve →
//! the displacement fit → the dynamic geometry → the panel nodes at every instant with their
//! mid-step positions and velocities → the unsteady panel method with its wake and boundary
//! layer → the cycle-mean net force along the swimming direction, and the energy cost
//! `CoT = W·f/U` — one graph, so every derivative reaches the design by traversal.
//!
//! The body swims along +x (nose at +x): the free stream is `−U·x̂` in the body frame, and a
//! positive net force is propulsive. The force model is the paper's calibrated one,
//! `inviscid_scale·pressure + friction_scale·friction` (1.8 and 24 by default; both are graph
//! inputs, `inviscid_scale` and `friction_scale`, so calibration can fit them).

use super::design::{DesignGraph, ModuleDesign, module_design_graph_on};
use super::dynamic::{
    DynamicGeometry, DynamicOptions, Kinematics, displacement_fit, dynamic_body_points, dynamic_mesh_nodes, kinematics,
    nodal_displacement,
};
use super::energy::cost_of_transport;
use super::error::EelError;
use super::module::baseline_parameters;
use crate::fluid::{
    Friction, StepMeshes, Surface, UnsteadyFlow, UnsteadyOptions, eel_surface, friction, total_force, unsteady_flow,
};
use crate::geometry::{Design, PanelMesh, PanelMeshOptions, basis_matrix};
use crate::structure::{ElementKind, Material, OutputKind, STRUCTURE_LABEL, SolveOptions, StepOptions, step_to};
use anguilla_graph::{Array, Graph, Program, VarId, scale};
use anguilla_ops::{Indices, broadcast_to, gather, mean, mul, reciprocal, reshape};

/// How the width deltas enter the graph.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub enum WidthInputs {
    /// Four deltas δ₁..δ₄, input `width_deltas_m` of shape (4,) (the multilevel design).
    #[default]
    PerSection,
    /// One delta for all four sections, input `width_delta_m` (scalar; the high-level design).
    /// It starts at the mean of the point's four deltas.
    Uniform,
}

/// The fluid model of the swimming body: the paper's calibrated force model and water.
#[derive(Clone, Debug, PartialEq)]
pub struct SwimFluidOptions {
    /// Multiplier of the pressure force (the paper's calibration: 1.8).
    pub inviscid_scale: f64,
    /// Multiplier of the skin friction (the paper's calibration: 24).
    pub friction_scale: f64,
    /// Kinematic viscosity of water (m²/s; 1.002e-6 at 20 °C, as the reference).
    pub viscosity_m2_s: f64,
    /// The time march (density, wake, checkpoints).
    pub unsteady: UnsteadyOptions,
}

impl Default for SwimFluidOptions {
    fn default() -> Self {
        SwimFluidOptions {
            inviscid_scale: 1.8,
            friction_scale: 24.0,
            viscosity_m2_s: 1.002e-6,
            unsteady: UnsteadyOptions::default(),
        }
    }
}

/// How the swimming body is modelled: the module mesh level and element, the materials, the
/// dynamic geometry and the panel mesh.
#[derive(Clone, Debug)]
pub struct SwimSetup {
    /// Module mesh refinement level (0 for tests; see [`MAX_MODULE_LEVEL`](super::MAX_MODULE_LEVEL)).
    pub level: usize,
    /// The element: the locking-free mean-dilatation hex8 by default, or
    /// [`ElementKind::Hex8Full`] (full integration, which locks as the paper's P1 tetrahedra).
    pub element: ElementKind,
    /// Material laws per region (soft, stiff); neo-Hookean by default.
    pub materials: [Material; 2],
    /// Material parameters per region (soft, stiff); the paper's baseline by default.
    pub params: Vec<Vec<f64>>,
    /// Modules, phases and steps per cycle.
    pub dynamic: DynamicOptions,
    /// Panel mesh sizes.
    pub panel: PanelMeshOptions,
    /// How the structure is solved.
    pub solve: SolveOptions,
    /// How the width deltas enter the graph.
    pub width: WidthInputs,
    /// The fluid model.
    pub fluid: SwimFluidOptions,
}

impl Default for SwimSetup {
    fn default() -> Self {
        SwimSetup {
            level: super::DEFAULT_MODULE_LEVEL,
            element: ElementKind::Hex8MeanDilatation,
            materials: [Material::NEO_HOOKEAN; 2],
            params: baseline_parameters(),
            dynamic: DynamicOptions::default(),
            panel: PanelMeshOptions::default(),
            solve: SolveOptions::default(),
            width: WidthInputs::PerSection,
            fluid: SwimFluidOptions::default(),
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
    /// The width design input: `width_deltas_m` (4,) or, with [`WidthInputs::Uniform`],
    /// `width_delta_m` (scalar).
    pub width_input: VarId,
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
    /// The fluid's part of the chain.
    pub fluid: SwimFluid,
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
        let md = ModuleDesign::new(setup.level, setup.element, setup.materials, &point.design)?;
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
        let mut g = Graph::new();
        let height = g.input_with("height_m", Array::scalar(point.design.height_m));
        let (width_input, width_deltas) = match setup.width {
            WidthInputs::PerSection => {
                let d = g.input_with("width_deltas_m", Array::vector(point.design.width_deltas_m.to_vec()));
                (d, d)
            }
            WidthInputs::Uniform => {
                let mean_delta = point.design.width_deltas_m.iter().sum::<f64>() / 4.0;
                let d = g.input_with("width_delta_m", Array::scalar(mean_delta));
                let d1 = reshape(&mut g, d, [1])?;
                (d, broadcast_to(&mut g, d1, [4])?)
            }
        };
        let mut design =
            module_design_graph_on(g, &md, &setup.params, point.pressure_pa, &setup.solve, height, width_deltas)?;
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
        let panel_nodes = panel_basis.apply(md.geometry.body.volume.control_points());
        let fluid = SwimFluid::new(g, &panel_mesh, &panel_nodes, &panels, frequency, speed, &setup.fluid)?;
        Ok(SwimGraph {
            design,
            frequency,
            speed,
            width_input,
            nodal_displacement: nodal,
            control_vectors,
            body_points,
            panels,
            work,
            cost_of_transport: cot,
            fluid,
            dynamic,
            panel_mesh,
            module: md,
        })
    }
}

impl SwimGraph {
    /// The structure's solution at the graph's input defaults, reached along the module's load
    /// path from rest ([`step_to`] on a structure-only program): the warm start with which a
    /// program of the whole chain solves the structure at once
    /// (`program.set_warm_start(STRUCTURE_LABEL, &u)`), since Newton from rest does not reach
    /// the pump's pressures in one step.
    ///
    /// # Errors
    /// [`StructureError::LoadNotCarried`](crate::structure::StructureError::LoadNotCarried)
    /// when the module cannot carry the pressure at this design; graph errors.
    pub fn structure_solution(&self) -> Result<Vec<f64>, EelError> {
        let g = &self.design.structure.graph;
        let u = self.design.structure.u;
        let mut structure = Program::compile(g, &[u])?;
        let pressure = self.design.structure.pressure;
        let target_pa = g.input_default(pressure).map_or(0.0, |a| a.data[0]);
        step_to(&mut structure, pressure, 0.0, target_pa, &StepOptions::default())?;
        Ok(structure.get(u)?.to_vec())
    }

    /// Compiles `outputs` and runs them once with the structure solved along its load path
    /// ([`structure_solution`](Self::structure_solution)).
    ///
    /// # Errors
    /// As [`structure_solution`](Self::structure_solution); the run's evaluation errors.
    pub fn run(&self, outputs: &[VarId]) -> Result<Program, EelError> {
        let u = self.structure_solution()?;
        let mut program = Program::compile(&self.design.structure.graph, outputs)?;
        // Outputs that do not need the structure have no structure solve to warm-start.
        let _ = program.set_warm_start(STRUCTURE_LABEL, &u);
        program.run()?;
        Ok(program)
    }
}

/// The fluid's part of the swimming body's graph: the panel surface, the time march over one
/// actuation cycle from rest, the boundary layer and the calibrated forces.
#[derive(Debug)]
pub struct SwimFluid {
    /// The panel surface (topology of the body's panel mesh, trailing edge at the tail tip).
    pub surface: Surface,
    /// The reference panel nodes the surface was checked on (m, flattened (n_nodes, 3)).
    pub reference_nodes_m: Vec<f64>,
    /// The mid-step meshes and node velocities the march runs on.
    pub meshes: StepMeshes,
    /// The free stream `−U·x̂` in the body frame `[3]` (m/s).
    pub free_stream_m_s: VarId,
    /// The unsteady flow.
    pub flow: UnsteadyFlow,
    /// The boundary layer's friction.
    pub friction: Friction,
    /// Input `inviscid_scale`, scalar.
    pub inviscid_scale: VarId,
    /// Input `friction_scale`, scalar.
    pub friction_scale: VarId,
    /// Total force of every step `[n_steps, 3]` (N).
    pub force_n: VarId,
    /// Its mean over the cycle `[3]` (N).
    pub mean_force_n: VarId,
    /// The cycle-mean net force along the swimming direction +x (N), scalar, named
    /// `net_force_mean_n`: positive is propulsive.
    pub net_force_n: VarId,
    /// The cycle-mean pressure force along +x without its multiplier (N), scalar.
    pub thrust_pressure_n: VarId,
    /// The cycle-mean friction force along +x without its multiplier (N), scalar (negative:
    /// a drag).
    pub friction_x_n: VarId,
}

impl SwimFluid {
    /// Adds the fluid model of the body moving as `panels` (positions at the instants, mid-step
    /// positions and velocities over one cycle at `frequency_hz`) in the free stream
    /// `−speed_m_s·x̂`.
    ///
    /// # Errors
    /// Fluid errors for a panel mesh that cannot carry panels; graph errors.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        g: &mut Graph,
        panel_mesh: &PanelMesh,
        panel_nodes: &[[f64; 3]],
        panels: &Kinematics,
        frequency_hz: VarId,
        speed_m_s: VarId,
        options: &SwimFluidOptions,
    ) -> Result<SwimFluid, EelError> {
        let reference_nodes_m: Vec<f64> = panel_nodes.iter().flatten().copied().collect();
        let surface = eel_surface(panel_mesh, &reference_nodes_m)?;
        let n_steps = g.shape(panels.mid_positions).dims()[0];
        let period = reciprocal(g, frequency_hz)?;
        let dt_s = scale(g, period, 1.0 / n_steps as f64)?;
        let meshes = StepMeshes { nodes_m: panels.mid_positions, velocities_m_s: panels.velocities_m_s, dt_s, n_steps };
        let minus_x = g.constant(Array::vector(vec![-1.0, 0.0, 0.0]));
        let free_stream = mul(g, minus_x, speed_m_s)?;
        let flow = unsteady_flow(g, &surface, &reference_nodes_m, &meshes, free_stream, &options.unsteady)?;
        let nu = g.constant(Array::scalar(options.viscosity_m2_s));
        let friction = friction(g, &surface, &meshes, &flow, nu, options.unsteady.density_kg_m3)?;
        let inviscid_scale = g.input_with("inviscid_scale", Array::scalar(options.inviscid_scale));
        let friction_scale = g.input_with("friction_scale", Array::scalar(options.friction_scale));
        let (force_n, mean_force_n) =
            total_force(g, flow.pressure_force_n, friction.force_n, inviscid_scale, friction_scale)?;
        let x = Indices::scalar(0);
        let net_force_n = gather(g, mean_force_n, 0, &x)?;
        g.set_name(net_force_n, "net_force_mean_n");
        let thrust_pressure_n = gather(g, flow.mean_pressure_force_n, 0, &x)?;
        let mean_friction = mean(g, friction.force_n, &[0])?;
        let friction_x_n = gather(g, mean_friction, 0, &x)?;
        Ok(SwimFluid {
            surface,
            reference_nodes_m,
            meshes,
            free_stream_m_s: free_stream,
            flow,
            friction,
            inviscid_scale,
            friction_scale,
            force_n,
            mean_force_n,
            net_force_n,
            thrust_pressure_n,
            friction_x_n,
        })
    }
}
