//! `train`: demonstrations to calibrated models, written per task and action.

use super::*;
use crate::backend::Backend;
use crate::data::dataset;
use crate::error::{Error, Result};
use crate::model::ActionModel;
use crate::rng::DEFAULT_SEED;
use serde_json::json;
use std::path::Path;

/// A `--recordings` list names at most `dataset::MAX_RECORDINGS` recordings: a few MB.
const MAX_LIST_BYTES: u64 = 16 << 20;

/// Parse a `--recordings` list: `<task>/<recording>` per line (a `.csv` suffix is optional);
/// blank lines and `#` comments are skipped. Returns (task, recording) pairs.
fn read_recording_list(path: &Path) -> Result<Vec<(String, String, u64)>> {
    let bytes = crate::fsutil::read_capped(path, MAX_LIST_BYTES)?;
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
                        crate::error::excerpt(line)
                    ),
                ))
            }
        }
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
pub(super) fn cmd_train(
    backend: &dyn Backend,
    root: &Path,
    out: &Path,
    only_task: Option<&str>,
    list: Option<&Path>,
    params: &TrainArgs,
    phase: crate::analysis::recognize::PhaseMode,
    json: bool,
) -> Result<()> {
    let cfg = params.config()?;
    let tasks = dataset::load(root, only_task, &mut warn)?;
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
    // Per recording of each task: the calibration's held-out recordings (the library reports).
    let bar = progress(0, "train");
    let mut models: Vec<ActionModel> = Vec::new();
    let mut calibrations = Vec::new();
    // Per trained task: (task index, training recordings, its models' range, CV pools).
    let mut trained = Vec::new();
    for (ti, task) in tasks.iter().enumerate() {
        bar.set_message(task.name.clone());
        let idx: Vec<usize> = (0..task.recordings.len())
            .filter(|&i| {
                selection.as_ref().is_none_or(|sel| {
                    sel.iter()
                        .any(|(t, r, _)| t == &task.name && r == &task.recordings[i].name)
                })
            })
            .collect();
        if idx.is_empty() {
            continue;
        }
        bar.reset_eta();
        let mut warnings = Vec::new();
        let (ms, reports, cv) = crate::extract::calibrate::train_calibrated_cv(
            backend,
            task,
            &idx,
            &cfg,
            &params.pool.config()?,
            DEFAULT_SEED,
            &mut |w| warnings.push(w),
            &hook(&bar),
        )?;
        let ms = crate::analysis::recognition::apply_phase(task, &idx, ms, phase, &cfg)?;
        warnings.into_iter().for_each(|w| bar.suspend(|| warn(w)));
        trained.push((ti, idx, models.len()..models.len() + ms.len(), cv));
        models.extend(ms);
        calibrations.extend(reports);
    }
    bar.finish_and_clear();
    if models.is_empty() {
        return Err(Error::usage("no recordings selected for training"));
    }
    // With several tasks, each is the others' negatives: open-world calibration.
    if trained.len() >= 2 {
        let pool_cfg = params.pool.config()?;
        let fitted = {
            let training: Vec<crate::extract::open_calibrate::TaskTraining> = trained
                .iter()
                .map(
                    |(ti, idx, range, cv)| crate::extract::open_calibrate::TaskTraining {
                        task: &tasks[*ti],
                        train: idx,
                        models: &models[range.clone()],
                        cv,
                    },
                )
                .collect();
            crate::extract::open_calibrate::calibrate(backend, &training, &pool_cfg, DEFAULT_SEED)?
        };
        for ((_, _, range, _), per_model) in trained.iter().zip(fitted) {
            for (m, [open, _]) in models[range.clone()].iter_mut().zip(per_model) {
                if let Some(c) = m.calibration.as_mut() {
                    c.open_world = Some(open);
                }
            }
        }
    }
    // Everything trained: only now write, all files or none.
    let files: Vec<_> = models
        .iter()
        .map(|m| (m.rel_path(), m.to_json().into_bytes()))
        .collect();
    crate::fsutil::write_files_atomic(out, &files)?;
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
