//! Many recordings per call (`extract` and `search` given several recordings or a dataset
//! directory, or `--out`): the recordings run in parallel and each one's result is one JSON
//! line, written as it finishes, `{"recording": PATH, ...result}` or
//! `{"recording": PATH, "error": MESSAGE}` for one that failed; the others carry on.
//!
//! Exit code: 0 when every recording succeeded, 1 when one or more failed, all of them included
//! (each named on its line and on stderr), 2 for errors before any recording runs (models,
//! flags, the output file) or when the output cannot be written.
//!
//! `--out` is written to a temporary beside it and renamed into place when the batch ends, so
//! concurrent runs never interleave lines and an interrupted run leaves the old file; it must
//! not be an input (`fsutil::check_output`).

use actionspot::error::{Error, Result};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Mutex;

/// The recordings of an `extract` or `search` call.
pub(crate) struct Inputs {
    pub recordings: Vec<PathBuf>,
    pub out: Option<PathBuf>,
    /// The model file or directory the call reads (never to be overwritten by an output).
    pub models: PathBuf,
}

impl Inputs {
    pub fn new(recordings: Vec<PathBuf>, out: Option<PathBuf>, models: &Path) -> Inputs {
        Inputs {
            recordings,
            out,
            models: models.to_path_buf(),
        }
    }

    /// Refuse an output path (`flag`'s) that is an input or would be read as one
    /// (`fsutil::check_output`): the recordings (`*.csv` of a directory) and the models.
    pub fn check_output(&self, path: &Path, flag: &str) -> Result<()> {
        let mut read: Vec<(&Path, &str)> = self
            .recordings
            .iter()
            .map(|p| (p.as_path(), "csv"))
            .collect();
        read.push((&self.models, "json"));
        actionspot::fsutil::check_output(path, flag, &read)
    }

    /// The one recording of a plain call (printed as a table or one JSON document), or None
    /// for a batch.
    pub fn single(&self) -> Option<&Path> {
        match &self.recordings[..] {
            [one] if self.out.is_none() && !one.is_dir() => Some(one),
            _ => None,
        }
    }

    /// Run `each` over the batch (see [`run_many`]), with a bar per recording.
    pub fn run_batch(
        &self,
        what: &str,
        each: &(dyn Fn(&Path) -> Result<serde_json::Value> + Sync),
    ) -> Result<()> {
        if let Some(out) = &self.out {
            self.check_output(out, "--out")?;
        }
        let recs = expand(&self.recordings)?;
        let bar = super::progress(recs.len() as u64, what);
        run_many(&recs, self.out.as_deref(), &bar, each)
    }
}

/// Exit code of a successful `run` (1 after a batch with failures).
pub(crate) static EXIT_CODE: AtomicI32 = AtomicI32::new(0);

/// The recordings named: files as given, directories searched (recursively, sorted) for
/// `*.csv` by `fsutil::walk` (no link to a directory followed, non-regular files skipped with
/// a warning, the depth bounded).
pub(crate) fn expand(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let found = actionspot::fsutil::walk(p, "csv", &mut super::warn)?;
            if found.is_empty() {
                return Err(Error::usage(format!(
                    "{}: no *.csv recordings",
                    actionspot::error::shown_path(p)
                )));
            }
            out.extend(found);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Run `each` on every recording in parallel, streaming one JSON line per recording to `out`
/// (stdout when None) as each finishes; `each` returns the JSON object of its result.
pub(crate) fn run_many(
    recordings: &[PathBuf],
    out: Option<&Path>,
    bar: &indicatif::ProgressBar,
    each: &(dyn Fn(&Path) -> Result<serde_json::Value> + Sync),
) -> Result<()> {
    enum Sink {
        File(actionspot::fsutil::AtomicFile),
        Stdout(std::io::Stdout),
    }
    impl Write for Sink {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            match self {
                Sink::File(f) => f.write(b),
                Sink::Stdout(s) => s.write(b),
            }
        }
        fn flush(&mut self) -> std::io::Result<()> {
            match self {
                Sink::File(f) => f.flush(),
                Sink::Stdout(s) => s.flush(),
            }
        }
    }
    let sink = match out {
        Some(p) => Sink::File(actionspot::fsutil::AtomicFile::create(p)?),
        None => Sink::Stdout(std::io::stdout()),
    };
    let sink = Mutex::new(sink);
    let failed = Mutex::new(0usize);
    let write_err = Mutex::new(None::<String>);
    recordings.par_iter().with_max_len(1).for_each(|path| {
        let mut line = match each(path) {
            Ok(v) => v,
            Err(e) => {
                bar.suspend(|| eprintln!("error: {e}"));
                *failed.lock().unwrap_or_else(|p| p.into_inner()) += 1;
                serde_json::json!({ "error": e.to_string() })
            }
        };
        let mut obj = serde_json::Map::new();
        obj.insert("recording".into(), path.display().to_string().into());
        if let Some(m) = line.as_object_mut() {
            obj.append(m);
        }
        let text = serde_json::Value::Object(obj).to_string() + "\n";
        let mut w = sink.lock().unwrap_or_else(|p| p.into_inner());
        if let Err(e) = w.write_all(text.as_bytes()).and_then(|_| w.flush()) {
            // A closed stdout pipe (`| head`) ends the batch quietly, as every command does.
            if out.is_none() && e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            *write_err.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.to_string());
        }
        bar.inc(1);
    });
    bar.finish_and_clear();
    if let Some(e) = write_err.into_inner().unwrap_or_else(|p| p.into_inner()) {
        let name = out.map_or("stdout".to_string(), actionspot::error::shown_path);
        return Err(Error::usage(format!("{name}: {e}")));
    }
    if let Sink::File(f) = sink.into_inner().unwrap_or_else(|p| p.into_inner()) {
        f.commit()?;
    }
    let failed = failed.into_inner().unwrap_or_else(|p| p.into_inner());
    if failed > 0 {
        eprintln!("{failed} of {} recordings failed", recordings.len());
        EXIT_CODE.store(1, Ordering::Relaxed);
    }
    Ok(())
}
