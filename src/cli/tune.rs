//! `tune`: Ns and eps per action by cross-validation (`analysis::cmd_tune`).

use super::*;
use actionspot::error::Result;

// The arguments of `tune`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    pub dataset: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    #[arg(long, default_value_t = actionspot::analysis::tune::DEFAULT_FOLDS, value_parser = ranges::count::<2, { ranges::MAX_FOLDS }>)]
    pub folds: usize,
    /// Only these tasks (repeatable; default all).
    #[arg(long = "task")]
    pub tasks: Vec<String>,
    #[arg(long = "phmm-states", default_value_t = defaults().phmm_states, value_parser = PHMM_STATES)]
    pub phmm_states: usize,
    #[arg(long)]
    pub json: bool,
}

/// `tune`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        out,
        seed,
        folds,
        tasks,
        phmm_states,
        json,
    } = args;
    analysis::cmd_tune(&dataset, &out, &tasks, seed, folds, phmm_states, json)
}
