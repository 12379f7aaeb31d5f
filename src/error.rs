//! The library's one error type.

use std::path::PathBuf;

/// Every error the `ulag` library can return. The CLI wraps these with `anyhow` at its edge.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration file could not be parsed as TOML.
    #[error("config file {path}: malformed TOML: {message}")]
    ConfigSyntax { path: PathBuf, message: String },

    /// A configuration key does not exist.
    #[error("unknown config key `{key}`; known keys here: {known}")]
    UnknownKey { key: String, known: String },

    /// A configuration value has the wrong type (e.g. a string where a number is expected).
    #[error("config key `{key}`: {message}")]
    ConfigType { key: String, message: String },

    /// A configuration or run parameter lies outside its allowed range.
    #[error("`{key}` = {value} is out of range: expected {expected}")]
    OutOfRange {
        key: String,
        value: String,
        expected: String,
    },

    /// A `--set KEY=VALUE` override is not of that form.
    #[error("override `{0}` is not of the form KEY=VALUE (e.g. servo.max_step_m=0.003)")]
    BadOverride(String),

    /// A retargeting mode name that is not known.
    #[error("unknown mode `{0}`; expected one of: none, nearest, icp, uar, uar-pf")]
    UnknownMode(String),

    /// An I/O error on a named file. The cause is part of the message (and not also a
    /// `source`, which `{:#}` would print a second time).
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },

    /// An encoder failed (PNG, CSV, JSON) while writing a named file.
    #[error("{path}: could not write: {message}")]
    Encode { path: PathBuf, message: String },

    /// A file (CSV, JSON) could not be decoded while reading it.
    #[error("could not read {path}: {message}")]
    Decode { path: PathBuf, message: String },

    /// A PLY file is malformed or unsupported.
    #[error("{path}: {message}")]
    Ply { path: PathBuf, message: String },

    /// A grid run, resume or merge cannot proceed.
    #[error("{context}: {message}")]
    Run { context: String, message: String },

    /// A backend (CPU or GPU) failed to run a stage.
    #[error("backend `{backend}`: {message}")]
    Backend { backend: String, message: String },

    /// A value in a configuration file has the wrong type; names the file and the key.
    #[error("{}: {key}: {message}", path.display())]
    ConfigFileType {
        path: PathBuf,
        key: String,
        message: String,
    },
}

impl Error {
    /// Wrap an `std::io::Error` with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            cause,
        }
    }

    /// An encoder (PNG, CSV, JSON, SVG) failed writing `path`.
    pub fn encode(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> Self {
        Error::Encode {
            path: path.into(),
            message: e.to_string(),
        }
    }

    /// `path` could not be read as expected: `message` says where and why.
    pub fn decode(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Decode {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An out-of-range error for `key`.
    pub fn range(key: &str, value: impl std::fmt::Display, expected: impl Into<String>) -> Self {
        Error::OutOfRange {
            key: key.to_string(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
