//! One error type for the whole engine.
//!
//! Bad user input must produce a one-line message that names the file, the line and the field,
//! so `Input` carries all three; the CLI prints `Display` and exits with code 2.

use std::fmt;
use std::path::{Path, PathBuf};

#[derive(Debug)]
pub enum Error {
    /// Bad content in a user file (recording, model, dataset layout).
    Input {
        file: PathBuf,
        line: Option<u64>,
        field: Option<String>,
        msg: String,
    },
    /// Bad arguments or an impossible request (e.g. min_len > T).
    Usage(String),
    /// The operating system refused (missing file, permissions, disk full).
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The GPU backend could not run (no adapter, limits, shader failure).
    Gpu(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn input(file: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Error::Input {
            file: file.as_ref().to_path_buf(),
            line: None,
            field: None,
            msg: msg.into(),
        }
    }

    pub fn at(
        file: impl AsRef<Path>,
        line: Option<u64>,
        field: Option<&str>,
        msg: impl Into<String>,
    ) -> Self {
        Error::Input {
            file: file.as_ref().to_path_buf(),
            line,
            field: field.map(str::to_string),
            msg: msg.into(),
        }
    }

    pub fn usage(msg: impl Into<String>) -> Self {
        Error::Usage(msg.into())
    }

    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input {
                file,
                line,
                field,
                msg,
            } => {
                write!(f, "{}", file.display())?;
                if let Some(l) = line {
                    write!(f, ": line {l}")?;
                }
                if let Some(name) = field {
                    write!(f, ", field `{name}`")?;
                }
                write!(f, ": {}", one_line(msg))
            }
            Error::Usage(msg) => write!(f, "{}", one_line(msg)),
            Error::Io { path, source } => write!(f, "{}: {}", path.display(), source),
            Error::Gpu(msg) => write!(f, "gpu: {}", one_line(msg)),
        }
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}
