//! Open-world calibration with negatives, on the training recordings only.
//!
//! The training recordings of every task go end to end into one seeded mixed observation
//! (`data::mixed`), and every model gets a pool over all of it that it has not been trained
//! on: inside its own task's recordings, the pool of the cross-validation fold that held the
//! recording out (`calibrate::CvPools`, pooled as extraction pools: PSM, grid, refinement,
//! retention); elsewhere, the final model's pool (it never saw the other tasks' recordings).
//! On that observation, with its `task/action` truth,
//! - each action's background model is fitted on its non-action samples (`background`);
//! - its verifier on its candidates: true occurrences against unlabelled spans, other actions
//!   and other tasks' work (`openworld::fit`), so the acceptance level sees the mix an
//!   observation of all the tasks' work has;
//! - the joint decoder's task-switch cost is chosen from a small grid by the F1 of joint
//!   decoding over the whole observation.

use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::data::mixed;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::background::{self, BackgroundScorer};
use crate::extract::calibrate::CvPools;
use crate::extract::combine::HIT_IOU;
use crate::extract::modes;
use crate::extract::openworld::{self, Example, OpenWorld};
use crate::extract::pool::{self, combined, Features, PoolConfig};
use crate::metrics::{count_hits, Scored};
use crate::model::ActionModel;
use crate::params::ParamGuard;

/// One task's training side: its recordings, training split, final models and CV pools.
pub struct TaskTraining<'a> {
    pub task: &'a Task,
    pub train: &'a [usize],
    pub models: &'a [ActionModel],
    pub cv: &'a CvPools,
}

/// Per task and model: the open-world calibration with the background model, and the same
/// verifier fitted without it (for the evaluation's side-by-side).
pub type Fitted = Vec<Vec<[OpenWorld; 2]>>;

/// Task-switch costs tried for joint decoding (in verifier log-odds).
pub const SWITCH_COSTS: [f64; 7] = [0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0];

/// Fit every model's open-world calibration. `seed` orders the training observation.
pub fn calibrate(
    backend: &dyn Backend,
    tasks: &[TaskTraining],
    pool_cfg: &PoolConfig,
    seed: u64,
) -> Result<Fitted> {
    let parts: Vec<(&str, usize, &Recording)> = tasks
        .iter()
        .flat_map(|t| {
            t.train
                .iter()
                .map(move |&r| (t.task.name.as_str(), r, &t.task.recordings[r].rec))
        })
        .collect();
    let (obs, placed) = mixed::build(&parts, 1, seed)?;
    let pool_cfg = &pool_cfg.clone().check()?;
    let refs: Vec<&ActionModel> = tasks.iter().flat_map(|t| t.models.iter()).collect();
    let weights: Vec<_> = refs.iter().map(|m| modes::weights(m)).collect();
    let mut pools = pool::pool(backend, &obs, &refs, &weights, pool_cfg)?;
    // Inside its own task's recordings, each model's pool is the held-out fold's.
    let mut global = 0;
    for t in tasks {
        let w: Vec<_> = t.models.iter().map(modes::weights).collect();
        for (k, &r) in t.cv.recordings.iter().enumerate() {
            let Some(part) = placed
                .iter()
                .find(|p| p.task == t.task.name && p.recording == r)
            else {
                continue;
            };
            let fold: Vec<&ActionModel> = t.cv.fold_models[t.cv.folds[k]].iter().collect();
            let held = pool::pool(backend, &t.task.recordings[r].rec, &fold, &w, pool_cfg)?;
            for (i, p) in held.into_iter().enumerate() {
                let g = &mut pools[global + i];
                g.retain(|f| f.end < part.start || f.start > part.end);
                g.extend(p.into_iter().map(|f| Features {
                    start: f.start + part.start,
                    end: f.end + part.start,
                    ..f
                }));
            }
        }
        global += t.models.len();
    }
    pools
        .iter_mut()
        .for_each(|p| p.sort_by_key(|f| (f.start, f.end)));
    let scorer = BackgroundScorer::new(&obs);
    let mut fitted: Vec<[OpenWorld; 2]> = Vec::new();
    for (g, m) in refs.iter().enumerate() {
        let label = mixed::label(&m.task, &m.action);
        let typical = m.duration.log_mean.exp().round() as usize;
        let bg = background::fit(&[(&obs, Some(label.as_str()))], typical.max(m.min_len));
        let w = weights[g];
        let truth = obs.runs_of(&label);
        let cands = openworld::candidates(&pools[g], m);
        let examples: Vec<Example> = openworld::label(&cands, &truth, |f| {
            let b = bg
                .as_ref()
                .map(|b| scorer.mean_log_likelihood(b, f.start, f.end));
            openworld::features(m, f, combined(&w, f, m), b)
        });
        fitted.push([
            openworld::fit(&examples, truth.len(), bg.clone(), true),
            openworld::fit(&examples, truth.len(), bg, false),
        ]);
    }
    // The switch cost: best joint-decoding F1 over the training observation.
    let sizes: Vec<usize> = tasks.iter().map(|t| t.models.len()).collect();
    let chunk = pool_cfg.block_starts.max(1) * pool_cfg.chunk_blocks.max(1);
    let mut best = (0.0, -1.0);
    for &cost in &SWITCH_COSTS {
        fitted.iter_mut().for_each(|f| f[0].switch_cost = cost);
        let open: Vec<&OpenWorld> = fitted.iter().map(|f| &f[0]).collect();
        let dets = openworld::decode_pools(&obs, &pools, &refs, &open, &sizes, chunk);
        let (mut h, mut fa, mut mi) = (0, 0, 0);
        for (g, m) in refs.iter().enumerate() {
            let truth = crate::metrics::truth_runs(&obs, &mixed::label(&m.task, &m.action));
            let mine: Vec<Scored> = dets
                .iter()
                .filter(|d| d.model == g)
                .map(|d| Scored {
                    start: d.features.start,
                    end: d.features.end,
                    score: d.margin,
                })
                .collect();
            let (a, b, c) = count_hits(&mine, &truth, HIT_IOU);
            (h, fa, mi) = (h + a, fa + b, mi + c);
        }
        let f1 = 2.0 * h as f64 / (2 * h + fa + mi).max(1) as f64;
        if f1 > best.1 {
            best = (cost, f1);
        }
    }
    for f in fitted.iter_mut() {
        f[0].switch_cost = best.0;
        f[0].joint_train_f1 = best.1;
        f[1].switch_cost = best.0;
    }
    let mut out = Vec::new();
    let mut it = fitted.into_iter();
    for t in tasks {
        out.push(it.by_ref().take(t.models.len()).collect());
    }
    Ok(out)
}
