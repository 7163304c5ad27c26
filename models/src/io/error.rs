//! The io module's error type.

/// An error reading or writing a file.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IoError {
    /// The file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        message: String,
    },
    /// The file's contents are malformed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file (or `<string>` when parsing text).
        path: String,
        /// 1-based line number.
        line: usize,
        /// What was expected and what was found.
        message: String,
    },
}
