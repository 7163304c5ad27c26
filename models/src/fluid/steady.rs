//! A closed body in a steady free stream, without a wake: sources from the free stream, the
//! Dirichlet condition solved for the doublets, surface velocity from the least-squares
//! gradient of μ, pressure coefficients and the pressure force. Every step is a graph
//! operation, so `d(force)/d(nodes, V)` is graph traversal through the dense solve.
//!
//! With outward normals, `μ = −φ` on the surface (K&P) and a zero perturbation potential
//! inside:
//! - `σ_j = −V·n̂_j` (`V` the free stream relative to the body, m/s);
//! - `Σ_j C_ij μ_j + Σ_j B_ij σ_j = 0` at every collocation point (`C`, `B` from
//!   [`super::influence`], `C_ii = +½`);
//! - `(∂μ/∂l, ∂μ/∂m)` by least squares over the structured neighbours, with their offsets
//!   measured along the surface ([`surface_gradient_unfolded`]) in the panel's frame (the
//!   analytic 2×2 normal equations per panel);
//! - `Q = (V·l̂ − ∂μ/∂l) l̂ + (V·m̂ − ∂μ/∂m) m̂` (the normal part `V·n̂ + σ` is zero);
//! - `Cp = 1 − |Q|²/|V|²`, force `F = −½ρ|V|² Σ_j Cp_j A_j n̂_j` (N).

use super::error::FluidError;
use super::influence::influence;
use super::panels::{PanelGeometry, panel_geometry};
use super::surface::{Closure, Surface};
use anguilla_graph::{Array, Graph, GraphError, VarId, scale};
use anguilla_ops::{
    Indices, cross, div, einsum, expand_dims, gather, mat_vec, mul, neg, norm, shift, solve, square, sub, sum,
};

/// The graph variables of a steady solution on a surface with N live panels.
#[derive(Copy, Clone, Debug)]
pub struct SteadyFlow {
    /// Panel geometry (centres, normals, areas, frames).
    pub geometry: PanelGeometry,
    /// Doublet influence matrix `C` `[N, N]`.
    pub doublet: VarId,
    /// Source influence matrix `B` `[N, N]` (m).
    pub source: VarId,
    /// Source strengths `σ` `[N]` (m/s).
    pub sigma_m_s: VarId,
    /// Doublet strengths `μ = −φ` `[N]` (m²/s).
    pub mu_m2_s: VarId,
    /// Surface gradient of μ in the panel frame, `(∂μ/∂l, ∂μ/∂m)`, each `[N]` (m/s).
    pub grad_mu_m_s: (VarId, VarId),
    /// Total surface velocity `Q` `[N, 3]` (m/s).
    pub velocity_m_s: VarId,
    /// Pressure coefficients `[N]`.
    pub cp: VarId,
    /// Pressure force on the body `[3]` (N).
    pub force_n: VarId,
}

/// Neighbour index vectors for the least-squares stencil: one per slot, a panel's own index
/// where the neighbour is missing (zero offset and zero difference: no contribution).
pub(crate) fn stencil_indices(surface: &Surface) -> [Indices; 4] {
    std::array::from_fn(|s| {
        Indices::vector(surface.neighbours().iter().enumerate().map(|(p, nb)| nb[s].unwrap_or(p)).collect())
    })
}

/// The least-squares surface gradient `(∂f/∂l, ∂f/∂m)` of a per-panel quantity `f` `[N]` over
/// the structured neighbours of `surface`, from the panel geometry `geo`, with each
/// neighbour's offset the chord between the centres projected on the panel's plane.
///
/// Across a sharp corner of the surface the projected chord of a neighbour lying mostly out of
/// the panel's plane swings with the panel's tilt (a tilt of δ moves it by δ times the chord),
/// so the gradient on a small panel next to a large one across a corner is a very
/// steep function of the nodes: [`surface_gradient_unfolded`] measures the offsets along the
/// surface instead, and is what the flow solvers use.
///
/// # Errors
/// [`GraphError`] from building.
pub fn surface_gradient(
    g: &mut Graph,
    surface: &Surface,
    geo: &PanelGeometry,
    f: VarId,
) -> Result<(VarId, VarId), GraphError> {
    let idx = stencil_indices(surface);
    let mut offsets = Vec::with_capacity(4);
    for ix in &idx {
        let c_nb = gather(g, geo.centres, 0, ix)?;
        let off = sub(g, c_nb, geo.centres)?;
        offsets.push(project_on_frame(g, geo, off)?);
    }
    least_squares_gradient(g, &idx, &offsets, f)
}

/// `(x·l̂, x·m̂)` per panel for vectors `x` `[N, 3]`.
fn project_on_frame(g: &mut Graph, geo: &PanelGeometry, x: VarId) -> Result<(VarId, VarId), GraphError> {
    Ok((row_dot(g, x, geo.l_hat)?, row_dot(g, x, geo.m_hat)?))
}

/// Row-wise dot products of two `[N, 3]` arrays, `[N]`.
fn row_dot(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    let ab = mul(g, a, b)?;
    sum(g, ab, &[1])
}

/// Unit rows of `x` `[N, 3]`.
fn unit_rows(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    let len = norm(g, x, &[1])?;
    let len = expand_dims(g, len, 1)?;
    div(g, x, len)
}

/// The in-plane unit vectors of a panel with unit normal `n` along and across the hinge `t`
/// (an edge vector): `t̂ = (t − (t·n̂)n̂)/‖…‖` and `û = n̂ × t̂`.
fn hinge_frame(g: &mut Graph, n: VarId, t: VarId) -> Result<(VarId, VarId), GraphError> {
    let tn = row_dot(g, t, n)?;
    let tn = expand_dims(g, tn, 1)?;
    let normal_part = mul(g, tn, n)?;
    let t_in = sub(g, t, normal_part)?;
    let t_hat = unit_rows(g, t_in)?;
    let u_hat = cross(g, n, t_hat)?;
    Ok((t_hat, u_hat))
}

/// The least-squares surface gradient `(∂f/∂l, ∂f/∂m)` of a per-panel quantity `f` `[N]` over
/// the structured neighbours of `surface`, with each neighbour's offset measured along the
/// surface: from the panel's centre to the midpoint of the shared edge in the panel's plane,
/// then on to the neighbour's centre with the neighbour unfolded about the shared edge into
/// the panel's plane (a rotation about the edge taking the neighbour's normal to the
/// panel's). On a flat patch this is the chord between the centres; across a corner its
/// length is the distance along the surface and its direction does not depend on how far the
/// neighbour lies out of the panel's plane. `nodes` `[n_nodes, 3]` are the nodes `geo` was
/// built from.
///
/// # Errors
/// [`GraphError`] from building.
pub fn surface_gradient_unfolded(
    g: &mut Graph,
    surface: &Surface,
    nodes: VarId,
    geo: &PanelGeometry,
    f: VarId,
) -> Result<(VarId, VarId), GraphError> {
    let idx = stencil_indices(surface);
    let edges = stencil_edges(surface);
    let n_panels = surface.n_panels();
    let mut offsets = Vec::with_capacity(4);
    for (s, ix) in idx.iter().enumerate() {
        let (a_idx, b_idx) = &edges[s];
        let a = gather(g, nodes, 0, a_idx)?;
        let b = gather(g, nodes, 0, b_idx)?;
        let ab = anguilla_ops::add(g, a, b)?;
        let mid = scale(g, ab, 0.5)?;
        let t = sub(g, b, a)?;
        let c_nb = gather(g, geo.centres, 0, ix)?;
        let n_nb = gather(g, geo.normals, 0, ix)?;
        let to_edge = sub(g, mid, geo.centres)?;
        let from_edge = sub(g, c_nb, mid)?;
        let (t_p, u_p) = hinge_frame(g, geo.normals, t)?;
        let (t_q, u_q) = hinge_frame(g, n_nb, t)?;
        let along = row_dot(g, from_edge, t_q)?;
        let across = row_dot(g, from_edge, u_q)?;
        let along = expand_dims(g, along, 1)?;
        let across = expand_dims(g, across, 1)?;
        let along_p = mul(g, along, t_p)?;
        let across_p = mul(g, across, u_p)?;
        let unfolded = anguilla_ops::add(g, along_p, across_p)?;
        let off = anguilla_ops::add(g, to_edge, unfolded)?;
        // A missing neighbour contributes nothing (zero offset and zero difference).
        let present: Vec<f64> = surface.neighbours().iter().map(|nb| if nb[s].is_some() { 1.0 } else { 0.0 }).collect();
        let present = g.constant(Array::new([n_panels, 1], present));
        let off = mul(g, off, present)?;
        offsets.push(project_on_frame(g, geo, off)?);
    }
    least_squares_gradient(g, &idx, &offsets, f)
}

/// Node index vectors `(a, b)` of the edge each neighbour slot crosses; where the slot has no
/// neighbour, the panel's diagonal from corner 0 to corner 2 (never of zero length on a live
/// panel, so the masked offset's hinge frame stays finite).
fn stencil_edges(surface: &Surface) -> [(Indices, Indices); 4] {
    let n_span = surface.n_span();
    let grid: Vec<[usize; 4]> = (0..surface.n_panels())
        .map(|p| {
            let (i, j) = surface.grid_index(p);
            [i * n_span + j, (i + 1) * n_span + j, (i + 1) * n_span + j + 1, i * n_span + j + 1]
        })
        .collect();
    // −chord: (i, j+1)–(i, j); +chord: (i+1, j)–(i+1, j+1); −span: (i, j)–(i+1, j);
    // +span: (i+1, j+1)–(i, j+1) (as `Surface` pairs them).
    let ends = [(3, 0), (1, 2), (0, 1), (2, 3)];
    std::array::from_fn(|s| {
        let (ea, eb) = ends[s];
        let pick = |e: usize, fallback: usize| {
            Indices::vector(
                grid.iter()
                    .zip(surface.neighbours())
                    .map(|(c, nb)| if nb[s].is_some() { c[e] } else { c[fallback] })
                    .collect(),
            )
        };
        (pick(ea, 0), pick(eb, 2))
    })
}

/// Solves the 2×2 normal equations of the least-squares gradient from the neighbours'
/// in-plane offsets `(o_l, o_m)` per slot.
fn least_squares_gradient(
    g: &mut Graph,
    idx: &[Indices; 4],
    offsets: &[(VarId, VarId)],
    f: VarId,
) -> Result<(VarId, VarId), GraphError> {
    let mut sums: Option<[VarId; 5]> = None;
    for (ix, &(ol, om)) in idx.iter().zip(offsets) {
        let f_nb = gather(g, f, 0, ix)?;
        let df = sub(g, f_nb, f)?;
        let terms = [square(g, ol)?, mul(g, ol, om)?, square(g, om)?, mul(g, ol, df)?, mul(g, om, df)?];
        sums = Some(match sums {
            None => terms,
            Some(acc) => {
                let mut out = acc;
                for k in 0..5 {
                    out[k] = anguilla_ops::add(g, acc[k], terms[k])?;
                }
                out
            }
        });
    }
    let [a, b, d, r1, r2] = sums.expect("four stencil slots");
    let ad = mul(g, a, d)?;
    let bb = square(g, b)?;
    let det = sub(g, ad, bb)?;
    let dr1 = mul(g, d, r1)?;
    let br2 = mul(g, b, r2)?;
    let num_l = sub(g, dr1, br2)?;
    let ar2 = mul(g, a, r2)?;
    let br1 = mul(g, b, r1)?;
    let num_m = sub(g, ar2, br1)?;
    Ok((div(g, num_l, det)?, div(g, num_m, det)?))
}

/// Adds the steady, wake-free solution on the closed `surface` with node coordinates `nodes`
/// `[n_nodes, 3]` (m) in the free stream `free_stream_m_s` `[3]` (the fluid's velocity
/// relative to the body) and fluid density `density_kg_per_m3` to `g`.
///
/// # Errors
/// [`FluidError::OpenSurface`] for an open surface; [`FluidError::Graph`] from building.
pub fn steady_flow(
    g: &mut Graph,
    surface: &Surface,
    nodes: VarId,
    free_stream_m_s: VarId,
    density_kg_per_m3: f64,
) -> Result<SteadyFlow, FluidError> {
    if surface.closure() != Closure::Closed {
        return Err(FluidError::OpenSurface {
            surface: surface.name().to_string(),
            reason: "it was built as an open sheet".into(),
        });
    }
    let geo = panel_geometry(g, surface.topology(), nodes)?;
    let vn = einsum(g, "jd,d->j", &[geo.normals, free_stream_m_s])?;
    let sigma = neg(g, vn)?;
    let (doublet, source) = influence(g, surface.topology(), nodes, geo.centres)?;
    let b_sigma = mat_vec(g, source, sigma)?;
    let rhs = neg(g, b_sigma)?;
    let mu = solve(g, doublet, rhs)?;
    let (mu_l, mu_m) = surface_gradient_unfolded(g, surface, nodes, &geo, mu)?;
    let v_l = einsum(g, "jd,d->j", &[geo.l_hat, free_stream_m_s])?;
    let v_m = einsum(g, "jd,d->j", &[geo.m_hat, free_stream_m_s])?;
    let q_l = sub(g, v_l, mu_l)?;
    let q_m = sub(g, v_m, mu_m)?;
    let ql_vec = einsum(g, "j,jd->jd", &[q_l, geo.l_hat])?;
    let qm_vec = einsum(g, "j,jd->jd", &[q_m, geo.m_hat])?;
    let velocity = anguilla_ops::add(g, ql_vec, qm_vec)?;
    let ql2 = square(g, q_l)?;
    let qm2 = square(g, q_m)?;
    let q2 = anguilla_ops::add(g, ql2, qm2)?;
    let v2 = einsum(g, "d,d->", &[free_stream_m_s, free_stream_m_s])?;
    let ratio = div(g, q2, v2)?;
    let minus_ratio = neg(g, ratio)?;
    let cp = shift(g, minus_ratio, 1.0)?;
    let cp_area = mul(g, cp, geo.areas_m2)?;
    let f_dir = einsum(g, "j,jd->d", &[cp_area, geo.normals])?;
    let f_scaled = mul(g, f_dir, v2)?;
    let force = scale(g, f_scaled, -0.5 * density_kg_per_m3)?;
    Ok(SteadyFlow {
        geometry: geo,
        doublet,
        source,
        sigma_m_s: sigma,
        mu_m2_s: mu,
        grad_mu_m_s: (mu_l, mu_m),
        velocity_m_s: velocity,
        cp,
        force_n: force,
    })
}

/// The node coordinates of a surface as a graph input with the given values.
pub fn node_input(g: &mut Graph, name: &str, x: &[f64]) -> VarId {
    g.input_with(name, Array::new([x.len() / 3, 3], x.to_vec()))
}
