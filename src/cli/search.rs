//! `score` and `search`: one model over one recording, the PSM stage alone.

use super::*;
use actionspot::backend::search::{Candidate, SearchSpec};
use actionspot::backend::Backend;
use actionspot::error::{Error, Result};
use actionspot::model::phmm::theta_of;
use actionspot::model::ActionModel;
use serde_json::json;
use std::path::Path;

pub(super) fn cmd_score(
    model: &Path,
    recording: &Path,
    from: Option<usize>,
    to: Option<usize>,
    json: bool,
) -> Result<()> {
    let m = ActionModel::load(model)?;
    let rec = load_recording(recording)?;
    let a = from.unwrap_or(0);
    let b = to.unwrap_or(rec.len() - 1);
    if b >= rec.len() || a >= b {
        return Err(Error::usage(format!(
            "need 0 <= --from < --to < {} (the recording's samples), found --from {a} --to {b}",
            rec.len()
        )));
    }
    let psm = m.psm.score(&rec.event[a..=b]);
    let xs = &rec.xyz[a..=b];
    let theta = theta_of(xs);
    let phmm = m.phmm.forward(xs, theta);
    if json {
        print_json(
            &json!({"psm_log_likelihood": psm, "phmm_log_likelihood": phmm, "theta": theta}),
        );
    } else {
        println!("window            [{a}, {b}] ({} samples)", b - a + 1);
        println!("psm log-lik       {psm:.6}");
        println!("phmm log-lik      {phmm:.6}");
        println!(
            "theta             {:.5} {:.5} {:.5}",
            theta[0], theta[1], theta[2]
        );
    }
    Ok(())
}

pub(super) fn cmd_search(
    backend: &dyn Backend,
    model: &Path,
    inputs: &Inputs,
    k: usize,
    min_len: Option<usize>,
    max_len: Option<usize>,
    json: bool,
) -> Result<()> {
    check_top(k)?;
    let m = ActionModel::load(model)?;
    let one = |recording: &Path| -> Result<Vec<Candidate>> {
        let rec = load_recording(recording)?;
        let spec = SearchSpec {
            psm: &m.psm,
            min_len: min_len.unwrap_or(m.min_len),
            max_len: max_len.unwrap_or(m.max_len),
            k,
        };
        Ok(backend
            .psm_search(&rec.event, &[spec])
            .map_err(|e| e.context(recording.display().to_string()))?
            .remove(0))
    };
    let Some(recording) = inputs.single() else {
        return inputs.run_batch("search", &|p| Ok(json!({ "candidates": one(p)? })));
    };
    let cands = one(recording)?;
    if json {
        print_json(&json!({ "candidates": cands }));
    } else {
        println!(
            "{:>4} {:>8} {:>8} {:>12}",
            "rank", "start", "end", "psm score"
        );
        for (i, c) in cands.iter().enumerate() {
            println!("{:>4} {:>8} {:>8} {:>12.6}", i + 1, c.start, c.end, c.score);
        }
    }
    Ok(())
}
