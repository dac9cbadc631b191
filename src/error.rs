//! Library errors. Each names what was wrong (file, line, field) and what was expected.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A value given by the user (flag, config field) is out of range or malformed.
    #[error("invalid `{field}`: expected {expected}")]
    Invalid { field: String, expected: String },

    /// A data table or input file has a malformed line.
    #[error("{file}, line {line}: expected {expected}")]
    Data {
        file: String,
        line: usize,
        expected: String,
    },

    /// A configuration / scene file could not be read or parsed.
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },

    /// An input file (image, map, PPG, checkpoint) is unreadable or not what was expected.
    #[error("{path}: expected {expected}")]
    Input { path: PathBuf, expected: String },

    /// Training produced a non-finite loss; the last good checkpoint is kept.
    #[error("{0}")]
    Diverged(String),

    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },

    /// Something that should not happen whatever the input (a bug): exit code 1.
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    pub fn invalid(field: impl Into<String>, expected: impl Into<String>) -> Self {
        Error::Invalid {
            field: field.into(),
            expected: expected.into(),
        }
    }

    pub fn data(file: impl Into<String>, line: usize, expected: impl Into<String>) -> Self {
        Error::Data {
            file: file.into(),
            line,
            expected: expected.into(),
        }
    }

    pub fn input(path: impl Into<PathBuf>, expected: impl Into<String>) -> Self {
        Error::Input {
            path: path.into(),
            expected: expected.into(),
        }
    }

    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Exit code for the CLI: 2 for bad input, 1 for internal failures.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Internal(_) | Error::Diverged(_) => 1,
            _ => 2,
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
