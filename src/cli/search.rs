//! `search`: one model's PSM search over recordings, the PSM stage alone.

use super::*;
use actionspot::backend::search::{Candidate, SearchSpec};
use actionspot::backend::Backend;
use actionspot::error::Result;
use actionspot::model::ActionModel;
use serde_json::json;
use std::path::Path;

// The arguments of `search`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long)]
    pub model: PathBuf,
    /// Recordings (CSV files or directories of them). Several, a directory, or `--out`:
    /// in parallel, one JSON line per recording (docs/cli.md "Many recordings per call").
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// Write the JSON lines of a batch here instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long = "top", default_value_t = DEFAULT_TOP_K, value_parser = ranges::count::<1, { ranges::MAX_TOP_K }>)]
    pub top: usize,
    #[arg(long = "min-len")]
    pub min_len: Option<usize>,
    #[arg(long = "max-len")]
    pub max_len: Option<usize>,
    /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
    #[arg(long)]
    pub json: bool,
}

/// `search`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args, backend: &dyn Backend) -> Result<()> {
    let Args {
        model,
        recordings,
        out,
        top,
        min_len,
        max_len,
        json,
        ..
    } = args;
    cmd_search(
        backend,
        &model,
        &Inputs::new(recordings, out, &model),
        top,
        min_len,
        max_len,
        json,
    )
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
