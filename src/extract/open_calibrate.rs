//! Open-world calibration with negatives, on the training recordings only: each action's
//! background model and verifier (`openworld`) are fitted on
//! - its own task's held-out cross-validation recordings (`calibrate::CvPools`), pooled by
//!   the fold's models as extraction pools them: true occurrences, and the task's unlabelled
//!   spans and other actions as negatives;
//! - the other tasks' training recordings, end to end in one seeded mixed observation
//!   (`data::mixed`) scored by the final models: every candidate there is a negative (the
//!   model never saw those recordings, so no cross-validation is needed for them).
//!
//! The mix of positives and negatives is then that of an observation of all the tasks' work.

use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::data::mixed;
use crate::error::Result;
use crate::extract::background::{self, BackgroundScorer};
use crate::extract::calibrate::CvPools;
use crate::extract::modes;
use crate::extract::openworld::{self, Example, OpenWorld};
use crate::extract::pool::{self, combined, PoolConfig};
use crate::model::ActionModel;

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

/// Fit every model's open-world calibration. `seed` orders the negatives' observation.
pub fn calibrate(
    backend: &dyn Backend,
    tasks: &[TaskTraining],
    pool_cfg: &PoolConfig,
    seed: u64,
) -> Result<Fitted> {
    // The training recordings of every task, end to end.
    let parts: Vec<(&str, usize, &crate::data::recording::Recording)> = tasks
        .iter()
        .flat_map(|t| {
            t.train
                .iter()
                .map(move |&r| (t.task.name.as_str(), r, &t.task.recordings[r].rec))
        })
        .collect();
    let (obs, placed) = mixed::build(&parts, 1, seed);
    let refs: Vec<&ActionModel> = tasks.iter().flat_map(|t| t.models.iter()).collect();
    let weights: Vec<_> = refs.iter().map(|m| modes::weights(m)).collect();
    let pools = pool::pool(backend, &obs, &refs, &weights, pool_cfg)?;
    let obs_scorer = BackgroundScorer::new(&obs);
    let mut out = Vec::new();
    let mut global = 0;
    for t in tasks {
        let own_spans: Vec<(usize, usize)> = placed
            .iter()
            .filter(|p| p.task == t.task.name)
            .map(|p| (p.start, p.end))
            .collect();
        // The held-out recordings' full pools (PSM, grid, refinement, retention, as extraction
        // builds them) by each fold's models, with the final models' weights.
        let w_final: Vec<_> = t.models.iter().map(modes::weights).collect();
        let mut own_pools = Vec::new();
        for (k, &r) in t.cv.recordings.iter().enumerate() {
            let fold: Vec<&ActionModel> = t.cv.fold_models[t.cv.folds[k]].iter().collect();
            let rec = &t.task.recordings[r].rec;
            own_pools.push(pool::pool(backend, rec, &fold, &w_final, pool_cfg)?);
        }
        let mut per_model = Vec::new();
        for (i, m) in t.models.iter().enumerate() {
            let w = modes::weights(m);
            // Background: all training recordings; the task's own minus this action.
            let bg_parts: Vec<(&crate::data::recording::Recording, Option<&str>)> = tasks
                .iter()
                .flat_map(|o| {
                    let own = o.task.name == t.task.name;
                    o.train.iter().map(move |&r| {
                        (&o.task.recordings[r].rec, own.then_some(m.action.as_str()))
                    })
                })
                .collect();
            let typical = m.duration.log_mean.exp().round() as usize;
            let bg = background::fit(&bg_parts, typical.max(m.min_len));
            let x = |scorer: &BackgroundScorer, f: &pool::Features| {
                let b = bg
                    .as_ref()
                    .map(|b| scorer.mean_log_likelihood(b, f.start, f.end));
                openworld::features(m, f, combined(&w, f, m), b)
            };
            let mut examples: Vec<Example> = Vec::new();
            let mut n_truth = 0;
            // Own task: held-out recordings, full pools of the fold's models.
            for (k, &r) in t.cv.recordings.iter().enumerate() {
                let rec = &t.task.recordings[r].rec;
                let scorer = BackgroundScorer::new(rec);
                let truth = rec.runs_of(&m.action);
                let cands = openworld::candidates(&own_pools[k][i], m);
                examples.extend(openworld::label(&cands, &truth, |f| x(&scorer, f)));
                n_truth += truth.len();
            }
            // Other tasks: every candidate clear of the own task's recordings is a negative.
            let cands = openworld::candidates(&pools[global + i], m);
            examples.extend(
                cands
                    .iter()
                    .filter(|f| !own_spans.iter().any(|&(a, b)| f.start <= b && a <= f.end))
                    .map(|f| Example {
                        x: x(&obs_scorer, f),
                        hit: false,
                    }),
            );
            per_model.push([
                openworld::fit(&examples, n_truth, bg.clone(), true),
                openworld::fit(&examples, n_truth, bg, false),
            ]);
        }
        global += t.models.len();
        out.push(per_model);
    }
    Ok(out)
}
