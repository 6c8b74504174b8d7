//! Model selection of Ns and eps per action (Sections 2.3 and 4) by cross-validation on the
//! training data only.
//!
//! The recordings of a task are split into `folds` seeded folds. For every fold, PSMs are
//! trained on the other folds' examples for every grid point, and every held-out example is
//! classified by argmax among the task's models (Eq. 15). **Criterion: held-out within-task
//! classification accuracy** (pooled over folds); ties are broken by the mean held-out
//! log-likelihood per bin of the action's own examples (comparable across Ns), then by
//! closeness to the defaults. Parameters are chosen per action by coordinate ascent from the
//! defaults (each action in turn, the others fixed; two sweeps). The gain is reported on the
//! same cross-validated criterion, so it is an optimistic (selection-biased) estimate.

use crate::data::dataset::Task;
use crate::error::{Error, Result};
use crate::model::phase::occupancy;
use crate::model::psm::Psm;
use crate::rng::Rng;
use serde::Serialize;

/// Ns values tried per action.
pub const NS_GRID: [usize; 6] = [5, 8, 10, 12, 15, 20];
/// Epsilon values tried per action.
pub const EPS_GRID: [f64; 4] = [0.001, 0.01, 0.05, 0.1];
/// Ns where coordinate ascent starts and ties are broken towards: training's default.
pub const DEFAULT_NS: usize = crate::train::DEFAULT_PSM_STATES;
/// Epsilon where coordinate ascent starts and ties are broken towards: training's default.
pub const DEFAULT_EPS: f64 = crate::train::DEFAULT_EPSILON;
/// Cross-validation folds of `tune` when none are given.
pub const DEFAULT_FOLDS: usize = 4;

/// The values chosen for one action.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Choice {
    /// Action name.
    pub action: String,
    /// Chosen PSM bins (Ns).
    pub states: usize,
    /// Chosen clamp epsilon.
    pub epsilon: f64,
}

/// One task's tuning: the choices and the cross-validated criterion before and after.
#[derive(Clone, Debug, Serialize)]
pub struct TaskTuning {
    /// Task name.
    pub task: String,
    /// Folds used (`folds` capped by the training recordings).
    pub folds: usize,
    /// Held-out examples pooled over folds: the criterion's denominator.
    pub held_out_examples: usize,
    /// Per action, in the task's action order.
    pub choices: Vec<Choice>,
    /// Held-out within-task accuracy with the defaults.
    pub default_accuracy: f64,
    /// Held-out within-task accuracy with the chosen values (selection-biased: measured on the
    /// criterion that chose them).
    pub tuned_accuracy: f64,
    /// Mean held-out own-action log-likelihood per bin with the defaults (the tie-break).
    pub default_loglik_per_bin: f64,
    /// Mean held-out own-action log-likelihood per bin with the chosen values.
    pub tuned_loglik_per_bin: f64,
}

fn grid() -> Vec<(usize, f64)> {
    NS_GRID
        .iter()
        .flat_map(|&n| EPS_GRID.iter().map(move |&e| (n, e)))
        .collect()
}

/// Tune every action of `task` on the recordings `train` (indices into `task.recordings`).
pub fn tune_task(task: &Task, train: &[usize], seed: u64, folds: usize) -> Result<TaskTuning> {
    let folds = folds.min(train.len());
    if folds < 2 {
        return Err(Error::usage(format!(
            "task {:?}: cross-validation needs at least 2 recordings",
            task.name
        )));
    }
    let mut order = train.to_vec();
    Rng::derive(seed, crate::rng::fnv1a(&task.name)).shuffle(&mut order);
    let actions = task.actions();
    let g = grid();
    let def = g
        .iter()
        .position(|&(n, e)| n == DEFAULT_NS && e == DEFAULT_EPS)
        .unwrap_or(0);
    // Held-out examples: (true action, fold, masks per Ns).
    struct Held {
        action: usize,
        masks: Vec<u64>,
    }
    let mut held: Vec<Held> = Vec::new();
    // scores[a][gi][h]: held-out example h under action a's model at grid point gi.
    let mut scores = vec![vec![Vec::new(); g.len()]; actions.len()];
    for f in 0..folds {
        let test: Vec<usize> = (0..order.len())
            .filter(|i| i % folds == f)
            .map(|i| order[i])
            .collect();
        let fit: Vec<usize> = (0..order.len())
            .filter(|i| i % folds != f)
            .map(|i| order[i])
            .collect();
        let first = held.len();
        for (a, name) in actions.iter().enumerate() {
            for e in task.examples(name, &test) {
                let ev = &task.recordings[e.recording].rec.event[e.run.start..=e.run.end];
                held.push(Held {
                    action: a,
                    masks: NS_GRID.iter().map(|&n| occupancy(ev, n)).collect(),
                });
            }
        }
        for (a, name) in actions.iter().enumerate() {
            let exs = task.examples(name, &fit);
            if exs.is_empty() {
                return Err(Error::usage(format!(
                    "task {:?}, action {name:?}: fold {f} leaves no training example; use fewer folds",
                    task.name
                )));
            }
            let evs: Vec<&[bool]> = exs
                .iter()
                .map(|e| &task.recordings[e.recording].rec.event[e.run.start..=e.run.end])
                .collect();
            for (gi, &(n, eps)) in g.iter().enumerate() {
                let psm = Psm::train(&evs, n, eps)?;
                let ni = NS_GRID.iter().position(|&x| x == n).unwrap_or(0);
                for h in &held[first..] {
                    scores[a][gi].push(psm.score_mask(h.masks[ni]));
                }
            }
        }
    }
    let eval = |choice: &[usize]| -> (f64, Vec<f64>) {
        let mut ok = 0usize;
        let mut own = vec![(0.0, 0usize); actions.len()];
        for (h, ex) in held.iter().enumerate() {
            let mut best = (f64::NEG_INFINITY, usize::MAX);
            for a in 0..actions.len() {
                let s = scores[a][choice[a]][h];
                if s > best.0 {
                    best = (s, a);
                }
            }
            ok += (best.1 == ex.action) as usize;
            let a = ex.action;
            own[a].0 += scores[a][choice[a]][h] / g[choice[a]].0 as f64;
            own[a].1 += 1;
        }
        (
            ok as f64 / held.len().max(1) as f64,
            own.iter().map(|(s, n)| s / (*n).max(1) as f64).collect(),
        )
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut choice = vec![def; actions.len()];
    let (default_accuracy, def_ll) = eval(&choice);
    for _sweep in 0..2 {
        for a in 0..actions.len() {
            let mut best: Option<(f64, f64, f64, usize)> = None;
            for gi in 0..g.len() {
                let mut c = choice.clone();
                c[a] = gi;
                let (acc, ll) = eval(&c);
                // Distance from the defaults in grid steps: the last tie-break.
                let ni = NS_GRID.iter().position(|&x| x == g[gi].0).unwrap_or(0) as f64;
                let ei = EPS_GRID.iter().position(|&x| x == g[gi].1).unwrap_or(0) as f64;
                let dist = (ni - 2.0).abs() + (ei - 1.0).abs();
                let key = (acc, ll[a], -dist, gi);
                // Strictly better only: the first of equal keys is kept.
                let better = best.is_none_or(|b| (key.0, key.1, key.2) > (b.0, b.1, b.2));
                if better {
                    best = Some(key);
                }
            }
            if let Some(b) = best {
                choice[a] = b.3;
            }
        }
    }
    let (tuned_accuracy, tuned_ll) = eval(&choice);
    Ok(TaskTuning {
        task: task.name.clone(),
        folds,
        held_out_examples: held.len(),
        choices: actions
            .iter()
            .zip(&choice)
            .map(|(a, &gi)| Choice {
                action: a.clone(),
                states: g[gi].0,
                epsilon: g[gi].1,
            })
            .collect(),
        default_accuracy,
        tuned_accuracy,
        default_loglik_per_bin: mean(&def_ll),
        tuned_loglik_per_bin: mean(&tuned_ll),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::dataset::NamedRecording;
    use crate::data::recording::Recording;

    /// A task whose two actions differ only in *where* their single event falls: "a" early,
    /// "b" late. Coarse grids cannot tell them apart as well as fine ones.
    fn toy_task() -> Task {
        let mut recordings = Vec::new();
        let mut rng = Rng::new(5);
        for r in 0..8 {
            let n = 60;
            let mut labels: Vec<Option<&str>> = vec![None; n];
            let mut ev = vec![false; n];
            for k in 5..25 {
                labels[k] = Some("a");
            }
            for k in 30..50 {
                labels[k] = Some("b");
            }
            ev[5 + 2 + rng.below(2) as usize] = true;
            ev[30 + 17 - rng.below(2) as usize] = true;
            if r % 3 == 0 {
                ev[30 + 10] = true;
            }
            let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.03).collect();
            let xyz = vec![[0.0; 3]; n];
            recordings.push(NamedRecording {
                name: format!("r{r}"),
                path: format!("r{r}.csv").into(),
                rec: Recording::new(t, ev, xyz, &labels).unwrap(),
            });
        }
        Task {
            name: "toy".into(),
            recordings,
        }
    }

    #[test]
    fn tuning_never_loses_to_the_defaults_and_is_seeded() {
        let task = toy_task();
        let all: Vec<usize> = (0..8).collect();
        let t = tune_task(&task, &all, 1, 4).unwrap();
        assert_eq!(t.choices.len(), 2);
        assert!(t.tuned_accuracy >= t.default_accuracy);
        assert_eq!(t.held_out_examples, 16);
        for c in &t.choices {
            assert!(NS_GRID.contains(&c.states) && EPS_GRID.contains(&c.epsilon));
        }
        let again = tune_task(&task, &all, 1, 4).unwrap();
        assert_eq!(again.choices, t.choices);
        assert!(tune_task(&task, &[0], 1, 4).is_err());
    }
}
