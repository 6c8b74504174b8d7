//! The command line. Every command reads its inputs, calls the library and prints either a
//! table or (with `--json`) one JSON document on stdout. Any error is one line on stderr and
//! exit code 2; output files are written atomically, so a failure leaves none behind.

use crate::backend::cpu::Cpu;
use crate::backend::{self, Backend, BackendKind};
use crate::dataset;
use crate::error::{Error, Result};
use crate::evaluate::{self, EvalConfig};
use crate::extract::{self, ExtractOptions, Ranking};
use crate::model::{self, ActionModel};
use crate::phmm::theta_of;
use crate::recording::Recording;
use crate::search::{SearchSpec, DEFAULT_TOP_K};
use crate::train::TrainConfig;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Seed of the shipped dataset and default seed of the evaluation split.
pub const DEFAULT_SEED: u64 = 2014;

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
    #[arg(long = "states", default_value_t = 10)]
    pub states: usize,
    /// PSM probability clamp epsilon.
    #[arg(long, default_value_t = 0.01)]
    pub epsilon: f64,
    /// PHMM states (reduced automatically for short examples).
    #[arg(long = "phmm-states", default_value_t = 50)]
    pub phmm_states: usize,
    #[command(flatten)]
    pub pool: PoolArgs,
}

/// Candidate pools of the combined extraction (also used by calibration during training).
#[derive(clap::Args, Debug, Clone)]
pub struct PoolArgs {
    /// PSM windows kept after non-maximum suppression.
    #[arg(long = "pool-size", default_value_t = crate::pool::PoolConfig::default().psm_pool)]
    pub pool_size: usize,
    /// NMS overlap limit (IoU) between kept PSM windows.
    #[arg(long = "nms-iou", default_value_t = crate::pool::PoolConfig::default().nms_iou)]
    pub nms_iou: f64,
    /// Windows kept per block of 1,024 starts and model: this many best by the combined score,
    /// plus this many best mutually distinct ones. Bounds the memory of long observations;
    /// `--all` and task decoding choose from what is kept.
    #[arg(long = "pool-keep", default_value_t = crate::pool::KEEP_PER_BLOCK)]
    pub pool_keep: usize,
}

impl PoolArgs {
    fn config(&self) -> Result<crate::pool::PoolConfig> {
        if !(self.nms_iou > 0.0 && self.nms_iou <= 1.0) {
            return Err(Error::usage(format!(
                "--nms-iou must be in (0, 1], found {}",
                self.nms_iou
            )));
        }
        if self.pool_keep == 0 {
            return Err(Error::usage("--pool-keep must be at least 1"));
        }
        Ok(crate::pool::PoolConfig {
            psm_pool: self.pool_size,
            nms_iou: self.nms_iou,
            keep_per_block: self.pool_keep,
            ..Default::default()
        })
    }
}

impl TrainArgs {
    fn config(&self) -> Result<TrainConfig> {
        let cfg = TrainConfig {
            psm_states: self.states,
            epsilon: self.epsilon,
            phmm_states: self.phmm_states,
        };
        cfg.check()?;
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
        #[arg(long, value_enum, default_value_t = crate::recognize::PhaseMode::Uniform)]
        phase: crate::recognize::PhaseMode,
        /// Compute backend of the calibration (pools on held-out recordings).
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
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
        /// Recordings (CSV files or dataset directories). Several, a directory, or `--out`:
        /// in parallel, one JSON line per recording (README "Many recordings per call").
        #[arg(required = true)]
        recordings: Vec<PathBuf>,
        /// Write the JSON lines of a batch here instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long = "top", default_value_t = DEFAULT_TOP_K)]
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
    /// Two-stage extraction (PSM candidates, PHMM rescoring) of every model's action.
    Extract {
        /// A models directory (or one model file).
        #[arg(long)]
        models: PathBuf,
        /// Recordings (CSV files or dataset directories). Several, a directory, or `--out`:
        /// in parallel, one JSON line per recording (README "Many recordings per call").
        #[arg(required = true)]
        recordings: Vec<PathBuf>,
        /// Write the JSON lines of a batch here instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long = "top", default_value_t = DEFAULT_TOP_K)]
        top: usize,
        /// PHMM ranking of `--mode paper`: raw log-likelihood (the paper) or mean per sample.
        #[arg(long, value_enum, default_value_t = extract::DEFAULT_RANKING)]
        ranking: Ranking,
        /// paper: K best PSM windows rescored by the PHMM (Section 3.1); diverse: an NMS-diverse
        /// PSM pool; combined: PSM + PHMM-grid pool and the calibrated combined score.
        #[arg(long, value_enum, default_value_t = ExtractMode::Combined)]
        mode: ExtractMode,
        /// Every non-overlapping occurrence whose combined score passes the model's calibrated
        /// threshold (implies the combined pool).
        #[arg(long, conflicts_with = "task")]
        all: bool,
        /// Decode the whole observation as task TASK's actions in their trained order.
        #[arg(long)]
        task: Option<String>,
        #[command(flatten)]
        pool: PoolArgs,
        /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        #[arg(long)]
        json: bool,
    },
    /// Reproduce the paper's extraction evaluation (Section 3.1) on a dataset.
    Evaluate {
        #[arg(default_value = "data")]
        dataset: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        #[arg(long = "top", default_value_t = DEFAULT_TOP_K)]
        top: usize,
        /// Ranking of the paper protocol's headline (both are always reported).
        #[arg(long, value_enum, default_value_t = extract::DEFAULT_RANKING)]
        ranking: Ranking,
        /// paper: the paper's protocol exactly and its baselines; full: also every extraction
        /// mode of actionspot (pools, combined score, occurrences, task decoding).
        #[arg(long, value_enum, default_value_t = evaluate::Mode::Full)]
        mode: evaluate::Mode,
        #[command(flatten)]
        params: TrainArgs,
        /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        #[arg(long)]
        json: bool,
    },
    /// Throughput of PSM search and PHMM forward: the chosen backend against the CPU.
    Bench {
        #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
        backend: BackendKind,
        #[arg(long, value_enum, default_value_t = crate::bench::BenchSize::Small)]
        size: crate::bench::BenchSize,
        /// Instead of the kernels: the whole extraction of one long observation (15 models),
        /// stage by stage, on the CPU and the chosen backend.
        #[arg(long)]
        extraction: bool,
        /// Samples of the observation of `--extraction` (default 30 minutes at 30 Hz).
        #[arg(long, default_value_t = crate::bench_extraction::DEFAULT_SAMPLES)]
        samples: usize,
        #[arg(long)]
        json: bool,
    },
    /// Recognition of presegmented actions by every model (Section 3.2, Figs. 18, 20).
    Recognize {
        dataset: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        /// PSM likelihood: exact average over all 3/4 subsets (the paper) or leave-one-out.
        #[arg(long, value_enum, default_value_t = crate::recognize::Protocol::Subsets)]
        protocol: crate::recognize::Protocol,
        /// dtw also scores DTW-warped PSMs and compares them with the uniform ones (Sec. 3.3).
        #[arg(long, value_enum, default_value_t = crate::recognize::PhaseMode::Uniform)]
        phase: crate::recognize::PhaseMode,
        /// Only these tasks (repeatable; default all).
        #[arg(long = "task")]
        tasks: Vec<String>,
        #[command(flatten)]
        params: TrainArgs,
        /// Sakoe-Chiba band half-width, a fraction of the reference length.
        #[arg(long, default_value_t = crate::dtw::DEFAULT_BAND)]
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
        #[arg(long, default_value_t = crate::tune::DEFAULT_FOLDS)]
        folds: usize,
        /// Only these tasks (repeatable; default all).
        #[arg(long = "task")]
        tasks: Vec<String>,
        #[arg(long = "phmm-states", default_value_t = 50)]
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
        #[arg(long, value_enum, default_value_t = crate::kit::HandChoice::Both)]
        hand: crate::kit::HandChoice,
        /// Frame rate: t = frame / fps.
        #[arg(long, default_value_t = 60.0)]
        fps: f64,
        /// Replace OUT if it exists.
        #[arg(long)]
        force: bool,
        #[arg(long)]
        json: bool,
    },
    /// Write a self-contained HTML report (figures, evaluation, recognition, models).
    Report {
        dataset: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        #[arg(long = "phmm-states", default_value_t = 50)]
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
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    match run(cli.command) {
        Ok(()) => crate::cli_batch::EXIT_CODE.load(std::sync::atomic::Ordering::Relaxed),
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
}

fn warn(msg: String) {
    eprintln!("{msg}");
}

fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(len)
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix:>10} [{bar:30}] {pos}/{len} {msg} [{elapsed_precise}, ETA {eta}]",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(what.to_string());
    bar
}

fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

fn load_recording(path: &Path) -> Result<Recording> {
    let rec = Recording::load(path)?;
    if let Some(w) = dataset::step_warning(path, &rec) {
        warn(w);
    }
    if rec.is_empty() {
        return Err(Error::input(path, "the recording has no samples"));
    }
    Ok(rec)
}

fn check_top(k: usize) -> Result<()> {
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
        | Command::Evaluate { backend, .. } => *backend,
        _ => BackendKind::Cpu,
    };
    let backend = backend::select(kind)?;
    match cmd {
        Command::Synth { seed, out, force } => {
            let files = crate::synth::files(seed);
            let bytes: usize = files.iter().map(|f| f.1.len()).sum();
            crate::fsutil::write_dir_atomic(&out, &files, force)?;
            eprintln!(
                "wrote {} recordings ({bytes} bytes) to {}",
                files.len(),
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
        } => {
            check_top(top)?;
            let m = ActionModel::load(&model)?;
            let one = |p: &Path| search_candidates(&backend, &m, p, top, min_len, max_len);
            match single(&recordings, &out) {
                Some(r) => print_search(&one(r)?, json),
                None => {
                    let recs = crate::cli_batch::expand(&recordings)?;
                    let bar = progress(recs.len() as u64, "search");
                    let each = |p: &Path| Ok(json!({ "candidates": one(p)? }));
                    crate::cli_batch::run_many(&recs, out.as_deref(), &bar, &each)
                }
            }
        }
        Command::Extract {
            models,
            recordings,
            out,
            top,
            ranking,
            mode,
            all,
            task,
            pool,
            json,
            ..
        } => {
            let how = match (all, task) {
                (true, _) => How::All,
                (false, Some(t)) => How::Task(t),
                (false, None) => How::Best(mode),
            };
            let opts = ExtractOptions {
                k: top,
                ranking,
                ..Default::default()
            };
            check_top(opts.k)?;
            let models = extract_models(&models, &how)?;
            let pool_cfg = pool.config()?;
            match single(&recordings, &out) {
                Some(r) => {
                    let bar = progress(0, "extract");
                    let mut cfg = pool_cfg.clone();
                    let b = bar.clone();
                    cfg.progress = crate::progress::Progress::new(move |done, total| {
                        b.set_length(total);
                        b.set_position(done);
                    });
                    let actions = extract_actions(&*backend, &models, r, &opts, &cfg, &how);
                    bar.finish_and_clear();
                    print_actions(&actions?, json);
                    Ok(())
                }
                None => {
                    let recs = crate::cli_batch::expand(&recordings)?;
                    let bar = progress(recs.len() as u64, "extract");
                    let each = |p: &Path| {
                        let a = extract_actions(&*backend, &models, p, &opts, &pool_cfg, &how)?;
                        Ok(json!({ "actions": a }))
                    };
                    crate::cli_batch::run_many(&recs, out.as_deref(), &bar, &each)
                }
            }
        }
        Command::Evaluate {
            dataset,
            seed,
            top,
            ranking,
            mode,
            params,
            json,
            ..
        } => {
            check_top(top)?;
            let cfg = EvalConfig {
                seed,
                train: params.config()?,
                k: top,
                ranking,
                mode,
                pool: params.pool.config()?,
            };
            cmd_evaluate(&*backend, &dataset, &cfg, json)
        }
        Command::Bench {
            backend,
            extraction: true,
            samples,
            json,
            ..
        } => cmd_bench_extraction(backend, samples, json),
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
        } => crate::cli_analysis::cmd_recognize(
            &dataset,
            &tasks,
            &crate::cli_analysis::RecognizeArgs {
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
        } => crate::cli_analysis::cmd_tune(&dataset, &out, &tasks, seed, folds, phmm_states, json),
        Command::Compare { models, json } => crate::cli_analysis::cmd_compare(&models, json),
        Command::Report {
            dataset,
            out,
            seed,
            phmm_states,
            force,
        } => crate::cli_analysis::cmd_report(&dataset, &out, seed, phmm_states, force),
        Command::Import {
            format: ImportFormat::KitBimacs,
            src,
            out,
            hand,
            fps,
            force,
            json,
        } => {
            let opts = crate::kit::ImportOptions {
                hands: hand,
                fps,
                rule: crate::kit::DEFAULT_TOUCH,
            };
            crate::kit::cmd_import(&src, &out, &opts, force, json)
        }
    }
}

/// Parse a `--recordings` list: `<task>/<recording>` per line (a `.csv` suffix is optional);
/// blank lines and `#` comments are skipped. Returns (task, recording) pairs.
fn read_recording_list(path: &Path) -> Result<Vec<(String, String, u64)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let name = line.strip_suffix(".csv").unwrap_or(line);
        match name.split_once('/') {
            Some((t, r)) if !t.is_empty() && !r.is_empty() && !r.contains('/') => {
                out.push((t.to_string(), r.to_string(), i as u64 + 1))
            }
            _ => {
                return Err(Error::at(
                    path,
                    Some(i as u64 + 1),
                    None,
                    format!("expected <task>/<recording>, found {line:?}"),
                ))
            }
        }
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn cmd_train(
    backend: &dyn Backend,
    root: &Path,
    out: &Path,
    only_task: Option<&str>,
    list: Option<&Path>,
    params: &TrainArgs,
    phase: crate::recognize::PhaseMode,
    json: bool,
) -> Result<()> {
    let cfg = params.config()?;
    let tasks = dataset::load(root, only_task, &mut warn)?;
    let selection = list.map(read_recording_list).transpose()?;
    if let (Some(sel), Some(list)) = (&selection, list) {
        for (t, r, line) in sel {
            let known = tasks
                .iter()
                .any(|task| &task.name == t && task.recordings.iter().any(|x| &x.name == r));
            if !known && only_task.is_none_or(|o| o == t) {
                return Err(Error::at(
                    list,
                    Some(*line),
                    None,
                    format!("recording {t}/{r} is not in {}", root.display()),
                ));
            }
        }
    }
    let bar = progress(tasks.len() as u64, "train");
    let mut models: Vec<ActionModel> = Vec::new();
    let mut calibrations = Vec::new();
    for task in &tasks {
        bar.set_message(task.name.clone());
        let idx: Vec<usize> = (0..task.recordings.len())
            .filter(|&i| {
                selection.as_ref().is_none_or(|sel| {
                    sel.iter()
                        .any(|(t, r, _)| t == &task.name && r == &task.recordings[i].name)
                })
            })
            .collect();
        if idx.is_empty() {
            bar.inc(1);
            continue;
        }
        let mut warnings = Vec::new();
        let (ms, reports) = crate::calibrate::train_calibrated(
            backend,
            task,
            &idx,
            &cfg,
            &params.pool.config()?,
            DEFAULT_SEED,
            &mut |w| warnings.push(w),
        )?;
        let ms = crate::cli_analysis::apply_phase(task, &idx, ms, phase, &cfg)?;
        warnings.into_iter().for_each(|w| bar.suspend(|| warn(w)));
        models.extend(ms);
        calibrations.extend(reports);
        bar.inc(1);
    }
    bar.finish_and_clear();
    if models.is_empty() {
        return Err(Error::usage("no recordings selected for training"));
    }
    // Everything trained: only now write, each file atomically.
    for m in &models {
        crate::fsutil::write_atomic(&out.join(m.rel_path()), m.to_json().as_bytes())?;
    }
    if json {
        print_json(
            &json!({"models": models.iter().zip(&calibrations).map(|(m, c)| json!({
            "task": m.task, "action": m.action,
            "path": out.join(m.rel_path()).display().to_string(),
            "psm_states": m.psm.states(), "phmm_states": m.phmm.states(),
            "length": {"min": m.min_len, "max": m.max_len},
            "calibration": c,
        })).collect::<Vec<_>>()}),
        );
    } else {
        println!(
            "{:<16} {:<10} {:>5} {:>5} {:>12}  path",
            "task", "action", "Ns", "Ms", "length"
        );
        for m in &models {
            println!(
                "{:<16} {:<10} {:>5} {:>5} {:>12}  {}",
                m.task,
                m.action,
                m.psm.states(),
                m.phmm.states(),
                format!("{}..{}", m.min_len, m.max_len),
                out.join(m.rel_path()).display()
            );
        }
    }
    Ok(())
}

fn cmd_score(
    model: &Path,
    recording: &Path,
    from: Option<usize>,
    to: Option<usize>,
    json: bool,
) -> Result<()> {
    let m = ActionModel::load(model)?;
    let rec = load_recording(recording)?;
    let a = from.unwrap_or(0);
    let b = to.unwrap_or(rec.len() - 1);
    if b >= rec.len() || a >= b {
        return Err(Error::usage(format!(
            "need 0 <= --from < --to < {} (the recording's samples), found --from {a} --to {b}",
            rec.len()
        )));
    }
    let psm = m.psm.score(&rec.event[a..=b]);
    let xs = &rec.xyz[a..=b];
    let theta = theta_of(xs);
    let phmm = m.phmm.forward(xs, theta);
    if json {
        print_json(
            &json!({"psm_log_likelihood": psm, "phmm_log_likelihood": phmm, "theta": theta}),
        );
    } else {
        println!("window            [{a}, {b}] ({} samples)", b - a + 1);
        println!("psm log-lik       {psm:.6}");
        println!("phmm log-lik      {phmm:.6}");
        println!(
            "theta             {:.5} {:.5} {:.5}",
            theta[0], theta[1], theta[2]
        );
    }
    Ok(())
}

/// The one recording of a plain call (today's output), or None for a batch.
fn single<'a>(recordings: &'a [PathBuf], out: &Option<PathBuf>) -> Option<&'a Path> {
    match recordings {
        [one] if out.is_none() && !one.is_dir() => Some(one),
        _ => None,
    }
}

fn search_candidates(
    backend: &dyn Backend,
    m: &ActionModel,
    recording: &Path,
    k: usize,
    min_len: Option<usize>,
    max_len: Option<usize>,
) -> Result<Vec<crate::search::Candidate>> {
    let rec = load_recording(recording)?;
    let spec = SearchSpec {
        psm: &m.psm,
        min_len: min_len.unwrap_or(m.min_len),
        max_len: max_len.unwrap_or(m.max_len),
        k,
    };
    Ok(backend
        .psm_search(&rec.event, &[spec])
        .map_err(|e| Error::usage(format!("{}: {e}", recording.display())))?
        .remove(0))
}

fn print_search(cands: &[crate::search::Candidate], json: bool) -> Result<()> {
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

/// Extraction modes of `extract` (`--all` and `--task` are separate).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExtractMode {
    Paper,
    Diverse,
    Combined,
}

/// What `extract` reports.
enum How {
    Best(ExtractMode),
    All,
    Task(String),
}

fn feature_row(
    m: &ActionModel,
    f: &crate::pool::Features,
    score: Option<f64>,
) -> serde_json::Value {
    let mut v = json!({"task": m.task, "action": m.action, "start": f.start, "end": f.end,
        "psm_score": f.psm, "phmm_score": f.phmm_raw, "phmm_mean": f.phmm_mean});
    if let Some(s) = score {
        v["score"] = json!(s);
        v["log_duration_prior"] = json!(f.log_prior);
    }
    v
}

/// The models of an `extract` call (for `--task`, that task's, in trained order).
fn extract_models(models: &Path, how: &How) -> Result<Vec<ActionModel>> {
    let mut models = model::load_all(models)?;
    if let How::Task(t) = how {
        models.retain(|m| &m.task == t);
        if models.is_empty() {
            return Err(Error::usage(format!("no models of task {t:?} were found")));
        }
        models.sort_by_key(|m| m.calibration.as_ref().map_or(0, |c| c.order));
    }
    Ok(models)
}

/// One recording's `extract` result: its detections as JSON rows.
fn extract_actions(
    backend: &dyn Backend,
    models: &[ActionModel],
    recording: &Path,
    opts: &ExtractOptions,
    pool_cfg: &crate::pool::PoolConfig,
    how: &How,
) -> Result<Vec<serde_json::Value>> {
    use crate::extract::modes;
    let rec = load_recording(recording)?;
    // Every mode needs every model's shortest window to fit (as the paper's search requires).
    if let Some(m) = models.iter().find(|m| m.min_len > rec.len()) {
        return Err(Error::usage(format!(
            "{}: the observation has {} samples, fewer than the min length {} of {}/{}",
            recording.display(),
            rec.len(),
            m.min_len,
            m.task,
            m.action
        )));
    }
    let refs: Vec<&ActionModel> = models.iter().collect();
    let in_rec = |e: Error| Error::usage(format!("{}: {e}", recording.display()));
    let pool_cfg = pool_cfg.clone();
    let actions: Vec<serde_json::Value> = match how {
        How::Best(ExtractMode::Paper) => {
            let results = extract::extract(backend, &rec, &refs, opts).map_err(in_rec)?;
            models
                .iter()
                .zip(&results)
                .filter_map(|(m, r)| {
                    r.winner().map(|w| {
                        json!({"task": m.task, "action": m.action, "start": w.start, "end": w.end,
                               "psm_score": w.psm_score, "phmm_score": w.phmm_score,
                               "phmm_mean": w.phmm_mean})
                    })
                })
                .collect()
        }
        How::Best(ExtractMode::Diverse) => {
            let best = modes::diverse(backend, &rec, &refs, &pool_cfg).map_err(in_rec)?;
            models
                .iter()
                .zip(&best)
                .filter_map(|(m, f)| f.as_ref().map(|f| feature_row(m, f, None)))
                .collect()
        }
        How::Best(ExtractMode::Combined) => {
            let pools = modes::pools(backend, &rec, &refs, &pool_cfg).map_err(in_rec)?;
            models
                .iter()
                .zip(modes::best(&pools, &refs))
                .filter_map(|(m, d)| d.map(|d| feature_row(m, &d.features, Some(d.score))))
                .collect()
        }
        How::All => {
            let pools = modes::pools(backend, &rec, &refs, &pool_cfg).map_err(in_rec)?;
            models
                .iter()
                .zip(modes::all(&pools, &refs))
                .flat_map(|(m, ds)| {
                    ds.into_iter()
                        .map(|d| feature_row(m, &d.features, Some(d.score)))
                        .collect::<Vec<_>>()
                })
                .collect()
        }
        How::Task(_) => {
            let whole = 0..refs.len();
            let tasks = std::slice::from_ref(&whole);
            let mut scan = modes::scan(backend, &rec, &refs, tasks, &pool_cfg).map_err(in_rec)?;
            std::mem::take(&mut scan.chains[0])
                .into_iter()
                .map(|(i, d)| feature_row(&models[i], &d.features, Some(d.score)))
                .collect()
        }
    };
    Ok(actions)
}

fn print_actions(actions: &[serde_json::Value], json: bool) {
    if json {
        print_json(&json!({ "actions": actions }));
    } else {
        println!(
            "{:<16} {:<10} {:>8} {:>8} {:>10} {:>14} {:>10} {:>10}",
            "task", "action", "start", "end", "psm", "phmm", "phmm/n", "score"
        );
        for a in actions {
            let score = a["score"]
                .as_f64()
                .map_or("-".to_string(), |v| format!("{v:.4}"));
            println!(
                "{:<16} {:<10} {:>8} {:>8} {:>10.4} {:>14.3} {:>10.4} {:>10}",
                a["task"].as_str().unwrap_or(""),
                a["action"].as_str().unwrap_or(""),
                a["start"].as_u64().unwrap_or(0),
                a["end"].as_u64().unwrap_or(0),
                a["psm_score"].as_f64().unwrap_or(f64::NAN),
                a["phmm_score"].as_f64().unwrap_or(f64::NAN),
                a["phmm_mean"].as_f64().unwrap_or(f64::NAN),
                score,
            );
        }
    }
}

fn cmd_evaluate(backend: &dyn Backend, root: &Path, cfg: &EvalConfig, json: bool) -> Result<()> {
    let tasks = dataset::load(root, None, &mut warn)?;
    let bar = progress(tasks.len() as u64, "evaluate");
    let mut first = true;
    let report = evaluate::evaluate(
        backend,
        &tasks,
        cfg,
        &mut |w| bar.suspend(|| warn(w)),
        &mut |name| {
            if !first {
                bar.inc(1);
            }
            first = false;
            bar.set_message(name.to_string());
        },
    )?;
    bar.finish_and_clear();
    if json {
        print_json(&serde_json::to_value(&report).unwrap_or_default());
        return Ok(());
    }
    print_report(&report);
    Ok(())
}

fn print_report(r: &evaluate::Report) {
    println!(
        "Extraction on {} tasks, seed {}, K = {} (mode {:?}; headline: {})",
        r.tasks.len(),
        r.seed,
        r.k,
        r.mode,
        r.headline
    );
    println!("Eq. (18) accuracy / mean IoU of the extracted segments, per method and task:");
    println!();
    let mut head = format!("{:<14}", "method");
    for t in &r.tasks {
        head.push_str(&format!(" {:>14}", t.task));
    }
    head.push_str(&format!(" {:>14}", "mean"));
    println!("{head}");
    let mut paper = format!("{:<14}", "paper (Eq.18)");
    for t in &r.tasks {
        let p = t
            .paper_accuracy
            .map_or("-".to_string(), |p| format!("{p:.2}"));
        paper.push_str(&format!(" {p:>14}"));
    }
    let known: Vec<f64> = r.tasks.iter().filter_map(|t| t.paper_accuracy).collect();
    let pm = if known.is_empty() {
        "-".to_string()
    } else {
        format!("{:.2}", known.iter().sum::<f64>() / known.len() as f64)
    };
    paper.push_str(&format!(" {pm:>14}"));
    println!("{paper}");
    for (i, (name, overall)) in r.methods.iter().enumerate() {
        let mut line = format!("{name:<14}");
        for t in &r.tasks {
            let m = &t.methods[i].1;
            line.push_str(&format!(" {:>8.3}/{:.3}", m.accuracy, m.mean_iou));
        }
        line.push_str(&format!(
            " {:>8.3}/{:.3}",
            overall.accuracy, overall.mean_iou
        ));
        println!("{line}");
    }
    println!();
    println!("Detections over all test recordings (hit: IoU >= 0.5 with a true occurrence):");
    println!(
        "{:<14} {:>6} {:>7} {:>7} {:>10} {:>7}",
        "method", "hits", "false", "misses", "precision", "recall"
    );
    for (name, m) in &r.methods {
        let p = m.precision.map_or("-".to_string(), |p| format!("{p:.3}"));
        println!(
            "{:<14} {:>6} {:>7} {:>7} {:>10} {:>7.3}",
            name, m.hits, m.false_alarms, m.misses, p, m.recall
        );
    }
    println!();
    for (name, what) in evaluate::METHODS {
        if r.methods.iter().any(|(n, _)| n == name) {
            println!("{name:<14} {what}");
        }
    }
}

fn cmd_bench_extraction(kind: BackendKind, samples: usize, json: bool) -> Result<()> {
    use crate::bench_extraction as be;
    if samples < 1_000 {
        return Err(Error::usage("--samples must be at least 1000"));
    }
    let (tasks, rec) = be::workload(samples);
    let models = be::models(&tasks, &TrainConfig::default())?;
    let cfg = crate::pool::PoolConfig::default();
    let mut rows = vec![be::run(&Cpu, &rec, &models, &cfg)?];
    if kind != BackendKind::Cpu {
        let other = backend::select(kind)?;
        if other.name() != Cpu.name() {
            rows.push(be::run(&*other, &rec, &models, &cfg)?);
        }
    }
    if json {
        print_json(&json!({ "extraction": rows }));
    } else {
        print!("{}", be::table(&rows));
    }
    Ok(())
}

fn cmd_bench(kind: BackendKind, size: crate::bench::BenchSize, json: bool) -> Result<()> {
    let gpu = crate::bench::gpu_for(kind)?;
    let mut targets = vec![crate::bench::Target::Cpu];
    if let Some(g) = &gpu {
        targets.push(crate::bench::Target::Gpu(g));
    }
    let opts = crate::bench::BenchOptions {
        size,
        ..Default::default()
    };
    let report = crate::bench::bench(&targets, &opts)?;
    if json {
        print_json(&serde_json::to_value(&report).unwrap_or_default());
    } else {
        print!("{}", report.table());
    }
    Ok(())
}
