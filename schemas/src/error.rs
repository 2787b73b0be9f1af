//! Errors of loading vehicle, scenario and table files: each one names the file, the key and the reason.

use std::fmt;
use std::path::{Path, PathBuf};

/// A file that could not be read or does not describe what it should.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    /// The file could not be read at all.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file was read but a key is missing, unknown, of the wrong type or out of range.
    #[error("{}: {}", path.display(), problem)]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Which key, where and why.
        problem: Problem,
    },
}

/// One problem with one key of a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Dotted key path (`driver.speed_kmh`), or empty for the whole file.
    pub key: String,
    /// 1-based line of the problem, where known.
    pub line: Option<usize>,
    /// Why the value is refused, without a trailing period.
    pub reason: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(line) = self.line {
            write!(f, "line {line}: ")?;
        }
        if self.key.is_empty() {
            write!(f, "{}", self.reason)
        } else {
            write!(f, "key `{}`: {}", self.key, self.reason)
        }
    }
}

impl LoadError {
    /// A problem with one key of the file at `path`.
    pub fn invalid(path: &Path, key: impl Into<String>, reason: impl Into<String>) -> Self {
        LoadError::Invalid {
            path: path.to_path_buf(),
            problem: Problem {
                key: key.into(),
                line: None,
                reason: reason.into(),
            },
        }
    }

    /// A problem at a line of the file at `path`.
    pub fn at_line(
        path: &Path,
        line: usize,
        key: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        LoadError::Invalid {
            path: path.to_path_buf(),
            problem: Problem {
                key: key.into(),
                line: Some(line),
                reason: reason.into(),
            },
        }
    }

    /// The problem, when the file was read.
    pub fn problem(&self) -> Option<&Problem> {
        match self {
            LoadError::Invalid { problem, .. } => Some(problem),
            LoadError::Io { .. } => None,
        }
    }
}

/// Checks that collect every problem of a file and report the first one.
pub(crate) struct Checker<'a> {
    pub path: &'a Path,
    pub first: Option<LoadError>,
}

impl<'a> Checker<'a> {
    pub fn new(path: &'a Path) -> Self {
        Checker { path, first: None }
    }

    pub fn fail(&mut self, key: &str, reason: String) {
        if self.first.is_none() {
            self.first = Some(LoadError::invalid(self.path, key, reason));
        }
    }

    /// A finite number strictly greater than zero.
    pub fn positive(&mut self, key: &str, v: f64) {
        if !v.is_finite() || v <= 0.0 {
            self.fail(
                key,
                format!("must be a finite number greater than 0, got {v}"),
            );
        }
    }

    /// A finite number at or above zero.
    pub fn non_negative(&mut self, key: &str, v: f64) {
        if !v.is_finite() || v < 0.0 {
            self.fail(
                key,
                format!("must be a finite number at or above 0, got {v}"),
            );
        }
    }

    /// A finite number within `[lo, hi]`.
    pub fn within(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        if !v.is_finite() || v < lo || v > hi {
            self.fail(key, format!("must lie within {lo}..={hi}, got {v}"));
        }
    }

    /// Any finite number.
    pub fn finite(&mut self, key: &str, v: f64) {
        if !v.is_finite() {
            self.fail(key, format!("must be a finite number, got {v}"));
        }
    }

    pub fn finish(self) -> Result<(), LoadError> {
        match self.first {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// Reads a TOML file into `T`, naming the key path of any problem.
pub(crate) fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_toml(path, &text)
}

/// Parses TOML text that came from `path` into `T`.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<T, LoadError> {
    let line_of = |span: Option<std::ops::Range<usize>>| {
        span.map(|s| {
            text[..s.start.min(text.len())]
                .bytes()
                .filter(|b| *b == b'\n')
                .count()
                + 1
        })
    };
    let de = toml::Deserializer::parse(text).map_err(|e| LoadError::Invalid {
        path: path.to_path_buf(),
        problem: Problem {
            key: String::new(),
            line: line_of(e.span()),
            reason: e.message().trim().to_string(),
        },
    })?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        LoadError::Invalid {
            path: path.to_path_buf(),
            problem: Problem {
                key: if key == "." { String::new() } else { key },
                line: line_of(inner.span()),
                reason: inner.message().trim().to_string(),
            },
        }
    })
}
