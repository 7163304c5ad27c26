//! The fluid model's errors.

use anguilla_graph::GraphError;

/// An error of the panel method: a surface that cannot carry panels, or a failed graph build.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FluidError {
    /// A node coordinate that is NaN or infinite.
    #[error("panel surface '{surface}': node ({i}, {j}) (index {index}) is not finite: {value:?}")]
    NonFiniteNode {
        /// The surface's name.
        surface: String,
        /// Chordwise index.
        i: usize,
        /// Spanwise index.
        j: usize,
        /// Node index `i·n_span + j`.
        index: usize,
        /// The coordinates (m).
        value: [f64; 3],
    },
    /// A panel of zero area that is not on a collapsed row.
    #[error(
        "panel surface '{surface}': panel ({i}, {j}) has zero area ({area_m2:.3e} m²) and is not on a collapsed row"
    )]
    ZeroAreaPanel {
        /// The surface's name.
        surface: String,
        /// Chordwise index.
        i: usize,
        /// Spanwise index.
        j: usize,
        /// Its area (m²).
        area_m2: f64,
    },
    /// A panel whose normal points against its neighbours' (a fold in the surface).
    #[error(
        "panel surface '{surface}': panel ({i}, {j}) is folded: its normal is opposite its neighbour ({ni}, {nj})'s (cosine {cosine:.3})"
    )]
    FoldedPanel {
        /// The surface's name.
        surface: String,
        /// Chordwise index.
        i: usize,
        /// Spanwise index.
        j: usize,
        /// The neighbour's chordwise index.
        ni: usize,
        /// The neighbour's spanwise index.
        nj: usize,
        /// Cosine of the angle between the two normals.
        cosine: f64,
    },
    /// An open surface where a closed body is needed.
    #[error("panel surface '{surface}' is open ({reason}); a closed body is needed here")]
    OpenSurface {
        /// The surface's name.
        surface: String,
        /// Which boundary is open.
        reason: String,
    },
    /// A closed surface whose enclosed volume is not positive (normals inward) or depends on
    /// the origin (a hole or self-intersection).
    #[error("panel surface '{surface}' is inside out or not closed: {reason}")]
    InsideOut {
        /// The surface's name.
        surface: String,
        /// The volumes found.
        reason: String,
    },
    /// Inconsistent sizes or options.
    #[error("{0}")]
    InvalidInput(String),
    /// Building the graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
}
