//! The energy cost of swimming (paper §II.F; reference study §6): the work the pump does on the
//! module per stroke, `W` (J, the structure's applied work at the peak pressure,
//! [`OutputKind::AppliedWork`](crate::structure::OutputKind::AppliedWork)), spent `f` times a
//! second while the body swims at `U`: the cost of transport `CoT = W·f/U` (J/m).

use super::error::EelError;
use anguilla_graph::{Graph, VarId};
use anguilla_ops::{div, mul};

/// Adds `CoT = W·f/U` (J/m) for the applied work `work_j` (J), the frequency `frequency_hz`
/// (Hz) and the swimming speed `speed_m_s` (m/s), all scalars.
///
/// # Errors
/// Shape errors from the graph.
#[track_caller]
pub fn cost_of_transport(
    g: &mut Graph,
    work_j: VarId,
    frequency_hz: VarId,
    speed_m_s: VarId,
) -> Result<VarId, EelError> {
    let power_w = mul(g, work_j, frequency_hz)?;
    Ok(div(g, power_w, speed_m_s)?)
}
