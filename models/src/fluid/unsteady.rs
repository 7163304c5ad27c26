//! Time marching of the source–doublet panel method on [`scan`]: one step per mid-step mesh,
//! with the body's own motion in the sources, the Dirichlet condition, the Morino Kutta
//! condition at the trailing edge folded into the matrix, a prescribed wake shed from the
//! trailing edge, one dense solve per step, the least-squares surface gradient of μ and the
//! unsteady Bernoulli pressure.
//!
//! Per step `k` on the mid-step mesh with node velocities `v` (Katz & Plotkin signs, as
//! `fluid` documents them, outward normals):
//! - `V_rel = V∞ − v_c` at every collocation point (`v_c` the mean of the four corners');
//!   `σ = −V_rel·n̂`;
//! - wake lines (`n_steps + 1` lines of the trailing-edge nodes, a preallocated buffer): line 0
//!   is the trailing edge, line 1 `TE + ¼·V_TE·Δt` (`V_TE = V∞ − v_TE`), line `r ≥ 2` the
//!   previous step's line `r − 1` moved by `V∞·Δt`. Wake strengths shift one row downstream
//!   and stay frozen; rows not yet shed hold zero strength (the mask of the growing wake) on
//!   placeholder panels downstream of the first trailing edge;
//! - `(C + K_w) μ = −B σ − φ_w,old`, with `K_w` adding the new row's influence `±C_w0` to the
//!   columns of the upper and lower trailing-edge panels (`μ_w0 = μ_upper − μ_lower`) and
//!   `φ_w,old` the doublet potential of the older rows ([`super::doublet_potential`]: no source
//!   coefficients, no matrix, and only the `k` rows shed before step `k`, so a step costs in
//!   proportion to the wake it has, not to the buffer);
//! - `Q = (V_rel·l̂ − ∂μ/∂l) l̂ + (V_rel·m̂ − ∂μ/∂m) m̂`, the gradient of μ by least squares
//!   over offsets measured along the surface ([`super::surface_gradient_unfolded`]);
//! - `p − p∞ = ½ρ(|V_rel|² − |Q|²) + ρ ∂μ/∂t`, i.e.
//!   `Cp = 1 − |Q|²/|V_rel|² + (2/|V_rel|²) ∂μ/∂t`, `∂μ/∂t` the backward difference (0 at the
//!   first step); the gauge pressure is formed without dividing by `|V_rel|²`, so a body
//!   starting from rest in still fluid has finite pressures;
//! - pressure force `F = −Σ_j (p_j − p∞) A_j n̂_j` (N).
//!
//! Every step checks its mesh nodes and velocities and its doublet strengths when it runs: a
//! non-finite value stops the run with a one-line error naming the step and the node or panel
//! (a singular system is reported by the solve, with the step).
//!
//! Closed bodies without a trailing edge run without a wake. The reverse sweep keeps at most
//! [`UnsteadyOptions::checkpoints`] carried states (wake lines, wake strengths, previous μ)
//! and recomputes the steps between them.

use super::error::FluidError;
use super::influence::{PanelTopology, doublet_potential, influence};
use super::kinematics::StepMeshes;
use super::panels::{PanelGeometry, panel_geometry};
use super::steady::surface_gradient_unfolded;
use super::step_check::{Checked, step_check};
use super::surface::Surface;
use anguilla_graph::{Array, Graph, GraphError, ScanOptions, StepOutputs, VarId, scale, scan};
use anguilla_ops::{
    Indices, add, concat, einsum, expand_dims, gather, mat_vec, mean, mul, neg, reshape, scatter_add, slice, solve,
    square, sub, sum,
};
use std::sync::Arc;

/// Options of [`unsteady_flow`].
#[derive(Clone, Debug, PartialEq)]
pub struct UnsteadyOptions {
    /// Fluid density (kg/m³).
    pub density_kg_m3: f64,
    /// Fraction of `V_TE·Δt` at which the first wake line trails the trailing edge.
    pub first_row_fraction: f64,
    /// Most carried states the reverse sweep stores at once.
    pub checkpoints: usize,
    /// Whether the first step of the backward difference of μ is zero (from rest); `false`
    /// keeps the term of the first step too (against the initial μ, zero).
    pub start_from_rest: bool,
}

impl Default for UnsteadyOptions {
    fn default() -> Self {
        UnsteadyOptions { density_kg_m3: 1000.0, first_row_fraction: 0.25, checkpoints: 8, start_from_rest: true }
    }
}

/// The graph variables of an unsteady simulation over `n_steps` steps on N live panels.
#[derive(Copy, Clone, Debug)]
pub struct UnsteadyFlow {
    /// Pressure force of every step `[n_steps, 3]` (N).
    pub pressure_force_n: VarId,
    /// Mean over the steps of the pressure force `[3]` (N).
    pub mean_pressure_force_n: VarId,
    /// Doublet strengths of every step `[n_steps, N]` (m²/s).
    pub mu_m2_s: VarId,
    /// Gauge pressure `p − p∞` on every panel and step `[n_steps, N]` (Pa).
    pub pressure_pa: VarId,
    /// Speed of the surface flow `|Q|` on every panel and step `[n_steps, N]` (m/s), the edge
    /// velocity of a boundary layer.
    pub surface_speed_m_s: VarId,
    /// Surface flow velocity `Q` on every panel and step `[n_steps, N, 3]` (m/s).
    pub surface_velocity_m_s: VarId,
    /// `|V_rel|²` on every panel and step `[n_steps, N]` (m²/s²), the dynamic pressure's speed.
    pub relative_speed2_m2_s2: VarId,
    /// Panel areas of every step `[n_steps, N]` (m²).
    pub areas_m2: VarId,
    /// Wake doublet strengths after the last step `[n_steps, n_strips]` (row 0 the newest), or
    /// `None` without a wake.
    pub wake_mu_m2_s: Option<VarId>,
    /// Wake lines after the last step `[n_steps + 1, n_span, 3]` (m), or `None`.
    pub wake_lines_m: Option<VarId>,
}

/// Wake panels over a buffer of `n_lines` lines of `n_span` nodes: panel `(r, s)` between
/// lines `r` and `r + 1` on strip `strips[s]`, row-major in `r`, in kernel order chosen so the
/// normal points to the upper (last ring panel's) side.
fn wake_topology(n_lines: usize, n_span: usize, strips: &[usize], flip: bool) -> Result<PanelTopology, FluidError> {
    let mut corners = Vec::with_capacity((n_lines - 1) * strips.len());
    for r in 0..n_lines - 1 {
        for &j in strips {
            let c = [r * n_span + j, (r + 1) * n_span + j, (r + 1) * n_span + j + 1, r * n_span + j + 1];
            corners.push(if flip { [c[0], c[3], c[2], c[1]] } else { c });
        }
    }
    PanelTopology::new(n_lines * n_span, corners)
}

/// Whether the wake's grid order `(r, j), (r+1, j), (r+1, j+1), (r, j+1)` must be reversed so
/// its normal points to the upper side, from the reference nodes `x` (the wake direction taken
/// from the trailing-edge panels' centres to the trailing edge).
fn wake_flip(surface: &Surface, x: &[f64]) -> bool {
    let te = surface.trailing_edge().expect("a trailing edge");
    let s = 0;
    let (j, up, lo) = (te.strips[s], te.upper[s], te.lower[s]);
    let node = |k: usize| [x[3 * k], x[3 * k + 1], x[3 * k + 2]];
    let centre = |p: usize| {
        let c = surface.topology().corners()[p].map(node);
        std::array::from_fn::<f64, 3, _>(|d| 0.25 * (c[0][d] + c[1][d] + c[2][d] + c[3][d]))
    };
    let (a, b) = (node(te.nodes[j]), node(te.nodes[j + 1]));
    let mid = std::array::from_fn::<f64, 3, _>(|d| 0.5 * (a[d] + b[d]));
    let (cu, cl) = (centre(up), centre(lo));
    let down: [f64; 3] = std::array::from_fn(|d| mid[d] - 0.5 * (cu[d] + cl[d]));
    let span: [f64; 3] = std::array::from_fn(|d| b[d] - a[d]);
    // Grid-order normal ∝ (R3 − R1) × (R4 − R2) = (down + span) × (span − down) = 2 down × span.
    let n = super::kernel::cross(down, span);
    let upward: [f64; 3] = std::array::from_fn(|d| cu[d] - cl[d]);
    super::kernel::dot(n, upward) < 0.0
}

/// Mean of the corner values `v` `[n_nodes, 3]` of every panel of `topology`, `[N, 3]`.
fn corner_mean(g: &mut Graph, topology: &PanelTopology, v: VarId) -> Result<VarId, GraphError> {
    let mut total = None;
    for c in 0..4 {
        let idx = Indices::vector(topology.corners().iter().map(|p| p[c]).collect());
        let vc = gather(g, v, 0, &idx)?;
        total = Some(match total {
            None => vc,
            Some(t) => add(g, t, vc)?,
        });
    }
    scale(g, total.expect("four corners"), 0.25)
}

/// A step's mesh nodes and node velocities, checked finite when the program runs (an error
/// naming the step and node otherwise).
fn checked_step_mesh(
    g: &mut Graph,
    surface: &Surface,
    step: VarId,
    nodes: VarId,
    velocities: VarId,
) -> Result<(VarId, VarId), GraphError> {
    let n_span = surface.n_span();
    let nodes = step_check(g, surface.name(), Checked::Nodes { n_span, what: "position" }, step, nodes)?;
    let velocities = step_check(g, surface.name(), Checked::Nodes { n_span, what: "velocity" }, step, velocities)?;
    Ok((nodes, velocities))
}

/// A step's doublet strengths, checked finite when the program runs (an error naming the step
/// and panel otherwise).
fn checked_strengths(g: &mut Graph, surface: &Surface, step: VarId, mu: VarId) -> Result<VarId, GraphError> {
    let grid = Arc::new((0..surface.n_panels()).map(|p| surface.grid_index(p)).collect());
    step_check(g, surface.name(), Checked::Strengths { grid }, step, mu)
}

/// Per-step quantities shared by the wake and wake-free bodies.
struct StepFlow {
    nodes: VarId,
    sigma: VarId,
    v_rel: VarId,
    geo: PanelGeometry,
    doublet: VarId,
    source: VarId,
}

fn step_flow(
    g: &mut Graph,
    surface: &Surface,
    nodes: VarId,
    velocities: VarId,
    free_stream: VarId,
) -> Result<StepFlow, GraphError> {
    let geo = panel_geometry(g, surface.topology(), nodes)?;
    let v_body = corner_mean(g, surface.topology(), velocities)?;
    let v_inf = expand_dims(g, free_stream, 0)?;
    let v_rel = sub(g, v_inf, v_body)?;
    let vn_terms = mul(g, v_rel, geo.normals)?;
    let vn = sum(g, vn_terms, &[1])?;
    let sigma = neg(g, vn)?;
    let (doublet, source) = influence(g, surface.topology(), nodes, geo.centres)?;
    Ok(StepFlow { nodes, sigma, v_rel, geo, doublet, source })
}

/// Surface velocity, pressure and force of one step, from μ and the step's μ increment rate.
struct StepLoads {
    force: VarId,
    pressure: VarId,
    speed: VarId,
    velocity: VarId,
    v2: VarId,
}

fn step_loads(
    g: &mut Graph,
    surface: &Surface,
    flow: &StepFlow,
    mu: VarId,
    dmu_dt: VarId,
    density: f64,
) -> Result<StepLoads, GraphError> {
    let geo = &flow.geo;
    let (mu_l, mu_m) = surface_gradient_unfolded(g, surface, flow.nodes, geo, mu)?;
    let vl_terms = mul(g, flow.v_rel, geo.l_hat)?;
    let v_l = sum(g, vl_terms, &[1])?;
    let vm_terms = mul(g, flow.v_rel, geo.m_hat)?;
    let v_m = sum(g, vm_terms, &[1])?;
    let q_l = sub(g, v_l, mu_l)?;
    let q_m = sub(g, v_m, mu_m)?;
    let ql_vec = einsum(g, "j,jd->jd", &[q_l, geo.l_hat])?;
    let qm_vec = einsum(g, "j,jd->jd", &[q_m, geo.m_hat])?;
    let velocity = add(g, ql_vec, qm_vec)?;
    let ql2 = square(g, q_l)?;
    let qm2 = square(g, q_m)?;
    let q2 = add(g, ql2, qm2)?;
    let speed = anguilla_ops::sqrt(g, q2)?;
    let v2_terms = square(g, flow.v_rel)?;
    let v2 = sum(g, v2_terms, &[1])?;
    let dyn_quasi = sub(g, v2, q2)?;
    let p_quasi = scale(g, dyn_quasi, 0.5 * density)?;
    let p_unsteady = scale(g, dmu_dt, density)?;
    let pressure = add(g, p_quasi, p_unsteady)?;
    let pa = mul(g, pressure, geo.areas_m2)?;
    let f = einsum(g, "j,jd->d", &[pa, geo.normals])?;
    let force = neg(g, f)?;
    Ok(StepLoads { force, pressure, speed, velocity, v2 })
}

/// Adds the time march on `surface` over `meshes` in the free stream `free_stream_m_s` `[3]`
/// (the fluid's velocity relative to the body frame, m/s) to `g`. A surface with a trailing
/// edge sheds a wake; a closed body without one runs without.
///
/// `x_ref` are the reference node coordinates the surface was built from (they fix the wake's
/// orientation and the placeholder rows' direction).
///
/// # Errors
/// [`FluidError::InvalidInput`] for meshes whose node count does not match the surface;
/// [`FluidError::Graph`] from building.
pub fn unsteady_flow(
    g: &mut Graph,
    surface: &Surface,
    x_ref: &[f64],
    meshes: &StepMeshes,
    free_stream_m_s: VarId,
    options: &UnsteadyOptions,
) -> Result<UnsteadyFlow, FluidError> {
    let n_steps = meshes.n_steps;
    let n_nodes = surface.n_nodes();
    if g.shape(meshes.nodes_m).dims() != [n_steps, n_nodes, 3] {
        return Err(FluidError::InvalidInput(format!(
            "{}: step meshes have shape {}, expected ({n_steps}, {n_nodes}, 3)",
            surface.name(),
            g.shape(meshes.nodes_m)
        )));
    }
    let n = surface.n_panels();
    let density = options.density_kg_m3;
    let mask: Vec<f64> = (0..n_steps).map(|k| if k == 0 && options.start_from_rest { 0.0 } else { 1.0 }).collect();
    let mask = g.constant(Array::new([n_steps, 1], mask));
    let mu0 = g.constant(Array::zeros([n]));
    let step_index = g.constant(Array::vector((0..n_steps).map(|k| k as f64).collect()));
    let surface_arc = Arc::new(surface.clone());
    let label = format!("unsteady flow on {}", surface.name());
    let wake = surface.trailing_edge().filter(|te| !te.strips.is_empty()).cloned();
    let outputs = match wake {
        None => {
            let s = surface_arc.clone();
            scan(
                g,
                &[mu0],
                &[meshes.nodes_m, meshes.velocities_m_s, mask, step_index],
                &[free_stream_m_s, meshes.dt_s],
                n_steps,
                move |b, carry, x, p| {
                    let (nodes, velocities) = checked_step_mesh(b, &s, x[3], x[0], x[1])?;
                    let flow = step_flow(b, &s, nodes, velocities, p[0])?;
                    let b_sigma = mat_vec(b, flow.source, flow.sigma)?;
                    let rhs = neg(b, b_sigma)?;
                    let mu = solve(b, flow.doublet, rhs)?;
                    let mu = checked_strengths(b, &s, x[3], mu)?;
                    let dmu = sub(b, mu, carry[0])?;
                    let dmu = mul(b, dmu, x[2])?;
                    let dmu_dt = anguilla_ops::div(b, dmu, p[1])?;
                    let loads = step_loads(b, &s, &flow, mu, dmu_dt, density)?;
                    Ok(StepOutputs {
                        carry: vec![mu],
                        outputs: vec![
                            loads.force,
                            mu,
                            loads.pressure,
                            loads.speed,
                            loads.velocity,
                            loads.v2,
                            flow.geo.areas_m2,
                        ],
                    })
                },
                ScanOptions::new(&label, options.checkpoints),
            )?
        }
        Some(te) => {
            let n_span = surface.n_span();
            let n_strips = te.strips.len();
            let n_lines = n_steps + 1;
            let flip = wake_flip(surface, x_ref);
            // The newest row (between lines 0 and 1) enters the matrix; the older rows (between
            // lines r and r + 1, r ≥ 1) enter the right-hand side as a potential, counting only
            // the rows shed so far: at step k, k rows.
            let first_topo = Arc::new(wake_topology(2, n_span, &te.strips, flip)?);
            let old_topo = (n_steps >= 2).then(|| wake_topology(n_steps, n_span, &te.strips, flip)).transpose()?;
            let old_topo = old_topo.map(Arc::new);
            let live_rows =
                g.constant(Array::vector((0..n_steps).map(|k| (k.min(n_steps - 1) * n_strips) as f64).collect()));
            let te_idx = Indices::vector(te.nodes.clone());
            // Placeholder lines: the first mesh's trailing edge moved r·V∞·Δt downstream; they
            // carry zero strength until a shed row reaches them.
            let first = slice(g, meshes.nodes_m, 0, 0, 1, 1)?;
            let first = reshape(g, first, [n_nodes, 3])?;
            let te0 = gather(g, first, 0, &te_idx)?;
            let te0 = expand_dims(g, te0, 0)?;
            let step_v = mul(g, free_stream_m_s, meshes.dt_s)?;
            let step_v = reshape(g, step_v, [1, 1, 3])?;
            let counts = g.constant(Array::new([n_lines, 1, 1], (0..n_lines).map(|r| r as f64).collect()));
            let offsets = mul(g, counts, step_v)?;
            let lines0 = add(g, te0, offsets)?;
            let wake_mu0 = g.constant(Array::zeros([n_steps, n_strips]));
            let s = surface_arc.clone();
            let upper = Indices::vector(te.upper.clone());
            let lower = Indices::vector(te.lower.clone());
            let fraction = options.first_row_fraction;
            scan(
                g,
                &[lines0, wake_mu0, mu0],
                &[meshes.nodes_m, meshes.velocities_m_s, mask, live_rows, step_index],
                &[free_stream_m_s, meshes.dt_s],
                n_steps,
                move |b, carry, x, p| {
                    let (lines, wake_mu, mu_prev) = (carry[0], carry[1], carry[2]);
                    let (first_mask, n_live, step) = (x[2], x[3], x[4]);
                    let (nodes, velocities) = checked_step_mesh(b, &s, step, x[0], x[1])?;
                    let (v_inf, dt) = (p[0], p[1]);
                    let flow = step_flow(b, &s, nodes, velocities, v_inf)?;
                    // Wake lines: TE, TE + f·V_TE·Δt, older lines convected with the free stream.
                    let te_line = gather(b, nodes, 0, &te_idx)?;
                    let te_vel = gather(b, velocities, 0, &te_idx)?;
                    let v_inf_row = expand_dims(b, v_inf, 0)?;
                    let v_te = sub(b, v_inf_row, te_vel)?;
                    let v_te_dt = mul(b, v_te, dt)?;
                    let first_offset = scale(b, v_te_dt, fraction)?;
                    let line1 = add(b, te_line, first_offset)?;
                    let mut parts = vec![expand_dims(b, te_line, 0)?, expand_dims(b, line1, 0)?];
                    if n_steps >= 2 {
                        let older = slice(b, lines, 0, 1, n_steps, 1)?;
                        let v_dt = mul(b, v_inf, dt)?;
                        let v_dt = reshape(b, v_dt, [1, 1, 3])?;
                        parts.push(add(b, older, v_dt)?);
                    }
                    let new_lines = concat(b, &parts, 0)?;
                    let first_lines = slice(b, new_lines, 0, 0, 2, 1)?;
                    let first_nodes = reshape(b, first_lines, [2 * n_span, 3])?;
                    let (c_new, _) = influence(b, &first_topo, first_nodes, flow.geo.centres)?;
                    let k_up = scatter_add(b, c_new, 1, &upper, n)?;
                    let k_lo = scatter_add(b, c_new, 1, &lower, n)?;
                    let a1 = add(b, flow.doublet, k_up)?;
                    let a = sub(b, a1, k_lo)?;
                    let b_sigma = mat_vec(b, flow.source, flow.sigma)?;
                    let known = match &old_topo {
                        Some(old_topo) => {
                            // Frozen rows shift one downstream: row r ≥ 1 holds the strength
                            // shed r steps ago.
                            let old_lines = slice(b, new_lines, 0, 1, n_lines, 1)?;
                            let old_nodes = reshape(b, old_lines, [n_steps * n_span, 3])?;
                            let old_mu = slice(b, wake_mu, 0, 0, n_steps - 1, 1)?;
                            let old_mu = reshape(b, old_mu, [(n_steps - 1) * n_strips])?;
                            let w_old = doublet_potential(b, old_topo, old_nodes, flow.geo.centres, old_mu, n_live)?;
                            add(b, b_sigma, w_old)?
                        }
                        None => b_sigma,
                    };
                    let rhs = neg(b, known)?;
                    let mu = solve(b, a, rhs)?;
                    let mu = checked_strengths(b, &s, step, mu)?;
                    let mu_up = gather(b, mu, 0, &upper)?;
                    let mu_lo = gather(b, mu, 0, &lower)?;
                    let shed = sub(b, mu_up, mu_lo)?;
                    let shed = expand_dims(b, shed, 0)?;
                    let mut new_parts = vec![shed];
                    if n_steps >= 2 {
                        new_parts.push(slice(b, wake_mu, 0, 0, n_steps - 1, 1)?);
                    }
                    let new_wake_mu = concat(b, &new_parts, 0)?;
                    let dmu = sub(b, mu, mu_prev)?;
                    let dmu = mul(b, dmu, first_mask)?;
                    let dmu_dt = anguilla_ops::div(b, dmu, dt)?;
                    let loads = step_loads(b, &s, &flow, mu, dmu_dt, density)?;
                    Ok(StepOutputs {
                        carry: vec![new_lines, new_wake_mu, mu],
                        outputs: vec![
                            loads.force,
                            mu,
                            loads.pressure,
                            loads.speed,
                            loads.velocity,
                            loads.v2,
                            flow.geo.areas_m2,
                        ],
                    })
                },
                ScanOptions::new(&label, options.checkpoints),
            )?
        }
    };
    let (n_carry, wake_mu_m2_s, wake_lines_m) =
        if outputs.len() == 10 { (3, Some(outputs[1]), Some(outputs[0])) } else { (1, None, None) };
    let ys = &outputs[n_carry..];
    let mean_pressure_force_n = mean(g, ys[0], &[0])?;
    Ok(UnsteadyFlow {
        pressure_force_n: ys[0],
        mean_pressure_force_n,
        mu_m2_s: ys[1],
        pressure_pa: ys[2],
        surface_speed_m_s: ys[3],
        surface_velocity_m_s: ys[4],
        relative_speed2_m2_s2: ys[5],
        areas_m2: ys[6],
        wake_mu_m2_s,
        wake_lines_m,
    })
}
