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
    let fold_sets_of = folds_of(task, train, cfg.subject_folds, seed);
    // Each fold's training recordings: the others', sorted.
    let rests: Vec<Vec<usize>> = if fold_sets_of.len() >= 2 {
        fold_sets_of
            .iter()
            .map(|held| {
                let mut rest: Vec<usize> = train
                    .iter()
                    .filter(|i| !held.contains(i))
                    .copied()
                    .collect();
                rest.sort_unstable();
                rest
            })
            .collect()
    } else {
        Vec::new()
    };
    // The final models and every fold's are independent: trained at once.
    let (trained, fold_trained) = {
        use rayon::prelude::*;
        rayon::join(
            || train_task(task, train, cfg),
            || {
                rests
                    .par_iter()
                    .map(|rest| train_task(task, rest, cfg).map(|(m, _)| m))
                    .collect::<Vec<_>>()
            },
        )
    };
    let (mut models, warnings) = trained?;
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
    let mut scored = 0u64;
    if fold_sets_of.len() >= 2 {
        for (f, (held, trained)) in fold_sets_of.iter().zip(fold_trained).enumerate() {
            let fold_models = match trained {
                Ok(m) => m,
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
            for &r in held {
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

/// One task's `train_calibrated_cv`: its models, what calibration measured, its held-out pools.
pub type Calibrated = (Vec<ActionModel>, Vec<ActionCalibration>, CvPools);

/// `train_calibrated_cv` of several tasks at once (`jobs[k]`: a task and its training
/// recordings), as if one after the other: the results in job order, each task's warnings
/// handed to `warn` in job order, the first failing task's error in job order.
/// `progress` counts the held-out recordings scored over all tasks (of the sum of
/// `train.len()` of those with two or more).
pub fn train_calibrated_tasks(
    backend: &dyn Backend,
    jobs: &[(&Task, &[usize])],
    cfg: &TrainConfig,
    pool_cfg: &Checked<PoolConfig>,
    seed: u64,
    warn: &mut dyn FnMut(String),
    progress: &Progress,
) -> Result<Vec<Calibrated>> {
    let total = jobs
        .iter()
        .map(|(_, train)| train.len())
        .filter(|&n| n >= 2)
        .sum::<usize>() as u64;
    crate::progress::concurrently(jobs.len(), progress, total, warn, |k, warn, hook| {
        let (task, train) = jobs[k];
        train_calibrated_cv(backend, task, train, cfg, pool_cfg, seed, warn, hook)
    })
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

/// Restart costs `tune_decode_offset` tries with each offset.
const OFFSET_RESTART_COSTS: [f64; 8] = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 64.0];

/// Index of the first maximum: where a loop from -inf that keeps a value only when it is
/// strictly greater than the best so far ends, so ties go to the earliest and NaN never
/// wins. None when no value beats -inf.
fn first_max(values: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    let mut top = f64::NEG_INFINITY;
    for (k, &v) in values.iter().enumerate() {
        if v > top {
            (best, top) = (Some(k), v);
        }
    }
    best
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
    // The (offset step, restart cost) grid in the order it is searched; its decodes are
    // independent, so they run at once and the first best in this order is kept.
    let grid: Vec<(i32, f64)> = (-8..=16)
        .flat_map(|s| OFFSET_RESTART_COSTS.iter().map(move |&c| (s, c)))
        .collect();
    let means: Vec<f64> = {
        use rayon::prelude::*;
        grid.par_iter()
            .map(|&(step, restart_cost)| {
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
                total / count.max(1) as f64
            })
            .collect()
    };
    let best = match first_max(&means) {
        Some(k) => (grid[k].0 as f64 * 0.5, grid[k].1, means[k]),
        None => (0.0, 0.0, f64::NEG_INFINITY),
    };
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
    fn the_first_maximum_wins_ties() {
        assert_eq!(first_max(&[1.0, 3.0, 3.0, 2.0]), Some(1));
        assert_eq!(first_max(&[f64::NAN, 2.0, f64::NAN, 2.0, 1.0]), Some(1));
        assert_eq!(first_max(&[0.5, 0.5]), Some(0));
        assert_eq!(first_max(&[f64::NEG_INFINITY, f64::NAN]), None);
        assert_eq!(first_max(&[]), None);
    }

    /// The choice the offset search made as one loop over the grid, keeping a point only when
    /// strictly better: (offset, restart cost, mean IoU) and every point's mean.
    fn offset_by_loop(
        models: &[ActionModel],
        samples: &[Vec<Sample>],
    ) -> ((f64, f64, f64), Vec<f64>) {
        let n_rec = samples[0].len();
        let mut best = (0.0, 0.0, f64::NEG_INFINITY);
        let mut means = Vec::new();
        for step in -8..=16 {
            for &restart_cost in &OFFSET_RESTART_COSTS {
                let delta = step as f64 * 0.5;
                let grammar = Grammar {
                    restart_cost,
                    ..Grammar::default()
                };
                let (mut total, mut count) = (0.0, 0);
                for r in 0..n_rec {
                    let t = samples[0][r].t;
                    let mut segs = Vec::new();
                    for (i, m) in models.iter().enumerate() {
                        let c = m.calibration.as_ref().unwrap();
                        for f in &samples[i][r].pool {
                            let v = c.decode_value[0]
                                * crate::extract::pool::combined(&c.weights, f, m)
                                + c.decode_value[1];
                            segs.push(Segment {
                                action: i,
                                start: f.start,
                                end: f.end,
                                value: v - delta,
                            });
                        }
                    }
                    let (chain, _) = decode(&segs, t, models.len(), &grammar);
                    for i in 0..models.len() {
                        let det: Vec<(usize, usize)> = chain
                            .iter()
                            .filter(|&&k| segs[k].action == i)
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
                let mean = total / count as f64;
                means.push(mean);
                if mean > best.2 {
                    best = (delta, restart_cost, mean);
                }
            }
        }
        (best, means)
    }

    /// Hand-made pools where many (offset, restart cost) points tie for the best mean IoU: the
    /// parallel search picks the loop's point, the earliest of the tied ones.
    #[test]
    fn parallel_offset_search_picks_the_loops_point_among_ties() {
        let recs: Vec<(String, Recording)> = crate::data::synth::generate(5)
            .into_iter()
            .filter(|r| r.task == "peg_in_hole")
            .take(4)
            .map(|r| (r.name, r.rec))
            .collect();
        let task = Task::from_recordings("peg_in_hole", recs).unwrap();
        let cfg = TrainConfig {
            phmm_states: 4,
            ..Default::default()
        };
        let (mut models, _) = train_task(&task, &[0, 1, 2, 3], &cfg).unwrap();
        models.truncate(2);
        assert_eq!(models.len(), 2, "two actions to decode");
        for (i, m) in models.iter_mut().enumerate() {
            m.calibration = Some(Calibration {
                order: i,
                weights: crate::model::Weights {
                    phmm_mean: 0.0,
                    phmm_raw: 0.0,
                    psm: 1.0,
                    duration: 0.0,
                    channels: 0.0,
                },
                threshold: 0.0,
                threshold_rule: String::new(),
                decode_value: [1.0, 0.25],
                restart_cost: 0.0,
                open_world: None,
                norm_threshold: None,
            });
        }
        let window = |start: usize, end: usize, psm: f64| crate::extract::pool::Features {
            start,
            end,
            psm,
            phmm_raw: 0.0,
            phmm_mean: 0.0,
            log_prior: 0.0,
            channels: 0.0,
        };
        let run = |start, end| crate::data::recording::Run { start, end };
        // Per recording: each action's true window, a decoy and an overlapping near miss.
        let samples: Vec<Vec<Sample>> = (0..2)
            .map(|i| {
                (0..3)
                    .map(|r| {
                        let at = 10 + 40 * i + 3 * r;
                        Sample {
                            pool: vec![
                                window(at, at + 19, 2.0 + r as f64),
                                window(at + 5, at + 24, 1.0),
                                window(120 + 10 * i, 129 + 10 * i, 0.5 + i as f64),
                            ],
                            truth: vec![run(at, at + 19)],
                            t: 200,
                        }
                    })
                    .collect()
            })
            .collect();
        let (want, means) = offset_by_loop(&models, &samples);
        let top = means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let tied = means.iter().filter(|&&m| m == top).count();
        assert!(tied >= 2, "the pools must tie: {means:?}");
        assert!(
            means[0] < top,
            "the first point must not be the best: {means:?}"
        );
        let mut report: Vec<ActionCalibration> = models
            .iter()
            .map(|m| ActionCalibration {
                action: m.action.clone(),
                held_out: 3,
                mean_iou: 0.0,
                decode_iou: 0.0,
                calibration: m.calibration.clone().unwrap(),
            })
            .collect();
        tune_decode_offset(&mut models, &samples, &mut report);
        for (m, r) in models.iter().zip(&report) {
            let c = m.calibration.as_ref().unwrap();
            assert_eq!(c.restart_cost, want.1);
            assert_eq!(c.decode_value[1], 0.25 - want.0);
            assert_eq!(r.decode_iou, want.2);
        }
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
