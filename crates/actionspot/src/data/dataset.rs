//! A dataset is a directory `<root>/<task>/<recording>.csv`. An action of a task is a label
//! value; its examples are the maximal runs of that label in the task's recordings.

use crate::data::recording::{Recording, Run};
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Refuse to walk absurd trees (protects against pointing the tool at `/`).
pub const MAX_RECORDINGS: usize = crate::fsutil::MAX_WALK_ENTRIES;

/// A recording of a dataset with the name and path it was read from.
#[derive(Clone, Debug)]
pub struct NamedRecording {
    /// Recording name (the file stem), unique within its task: how outputs name it.
    pub name: String,
    /// Where it was read from (`<task>/<name>` for a task built in memory), for messages only.
    pub path: PathBuf,
    /// The recording itself.
    pub rec: Recording,
}

/// One task of a dataset: its directory name and its recordings, sorted by name so that
/// folds and seeds do not depend on the order the file system lists them in.
#[derive(Clone, Debug)]
pub struct Task {
    /// Directory name, also the models' directory (`<models>/<task>/`): a checked safe name.
    pub name: String,
    /// The task's recordings, sorted by name, names unique.
    pub recordings: Vec<NamedRecording>,
}

/// The subject of a recording name: its `subject<N>` or `subject_<N>` prefix (the KIT
/// importer's `subject_2_take_0`, `subject0_take_3`; `synth --subjects`'s
/// `subject_3_rec_012`).
pub fn subject_of(name: &str) -> Option<&str> {
    let rest = name.strip_prefix("subject")?;
    let digits_at = usize::from(rest.starts_with('_'));
    let n = rest[digits_at..]
        .bytes()
        .take_while(u8::is_ascii_digit)
        .count();
    (n > 0).then(|| &name[.."subject".len() + digits_at + n])
}

/// One training example: a run of an action's label inside one recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Example {
    /// Index into the task's `recordings`.
    pub recording: usize,
    /// Samples of that recording the example covers.
    pub run: Run,
}

impl Task {
    /// A task from recordings held in memory (arrays from numpy, a bag, a simulator): no
    /// files. Each recording's `path` is `<task>/<name>`, used only in messages.
    pub fn from_recordings(name: &str, recordings: Vec<(String, Recording)>) -> Result<Task> {
        // The task name becomes the models' directory (`<out>/<task>/`): checked here, where
        // it enters, so no caller can write outside its output directory.
        if let Some(problem) = crate::names::problem(name) {
            return Err(Error::invalid("task", problem));
        }
        if recordings.is_empty() {
            return Err(Error::invalid(
                "recordings",
                format!("task {name:?} has no recordings"),
            ));
        }
        let mut seen = std::collections::HashSet::new();
        let recordings = recordings
            .into_iter()
            .map(|(rname, rec)| {
                if let Some(problem) = crate::names::problem(&rname) {
                    return Err(Error::invalid(
                        "recordings",
                        format!("task {name:?}: recording name: {problem}"),
                    ));
                }
                if !seen.insert(rname.clone()) {
                    return Err(Error::invalid(
                        "recordings",
                        format!("task {name:?}: two recordings are named {rname:?}"),
                    ));
                }
                Ok(NamedRecording {
                    path: PathBuf::from(name).join(&rname),
                    name: rname,
                    rec,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Task {
            name: name.to_string(),
            recordings,
        })
    }

    /// Actions in order of first appearance across the task's recordings (name order of
    /// recordings, then time), which is also the order in which they are performed.
    pub fn actions(&self) -> Vec<String> {
        // `label_names` is already in order of first appearance; one pass, linear in labels.
        let mut names: Vec<String> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for r in &self.recordings {
            for n in r.rec.label_names() {
                if seen.insert(n.as_str()) {
                    names.push(n.clone());
                }
            }
        }
        names
    }

    /// Examples of `action` in the recordings whose indices are listed.
    pub fn examples(&self, action: &str, recordings: &[usize]) -> Vec<Example> {
        recordings
            .iter()
            .flat_map(|&i| {
                self.recordings[i]
                    .rec
                    .runs_of(action)
                    .into_iter()
                    .map(move |run| Example { recording: i, run })
            })
            .collect()
    }
}

/// Warnings found while loading (e.g. irregular time steps); the CLI prints them to stderr.
pub fn step_warning(path: &Path, rec: &Recording) -> Option<String> {
    let (n, median) = rec.irregular_steps();
    (n > 0).then(|| {
        format!(
            "warning: {}: {n} time steps differ from the median step {median:.6} s by more than 50%",
            crate::error::shown_path(path)
        )
    })
}

/// Load every task under `root` (or only `only_task`), recordings sorted by file name.
/// `warn` receives non-fatal warnings. The directories are listed by `fsutil::list_dir`: no
/// link to a directory is followed, and a `*.csv` that is not a regular file (a FIFO) is
/// skipped with a warning.
pub fn load(
    root: &Path,
    only_task: Option<&str>,
    warn: &mut dyn FnMut(String),
) -> Result<Vec<Task>> {
    use crate::fsutil::{list_dir, list_dir_of, Entry};
    if let Some(problem) = only_task.and_then(crate::names::problem) {
        return Err(Error::invalid("task", problem));
    }
    if !root.is_dir() {
        return Err(Error::input(root, "dataset directory not found"));
    }
    let mut tasks = Vec::new();
    let mut total = 0usize;
    for entry in list_dir(root, "csv", warn)? {
        let Entry::Dir(dir) = entry else { continue };
        let name = dir
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        if only_task.is_some_and(|t| t != name) {
            continue;
        }
        // The directory name becomes the task name, and so an output directory name.
        if let Some(problem) = crate::names::problem(&name) {
            return Err(Error::input(&dir, format!("task directory: {problem}")));
        }
        let mut recordings = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for file in list_dir_of(&dir, &["csv", "parquet"], warn)? {
            let Entry::File(file) = file else { continue };
            total += 1;
            if total > MAX_RECORDINGS {
                return Err(Error::input(
                    root,
                    format!("more than {MAX_RECORDINGS} recordings"),
                ));
            }
            let rec = Recording::load(&file)?;
            if let Some(w) = step_warning(&file, &rec) {
                warn(w);
            }
            let rname = file
                .file_stem()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            if let Some(problem) = crate::names::problem(&rname) {
                return Err(Error::input(
                    &file,
                    format!("recording file name: {problem}"),
                ));
            }
            if !seen.insert(rname.clone()) {
                return Err(Error::input(
                    &file,
                    "a recording of this name is already in the task (a .csv and a .parquet?)",
                ));
            }
            recordings.push(NamedRecording {
                name: rname,
                path: file,
                rec,
            });
        }
        if !recordings.is_empty() {
            tasks.push(Task { name, recordings });
        }
    }
    if let Some(t) = only_task {
        if tasks.is_empty() {
            return Err(Error::input(
                root.join(t),
                "task not found or has no recordings",
            ));
        }
    }
    if tasks.is_empty() {
        return Err(Error::input(
            root,
            "no recordings found (expected <root>/<task>/<recording>.csv)",
        ));
    }
    Ok(tasks)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec() -> Recording {
        Recording::new(vec![0.0, 0.1], vec![false, true], vec![[0.0; 3]; 2], &[]).unwrap()
    }

    /// Issue 20 item 14: a task or recording name becomes a path, so one that is not a plain
    /// path component is refused where it enters, before anything is trained or written.
    #[test]
    fn names_that_would_leave_the_output_directory_are_refused() {
        for bad in ["../../escaped", "/tmp/anywhere", "a/b", "..", ""] {
            let e = Task::from_recordings(bad, vec![("r".into(), rec())]).unwrap_err();
            assert!(
                matches!(e, Error::Invalid { field: "task", .. }),
                "{bad}: {e}"
            );
            let e = Task::from_recordings("ok", vec![(bad.into(), rec())]).unwrap_err();
            assert!(
                matches!(
                    e,
                    Error::Invalid {
                        field: "recordings",
                        ..
                    }
                ),
                "{bad}: {e}"
            );
            let e = load(
                Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data")),
                Some(bad),
                &mut |_| {},
            )
            .unwrap_err();
            assert!(
                matches!(e, Error::Invalid { field: "task", .. }),
                "{bad}: {e}"
            );
        }
        assert!(Task::from_recordings("peg_in_hole", vec![("rec_000".into(), rec())]).is_ok());
    }
}
