//! Panel geometry as graph values: centres (the collocation points), outward unit normals,
//! areas and the in-plane frame `(l̂, m̂)` of every panel, built from the node variable with
//! fine-grained operations (gather, cross, norm, ...), so every derivative is graph traversal.
//!
//! The formulas are those of the influence kernel, so the collocation point of a panel lies on
//! its own plane and its self-influence is the Dirichlet `+½`:
//! `R_c = ¼ΣR_k`, `c = (R3 − R1) × (R4 − R2)`, `n̂ = c/‖c‖`, `A = ½‖c‖`,
//! `m̂ = (R3 − R1 + R4 − R2)/‖…‖` (towards the midpoint of edge R3–R4), `l̂ = m̂ × n̂`.

use super::influence::PanelTopology;
use anguilla_graph::{Graph, GraphError, VarId, scale};
use anguilla_ops::{Indices, add, cross, div, expand_dims, gather, norm, sub};

/// Per-panel geometry variables of a [`PanelTopology`] (N panels).
#[derive(Copy, Clone, Debug)]
pub struct PanelGeometry {
    /// Centres, the collocation points, `[N, 3]` (m).
    pub centres: VarId,
    /// Unit normals (outward for a body), `[N, 3]`.
    pub normals: VarId,
    /// Areas `[N]` (m²).
    pub areas_m2: VarId,
    /// In-plane unit vector `l̂ = m̂ × n̂`, `[N, 3]`.
    pub l_hat: VarId,
    /// In-plane unit vector `m̂`, `[N, 3]`.
    pub m_hat: VarId,
}

/// Adds the geometry of the panels `topology` over `nodes` `[n_nodes, 3]` to `g`.
///
/// # Errors
/// [`GraphError::Shape`] when `nodes` does not have shape `(n_nodes, 3)`.
pub fn panel_geometry(g: &mut Graph, topology: &PanelTopology, nodes: VarId) -> Result<PanelGeometry, GraphError> {
    let r: Vec<VarId> = (0..4)
        .map(|c| gather(g, nodes, 0, &Indices::vector(topology.corners().iter().map(|p| p[c]).collect())))
        .collect::<Result<_, _>>()?;
    let s01 = add(g, r[0], r[1])?;
    let s23 = add(g, r[2], r[3])?;
    let sum = add(g, s01, s23)?;
    let centres = scale(g, sum, 0.25)?;
    let d1 = sub(g, r[2], r[0])?;
    let d2 = sub(g, r[3], r[1])?;
    let c = cross(g, d1, d2)?;
    let c_norm = norm(g, c, &[1])?;
    let areas_m2 = scale(g, c_norm, 0.5)?;
    let c_norm_col = expand_dims(g, c_norm, 1)?;
    let normals = div(g, c, c_norm_col)?;
    let v = add(g, d1, d2)?;
    let v_norm = norm(g, v, &[1])?;
    let v_norm_col = expand_dims(g, v_norm, 1)?;
    let m_hat = div(g, v, v_norm_col)?;
    let l_hat = cross(g, m_hat, normals)?;
    Ok(PanelGeometry { centres, normals, areas_m2, l_hat, m_hat })
}
