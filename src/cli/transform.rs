//! `transform`: a dataset rewritten with position features that do not depend on where a person
//! stands.

use super::*;
use actionspot::error::Result;

// The arguments of `transform`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    pub dataset: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// centred or velocity.
    #[arg(long)]
    pub features: actionspot::data::transform::Features,
    /// Replace OUT if it exists.
    #[arg(long)]
    pub force: bool,
}

/// `transform`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        out,
        features,
        force,
    } = args;
    let tasks = dataset::load(&dataset, None, &mut warn)?;
    let mut dir = actionspot::fsutil::DirWriter::new(&out, force)?;
    for t in &tasks {
        for r in &t.recordings {
            let rec = actionspot::data::transform::apply(&r.rec, features)
                .map_err(|e| e.context(r.path.display().to_string()))?;
            dir.add(
                &format!("{}/{}.csv", t.name, r.name),
                rec.to_csv().as_bytes(),
            )?;
        }
    }
    let n = dir.len();
    dir.commit()?;
    eprintln!("wrote {n} recordings to {}", out.display());
    Ok(())
}
