//! Calibration of the combined score on the training recordings only: k-fold
//! cross-validation over recordings. For each fold, models trained on the other folds build
//! pools on the fold's recordings; the held-out pools fit each action's weights and threshold
//! (`combine`). The final models are trained on all training recordings and carry the fitted
//! values (`model::Calibration`), so `extract --all` and task decoding need nothing else.

use crate::backend::Backend;
use crate::combine::{self, Sample, DEFAULT_WEIGHTS};
use crate::dataset::Task;
use crate::error::Result;
use crate::model::{ActionModel, Calibration};
use crate::pool::{coarse_pool, PoolConfig};
use crate::rng::Rng;
use crate::train::{train_task, TrainConfig};

/// Folds of the cross-validation (fewer when there are fewer recordings).
pub const FOLDS: usize = 3;

/// What calibration measured, per action.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ActionCalibration {
    pub action: String,
    pub held_out: usize,
    pub mean_iou: f64,
    pub calibration: Calibration,
}

/// Train the task's models on `train` and calibrate them by cross-validation on `train`.
pub fn train_calibrated(
    backend: &dyn Backend,
    task: &Task,
    train: &[usize],
    cfg: &TrainConfig,
    pool_cfg: &PoolConfig,
    seed: u64,
    warn: &mut dyn FnMut(String),
) -> Result<(Vec<ActionModel>, Vec<ActionCalibration>)> {
    let (mut models, warnings) = train_task(task, train, cfg)?;
    warnings.into_iter().for_each(&mut *warn);
    let order: Vec<String> = task.actions();
    let mut samples: Vec<Vec<Sample>> = vec![Vec::new(); models.len()];
    let folds = FOLDS.min(train.len());
    if folds >= 2 {
        let mut idx = train.to_vec();
        Rng::derive(seed, 0xca1b).shuffle(&mut idx);
        for f in 0..folds {
            let held: Vec<usize> = idx.iter().skip(f).step_by(folds).copied().collect();
            let mut rest: Vec<usize> = idx.iter().filter(|i| !held.contains(i)).copied().collect();
            rest.sort_unstable();
            let fold_models = match train_task(task, &rest, cfg) {
                Ok((m, _)) => m,
                Err(e) => {
                    warn(format!(
                        "warning: task {:?}: calibration fold {f} skipped: {e}",
                        task.name
                    ));
                    continue;
                }
            };
            for &r in &held {
                let rec = &task.recordings[r].rec;
                // Pools of the fold's models for the actions that the final models have.
                let refs: Vec<&ActionModel> = models
                    .iter()
                    .filter_map(|m| fold_models.iter().find(|f| f.action == m.action))
                    .collect();
                if refs.len() != models.len() {
                    continue;
                }
                let pools = coarse_pool(backend, rec, &refs, pool_cfg)?;
                for (i, pool) in pools.into_iter().enumerate() {
                    samples[i].push(Sample {
                        pool,
                        truth: rec.runs_of(&models[i].action),
                    });
                }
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
        let (threshold, threshold_rule) = combine::fit_threshold(&samples[i], &weights, m);
        let cal = Calibration {
            order: order.iter().position(|a| a == &m.action).unwrap_or(i),
            weights,
            threshold,
            threshold_rule,
        };
        m.calibration = Some(cal.clone());
        report.push(ActionCalibration {
            action: m.action.clone(),
            held_out: samples[i].len(),
            mean_iou,
            calibration: cal,
        });
    }
    Ok((models, report))
}
