//! The validation cases of `anguilla simulate flow`: a rigid body ([`FlowBody`]: sphere,
//! prolate spheroid, rectangular wing, the eel) in a prescribed motion ([`FlowMotion`]: steady,
//! at incidence, heave, pitch, impulsive start, constant acceleration), built on the graph
//! with the panel method's own operations, run, and read back as per-step forces, per-panel
//! tables and ParaView frames ([`FlowRun`]).
//!
//! # Frames and directions
//! Bodies as their generators build them (x along the axis or chord). The free stream: the
//! sphere and the wing along +x (the wing's at incidence α: `U(cos α, 0, sin α)`), the
//! spheroid and the eel along −x (from the nose at +x). Drag is the force along the free
//! stream, lift the force along the unit vector perpendicular to it in the plane of it and +z.
//!
//! # Time steps
//! Every case runs [`unsteady_flow`]: a closed body without a trailing edge runs without a
//! wake (a steady case is one step, whose `∂μ/∂t` is zero from rest, which is
//! [`super::steady_flow`]'s solution); a steady lifting case is one step of `Δt = 1000·c/U`,
//! so its one wake panel reaches 250 chords downstream. Heave and pitch: `f = K·U/(π c)`,
//! `Δt = 1/(S f)`, `C·S` steps. Impulsive start: `Δt = c/(n U)` with `n` steps per chord
//! travelled. Constant acceleration: the body moves into the stream (`−½At²` along it) from
//! the frame where the fluid moves at `U`, `Δt = L/(8U)`; the added mass is the mean over
//! the steps after the first (whose `∂μ/∂t` is zero from rest) of the pressure drag over A.
//!
//! # Boundary layer
//! With `viscous`, Thwaites' boundary layer ([`thwaites_boundary_layer`], two stations per
//! panel) on marching lines: for the wing and the eel the lines of [`MarchingLines`] (per
//! spanwise strip and side, leading edge to trailing edge, as [`super::friction`] marches);
//! for the bodies of revolution one line per meridian from the front stagnation pole to the
//! rear one, in the 2-D (planar) form, without Mangler's axisymmetric factor. Friction
//! `ρ(τ_w/ρ)A Q̂` per panel and step joins the pressure force (both scales 1).

use super::bodies::{WingOptions, eel_body, prolate_spheroid, rectangular_wing, sphere};
use super::boundary_layer::{LaminarSeparation, laminar_separation};
use super::error::FluidError;
use super::forces::{LineBoundaryLayer, MarchingLines, line_boundary_layer};
use super::kinematics::{Kinematics, StepMeshes, constant_acceleration, heave, pitch, rigid_steady, step_meshes};
use super::output::{CellField, FlowFrame, frame_variables, unsteady_frames};
use super::panels::panel_geometry;
use super::steady::node_input;
use super::surface::Surface;
use super::unsteady::{UnsteadyFlow, UnsteadyOptions, unsteady_flow};
use crate::error::ModelError;
use crate::geometry::PanelMeshOptions;
use anguilla_graph::{Array, Graph, Program, VarId, scale};
use anguilla_ops::{Indices, add, expand_dims, gather, mul, neg, reshape, slice, sub, sum};
use std::f64::consts::PI;

/// The body of a case.
#[derive(Clone, Debug, PartialEq)]
pub enum FlowBody {
    /// A sphere of diameter D, centred at the origin.
    Sphere {
        /// Diameter (m).
        diameter_m: f64,
    },
    /// A prolate spheroid, length L along x, diameter D.
    Spheroid {
        /// Length (m).
        length_m: f64,
        /// Diameter (m).
        diameter_m: f64,
    },
    /// A rectangular wing with a symmetric NACA 4-digit section.
    Wing {
        /// Span / chord.
        aspect_ratio: f64,
        /// Thickness in % of the chord.
        thickness_percent: f64,
        /// Chord (m).
        chord_m: f64,
    },
    /// The baseline robot's body, rigid.
    Eel,
}

impl FlowBody {
    /// Whether the body sheds a wake (has a trailing edge).
    pub fn is_lifting(&self) -> bool {
        matches!(self, FlowBody::Wing { .. } | FlowBody::Eel)
    }
    /// The name used in messages and the summary.
    pub fn kind(&self) -> &'static str {
        match self {
            FlowBody::Sphere { .. } => "sphere",
            FlowBody::Spheroid { .. } => "spheroid",
            FlowBody::Wing { .. } => "wing",
            FlowBody::Eel => "eel",
        }
    }
}

/// The motion of a case.
#[derive(Clone, Debug, PartialEq)]
pub enum FlowMotion {
    /// Held in a steady free stream.
    Steady,
    /// Steady at incidence (wings).
    Alpha {
        /// Incidence (deg).
        deg: f64,
    },
    /// Heave `z = H·c·sin ωt` (wings).
    Heave {
        /// Amplitude in chords.
        amplitude_chords: f64,
        /// Reduced frequency `K = ωc/(2U)`.
        reduced_frequency: f64,
    },
    /// Pitch `θ = DEG·sin ωt` about the quarter chord, nose up positive (wings).
    Pitch {
        /// Amplitude (deg).
        amplitude_deg: f64,
        /// Reduced frequency `K = ωc/(2U)`.
        reduced_frequency: f64,
    },
    /// From rest to U at incidence at `t = 0` (wings).
    Impulsive {
        /// Incidence (deg).
        deg: f64,
    },
    /// Constant acceleration along the free stream from U (closed bodies).
    Accelerate {
        /// Acceleration (m/s²).
        acceleration_m_s2: f64,
    },
}

impl FlowMotion {
    /// The name used in messages and the summary.
    pub fn kind(&self) -> &'static str {
        match self {
            FlowMotion::Steady => "steady",
            FlowMotion::Alpha { .. } => "alpha",
            FlowMotion::Heave { .. } => "heave",
            FlowMotion::Pitch { .. } => "pitch",
            FlowMotion::Impulsive { .. } => "impulsive",
            FlowMotion::Accelerate { .. } => "accelerate",
        }
    }
}

/// A case: body, motion, mesh, speed and the time stepping.
#[derive(Clone, Debug, PartialEq)]
pub struct FlowCase {
    /// The body.
    pub body: FlowBody,
    /// The motion.
    pub motion: FlowMotion,
    /// The panel count aimed at.
    pub panels: usize,
    /// Free-stream speed U (m/s).
    pub speed_m_s: f64,
    /// With Thwaites' boundary layer and skin friction.
    pub viscous: bool,
    /// Cycles of a periodic motion.
    pub cycles: usize,
    /// Steps per cycle of a periodic motion.
    pub steps_per_cycle: usize,
    /// Chords travelled by an impulsive start.
    pub chords_travelled: f64,
    /// Steps per chord travelled of an impulsive start.
    pub steps_per_chord: usize,
    /// Steps of a constant acceleration (at least 2).
    pub accelerate_steps: usize,
    /// Fluid density (kg/m³).
    pub density_kg_m3: f64,
    /// Kinematic viscosity (m²/s).
    pub viscosity_m2_s: f64,
    /// The most memory the run may need (bytes), checked before anything large is allocated.
    pub max_memory_bytes: f64,
}

impl Default for FlowCase {
    fn default() -> Self {
        FlowCase {
            body: FlowBody::Sphere { diameter_m: 1.0 },
            motion: FlowMotion::Steady,
            panels: 400,
            speed_m_s: 1.0,
            viscous: false,
            cycles: 3,
            steps_per_cycle: 40,
            chords_travelled: 10.0,
            steps_per_chord: 8,
            accelerate_steps: 4,
            density_kg_m3: 1000.0,
            viscosity_m2_s: 1.0e-6,
            max_memory_bytes: 4096.0 * 1048576.0,
        }
    }
}

/// One laminar separation entry of the last step: a marching line (strip and side).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SeparationEntry {
    /// Spanwise strip `j` (wing, eel) or azimuthal column `i` (sphere, spheroid).
    pub strip: usize,
    /// `lower`, `upper` or `meridian`.
    pub side: &'static str,
    /// Whether λ reaches −0.09 on the line.
    pub separated: bool,
    /// Arc length from the line's first station to separation (m), when separated.
    pub arc_length_m: Option<f64>,
    /// That arc length over the line's length, when separated.
    pub arc_fraction: Option<f64>,
}

/// The boundary layer on the panels at the last step.
#[derive(Clone, Debug, PartialEq)]
pub struct ViscousTable {
    /// Momentum thickness, panel mean (m); 0 on panels no line covers.
    pub theta_m: Vec<f64>,
    /// Skin-friction coefficient (smoothed), panel mean; 0 on panels no line covers.
    pub cf: Vec<f64>,
    /// Whether the panel's centre lies past its line's separation point.
    pub separated: Vec<bool>,
    /// The marching line covering each panel.
    pub line: Vec<Option<usize>>,
    /// One entry per line.
    pub separation: Vec<SeparationEntry>,
}

/// Per-panel values at the last step.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelTable {
    /// Panel centres (m).
    pub centres_m: Vec<[f64; 3]>,
    /// Outward unit normals.
    pub normals: Vec<[f64; 3]>,
    /// Areas (m²).
    pub areas_m2: Vec<f64>,
    /// Pressure coefficient `(p − p∞)/(½ρU²)`.
    pub cp: Vec<f64>,
    /// Doublet strength (m²/s).
    pub mu_m2_s: Vec<f64>,
    /// Source strength (m/s).
    pub sigma_m_s: Vec<f64>,
    /// Surface flow speed `|Q|` (m/s).
    pub ue_m_s: Vec<f64>,
}

/// A finished case.
#[derive(Clone, Debug)]
pub struct FlowRun {
    /// The panel surface.
    pub surface: Surface,
    /// How the mesh was made (`"sphere 14 × 29"`, ...).
    pub mesh: String,
    /// Unit vector of the free stream.
    pub free_stream_direction: [f64; 3],
    /// Unit vector of lift.
    pub lift_direction: [f64; 3],
    /// Reference area (m²): frontal area of sphere and spheroid, planform of the wing, wetted
    /// area of the eel.
    pub reference_area_m2: f64,
    /// Reference length (m): diameter, length, chord, body length.
    pub reference_length_m: f64,
    /// `½ρU²` (Pa).
    pub dynamic_pressure_pa: f64,
    /// Time step (s).
    pub dt_s: f64,
    /// Time of each step (s): the mid-step time, 0 for a one-step steady case.
    pub t_s: Vec<f64>,
    /// Pressure force per step (N).
    pub pressure_force_n: Vec<[f64; 3]>,
    /// Friction force per step (N), zero without `viscous`.
    pub friction_force_n: Vec<[f64; 3]>,
    /// Frames per step for ParaView.
    pub frames: Vec<FlowFrame>,
    /// Per-panel values at the last step.
    pub last_step: PanelTable,
    /// The boundary layer at the last step, with `viscous`.
    pub viscous: Option<ViscousTable>,
    /// Added mass from a constant acceleration (kg).
    pub added_mass_kg: Option<f64>,
    /// Wall time of the program run (s).
    pub t_solve_s: f64,
}

impl FlowRun {
    /// Total force per step (N).
    pub fn force_n(&self) -> Vec<[f64; 3]> {
        self.pressure_force_n
            .iter()
            .zip(&self.friction_force_n)
            .map(|(p, f)| std::array::from_fn(|d| p[d] + f[d]))
            .collect()
    }
    /// Drag (along the free stream) and lift of a force (N).
    pub fn drag_lift(&self, f: [f64; 3]) -> (f64, f64) {
        (dot(f, self.free_stream_direction), dot(f, self.lift_direction))
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn invalid(option: &str, message: impl Into<String>) -> ModelError {
    ModelError::InvalidOption { option: option.to_string(), message: message.into() }
}

fn positive(option: &str, what: &str, v: f64) -> Result<(), ModelError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(option, format!("{what} = {v}: expected a positive number")))
    }
}

fn incidence(option: &str, deg: f64) -> Result<(), ModelError> {
    if deg.is_finite() && deg.abs() < 90.0 {
        Ok(())
    } else {
        Err(invalid(option, format!("incidence {deg}°: expected a number between −90 and 90")))
    }
}

/// Wing mesh sizes for about `panels` panels: `n` panels on each side of the section, `2n`
/// across the span.
fn wing_sizes(panels: usize) -> (usize, usize) {
    let nc = ((panels as f64 / 4.0).sqrt().round() as usize).max(2);
    (nc, 2 * nc)
}

/// Eel mesh sizes for about `panels` panels, in the proportions of the paper's 15 × 11.
fn eel_sizes(panels: usize) -> PanelMeshOptions {
    let r = (panels as f64 / 456.0).sqrt();
    PanelMeshOptions {
        n_side_chordwise: ((15.0 * r).round() as usize).max(2),
        n_side_spanwise: ((11.0 * r).round() as usize).max(2),
    }
}

impl FlowCase {
    /// Checks sizes and that the motion fits the body, before anything is built.
    ///
    /// # Errors
    /// [`ModelError::InvalidOption`] naming the flag (`--body`, `--motion`, `--panels`,
    /// `--speed-m-s`, ...).
    pub fn check(&self) -> Result<(), ModelError> {
        match self.body {
            FlowBody::Sphere { diameter_m } => positive("--body", "sphere diameter D (m)", diameter_m)?,
            FlowBody::Spheroid { length_m, diameter_m } => {
                positive("--body", "spheroid length L (m)", length_m)?;
                positive("--body", "spheroid diameter D (m)", diameter_m)?;
                if length_m < diameter_m {
                    return Err(invalid(
                        "--body",
                        format!("spheroid:{length_m}:{diameter_m} is oblate; a prolate spheroid needs L ≥ D"),
                    ));
                }
            }
            FlowBody::Wing { aspect_ratio, thickness_percent, chord_m } => {
                positive("--body", "wing aspect ratio AR", aspect_ratio)?;
                positive("--body", "wing thickness T (% of chord)", thickness_percent)?;
                positive("--chord-m", "chord (m)", chord_m)?;
                if thickness_percent > 40.0 {
                    return Err(invalid(
                        "--body",
                        format!("wing thickness {thickness_percent} % of chord: at most 40 for a NACA 4-digit section"),
                    ));
                }
            }
            FlowBody::Eel => {}
        }
        positive("--speed-m-s", "free-stream speed U (m/s)", self.speed_m_s)?;
        positive("--density-kg-m3", "density", self.density_kg_m3)?;
        positive("--viscosity-m2-s", "kinematic viscosity", self.viscosity_m2_s)?;
        if self.panels < 8 {
            return Err(invalid("--panels", format!("{}: at least 8 panels", self.panels)));
        }
        let body = self.body.kind();
        let wings_only = |m: &str| {
            if matches!(self.body, FlowBody::Wing { .. }) {
                Ok(())
            } else {
                Err(invalid("--motion", format!("{m} is a wing motion (chord-based); the body is a {body}")))
            }
        };
        match self.motion {
            FlowMotion::Steady => {}
            FlowMotion::Alpha { deg } => {
                wings_only("alpha:DEG")?;
                incidence("--motion", deg)?;
            }
            FlowMotion::Heave { amplitude_chords, reduced_frequency } => {
                wings_only("heave:H:K")?;
                positive("--motion", "heave amplitude H (chords)", amplitude_chords)?;
                positive("--motion", "reduced frequency K", reduced_frequency)?;
            }
            FlowMotion::Pitch { amplitude_deg, reduced_frequency } => {
                wings_only("pitch:DEG:K")?;
                positive("--motion", "pitch amplitude DEG", amplitude_deg)?;
                incidence("--motion", amplitude_deg)?;
                positive("--motion", "reduced frequency K", reduced_frequency)?;
            }
            FlowMotion::Impulsive { deg } => {
                wings_only("impulsive:DEG")?;
                incidence("--motion", deg)?;
                positive("--chords-travelled", "chords travelled", self.chords_travelled)?;
                if self.steps_per_chord == 0 {
                    return Err(invalid("--steps-per-chord", "0: at least 1"));
                }
            }
            FlowMotion::Accelerate { acceleration_m_s2 } => {
                if self.body.is_lifting() {
                    return Err(invalid(
                        "--motion",
                        format!(
                            "accelerate:A is for closed bodies without a wake (sphere, spheroid); the body is a {body}"
                        ),
                    ));
                }
                positive("--motion", "acceleration A (m/s²)", acceleration_m_s2)?;
                if self.accelerate_steps < 2 {
                    return Err(invalid(
                        "--steps",
                        format!("{}: accelerate needs at least 2 steps", self.accelerate_steps),
                    ));
                }
            }
        }
        if matches!(self.motion, FlowMotion::Heave { .. } | FlowMotion::Pitch { .. }) {
            if self.cycles == 0 {
                return Err(invalid("--cycles", "0: at least 1"));
            }
            if self.steps_per_cycle < 4 {
                return Err(invalid("--steps-per-cycle", format!("{}: at least 4", self.steps_per_cycle)));
            }
        }
        if !(self.max_memory_bytes.is_finite() && self.max_memory_bytes > 0.0) {
            return Err(invalid("--max-memory-mib", "expected a positive number"));
        }
        let need = self.memory_estimate_bytes(self.panels as f64);
        if need > self.max_memory_bytes {
            return Err(invalid(
                "--panels",
                format!(
                    "{} panels over {} steps need about {:.3e} MiB, more than the {:.0} MiB allowed (--max-memory-mib)",
                    self.panels,
                    self.n_steps_estimate(),
                    need / 1048576.0,
                    self.max_memory_bytes / 1048576.0
                ),
            ));
        }
        Ok(())
    }

    /// The number of steps the motion runs (as a float, so absurd requests do not overflow).
    fn n_steps_estimate(&self) -> f64 {
        match self.motion {
            FlowMotion::Steady | FlowMotion::Alpha { .. } => 1.0,
            FlowMotion::Heave { .. } | FlowMotion::Pitch { .. } => self.cycles as f64 * self.steps_per_cycle as f64,
            FlowMotion::Impulsive { .. } => (self.chords_travelled * self.steps_per_chord as f64).round().max(1.0),
            FlowMotion::Accelerate { .. } => self.accelerate_steps as f64,
        }
    }

    /// Memory the run needs for `n_panels` panels (bytes): per step, the dense influence,
    /// system and factor matrices (8 N²), the wake's influence (3 N·W for W wake panels), and
    /// the stacked per-step outputs (about 40 values per panel and step).
    pub fn memory_estimate_bytes(&self, n_panels: f64) -> f64 {
        let steps = self.n_steps_estimate();
        let strips = if self.body.is_lifting() { n_panels.sqrt() + 2.0 } else { 0.0 };
        let wake = steps * strips;
        8.0 * (8.0 * n_panels * n_panels + 3.0 * n_panels * wake + 40.0 * steps * n_panels)
    }
}

/// Marching lines of the boundary layer: per line, its panels from the stagnation end and the
/// two node pairs of each panel's upstream and downstream edges (for its length).
struct Lines {
    panels: Vec<Vec<usize>>,
    edges: Vec<Vec<[usize; 4]>>,
    labels: Vec<(usize, &'static str)>,
}

fn wing_lines(surface: &Surface) -> Result<Lines, ModelError> {
    let m = MarchingLines::new(surface)?;
    let n_span = surface.n_span();
    let node = |i: usize, j: usize| i * n_span + j;
    let edges = m
        .chordwise
        .iter()
        .zip(&m.strips)
        .map(|(chord, &j)| {
            chord.iter().map(|&i| [node(i, j), node(i, j + 1), node(i + 1, j), node(i + 1, j + 1)]).collect()
        })
        .collect();
    let labels = m.strips.iter().zip(&m.upper).map(|(&j, &u)| (j, if u { "upper" } else { "lower" })).collect();
    Ok(Lines { panels: m.panels, edges, labels })
}

/// One line per meridian (grid column `i`), from the pole the free stream meets first.
fn meridian_lines(surface: &Surface, x: &[f64], free_stream: [f64; 3]) -> Result<Lines, ModelError> {
    let n_span = surface.n_span();
    let n_mer = n_span - 1;
    let node = |i: usize, j: usize| i * n_span + j;
    let along = |k: usize| dot([x[3 * k], x[3 * k + 1], x[3 * k + 2]], free_stream);
    // The first pole (j = 0) is upstream when it is further against the stream.
    let from_first = along(node(0, 0)) < along(node(0, n_mer));
    let order: Vec<usize> = if from_first { (0..n_mer).collect() } else { (0..n_mer).rev().collect() };
    let mut lines = Lines { panels: Vec::new(), edges: Vec::new(), labels: Vec::new() };
    for i in 0..surface.n_chord() - 1 {
        let panels: Option<Vec<usize>> = order.iter().map(|&j| surface.live_index(i, j)).collect();
        let Some(panels) = panels else { continue };
        lines.panels.push(panels);
        lines
            .edges
            .push(order.iter().map(|&j| [node(i, j), node(i + 1, j), node(i, j + 1), node(i + 1, j + 1)]).collect());
        lines.labels.push((i, "meridian"));
    }
    if lines.panels.is_empty() {
        return Err(invalid("--viscous", format!("{}: no meridian has all its panels live", surface.name())));
    }
    Ok(lines)
}

/// Thwaites' boundary layer and the friction force of every step on `lines`
/// ([`line_boundary_layer`], as [`super::friction`] uses it on a lifting surface's lines).
fn line_friction(
    g: &mut Graph,
    meshes: &StepMeshes,
    flow: &UnsteadyFlow,
    lines: &Lines,
    viscosity_m2_s: f64,
    density_kg_m3: f64,
) -> Result<LineBoundaryLayer, ModelError> {
    let nu = g.constant(Array::scalar(viscosity_m2_s));
    Ok(line_boundary_layer(g, meshes, flow, &lines.panels, &lines.edges, nu, density_kg_m3)?)
}

/// The last step's panel geometry and sources `σ = −(V∞ − v_body)·n̂`.
struct LastGeometry {
    centres: VarId,
    normals: VarId,
    areas: VarId,
    sigma: VarId,
}

fn last_geometry(
    g: &mut Graph,
    surface: &Surface,
    meshes: &StepMeshes,
    free_stream: VarId,
) -> Result<LastGeometry, ModelError> {
    let (n, n_nodes) = (meshes.n_steps, surface.n_nodes());
    let nodes = slice(g, meshes.nodes_m, 0, n - 1, n, 1)?;
    let nodes = reshape(g, nodes, [n_nodes, 3])?;
    let vel = slice(g, meshes.velocities_m_s, 0, n - 1, n, 1)?;
    let vel = reshape(g, vel, [n_nodes, 3])?;
    let geo = panel_geometry(g, surface.topology(), nodes)?;
    let mut v_sum = None;
    for c in 0..4 {
        let vc = gather(g, vel, 0, &Indices::vector(surface.topology().corners().iter().map(|p| p[c]).collect()))?;
        v_sum = Some(match v_sum {
            None => vc,
            Some(t) => add(g, t, vc)?,
        });
    }
    let v_body = scale(g, v_sum.expect("four corners"), 0.25)?;
    let v_inf = expand_dims(g, free_stream, 0)?;
    let v_rel = sub(g, v_inf, v_body)?;
    let vn = mul(g, v_rel, geo.normals)?;
    let vn = sum(g, vn, &[1])?;
    let sigma = neg(g, vn)?;
    Ok(LastGeometry { centres: geo.centres, normals: geo.normals, areas: geo.areas_m2, sigma })
}

fn triples(v: &[f64]) -> Vec<[f64; 3]> {
    v.chunks(3).map(|p| [p[0], p[1], p[2]]).collect()
}

/// Builds, runs and reads back `case` (see the module docs).
///
/// # Errors
/// [`FlowCase::check`]'s errors; [`ModelError::Fluid`] for a surface the panel method
/// cannot use; [`ModelError::Eval`] when the run fails (a singular system, bad
/// boundary-layer input); [`ModelError::NonFiniteOutput`] for a non-finite force.
pub fn run_flow_case(case: &FlowCase) -> Result<FlowRun, ModelError> {
    run_flow_case_with(case, &mut |_| {})
}

/// [`run_flow_case`], calling `stage` with the name of each stage as it starts (`"mesh"`,
/// `"build"`, `"compile"`, `"march"`, `"read"`), for a progress display.
///
/// # Errors
/// As [`run_flow_case`].
pub fn run_flow_case_with(case: &FlowCase, stage: &mut dyn FnMut(&str)) -> Result<FlowRun, ModelError> {
    case.check()?;
    stage("mesh");
    let u = case.speed_m_s;
    let (surface, x, mesh, reference_area_m2, reference_length_m) = match case.body {
        FlowBody::Sphere { diameter_m } => {
            let (s, x) = sphere(diameter_m, case.panels)?;
            let m = format!("sphere, {} × {} nodes", s.n_chord(), s.n_span());
            (s, x, m, PI * diameter_m * diameter_m / 4.0, diameter_m)
        }
        FlowBody::Spheroid { length_m, diameter_m } => {
            let (s, x) = prolate_spheroid(length_m, diameter_m, case.panels)?;
            let m = format!("prolate spheroid, {} × {} nodes", s.n_chord(), s.n_span());
            (s, x, m, PI * diameter_m * diameter_m / 4.0, length_m)
        }
        FlowBody::Wing { aspect_ratio, thickness_percent, chord_m } => {
            let (n_aimed, n_spanwise) = wing_sizes(case.panels);
            // A coarse section turns more than 120° between its two leading-edge panels (a
            // fold to the surface's check); the chordwise count is raised until it does not.
            let mut n_chordwise = n_aimed;
            let (s, x) = loop {
                let options = WingOptions {
                    aspect_ratio,
                    chord_m,
                    thickness_ratio: thickness_percent / 100.0,
                    n_chordwise,
                    n_spanwise,
                };
                match rectangular_wing(&options) {
                    Err(FluidError::FoldedPanel { .. }) if n_chordwise < n_aimed + 64 => n_chordwise += 1,
                    other => break other?,
                }
            };
            let mut m = format!("rectangular wing, {n_chordwise} panels per section side × {n_spanwise} spanwise");
            if n_chordwise > n_aimed {
                m.push_str(&format!(" (raised from {n_aimed} per side: a coarser leading edge folds)"));
            }
            (s, x, m, aspect_ratio * chord_m * chord_m, chord_m)
        }
        FlowBody::Eel => {
            let options = eel_sizes(case.panels);
            let (s, x, _) = eel_body(options)?;
            let xs: Vec<f64> = x.chunks(3).map(|p| p[0]).collect();
            let length =
                xs.iter().copied().fold(f64::NEG_INFINITY, f64::max) - xs.iter().copied().fold(f64::INFINITY, f64::min);
            // The wetted area, summed from the panel areas once the run has them.
            let wetted = 0.0;
            let m = format!(
                "eel panel mesh N = {}, S = {} ({} × {} nodes)",
                options.n_side_chordwise,
                options.n_side_spanwise,
                s.n_chord(),
                s.n_span()
            );
            (s, x, m, wetted, length)
        }
    };
    // The mesh's own count may differ from the one aimed at.
    let need = case.memory_estimate_bytes(surface.n_panels() as f64);
    if need > case.max_memory_bytes {
        return Err(invalid(
            "--panels",
            format!(
                "the mesh has {} panels, which need about {:.0} MiB, more than the {:.0} MiB allowed (--max-memory-mib)",
                surface.n_panels(),
                need / 1048576.0,
                case.max_memory_bytes / 1048576.0
            ),
        ));
    }
    let (free_stream_direction, lift_direction) = match (&case.body, &case.motion) {
        (FlowBody::Wing { .. }, FlowMotion::Alpha { deg } | FlowMotion::Impulsive { deg }) => {
            let a = deg.to_radians();
            ([a.cos(), 0.0, a.sin()], [-a.sin(), 0.0, a.cos()])
        }
        (FlowBody::Sphere { .. } | FlowBody::Wing { .. }, _) => ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        (FlowBody::Spheroid { .. } | FlowBody::Eel, _) => ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    };

    stage("build");
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes_m", &x);
    let lifting = surface.trailing_edge().is_some_and(|te| !te.strips.is_empty());
    let c = reference_length_m;
    let kinematics: Kinematics = match case.motion {
        FlowMotion::Steady | FlowMotion::Alpha { .. } => {
            let dt = if lifting { 1000.0 * c / u } else { c / u };
            rigid_steady(&mut g, nodes, dt, 1)?
        }
        FlowMotion::Heave { amplitude_chords, reduced_frequency } => {
            let f = reduced_frequency * u / (PI * c);
            let dt = 1.0 / (f * case.steps_per_cycle as f64);
            heave(&mut g, nodes, [0.0, 0.0, 1.0], amplitude_chords * c, f, dt, case.cycles * case.steps_per_cycle)?
        }
        FlowMotion::Pitch { amplitude_deg, reduced_frequency } => {
            let f = reduced_frequency * u / (PI * c);
            let dt = 1.0 / (f * case.steps_per_cycle as f64);
            let n = case.cycles * case.steps_per_cycle;
            pitch(&mut g, nodes, [0.25 * c, 0.0, 0.0], [0.0, 1.0, 0.0], amplitude_deg.to_radians(), f, dt, n)?
        }
        FlowMotion::Impulsive { .. } => {
            let dt = c / (u * case.steps_per_chord as f64);
            let n = ((case.chords_travelled * case.steps_per_chord as f64).round() as usize).max(1);
            rigid_steady(&mut g, nodes, dt, n)?
        }
        FlowMotion::Accelerate { acceleration_m_s2 } => {
            let dt = c / (8.0 * u);
            let into_stream = free_stream_direction.map(|v| -v);
            constant_acceleration(&mut g, nodes, into_stream, acceleration_m_s2, dt, case.accelerate_steps)?
        }
    };
    let meshes = step_meshes(&mut g, &kinematics)?;
    let v_inf = g.constant(Array::vector(free_stream_direction.map(|v| u * v).to_vec()));
    let options = UnsteadyOptions { density_kg_m3: case.density_kg_m3, ..UnsteadyOptions::default() };
    let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v_inf, &options)?;
    let last = last_geometry(&mut g, &surface, &meshes, v_inf)?;
    let lines = if case.viscous {
        Some(if case.body.is_lifting() {
            wing_lines(&surface)?
        } else {
            meridian_lines(&surface, &x, free_stream_direction)?
        })
    } else {
        None
    };
    let bl = match &lines {
        Some(l) => Some(line_friction(&mut g, &meshes, &flow, l, case.viscosity_m2_s, case.density_kg_m3)?),
        None => None,
    };
    let mut outputs = frame_variables(&meshes, &flow, v_inf);
    outputs.extend([flow.pressure_force_n, flow.surface_speed_m_s, last.centres, last.normals, last.areas, last.sigma]);
    if let Some(b) = &bl {
        outputs.extend([b.force_n, b.theta_m, b.cf, b.lambda, b.stations_m]);
    }

    stage("compile");
    let mut program = Program::compile(&g, &outputs)?;
    stage("march");
    let started = std::time::Instant::now();
    program.run()?;
    let t_solve_s = started.elapsed().as_secs_f64();

    stage("read");
    let n_steps = meshes.n_steps;
    let n = surface.n_panels();
    let dynamic_pressure_pa = 0.5 * case.density_kg_m3 * u * u;
    let frames = unsteady_frames(&program, &surface, &meshes, &flow, v_inf, dynamic_pressure_pa)?;
    let dt_s = program.get(meshes.dt_s)?[0];
    let steady = matches!(case.motion, FlowMotion::Steady | FlowMotion::Alpha { .. });
    let t_s: Vec<f64> = (0..n_steps).map(|k| if steady { 0.0 } else { (k as f64 + 0.5) * dt_s }).collect();
    let mut frames = frames;
    for (f, &t) in frames.iter_mut().zip(&t_s) {
        f.t_s = t;
    }
    let pressure_force_n = triples(program.get(flow.pressure_force_n)?);
    let friction_force_n = match &bl {
        Some(b) => triples(program.get(b.force_n)?),
        None => vec![[0.0; 3]; n_steps],
    };
    let last_frame = frames.last().expect("at least one step");
    let field = |name: &str| -> Vec<f64> {
        last_frame.cell_data.iter().find(|f| f.name == name).map(|f| f.values.clone()).unwrap_or_default()
    };
    let speeds = program.get(flow.surface_speed_m_s)?;
    let areas_m2 = program.get(last.areas)?.to_vec();
    let reference_area_m2 = if matches!(case.body, FlowBody::Eel) { areas_m2.iter().sum() } else { reference_area_m2 };
    let last_step = PanelTable {
        centres_m: triples(program.get(last.centres)?),
        normals: triples(program.get(last.normals)?),
        areas_m2,
        cp: field("cp"),
        mu_m2_s: field("mu"),
        sigma_m_s: program.get(last.sigma)?.to_vec(),
        ue_m_s: speeds[(n_steps - 1) * n..n_steps * n].to_vec(),
    };
    let viscous = match (&bl, &lines) {
        (Some(b), Some(l)) => Some(viscous_table(&program, b, l, n, n_steps)?),
        _ => None,
    };
    if let Some(v) = &viscous {
        frames
            .last_mut()
            .expect("a step")
            .cell_data
            .extend([CellField::scalar("theta_m", v.theta_m.clone()), CellField::scalar("cf", v.cf.clone())]);
    }
    let added_mass_kg = match case.motion {
        FlowMotion::Accelerate { acceleration_m_s2 } => {
            let drags: Vec<f64> = pressure_force_n[1..].iter().map(|f| dot(*f, free_stream_direction)).collect();
            Some(drags.iter().sum::<f64>() / drags.len() as f64 / acceleration_m_s2)
        }
        _ => None,
    };
    for (k, f) in pressure_force_n.iter().chain(&friction_force_n).enumerate() {
        if f.iter().any(|v| !v.is_finite()) {
            let what = if k < n_steps { "pressure" } else { "friction" };
            return Err(ModelError::NonFiniteOutput {
                what: format!("{what} force of step {}", k % n_steps),
                value: f.iter().copied().find(|v| !v.is_finite()).unwrap_or(f64::NAN),
            });
        }
    }
    Ok(FlowRun {
        surface,
        mesh,
        free_stream_direction,
        lift_direction,
        reference_area_m2,
        reference_length_m,
        dynamic_pressure_pa,
        dt_s,
        t_s,
        pressure_force_n,
        friction_force_n,
        frames,
        last_step,
        viscous,
        added_mass_kg,
        t_solve_s,
    })
}

fn viscous_table(
    program: &Program,
    bl: &LineBoundaryLayer,
    lines: &Lines,
    n_panels: usize,
    n_steps: usize,
) -> Result<ViscousTable, ModelError> {
    let (n_lines, n_per) = (lines.panels.len(), lines.panels[0].len());
    let n_stations = 2 * n_per + 1;
    let last_rows = |v: &[f64], width: usize| v[(n_steps - 1) * n_lines * width..n_steps * n_lines * width].to_vec();
    let theta = last_rows(program.get(bl.theta_m)?, n_per);
    let cf = last_rows(program.get(bl.cf)?, n_per);
    let lambda = last_rows(program.get(bl.lambda)?, n_stations);
    let s_m = last_rows(program.get(bl.stations_m)?, n_stations);
    let separations: Vec<Option<LaminarSeparation>> = laminar_separation(&s_m, &lambda, n_lines, n_stations);
    let mut table = ViscousTable {
        theta_m: vec![0.0; n_panels],
        cf: vec![0.0; n_panels],
        separated: vec![false; n_panels],
        line: vec![None; n_panels],
        separation: Vec::with_capacity(n_lines),
    };
    for (l, panels) in lines.panels.iter().enumerate() {
        let total = s_m[(l + 1) * n_stations - 1];
        let sep = separations[l];
        for (k, &p) in panels.iter().enumerate() {
            table.theta_m[p] = theta[l * n_per + k];
            table.cf[p] = cf[l * n_per + k];
            table.line[p] = Some(l);
            table.separated[p] = sep.is_some_and(|s| s_m[l * n_stations + 2 * k + 1] >= s.arc_length_m);
        }
        let (strip, side) = lines.labels[l];
        table.separation.push(SeparationEntry {
            strip,
            side,
            separated: sep.is_some(),
            arc_length_m: sep.map(|s| s.arc_length_m),
            arc_fraction: sep.map(|s| s.arc_length_m / total),
        });
    }
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fluid::friction;

    #[test]
    fn wing_line_friction_is_the_friction_model() {
        let (surface, x) = rectangular_wing(&WingOptions {
            aspect_ratio: 4.0,
            chord_m: 1.0,
            thickness_ratio: 0.12,
            n_chordwise: 6,
            n_spanwise: 4,
        })
        .unwrap();
        let mut g = Graph::new();
        let nodes = node_input(&mut g, "nodes", &x);
        let kin = heave(&mut g, nodes, [0.0, 0.0, 1.0], 0.05, 0.3, 0.4, 3).unwrap();
        let meshes = step_meshes(&mut g, &kin).unwrap();
        let v = g.constant(Array::vector(vec![1.0, 0.0, 0.0]));
        let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &UnsteadyOptions::default()).unwrap();
        let lines = wing_lines(&surface).unwrap();
        let ours = line_friction(&mut g, &meshes, &flow, &lines, 1e-6, 1000.0).unwrap();
        let nu = g.constant(Array::scalar(1e-6));
        let theirs = friction(&mut g, &surface, &meshes, &flow, nu, 1000.0).unwrap();
        let mut p = Program::compile(&g, &[ours.force_n, theirs.force_n]).unwrap();
        p.run().unwrap();
        let (a, b) = (p.get(ours.force_n).unwrap(), p.get(theirs.force_n).unwrap());
        assert!(b.iter().any(|f| f.abs() > 1e-6));
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-13 * (1.0 + y.abs()), "{x} against {y}");
        }
    }

    #[test]
    fn checks_name_the_flag_before_building_anything() {
        let mut case = FlowCase { motion: FlowMotion::Alpha { deg: 3.0 }, ..FlowCase::default() };
        assert!(matches!(case.check(), Err(ModelError::InvalidOption { option, .. }) if option == "--motion"));
        case.motion = FlowMotion::Steady;
        case.panels = usize::MAX;
        assert!(matches!(case.check(), Err(ModelError::InvalidOption { option, .. }) if option == "--panels"));
        case.panels = 400;
        case.body = FlowBody::Spheroid { length_m: 1.0, diameter_m: 2.0 };
        assert!(matches!(case.check(), Err(ModelError::InvalidOption { option, .. }) if option == "--body"));
        case.body = FlowBody::Wing { aspect_ratio: 6.0, thickness_percent: 12.0, chord_m: 1.0 };
        case.motion = FlowMotion::Heave { amplitude_chords: 0.1, reduced_frequency: 0.5 };
        case.steps_per_cycle = 2;
        assert!(matches!(case.check(), Err(ModelError::InvalidOption { option, .. }) if option == "--steps-per-cycle"));
        case.steps_per_cycle = 40;
        assert!(case.check().is_ok());
    }
}
