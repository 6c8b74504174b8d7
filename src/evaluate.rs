//! Evaluation of extraction (Section 3.1).
//!
//! Per task, a seeded random split puts about 3/4 of the recordings in training
//! (`round(0.75 n)`, at least 1 on each side), the rest in testing. For every test recording
//! and every action of its task the extracted segment is labelled as the action and everything
//! else as not the action; Eq. (18) averages the per-sample accuracy over actions, then over
//! recordings. Because Eq. (18) counts true negatives it flatters (labelling nothing scores
//! high when actions are short), so we also report the IoU of extracted vs true samples.

use crate::backend::Backend;
use crate::dataset::Task;
use crate::error::{Error, Result};
use crate::extract::{extract, ExtractOptions, Ranking};
use crate::model::ActionModel;
use crate::rng::Rng;
use crate::train::{train_task, TrainConfig};
use serde::Serialize;

/// The paper's Eq. (18) figures (Section 3.1), by our task names.
pub const PAPER_ACCURACY: [(&str, f64); 5] = [
    ("milk_pouring", 0.90),
    ("cereal_pouring", 0.92),
    ("box_opening", 0.89),
    ("bottle_opening", 0.89),
    ("peg_in_hole", 0.89),
];

pub fn paper_accuracy(task: &str) -> Option<f64> {
    PAPER_ACCURACY.iter().find(|(t, _)| *t == task).map(|p| p.1)
}

/// Stable 64-bit FNV-1a of a name: the split of a task depends on the seed and its name only.
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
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

/// Samples labelled correctly when `[start, end]` (or nothing) is labelled as the action:
/// the inner term of Eq. (18), and the IoU of the prediction with the truth.
pub fn score_segment(truth: &[bool], pred: Option<(usize, usize)>) -> (f64, f64) {
    let t = truth.len();
    let inside = |k: usize| pred.is_some_and(|(a, b)| a <= k && k <= b);
    let (mut correct, mut inter, mut union) = (0usize, 0usize, 0usize);
    for (k, &y) in truth.iter().enumerate() {
        let p = inside(k);
        correct += (p == y) as usize;
        inter += (p && y) as usize;
        union += (p || y) as usize;
    }
    let acc = correct as f64 / t.max(1) as f64;
    // Both empty: nothing to find and nothing claimed, a perfect answer.
    let iou = if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    };
    (acc, iou)
}

/// Accuracy (Eq. 18) and mean IoU of one method.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Metrics {
    pub accuracy: f64,
    pub mean_iou: f64,
}

/// The methods compared side by side.
pub const METHODS: [&str; 4] = ["paper_raw", "paper_mean", "psm_only", "label_nothing"];

#[derive(Clone, Debug, Serialize)]
pub struct TaskReport {
    pub task: String,
    pub train_recordings: usize,
    pub test_recordings: usize,
    /// Eq. (18) of the default method (paper protocol, default ranking).
    pub accuracy: f64,
    pub mean_iou: f64,
    pub paper_accuracy: Option<f64>,
    /// Every method, in `METHODS` order.
    pub methods: Vec<(String, Metrics)>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub seed: u64,
    pub ranking: Ranking,
    pub k: usize,
    pub tasks: Vec<TaskReport>,
    /// Means over tasks of the default method.
    pub mean_accuracy: f64,
    pub mean_iou: f64,
    /// Means over tasks, per method.
    pub methods: Vec<(String, Metrics)>,
}

pub struct EvalConfig {
    pub seed: u64,
    pub train: TrainConfig,
    pub k: usize,
    pub ranking: Ranking,
}

/// Per test recording and action: (accuracy, IoU) for each method in `METHODS` order.
fn evaluate_recording(
    backend: &dyn Backend,
    task: &Task,
    rec_idx: usize,
    models: &[ActionModel],
    k: usize,
) -> Result<Vec<[(f64, f64); 4]>> {
    let rec = &task.recordings[rec_idx].rec;
    let refs: Vec<&ActionModel> = models.iter().collect();
    let opts = ExtractOptions {
        k,
        ..Default::default()
    };
    let results = extract(backend, rec, &refs, &opts)
        .map_err(|e| Error::usage(format!("{}: {e}", task.recordings[rec_idx].path.display())))?;
    Ok(models
        .iter()
        .zip(&results)
        .map(|(m, r)| {
            let truth = rec.mask_of(&m.action);
            let seg = |i: Option<usize>| i.map(|i| (r.candidates[i].start, r.candidates[i].end));
            [
                score_segment(
                    &truth,
                    seg(crate::extract::pick(&r.candidates, Ranking::Raw)),
                ),
                score_segment(
                    &truth,
                    seg(crate::extract::pick(&r.candidates, Ranking::Mean)),
                ),
                score_segment(&truth, seg((!r.candidates.is_empty()).then_some(0))),
                score_segment(&truth, None),
            ]
        })
        .collect())
}

/// Train on the split's training recordings and evaluate every method on its test recordings.
pub fn evaluate_task(
    backend: &dyn Backend,
    task: &Task,
    cfg: &EvalConfig,
    warn: &mut dyn FnMut(String),
) -> Result<TaskReport> {
    let (train, test) = split(task.recordings.len(), cfg.seed, &task.name)?;
    let (models, warnings) = train_task(task, &train, &cfg.train)?;
    warnings.into_iter().for_each(&mut *warn);
    // Eq. (18): mean over actions per recording, then mean over recordings.
    let mut per_rec: Vec<[f64; 4]> = Vec::new();
    let mut ious: Vec<[f64; 4]> = Vec::new();
    for &r in &test {
        let rows = evaluate_recording(backend, task, r, &models, cfg.k)?;
        let n = rows.len() as f64;
        let mut acc = [0.0; 4];
        for row in &rows {
            for m in 0..4 {
                acc[m] += row[m].0 / n;
            }
            ious.push(row.map(|x| x.1));
        }
        per_rec.push(acc);
    }
    let mean =
        |v: &[[f64; 4]], m: usize| v.iter().map(|r| r[m]).sum::<f64>() / v.len().max(1) as f64;
    let methods: Vec<(String, Metrics)> = METHODS
        .iter()
        .enumerate()
        .map(|(m, name)| {
            (
                name.to_string(),
                Metrics {
                    accuracy: mean(&per_rec, m),
                    mean_iou: mean(&ious, m),
                },
            )
        })
        .collect();
    let default = &methods[default_method(cfg.ranking)].1;
    Ok(TaskReport {
        task: task.name.clone(),
        train_recordings: train.len(),
        test_recordings: test.len(),
        accuracy: default.accuracy,
        mean_iou: default.mean_iou,
        paper_accuracy: paper_accuracy(&task.name),
        methods,
    })
}

fn default_method(r: Ranking) -> usize {
    match r {
        Ranking::Raw => 0,
        Ranking::Mean => 1,
    }
}

pub fn evaluate(
    backend: &dyn Backend,
    tasks: &[Task],
    cfg: &EvalConfig,
    warn: &mut dyn FnMut(String),
    progress: &mut dyn FnMut(&str),
) -> Result<Report> {
    let mut reports = Vec::new();
    for task in tasks {
        progress(&task.name);
        reports.push(evaluate_task(backend, task, cfg, warn)?);
    }
    let n = reports.len().max(1) as f64;
    let methods: Vec<(String, Metrics)> = METHODS
        .iter()
        .enumerate()
        .map(|(m, name)| {
            (
                name.to_string(),
                Metrics {
                    accuracy: reports.iter().map(|r| r.methods[m].1.accuracy).sum::<f64>() / n,
                    mean_iou: reports.iter().map(|r| r.methods[m].1.mean_iou).sum::<f64>() / n,
                },
            )
        })
        .collect();
    let d = methods[default_method(cfg.ranking)].1;
    Ok(Report {
        seed: cfg.seed,
        ranking: cfg.ranking,
        k: cfg.k,
        tasks: reports,
        mean_accuracy: d.accuracy,
        mean_iou: d.mean_iou,
        methods,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq18_and_iou_by_hand() {
        let truth = [false, true, true, true, false, false];
        // Predict [2, 4]: correct = k0 (F,F), k2, k3, k5 -> 4 of 6; inter 2, union 4.
        let (acc, iou) = score_segment(&truth, Some((2, 4)));
        assert!((acc - 4.0 / 6.0).abs() < 1e-15);
        assert!((iou - 0.5).abs() < 1e-15);
        let (acc, iou) = score_segment(&truth, None);
        assert!((acc - 0.5).abs() < 1e-15);
        assert_eq!(iou, 0.0);
        assert_eq!(score_segment(&[false; 4], None), (1.0, 1.0));
    }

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
