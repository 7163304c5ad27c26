//! Errors of optimization and estimation set-up and of their files (histories, summaries).
//!
//! Model failures during a run are not errors: they are values the optimizer reacts to, and a
//! run that ends because of them reports the status `model_failure`.

use anguilla_graph::{EvalError, GraphError};

/// Why a problem could not be set up, or a history or summary could not be read or written.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OptimizeError {
    /// The problem definition is inconsistent (lengths, bounds, scalers, missing marks).
    #[error("{0}")]
    InvalidProblem(String),
    /// Compiling or differentiating the graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// The model failed where it must not (at a point needed before any optimization step).
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What failed.
        message: String,
    },
    /// A history file has a line that cannot be used (other than a truncated last line).
    #[error("{path}:{line}: {message}")]
    History {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
}
