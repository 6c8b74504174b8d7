//! `synth`: the seeded synthetic dataset (the shipped data/ is `--seed 2014`), or one of many
//! subjects streamed to disk one recording at a time.

use super::*;

// The arguments of `synth`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    #[arg(long)]
    pub out: PathBuf,
    /// Simulated people, each with a style of their own (tempo, reach, hand, hesitations,
    /// event noise, where they stand); names `subject_<s>_rec_<r>`, styles in
    /// OUT/subjects.json. Without it: the shipped single-style dataset.
    #[arg(long)]
    pub subjects: Option<usize>,
    /// Recordings per task and subject (with --subjects; default: 20 shared out, >= 6).
    #[arg(long = "per-subject", requires = "subjects")]
    pub per_subject: Option<usize>,
    /// Replace OUT if it exists.
    #[arg(long)]
    pub force: bool,
}

/// `synth`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args {
        seed,
        out,
        subjects,
        per_subject,
        force,
        ..
    } = args;
    let Some(n) = subjects else {
        let files = actionspot::data::synth::files(seed);
        let bytes: usize = files.iter().map(|f| f.1.len()).sum();
        actionspot::fsutil::write_dir_atomic(&out, &files, force)?;
        eprintln!(
            "wrote {} recordings ({bytes} bytes) to {}",
            files.len(),
            out.display()
        );
        return Ok(());
    };
    // Bounded (a dataset's size), then streamed to disk one recording at a time with a
    // bar: memory stays one recording whatever the size.
    use actionspot::data::synth_subjects as subj;
    let per = per_subject.unwrap_or_else(|| subj::default_per_subject(n.max(1)));
    subj::check_size(n, per)?;
    let mut dir = actionspot::fsutil::DirWriter::new(&out, force)?;
    let total = actionspot::data::synth::task_list().len() * n * per;
    let bar = progress(total as u64, "synth");
    let mut bytes = 0usize;
    for (rel, csv) in subj::recordings(seed, n, per) {
        dir.add(&rel, &csv)?;
        bytes += csv.len();
        bar.inc(1);
    }
    bar.finish_and_clear();
    let json = serde_json::to_string_pretty(&subj::styles(seed, n)).unwrap_or_default();
    dir.add("subjects.json", json.as_bytes())?;
    let files = dir.len();
    dir.commit()?;
    eprintln!(
        "wrote {files} recordings ({bytes} bytes) to {}",
        out.display()
    );
    Ok(())
}
