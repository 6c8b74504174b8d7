//! Output files are written to a temporary file beside the target and renamed into place, so a
//! failure never leaves a half-written file behind.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| Error::io(dir, e))?;
    tmp.write_all(bytes).map_err(|e| Error::io(path, e))?;
    tmp.as_file().sync_all().map_err(|e| Error::io(path, e))?;
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// Write a whole directory of files at once: build it under a temporary sibling, then rename it
/// into place. `path` must not exist yet unless `replace` is set.
pub fn write_dir_atomic(path: &Path, files: &[(String, Vec<u8>)], replace: bool) -> Result<()> {
    if path.exists() && !replace {
        return Err(Error::usage(format!(
            "{} already exists (pass --force to replace it)",
            path.display()
        )));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    let tmp = tempfile::Builder::new()
        .prefix(".actionspot-tmp-")
        .tempdir_in(parent)
        .map_err(|e| Error::io(parent, e))?;
    for (rel, bytes) in files {
        let p = tmp.path().join(rel);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        std::fs::write(&p, bytes).map_err(|e| Error::io(&p, e))?;
    }
    if path.exists() {
        std::fs::remove_dir_all(path).map_err(|e| Error::io(path, e))?;
    }
    let tmp_path = tmp.keep();
    std::fs::rename(&tmp_path, path).map_err(|e| Error::io(path, e))?;
    Ok(())
}

/// A directory written one file at a time under a temporary sibling and renamed into place by
/// [`DirWriter::commit`], so importers can stream (one take in memory at a time) and a failure
/// still leaves nothing behind (dropping the writer removes the temporary directory).
pub struct DirWriter {
    target: std::path::PathBuf,
    replace: bool,
    tmp: tempfile::TempDir,
    files: usize,
}

impl DirWriter {
    /// Start writing `path`; it must not exist yet unless `replace` is set.
    pub fn new(path: &Path, replace: bool) -> Result<DirWriter> {
        if path.exists() && !replace {
            return Err(Error::usage(format!(
                "{} already exists (pass --force to replace it)",
                path.display()
            )));
        }
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        let tmp = tempfile::Builder::new()
            .prefix(".actionspot-tmp-")
            .tempdir_in(parent)
            .map_err(|e| Error::io(parent, e))?;
        Ok(DirWriter {
            target: path.to_path_buf(),
            replace,
            tmp,
            files: 0,
        })
    }

    /// Write one file, `rel` relative to the directory (components checked by the caller).
    pub fn add(&mut self, rel: &str, bytes: &[u8]) -> Result<()> {
        let p = self.tmp.path().join(rel);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        std::fs::write(&p, bytes).map_err(|e| Error::io(&p, e))?;
        self.files += 1;
        Ok(())
    }

    /// Files written so far.
    pub fn len(&self) -> usize {
        self.files
    }

    pub fn is_empty(&self) -> bool {
        self.files == 0
    }

    /// Move the finished directory into place (replacing the old one if allowed).
    pub fn commit(self) -> Result<()> {
        let path = &self.target;
        if path.exists() {
            if !self.replace {
                return Err(Error::usage(format!(
                    "{} already exists (pass --force to replace it)",
                    path.display()
                )));
            }
            std::fs::remove_dir_all(path).map_err(|e| Error::io(path, e))?;
        }
        let tmp_path = self.tmp.keep();
        std::fs::rename(&tmp_path, path).map_err(|e| Error::io(path, e))?;
        Ok(())
    }
}

/// Longest name accepted by [`check_name`].
pub const MAX_NAME_LEN: usize = 100;

/// Check that `name` (read from input, e.g. a source folder name) is safe as one component of
/// an output file name: ASCII letters, digits, `_`, `-`, `.`; not starting with `.` (so no
/// `..` and no hidden files); at most [`MAX_NAME_LEN`] bytes. `what` and `path` name it in the
/// error.
pub fn check_name(name: &str, what: &str, path: &Path) -> Result<()> {
    let ok_chars = name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'));
    if name.is_empty() || name.len() > MAX_NAME_LEN || !ok_chars || name.starts_with('.') {
        return Err(Error::input(
            path,
            format!(
                "{what} name {name:?} cannot name an output file (allowed: 1-{MAX_NAME_LEN} of \
                 A-Z a-z 0-9 _ - ., not starting with .)"
            ),
        ));
    }
    Ok(())
}
