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
mod evaluate;
mod extract;
mod import;
mod out;
mod ranges;
mod search;
mod synth;
mod train;
mod watch;

use args::PHMM_STATES;
pub use args::{ModelArgs, PoolArgs, TrainArgs};
use batch::Inputs;
use bench::{cmd_bench, cmd_bench_extraction};
use search::{cmd_score, cmd_search};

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
    Score {
        #[arg(long)]
        model: PathBuf,
        recording: PathBuf,
        /// First sample (inclusive, default 0).
        #[arg(long)]
        from: Option<usize>,
        /// Last sample (inclusive, default the last one).
        #[arg(long)]
        to: Option<usize>,
        #[arg(long)]
        json: bool,
    },
    /// PSM search: the best K subsequences of a recording.
    Search {
        #[arg(long)]
        model: PathBuf,
        /// Recordings (CSV files or directories of them). Several, a directory, or `--out`:
        /// in parallel, one JSON line per recording (docs/cli.md "Many recordings per call").
        #[arg(required = true)]
        recordings: Vec<PathBuf>,
        /// Write the JSON lines of a batch here instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long = "top", default_value_t = DEFAULT_TOP_K, value_parser = ranges::count::<1, { ranges::MAX_TOP_K }>)]
        top: usize,
        #[arg(long = "min-len")]
        min_len: Option<usize>,
        #[arg(long = "max-len")]
        max_len: Option<usize>,
        /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        #[arg(long)]
        json: bool,
    },
    /// Find the loaded models' actions in observations. By default joint decoding of the whole
    /// observation with every model (`--decode`) when the models were trained together (with
    /// open-world calibration), else the best window per model (`--per-model`); a note on
    /// stderr names the method.
    ///
    /// A person the models never saw: add a few of their labelled takes to the training set
    /// (on the ZED people, three takes raise joint decoding's F1 from 0.29-0.43 to 0.80-0.81);
    /// with none, train with `--calibrate-shift` or `--duration-spread 0.2` (F1 0.29 -> 0.66-0.68
    /// one way, unchanged the other; both cost within one person). docs/generalise.md.
    Extract(extract::Args),
    /// Live extraction: CSV rows (header first) from stdin or a file being written, one JSON
    /// line per detection once it is final (docs/live.md).
    Watch {
        /// A models directory (or one model file).
        #[arg(long)]
        models: PathBuf,
        /// The recording being written (`-` or nothing: stdin).
        input: Option<PathBuf>,
        /// Every non-overlapping occurrence above each model's threshold (the default).
        #[arg(long, conflicts_with_all = ["task", "open", "decode"])]
        all: bool,
        /// Decode the stream as task TASK's actions in their trained order.
        #[arg(long, conflicts_with_all = ["open", "decode"])]
        task: Option<String>,
        /// Open world: verifier and competition across models.
        #[arg(long, conflicts_with = "decode")]
        open: bool,
        /// Joint decoding with every loaded model.
        #[arg(long)]
        decode: bool,
        /// The method by name: all, decode (with --task), open, joint (`extract --method`);
        /// --all, --task, --open and --decode are its short forms.
        #[arg(long, value_name = "NAME", conflicts_with_all = ["all", "open", "decode"])]
        method: Option<String>,
        /// Keep reading the file as it grows, like `tail -f`.
        #[arg(long)]
        follow: bool,
        /// With --follow: end the stream after S seconds without a new row [default: never].
        #[arg(long, value_name = "S", requires = "follow")]
        idle: Option<f64>,
        /// Also write the current guess for what is not final yet, marked provisional.
        #[arg(long)]
        provisional: bool,
        /// Provisional guesses at most every S seconds of observation time.
        #[arg(
            long,
            value_name = "S",
            default_value_t = 1.0,
            requires = "provisional"
        )]
        every: f64,
        /// Seconds per sample of joint decoding's gap cost (the stream's own step is unknown
        /// until it ends; `extract --period` gives the same answer offline).
        #[arg(long, value_name = "S", default_value_t = 1.0 / 30.0)]
        period: f64,
        /// PSM proposals per block of 1,024 starts.
        #[arg(long = "psm-per-block", value_name = "K", default_value_t = actionspot::extract::pool::PSM_PER_BLOCK, value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
        psm_per_block: usize,
        #[command(flatten)]
        pool: PoolArgs,
        /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
    },
    /// Reproduce the paper's extraction evaluation (Section 3.1) on a dataset.
    Evaluate(evaluate::Args),
    /// Throughput of PSM search and PHMM forward: the chosen backend against the CPU.
    Bench {
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        #[arg(long, value_enum, default_value_t = crate::bench::BenchSize::Small, conflicts_with = "extraction")]
        size: crate::bench::BenchSize,
        /// Instead of the kernels: the whole extraction of one long observation (15 models),
        /// stage by stage, on the CPU and the chosen backend.
        #[arg(long)]
        extraction: bool,
        /// Samples of the observation of `--extraction` (default 30 minutes at 30 Hz).
        #[arg(long, default_value_t = crate::bench::extraction::DEFAULT_SAMPLES, requires = "extraction",
              value_parser = ranges::count::<{ ranges::MIN_BENCH_SAMPLES }, { ranges::MAX_BENCH_SAMPLES }>)]
        samples: usize,
        /// With `--extraction`: time the chosen backend only, without the CPU row (a GPU
        /// host's long observations, where the CPU row would take most of the time).
        #[arg(long, requires = "extraction")]
        no_cpu: bool,
        /// Instead of the kernels: live extraction (`watch`) replayed on `evaluate`'s
        /// open-world observation: decision latency, throughput and memory per stream, per
        /// method a stream runs (docs/live.md "Figures").
        #[arg(long, conflicts_with_all = ["extraction", "size"])]
        live: bool,
        /// With `--live`: the dataset whose `evaluate` split gives the observation.
        #[arg(long, value_name = "DIR", default_value = "data", requires = "live")]
        data: PathBuf,
        /// With `--live`: these models instead of training as `evaluate` trains them (they
        /// should not have seen the split's test recordings).
        #[arg(long, value_name = "DIR", requires = "live")]
        models: Option<PathBuf>,
        /// With `--live`: memory of one joint stream over the observation repeated to these
        /// lengths in hours, read at each (comma-separated; e.g. 1,4,24).
        #[arg(long, value_name = "H,...", value_delimiter = ',', requires = "live")]
        hours: Vec<f64>,
        /// With `--live`: samples per push.
        #[arg(long, default_value_t = 30, requires = "live",
              value_parser = ranges::count::<1, 100_000>)]
        chunk: usize,
        #[arg(long)]
        json: bool,
    },
    /// Recognition of presegmented actions by every model (Section 3.2, Figs. 18, 20).
    Recognize {
        dataset: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        /// PSM likelihood: exact average over all 3/4 subsets (the paper) or leave-one-out.
        #[arg(long, value_enum, default_value_t = actionspot::analysis::recognize::Protocol::Subsets)]
        protocol: actionspot::analysis::recognize::Protocol,
        /// dtw also scores DTW-warped PSMs and compares them with the uniform ones (Sec. 3.3).
        #[arg(long, value_enum, default_value_t = actionspot::analysis::recognize::PhaseMode::Uniform)]
        phase: actionspot::analysis::recognize::PhaseMode,
        /// Only these tasks (repeatable; default all).
        #[arg(long = "task")]
        tasks: Vec<String>,
        #[command(flatten)]
        params: ModelArgs,
        /// Sakoe-Chiba band half-width, a fraction of the reference length.
        #[arg(long, default_value_t = actionspot::analysis::dtw::DEFAULT_BAND)]
        band: f64,
        /// Write the matrices (CSV) and recognize.json to DIR.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace OUT if it exists.
        #[arg(long)]
        force: bool,
        #[arg(long)]
        json: bool,
    },
    /// Choose Ns and eps per action by cross-validation and write models trained with them.
    Tune {
        dataset: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        #[arg(long, default_value_t = actionspot::analysis::tune::DEFAULT_FOLDS, value_parser = ranges::count::<2, { ranges::MAX_FOLDS }>)]
        folds: usize,
        /// Only these tasks (repeatable; default all).
        #[arg(long = "task")]
        tasks: Vec<String>,
        #[arg(long = "phmm-states", default_value_t = defaults().phmm_states, value_parser = PHMM_STATES)]
        phmm_states: usize,
        #[arg(long)]
        json: bool,
    },
    /// Histogram distances between models' PSMs (Section 3.2.1, Fig. 19).
    Compare {
        models: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Import real recordings into a dataset (one CSV per take and hand; docs/kit.md).
    Import(import::Args),
    /// Rewrite a dataset with position features that do not depend on where a person stands
    /// (centred: minus the recording's median; velocity: m/s); labels and events kept.
    Transform {
        dataset: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// centred or velocity.
        #[arg(long)]
        features: actionspot::data::transform::Features,
        /// Replace OUT if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Write a self-contained HTML report (figures, evaluation, recognition, models).
    Report {
        dataset: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        #[arg(long = "phmm-states", default_value_t = defaults().phmm_states, value_parser = PHMM_STATES)]
        phmm_states: usize,
        /// Replace OUT if it exists.
        #[arg(long)]
        force: bool,
    },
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
        Command::Search { backend, .. } | Command::Watch { backend, .. } => *backend,
        _ => BackendKind::Cpu,
    };
    let backend = backend::select(kind)?;
    match cmd {
        Command::Synth(args) => synth::run(args),
        Command::Train(args) => train::run(args),
        Command::Score {
            model,
            recording,
            from,
            to,
            json,
        } => cmd_score(&model, &recording, from, to, json),
        Command::Search {
            model,
            recordings,
            out,
            top,
            min_len,
            max_len,
            json,
            ..
        } => cmd_search(
            &backend,
            &model,
            &Inputs::new(recordings, out, &model),
            top,
            min_len,
            max_len,
            json,
        ),
        Command::Extract(args) => extract::run(args),
        Command::Watch {
            models,
            input,
            task,
            open,
            decode,
            method,
            follow,
            idle,
            provisional,
            every,
            period,
            psm_per_block,
            pool,
            ..
        } => {
            let method = match task {
                task if method.is_some() => {
                    extract::method_named(method.as_deref().unwrap_or_default(), None, None, task)?
                }
                _ if open => Method::Open,
                _ if decode => Method::Joint,
                Some(task) => Method::Decode { task },
                None => Method::All,
            };
            for (flag, v) in [("--every", Some(every)), ("--idle", idle)] {
                if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(Error::usage(format!("{flag} must be positive, found {v}")));
                }
            }
            watch::cmd_watch(
                &*backend,
                &models,
                input.as_deref(),
                method,
                &pool,
                &watch::WatchArgs {
                    follow,
                    provisional: provisional.then_some(every),
                    idle,
                    period,
                    psm_per_block,
                },
            )
        }
        Command::Evaluate(args) => evaluate::run(args),
        Command::Bench {
            backend,
            live: true,
            data,
            models,
            hours,
            chunk,
            json,
            ..
        } => bench::cmd_bench_live(backend, &data, models.as_deref(), &hours, chunk, json),
        Command::Bench {
            backend,
            extraction: true,
            samples,
            no_cpu,
            json,
            ..
        } => cmd_bench_extraction(backend, samples, no_cpu, json),
        Command::Bench {
            backend,
            size,
            json,
            ..
        } => cmd_bench(backend, size, json),
        Command::Recognize {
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
        } => crate::cli::analysis::cmd_recognize(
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
        ),
        Command::Tune {
            dataset,
            out,
            seed,
            folds,
            tasks,
            phmm_states,
            json,
        } => crate::cli::analysis::cmd_tune(&dataset, &out, &tasks, seed, folds, phmm_states, json),
        Command::Compare { models, json } => crate::cli::analysis::cmd_compare(&models, json),
        Command::Report {
            dataset,
            out,
            seed,
            phmm_states,
            force,
        } => crate::cli::analysis::cmd_report(&dataset, &out, seed, phmm_states, force),
        Command::Transform {
            dataset,
            out,
            features,
            force,
        } => {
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
        Command::Import(args) => import::run(args),
    }
}

/// `import --channels`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ChannelChoice {
    None,
    Objects,
}

/// `--touch ON,OFF` (millimetres): finite, positive, ON <= OFF.
fn parse_touch(s: &str) -> Result<actionspot::data::import::kit::TouchRule> {
    let bad = || {
        Error::usage(format!(
            "--touch expects ON,OFF in mm with 0 < ON <= OFF, found {s:?}"
        ))
    };
    let (on, off) = s.split_once(',').ok_or_else(bad)?;
    let on: f64 = on.trim().parse().map_err(|_| bad())?;
    let off: f64 = off.trim().parse().map_err(|_| bad())?;
    if !(on.is_finite() && off.is_finite() && on > 0.0 && on <= off) {
        return Err(bad());
    }
    Ok(actionspot::data::import::kit::TouchRule { on, off })
}
