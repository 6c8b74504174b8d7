//! `extract`: every extraction mode over one recording.

use super::*;
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::extract::{self, ExtractOptions};
use crate::model::{self, ActionModel};
use serde_json::json;
use std::path::Path;

/// Extraction modes of `extract` (`--all` and `--task` are separate).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExtractMode {
    Paper,
    Diverse,
    Combined,
}

/// What `extract` reports.
pub(super) enum How {
    Best(ExtractMode),
    All,
    Task(String),
}

fn feature_row(
    m: &ActionModel,
    f: &crate::extract::pool::Features,
    score: Option<f64>,
) -> serde_json::Value {
    let mut v = json!({"task": m.task, "action": m.action, "start": f.start, "end": f.end,
        "psm_score": f.psm, "phmm_score": f.phmm_raw, "phmm_mean": f.phmm_mean});
    if let Some(s) = score {
        v["score"] = json!(s);
        v["log_duration_prior"] = json!(f.log_prior);
    }
    v
}

pub(super) fn cmd_extract(
    backend: &dyn Backend,
    models: &Path,
    recording: &Path,
    opts: &ExtractOptions,
    pool: &PoolArgs,
    how: How,
    json: bool,
) -> Result<()> {
    use crate::extract::modes;
    check_top(opts.k)?;
    let mut models = model::load_all(models)?;
    if let How::Task(t) = &how {
        models.retain(|m| &m.task == t);
        if models.is_empty() {
            return Err(Error::usage(format!("no models of task {t:?} were found")));
        }
        models.sort_by_key(|m| m.calibration.as_ref().map_or(0, |c| c.order));
    }
    let rec = load_recording(recording)?;
    // Every mode needs every model's shortest window to fit (as the paper's search requires).
    if let Some(m) = models.iter().find(|m| m.min_len > rec.len()) {
        return Err(Error::usage(format!(
            "{}: the observation has {} samples, fewer than the min length {} of {}/{}",
            recording.display(),
            rec.len(),
            m.min_len,
            m.task,
            m.action
        )));
    }
    let refs: Vec<&ActionModel> = models.iter().collect();
    let name = recording.display().to_string();
    crate::extract::sanity::warnings(&name, &rec, &refs, None)
        .into_iter()
        .for_each(warn);
    let in_rec = |e: Error| Error::usage(format!("{}: {e}", recording.display()));
    let pool_cfg = pool.config()?;
    let actions: Vec<serde_json::Value> = match &how {
        How::Best(ExtractMode::Paper) => {
            let results = extract::extract(backend, &rec, &refs, opts).map_err(in_rec)?;
            models
                .iter()
                .zip(&results)
                .filter_map(|(m, r)| {
                    r.winner().map(|w| {
                        json!({"task": m.task, "action": m.action, "start": w.start, "end": w.end,
                               "psm_score": w.psm_score, "phmm_score": w.phmm_score,
                               "phmm_mean": w.phmm_mean})
                    })
                })
                .collect()
        }
        How::Best(ExtractMode::Diverse) => {
            let best = modes::diverse(backend, &rec, &refs, &pool_cfg).map_err(in_rec)?;
            models
                .iter()
                .zip(&best)
                .filter_map(|(m, f)| f.as_ref().map(|f| feature_row(m, f, None)))
                .collect()
        }
        How::Best(ExtractMode::Combined) => {
            let pools = modes::pools(backend, &rec, &refs, &pool_cfg).map_err(in_rec)?;
            models
                .iter()
                .zip(modes::best(&pools, &refs))
                .filter_map(|(m, d)| d.map(|d| feature_row(m, &d.features, Some(d.score))))
                .collect()
        }
        How::All => {
            let pools = modes::pools(backend, &rec, &refs, &pool_cfg).map_err(in_rec)?;
            models
                .iter()
                .zip(modes::all(&pools, &refs))
                .flat_map(|(m, ds)| {
                    ds.into_iter()
                        .map(|d| feature_row(m, &d.features, Some(d.score)))
                        .collect::<Vec<_>>()
                })
                .collect()
        }
        How::Task(_) => {
            let whole = 0..refs.len();
            let tasks = std::slice::from_ref(&whole);
            let mut scan = modes::scan(backend, &rec, &refs, tasks, &pool_cfg).map_err(in_rec)?;
            std::mem::take(&mut scan.chains[0])
                .into_iter()
                .map(|(i, d)| feature_row(&models[i], &d.features, Some(d.score)))
                .collect()
        }
    };
    if json {
        print_json(&json!({ "actions": actions }));
    } else {
        println!(
            "{:<16} {:<10} {:>8} {:>8} {:>10} {:>14} {:>10} {:>10}",
            "task", "action", "start", "end", "psm", "phmm", "phmm/n", "score"
        );
        for a in &actions {
            let score = a["score"]
                .as_f64()
                .map_or("-".to_string(), |v| format!("{v:.4}"));
            println!(
                "{:<16} {:<10} {:>8} {:>8} {:>10.4} {:>14.3} {:>10.4} {:>10}",
                a["task"].as_str().unwrap_or(""),
                a["action"].as_str().unwrap_or(""),
                a["start"].as_u64().unwrap_or(0),
                a["end"].as_u64().unwrap_or(0),
                a["psm_score"].as_f64().unwrap_or(f64::NAN),
                a["phmm_score"].as_f64().unwrap_or(f64::NAN),
                a["phmm_mean"].as_f64().unwrap_or(f64::NAN),
                score,
            );
        }
    }
    Ok(())
}
