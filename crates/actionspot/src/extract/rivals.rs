//! Rival likelihood ratio: a window is scored by the other tasks' models on the same samples.
//!
//! In mixed work most false alarms of an action lie inside other tasks' recordings (a milk pour
//! looks like a cereal pour to the cereal model's own threshold). The background model asks
//! "is this more the action than generic motion?"; the rival asks "is this more *this* action
//! than the best action of any other task?". Every PHMM is a density of the same samples given
//! the same theta (the window's mean position, Eq. 17), so `phmm_mean - rival_mean` is a
//! per-sample log-likelihood ratio between two explanations of the window, and the verifier
//! (`openworld`) weighs it as one feature.
//!
//! Cost: each distinct window of a pool is scored once by every model of every other task
//! (one batched forward pass per piece of `PIECE` windows, so memory stays bounded).

use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::pool::{self, Features};
use crate::model::ActionModel;

/// Distinct windows scored per batched forward pass.
const PIECE: usize = 1 << 14;

/// Per pool window (`pools[i]` of the caller's model i), the best PHMM mean log-likelihood of
/// any of `group`'s models on the same samples, for the windows `select(i, window)` picks;
/// NaN for the others.
pub fn group_best(
    backend: &dyn Backend,
    rec: &Recording,
    pools: &[Vec<Features>],
    select: impl Fn(usize, &Features) -> bool,
    group: &[&ActionModel],
) -> Result<Vec<Vec<f64>>> {
    let prefix = pool::Prefix::new(rec);
    group_best_held(
        backend,
        &pool::Held::all(rec, &prefix),
        pools,
        select,
        group,
    )
}

/// `group_best` over the samples an observation holds (`pool::Held`: a stream's).
pub fn group_best_held(
    backend: &dyn Backend,
    held: &pool::Held,
    pools: &[Vec<Features>],
    select: impl Fn(usize, &Features) -> bool,
    group: &[&ActionModel],
) -> Result<Vec<Vec<f64>>> {
    let mut spans: Vec<(usize, usize)> = pools
        .iter()
        .enumerate()
        .flat_map(|(i, p)| {
            p.iter()
                .filter(|f| select(i, f))
                .map(|f| (f.start, f.end))
                .collect::<Vec<_>>()
        })
        .collect();
    spans.sort_unstable();
    spans.dedup();
    let mut best = vec![f64::NEG_INFINITY; spans.len()];
    for (piece, out) in spans.chunks(PIECE).zip(best.chunks_mut(PIECE)) {
        if group.is_empty() {
            break;
        }
        let per_model = vec![piece.to_vec(); group.len()];
        for scored in pool::score_held(backend, held, group, &per_model)? {
            for (b, f) in out.iter_mut().zip(&scored) {
                *b = b.max(f.phmm_mean);
            }
        }
    }
    Ok(pools
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p.iter()
                .map(|f| {
                    if !select(i, f) {
                        return f64::NAN;
                    }
                    let k = spans
                        .binary_search(&(f.start, f.end))
                        .expect("every selected span was scored");
                    best[k]
                })
                .collect()
        })
        .collect())
}

/// Fold `other` into `acc`, window by window: the larger value, NaN meaning "no value".
pub fn fold_max(acc: &mut [Vec<f64>], other: &[Vec<f64>]) {
    for (a, o) in acc.iter_mut().zip(other) {
        for (x, y) in a.iter_mut().zip(o) {
            if x.is_nan() || (!y.is_nan() && *y > *x) {
                *x = *y;
            }
        }
    }
}

/// The task names of `models`, in first-seen order.
pub fn tasks(models: &[&ActionModel]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for m in models {
        if !out.contains(&m.task) {
            out.push(m.task.clone());
        }
    }
    out
}

/// Per pool window of `models[i]`: the best mean log-likelihood of any loaded model of another
/// task on the same samples (NaN when only one task is loaded).
pub fn best_rival(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    pools: &[Vec<Features>],
) -> Result<Vec<Vec<f64>>> {
    let prefix = pool::Prefix::new(rec);
    best_rival_held(backend, &pool::Held::all(rec, &prefix), models, pools)
}

/// `best_rival` over the samples an observation holds (`pool::Held`: a stream's).
pub fn best_rival_held(
    backend: &dyn Backend,
    held: &pool::Held,
    models: &[&ActionModel],
    pools: &[Vec<Features>],
) -> Result<Vec<Vec<f64>>> {
    let mut acc: Vec<Vec<f64>> = pools.iter().map(|p| vec![f64::NAN; p.len()]).collect();
    for task in tasks(models) {
        let group: Vec<&ActionModel> = models.iter().copied().filter(|m| m.task == task).collect();
        let vals = group_best_held(backend, held, pools, |i, _| models[i].task != task, &group)?;
        fold_max(&mut acc, &vals);
    }
    Ok(acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::data::dataset::{NamedRecording, Task};

    fn task(name: &str) -> Task {
        let recordings = crate::data::synth::generate(5)
            .into_iter()
            .filter(|r| r.task == name)
            .take(4)
            .map(|r| NamedRecording {
                name: r.name,
                path: "x".into(),
                rec: r.rec,
            })
            .collect();
        Task {
            name: name.into(),
            recordings,
        }
    }

    fn train(t: &Task, action: &str) -> ActionModel {
        let cfg = crate::train::TrainConfig {
            phmm_states: 6,
            ..Default::default()
        };
        crate::train::train_action(t, action, &[0, 1, 2, 3], &cfg)
            .unwrap()
            .0
    }

    #[test]
    fn the_rival_is_the_best_other_task_model_on_the_same_samples() {
        let (milk, cereal) = (task("milk_pouring"), task("cereal_pouring"));
        let (a, b, c) = (
            train(&milk, "grasp"),
            train(&milk, "pour"),
            train(&cereal, "grasp"),
        );
        let rec = milk.recordings[0].rec.clone();
        let models = [&a, &b, &c];
        let wins = vec![
            vec![(3usize, 30usize), (10, 60)],
            vec![(0, 25)],
            vec![(5, 40)],
        ];
        let pools = pool::score_windows(&Cpu, &rec, &models, &wins).unwrap();
        let r = best_rival(&Cpu, &rec, &models, &pools).unwrap();
        // Brute force: every other task's model scored directly on each window.
        for (i, p) in pools.iter().enumerate() {
            for (k, f) in p.iter().enumerate() {
                let mut want = f64::NAN;
                for m in models.iter() {
                    if m.task == models[i].task {
                        continue;
                    }
                    let s = pool::score_windows(&Cpu, &rec, &[m], &[vec![(f.start, f.end)]])
                        .unwrap()[0][0]
                        .phmm_mean;
                    if want.is_nan() || s > want {
                        want = s;
                    }
                }
                if want.is_nan() {
                    assert!(r[i][k].is_nan(), "model {i} window {k}: no rival expected");
                } else {
                    assert!((r[i][k] - want).abs() <= 1e-12 * want.abs().max(1.0));
                }
            }
        }
    }

    #[test]
    fn fold_max_keeps_the_larger_value_and_fills_gaps() {
        let mut acc = vec![vec![f64::NAN, 1.0, 3.0]];
        fold_max(&mut acc, &[vec![2.0, f64::NAN, 4.0]]);
        assert_eq!(acc, vec![vec![2.0, 1.0, 4.0]]);
    }
}
