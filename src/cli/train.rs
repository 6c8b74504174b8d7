//! `train`: demonstrations to calibrated models, written per task and action.

use super::*;
use actionspot::backend::Backend;
use actionspot::data::dataset;
use actionspot::error::{Error, Result};
use actionspot::rng::DEFAULT_SEED;
use serde_json::json;
use std::path::Path;

// The arguments of `train`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    pub dataset: PathBuf,
    /// Output directory; models go to <out>/<task>/<action>.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Only this task.
    #[arg(long)]
    pub task: Option<String>,
    /// Train only on the recordings listed in FILE (one `<task>/<recording>` per line).
    #[arg(long)]
    pub recordings: Option<PathBuf>,
    #[command(flatten)]
    pub params: TrainArgs,
    /// Phase mapping of the PSM: uniform (Eq. 2) or dtw (Section 3.3; search still maps
    /// windows uniformly, so dtw models are for analysis).
    #[arg(long, value_enum, default_value_t = actionspot::analysis::recognize::PhaseMode::default())]
    pub phase: actionspot::analysis::recognize::PhaseMode,
    /// Compute backend of the calibration (pools on held-out recordings).
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
    /// Replace model files that exist in OUT.
    #[arg(long)]
    pub force: bool,
    #[arg(long)]
    pub json: bool,
}

/// `train`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let backend = actionspot::backend::select(args.backend)?;
    let Args {
        dataset,
        out,
        task,
        recordings,
        params,
        phase,
        force,
        json,
        ..
    } = args;
    cmd_train(
        &*backend,
        &dataset,
        &out,
        task.as_deref(),
        recordings.as_deref(),
        &params,
        phase,
        force,
        json,
    )
}

/// A `--recordings` list names at most `dataset::MAX_RECORDINGS` recordings: a few MB.
const MAX_LIST_BYTES: u64 = 16 << 20;

/// Parse a `--recordings` list: `<task>/<recording>` per line (a `.csv` suffix is optional);
/// blank lines and `#` comments are skipped. Returns (task, recording) pairs.
fn read_recording_list(path: &Path) -> Result<Vec<(String, String, u64)>> {
    let bytes = actionspot::fsutil::read_capped(path, MAX_LIST_BYTES)?;
    let text = String::from_utf8(bytes).map_err(|_| Error::input(path, "not valid UTF-8"))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let name = line.strip_suffix(".csv").unwrap_or(line);
        match name.split_once('/') {
            Some((t, r)) if !t.is_empty() && !r.is_empty() && !r.contains('/') => {
                out.push((t.to_string(), r.to_string(), i as u64 + 1))
            }
            _ => {
                return Err(Error::at(
                    path,
                    Some(i as u64 + 1),
                    None,
                    format!(
                        "expected <task>/<recording>, found {}",
                        actionspot::error::excerpt(line)
                    ),
                ))
            }
        }
    }
    Ok(out)
}

/// The tasks that `out` holds model files of (`<out>/<task>/*.json`).
fn tasks_in(out: &Path) -> Vec<String> {
    let Ok(dirs) = std::fs::read_dir(out) else {
        return Vec::new();
    };
    let mut tasks: Vec<String> = dirs
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|d| {
            std::fs::read_dir(d).is_ok_and(|fs| {
                fs.filter_map(|e| e.ok()).any(|f| {
                    f.file_type().is_ok_and(|t| t.is_file())
                        && f.path().extension().and_then(|e| e.to_str()) == Some("json")
                })
            })
        })
        .filter_map(|d| d.file_name().and_then(|n| n.to_str()).map(str::to_string))
        .collect();
    tasks.sort();
    tasks
}

#[allow(clippy::too_many_arguments)]
pub(super) fn cmd_train(
    backend: &dyn Backend,
    root: &Path,
    out: &Path,
    only_task: Option<&str>,
    list: Option<&Path>,
    params: &TrainArgs,
    phase: actionspot::analysis::recognize::PhaseMode,
    force: bool,
    json: bool,
) -> Result<()> {
    let cfg = params.config()?;
    let tasks = dataset::load(root, only_task, &mut warn)?;
    // Refused before minutes of training, not after.
    let before = tasks_in(out);
    if !force {
        if let Some(t) = tasks.iter().find(|t| before.contains(&t.name)) {
            return Err(Error::usage(format!(
                "{} already holds models of task {}: pass --force to replace them",
                out.display(),
                t.name
            )));
        }
    }
    let selection = list.map(read_recording_list).transpose()?;
    if let (Some(sel), Some(list)) = (&selection, list) {
        for (t, r, line) in sel {
            let known = tasks
                .iter()
                .any(|task| &task.name == t && task.recordings.iter().any(|x| &x.name == r));
            if !known && only_task.is_none_or(|o| o == t) {
                return Err(Error::at(
                    list,
                    Some(*line),
                    None,
                    format!("recording {t}/{r} is not in {}", root.display()),
                ));
            }
        }
    }
    // The selected training recordings of each task.
    let selected: Vec<Vec<usize>> = tasks
        .iter()
        .map(|task| {
            (0..task.recordings.len())
                .filter(|&i| {
                    selection.as_ref().is_none_or(|sel| {
                        sel.iter()
                            .any(|(t, r, _)| t == &task.name && r == &task.recordings[i].name)
                    })
                })
                .collect()
        })
        .collect();
    // One bar for all the work: each task's calibration, then the open-world calibration's
    // steps (`train_run::train_steps`).
    let [base, open] = actionspot::analysis::train_run::train_steps(&selected);
    let bar = progress(base + open, "train");
    let names: Vec<&str> = tasks
        .iter()
        .zip(&selected)
        .filter(|(_, idx)| !idx.is_empty())
        .map(|(t, _)| t.name.as_str())
        .collect();
    bar.set_message(names.join(", "));
    let whole = {
        let (inner, b) = (hook(&bar), bar.clone());
        actionspot::progress::Progress::new(move |done, total| {
            if open > 0 && done >= base {
                b.set_message("open-world calibration");
            }
            inner.report(done, total);
        })
    };
    let trained = actionspot::analysis::train_run::train_dataset(
        backend,
        &tasks,
        &selected,
        &cfg,
        &params.pool.checked()?,
        phase,
        DEFAULT_SEED,
        &mut |w| bar.suspend(|| warn(w)),
        &whole,
    );
    bar.finish_and_clear();
    let (models, calibrations) = trained?;
    // Everything trained: only now write, all files or none.
    let files: Vec<_> = models
        .iter()
        .map(|m| (m.rel_path(), m.to_json().into_bytes()))
        .collect();
    if let Some((rel, _)) = files
        .iter()
        .find(|(rel, _)| !force && out.join(rel).exists())
    {
        return Err(Error::usage(format!(
            "{} exists: pass --force to replace it",
            out.join(rel).display()
        )));
    }
    actionspot::fsutil::write_files_atomic(out, &files)?;
    // Models left beside the new ones were calibrated with the models just replaced: joint
    // decoding needs every loaded model calibrated together.
    let kept: Vec<&String> = before
        .iter()
        .filter(|t| !models.iter().any(|m| &m.task == *t))
        .collect();
    if !kept.is_empty() {
        let trained: Vec<&str> = {
            let mut v: Vec<&str> = models.iter().map(|m| m.task.as_str()).collect();
            v.dedup();
            v
        };
        warn(format!(
            "warning: {} also holds models of {} not trained with {}: their open-world calibration (joint decoding, `extract --decode` and its default) no longer matches the set; `extract` on the whole folder runs {}; retrain every task together to restore it: `actionspot train {} --out {} --force`",
            out.display(),
            kept.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
            trained.join(", "),
            if trained.len() >= 2 {
                "joint decoding with a stale calibration"
            } else {
                "the best window per model (--decode refuses, naming the model)"
            },
            root.display(),
            out.display()
        ));
    }
    if json {
        print_json(
            &json!({"models": models.iter().zip(&calibrations).map(|(m, c)| json!({
            "task": m.task, "action": m.action,
            "path": out.join(m.rel_path()).display().to_string(),
            "psm_states": m.psm.states(), "phmm_states": m.phmm.states(),
            "length": {"min": m.min_len, "max": m.max_len},
            "calibration": c,
        })).collect::<Vec<_>>()}),
        );
    } else {
        println!(
            "{:<16} {:<10} {:>5} {:>5} {:>12}  path",
            "task", "action", "Ns", "Ms", "length"
        );
        for m in &models {
            println!(
                "{:<16} {:<10} {:>5} {:>5} {:>12}  {}",
                m.task,
                m.action,
                m.psm.states(),
                m.phmm.states(),
                format!("{}..{}", m.min_len, m.max_len),
                out.join(m.rel_path()).display()
            );
        }
    }
    Ok(())
}
