//! Evaluation of extraction (Section 3.1).
//!
//! Per task, a seeded random split puts about 3/4 of the recordings in training
//! (`round(0.75 n)`, at least 1 on each side), the rest in testing. For every test recording
//! and every action of its task the extracted segment is labelled as the action and everything
//! else as not the action; Eq. (18) averages the per-sample accuracy over actions, then over
//! recordings. Because Eq. (18) counts true negatives it flatters (labelling nothing scores
//! high when actions are short), so we also report the IoU of extracted vs true samples.

pub mod mixed;
pub mod truth;

use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::data::recording::{Recording, Run};
use crate::error::{Error, Result};
use crate::extract::calibrate::{train_calibrated_cv, CvPools};
use crate::extract::combine::match_detections;
use crate::extract::pool::PoolConfig;
use crate::extract::{Extractor, Method, Ranking};
use crate::metrics::score_detections;
use crate::model::ActionModel;
use crate::params::Checked;
use crate::progress::Progress;
use crate::rng::{fnv1a, Rng};
use crate::train::{train_task, TrainConfig};
use serde::Serialize;

pub mod cross;

/// The paper's Eq. (18) figures (Section 3.1), by our task names.
pub const PAPER_ACCURACY: [(&str, f64); 5] = [
    ("milk_pouring", 0.90),
    ("cereal_pouring", 0.92),
    ("box_opening", 0.89),
    ("bottle_opening", 0.89),
    ("peg_in_hole", 0.89),
];

/// The paper's Eq. (18) figure for `task` ([`PAPER_ACCURACY`]), None for a task it did not
/// report.
pub fn paper_accuracy(task: &str) -> Option<f64> {
    PAPER_ACCURACY.iter().find(|(t, _)| *t == task).map(|p| p.1)
}

/// Seeded split of `n` recordings into (train, test) index lists, both sorted.
pub fn split(n: usize, seed: u64, task: &str) -> Result<(Vec<usize>, Vec<usize>)> {
    if n < 2 {
        return Err(Error::usage(format!(
            "task {task:?} has {n} recording(s); a train/test split needs at least 2"
        )));
    }
    let mut idx: Vec<usize> = (0..n).collect();
    Rng::derive(seed, fnv1a(task)).shuffle(&mut idx);
    let n_train = ((0.75 * n as f64).round() as usize).clamp(1, n - 1);
    let mut train = idx[..n_train].to_vec();
    let mut test = idx[n_train..].to_vec();
    train.sort_unstable();
    test.sort_unstable();
    Ok((train, test))
}

/// Which methods an evaluation runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Scope {
    /// The paper's protocol exactly (K best PSM windows, PHMM rescoring), with its baselines.
    Paper,
    /// Every method: the paper's and the extraction that works (pools, combined score,
    /// multiple occurrences, task decoding).
    Full,
}

impl std::str::FromStr for Scope {
    type Err = crate::error::Error;

    /// The names the CLI's `evaluate --mode` and Python's `mode=` take.
    fn from_str(s: &str) -> crate::error::Result<Self> {
        match s {
            "paper" => Ok(Scope::Paper),
            "full" => Ok(Scope::Full),
            o => Err(crate::error::Error::usage(format!(
                "unknown mode {o:?} (paper, full)"
            ))),
        }
    }
}

/// Methods in report order, with a one-line description.
pub const METHODS: [(&str, &str); 8] = [
    (
        "paper_raw",
        "the paper's protocol: K best PSM windows, best raw PHMM log-likelihood",
    ),
    (
        "paper_mean",
        "the same K windows, best mean PHMM log-likelihood per sample",
    ),
    ("psm_only", "the best PSM window"),
    (
        "diverse",
        "NMS-diverse PSM pool, best raw PHMM log-likelihood",
    ),
    (
        "combined",
        "PSM + PHMM-grid pool, refined, best calibrated combined score",
    ),
    (
        "all",
        "every non-overlapping occurrence above the calibrated threshold",
    ),
    (
        "decode",
        "task decoding: best ordered segmentation of the whole observation",
    ),
    ("label_nothing", "the trivial baseline"),
];

/// The methods an evaluation of `task` runs, in `METHODS` order (`label_nothing`, the last
/// row, needs no extraction).
pub fn methods(mode: Scope, k: usize, task: &str) -> Vec<Method> {
    let mut v = vec![
        Method::Paper {
            ranking: Ranking::Raw,
            k,
        },
        Method::Paper {
            ranking: Ranking::Mean,
            k,
        },
        Method::PsmOnly,
    ];
    if mode == Scope::Full {
        v.extend([
            Method::Diverse,
            Method::Combined,
            Method::All,
            Method::Decode {
                task: task.to_string(),
            },
        ]);
    }
    v
}

/// The headline method of each mode (`accuracy`/`mean_iou` at the top of the report).
pub fn headline(mode: Scope, ranking: Ranking) -> &'static str {
    match (mode, ranking) {
        (Scope::Paper, Ranking::Raw) => "paper_raw",
        (Scope::Paper, Ranking::Mean) => "paper_mean",
        (Scope::Full, _) => HEADLINE_FULL,
    }
}

/// The best method on the shipped data (see README), reported first in full mode.
pub const HEADLINE_FULL: &str = "decode";

/// Eq. (18) accuracy, mean IoU and detection counts (hit: IoU >= 0.5, one-to-one).
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Metrics {
    /// Eq. (18): per-sample accuracy averaged over the actions of a recording, then over
    /// recordings (true negatives count, so it flatters short actions).
    pub accuracy: f64,
    /// IoU of extracted and true samples, averaged over (recording, action) pairs: the figure
    /// that labelling nothing cannot win.
    pub mean_iou: f64,
    /// hits / (hits + false alarms); None when nothing was detected.
    pub precision: Option<f64>,
    /// hits / (hits + misses).
    pub recall: f64,
    /// True occurrences matched by a detection (IoU >= 0.5, one to one).
    pub hits: usize,
    /// Detections matched to no true occurrence.
    pub false_alarms: usize,
    /// True occurrences matched by no detection.
    pub misses: usize,
}

/// One task's evaluation: its split and every method's figures on its test recordings.
#[derive(Clone, Debug, Serialize)]
pub struct TaskReport {
    /// Task name (the dataset directory; a subject in `cross::leave_subject_out`).
    pub task: String,
    /// Recordings the models were trained (and calibrated) on.
    pub train_recordings: usize,
    /// Recordings the figures are measured on.
    pub test_recordings: usize,
    /// Eq. (18) accuracy of the headline method.
    pub accuracy: f64,
    /// Mean IoU of the headline method.
    pub mean_iou: f64,
    /// The paper's figure for this task, to set beside `accuracy` (None: not in the paper).
    pub paper_accuracy: Option<f64>,
    /// Every method run, in `METHODS` order.
    pub methods: Vec<(String, Metrics)>,
}

/// An evaluation of several tasks: the options it ran with, each task's report and the means.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Seed of the splits and of training, so the report can be reproduced.
    pub seed: u64,
    /// Which methods ran.
    pub mode: Scope,
    /// The method whose figures `mean_accuracy` and `mean_iou` give ([`headline`]).
    pub headline: String,
    /// Which PHMM score picks the paper's window: decides the headline in paper mode.
    pub ranking: Ranking,
    /// K of the paper's protocol: PSM windows rescored by the PHMM per model.
    pub k: usize,
    /// Per task, in the order evaluated.
    pub tasks: Vec<TaskReport>,
    /// Mean over tasks of the headline method's Eq. (18) accuracy.
    pub mean_accuracy: f64,
    /// Mean over tasks of the headline method's IoU.
    pub mean_iou: f64,
    /// Means over tasks (accuracy, IoU) and sums (counts), per method.
    pub methods: Vec<(String, Metrics)>,
}

/// What an evaluation runs: the split's seed, training, the methods and their options. The
/// ranges are checked before any training starts.
#[derive(Clone)]
pub struct EvalConfig {
    /// Seed of the train/test split (per task, with its name) and of training.
    pub seed: u64,
    /// How the models are trained on the training recordings.
    pub train: TrainConfig,
    /// K of the paper's protocol: PSM windows per model rescored by the PHMM.
    pub k: usize,
    /// Which PHMM score the headline of paper mode uses.
    pub ranking: Ranking,
    /// Which methods run (paper mode trains without calibration).
    pub mode: Scope,
    /// Candidate pools of the calibrated methods (full mode) and of extraction.
    pub pool: Checked<PoolConfig>,
    /// Adapt to each test recording and mixed observation (`Extractor::with_adapt`).
    pub adapt: Option<crate::extract::AdaptOptions>,
}

/// Per method: (Eq. 18 term, IoU, hits, false alarms, misses) of one (recording, action).
type Row = (f64, f64, usize, usize, usize);

fn row(truth_mask: &[bool], truth: &[Run], det: &[(usize, usize)]) -> Row {
    let (acc, iou) = score_detections(truth_mask, det);
    let (h, fa, mi) = match_detections(det, truth);
    (acc, iou, h, fa, mi)
}

/// `[method][model]` -> detected intervals.
type Detections = Vec<Vec<Vec<(usize, usize)>>>;

/// Detections of every method (and an empty `label_nothing` row last) per model of the
/// extractor, on one test recording.
fn detect(ex: &Extractor, rec: &Recording, methods: &[Method]) -> Result<Detections> {
    let n = ex.models().len();
    let mut out: Detections = ex
        .run_many(rec, methods)?
        .into_iter()
        .map(|found| {
            let mut per = vec![Vec::new(); n];
            for d in found {
                per[d.model].push((d.start, d.end));
            }
            per
        })
        .collect();
    out.push(vec![Vec::new(); n]);
    Ok(out)
}

/// Train (and calibrate, in full mode) on the split's training recordings and evaluate every
/// method on its test recordings. `steps` hears the task's recordings: the calibration's
/// held-out recordings (full mode), then the test recordings, reported after each.
pub fn evaluate_task(
    backend: &dyn Backend,
    task: &Task,
    cfg: &EvalConfig,
    steps: &Progress,
    warn: &mut dyn FnMut(String),
) -> Result<TaskReport> {
    evaluate_task_trained(backend, task, cfg, steps, warn).map(|t| t.report)
}

/// A task's evaluation with what it trained: the split, the final models (in task order) and
/// the calibration's held-out pools (the open-world benchmark reuses them).
pub struct Trained {
    /// The task's figures.
    pub report: TaskReport,
    /// Indices of the training recordings in the task, sorted.
    pub train: Vec<usize>,
    /// Indices of the test recordings in the task, sorted.
    pub test: Vec<usize>,
    /// The final models, in task order (calibration's `order`).
    pub models: Vec<ActionModel>,
    /// The calibration's held-out pools (empty in paper mode).
    pub cv: CvPools,
}

/// `evaluate_task`, keeping the models.
pub fn evaluate_task_trained(
    backend: &dyn Backend,
    task: &Task,
    cfg: &EvalConfig,
    steps: &Progress,
    warn: &mut dyn FnMut(String),
) -> Result<Trained> {
    let (train, test) = split(task.recordings.len(), cfg.seed, &task.name)?;
    let (report, models, cv) =
        evaluate_on_trained(backend, task, &train, task, &test, cfg, steps, warn)?;
    Ok(Trained {
        report,
        train,
        test,
        models,
        cv,
    })
}

/// Train on `train` of `trained_on` and evaluate every method on `test` of `task` (the same
/// task of another dataset for cross-dataset evaluation, see [`cross`]).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_on(
    backend: &dyn Backend,
    trained_on: &Task,
    train: &[usize],
    task: &Task,
    test: &[usize],
    cfg: &EvalConfig,
    steps: &Progress,
    warn: &mut dyn FnMut(String),
) -> Result<TaskReport> {
    evaluate_on_trained(backend, trained_on, train, task, test, cfg, steps, warn).map(|r| r.0)
}

/// `evaluate_on`, keeping the models (in task order) and the calibration's held-out pools.
#[allow(clippy::too_many_arguments)]
pub(crate) fn evaluate_on_trained(
    backend: &dyn Backend,
    trained_on: &Task,
    train: &[usize],
    task: &Task,
    test: &[usize],
    cfg: &EvalConfig,
    steps: &Progress,
    warn: &mut dyn FnMut(String),
) -> Result<(TaskReport, Vec<ActionModel>, CvPools)> {
    // The ranges every surface shares, refused before any training starts.
    crate::backend::search::check_top_k(cfg.k)?;
    crate::params::ParamGuard::check_ref(&cfg.train)?;
    let cv_n = match cfg.mode {
        Scope::Full if train.len() >= 2 => train.len() as u64,
        _ => 0,
    };
    let total = cv_n + test.len() as u64;
    steps.report(0, total);
    let (mut models, cv) = match cfg.mode {
        Scope::Paper => {
            let (m, w) = train_task(trained_on, train, &cfg.train)?;
            w.into_iter().for_each(&mut *warn);
            (m, CvPools::default())
        }
        Scope::Full => {
            let (m, _, cv) = train_calibrated_cv(
                backend,
                trained_on,
                train,
                &cfg.train,
                &cfg.pool,
                cfg.seed,
                warn,
                &steps.part(0, total),
            )?;
            (m, cv)
        }
    };
    // Task order (the open-world benchmark groups models by task in this order).
    models.sort_by_key(|m| m.calibration.as_ref().map_or(0, |c| c.order));
    // Never silent about test data unlike the training data (units, frame, sensor).
    let refs: Vec<&crate::model::ActionModel> = models.iter().collect();
    let test_recs: Vec<&Recording> = test.iter().map(|&r| &task.recordings[r].rec).collect();
    let train_recs: Vec<&Recording> = train
        .iter()
        .map(|&r| &trained_on.recordings[r].rec)
        .collect();
    let range = crate::extract::sanity::ThetaRange::of(&train_recs);
    let what = format!("task {} (test recordings)", task.name);
    crate::extract::sanity::summary(&what, &test_recs, &refs, range.as_ref())
        .into_iter()
        .for_each(&mut *warn);
    let ex = Extractor::checked(&models, backend, cfg.pool.clone())?.with_adapt(cfg.adapt);
    let run = methods(cfg.mode, cfg.k, &task.name);
    let mut names: Vec<&str> = run.iter().map(Method::name).collect();
    names.push("label_nothing");
    // rows[method] = per (recording, action) rows; per_rec[method] = per-recording Eq. (18).
    let mut rows: Vec<Vec<Row>> = vec![Vec::new(); names.len()];
    let mut per_rec: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for (done, &r) in test.iter().enumerate() {
        let rec = &task.recordings[r].rec;
        let det = detect(&ex, rec, &run)
            .map_err(|e| e.context(task.recordings[r].path.display().to_string()))?;
        steps.report(cv_n + done as u64 + 1, total);
        for (meth, det) in det.iter().enumerate() {
            let mut acc = 0.0;
            for (m, model) in ex.models().iter().enumerate() {
                let truth = rec.runs_of(&model.action);
                let x = row(&rec.mask_of(&model.action), &truth, &det[m]);
                acc += x.0 / ex.models().len() as f64;
                rows[meth].push(x);
            }
            per_rec[meth].push(acc);
        }
    }
    let methods: Vec<(String, Metrics)> = names
        .iter()
        .enumerate()
        .map(|(m, name)| (name.to_string(), metrics(&per_rec[m], &rows[m])))
        .collect();
    let head = methods
        .iter()
        .find(|(n, _)| n == headline(cfg.mode, cfg.ranking))
        .map(|x| x.1)
        .unwrap_or_default();
    let report = TaskReport {
        task: task.name.clone(),
        train_recordings: train.len(),
        test_recordings: test.len(),
        accuracy: head.accuracy,
        mean_iou: head.mean_iou,
        paper_accuracy: paper_accuracy(&task.name),
        methods,
    };
    Ok((report, models, cv))
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n.max(1) as f64
}

fn with_counts(accuracy: f64, mean_iou: f64, hits: usize, fa: usize, misses: usize) -> Metrics {
    Metrics {
        accuracy,
        mean_iou,
        precision: (hits + fa > 0).then(|| hits as f64 / (hits + fa) as f64),
        recall: hits as f64 / (hits + misses).max(1) as f64,
        hits,
        false_alarms: fa,
        misses,
    }
}

fn metrics(per_rec: &[f64], rows: &[Row]) -> Metrics {
    with_counts(
        mean(per_rec.iter().copied()),
        mean(rows.iter().map(|r| r.1)),
        rows.iter().map(|r| r.2).sum(),
        rows.iter().map(|r| r.3).sum(),
        rows.iter().map(|r| r.4).sum(),
    )
}

/// Evaluate every task of `tasks` ([`evaluate_task`]) and the means over tasks; `steps`
/// hears the recordings of all tasks (each task's as [`evaluate_task`] reports them, summed
/// over the tasks), `progress` gets the tasks' names before they start.
pub fn evaluate(
    backend: &dyn Backend,
    tasks: &[Task],
    cfg: &EvalConfig,
    steps: &Progress,
    warn: &mut dyn FnMut(String),
    progress: &mut dyn FnMut(&str),
) -> Result<Report> {
    // A task whose split fails counts nothing: its error comes in task order.
    let total = tasks
        .iter()
        .filter_map(|t| split(t.recordings.len(), cfg.seed, &t.name).ok())
        .map(|(train, test)| task_steps(train.len(), test.len(), cfg.mode))
        .sum();
    let reports = evaluate_tasks(backend, tasks, cfg, steps, total, warn, progress)?
        .into_iter()
        .map(|t| t.report)
        .collect();
    Ok(summarise(reports, cfg))
}

/// [`evaluate_task_trained`] of every task at once (`progress::concurrently`): the results,
/// warnings and the first error in task order, `steps` hearing the sum of the tasks' steps
/// of `total`, `progress` the tasks' names.
fn evaluate_tasks(
    backend: &dyn Backend,
    tasks: &[Task],
    cfg: &EvalConfig,
    steps: &Progress,
    total: u64,
    warn: &mut dyn FnMut(String),
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Trained>> {
    let names: Vec<&str> = tasks.iter().map(|t| t.name.as_str()).collect();
    progress(&names.join(", "));
    crate::progress::concurrently(tasks.len(), steps, total, warn, |k, warn, hook| {
        evaluate_task_trained(backend, &tasks[k], cfg, hook, warn)
    })
}

/// The per-recording report of every task, and (full mode) the open-world benchmark: the
/// models calibrated with negatives (`extract::open_calibrate`), then `mixed::run` for each
/// of `repeats`. `steps` hears one total throughout ([`open_steps`]).
pub fn evaluate_open(
    backend: &dyn Backend,
    tasks: &[Task],
    cfg: &EvalConfig,
    steps: &Progress,
    repeats: &[usize],
    warn: &mut dyn FnMut(String),
    progress: &mut dyn FnMut(&str),
) -> Result<(Report, Vec<mixed::MixedReport>)> {
    // One count for all the work (`open_steps`): each task's part, then the open world's.
    let total = open_steps(tasks, cfg, repeats)?;
    let trained = evaluate_tasks(backend, tasks, cfg, steps, total, warn, progress)?;
    let base = trained
        .iter()
        .map(|t| task_steps(t.train.len(), t.test.len(), cfg.mode))
        .sum();
    let steps = &steps.part(base, total);
    let reports = trained.iter().map(|t| t.report.clone()).collect();
    let report = summarise(reports, cfg);
    let training: Vec<crate::extract::open_calibrate::TaskTraining> = tasks
        .iter()
        .zip(&trained)
        .map(|(task, t)| crate::extract::open_calibrate::TaskTraining {
            task,
            train: &t.train,
            models: &t.models,
            cv: &t.cv,
        })
        .collect();
    let tests: Vec<Vec<usize>> = trained.iter().map(|t| t.test.clone()).collect();
    let mixed = open_world(
        backend, &training, tasks, &tests, cfg, steps, repeats, progress,
    )?;
    Ok((report, mixed))
}

/// Steps one task's evaluation reports: each training recording held out by the calibration
/// (full mode, two or more), then each test recording.
fn task_steps(train: usize, test: usize, mode: Scope) -> u64 {
    let cv = if mode == Scope::Full && train >= 2 {
        train
    } else {
        0
    };
    (cv + test) as u64
}

/// Steps [`evaluate_open`] reports to its `steps`: every task's (`task_steps`), then in
/// full mode the open-world calibration's (`open_calibrate::steps`) and one per mixed
/// observation. Known before any work, so the caller's bar has one total throughout.
pub fn open_steps(tasks: &[Task], cfg: &EvalConfig, repeats: &[usize]) -> Result<u64> {
    let mut total = 0;
    let mut sizes = Vec::new();
    for t in tasks {
        let (train, test) = split(t.recordings.len(), cfg.seed, &t.name)?;
        total += task_steps(train.len(), test.len(), cfg.mode);
        sizes.push(train.len());
    }
    if cfg.mode == Scope::Full && !repeats.is_empty() {
        total += crate::extract::open_calibrate::steps(&sizes) + repeats.len() as u64;
    }
    Ok(total)
}

/// The open-world benchmark (full mode): calibrate every task's models with negatives on
/// their training recordings (`extract::open_calibrate`), then `mixed::run` on the test
/// recordings `tests[t]` of `test_tasks[t]` (the same task as `training[t]`, in the same
/// order) for each of `repeats`.
#[allow(clippy::too_many_arguments)]
fn open_world(
    backend: &dyn Backend,
    training: &[crate::extract::open_calibrate::TaskTraining],
    test_tasks: &[Task],
    tests: &[Vec<usize>],
    cfg: &EvalConfig,
    steps: &Progress,
    repeats: &[usize],
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<mixed::MixedReport>> {
    if cfg.mode != Scope::Full || repeats.is_empty() {
        return Ok(Vec::new());
    }
    progress("open-world calibration");
    let sizes: Vec<usize> = training.iter().map(|t| t.train.len()).collect();
    let calibration = crate::extract::open_calibrate::steps(&sizes);
    let total = calibration + repeats.len() as u64;
    let fitted = crate::extract::open_calibrate::calibrate(
        backend,
        training,
        &cfg.pool,
        cfg.train.grammar_search,
        cfg.seed,
        &steps.part(0, total),
    )?;
    let models: Vec<&ActionModel> = training.iter().flat_map(|t| t.models.iter()).collect();
    let open: Vec<[crate::extract::openworld::OpenWorld; 2]> =
        fitted.into_iter().flatten().collect();
    let mut out = Vec::new();
    for (i, &r) in repeats.iter().enumerate() {
        progress(&format!("mixed observation x{r}"));
        out.push(mixed::run(
            backend, test_tasks, tests, &models, &open, r, cfg.seed, cfg.k, &cfg.pool, cfg.adapt,
        )?);
        steps.report(calibration + i as u64 + 1, total);
    }
    Ok(out)
}

/// A report from per-task reports: per-method means over tasks (counts summed).
pub fn summarise(reports: Vec<TaskReport>, cfg: &EvalConfig) -> Report {
    let names: Vec<String> = reports
        .first()
        .map(|r| r.methods.iter().map(|m| m.0.clone()).collect())
        .unwrap_or_default();
    let methods: Vec<(String, Metrics)> = names
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let ms: Vec<&Metrics> = reports.iter().map(|r| &r.methods[i].1).collect();
            let m = with_counts(
                mean(ms.iter().map(|m| m.accuracy)),
                mean(ms.iter().map(|m| m.mean_iou)),
                ms.iter().map(|m| m.hits).sum(),
                ms.iter().map(|m| m.false_alarms).sum(),
                ms.iter().map(|m| m.misses).sum(),
            );
            (name.clone(), m)
        })
        .collect();
    let head = methods
        .iter()
        .find(|(n, _)| n == headline(cfg.mode, cfg.ranking))
        .map(|x| x.1)
        .unwrap_or_default();
    Report {
        seed: cfg.seed,
        mode: cfg.mode,
        headline: headline(cfg.mode, cfg.ranking).to_string(),
        ranking: cfg.ranking,
        k: cfg.k,
        tasks: reports,
        mean_accuracy: head.accuracy,
        mean_iou: head.mean_iou,
        methods,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_seeded_disjoint_and_about_three_quarters() {
        let (tr, te) = split(20, 1, "milk").unwrap();
        assert_eq!((tr.len(), te.len()), (15, 5));
        let (tr2, _) = split(20, 1, "milk").unwrap();
        assert_eq!(tr, tr2);
        assert_ne!(split(20, 2, "milk").unwrap().0, tr);
        let mut all: Vec<usize> = tr.iter().chain(&te).copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..20).collect::<Vec<_>>());
        assert_eq!(split(2, 1, "x").unwrap().0.len(), 1);
        assert!(split(1, 1, "x").is_err());
    }
}
