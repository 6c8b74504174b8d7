//! `compare`: histogram distances between models' PSMs (`analysis::cmd_compare`).

use super::*;
use actionspot::error::Result;

// The arguments of `compare`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    pub models: PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// `compare`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args { models, json } = args;
    analysis::cmd_compare(&models, json)
}
