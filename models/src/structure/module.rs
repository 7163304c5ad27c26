//! A structured hexahedral stand-in of the actuator module (paper §1 dimensions), used until
//! the geometry model's module mesh is wired in: 80 mm long (x), 66.67 mm high (y), 40 mm
//! wide (z); two PneuNet-like chambers, each a plenum (`x ∈ [10, 70]`, `1.5 < |z| < 8`,
//! `|y| < 7` mm, so each chamber encloses 17.9 cm³ as the paper's) opening into 9 rib cavities (2.9 mm wide at a 7.125 mm pitch,
//! `8 < |z| < 18`, `|y| < 23.7` mm) — 2 mm outer skin, 10 mm end caps, 3 mm septum; stiff
//! region (septum `|z| ≤ 1.5` mm and end walls `x ≤ 6`, `x ≥ 74` mm); push–pull follower
//! pressure (+P in the z < 0 chamber, −P in the z > 0 one) and the paper's mid-plane clamp
//! (nodes on x = 40 mm with `|z| ≤ 10` mm).
//!
//! Refinement `k` splits each interval of the base grid (36 × 8 × 13 cells) into `k + 1`:
//! k = 0 gives ≈ 1.4×10⁴ unknowns (the default), k = 1 ≈ 1×10⁵, k = 2 ≈ 3×10⁵.

use super::StructureError;
use super::element::CellShape;
use super::element::ElementKind;
use super::material::Material;
use super::mesh::{FemMesh, PressureLoad, StructureProblem};

/// The module's reference height (m), width (m) and length (m).
pub const MODULE_HEIGHT_M: f64 = 0.06667;
/// Module width (m).
pub const MODULE_WIDTH_M: f64 = 0.040;
/// Module length (m).
pub const MODULE_LENGTH_M: f64 = 0.080;

/// Regions of the module mesh.
pub const SOFT_REGION: u16 = 0;
/// The stiff (constraint-layer and end-wall) region.
pub const STIFF_REGION: u16 = 1;

fn refine(base: &[f64], k: usize) -> Vec<f64> {
    let parts = k + 1;
    let mut out = vec![base[0]];
    for w in base.windows(2) {
        for p in 1..=parts {
            out.push(w[0] + (w[1] - w[0]) * p as f64 / parts as f64);
        }
    }
    out
}

/// Builds the stand-in module problem at refinement `k` with height `height_m` (the y
/// coordinates scale with `height_m / MODULE_HEIGHT_M`; the 2 mm skin scales with them).
///
/// # Errors
/// [`StructureError::Mesh`] for a non-positive height or a refinement above 4.
pub fn module_problem(k: usize, height_m: f64, element: ElementKind) -> Result<StructureProblem, StructureError> {
    if !(height_m > 0.0 && height_m.is_finite()) || k > 4 {
        return Err(StructureError::Mesh(format!(
            "module: needs a positive height and refinement 0..=4, got {height_m} m and {k}"
        )));
    }
    if element.shape() != CellShape::Hex8 {
        return Err(StructureError::Mesh(format!(
            "module: the stand-in mesh is hexahedral, {element} needs {:?}",
            element.shape()
        )));
    }
    let mm = 1e-3;
    // Nine 2.9 mm rib cavities from x = 10 to 70 mm (the first and last against the end caps)
    // with 4.225 mm walls between them: pitch 7.125 mm.
    let mut xb = vec![0.0, 3.0, 6.0, 8.0, 10.0];
    let pitch = 7.125;
    let slot = 2.9;
    let slots: Vec<(f64, f64)> = (0..9).map(|r| (10.0 + pitch * r as f64, 10.0 + pitch * r as f64 + slot)).collect();
    for (r, &(_, b)) in slots.iter().enumerate() {
        if r == 4 {
            xb.push(40.0); // the clamp plane crosses the fifth rib cavity
        }
        xb.push(b);
        if r < 8 {
            xb.push(slots[r + 1].0);
        }
    }
    xb.extend_from_slice(&[72.0, 74.0, 77.0, 80.0]);
    let xs = refine(&xb, k);
    let hy = 33.335;
    let ys = refine(&[-hy, -31.1, -23.7, -7.0, 0.0, 7.0, 23.7, 31.1, hy], k);
    let zs = refine(&[-20.0, -18.0, -14.0, -10.0, -8.0, -4.75, -1.5, 1.5, 4.75, 8.0, 10.0, 14.0, 18.0, 20.0], k);
    let (nx, ny, nz) = (xs.len() - 1, ys.len() - 1, zs.len() - 1);
    let scale_y = height_m / MODULE_HEIGHT_M;
    let centre = |i: usize, j: usize, l: usize| {
        [0.5 * (xs[i] + xs[i + 1]), 0.5 * (ys[j] + ys[j + 1]), 0.5 * (zs[l] + zs[l + 1])]
    };
    let cavity = |i: usize, j: usize, l: usize| {
        let c = centre(i, j, l);
        let plenum = c[0] > 10.0 && c[0] < 70.0 && c[2].abs() > 1.5 && c[2].abs() < 8.0 && c[1].abs() < 7.0;
        let rib = c[2].abs() > 8.0
            && c[2].abs() < 18.0
            && c[1].abs() < 23.7
            && slots.iter().any(|&(a, b)| c[0] > a && c[0] < b);
        plenum || rib
    };
    let cell_id = |i: usize, j: usize, l: usize| i + nx * (j + ny * l);
    let node_id = |i: usize, j: usize, l: usize| i + (nx + 1) * (j + (ny + 1) * l);
    let mut used = vec![u32::MAX; (nx + 1) * (ny + 1) * (nz + 1)];
    let mut nodes_m = Vec::new();
    let mut cells = Vec::new();
    let mut regions = Vec::new();
    let mut index_of_cell = vec![u32::MAX; nx * ny * nz];
    for l in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if cavity(i, j, l) {
                    continue;
                }
                let corners = [
                    (i, j, l),
                    (i + 1, j, l),
                    (i + 1, j + 1, l),
                    (i, j + 1, l),
                    (i, j, l + 1),
                    (i + 1, j, l + 1),
                    (i + 1, j + 1, l + 1),
                    (i, j + 1, l + 1),
                ];
                for (a, b, c) in corners {
                    let id = node_id(a, b, c);
                    if used[id] == u32::MAX {
                        used[id] = nodes_m.len() as u32;
                        nodes_m.push([xs[a] * mm, ys[b] * mm * scale_y, zs[c] * mm]);
                    }
                    cells.push(used[id]);
                }
                let c = centre(i, j, l);
                let stiff = c[2].abs() <= 1.5 || c[0] <= 6.0 || c[0] >= 74.0;
                index_of_cell[cell_id(i, j, l)] = regions.len() as u32;
                regions.push(if stiff { STIFF_REGION } else { SOFT_REGION });
            }
        }
    }
    let mesh = FemMesh { nodes_m, shape: CellShape::Hex8, cells, regions };
    // Chamber walls: faces of solid cells whose neighbour across the face is a cavity cell,
    // oriented out of the solid (into the cavity). Face order of `CellShape::faces`:
    // −z, +z, −x, +x, −y, +y.
    let mut left = Vec::new();
    let mut right = Vec::new();
    let faces = CellShape::Hex8.faces();
    let offsets: [(isize, isize, isize); 6] = [(0, 0, -1), (0, 0, 1), (-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0)];
    for l in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let ci = index_of_cell[cell_id(i, j, l)];
                if ci == u32::MAX {
                    continue;
                }
                for (f, (di, dj, dl)) in offsets.iter().enumerate() {
                    let (a, b, c) = (i as isize + di, j as isize + dj, l as isize + dl);
                    if a < 0 || b < 0 || c < 0 || a >= nx as isize || b >= ny as isize || c >= nz as isize {
                        continue;
                    }
                    let (a, b, c) = (a as usize, b as usize, c as usize);
                    if !cavity(a, b, c) {
                        continue;
                    }
                    let cell = mesh.cell(ci as usize);
                    let facet: Vec<u32> = faces[f].iter().map(|&k| cell[k]).collect();
                    if centre(a, b, c)[2] < 0.0 { left.push(facet) } else { right.push(facet) }
                }
            }
        }
    }
    let clamped_nodes = mesh.nodes_where(|x| (x[0] - 0.040).abs() < 1e-9 && x[2].abs() <= 0.010 + 1e-9);
    Ok(StructureProblem {
        mesh,
        element,
        materials: vec![Material::NEO_HOOKEAN, Material::NEO_HOOKEAN],
        loads: vec![
            PressureLoad { name: "left_chamber".into(), facets: left, sign: 1.0, follower: true },
            PressureLoad { name: "right_chamber".into(), facets: right, sign: -1.0, follower: true },
        ],
        clamped_nodes,
        fixed_dofs: vec![],
    })
}

/// The paper's baseline parameters: soft `(E, ν) = (0.22 MPa, 0.499)`, stiff `(3.7 MPa, 0.12)`.
pub fn baseline_parameters() -> Vec<Vec<f64>> {
    vec![vec![0.22e6, 0.499], vec![3.7e6, 0.12]]
}

/// A virtual bending experiment on the module.
#[derive(Clone, Debug)]
pub struct BendingOptions {
    /// Pump pressures `P` (Pa), in loading order.
    pub pressures_pa: Vec<f64>,
    /// The soft material and its parameters.
    pub soft: (Material, Vec<f64>),
    /// The stiff region's material and parameters (default neo-Hookean 3.7 MPa, 0.12).
    pub stiff: (Material, Vec<f64>),
    /// Module height (m).
    pub height_m: f64,
    /// Mesh refinement (see [`module_problem`]).
    pub refine: usize,
    /// Element technology.
    pub element: ElementKind,
    /// Solver settings.
    pub solve: super::SolveOptions,
    /// The paper's push–pull (+P in the z < 0 chamber, −P in the other); otherwise only the
    /// z < 0 chamber is pressurized.
    pub push_pull: bool,
}

impl Default for BendingOptions {
    fn default() -> Self {
        let p = baseline_parameters();
        BendingOptions {
            pressures_pa: vec![0.0],
            soft: (Material::NEO_HOOKEAN, p[0].clone()),
            stiff: (Material::NEO_HOOKEAN, p[1].clone()),
            height_m: MODULE_HEIGHT_M,
            refine: 0,
            element: ElementKind::Hex8MeanDilatation,
            solve: super::SolveOptions::default(),
            push_pull: true,
        }
    }
}

/// One point of a bending curve.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct BendingPoint {
    /// Pump pressure (Pa).
    pub pressure_pa: f64,
    /// Signed bending angle 2θ (rad), positive toward +z.
    pub angle_rad: f64,
    /// Applied work (J).
    pub work_j: f64,
}

/// The result of [`simulate_bending`].
#[derive(Debug)]
pub struct BendingResult {
    /// The curve, one point per pressure.
    pub points: Vec<BendingPoint>,
    /// The problem solved.
    pub asm: std::sync::Arc<super::Assembly>,
    /// Free displacements at the last pressure (m).
    pub peak_u: Vec<f64>,
    /// Load steps taken in total (converged solves).
    pub steps: usize,
}

/// Runs the module from zero through each pressure with adaptive load stepping and records
/// the bending angle and applied work.
///
/// # Errors
/// [`StructureError::LoadNotCarried`] when a pressure cannot be reached, invalid parameters or
/// mesh options otherwise.
pub fn simulate_bending(options: &BendingOptions) -> Result<BendingResult, StructureError> {
    let mut problem = module_problem(options.refine, options.height_m, options.element)?;
    problem.materials = vec![options.soft.0, options.stiff.0];
    if !options.push_pull {
        problem.loads.truncate(1);
    }
    let asm = std::sync::Arc::new(super::Assembly::new(problem)?);
    let params = vec![options.soft.1.clone(), options.stiff.1.clone()];
    let mut sg = super::StructureGraph::new(asm.clone(), &params, 0.0, &options.solve)?;
    let angle = sg.output(&super::OutputKind::BendingAngle)?;
    let work = sg.output(&super::OutputKind::AppliedWork)?;
    let mut program = anguilla_graph::Program::compile(&sg.graph, &[sg.u, angle, work])?;
    let mut at = 0.0;
    let mut points = Vec::with_capacity(options.pressures_pa.len());
    let mut steps = 0;
    for &p in &options.pressures_pa {
        if !p.is_finite() {
            return Err(StructureError::Mesh(format!("pressure {p} Pa is not finite")));
        }
        let report = super::step_to(&mut program, sg.pressure, at, p, &super::StepOptions::default())?;
        steps += report.converged_pa.len();
        at = p;
        points.push(BendingPoint { pressure_pa: p, angle_rad: program.get(angle)?[0], work_j: program.get(work)?[0] });
    }
    let peak_u = program.get(sg.u)?.to_vec();
    Ok(BendingResult { points, asm, peak_u, steps })
}
