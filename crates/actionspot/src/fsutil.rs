//! Output files are written to a temporary file beside the target and renamed into place, so a
//! failure never leaves a half-written file behind; the temporary gets the mode the umask
//! gives a new file (not tempfile's 0600), so the renamed file is as `>` would have made it.
//! Input directories are walked by one function ([`list_dir`], [`walk`]) that never follows a
//! link to a directory and skips anything that is not a regular file, so a link loop or a FIFO
//! cannot make a command run or block forever; [`check_output`] refuses an output path that is
//! an input or not a plain file.

use crate::error::{Error, Result};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Prefix of every temporary this crate creates beside an output (tests look for leftovers).
pub const TMP_PREFIX: &str = ".actionspot-tmp-";

/// A temporary file in `dir` (named [`TMP_PREFIX`]...), created with mode 0666 less the umask,
/// as any file the user's shell would create: renamed into place it keeps that mode.
pub fn temp_file_in(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let mut b = tempfile::Builder::new();
    b.prefix(TMP_PREFIX);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    b.tempfile_in(dir)
}

/// An I/O error without the temporary's path that `tempfile` adds to its messages, so an error
/// names the path the user gave (the caller wraps it with [`Error::io`]).
fn plain(e: std::io::Error) -> std::io::Error {
    if e.raw_os_error().is_some() || e.get_ref().is_none() {
        return e;
    }
    let mut cause: Option<&(dyn std::error::Error + 'static)> = e.get_ref().map(|r| r as _);
    while let Some(c) = cause {
        if let Some(code) = c
            .downcast_ref::<std::io::Error>()
            .and_then(|i| i.raw_os_error())
        {
            return std::io::Error::from_raw_os_error(code);
        }
        cause = c.source();
    }
    std::io::Error::from(e.kind())
}

/// Write `bytes` to `path` through a temporary beside it, renamed into place when complete.
/// Errors name `path`, never the temporary.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = parent_of(path);
    std::fs::create_dir_all(dir).map_err(|e| Error::io(path, e))?;
    let mut tmp = temp_file_in(dir).map_err(|e| Error::io(path, plain(e)))?;
    tmp.write_all(bytes).map_err(|e| Error::io(path, e))?;
    tmp.as_file().sync_all().map_err(|e| Error::io(path, e))?;
    tmp.persist(path)
        .map_err(|e| Error::io(path, plain(e.error)))?;
    Ok(())
}

/// The directory a file path is written in (`.` for a bare file name).
fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A file written line by line (`extract --out`'s JSON lines) into a temporary beside `path`
/// and renamed into place by [`AtomicFile::commit`]: two runs writing one path each leave
/// either one's whole output, never interleaved lines; dropping it removes the temporary.
pub struct AtomicFile {
    path: PathBuf,
    tmp: tempfile::NamedTempFile,
}

impl AtomicFile {
    /// A temporary beside `path` (same directory, so the rename is atomic).
    pub fn create(path: &Path) -> Result<AtomicFile> {
        let tmp = temp_file_in(parent_of(path)).map_err(|e| Error::io(path, plain(e)))?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
        })
    }

    /// Sync and rename into place.
    pub fn commit(self) -> Result<()> {
        let path = self.path;
        self.tmp
            .as_file()
            .sync_all()
            .map_err(|e| Error::io(&path, e))?;
        self.tmp
            .persist(&path)
            .map_err(|e| Error::io(&path, plain(e.error)))?;
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.tmp.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.tmp.flush()
    }
}

/// Refuse `out` (the path given to `flag`) when writing it could destroy or feed back into an
/// input: when it exists and is not a regular file (a directory, a device, a FIFO, a symbolic
/// link: renaming over it would replace the link or node, not write through it), when it is
/// the same file as one of `inputs` (a hard or symbolic link to it included), or when it lies
/// inside an input directory with the extension that directory's walk reads (the next run would
/// read it as an input). `inputs` are (path, extension a walk of it reads).
pub fn check_output(out: &Path, flag: &str, inputs: &[(&Path, &str)]) -> Result<()> {
    let shown = crate::error::shown_path(out);
    let refuse = |why: String| Err(Error::usage(format!("{flag} {shown}: {why}")));
    match std::fs::symlink_metadata(out) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(Error::io(out, e)),
        Ok(m) if m.file_type().is_symlink() => {
            return refuse("is a symbolic link; name the file itself".into())
        }
        Ok(m) if m.is_dir() => return refuse("is a directory, expected a file".into()),
        Ok(m) if !m.is_file() => {
            return refuse("is not a regular file (a device, FIFO or socket)".into())
        }
        Ok(_) => {
            for (input, _) in inputs {
                if same_file(out, input) {
                    return refuse(format!(
                        "is also an input ({}); writing it would destroy it",
                        crate::error::shown_path(input)
                    ));
                }
            }
        }
    }
    let out_abs = absolute(out);
    for (input, ext) in inputs {
        if !input.is_dir() || out.extension().and_then(|e| e.to_str()) != Some(*ext) {
            continue;
        }
        if out_abs.starts_with(absolute(input)) {
            return refuse(format!(
                "lies inside the input directory {}, whose *.{ext} files are read as inputs",
                crate::error::shown_path(input)
            ));
        }
    }
    Ok(())
}

/// Whether `a` and `b` name one file (device and inode on Unix, so links count).
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// `p` with its longest existing prefix canonicalised (links and `..` resolved) and the rest
/// appended, so a path that does not exist yet compares with existing directories.
fn absolute(p: &Path) -> PathBuf {
    let mut rest = Vec::new();
    let mut cur = p;
    loop {
        if let Ok(c) = std::fs::canonicalize(if cur.as_os_str().is_empty() {
            Path::new(".")
        } else {
            cur
        }) {
            let mut out = c;
            out.extend(rest.iter().rev());
            return out;
        }
        match (cur.parent(), cur.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                cur = parent;
            }
            _ => return p.to_path_buf(),
        }
    }
}

/// Deepest directory level a walk descends to below its root.
pub const MAX_WALK_DEPTH: usize = 16;
/// Most entries one directory may hold, and most files one walk may return; also the number
/// of recordings a dataset may hold (`data::dataset::MAX_RECORDINGS` is defined as this), so a
/// dataset folder is never cut short by the walk.
pub const MAX_WALK_ENTRIES: usize = 100_000;

/// One entry of a directory as a walk sees it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Entry {
    /// A directory (never one reached through a link).
    Dir(PathBuf),
    /// A regular file, or a link to one, with the extension asked for.
    File(PathBuf),
}

/// The entries of `dir`, sorted by name: its sub-directories and its regular files ending in
/// `.ext`. Hidden entries (`.` first) are left out, and so are, each with a warning, links to
/// directories (a link back into the tree would loop, one out of it leaves the tree) and
/// `.ext` entries that are not regular files (a FIFO would block, a device never end).
pub fn list_dir(dir: &Path, ext: &str, warn: &mut dyn FnMut(String)) -> Result<Vec<Entry>> {
    list_dir_of(dir, &[ext], warn)
}

/// [`list_dir`] with files of any of the extensions `exts`.
pub fn list_dir_of(dir: &Path, exts: &[&str], warn: &mut dyn FnMut(String)) -> Result<Vec<Entry>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::new();
    for (n, entry) in rd.enumerate() {
        if n >= MAX_WALK_ENTRIES {
            return Err(Error::input(
                dir,
                format!("more than {MAX_WALK_ENTRIES} entries"),
            ));
        }
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let p = entry.path();
        if entry.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let wanted = p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| exts.contains(&e));
        let shown = || crate::error::shown_path(&p);
        let ty = entry.file_type().map_err(|e| Error::io(&p, e))?;
        if ty.is_dir() {
            out.push(Entry::Dir(p));
        } else if ty.is_file() {
            if wanted {
                out.push(Entry::File(p));
            }
        } else if ty.is_symlink() {
            match std::fs::metadata(&p) {
                Ok(m) if m.is_dir() => warn(format!(
                    "warning: {}: a link to a directory, not followed",
                    shown()
                )),
                Ok(m) if m.is_file() && wanted => out.push(Entry::File(p)),
                Ok(m) if m.is_file() => {}
                _ if wanted => warn(format!(
                    "warning: {}: a link to something other than a regular file, skipped",
                    shown()
                )),
                _ => {}
            }
        } else if wanted {
            warn(format!(
                "warning: {}: not a regular file (a FIFO, socket or device), skipped",
                shown()
            ));
        }
    }
    out.sort_by(|a, b| entry_path(a).cmp(entry_path(b)));
    Ok(out)
}

fn entry_path(e: &Entry) -> &Path {
    match e {
        Entry::Dir(p) | Entry::File(p) => p,
    }
}

/// Every regular `*.ext` file under `root` (sorted, depth first), through [`list_dir`]: no link
/// to a directory followed, at most [`MAX_WALK_DEPTH`] levels below `root` and
/// [`MAX_WALK_ENTRIES`] files.
pub fn walk(root: &Path, ext: &str, warn: &mut dyn FnMut(String)) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    walk_into(root, ext, 0, &mut out, warn)?;
    Ok(out)
}

fn walk_into(
    dir: &Path,
    ext: &str,
    depth: usize,
    out: &mut Vec<PathBuf>,
    warn: &mut dyn FnMut(String),
) -> Result<()> {
    for e in list_dir(dir, ext, warn)? {
        match e {
            Entry::File(p) => {
                out.push(p);
                if out.len() > MAX_WALK_ENTRIES {
                    return Err(Error::input(
                        dir,
                        format!("more than {MAX_WALK_ENTRIES} *.{ext} files in the walk"),
                    ));
                }
            }
            Entry::Dir(d) if depth + 1 > MAX_WALK_DEPTH => {
                return Err(Error::input(
                    d,
                    format!("more than {MAX_WALK_DEPTH} directory levels deep"),
                ))
            }
            Entry::Dir(d) => walk_into(&d, ext, depth + 1, out, warn)?,
        }
    }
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
        .prefix(TMP_PREFIX)
        .tempdir_in(parent)
        .map_err(|e| Error::io(parent, e))?;
    for (rel, bytes) in files {
        let p = tmp.path().join(checked_rel(Path::new(rel))?);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        std::fs::write(&p, bytes).map_err(|e| Error::io(path.join(rel), e))?;
    }
    move_into_place(tmp, path, parent, replace)
}

/// Rename the finished temporary directory `tmp` (in `parent`) to `path`.
fn move_into_place(
    tmp: tempfile::TempDir,
    path: &Path,
    parent: &Path,
    replace: bool,
) -> Result<()> {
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
                .map_err(|e| Error::io(&target, plain(e.error)))?;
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
        let mut tmp = temp_file_in(&dir).map_err(|e| Error::io(&target, plain(e)))?;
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

/// `read_capped` for line-oriented text: also refuses a line of more than `max_line` bytes
/// (not counting its `\n`), naming its line number. The check is exact (a line of `max_line`
/// bytes passes, one more byte fails) and made as the bytes arrive, so a stream of NUL bytes or
/// a 10 MB field costs at most one read buffer beyond `max_line` bytes, not the whole cap.
pub fn read_capped_lines(path: &Path, cap: u64, max_line: usize) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut r = file.take(cap.saturating_add(1));
    let mut bytes = Vec::new();
    let mut chunk = vec![0u8; 1 << 16];
    let (mut line, mut line_start) = (1u64, 0usize);
    let too_long = |line: u64| {
        Err(Error::at(
            path,
            Some(line),
            None,
            format!("line longer than {max_line} bytes: not a line of this format"),
        ))
    };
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
                if base + i - line_start > max_line {
                    return too_long(line);
                }
                line += 1;
                line_start = base + i + 1;
            }
        }
        // The line still open at the end of the chunk.
        if bytes.len() - line_start > max_line {
            return too_long(line);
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
            .prefix(TMP_PREFIX)
            .tempdir_in(parent)
            .map_err(|e| Error::io(parent, e))?;
        Ok(DirWriter {
            target: path.to_path_buf(),
            replace,
            tmp,
            files: 0,
        })
    }

    /// Write one file, `rel` relative to the directory.
    pub fn add(&mut self, rel: &str, bytes: &[u8]) -> Result<()> {
        let p = self.tmp.path().join(checked_rel(Path::new(rel))?);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        std::fs::write(&p, bytes).map_err(|e| Error::io(self.target.join(rel), e))?;
        self.files += 1;
        Ok(())
    }

    /// Files written so far.
    pub fn len(&self) -> usize {
        self.files
    }

    /// Whether no file was written yet.
    pub fn is_empty(&self) -> bool {
        self.files == 0
    }

    /// Move the finished directory into place (as [`write_dir_atomic`] does).
    pub fn commit(self) -> Result<()> {
        if self.target.exists() && !self.replace {
            return Err(Error::usage(format!(
                "{} already exists (pass --force to replace it)",
                crate::error::shown_path(&self.target)
            )));
        }
        let parent = match self.target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => Path::new(".").to_path_buf(),
        };
        move_into_place(self.tmp, &self.target, &parent, self.replace)
    }
}

/// Check that `name` (read from input, e.g. a source folder name) can be one component of an
/// output file name ([`crate::names::problem`]); `what` and `path` name it in the error.
pub fn check_name(name: &str, what: &str, path: &Path) -> Result<()> {
    match crate::names::problem(name) {
        None => Ok(()),
        Some(why) => Err(Error::input(
            path,
            format!("{what} name cannot name an output file: {why}"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The line cap is exact: `max_line` bytes pass, one more fails, wherever the line falls
    /// in the reads (here longer than one 64 KiB read buffer, and split across two).
    #[test]
    fn the_line_cap_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        let max = 100_000;
        for (len, ok) in [(max, true), (max + 1, false)] {
            let mut text = b"header\n".to_vec();
            text.extend(std::iter::repeat_n(b'9', len));
            text.extend_from_slice(b"\nlast\n");
            std::fs::write(&p, &text).unwrap();
            let r = read_capped_lines(&p, 1 << 30, max);
            assert_eq!(r.is_ok(), ok, "{len}: {r:?}");
            if let Err(e) = r {
                assert!(
                    e.to_string().contains("line 2: line longer than 100000"),
                    "{e}"
                );
            }
            // The same line unterminated at the end of the file.
            std::fs::write(&p, &text[..text.len() - 6]).unwrap();
            assert_eq!(
                read_capped_lines(&p, 1 << 30, max).is_ok(),
                ok,
                "{len}, last"
            );
        }
    }

    /// Files written through a temporary get the mode a shell would give them (0666 less the
    /// umask), not tempfile's 0600; errors name the path given.
    #[cfg(unix)]
    #[test]
    fn written_files_get_the_umask_mode_and_errors_name_the_target() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        // The umask, as a new file gets it.
        let probe = dir.path().join("probe");
        std::fs::write(&probe, b"").unwrap();
        let want = std::fs::metadata(&probe).unwrap().permissions().mode() & 0o777;
        let a = dir.path().join("a.svg");
        write_atomic(&a, b"<svg/>").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&a), want);
        write_files_atomic(dir.path(), &[(PathBuf::from("t/m.json"), b"{}".to_vec())]).unwrap();
        assert_eq!(mode(&dir.path().join("t/m.json")), want);
        let mut f = AtomicFile::create(&dir.path().join("r.jsonl")).unwrap();
        f.write_all(b"{}\n").unwrap();
        f.commit().unwrap();
        assert_eq!(mode(&dir.path().join("r.jsonl")), want);
        let e = write_atomic(Path::new("/proc/x.svg"), b"")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("/proc/x.svg: ") && !e.contains(TMP_PREFIX),
            "{e}"
        );
    }

    fn mkfifo(p: &Path) -> bool {
        std::process::Command::new("mkfifo")
            .arg(p)
            .status()
            .is_ok_and(|s| s.success())
    }

    /// The walk never follows a link to a directory (two self-links would never end), skips
    /// a FIFO named like an input with a warning, and bounds the depth.
    #[cfg(unix)]
    #[test]
    fn the_walk_skips_links_to_directories_and_fifos_and_bounds_depth() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("a.csv"), b"x").unwrap();
        std::fs::create_dir(d.join("sub")).unwrap();
        std::fs::write(d.join("sub/b.csv"), b"x").unwrap();
        std::fs::write(d.join(".hidden.csv"), b"x").unwrap();
        std::os::unix::fs::symlink(d, d.join("loop")).unwrap();
        std::os::unix::fs::symlink(d, d.join("sub/loop2")).unwrap();
        std::os::unix::fs::symlink(d.join("a.csv"), d.join("link.csv")).unwrap();
        let fifo = mkfifo(&d.join("x.csv"));
        let mut warnings = Vec::new();
        let found = walk(d, "csv", &mut |w| warnings.push(w)).unwrap();
        assert_eq!(
            found,
            [d.join("a.csv"), d.join("link.csv"), d.join("sub/b.csv")]
        );
        assert_eq!(
            warnings
                .iter()
                .filter(|w| w.contains("not followed"))
                .count(),
            2,
            "{warnings:?}"
        );
        if fifo {
            assert!(warnings
                .iter()
                .any(|w| w.contains("x.csv: not a regular file")));
        }
        let mut deep = d.join("deep");
        for _ in 0..=MAX_WALK_DEPTH {
            deep = deep.join("d");
        }
        std::fs::create_dir_all(&deep).unwrap();
        let e = walk(d, "csv", &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("directory levels deep"), "{e}");
    }

    /// An output may not be an input, a file an input directory's walk reads, or anything but
    /// a regular file.
    #[cfg(unix)]
    #[test]
    fn outputs_that_are_inputs_or_not_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let rec = d.join("a.csv");
        std::fs::write(&rec, b"x").unwrap();
        std::fs::create_dir(d.join("recs")).unwrap();
        std::os::unix::fs::symlink(&rec, d.join("alias.svg")).unwrap();
        std::fs::hard_link(&rec, d.join("hard.svg")).unwrap();
        let inputs = [(rec.as_path(), "csv"), (&*d.join("recs"), "csv")];
        let check = |p: &Path| check_output(p, "--plot", &inputs).map_err(|e| e.to_string());
        assert!(check(&rec).unwrap_err().contains("is also an input"));
        assert!(check(&d.join("hard.svg"))
            .unwrap_err()
            .contains("is also an input"));
        assert!(check(&d.join("alias.svg"))
            .unwrap_err()
            .contains("symbolic link"));
        assert!(check(&d.join("recs")).unwrap_err().contains("directory"));
        assert!(check(Path::new("/dev/null"))
            .unwrap_err()
            .contains("not a regular file"));
        assert!(check(&d.join("recs/new.csv"))
            .unwrap_err()
            .contains("inside the input"));
        assert!(check(&d.join("recs/../recs/sub/new.csv")).is_err());
        assert!(check(&d.join("recs/r.jsonl")).is_ok());
        assert!(check(&d.join("t.svg")).is_ok());
    }
}
