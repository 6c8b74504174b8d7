//! One error type for the whole engine.
//!
//! Bad user input must produce a one-line message that names the file, the line and the field,
//! so `Input` carries all three; the CLI prints `Display` and maps the error to an exit code
//! (`cli::exit_code`). Wrapping keeps the kind: [`Error::Context`] adds where an error happened
//! and its cause stays reachable through [`std::error::Error::source`] and [`Error::kind`].

use std::fmt;
use std::path::{Path, PathBuf};

/// Every failure of the library, by who must act on it (the user's file, the caller's
/// request, the system, the GPU), so the CLI can decide exit codes in one place.
#[derive(Debug)]
pub enum Error {
    /// Bad content in a user file (recording, model, dataset layout).
    Input {
        /// The file at fault.
        file: PathBuf,
        /// Its 1-based line, where the defect has one.
        line: Option<u64>,
        /// The column or field, where the defect has one.
        field: Option<String>,
        /// What is wrong, in words.
        msg: String,
    },
    /// Bad arguments or an impossible request (e.g. min_len > T).
    Usage(String),
    /// The operating system refused (missing file, permissions, disk full).
    Io {
        /// The path the operation was on.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// The GPU backend could not run (no adapter, limits, shader failure).
    Gpu(String),
    /// An invalid value given to the library in memory: a parameter refused by `check()`
    /// (`field` is the struct field's name; the CLI renames it to its flag) or an array of a
    /// recording built from arrays.
    Invalid {
        /// The struct field (or array) refused.
        field: &'static str,
        /// Why, with the value found.
        msg: String,
    },
    /// `source` happened while doing `context` (e.g. `task "x", action "y"`).
    Context {
        /// Where: what was being done.
        context: String,
        /// The error that happened there.
        source: Box<Error>,
    },
}

/// What went wrong, with any [`Error::Context`] wrappers looked through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// [`Error::Input`].
    Input,
    /// [`Error::Usage`].
    Usage,
    /// [`Error::Io`].
    Io,
    /// [`Error::Gpu`].
    Gpu,
    /// [`Error::Invalid`].
    Invalid,
}

/// The library's result type.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Bad content in `file`, with no line or field to name.
    pub fn input(file: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Error::Input {
            file: file.as_ref().to_path_buf(),
            line: None,
            field: None,
            msg: msg.into(),
        }
    }

    /// Bad content in `file` at `line` and `field`, where known.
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

    /// A bad request ([`Error::Usage`]).
    pub fn usage(msg: impl Into<String>) -> Self {
        Error::Usage(msg.into())
    }

    /// A refused value of `field` ([`Error::Invalid`]).
    pub fn invalid(field: &'static str, msg: impl Into<String>) -> Self {
        Error::Invalid {
            field,
            msg: msg.into(),
        }
    }

    /// Wrap `self` with where it happened; the kind and the cause are kept.
    pub fn context(self, context: impl Into<String>) -> Self {
        Error::Context {
            context: context.into(),
            source: Box::new(self),
        }
    }

    /// The innermost error (the cause), past every [`Error::Context`].
    pub fn root(&self) -> &Error {
        match self {
            Error::Context { source, .. } => source.root(),
            e => e,
        }
    }

    /// What went wrong, looking through every [`Error::Context`].
    pub fn kind(&self) -> ErrorKind {
        match self.root() {
            Error::Input { .. } => ErrorKind::Input,
            Error::Usage(_) => ErrorKind::Usage,
            Error::Io { .. } => ErrorKind::Io,
            Error::Gpu(_) => ErrorKind::Gpu,
            Error::Invalid { .. } => ErrorKind::Invalid,
            Error::Context { .. } => unreachable!("root() looks through contexts"),
        }
    }

    /// The system refused an operation on `path`.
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
                write!(f, "{}", shown_path(file))?;
                if let Some(l) = line {
                    write!(f, ": line {l}")?;
                }
                if let Some(name) = field {
                    write!(f, ", field `{}`", field_excerpt(name))?;
                }
                write!(f, ": {}", one_line(msg))
            }
            Error::Usage(msg) => write!(f, "{}", one_line(msg)),
            Error::Io { path, source } => write!(f, "{}: {}", shown_path(path), source),
            Error::Gpu(msg) => write!(f, "gpu: {}", one_line(msg)),
            Error::Invalid { field, msg } => write!(f, "`{field}` {}", one_line(msg)),
            Error::Context { context, source } => write!(f, "{}: {source}", one_line(context)),
        }
    }
}

/// Longest message body an error prints: a hostile file must not turn into a 10 MB error line.
pub const MAX_MESSAGE_CHARS: usize = 400;
/// Longest quoted excerpt of user data in a message.
pub const MAX_EXCERPT_CHARS: usize = 40;

fn one_line(s: &str) -> String {
    let joined = s.split_whitespace().collect::<Vec<_>>().join(" ");
    truncate_chars(&escape_controls(&joined), MAX_MESSAGE_CHARS)
}

/// A short, quoted, escaped excerpt of untrusted text for an error message: at most
/// `MAX_EXCERPT_CHARS` characters, control characters escaped, the full length noted when cut.
pub fn excerpt(s: &str) -> String {
    let n = s.chars().count();
    if n <= MAX_EXCERPT_CHARS {
        return format!("{s:?}");
    }
    let head: String = s.chars().take(MAX_EXCERPT_CHARS).collect();
    format!("{head:?}... ({} bytes)", s.len())
}

/// A field name as an error prints it: a header field is user data too (an `event:` column
/// name of 100 kB), so at most `MAX_EXCERPT_CHARS` characters of it, escaped, the length noted
/// when cut.
fn field_excerpt(name: &str) -> String {
    let name = escape_controls(name);
    match name.char_indices().nth(MAX_EXCERPT_CHARS) {
        None => name,
        Some((cut, _)) => format!("{}... ({} bytes)", &name[..cut], name.len()),
    }
}

/// A path as printed in an error: control characters (a newline in a file name) escaped, so
/// the message stays one line.
pub fn shown_path(p: &Path) -> String {
    escape_controls(&p.display().to_string())
}

fn escape_controls(s: &str) -> String {
    if !s.chars().any(char::is_control) {
        return s.to_string();
    }
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

fn truncate_chars(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        None => s.to_string(),
        Some((cut, _)) => format!("{}... ({} bytes in all)", &s[..cut], s.len()),
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } => Some(source),
            Error::Context { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

/// `.context(..)` on results: `phmm::train(..).context(|| format!("task {t:?}"))?`.
pub trait ResultExt<T> {
    /// Wrap an error with where it happened ([`Error::context`]); the closure runs only on
    /// an error.
    fn context<C: Into<String>>(self, context: impl FnOnce() -> C) -> Result<T>;
}

impl<T> ResultExt<T> for Result<T> {
    fn context<C: Into<String>>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| e.context(context()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn context_keeps_kind_and_cause() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = Err::<(), _>(Error::io("a.csv", io))
            .context(|| "task \"t\"")
            .unwrap_err()
            .context("extract");
        assert_eq!(e.kind(), ErrorKind::Io);
        assert_eq!(e.to_string(), "extract: task \"t\": a.csv: gone");
        // The chain: Context -> Context -> Io -> io::Error.
        let mut depth = 0;
        let mut cur: Option<&dyn std::error::Error> = Some(&e);
        while let Some(c) = cur {
            depth += 1;
            cur = c.source();
        }
        assert_eq!(depth, 4);
        assert!(matches!(e.root(), Error::Io { .. }));
    }

    /// A header field is quoted like any user data: at most 40 characters of it.
    #[test]
    fn long_field_names_are_cut_to_an_excerpt() {
        let name = format!("event:{}", "c".repeat(100_000));
        let e = Error::at("r.csv", Some(1), Some(&name), "bad").to_string();
        let quoted = e.split('`').nth(1).unwrap();
        assert!(quoted.starts_with("event:ccc"), "{e}");
        assert_eq!(
            quoted.chars().count(),
            MAX_EXCERPT_CHARS + 3 + " (100006 bytes)".len()
        );
        assert!(e.len() < 120, "{e}");
        let e = Error::at(
            "r.csv",
            Some(1),
            Some(&"x".repeat(MAX_EXCERPT_CHARS)),
            "bad",
        );
        assert!(e
            .to_string()
            .contains(&format!("`{}`", "x".repeat(MAX_EXCERPT_CHARS))));
    }

    #[test]
    fn invalid_names_the_field() {
        let e = Error::invalid("psm_states", "must be in 1..=16, found 0");
        assert_eq!(e.kind(), ErrorKind::Invalid);
        assert_eq!(e.to_string(), "`psm_states` must be in 1..=16, found 0");
    }
}
