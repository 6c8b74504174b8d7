//! `score`: one model over one window of a recording.

use super::*;
use actionspot::error::{Error, Result};
use actionspot::model::phmm::theta_of;
use actionspot::model::ActionModel;
use serde_json::json;
use std::path::Path;

// The arguments of `score`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long)]
    pub model: PathBuf,
    pub recording: PathBuf,
    /// First sample (inclusive, default 0).
    #[arg(long)]
    pub from: Option<usize>,
    /// Last sample (inclusive, default the last one).
    #[arg(long)]
    pub to: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

/// `score`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args {
        model,
        recording,
        from,
        to,
        json,
    } = args;
    cmd_score(&model, &recording, from, to, json)
}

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
