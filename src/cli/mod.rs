//! The command line. Every command reads its inputs, calls the library and prints either a
//! table or (with `--json`) one JSON document on stdout. Any error is one line on stderr and
//! exit code 2; output files are written atomically, so a failure leaves none behind.

// Every command prints through `out` (a closed pipe or a full disk is not a panic); these
// shadow std's macros in this module and the command modules below.
macro_rules! println {
    () => { $crate::cli::out::write(format_args!(""), true) };
    ($($arg:tt)*) => { $crate::cli::out::write(format_args!($($arg)*), true) };
}
macro_rules! print {
    ($($arg:tt)*) => { $crate::cli::out::write(format_args!($($arg)*), false) };
}

pub mod analysis;
mod args;
mod batch;
mod bench;
mod compare;
mod evaluate;
mod extract;
mod import;
mod out;
mod ranges;
mod recognize;
mod report;
mod score;
mod search;
mod synth;
mod train;
mod transform;
mod tune;
mod watch;

use args::PHMM_STATES;
pub use args::{ModelArgs, PoolArgs, TrainArgs};
use batch::Inputs;

use actionspot::backend::search::DEFAULT_TOP_K;
use actionspot::backend::{self, BackendKind};
use actionspot::data::dataset;
use actionspot::data::recording::Recording;
use actionspot::error::{Error, Result};
use actionspot::extract::defaults::defaults;
use actionspot::extract::{Method, Ranking};
use actionspot::params::ParamGuard;
use actionspot::train::TrainConfig;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use actionspot::rng::DEFAULT_SEED;

#[derive(Parser, Debug)]
#[command(
    name = "actionspot",
    version,
    about = "Find known manipulation actions in long observations (PSM + PHMM)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Generate the synthetic five-task dataset (the shipped data/ is `--seed 2014`).
    Synth(synth::Args),
    /// Train one model per action from a dataset <root>/<task>/<recording>.csv.
    Train(train::Args),
    /// Score one window of a recording with a model.
    Score(score::Args),
    /// PSM search: the best K subsequences of a recording.
    Search(search::Args),
    /// Find the loaded models' actions in observations. By default joint decoding of the whole
    /// observation with every model (`--decode`) when the models were trained together (with
    /// open-world calibration), else the best window per model (`--per-model`); a note on
    /// stderr names the method.
    ///
    /// A person the models never saw: add a few of their labelled takes to the training set
    /// (on the ZED people, three takes raise joint decoding's F1 from 0.29-0.43 to 0.80-0.81);
    /// with none, train with `--calibrate-shift` or `--duration-spread 0.2` (F1 0.29 -> 0.66-0.68
    /// one way, unchanged the other; both cost within one person). `train --score-norm` lifts it
    /// one way only (0.29 -> 0.49) and `--adapt` not at all. Where several people were
    /// recorded, train on all of them (synthetic people, 18 recordings per task from three
    /// against one: joint F1 on a fourth 0.43-0.50 -> 0.52-0.83). docs/generalise.md.
    Extract(extract::Args),
    /// Live extraction: CSV rows (header first) from stdin or a file being written, one JSON
    /// line per detection once it is final (docs/live.md).
    Watch(watch::Args),
    /// Reproduce the paper's extraction evaluation (Section 3.1) on a dataset.
    Evaluate(evaluate::Args),
    /// Throughput of PSM search and PHMM forward: the chosen backend against the CPU.
    Bench(bench::Args),
    /// Recognition of presegmented actions by every model (Section 3.2, Figs. 18, 20).
    Recognize(recognize::Args),
    /// Choose Ns and eps per action by cross-validation and write models trained with them.
    Tune(tune::Args),
    /// Histogram distances between models' PSMs (Section 3.2.1, Fig. 19).
    Compare(compare::Args),
    /// Import real recordings into a dataset (one CSV per take and hand; docs/kit.md).
    Import(import::Args),
    /// Rewrite a dataset with position features that do not depend on where a person stands
    /// (centred: minus the recording's median; velocity: m/s); labels and events kept.
    Transform(transform::Args),
    /// Write a self-contained HTML report (figures, evaluation, recognition, models).
    Report(report::Args),
}

/// Source formats of `import`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ImportFormat {
    /// The KIT Bimanual Actions Dataset's derived data (3d_objects + ground truth).
    KitBimacs,
}

/// Entry point of the binary: returns the process exit code.
pub fn main() -> i32 {
    out::install_panic_hook();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    match run(cli.command) {
        Ok(()) => {
            out::finish();
            batch::EXIT_CODE.load(std::sync::atomic::Ordering::Relaxed)
        }
        Err(e) => {
            let e = flag_names(e);
            eprintln!("error: {e}");
            exit_code(&e)
        }
    }
}

/// The library names an invalid parameter by its field; the CLI user knows it by its flag
/// (`params::PARAM_NAMES`).
fn flag_names(e: Error) -> Error {
    actionspot::params::named_for(e, actionspot::params::Surface::Cli)
}

/// The only place errors become exit codes. Every failure is 2 (the project's contract for bad
/// input, refused requests, I/O and GPU failures alike); the kind decides it, so a wrapped error
/// exits as its cause would.
pub fn exit_code(e: &Error) -> i32 {
    use actionspot::error::ErrorKind::*;
    match e.kind() {
        Input | Usage | Io | Gpu | Invalid => 2,
    }
}

pub(crate) fn warn(msg: String) {
    eprintln!("{msg}");
}

/// A bar on stderr (hidden when stderr is not a terminal). Of unknown length (0), it stays
/// hidden until a library hook ([`hook`]) gives it its total, so it never shows "0/0".
pub(crate) fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = if !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else if len == 0 {
        ProgressBar::with_draw_target(Some(0), indicatif::ProgressDrawTarget::hidden())
    } else {
        ProgressBar::new(len)
    };
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix:>10} [{bar:30}] {pos}/{len} {msg} [{elapsed_precise}, ETA {eta}]",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(what.to_string());
    bar
}

/// A library progress hook that moves `bar` (length and position from the library). The
/// position never shows beyond the length: a shorter total moves the position first.
pub(crate) fn hook(bar: &ProgressBar) -> actionspot::progress::Progress {
    let b = bar.clone();
    let terminal = std::io::stderr().is_terminal();
    actionspot::progress::Progress::new(move |done, total| {
        let done = done.min(total);
        if b.length().is_some_and(|l| total < l) {
            b.set_position(done);
            b.set_length(total);
        } else {
            b.set_length(total);
            b.set_position(done);
        }
        if terminal && b.is_hidden() && total > 0 {
            b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
    })
}

pub(crate) fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

pub(crate) fn load_recording(path: &Path) -> Result<Recording> {
    let rec = Recording::load(path)?;
    if let Some(w) = dataset::step_warning(path, &rec) {
        warn(w);
    }
    if rec.is_empty() {
        return Err(Error::input(path, "the recording has no samples"));
    }
    Ok(rec)
}

pub(crate) fn check_top(k: usize) -> Result<()> {
    if k == 0 {
        return Err(Error::usage("--top must be at least 1"));
    }
    Ok(())
}

pub fn run(cmd: Command) -> Result<()> {
    let kind = match &cmd {
        Command::Search(args) => args.backend,
        Command::Watch(args) => args.backend,
        _ => BackendKind::Cpu,
    };
    let backend = backend::select(kind)?;
    match cmd {
        Command::Synth(args) => synth::run(args),
        Command::Train(args) => train::run(args),
        Command::Score(args) => score::run(args),
        Command::Search(args) => search::run(args, &*backend),
        Command::Extract(args) => extract::run(args),
        Command::Watch(args) => watch::run(args, &*backend),
        Command::Evaluate(args) => evaluate::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Recognize(args) => recognize::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Report(args) => report::run(args),
        Command::Transform(args) => transform::run(args),
        Command::Import(args) => import::run(args),
    }
}

/// `import --channels`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ChannelChoice {
    None,
    Objects,
}

/// `--touch adaptive` or `--touch ON,OFF[,FRAMES]` (millimetres: finite, positive, ON <= OFF;
/// FRAMES a whole number of frames the new state must hold, 1 when absent).
fn parse_touch(s: &str) -> Result<actionspot::data::import::kit::Touch> {
    use actionspot::data::import::kit::{Touch, TouchRule, TouchThresholds, ADAPTIVE_TOUCH};
    if s.trim() == "adaptive" {
        return Ok(ADAPTIVE_TOUCH);
    }
    let bad = || {
        Error::usage(format!(
            "--touch expects adaptive or ON,OFF[,FRAMES] (mm, 0 < ON <= OFF; FRAMES a whole \
             number in 1..={}), found {s:?}",
            actionspot::data::import::kit::MAX_FRAMES
        ))
    };
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let (on, off, frames) = match parts.as_slice() {
        [on, off] => (on, off, None),
        [on, off, frames] => (on, off, Some(frames)),
        _ => return Err(bad()),
    };
    let on: f64 = on.parse().map_err(|_| bad())?;
    let off: f64 = off.parse().map_err(|_| bad())?;
    if !(on.is_finite() && off.is_finite() && on > 0.0 && on <= off) {
        return Err(bad());
    }
    let min_frames = match frames {
        None => 1,
        Some(f) => f.parse::<usize>().map_err(|_| bad())?,
    };
    if !(1..=actionspot::data::import::kit::MAX_FRAMES).contains(&min_frames) {
        return Err(bad());
    }
    Ok(Touch {
        thresholds: TouchThresholds::Fixed(TouchRule { on, off }),
        min_frames,
    })
}
