//! The one error type for a file that could not be read or parsed (scenario and lab TOML,
//! SUMO nets and outputs). Each loader wraps it in its own error enum next to what only it can
//! get wrong (an invalid value, a missing lane).

use std::path::{Path, PathBuf};

/// A file could not be read, or its content is malformed; the message names the file.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The content is malformed (the parser's message names the field or line).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl FileError {
    /// Read `path` to a string.
    pub fn read(path: &Path) -> Result<String, FileError> { std::fs::read_to_string(path).map_err(|source| FileError::Io { file: path.to_path_buf(), source }) }

    /// A parse error of `path`.
    pub fn parse(path: &Path, message: impl Into<String>) -> FileError { FileError::Parse { file: path.to_path_buf(), message: message.into() } }
}
