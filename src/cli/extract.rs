//! `extract`: one extraction method over one recording, through [`Extractor`].

use super::*;
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::extract::{Extractor, Method};
use crate::model;
use serde_json::json;
use std::path::Path;

/// Single-window methods of `extract --mode` (`--all` and `--task` choose the others).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExtractMode {
    Paper,
    Diverse,
    Combined,
}

pub(super) fn cmd_extract(
    backend: &dyn Backend,
    models: &Path,
    recording: &Path,
    method: &Method,
    pool: &PoolArgs,
    json: bool,
) -> Result<()> {
    let models = model::load_all(models)?;
    let rec = load_recording(recording)?;
    {
        let refs: Vec<&crate::model::ActionModel> = models.iter().collect();
        let name = recording.display().to_string();
        crate::extract::sanity::warnings(&name, &rec, &refs, None)
            .into_iter()
            .for_each(warn);
    }
    let in_rec = |e: Error| e.context(recording.display().to_string());
    let extractor = Extractor::new(&models, backend, pool.config()?)?;
    let detections = extractor.run(&rec, method).map_err(in_rec)?;
    if json {
        print_json(&json!({ "method": method.name(), "actions": detections }));
        return Ok(());
    }
    println!(
        "{:<16} {:<10} {:>8} {:>8} {:>9} {:>9} {:>10} {:>14} {:>10} {:>10} {:>9}",
        "task",
        "action",
        "start",
        "end",
        "start_s",
        "end_s",
        "psm",
        "phmm",
        "phmm/n",
        "score",
        "margin"
    );
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    for d in &detections {
        println!(
            "{:<16} {:<10} {:>8} {:>8} {:>9.3} {:>9.3} {:>10.4} {:>14.3} {:>10.4} {:>10} {:>9}",
            d.task,
            d.action,
            d.start,
            d.end,
            d.start_s,
            d.end_s,
            d.psm_score,
            d.phmm_score,
            d.phmm_mean,
            opt(d.score),
            opt(d.margin),
        );
    }
    Ok(())
}
