//! The virtual bending experiment on the actuator module: the design through the geometry
//! model, adaptive load stepping through each pump pressure, the bending angle and applied work
//! per point, and checkpoints of the load path ([`BendingCheckpoint`]).

use super::checkpoint::BendingCheckpoint;
use super::design::{ModuleDesign, ModuleOptions, module_design_graph};
use super::error::EelError;
use super::module::{DEFAULT_MODULE_LEVEL, MODULE_HEIGHT_M, baseline_parameters};
use crate::geometry::Design;
use crate::io::progress_bar;
use crate::structure::{
    Assembly, ElementKind, Material, MeshPart, OutputKind, STRUCTURE_LABEL, SolveOptions, StepOptions, StructureError,
    step_to,
};

/// A virtual bending experiment on the module.
#[derive(Clone, Debug)]
pub struct BendingOptions {
    /// Pump pressures `P` (Pa), in loading order.
    pub pressures_pa: Vec<f64>,
    /// The soft material and its parameters.
    pub soft: (Material, Vec<f64>),
    /// The stiff region's material and parameters (default neo-Hookean 3.7 MPa, 0.12).
    pub stiff: (Material, Vec<f64>),
    /// The design's target height H* (m; the geometry model's nested solve stretches the body
    /// to it), default [`MODULE_HEIGHT_M`].
    pub height_m: f64,
    /// Mesh refinement: the geometry's level (see [`module_problem`]), default
    /// [`DEFAULT_MODULE_LEVEL`].
    pub refine: usize,
    /// Elements along every block edge instead of the level's `2^refine`, for meshes between
    /// levels (`3` lies between levels 1 and 2; see [`crate::geometry::module_mesh_divided`]).
    pub divisions: Option<usize>,
    /// Element technology.
    pub element: ElementKind,
    /// Solver settings.
    pub solve: SolveOptions,
    /// The paper's push–pull (+P in the z < 0 chamber, −P in the other); otherwise only the
    /// z < 0 chamber is pressurized.
    pub push_pull: bool,
    /// The design's width deltas δ₁..δ₄ (m; δ₁ the top/bottom FFD rows, δ₄ mid-height),
    /// default zeros.
    pub width_deltas_m: [f64; 4],
    /// Fill the chambers with the third-medium contact fill ([`CONTACT_FILL`]), so the
    /// vacuum chamber's walls cannot pass through each other.
    pub contact: bool,
    /// Print one progress line per pressure point to stderr (pressure, angle, load steps,
    /// Newton iterations, elapsed time).
    pub progress: bool,
    /// Load-stepping settings.
    pub stepping: StepOptions,
    /// Write a [`BendingCheckpoint`](BendingCheckpoint) here after each pressure point
    /// (replacing the last one).
    pub checkpoint_path: Option<std::path::PathBuf>,
    /// Resume from this checkpoint: the pressure points up to its pressure are skipped, and the
    /// load path continues from its state (it must be of the same problem).
    pub resume: Option<BendingCheckpoint>,
    /// Recorded in each checkpoint as its `provenance` (the program and command line).
    pub provenance: Option<serde_json::Value>,
}

impl Default for BendingOptions {
    fn default() -> Self {
        let p = baseline_parameters();
        BendingOptions {
            pressures_pa: vec![0.0],
            soft: (Material::NEO_HOOKEAN, p[0].clone()),
            stiff: (Material::NEO_HOOKEAN, p[1].clone()),
            height_m: MODULE_HEIGHT_M,
            refine: DEFAULT_MODULE_LEVEL,
            divisions: None,
            element: ElementKind::Hex8MeanDilatation,
            solve: SolveOptions::default(),
            push_pull: true,
            width_deltas_m: [0.0; 4],
            contact: false,
            progress: false,
            stepping: StepOptions::default(),
            checkpoint_path: None,
            resume: None,
            provenance: None,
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
    /// The bending angle with each node of the fit weighted by its volume
    /// ([`OutputKind::BendingAngleVolumeWeighted`](OutputKind::BendingAngleVolumeWeighted),
    /// rad); NaN for points read from a checkpoint that predates it.
    pub angle_volume_weighted_rad: f64,
}

/// The result of [`simulate_bending`].
#[derive(Debug)]
pub struct BendingResult {
    /// The curve, one point per pressure.
    pub points: Vec<BendingPoint>,
    /// The problem solved (reference nodes at the design).
    pub asm: std::sync::Arc<Assembly>,
    /// Free displacements at the last pressure (m).
    pub peak_u: Vec<f64>,
    /// Load steps taken in total (converged solves).
    pub steps: usize,
}

/// Runs the module at the design (`height_m`, `width_deltas_m`, through the geometry model)
/// from zero through each pressure with adaptive load stepping and records the bending angle
/// and applied work.
///
/// # Errors
/// [`EelError::Geometry`] for a design outside its bounds (the message names
/// `--height-m` or `--width-deltas-m[k]`); [`StructureError::LoadNotCarried`] (in
/// [`EelError::Structure`]) when a pressure cannot be reached; invalid parameters or mesh options otherwise.
pub fn simulate_bending(options: &BendingOptions) -> Result<BendingResult, EelError> {
    let design = Design { height_m: options.height_m, width_deltas_m: options.width_deltas_m };
    let md = ModuleDesign::with_options(
        options.refine,
        options.element,
        [options.soft.0, options.stiff.0],
        &design,
        &ModuleOptions { push_pull: options.push_pull, contact: options.contact, divisions: options.divisions },
    )?;
    let params = vec![options.soft.1.clone(), options.stiff.1.clone()];
    let mut dg = module_design_graph(&md, &params, 0.0, &options.solve)?;
    let sg = &mut dg.structure;
    let angle = sg.output(&OutputKind::BendingAngle)?;
    let work = sg.output(&OutputKind::AppliedWork)?;
    let angle_volume_weighted = sg.output(&OutputKind::BendingAngleVolumeWeighted)?;
    let mut program = anguilla_graph::Program::compile(&sg.graph, &[sg.u, angle, work, angle_volume_weighted])?;
    let mut at = 0.0;
    let mut points = Vec::with_capacity(options.pressures_pa.len());
    let mut steps = 0;
    let mut next_increment = None;
    let mut first_point = 0;
    if let Some(saved) = &options.resume {
        first_point = saved.check_matches(options, md.asm.n_free())?;
        program.set_warm_start(STRUCTURE_LABEL, &saved.u)?;
        at = saved.pressure_pa;
        next_increment = saved.next_increment_pa;
        points = saved.curve();
    }
    let started = std::time::Instant::now();
    // The bar counts pressure points; the per-point lines print above it (both on a terminal only).
    let bar = if options.progress {
        progress_bar(options.pressures_pa.len() as u64, "bending")
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_position(first_point.min(options.pressures_pa.len()) as u64);
    // Progress lines go above the bar, or straight to stderr when asked for off a terminal.
    let say = |line: String| if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) };
    if options.progress {
        say(format!(
            "bending: {}, {} unknowns, {} cells, {}",
            options.divisions.map_or(format!("level {}", options.refine), |k| format!("{k} divisions")),
            md.asm.n_free(),
            md.asm.problem().mesh.n_cells(),
            options.element
        ));
    }
    for (index, &p) in options.pressures_pa.iter().enumerate() {
        if !p.is_finite() {
            return Err(StructureError::mesh(MeshPart::Problem, format!("pressure {p} Pa is not finite")).into());
        }
        if index < first_point {
            continue; // reached before the checkpoint
        }
        bar.set_message(format!("{:.2} kPa", p / 1e3));
        let iterations_before = program.counter("newton_iterations");
        // Each point starts from the increment the previous one ended with, so a point past
        // the previous one's difficulties does not begin by failing the whole span again.
        let stepping = StepOptions {
            first_increment_pa: options.stepping.first_increment_pa.or(next_increment),
            ..options.stepping.clone()
        };
        let report = match step_to(&mut program, sg.pressure, at, p, &stepping) {
            Ok(r) => r,
            Err(e) => {
                if options.progress {
                    say(format!(
                        "bending: {:>7.2} kPa not carried after {:.1} s: {e}",
                        p / 1e3,
                        started.elapsed().as_secs_f64()
                    ));
                }
                bar.abandon();
                return Err(e.into());
            }
        };
        steps += report.converged_pa.len();
        next_increment = Some(report.next_increment_pa).filter(|&d| d > 0.0);
        at = p;
        let point = BendingPoint {
            pressure_pa: p,
            angle_rad: program.get(angle)?[0],
            work_j: program.get(work)?[0],
            angle_volume_weighted_rad: program.get(angle_volume_weighted)?[0],
        };
        if options.progress {
            say(format!(
                "bending: {:>7.2} kPa  angle {:>9.4} deg  work {:.4e} J  {} load steps ({} failed)  {} Newton iterations  {:.1} s",
                p / 1e3,
                point.angle_rad.to_degrees(),
                point.work_j,
                report.converged_pa.len(),
                report.failures,
                program.counter("newton_iterations") - iterations_before,
                started.elapsed().as_secs_f64()
            ));
        }
        bar.inc(1);
        points.push(point);
        if let Some(path) = &options.checkpoint_path {
            BendingCheckpoint::new(options, &points, next_increment, program.get(sg.u)?.to_vec()).write(path)?;
        }
    }
    bar.finish_and_clear();
    let peak_u = match &options.resume {
        // Nothing left to solve after the checkpoint: its state is the last one.
        Some(saved) if first_point == options.pressures_pa.len() => saved.u.clone(),
        _ => program.get(sg.u)?.to_vec(),
    };
    Ok(BendingResult { points, asm: md.asm.clone(), peak_u, steps })
}
