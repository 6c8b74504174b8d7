//! `recognize`: recognition of presegmented actions by every model (`analysis::cmd_recognize`).

use super::*;
use actionspot::error::Result;

// The arguments of `recognize`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    pub dataset: PathBuf,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// PSM likelihood: exact average over all 3/4 subsets (the paper) or leave-one-out.
    #[arg(long, value_enum, default_value_t = actionspot::analysis::recognize::Protocol::Subsets)]
    pub protocol: actionspot::analysis::recognize::Protocol,
    /// dtw also scores DTW-warped PSMs and compares them with the uniform ones (Sec. 3.3).
    #[arg(long, value_enum, default_value_t = actionspot::analysis::recognize::PhaseMode::default())]
    pub phase: actionspot::analysis::recognize::PhaseMode,
    /// Only these tasks (repeatable; default all).
    #[arg(long = "task")]
    pub tasks: Vec<String>,
    #[command(flatten)]
    pub params: ModelArgs,
    /// Sakoe-Chiba band half-width, a fraction of the reference length.
    #[arg(long, default_value_t = actionspot::analysis::dtw::DEFAULT_BAND)]
    pub band: f64,
    /// Write the matrices (CSV) and recognize.json to DIR.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace OUT if it exists.
    #[arg(long)]
    pub force: bool,
    #[arg(long)]
    pub json: bool,
}

/// `recognize`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        seed,
        protocol,
        phase,
        tasks,
        params,
        band,
        out,
        force,
        json,
    } = args;
    analysis::cmd_recognize(
        &dataset,
        &tasks,
        &actionspot::analysis::recognize_run::RecognizeArgs {
            seed,
            protocol,
            phase,
            states: params.states,
            epsilon: params.epsilon,
            phmm_states: params.phmm_states,
            band,
        },
        out.as_deref(),
        force,
        json,
    )
}
