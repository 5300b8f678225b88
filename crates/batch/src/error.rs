//! Typed errors of the batch crate. Every error a user can cause names the
//! file and, where there is one, the line and key.
use std::path::PathBuf;

use thiserror::Error;

/// Errors from reading a batch spec, expanding it, or writing results.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum BatchError {
    /// A batch spec (or a base model/controller spec) is malformed: names the
    /// file, line and key.
    #[error("{file}:{line}: {key}: {message}", file = file.display())]
    Spec {
        file: PathBuf,
        line: usize,
        key: String,
        message: String,
    },
    /// A TOML parse error from a file, with its line when the parser gives one.
    #[error("{file}:{line}: {message}", file = file.display())]
    Toml {
        file: PathBuf,
        line: usize,
        message: String,
    },
    /// A sweep override cannot be applied to the base document.
    #[error("{file}: cannot set `{key}`: {message}", file = file.display())]
    Override {
        file: PathBuf,
        key: String,
        message: String,
    },
    /// `--shard` is malformed or out of range.
    #[error("bad shard `{0}`: {1}")]
    Shard(String, String),
    /// A file could not be read or written.
    #[error("{path}: {source}", path = path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A results file could not be parsed.
    #[error("{path}: {message}", path = path.display())]
    Results { path: PathBuf, message: String },
    /// Output folders of different studies: a run into a folder that holds
    /// another study's results, or a merge of two studies. The message
    /// names the folders and what differs.
    #[error("{0}")]
    Study(String),
}

impl BatchError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> BatchError {
        BatchError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Result alias of the batch crate.
pub type Result<T> = std::result::Result<T, BatchError>;

/// The 1-based line of byte `offset` in `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// Converts a toml deserialization error of `file` (whose text is `text`)
/// into a [`BatchError::Toml`] with its line.
pub fn toml_error(file: &std::path::Path, text: &str, e: &toml::de::Error) -> BatchError {
    let line = e.span().map(|s| line_of(text, s.start)).unwrap_or(1);
    BatchError::Toml {
        file: file.to_path_buf(),
        line,
        message: e.message().trim().to_string(),
    }
}
