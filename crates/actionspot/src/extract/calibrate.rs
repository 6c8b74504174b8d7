//! Calibration of the combined score on the training recordings only: k-fold
//! cross-validation over recordings. For each fold, models trained on the other folds build
//! pools on the fold's recordings; the held-out pools fit each action's weights and threshold
//! (`combine`); the threshold of `--all` is fitted on the pools as extraction keeps them
//! (`pool::retain`, with the fitted weights), decoding on every window. The final models are
//! trained on all training recordings and carry the fitted values (`model::Calibration`), so
//! `extract --all` and task decoding need nothing else.

use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::combine::{self, Sample, DEFAULT_WEIGHTS};
use crate::extract::decode::{decode, Grammar, Segment};
use crate::extract::norm;
use crate::extract::pool::{coarse_pool, retain, PoolConfig};
use crate::model::{ActionModel, Calibration};
use crate::params::Checked;
use crate::progress::Progress;
use crate::rng::Rng;
use crate::train::{train_task, TrainConfig};

/// Folds of the cross-validation (fewer when there are fewer recordings).
pub(crate) const FOLDS: usize = 3;

/// What calibration measured, per action.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ActionCalibration {
    /// The model's action.
    pub action: String,
    /// Held-out (recording, action) samples the calibration was fitted on.
    pub held_out: usize,
    /// Held-out mean IoU of the best window by the fitted weights.
    pub mean_iou: f64,
    /// Held-out mean IoU of task decoding (over the task's actions) with the fitted values.
    pub decode_iou: f64,
    /// What was fitted and stored in the model file.
    pub calibration: Calibration,
}

/// Train the task's models on `train` and calibrate them by cross-validation on `train`.
pub fn train_calibrated(
    backend: &dyn Backend,
    task: &Task,
    train: &[usize],
    cfg: &TrainConfig,
    pool_cfg: &Checked<PoolConfig>,
    seed: u64,
    warn: &mut dyn FnMut(String),
) -> Result<(Vec<ActionModel>, Vec<ActionCalibration>)> {
    let none = Progress::default();
    train_calibrated_cv(backend, task, train, cfg, pool_cfg, seed, warn, &none)
        .map(|(m, r, _)| (m, r))
}

/// The held-out pools of the cross-validation: `samples[model][k]` is the pool of held-out
/// recording `recordings[k]` (an index into the task) by the model of fold `folds[k]`;
/// `fold_models[f]` are that fold's models in the order of the final ones.
#[derive(Clone, Debug, Default)]
pub struct CvPools {
    /// `samples[model][k]`: the pool and truth of held-out recording `recordings[k]`.
    pub samples: Vec<Vec<Sample>>,
    /// `recordings[k]`: the task's index of the k-th held-out recording.
    pub recordings: Vec<usize>,
    /// `folds[k]`: the fold whose models scored held-out recording `k`.
    pub folds: Vec<usize>,
    /// `fold_models[f]`: fold f's models (trained without its held-out recordings), in the order
    /// of the final models.
    pub fold_models: Vec<Vec<ActionModel>>,
    /// With `TrainConfig::calibration_shift`: the recordings as calibration scored them
    /// (moved to a synthetic person), indexed like the task's; empty otherwise.
    pub shifted: Vec<Option<Recording>>,
    /// `TrainConfig::score_norm`: open-world calibration fits the verifier on normalised
    /// features (`norm`).
    pub score_norm: bool,
}

impl CvPools {
    /// Recording `r` of `task` as calibration scores it.
    pub fn recording<'a>(&'a self, task: &'a Task, r: usize) -> &'a Recording {
        self.shifted
            .get(r)
            .and_then(Option::as_ref)
            .unwrap_or(&task.recordings[r].rec)
    }
}

/// `train_calibrated`, also returning the cross-validation's held-out pools (open-world
/// calibration reuses them: `open_calibrate`).
///
/// `progress` counts the held-out recordings scored, of `train.len()` (none with fewer than
/// two training recordings).
#[allow(clippy::too_many_arguments)]
pub fn train_calibrated_cv(
    backend: &dyn Backend,
    task: &Task,
    train: &[usize],
    cfg: &TrainConfig,
    pool_cfg: &Checked<PoolConfig>,
    seed: u64,
    warn: &mut dyn FnMut(String),
    progress: &Progress,
) -> Result<(Vec<ActionModel>, Vec<ActionCalibration>, CvPools)> {
    let (mut models, warnings) = train_task(task, train, cfg)?;
    warnings.into_iter().for_each(&mut *warn);
    let shifted = match &cfg.calibration_shift {
        Some(a) => a.shifted(task, train)?,
        None => Vec::new(),
    };
    let at = |r: usize| -> &Recording {
        shifted
            .get(r)
            .and_then(Option::as_ref)
            .unwrap_or(&task.recordings[r].rec)
    };
    let order: Vec<String> = task.actions();
    let mut samples: Vec<Vec<Sample>> = vec![Vec::new(); models.len()];
    let mut held_recordings = Vec::new();
    let (mut held_folds, mut fold_sets) = (Vec::new(), Vec::new());
    let fold_sets_of = folds_of(task, train, cfg.subject_folds, seed);
    let mut scored = 0u64;
    if fold_sets_of.len() >= 2 {
        for (f, held) in fold_sets_of.iter().enumerate() {
            let held = held.clone();
            let idx = train;
            let mut rest: Vec<usize> = idx.iter().filter(|i| !held.contains(i)).copied().collect();
            rest.sort_unstable();
            let fold_models = match train_task(task, &rest, cfg) {
                Ok((m, _)) => m,
                Err(e) => {
                    warn(format!(
                        "warning: task {:?}: calibration fold {f} skipped: {e}",
                        task.name
                    ));
                    scored += held.len() as u64;
                    progress.report(scored, train.len() as u64);
                    continue;
                }
            };
            let mut set: Option<usize> = None;
            for &r in &held {
                scored += 1;
                let rec = at(r);
                // Pools of the fold's models for the actions that the final models have.
                let refs: Vec<&ActionModel> = models
                    .iter()
                    .filter_map(|m| fold_models.iter().find(|f| f.action == m.action))
                    .collect();
                if refs.len() != models.len() {
                    progress.report(scored, train.len() as u64);
                    continue;
                }
                let pools = coarse_pool(backend, rec, &refs, pool_cfg)?;
                let k = *set.get_or_insert_with(|| {
                    fold_sets.push(refs.iter().map(|m| (*m).clone()).collect::<Vec<_>>());
                    fold_sets.len() - 1
                });
                held_recordings.push(r);
                held_folds.push(k);
                for (i, pool) in pools.into_iter().enumerate() {
                    samples[i].push(Sample {
                        pool,
                        truth: rec.runs_of(&models[i].action),
                        t: rec.len(),
                    });
                }
                progress.report(scored, train.len() as u64);
            }
        }
    }
    let mut report = Vec::new();
    for (i, m) in models.iter_mut().enumerate() {
        let (weights, mean_iou) = if samples[i].is_empty() {
            warn(format!(
                "warning: task {:?}, action {:?}: too few training recordings to calibrate, using default weights",
                task.name, m.action
            ));
            (DEFAULT_WEIGHTS, 0.0)
        } else {
            combine::fit_weights(&samples[i], m, seed ^ i as u64)
        };
        // The threshold is for `--all`, which chooses from each block's retained windows;
        // decoding sees every scored window.
        let retained: Vec<Sample> = samples[i]
            .iter()
            .map(|s| Sample {
                pool: retain(s.pool.clone(), &weights, m, pool_cfg),
                truth: s.truth.clone(),
                t: s.t,
            })
            .collect();
        let (threshold, threshold_rule) = combine::fit_threshold(&retained, &weights, m);
        // `--score-norm`: the same rule on each held-out recording's scores normalised over
        // its own candidates (`norm`); task decoding keeps the absolute threshold.
        let norm_threshold = cfg.score_norm.then(|| {
            let norms: Vec<norm::Norm> = retained
                .iter()
                .map(|s| norm::score_norm(&s.pool, &weights, m))
                .collect();
            combine::fit_threshold_normed(&retained, &weights, m, Some(&|k, s| norms[k].apply(s))).0
        });
        let decode_value = combine::fit_decode_value(&samples[i], &weights, m, threshold);
        let cal = Calibration {
            order: order.iter().position(|a| a == &m.action).unwrap_or(i),
            weights,
            threshold,
            threshold_rule,
            decode_value,
            restart_cost: 0.0,
            open_world: None,
            norm_threshold,
        };
        m.calibration = Some(cal.clone());
        report.push(ActionCalibration {
            action: m.action.clone(),
            held_out: samples[i].len(),
            mean_iou,
            decode_iou: 0.0,
            calibration: cal,
        });
    }
    tune_decode_offset(&mut models, &samples, &mut report);
    let cv = CvPools {
        samples,
        recordings: held_recordings,
        folds: held_folds,
        fold_models: fold_sets,
        shifted,
        score_norm: cfg.score_norm,
    };
    Ok((models, report, cv))
}

/// Calibration's folds over `train`: one per subject when `by_subject` and the recordings
/// name at least two subjects (`subject_of`), else `FOLDS` seeded random ones (fewer with
/// fewer recordings; none below two).
fn folds_of(task: &Task, train: &[usize], by_subject: bool, seed: u64) -> Vec<Vec<usize>> {
    if by_subject {
        let mut subjects: Vec<&str> = Vec::new();
        for &i in train {
            if let Some(s) = crate::data::dataset::subject_of(&task.recordings[i].name) {
                if !subjects.contains(&s) {
                    subjects.push(s);
                }
            }
        }
        subjects.sort_unstable();
        let all_named = train
            .iter()
            .all(|&i| crate::data::dataset::subject_of(&task.recordings[i].name).is_some());
        if subjects.len() >= 2 && all_named {
            return subjects
                .iter()
                .map(|s| {
                    train
                        .iter()
                        .copied()
                        .filter(|&i| {
                            crate::data::dataset::subject_of(&task.recordings[i].name) == Some(s)
                        })
                        .collect()
                })
                .collect();
        }
    }
    let folds = FOLDS.min(train.len());
    if folds < 2 {
        return Vec::new();
    }
    let mut idx = train.to_vec();
    Rng::derive(seed, 0xca1b).shuffle(&mut idx);
    (0..folds)
        .map(|f| idx.iter().skip(f).step_by(folds).copied().collect())
        .collect()
}

/// The task's "no action" offset (subtracted from every segment's value, folded into
/// `decode_value`) and restart cost, chosen together to maximise the mean IoU of task decoding
/// on the held-out recordings.
fn tune_decode_offset(
    models: &mut [ActionModel],
    samples: &[Vec<Sample>],
    report: &mut [ActionCalibration],
) {
    let n_rec = samples.first().map_or(0, |s| s.len());
    if n_rec == 0 || samples.iter().any(|s| s.len() != n_rec) {
        return;
    }
    // Models in task order, as decoding sees them.
    let mut by_order: Vec<usize> = (0..models.len()).collect();
    by_order.sort_by_key(|&i| models[i].calibration.as_ref().map_or(i, |c| c.order));
    let value = |i: usize, f: &crate::extract::pool::Features, delta: f64| -> f64 {
        let m = &models[i];
        let c = m.calibration.as_ref().expect("calibrated above");
        c.decode_value[0] * crate::extract::pool::combined(&c.weights, f, m) + c.decode_value[1]
            - delta
    };
    let mut best = (0.0, 0.0, f64::NEG_INFINITY);
    let costs = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 64.0];
    for (step, &restart_cost) in (-8..=16).flat_map(|s| costs.iter().map(move |c| (s, c))) {
        let delta = step as f64 * 0.5;
        let grammar = Grammar {
            restart_cost,
            ..Grammar::default()
        };
        let mut total = 0.0;
        let mut count = 0;
        for r in 0..n_rec {
            let t = samples[0][r].t;
            let mut segs = Vec::new();
            for (pos, &i) in by_order.iter().enumerate() {
                for f in &samples[i][r].pool {
                    segs.push(Segment {
                        action: pos,
                        start: f.start,
                        end: f.end,
                        value: value(i, f, delta),
                    });
                }
            }
            let (chain, _) = decode(&segs, t, by_order.len(), &grammar);
            for (pos, &i) in by_order.iter().enumerate() {
                let det: Vec<(usize, usize)> = chain
                    .iter()
                    .filter(|&&k| segs[k].action == pos)
                    .map(|&k| (segs[k].start, segs[k].end))
                    .collect();
                let mut truth = vec![false; t];
                for run in &samples[i][r].truth {
                    truth[run.start..=run.end]
                        .iter_mut()
                        .for_each(|v| *v = true);
                }
                total += crate::metrics::score_detections(&truth, &det).1;
                count += 1;
            }
        }
        let mean = total / count.max(1) as f64;
        if mean > best.2 {
            best = (delta, restart_cost, mean);
        }
    }
    for (m, r) in models.iter_mut().zip(report.iter_mut()) {
        if let Some(c) = m.calibration.as_mut() {
            c.decode_value[1] -= best.0;
            c.restart_cost = best.1;
            r.calibration = c.clone();
            r.decode_iou = best.2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::recording::Recording;

    fn task(names: &[&str]) -> Task {
        let rec = |k: usize| {
            let t: Vec<f64> = (0..4).map(|i| i as f64 + k as f64).collect();
            Recording::new(t, vec![false; 4], vec![[0.0; 3]; 4], &[None; 4]).unwrap()
        };
        let recs = names
            .iter()
            .enumerate()
            .map(|(k, n)| (n.to_string(), rec(k)))
            .collect();
        Task::from_recordings("t", recs).unwrap()
    }

    #[test]
    fn subject_folds_hold_out_one_person_each() {
        let t = task(&[
            "subject_1_rec_000",
            "subject_2_rec_000",
            "subject_1_rec_001",
            "subject_3_rec_000",
            "subject_2_rec_001",
        ]);
        let all: Vec<usize> = (0..5).collect();
        assert_eq!(
            folds_of(&t, &all, true, 7),
            vec![vec![0, 2], vec![1, 4], vec![3]]
        );
        // Only the training recordings count: one subject left is no person fold.
        let random = folds_of(&t, &[0, 2], true, 7);
        assert_eq!(random, folds_of(&t, &[0, 2], false, 7));
        assert_eq!(random.len(), 2);
        // Without the option, seeded random folds over every recording.
        let r = folds_of(&t, &all, false, 7);
        assert_eq!(r.len(), FOLDS);
        let mut flat: Vec<usize> = r.concat();
        flat.sort_unstable();
        assert_eq!(flat, all);
    }

    #[test]
    fn a_recording_without_a_subject_keeps_random_folds() {
        let t = task(&["subject_1_a", "subject_2_a", "other"]);
        assert_eq!(
            folds_of(&t, &[0, 1, 2], true, 3),
            folds_of(&t, &[0, 1, 2], false, 3)
        );
        assert!(folds_of(&t, &[0], true, 3).is_empty());
    }
}
