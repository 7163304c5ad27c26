//! The panel method: constant-strength source–doublet quadrilaterals on structured surfaces,
//! registered on the graph.
//!
//! - `surface`: [`Surface`], a validated structured quad surface (closed bodies, open sheets,
//!   collapsed rows, seams, neighbours, an optional trailing edge).
//! - `bodies`: generators — [`sphere`], [`prolate_spheroid`], [`rectangular_wing`],
//!   [`eel_body`].
//! - `panels`: [`panel_geometry`], centres, normals, areas and frames as graph values.
//! - `influence`: [`influence`], the doublet and source influence matrices as a model operation
//!   with hand-derived forward and reverse rules (`kernel` holds the loops), and
//!   [`doublet_potential`], the fused doublet-only potential of a wake over the rows shed so far.
//! - `steady`: [`steady_flow`], a closed body in a steady free stream without a wake.
//! - `kinematics`: prescribed motions ([`rigid_steady`], [`heave`], [`pitch`],
//!   [`constant_acceleration`], [`travelling_wave`]) and the mid-step meshes ([`step_meshes`]).
//! - `unsteady`: [`unsteady_flow`], the time march on `scan` with a shed wake.
//! - `boundary_layer`: Thwaites' laminar boundary layer on a batch of marching lines (graph
//!   operations), the laminar separation point, and the maps between panels and stations.
//! - `forces`: skin [`friction`] from the boundary layer and the [`total_force`] model.
//! - `output`: ParaView time series of a surface and its wake ([`write_time_series`]), the
//!   frames of an unsteady run ([`unsteady_frames`]) and force-history plots.
//! - `cases`: the validation cases of `anguilla simulate flow` ([`run_flow_case`]).
//! - `step_check`: [`StepCheck`], the march's run-time checks of each step's mesh and doublet
//!   strengths.
//! - `error`: [`FluidError`].
//!
//! # Conventions
//! - **Nodes and panels.** Node `(i, j)` of an `n_chord × n_span` grid is at index
//!   `i·n_span + j`; panel `(i, j)` has grid corners `(i, j)`, `(i+1, j)`, `(i+1, j+1)`,
//!   `(i, j+1)` (as `geometry::PanelMesh`). Solves work on the *live* panels
//!   ([`Surface::live_index`], [`Surface::grid_index`]): zero-area panels on collapsed rows
//!   carry no unknown.
//! - **Normals point out of the body** (to the declared upper side of an open sheet). The
//!   influence kernel takes corners in *kernel order*, counter-clockwise seen from the normal's
//!   side, `n̂ = (R3 − R1) × (R4 − R2)/‖…‖`; [`Surface::topology`] reorders the grid corners
//!   when the grid order points inward ([`Orientation`]).
//! - **Frame.** `m̂` points from the centre to the midpoint of edge R3–R4,
//!   `m̂ = (R3 − R1 + R4 − R2)/‖…‖`, and `l̂ = m̂ × n̂`; `(l̂, m̂, n̂)` is right-handed. The
//!   collocation point is the centre `¼ΣR_k`, on the panel's mean plane.
//! - **Signs (Katz & Plotkin, as BENCHMARKS.md B5).** `μ = −φ` on the surface with a zero
//!   perturbation potential inside the body; the potential jumps by `−μ` from a panel's inner
//!   to its outer side. The unit-doublet influence of a panel on its own collocation point is
//!   `C_ii = +½` (the limit from inside), and `Σ_j C_ij = +1` at a point inside a closed body
//!   (0 outside). Sources are outflows of potential `−(1/4π)∫dS/r`, and the no-penetration
//!   condition makes `σ = −V·n̂` with `V` the fluid's velocity relative to the body (with
//!   `n̂` the outward normal; B5's "−V_rel·n_in" reads with the opposite normal and
//!   potential). The tangential perturbation velocity is `−∇_s μ`, so the surface velocity
//!   is `Q = V_t − ∇_s μ` and `Cp = 1 − |Q|²/|V|²` (steady).
//! - **Wake sheets** use the same [`influence`] operation with an open [`Surface`] or any
//!   [`PanelTopology`]: a wake panel with strength `μ_w` makes the potential jump by `−μ_w`
//!   from its lower to its upper (normal) side. With the trailing edge of
//!   [`Surface::trailing_edge`], the Morino condition reads `μ_w = μ_upper − μ_lower`.
//! - **Derivatives.** The influence operation's forward and reverse rules are model
//!   operations ([`InfluenceJvp`], [`InfluenceVjp`]) that decline second derivatives. At a
//!   collapsed edge (two coincident corners) the derivative is that of the triangle: exact for
//!   perturbations that keep the coincident corners together, as every parametrized motion of
//!   the body does.
mod bodies;
mod boundary_layer;
#[cfg(test)]
mod boundary_layer_tests;
mod cases;
mod error;
mod forces;
mod influence;
mod kernel;
mod kinematics;
mod output;
mod panels;
mod steady;
mod step_check;
mod surface;
#[cfg(test)]
mod tests;
mod unsteady;
#[cfg(test)]
mod unsteady_tests;

pub use bodies::{WingOptions, eel_body, eel_surface, naca_half_thickness, prolate_spheroid, rectangular_wing, sphere};
pub use boundary_layer::{
    BoundaryLayer, BoundaryLayerCheck, BoundaryLayerError, BoundaryLayerOptions, LaminarSeparation, PanelStations,
    SEPARATION_LAMBDA, ThwaitesQuadrature, check_stations, laminar_separation, panel_mean, panel_stations,
    thwaites_boundary_layer,
};
pub use cases::{
    FlowBody, FlowCase, FlowMotion, FlowRun, PanelTable, SeparationEntry, ViscousTable, run_flow_case,
    run_flow_case_with,
};
pub use error::FluidError;
pub use forces::{Friction, MarchingLines, friction, total_force};
pub use influence::{
    DoubletPotential, DoubletPotentialJvp, DoubletPotentialVjp, Influence, InfluenceJvp, InfluenceVjp, PanelTopology,
    doublet_potential, influence, influence_values, influence_vjp_values,
};
pub use kinematics::{
    Kinematics, StepMeshes, constant_acceleration, heave, pitch, rigid_steady, step_meshes, travelling_wave,
};
pub use output::{
    CellField, FlowFrame, WakeSheet, force_history_plot, frame_grid, frame_variables, unsteady_frames,
    write_time_series, write_time_series_with,
};
pub use panels::{PanelGeometry, panel_geometry};
pub use steady::{SteadyFlow, node_input, steady_flow, surface_gradient, surface_gradient_unfolded};
pub use step_check::{Checked, StepCheck};
pub use surface::{Closure, NEIGHBOUR_SLOTS, Orientation, Surface, SurfaceOptions, TrailingEdge};
pub use unsteady::{UnsteadyFlow, UnsteadyOptions, unsteady_flow};
