//! The models crate's error type.

use anguilla_graph::{EvalError, GraphError};
use anguilla_solvers::OptimizeError;

/// An error from building or running a model or benchmark workload.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Building or transforming the model's graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Running a compiled program of the model failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// Setting up an optimization or estimation problem failed.
    #[error(transparent)]
    Optimize(#[from] OptimizeError),
    /// An option has a value the model or workload cannot use.
    #[error("{option}: {message}")]
    InvalidOption {
        /// The option, as the user spelled it (`--size`).
        option: String,
        /// What was expected and what was found.
        message: String,
    },
}
