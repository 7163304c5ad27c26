//! Unsteady panel method and boundary layer of the swimming body.
//!
//! - `boundary_layer`: Thwaites' laminar boundary layer on a batch of marching lines (graph
//!   operations), the laminar separation point, and the maps between panels and stations.

mod boundary_layer;
#[cfg(test)]
mod boundary_layer_tests;

pub use boundary_layer::{
    BoundaryLayer, BoundaryLayerCheck, BoundaryLayerError, BoundaryLayerOptions, LaminarSeparation, PanelStations,
    SEPARATION_LAMBDA, ThwaitesQuadrature, check_stations, laminar_separation, panel_mean, panel_stations,
    thwaites_boundary_layer,
};
