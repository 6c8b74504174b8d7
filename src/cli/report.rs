//! `report`: the self-contained HTML report (`analysis::cmd_report`).

use super::*;
use actionspot::error::Result;

// The arguments of `report`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    pub dataset: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    #[arg(long = "phmm-states", default_value_t = defaults().phmm_states, value_parser = PHMM_STATES)]
    pub phmm_states: usize,
    /// Replace OUT if it exists.
    #[arg(long)]
    pub force: bool,
}

/// `report`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        out,
        seed,
        phmm_states,
        force,
    } = args;
    analysis::cmd_report(&dataset, &out, seed, phmm_states, force)
}
