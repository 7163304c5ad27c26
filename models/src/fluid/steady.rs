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
//!   projected on the panel's frame (the analytic 2×2 normal equations per panel);
//! - `Q = (V·l̂ − ∂μ/∂l) l̂ + (V·m̂ − ∂μ/∂m) m̂` (the normal part `V·n̂ + σ` is zero);
//! - `Cp = 1 − |Q|²/|V|²`, force `F = −½ρ|V|² Σ_j Cp_j A_j n̂_j` (N).

use super::error::FluidError;
use super::influence::influence;
use super::panels::{PanelGeometry, panel_geometry};
use super::surface::{Closure, Surface};
use anguilla_graph::{Array, Graph, GraphError, VarId, scale};
use anguilla_ops::{Indices, div, einsum, gather, mat_vec, mul, neg, shift, solve, square, sub, sum};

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
/// the structured neighbours of `surface`, from the panel geometry `geo`.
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
    let mut sums: Option<[VarId; 5]> = None;
    for ix in &idx {
        let c_nb = gather(g, geo.centres, 0, ix)?;
        let off = sub(g, c_nb, geo.centres)?;
        let ol_v = mul(g, off, geo.l_hat)?;
        let ol = sum(g, ol_v, &[1])?;
        let om_v = mul(g, off, geo.m_hat)?;
        let om = sum(g, om_v, &[1])?;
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
    let (mu_l, mu_m) = surface_gradient(g, surface, &geo, mu)?;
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
