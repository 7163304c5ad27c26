//! The force model: skin friction from Thwaites' boundary layer on the surface flow of an
//! unsteady run, and the total force `inviscid_scale·pressure + friction_scale·friction` with
//! both scales graph inputs (the robot's calibration 1.8 and 24; 1 for validation bodies).
//!
//! The boundary layer runs quasi-steadily on every step's surface speed: for each spanwise strip
//! and side, a marching line from the stagnation line (the ring's middle, the leading edge of a
//! wing or the nose of the eel) to the trailing edge, two stations per panel
//! ([`panel_stations`]), the kinematic wall shear averaged back onto the panels
//! ([`panel_mean`]), and the friction force `ρ·(τ_w/ρ)·A·Q̂` along the local tangential velocity
//! `Q̂ = Q/|Q|`. All steps' lines are one batch, built after the time march from its stacked
//! outputs, so the boundary layer adds no carried state. Strips with a dead panel (a collapsed
//! row) carry no line.

use super::boundary_layer::{BoundaryLayerOptions, panel_mean, panel_stations, thwaites_boundary_layer};
use super::error::FluidError;
use super::kinematics::StepMeshes;
use super::surface::Surface;
use super::unsteady::UnsteadyFlow;
use anguilla_graph::{Graph, VarId, scale};
use anguilla_ops::{Indices, add, div, expand_dims, gather, mean, mul, norm, reshape, shift, sub, sum};

/// The marching lines of a lifting surface: per line, the live panels from the stagnation line
/// to the trailing edge.
#[derive(Clone, Debug, PartialEq)]
pub struct MarchingLines {
    /// Live-panel index of every panel of every line, `[n_lines][n_per_line]`.
    pub panels: Vec<Vec<usize>>,
    /// Spanwise strip `j` of each line.
    pub strips: Vec<usize>,
    /// Whether each line runs on the upper side (the ring's second half).
    pub upper: Vec<bool>,
    /// Grid chordwise index `i` of every panel of every line.
    pub chordwise: Vec<Vec<usize>>,
}

impl MarchingLines {
    /// The lines of `surface`: it needs an even number of panels around the ring, the first
    /// half the lower side (trailing edge → leading edge), the second the upper.
    ///
    /// # Errors
    /// [`FluidError::InvalidInput`] for an odd ring or when no strip has all its panels live.
    pub fn new(surface: &Surface) -> Result<MarchingLines, FluidError> {
        let n_ring = surface.n_chord() - 1;
        if !n_ring.is_multiple_of(2) || n_ring < 4 {
            return Err(FluidError::InvalidInput(format!(
                "{}: a boundary layer needs an even number of panels around the ring (≥ 4), found {n_ring}",
                surface.name()
            )));
        }
        let half = n_ring / 2;
        let mut lines =
            MarchingLines { panels: Vec::new(), strips: Vec::new(), upper: Vec::new(), chordwise: Vec::new() };
        for j in 0..surface.n_span() - 1 {
            let ring: Option<Vec<usize>> = (0..n_ring).map(|i| surface.live_index(i, j)).collect();
            let Some(ring) = ring else { continue };
            let lower_i: Vec<usize> = (0..half).rev().collect();
            let upper_i: Vec<usize> = (half..n_ring).collect();
            for (is_upper, idx) in [(false, lower_i), (true, upper_i)] {
                lines.panels.push(idx.iter().map(|&i| ring[i]).collect());
                lines.chordwise.push(idx);
                lines.strips.push(j);
                lines.upper.push(is_upper);
            }
        }
        if lines.panels.is_empty() {
            return Err(FluidError::InvalidInput(format!(
                "{}: no spanwise strip has all its panels live",
                surface.name()
            )));
        }
        Ok(lines)
    }
    /// Number of lines.
    pub fn n_lines(&self) -> usize {
        self.panels.len()
    }
    /// Panels per line.
    pub fn n_per_line(&self) -> usize {
        self.panels[0].len()
    }
}

/// Skin friction of every step of an unsteady run.
#[derive(Copy, Clone, Debug)]
pub struct Friction {
    /// Friction force of every step `[n_steps, 3]` (N).
    pub force_n: VarId,
    /// Kinematic wall shear `τ_w/ρ` on every line panel `[n_steps·n_lines, n_per_line]` (m²/s²).
    pub wall_shear_m2_s2: VarId,
    /// Thwaites' λ at every station `[n_steps·n_lines, 2·n_per_line + 1]`.
    pub lambda: VarId,
    /// Station arc lengths `[n_steps·n_lines, 2·n_per_line + 1]` (m).
    pub stations_m: VarId,
}

/// Adds the boundary layer and the friction force of the run `flow` on `surface` over
/// `meshes`, with kinematic viscosity `viscosity_m2_s` (a scalar graph variable) and fluid
/// density `density_kg_m3`.
///
/// # Errors
/// As [`MarchingLines::new`]; [`FluidError::Graph`] from building.
pub fn friction(
    g: &mut Graph,
    surface: &Surface,
    meshes: &StepMeshes,
    flow: &UnsteadyFlow,
    viscosity_m2_s: VarId,
    density_kg_m3: f64,
) -> Result<Friction, FluidError> {
    let lines = MarchingLines::new(surface)?;
    let n_span = surface.n_span();
    let node = |i: usize, j: usize| i * n_span + j;
    // Each panel's two chordwise edges: (i, j)–(i, j+1) and (i+1, j)–(i+1, j+1).
    let edges: Vec<Vec<[usize; 4]>> = lines
        .chordwise
        .iter()
        .zip(&lines.strips)
        .map(|(chord, &j)| {
            chord.iter().map(|&i| [node(i, j), node(i, j + 1), node(i + 1, j), node(i + 1, j + 1)]).collect()
        })
        .collect();
    let layer = line_boundary_layer(g, meshes, flow, &lines.panels, &edges, viscosity_m2_s, density_kg_m3)?;
    Ok(Friction {
        force_n: layer.force_n,
        wall_shear_m2_s2: layer.wall_shear_m2_s2,
        lambda: layer.lambda,
        stations_m: layer.stations_m,
    })
}

/// The boundary layer on arbitrary marching lines and its friction force.
#[derive(Copy, Clone, Debug)]
pub(crate) struct LineBoundaryLayer {
    /// Friction force of every step `[n_steps, 3]` (N).
    pub force_n: VarId,
    /// Kinematic wall shear `τ_w/ρ` on every line panel `[n_steps·n_lines, n_per_line]` (m²/s²).
    pub wall_shear_m2_s2: VarId,
    /// Momentum thickness on every line panel (m).
    pub theta_m: VarId,
    /// Skin-friction coefficient on every line panel.
    pub cf: VarId,
    /// Thwaites' λ at every station.
    pub lambda: VarId,
    /// Station arc lengths (m).
    pub stations_m: VarId,
}

/// Thwaites' boundary layer on every step's surface speed along the lines `panels` (live-panel
/// indices, nose to trailing edge, all lines of one length), each panel's length measured
/// between the midpoints of its two chordwise edges `edges` (node indices `[a0, a1, b0, b1]`:
/// edge a from a0 to a1, edge b from b0 to b1), and the friction force `ρ(τ_w/ρ)A Q̂` of every
/// step `[n_steps, 3]`.
///
/// # Errors
/// [`FluidError::Graph`] from building.
pub(crate) fn line_boundary_layer(
    g: &mut Graph,
    meshes: &StepMeshes,
    flow: &UnsteadyFlow,
    panels: &[Vec<usize>],
    edges: &[Vec<[usize; 4]>],
    viscosity_m2_s: VarId,
    density_kg_m3: f64,
) -> Result<LineBoundaryLayer, FluidError> {
    let (n_lines, n_per) = (panels.len(), panels[0].len());
    let s = meshes.n_steps;
    let idx = Indices::vector(panels.iter().flatten().copied().collect());
    let mut corners = Vec::new();
    for c in 0..4 {
        let list: Vec<usize> = edges.iter().flatten().map(|e| e[c]).collect();
        corners.push(gather(g, meshes.nodes_m, 1, &Indices::vector(list))?);
    }
    let edge_a = add(g, corners[0], corners[1])?;
    let edge_b = add(g, corners[2], corners[3])?;
    let d = sub(g, edge_b, edge_a)?;
    let d = scale(g, d, 0.5)?;
    let length = norm(g, d, &[2])?;
    let length = reshape(g, length, [s * n_lines, n_per])?;
    let speed = gather(g, flow.surface_speed_m_s, 1, &idx)?;
    let speed = reshape(g, speed, [s * n_lines, n_per])?;
    let stations = panel_stations(g, speed, length, None, None)?;
    let bl =
        thwaites_boundary_layer(g, stations.s_m, stations.ue_m_s, viscosity_m2_s, &BoundaryLayerOptions::default())?;
    let shear = panel_mean(g, bl.kinematic_wall_shear_m2_s2)?;
    let theta_m = panel_mean(g, bl.momentum_thickness_m)?;
    let cf = panel_mean(g, bl.skin_friction)?;
    let shear_steps = reshape(g, shear, [s, n_lines * n_per])?;
    let q = gather(g, flow.surface_velocity_m_s, 1, &idx)?;
    let q_speed = gather(g, flow.surface_speed_m_s, 1, &idx)?;
    let q_speed = shift(g, q_speed, 1e-12)?;
    let q_speed = expand_dims(g, q_speed, 2)?;
    let q_hat = div(g, q, q_speed)?;
    let areas = gather(g, flow.areas_m2, 1, &idx)?;
    let shear_area = mul(g, shear_steps, areas)?;
    let shear_area = expand_dims(g, shear_area, 2)?;
    let df = mul(g, shear_area, q_hat)?;
    let f = sum(g, df, &[1])?;
    let force_n = scale(g, f, density_kg_m3)?;
    Ok(LineBoundaryLayer {
        force_n,
        wall_shear_m2_s2: shear,
        theta_m,
        cf,
        lambda: bl.pressure_gradient_parameter,
        stations_m: stations.s_m,
    })
}

/// Total force of every step `[n_steps, 3]` and its mean over the steps `[3]`:
/// `inviscid_scale·pressure + friction_scale·friction` (scales: scalar graph variables).
///
/// # Errors
/// [`FluidError::Graph`] from building.
pub fn total_force(
    g: &mut Graph,
    pressure_force_n: VarId,
    friction_force_n: VarId,
    inviscid_scale: VarId,
    friction_scale: VarId,
) -> Result<(VarId, VarId), FluidError> {
    let p = mul(g, pressure_force_n, inviscid_scale)?;
    let f = mul(g, friction_force_n, friction_scale)?;
    let total = add(g, p, f)?;
    let mean_total = mean(g, total, &[0])?;
    Ok((total, mean_total))
}
