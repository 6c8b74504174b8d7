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
mod batch;
mod bench;
mod evaluate;
mod extract;
mod import;
mod out;
mod ranges;
mod search;
mod train;
mod watch;

use batch::Inputs;
use bench::{cmd_bench, cmd_bench_extraction};
use evaluate::cmd_evaluate;
use extract::{cmd_extract, ExtractMode};
use search::{cmd_score, cmd_search};
use train::cmd_train;

use crate::backend::search::DEFAULT_TOP_K;
use crate::backend::{self, BackendKind};
use crate::data::dataset;
use crate::data::recording::Recording;
use crate::error::{Error, Result};
use crate::evaluate::EvalConfig;
use crate::extract::{Method, Ranking};
use crate::params::ParamGuard;
use crate::train::TrainConfig;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use crate::rng::DEFAULT_SEED;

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

#[derive(clap::Args, Debug, Clone)]
pub struct TrainArgs {
    /// PSM bins N_s.
    #[arg(long = "states", default_value_t = 10, value_parser = ranges::count::<1, { crate::model::phase::MAX_BINS }>)]
    pub states: usize,
    /// PSM probability clamp epsilon.
    #[arg(long, default_value_t = 0.01)]
    pub epsilon: f64,
    /// PHMM states (reduced automatically for short examples).
    #[arg(long = "phmm-states", default_value_t = 50, value_parser = PHMM_STATES)]
    pub phmm_states: usize,
    /// PHMM states from the training lengths: median example length / K (at most
    /// --phmm-states). Recorded in the model file.
    #[arg(long = "phmm-samples-per-state", value_name = "K")]
    pub samples_per_state: Option<f64>,
    /// Shrink each PHMM state's covariance toward the pooled one by S in [0, 1] (1: tied).
    #[arg(long = "cov-shrink", default_value_t = 0.0, value_name = "S")]
    pub cov_shrink: f64,
    /// Floor on every PHMM covariance eigenvalue, in squared data units (m^2 for metre data).
    #[arg(long = "cov-floor", default_value_t = 0.0, value_name = "V")]
    pub cov_floor: f64,
    /// Augmented copies per training recording (time warp, scale, rotation about z, event
    /// jitter and drops; docs/generalise.md). 0: none.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub augment: usize,
    /// Seed of the augmentation.
    #[arg(long = "augment-seed", default_value_t = DEFAULT_SEED)]
    pub augment_seed: u64,
    /// Calibrate for a new person: calibration scores its held-out recordings moved to
    /// synthetic people (tempo, scale, rotation, fewer events; docs/generalise.md).
    #[arg(long = "calibrate-shift")]
    pub calibrate_shift: bool,
    /// Spread of durations between people (sd of ln length), added to the training
    /// examples' spread in each duration prior.
    #[arg(long = "duration-spread", default_value_t = 0.0, value_name = "SD")]
    pub duration_spread: f64,
    /// Calibrate with one fold per subject (recording names subject_<N>_...) when the
    /// training recordings name several.
    #[arg(long = "subject-folds")]
    pub subject_folds: bool,
    #[command(flatten)]
    pub pool: PoolArgs,
}

/// `--phmm-states`: what a model may hold (`model::limits`).
const PHMM_STATES: fn(&str) -> std::result::Result<usize, String> =
    ranges::count::<1, { crate::model::limits::MAX_PHMM_STATES }>;

/// The model parameters of `recognize`, which trains no pools (so takes no pool flags).
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// PSM bins N_s.
    #[arg(long = "states", default_value_t = 10, value_parser = ranges::count::<1, { crate::model::phase::MAX_BINS }>)]
    pub states: usize,
    /// PSM probability clamp epsilon.
    #[arg(long, default_value_t = 0.01)]
    pub epsilon: f64,
    /// PHMM states (reduced automatically for short examples).
    #[arg(long = "phmm-states", default_value_t = 50, value_parser = PHMM_STATES)]
    pub phmm_states: usize,
}

/// Candidate pools of the combined extraction (also used by calibration during training).
/// Options, so a command that does not use them (`extract --mode paper`) can refuse them.
#[derive(clap::Args, Debug, Clone)]
pub struct PoolArgs {
    /// PSM windows kept after non-maximum suppression [default: 200].
    #[arg(long = "pool-size", value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
    pub pool_size: Option<usize>,
    /// NMS overlap limit (IoU) between kept PSM windows, in (0, 1] [default: 0.5].
    #[arg(long = "nms-iou")]
    pub nms_iou: Option<f64>,
    /// Windows kept per block of 1,024 starts and model: this many best by the combined score,
    /// plus this many best mutually distinct ones. Bounds the memory of long observations;
    /// `--all` and task decoding choose from what is kept [default: 64].
    #[arg(long = "pool-keep", value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
    pub pool_keep: Option<usize>,
}

impl PoolArgs {
    fn config(&self) -> Result<crate::extract::pool::PoolConfig> {
        let d = crate::extract::pool::PoolConfig::default();
        let cfg = crate::extract::pool::PoolConfig {
            psm_pool: self.pool_size.unwrap_or(d.psm_pool),
            nms_iou: self.nms_iou.unwrap_or(d.nms_iou),
            keep_per_block: self.pool_keep.unwrap_or(d.keep_per_block),
            ..d
        };
        if !(cfg.nms_iou > 0.0 && cfg.nms_iou <= 1.0) {
            return Err(Error::usage(format!(
                "--nms-iou must be in (0, 1], found {}",
                cfg.nms_iou
            )));
        }
        cfg.check_ref()?;
        Ok(cfg)
    }

    /// Whether any pool flag was given.
    fn given(&self) -> bool {
        self.pool_size.is_some() || self.nms_iou.is_some() || self.pool_keep.is_some()
    }
}

impl TrainArgs {
    fn config(&self) -> Result<TrainConfig> {
        let cfg = TrainConfig {
            psm_states: self.states,
            epsilon: self.epsilon,
            phmm_states: self.phmm_states,
            regularisation: crate::model::regularise::Regularisation {
                cov_shrink: self.cov_shrink,
                cov_floor: self.cov_floor,
                samples_per_state: self.samples_per_state,
            },
            augment: crate::data::augment::Augment {
                copies: self.augment,
                seed: self.augment_seed,
                ..Default::default()
            },
            calibration_shift: self
                .calibrate_shift
                .then_some(crate::data::augment::CALIBRATION_SHIFT),
            duration_spread: self.duration_spread,
            subject_folds: self.subject_folds,
        };
        cfg.check_ref()?;
        self.pool.config()?;
        Ok(cfg)
    }
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Generate the synthetic five-task dataset (the shipped data/ is `--seed 2014`).
    Synth {
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// Simulated people, each with a style of their own (tempo, reach, hand, hesitations,
        /// event noise, where they stand); names `subject_<s>_rec_<r>`, styles in
        /// OUT/subjects.json. Without it: the shipped single-style dataset.
        #[arg(long)]
        subjects: Option<usize>,
        /// Recordings per task and subject (with --subjects; default: 20 shared out, >= 6).
        #[arg(long = "per-subject", requires = "subjects")]
        per_subject: Option<usize>,
        /// Replace OUT if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Train one model per action from a dataset <root>/<task>/<recording>.csv.
    Train {
        dataset: PathBuf,
        /// Output directory; models go to <out>/<task>/<action>.json.
        #[arg(long)]
        out: PathBuf,
        /// Only this task.
        #[arg(long)]
        task: Option<String>,
        /// Train only on the recordings listed in FILE (one `<task>/<recording>` per line).
        #[arg(long)]
        recordings: Option<PathBuf>,
        #[command(flatten)]
        params: TrainArgs,
        /// Phase mapping of the PSM: uniform (Eq. 2) or dtw (Section 3.3; search still maps
        /// windows uniformly, so dtw models are for analysis).
        #[arg(long, value_enum, default_value_t = crate::analysis::recognize::PhaseMode::Uniform)]
        phase: crate::analysis::recognize::PhaseMode,
        /// Compute backend of the calibration (pools on held-out recordings).
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        /// Replace model files that exist in OUT.
        #[arg(long)]
        force: bool,
        #[arg(long)]
        json: bool,
    },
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
        /// in parallel, one JSON line per recording (README "Many recordings per call").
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
    Extract {
        /// A models directory (or one model file).
        #[arg(long)]
        models: PathBuf,
        /// Recordings (CSV files or directories of them). Several, a directory, or `--out`:
        /// in parallel, one JSON line per recording (README "Many recordings per call").
        #[arg(required = true)]
        recordings: Vec<PathBuf>,
        /// Write the JSON lines of a batch here instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
        /// K of `--mode paper`: PSM windows rescored by the PHMM [default: 30].
        #[arg(long = "top", value_parser = ranges::count::<1, { ranges::MAX_TOP_K }>)]
        top: Option<usize>,
        /// PHMM ranking of `--mode paper`: raw log-likelihood (the paper) or mean per sample
        /// [default: raw].
        #[arg(long, value_enum)]
        ranking: Option<Ranking>,
        /// One window per model. paper: K best PSM windows rescored by the PHMM (Section 3.1);
        /// diverse: an NMS-diverse PSM pool; combined: PSM + PHMM-grid pool and the calibrated
        /// combined score [default: joint decoding when the models allow it, see above].
        #[arg(long, value_enum, conflicts_with_all = ["all", "task", "open", "decode", "per_model"])]
        mode: Option<ExtractMode>,
        /// The best window per model by the calibrated combined score (`--mode combined`):
        /// one detection per action, for recordings of one task's demonstration.
        #[arg(long = "per-model", conflicts_with_all = ["all", "task", "open", "decode"])]
        per_model: bool,
        /// Every non-overlapping occurrence whose combined score passes the model's calibrated
        /// threshold (implies the combined pool).
        #[arg(long, conflicts_with = "task")]
        all: bool,
        /// Decode the whole observation as task TASK's actions in their trained order.
        #[arg(long)]
        task: Option<String>,
        /// Open world: every model's candidates judged by its verifier (calibrated with
        /// negatives, background model), competition across models for shared time.
        #[arg(long, conflicts_with_all = ["all", "task", "decode"])]
        open: bool,
        /// Joint decoding with every loaded model: any sequence of any task's action chains
        /// and background (needs models trained together: `train DATASET`). The default when
        /// the models allow it.
        #[arg(long, conflicts_with_all = ["all", "task"])]
        decode: bool,
        /// Keep only detections whose calibrated confidence (P(true occurrence), joint
        /// decoding) is at least P.
        #[arg(long = "min-confidence", value_name = "P")]
        min_confidence: Option<f64>,
        /// Length unit of the recordings' positions: mm converts them to metres (the unit of
        /// the shipped data and models trained on it); m runs them as they are. Without it a
        /// recording surely in millimetres is refused.
        #[arg(long, value_enum)]
        units: Option<crate::data::import::units::Units>,
        /// Write one label per sample to this CSV (`t,label`: `task.action`, or `background`).
        #[arg(long, value_name = "CSV")]
        frames: Option<PathBuf>,
        /// Also show the rejected best windows, marked as rejected (default: only accepted).
        #[arg(long)]
        candidates: bool,
        /// Score the detections against the recording's own `label` column (hits, false
        /// alarms, misses per action).
        #[arg(long)]
        truth: bool,
        /// Draw a timeline (one lane per action: true occurrences, accepted and rejected
        /// detections) to this SVG file.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[command(flatten)]
        pool: PoolArgs,
        /// PSM proposals per block of starts (K per block) instead of over the whole
        /// observation: what `watch` does, so its detections are these (docs/live.md).
        #[arg(long = "psm-per-block", value_name = "K", value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
        psm_per_block: Option<usize>,
        /// Seconds per sample of joint decoding's gap cost [default: the recording's mean step]
        /// (`watch --period`).
        #[arg(long, value_name = "S")]
        period: Option<f64>,
        /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        #[arg(long)]
        json: bool,
    },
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
        #[arg(long = "psm-per-block", value_name = "K", default_value_t = crate::extract::pool::PSM_PER_BLOCK, value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
        psm_per_block: usize,
        #[command(flatten)]
        pool: PoolArgs,
        /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
    },
    /// Reproduce the paper's extraction evaluation (Section 3.1) on a dataset.
    Evaluate {
        #[arg(default_value = "data")]
        dataset: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        #[arg(long = "top", default_value_t = DEFAULT_TOP_K, value_parser = ranges::count::<1, { ranges::MAX_TOP_K }>)]
        top: usize,
        /// Ranking of the paper protocol's headline (both are always reported).
        #[arg(long, value_enum, default_value_t = crate::extract::DEFAULT_RANKING)]
        ranking: Ranking,
        /// paper: the paper's protocol exactly and its baselines; full: also every extraction
        /// mode of actionspot (pools, combined score, occurrences, task decoding).
        #[arg(long, value_enum, default_value_t = crate::evaluate::Mode::Full)]
        mode: crate::evaluate::Mode,
        #[command(flatten)]
        params: TrainArgs,
        /// Open-world benchmark: also the observation repeating the held-out set 3 times
        /// (the one-pass observation is always evaluated in full mode).
        #[arg(long)]
        mixed: bool,
        /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        /// Cross-dataset: train on every recording of this dataset (with --test; DATASET is
        /// then unused).
        #[arg(long, requires = "test_set")]
        train: Option<PathBuf>,
        /// Cross-dataset: test on every recording of this dataset, task by task name.
        #[arg(long = "test", id = "test_set", requires = "train")]
        test: Option<PathBuf>,
        /// Per subject (recording names `subject_<N>_...`): train on the other subjects, test
        /// on this one; also the within-subject split of each subject.
        #[arg(long, conflicts_with = "train")]
        leave_subject_out: bool,
        #[arg(long)]
        json: bool,
    },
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
        #[arg(long, value_enum, default_value_t = crate::analysis::recognize::Protocol::Subsets)]
        protocol: crate::analysis::recognize::Protocol,
        /// dtw also scores DTW-warped PSMs and compares them with the uniform ones (Sec. 3.3).
        #[arg(long, value_enum, default_value_t = crate::analysis::recognize::PhaseMode::Uniform)]
        phase: crate::analysis::recognize::PhaseMode,
        /// Only these tasks (repeatable; default all).
        #[arg(long = "task")]
        tasks: Vec<String>,
        #[command(flatten)]
        params: ModelArgs,
        /// Sakoe-Chiba band half-width, a fraction of the reference length.
        #[arg(long, default_value_t = crate::analysis::dtw::DEFAULT_BAND)]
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
        #[arg(long, default_value_t = crate::analysis::tune::DEFAULT_FOLDS, value_parser = ranges::count::<2, { ranges::MAX_FOLDS }>)]
        folds: usize,
        /// Only these tasks (repeatable; default all).
        #[arg(long = "task")]
        tasks: Vec<String>,
        #[arg(long = "phmm-states", default_value_t = 50, value_parser = PHMM_STATES)]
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
    Import {
        #[arg(value_enum)]
        format: ImportFormat,
        /// The source tree (for kit-bimacs: the folder holding *derived_data and *ground_truth).
        src: PathBuf,
        /// Output dataset directory.
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_enum, default_value_t = crate::data::import::kit::HandChoice::Both)]
        hand: crate::data::import::kit::HandChoice,
        /// Frame rate: t = frame / fps (the motion-capture sample is about 60 Hz; the ZED sample
        /// does not state its rate).
        #[arg(long, default_value_t = 60.0)]
        fps: f64,
        /// Coordinate units of the source: auto (decided from box sizes), mm or m.
        #[arg(long, default_value = "auto")]
        units: crate::data::import::units::UnitsChoice,
        /// Semantic events: touch (box-centre distances), relations (the source's
        /// spatial_relations files, debounced) or both.
        #[arg(long, default_value = "touch")]
        events: crate::data::import::kit_source::EventSource,
        /// Relation names that make relation events (comma-separated).
        #[arg(long, default_value = "moving together", value_delimiter = ',')]
        relations: Vec<String>,
        /// Event channels: none (only `event`) or objects (also one `event:<class>` column per
        /// object class, which object's touching changed; needs --events touch).
        #[arg(long, value_enum, default_value_t = ChannelChoice::None)]
        channels: ChannelChoice,
        /// Touch thresholds in millimetres: ON,OFF (start below ON, stop above OFF).
        #[arg(long, default_value = "140,150")]
        touch: String,
        /// Replace OUT if it exists.
        #[arg(long)]
        force: bool,
        #[arg(long)]
        json: bool,
    },
    /// Rewrite a dataset with position features that do not depend on where a person stands
    /// (centred: minus the recording's median; velocity: m/s); labels and events kept.
    Transform {
        dataset: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// centred or velocity.
        #[arg(long)]
        features: crate::data::transform::Features,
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
        #[arg(long = "phmm-states", default_value_t = 50, value_parser = PHMM_STATES)]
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
    crate::params::named_for(e, crate::params::Surface::Cli)
}

/// The only place errors become exit codes. Every failure is 2 (the project's contract for bad
/// input, refused requests, I/O and GPU failures alike); the kind decides it, so a wrapped error
/// exits as its cause would.
pub fn exit_code(e: &Error) -> i32 {
    use crate::error::ErrorKind::*;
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
pub(crate) fn hook(bar: &ProgressBar) -> crate::progress::Progress {
    let b = bar.clone();
    let terminal = std::io::stderr().is_terminal();
    crate::progress::Progress::new(move |done, total| {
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
        Command::Search { backend, .. }
        | Command::Train { backend, .. }
        | Command::Extract { backend, .. }
        | Command::Watch { backend, .. }
        | Command::Evaluate { backend, .. } => *backend,
        _ => BackendKind::Cpu,
    };
    let backend = backend::select(kind)?;
    match cmd {
        Command::Synth {
            seed,
            out,
            subjects,
            per_subject,
            force,
        } => {
            let Some(n) = subjects else {
                let files = crate::data::synth::files(seed);
                let bytes: usize = files.iter().map(|f| f.1.len()).sum();
                crate::fsutil::write_dir_atomic(&out, &files, force)?;
                eprintln!(
                    "wrote {} recordings ({bytes} bytes) to {}",
                    files.len(),
                    out.display()
                );
                return Ok(());
            };
            // Bounded (a dataset's size), then streamed to disk one recording at a time with a
            // bar: memory stays one recording whatever the size.
            use crate::data::synth_subjects as subj;
            let per = per_subject.unwrap_or_else(|| subj::default_per_subject(n.max(1)));
            subj::check_size(n, per)?;
            let mut dir = crate::fsutil::DirWriter::new(&out, force)?;
            let total = crate::data::synth::task_list().len() * n * per;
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
        Command::Train {
            dataset,
            out,
            task,
            recordings,
            params,
            phase,
            force,
            json,
            ..
        } => cmd_train(
            &*backend,
            &dataset,
            &out,
            task.as_deref(),
            recordings.as_deref(),
            &params,
            phase,
            force,
            json,
        ),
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
        Command::Extract {
            models,
            recordings,
            out,
            top,
            ranking,
            mode,
            all,
            task,
            open,
            decode,
            candidates,
            truth,
            plot,
            pool,
            psm_per_block,
            period,
            json,
            per_model,
            min_confidence,
            units,
            frames,
            ..
        } => {
            let mode = mode.or(per_model.then_some(ExtractMode::Combined));
            // None: the best method the models support (`extract::default_method`).
            let method = match (all, task, mode) {
                _ if open => Some(Method::Open),
                _ if decode => Some(Method::Joint),
                (true, _, _) => Some(Method::All),
                (false, Some(task), _) => Some(Method::Decode { task }),
                (false, None, Some(ExtractMode::Paper)) => Some(Method::Paper {
                    ranking: ranking.unwrap_or(crate::extract::DEFAULT_RANKING),
                    k: top.unwrap_or(DEFAULT_TOP_K),
                }),
                (false, None, Some(ExtractMode::Diverse)) => Some(Method::Diverse),
                (false, None, Some(ExtractMode::Combined)) => Some(Method::Combined),
                (false, None, None) => None,
            };
            // A command accepts only the flags it uses.
            let paper = matches!(method, Some(Method::Paper { .. }));
            if !paper && (top.is_some() || ranking.is_some()) {
                return Err(Error::usage(format!(
                    "--top and --ranking apply to --mode paper only, not to {}",
                    method.as_ref().map_or("the default method", |m| m.name())
                )));
            }
            if paper && pool.given() {
                return Err(Error::usage(
                    "--pool-size, --nms-iou and --pool-keep do not apply to --mode paper",
                ));
            }
            let view = crate::cli::extract::View {
                candidates,
                truth,
                plot,
                frames,
                min_confidence,
                units,
            };
            if let Some(p) = period.filter(|p| !(p.is_finite() && *p > 0.0)) {
                return Err(Error::usage(format!(
                    "--period must be positive, found {p}"
                )));
            }
            cmd_extract(
                &*backend,
                &models,
                &Inputs::new(recordings, out, &models),
                method.as_ref(),
                &pool,
                &crate::cli::extract::Stream {
                    psm_per_block,
                    period,
                },
                &view,
                json,
            )
        }
        Command::Watch {
            models,
            input,
            task,
            open,
            decode,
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
        Command::Evaluate {
            dataset,
            seed,
            top,
            ranking,
            mode,
            params,
            mixed,
            train,
            test,
            leave_subject_out,
            json,
            ..
        } => {
            check_top(top)?;
            // A command accepts only the flags it uses: the paper's protocol has no pools.
            if mode == crate::evaluate::Mode::Paper && params.pool.given() {
                return Err(Error::usage(
                    "--pool-size, --nms-iou and --pool-keep do not apply to --mode paper",
                ));
            }
            let cfg = EvalConfig {
                seed,
                train: params.config()?,
                k: top,
                ranking,
                mode,
                pool: params.pool.config()?,
                progress: Default::default(),
            };
            let repeats: &[usize] = if mixed { &[1, 3] } else { &[1] };
            let what = match (train, test) {
                (Some(a), Some(b)) => evaluate::What::Cross(a, b),
                _ if leave_subject_out => evaluate::What::LeaveSubjectOut(dataset),
                _ => evaluate::What::Split(dataset),
            };
            cmd_evaluate(&*backend, &what, &cfg, repeats, json)
        }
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
            &crate::analysis::recognition::RecognizeArgs {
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
            let mut dir = crate::fsutil::DirWriter::new(&out, force)?;
            for t in &tasks {
                for r in &t.recordings {
                    let rec = crate::data::transform::apply(&r.rec, features)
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
        Command::Import {
            format: ImportFormat::KitBimacs,
            src,
            out,
            hand,
            fps,
            units,
            events,
            relations,
            channels,
            touch,
            force,
            json,
        } => {
            let opts = crate::data::import::kit_source::ImportOptions {
                hands: hand,
                fps,
                rule: parse_touch(&touch)?,
                units,
                events,
                relations,
                channels: channels == ChannelChoice::Objects,
                progress: Default::default(),
            };
            import::cmd_import(&src, &out, &opts, force, json)
        }
    }
}

/// `import --channels`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ChannelChoice {
    None,
    Objects,
}

/// `--touch ON,OFF` (millimetres): finite, positive, ON <= OFF.
fn parse_touch(s: &str) -> Result<crate::data::import::kit::TouchRule> {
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
    Ok(crate::data::import::kit::TouchRule { on, off })
}
