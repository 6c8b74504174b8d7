//! Output files are written to a temporary file beside the target and renamed into place, so a
//! failure never leaves a half-written file behind.

use crate::error::{Error, Result};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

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

/// A relative output path made only of plain components: no `..`, no root, no prefix. Names
/// are checked where they enter (`names`); this is the last line of defence before a write.
fn checked_rel(rel: &Path) -> Result<&Path> {
    use std::path::Component;
    if rel.as_os_str().is_empty() || !rel.components().all(|c| matches!(c, Component::Normal(_))) {
        return Err(Error::usage(format!(
            "refusing to write {}: an output name must stay inside the output directory",
            crate::error::shown_path(rel)
        )));
    }
    Ok(rel)
}

/// Write a whole directory of files at once: build it under a uniquely named temporary
/// sibling, then rename it into place. `path` must not exist yet unless `replace` is set.
/// On every error the temporary is removed; concurrent writers of the same `path` each
/// leave either their own complete directory or the other's, never a mix or a leftover.
pub fn write_dir_atomic(path: &Path, files: &[(String, Vec<u8>)], replace: bool) -> Result<()> {
    if path.exists() && !replace {
        return Err(Error::usage(format!(
            "{} already exists (pass --force to replace it)",
            crate::error::shown_path(path)
        )));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    // Dropped (and so removed, with whatever it holds) on every path that returns early.
    let tmp = tempfile::Builder::new()
        .prefix(".actionspot-tmp-")
        .tempdir_in(parent)
        .map_err(|e| Error::io(parent, e))?;
    for (rel, bytes) in files {
        let p = tmp.path().join(checked_rel(Path::new(rel))?);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        std::fs::write(&p, bytes).map_err(|e| Error::io(path.join(rel), e))?;
    }
    // Old versions are moved into this (unique) directory, not deleted in place, so a
    // concurrent writer never sees a half-removed tree; it is removed when dropped.
    let old = tempfile::Builder::new()
        .prefix(".actionspot-old-")
        .tempdir_in(parent)
        .map_err(|e| Error::io(parent, e))?;
    for attempt in 0..16 {
        match std::fs::rename(tmp.path(), path) {
            Ok(()) => {
                // The directory now lives at `path`; stop `tmp` from removing it.
                let _ = tmp.keep();
                return Ok(());
            }
            Err(e) if replace && path.exists() => {
                // Another version is in the way (ours from before, or a concurrent writer's
                // that won the race): move it aside and try again.
                match std::fs::rename(path, old.path().join(attempt.to_string())) {
                    Ok(()) => {}
                    Err(e2) if e2.kind() == std::io::ErrorKind::NotFound => {}
                    Err(_) => return Err(Error::io(path, e)),
                }
            }
            Err(e) => return Err(Error::io(path, e)),
        }
    }
    Err(Error::usage(format!(
        "{}: gave up replacing it after 16 tries (other writers keep replacing it)",
        crate::error::shown_path(path)
    )))
}

/// Write several files under `root` (which may already hold others), all or none: every file
/// is first written to a temporary beside its target, and only when all are written are they
/// renamed into place. On an error nothing is renamed, the temporaries are removed, and so are
/// the directories this call created.
pub fn write_files_atomic(root: &Path, files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
    let mut created: Vec<PathBuf> = Vec::new();
    let staged = stage(root, files, &mut created);
    let result = staged.and_then(|staged| {
        for (tmp, target) in staged {
            tmp.persist(&target)
                .map_err(|e| Error::io(&target, e.error))?;
        }
        Ok(())
    });
    if result.is_err() {
        // Deepest first; `remove_dir` leaves any directory that is not empty.
        for d in created.iter().rev() {
            let _ = std::fs::remove_dir(d);
        }
    }
    result
}

fn stage(
    root: &Path,
    files: &[(PathBuf, Vec<u8>)],
    created: &mut Vec<PathBuf>,
) -> Result<Vec<(tempfile::NamedTempFile, PathBuf)>> {
    let mut staged = Vec::with_capacity(files.len());
    for (rel, bytes) in files {
        let target = root.join(checked_rel(rel)?);
        let dir = target.parent().unwrap_or(root).to_path_buf();
        let mut missing: Vec<PathBuf> = dir
            .ancestors()
            .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
            .map(Path::to_path_buf)
            .collect();
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        missing.reverse();
        created.extend(missing);
        let mut tmp = tempfile::Builder::new()
            .prefix(".actionspot-tmp-")
            .tempfile_in(&dir)
            .map_err(|e| Error::io(&dir, e))?;
        tmp.write_all(bytes).map_err(|e| Error::io(&target, e))?;
        tmp.as_file()
            .sync_all()
            .map_err(|e| Error::io(&target, e))?;
        if target.is_dir() {
            return Err(Error::io(
                &target,
                std::io::Error::other("is a directory, expected a file or nothing"),
            ));
        }
        staged.push((tmp, target));
    }
    Ok(staged)
}

/// Read a whole file, refusing more than `cap` bytes. The cap counts the bytes actually read
/// (through `Read::take`), not the size the file system reports, which is 0 for a pipe or a
/// device such as /dev/zero.
pub fn read_capped(path: &Path, cap: u64) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut bytes = Vec::new();
    file.take(cap.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > cap {
        return Err(Error::input(
            path,
            format!("more than {cap} bytes, above the limit for this kind of file"),
        ));
    }
    Ok(bytes)
}

/// `read_capped` for line-oriented text: also refuses, as soon as it is read, a line longer
/// than `max_line` bytes (naming its line number), so a stream of NUL bytes or a 10 MB field
/// costs at most `max_line` bytes of reading per line, not the whole cap.
pub fn read_capped_lines(path: &Path, cap: u64, max_line: usize) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut r = file.take(cap.saturating_add(1));
    let mut bytes = Vec::new();
    let mut chunk = vec![0u8; 1 << 16];
    let (mut line, mut line_start) = (1u64, 0usize);
    loop {
        let n = match r.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(Error::io(path, e)),
        };
        let base = bytes.len();
        bytes.extend_from_slice(&chunk[..n]);
        for (i, &b) in chunk[..n].iter().enumerate() {
            if b == b'\n' {
                line += 1;
                line_start = base + i + 1;
            }
        }
        if bytes.len() - line_start > max_line {
            return Err(Error::at(
                path,
                Some(line),
                None,
                format!("line longer than {max_line} bytes: not a line of this format"),
            ));
        }
        if bytes.len() as u64 > cap {
            return Err(Error::input(
                path,
                format!("more than {cap} bytes, above the limit for this kind of file"),
            ));
        }
    }
    Ok(bytes)
}
