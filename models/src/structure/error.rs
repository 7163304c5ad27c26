//! The structure model's errors.

use anguilla_graph::{EvalError, GraphError};

/// An error of the structural model: bad materials, meshes or loads, failed solves.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StructureError {
    /// A material name that is not in `CLI.md`.
    #[error("unknown material '{0}' (expected neo_hookean, gent, yeoh, mooney_rivlin, ogden or mullins)")]
    UnknownMaterial(String),
    /// A parameter the material needs was not given.
    #[error("material {material}: parameter '{key}' is missing")]
    MissingParameter {
        /// The material.
        material: String,
        /// The missing key.
        key: String,
    },
    /// A parameter key the material does not take.
    #[error("material {material}: unknown parameter '{key}' (expected {expected})")]
    UnknownParameter {
        /// The material.
        material: String,
        /// The key given.
        key: String,
        /// The keys it takes.
        expected: String,
    },
    /// A parameter value outside the law's valid range.
    #[error("material {material}: invalid parameter {key} = {value}: {reason}")]
    InvalidParameter {
        /// The material.
        material: String,
        /// The key.
        key: String,
        /// The value given.
        value: f64,
        /// The condition it breaks.
        reason: String,
    },
    /// A deformation outside the domain of a law or element (`det F ≤ 0`, Gent's limit).
    #[error("{0}")]
    Domain(String),
    /// A malformed mesh, load or boundary condition.
    #[error("{0}")]
    Mesh(String),
    /// An iterative solve that did not converge.
    #[error("{0}")]
    NotConverged(String),
    /// Load stepping could not reach the requested pressure.
    #[error(
        "the structure cannot carry {target_pa:.6e} Pa: load stepping reached {reached_pa:.6e} Pa after {steps} steps, then the increment fell below {min_increment_pa:.3e} Pa ({last_failure})"
    )]
    LoadNotCarried {
        /// The requested load (Pa).
        target_pa: f64,
        /// The largest load at which a solution was found (Pa).
        reached_pa: f64,
        /// Converged load steps taken.
        steps: usize,
        /// The smallest increment tried (Pa).
        min_increment_pa: f64,
        /// The last solver failure.
        last_failure: String,
    },
    /// Building the model's graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Running the model's program failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
}
