//! The geometry model composed with the structure solve: design variables (height H*, width
//! deltas δ₁..δ₄) → the geometry's nested solve → FFD → body control points → the middle
//! module's mesh nodes (module frame, clamp plane fixed) → the implicit displacement solve →
//! bending angle and applied work. Every derivative with respect to the design, the
//! materials and the pressure is graph traversal (the adjoints of the two implicit solves).

use super::error::EelError;
use super::module::{MAX_MODULE_DIVISIONS, MAX_MODULE_LEVEL, hex_mesh_problem};
use crate::geometry::{
    DEFAULT_MESH_BUDGET_BYTES, Design, EelGeometry, GeometryError, GeometryVars, ModuleDimensions, ModuleMesh,
    NestedOptions, basis_matrix, geometry_model, module_nodes,
};
use crate::structure::{Assembly, ElementKind, Material, MeshPart, SolveOptions, StructureError, StructureGraph};
use anguilla_graph::{Array, Graph, Program, VarId};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// The baseline eel geometry, built once per process (fitting the body and projecting the
/// probes takes a moment and the result is deterministic).
///
/// # Errors
/// As [`EelGeometry::baseline`].
pub fn baseline_geometry() -> Result<Arc<EelGeometry>, GeometryError> {
    static GEO: OnceLock<Result<Arc<EelGeometry>, GeometryError>> = OnceLock::new();
    GEO.get_or_init(|| EelGeometry::baseline().map(Arc::new)).clone()
}

/// The baseline geometry's middle-module mesh at `level`, projected into the body, cached per
/// level for the process.
///
/// # Errors
/// [`StructureError::Mesh`] for a level above [`MAX_MODULE_LEVEL`]; geometry errors.
pub fn baseline_module_mesh(level: usize) -> Result<Arc<ModuleMesh>, EelError> {
    baseline_module_mesh_with_fill(level, false)
}

/// As [`baseline_module_mesh`], with the chamber cavities meshed when `fill` (for the
/// third-medium contact fill, [`CONTACT_FILL`](super::CONTACT_FILL)).
///
/// # Errors
/// As [`baseline_module_mesh`].
pub fn baseline_module_mesh_with_fill(level: usize, fill: bool) -> Result<Arc<ModuleMesh>, EelError> {
    if level > MAX_MODULE_LEVEL {
        return Err(StructureError::mesh(
            MeshPart::Inputs("module"),
            format!("refinement level {level} is above {MAX_MODULE_LEVEL}"),
        )
        .into());
    }
    baseline_module_mesh_divided(1 << level, fill)
}

/// As [`baseline_module_mesh_with_fill`] with `divisions` elements along every block edge
/// (a level `L` is `2^L`; see [`crate::geometry::module_mesh_divided`]), cached per
/// divisions for the process.
///
/// # Errors
/// [`StructureError::Mesh`] for zero divisions or more than [`MAX_MODULE_DIVISIONS`];
/// geometry errors.
pub fn baseline_module_mesh_divided(divisions: usize, fill: bool) -> Result<Arc<ModuleMesh>, EelError> {
    type Cache = Mutex<HashMap<(usize, bool), Arc<ModuleMesh>>>;
    static MESHES: OnceLock<Cache> = OnceLock::new();
    if divisions == 0 || divisions > MAX_MODULE_DIVISIONS {
        return Err(StructureError::mesh(
            MeshPart::Inputs("module"),
            format!("{divisions} divisions per block edge; 1 to {MAX_MODULE_DIVISIONS} are accepted"),
        )
        .into());
    }
    let cache = MESHES.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(m) = cache.lock().expect("mesh cache").get(&(divisions, fill)) {
        return Ok(m.clone());
    }
    let geo = baseline_geometry()?;
    let mesh =
        Arc::new(geo.module_mesh_divided(&ModuleDimensions::default(), divisions, DEFAULT_MESH_BUDGET_BYTES, fill)?);
    cache.lock().expect("mesh cache").insert((divisions, fill), mesh.clone());
    Ok(mesh)
}

/// The module's node coordinates (m, module frame) at a design, evaluated through the
/// geometry model once (the values the design graph's `x` takes at that design).
///
/// # Errors
/// [`GeometryError::OutOfBounds`] (naming `--height-m` or `--width-deltas-m[k]`) for a design
/// outside its bounds; graph and nested-solve errors.
pub fn design_module_nodes(
    geo: &EelGeometry,
    module: &ModuleMesh,
    design: &Design,
) -> Result<Vec<[f64; 3]>, GeometryError> {
    geo.check_design(design)?;
    NodesGraph::build(geo, module, design)?.evaluate()
}

/// The geometry half of the design graph: design inputs (defaulting to a design) → the
/// geometry model → the module's node coordinates `x`. Built once per [`ModuleDesign`]: run
/// once for the assembly's reference nodes, then the start of every [`module_design_graph`].
#[derive(Clone, Debug)]
struct NodesGraph {
    graph: Graph,
    height: VarId,
    width_deltas: VarId,
    geometry: GeometryVars,
    x: VarId,
}

impl NodesGraph {
    fn build(geo: &EelGeometry, module: &ModuleMesh, design: &Design) -> Result<Self, GeometryError> {
        let mut graph = Graph::new();
        let height = graph.input_with("height_m", Array::scalar(design.height_m));
        let width_deltas = graph.input_with("width_deltas_m", Array::vector(design.width_deltas_m.to_vec()));
        let geometry = geometry_model(&mut graph, geo, height, width_deltas, &NestedOptions::default())?;
        let x = module_nodes(&mut graph, geo, module, geometry.body_points)?;
        Ok(NodesGraph { graph, height, width_deltas, geometry, x })
    }

    /// The node coordinates (m) at the inputs' defaults.
    fn evaluate(&self) -> Result<Vec<[f64; 3]>, GeometryError> {
        let mut prog = Program::compile(&self.graph, &[self.x])?;
        prog.run()?;
        let v = prog.get(self.x)?;
        Ok(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    }
}

/// Loads and contact of a [`ModuleDesign`].
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct ModuleOptions {
    /// The paper's push–pull (`+P` in the z < 0 chamber, `−P` in the other); otherwise only
    /// the z < 0 chamber's `+P`.
    pub push_pull: bool,
    /// Mesh the chamber cavities with the third-medium contact fill
    /// ([`CONTACT_FILL`](super::CONTACT_FILL)).
    pub contact: bool,
    /// Elements along every block edge of the mesh instead of the level's `2^level`
    /// ([`baseline_module_mesh_divided`]), for meshes between levels.
    pub divisions: Option<usize>,
}

impl Default for ModuleOptions {
    fn default() -> Self {
        ModuleOptions { push_pull: true, contact: false, divisions: None }
    }
}

/// A module problem on the geometry model's mesh at one refinement level, with the nodes at a
/// design: the projected mesh, the assembly (reference nodes at `design`), the geometry.
#[derive(Clone, Debug)]
pub struct ModuleDesign {
    /// The eel geometry (design chain).
    pub geometry: Arc<EelGeometry>,
    /// The projected module mesh (baseline nodes, body parameters).
    pub module: Arc<ModuleMesh>,
    /// The design the assembly's reference nodes were evaluated at.
    pub design: Design,
    /// The structural problem, prepared for assembly.
    pub asm: Arc<Assembly>,
    /// The geometry graph at `design`, whose values are the assembly's reference nodes.
    nodes: Arc<NodesGraph>,
}

impl ModuleDesign {
    /// The baseline geometry's module at `level` with `element`, materials `(soft, stiff)`,
    /// nodes at `design`.
    ///
    /// # Errors
    /// [`EelError::Geometry`] for a design outside its bounds (naming the parameter);
    /// mesh and geometry errors.
    pub fn new(
        level: usize,
        element: ElementKind,
        materials: [Material; 2],
        design: &Design,
    ) -> Result<Self, EelError> {
        ModuleDesign::with_loads(level, element, materials, design, true)
    }

    /// As [`new`](Self::new); `push_pull = false` keeps only the z < 0 chamber's `+P`.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_loads(
        level: usize,
        element: ElementKind,
        materials: [Material; 2],
        design: &Design,
        push_pull: bool,
    ) -> Result<Self, EelError> {
        ModuleDesign::with_options(
            level,
            element,
            materials,
            design,
            &ModuleOptions { push_pull, ..Default::default() },
        )
    }

    /// As [`new`](Self::new) with the loads and the contact fill chosen by `options`.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_options(
        level: usize,
        element: ElementKind,
        materials: [Material; 2],
        design: &Design,
        options: &ModuleOptions,
    ) -> Result<Self, EelError> {
        let geometry = baseline_geometry()?;
        geometry.check_design(design)?;
        let module = match options.divisions {
            Some(k) => baseline_module_mesh_divided(k, options.contact)?,
            None => baseline_module_mesh_with_fill(level, options.contact)?,
        };
        let mut problem = hex_mesh_problem(&module.mesh, element)?;
        let nodes = NodesGraph::build(&geometry, &module, design)?;
        problem.mesh.nodes_m = nodes.evaluate()?;
        problem.materials = materials.to_vec();
        if !options.push_pull {
            problem.loads.truncate(1);
        }
        let asm = Arc::new(Assembly::new(problem)?);
        Ok(ModuleDesign { geometry, module, design: *design, asm, nodes: Arc::new(nodes) })
    }

    /// The baseline design: the geometry's measured height, zero width deltas.
    ///
    /// # Errors
    /// As [`baseline_geometry`].
    pub fn baseline_design() -> Result<Design, EelError> {
        Ok(Design { height_m: baseline_geometry()?.baseline.height_m, width_deltas_m: [0.0; 4] })
    }
}

/// The design graph: a [`StructureGraph`] whose node coordinates `x` are the geometry model's
/// module nodes of the design inputs.
#[derive(Debug)]
pub struct DesignGraph {
    /// The structural graph (its `x` is computed, not an input).
    pub structure: StructureGraph,
    /// Target height H* input (m), scalar, `height_m`.
    pub height: VarId,
    /// Width deltas δ₁..δ₄ input (m), shape (4,), `width_deltas_m`.
    pub width_deltas: VarId,
    /// The geometry model's variables.
    pub geometry: GeometryVars,
}

/// Builds the design graph on `design` (inputs `height_m`, `width_deltas_m`, `pressure_pa`
/// and `params_<k>` per region, defaulting to `md.design`, `pressure_pa` and `params`).
///
/// # Errors
/// [`StructureError::InvalidParameter`] for invalid material parameters, geometry and graph
/// errors.
pub fn module_design_graph(
    md: &ModuleDesign,
    params: &[Vec<f64>],
    pressure_pa: f64,
    options: &SolveOptions,
) -> Result<DesignGraph, EelError> {
    StructureGraph::check_params(&md.asm, params)?;
    // The geometry half was built (and evaluated) with the module design; a copy is extended.
    let NodesGraph { graph, height, width_deltas, geometry, x } = NodesGraph::clone(&md.nodes);
    let structure = StructureGraph::on_nodes(graph, md.asm.clone(), x, params, pressure_pa, options)?;
    Ok(DesignGraph { structure, height, width_deltas, geometry })
}

/// As [`module_design_graph`] on a graph `g` that already holds the design's height (m,
/// scalar) and width deltas (m, shape (4,)) — inputs or values computed from other design
/// variables, such as one width delta broadcast to all four sections.
///
/// # Errors
/// As [`module_design_graph`].
pub fn module_design_graph_on(
    mut g: Graph,
    md: &ModuleDesign,
    params: &[Vec<f64>],
    pressure_pa: f64,
    options: &SolveOptions,
    height: VarId,
    width_deltas: VarId,
) -> Result<DesignGraph, EelError> {
    StructureGraph::check_params(&md.asm, params)?;
    let geometry = geometry_model(&mut g, &md.geometry, height, width_deltas, &NestedOptions::default())?;
    let x = module_nodes(&mut g, &md.geometry, &md.module, geometry.body_points)?;
    let structure = StructureGraph::on_nodes(g, md.asm.clone(), x, params, pressure_pa, options)?;
    Ok(DesignGraph { structure, height, width_deltas, geometry })
}

/// The largest distance (m) between the module mesh's nodes and their reconstruction `B·P`
/// from the body at the baseline (the projection error the design graph starts from).
///
/// # Errors
/// Geometry errors.
pub fn reconstruction_error_m(geo: &EelGeometry, module: &ModuleMesh) -> Result<f64, GeometryError> {
    let b = basis_matrix(&geo.body.volume, &module.params)?;
    let x = b.apply(geo.body.volume.control_points());
    let o = module.origin_m;
    Ok(x.iter()
        .zip(&module.mesh.nodes)
        .map(|(p, q)| {
            ((p[0] - o[0] - q[0]).powi(2) + (p[1] - o[1] - q[1]).powi(2) + (p[2] - o[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max))
}
