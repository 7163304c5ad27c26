//! The assimilation module's error type.

use crate::structure::StructureError;

/// An error reading measured data, evaluating a model at it, or fitting one.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssimilationError {
    /// A malformed data file: the file, the 1-based line, the column and what is wrong.
    #[error("{file}:{line}: column '{column}': {message}")]
    Data {
        /// The file as the user named it.
        file: String,
        /// 1-based line number in the file (1 is the header).
        line: usize,
        /// The column name.
        column: String,
        /// What was expected and what was found.
        message: String,
    },
    /// A data file problem not tied to one cell (a missing column, too few rows).
    #[error("{file}: {message}")]
    File {
        /// The file as the user named it.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// A model that cannot be evaluated at a row (outside a law's domain, a load the
    /// structure cannot carry): the file line of the row and the model's message.
    #[error("{file}:{line}: {model}: {message}")]
    Row {
        /// The data file.
        file: String,
        /// 1-based line of the row.
        line: usize,
        /// The model.
        model: String,
        /// The model's message.
        message: String,
    },
    /// An option or parameter the pipeline cannot use.
    #[error("{option}: {message}")]
    InvalidOption {
        /// The option or parameter, as the user spelled it.
        option: String,
        /// What was expected and what was found.
        message: String,
    },
    /// The structure model failed (materials, finite elements).
    #[error(transparent)]
    Structure(#[from] StructureError),
    /// A fit could not be run.
    #[error("fit: {0}")]
    Fit(String),
}
