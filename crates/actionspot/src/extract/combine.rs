//! The combined candidate score, its weights and the rejection threshold, fitted by
//! cross-validation on the training recordings only.
//!
//! Score of a window for an action (`pool::combined`): `w_mean` times the mean PHMM
//! log-likelihood per sample, plus `w_raw` times the raw PHMM log-likelihood over the typical
//! length, plus `w_psm` times the PSM score (Eq. 15), plus `w_dur` times the ln log-normal
//! duration prior, plus `w_chan` times the channel score (`model::channels`; 0 and not
//! searched for models without channels). The weights maximise the mean IoU
//! of the best window on held-out training recordings (seeded random search, then coordinate
//! refinement). The threshold, the score an occurrence must reach, maximises the F1 of
//! `extract --all` detections (IoU >= 0.5) on the same held-out recordings; Section 2.3's rule
//! (the lowest score of a held-out true occurrence) is reported beside it.

use crate::backend::search::interval_iou;
use crate::data::recording::Run;
use crate::extract::pool::{combined, Features, NUM_FEATURES};
use crate::model::{ActionModel, Weights};
use crate::rng::Rng;

/// Used when a model carries no calibration.
pub const DEFAULT_WEIGHTS: Weights = Weights {
    phmm_mean: 1.0,
    phmm_raw: 0.0,
    psm: 0.1,
    duration: 0.5,
    channels: 0.0,
};

/// IoU at which a detection counts as a hit.
pub const HIT_IOU: f64 = 0.5;

/// One held-out (recording, action): its pool and the true occurrences.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Every scored window the model's pool held on the recording.
    pub pool: Vec<Features>,
    /// The true occurrences of the action in it.
    pub truth: Vec<Run>,
    /// Length of the recording.
    pub t: usize,
}

/// Best IoU of a window with any true occurrence (0 when there is none).
pub fn best_iou(f: &Features, truth: &[Run]) -> f64 {
    truth
        .iter()
        .map(|r| interval_iou(f.start, f.end, r.start, r.end))
        .fold(0.0, f64::max)
}

/// Index of the highest combined score (ties: the earlier window).
pub fn best_index(pool: &[Features], w: &Weights, model: &ActionModel) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, f) in pool.iter().enumerate() {
        let s = combined(w, f, model);
        if best.is_none_or(|(_, b)| s > b) {
            best = Some((i, s));
        }
    }
    best.map(|(i, _)| i)
}

type Prepared = (Vec<[f64; NUM_FEATURES]>, Vec<f64>);

fn objective(samples: &[Prepared], w: &Weights) -> f64 {
    let mut total = 0.0;
    for (feats, ious) in samples {
        let mut best = (f64::NEG_INFINITY, 0.0);
        for (f, &iou) in feats.iter().zip(ious) {
            let s = crate::extract::pool::weighted_sum(w, f);
            if s > best.0 {
                best = (s, iou);
            }
        }
        total += best.1;
    }
    total / samples.len().max(1) as f64
}

/// Fit the weights on held-out samples; returns them and the mean IoU they reach.
pub fn fit_weights(samples: &[Sample], model: &ActionModel, seed: u64) -> (Weights, f64) {
    // Precompute per-window feature vectors and IoUs; samples without truth carry no signal.
    let prepared: Vec<Prepared> = samples
        .iter()
        .filter(|s| !s.truth.is_empty() && !s.pool.is_empty())
        .map(|s| {
            let feats = s
                .pool
                .iter()
                .map(|f| crate::extract::pool::feature_vector(f, model))
                .collect();
            let ious = s.pool.iter().map(|f| best_iou(f, &s.truth)).collect();
            (feats, ious)
        })
        .collect();
    if prepared.is_empty() {
        return (DEFAULT_WEIGHTS, 0.0);
    }
    let mut rng = Rng::new(seed);
    let mut best = (DEFAULT_WEIGHTS, objective(&prepared, &DEFAULT_WEIGHTS));
    let consider = |w: Weights, best: &mut (Weights, f64)| {
        let v = objective(&prepared, &w);
        if v > best.1 {
            *best = (w, v);
        }
    };
    // The channel weight is searched only for models with channels (0 otherwise): models
    // without channels draw exactly the random numbers they drew before it existed.
    let channels = model.channels.is_some();
    for _ in 0..300 {
        let mut w = Weights {
            phmm_mean: rng.uniform(),
            phmm_raw: rng.uniform() * rng.uniform(),
            psm: 0.5 * rng.uniform() * rng.uniform(),
            duration: 3.0 * rng.uniform() * rng.uniform(),
            channels: 0.0,
        };
        if channels {
            w.channels = 0.5 * rng.uniform() * rng.uniform();
        }
        consider(w, &mut best);
    }
    // Coordinate refinement around the best point.
    for _ in 0..4 {
        for coord in 0..if channels { 5 } else { 4 } {
            for f in [0.0, 0.5, 0.8, 1.25, 2.0] {
                let mut w = best.0;
                let c = match coord {
                    0 => &mut w.phmm_mean,
                    1 => &mut w.phmm_raw,
                    2 => &mut w.psm,
                    3 => &mut w.duration,
                    _ => &mut w.channels,
                };
                *c = if f == 0.0 {
                    0.0
                } else {
                    (*c * f).max(1e-3 * f)
                };
                consider(w, &mut best);
            }
        }
    }
    best
}

/// Non-overlapping occurrences in decreasing combined score (greedy), at most `limit`.
pub fn occurrences(
    pool: &[Features],
    w: &Weights,
    model: &ActionModel,
    threshold: f64,
    limit: usize,
) -> Vec<(Features, f64)> {
    let mut ranked: Vec<(Features, f64)> =
        pool.iter().map(|f| (*f, combined(w, f, model))).collect();
    ranked.sort_by(|a, b| {
        b.1.total_cmp(&a.1)
            .then(a.0.start.cmp(&b.0.start))
            .then(a.0.end.cmp(&b.0.end))
    });
    let mut kept: Vec<(Features, f64)> = Vec::new();
    // Kept windows by start: disjoint, so the only one that can overlap [a, b] is the last
    // one starting at or before b (O(log n) per window on long observations).
    let mut taken: std::collections::BTreeMap<usize, usize> = Default::default();
    for (f, s) in ranked {
        if s < threshold || kept.len() >= limit {
            break;
        }
        let free = taken
            .range(..=f.end)
            .next_back()
            .is_none_or(|(_, &end)| end < f.start);
        if free {
            taken.insert(f.start, f.end);
            kept.push((f, s));
        }
    }
    kept
}

/// Hits, false alarms and misses of detections against true occurrences (one-to-one, in
/// detection order, hit at IoU >= `HIT_IOU`).
pub fn match_detections(detections: &[(usize, usize)], truth: &[Run]) -> (usize, usize, usize) {
    let mut used = vec![false; truth.len()];
    let mut hits = 0;
    for &(a, b) in detections {
        let best = truth
            .iter()
            .enumerate()
            .filter(|(i, _)| !used[*i])
            .map(|(i, r)| (i, interval_iou(a, b, r.start, r.end)))
            .max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((i, iou)) = best {
            if iou >= HIT_IOU {
                used[i] = true;
                hits += 1;
            }
        }
    }
    (hits, detections.len() - hits, truth.len() - hits)
}

/// Threshold maximising F1 of greedy detections on held-out samples, and the rule's text.
pub fn fit_threshold(samples: &[Sample], w: &Weights, model: &ActionModel) -> (f64, String) {
    fit_threshold_normed(samples, w, model, None)
}

/// `fit_threshold` on each sample's combined scores mapped by `norm(k, score)` for sample k
/// (`extract::norm`'s per-recording normalisation, which this module does not know; None: the
/// scores as they are).
pub fn fit_threshold_normed(
    samples: &[Sample],
    w: &Weights,
    model: &ActionModel,
    norm: Option<&dyn Fn(usize, f64) -> f64>,
) -> (f64, String) {
    const LIMIT: usize = 16;
    let at = |k: usize, s: f64| norm.map_or(s, |f| f(k, s));
    let lists: Vec<Vec<(Features, f64)>> = samples
        .iter()
        .enumerate()
        .map(|(k, s)| {
            occurrences(&s.pool, w, model, f64::NEG_INFINITY, LIMIT)
                .into_iter()
                .map(|(f, v)| (f, at(k, v)))
                .collect()
        })
        .collect();
    // Section 2.3: the lowest score of a held-out true occurrence (its best-matching window).
    let lowest_true = samples
        .iter()
        .enumerate()
        .filter_map(|(k, s)| {
            s.truth
                .iter()
                .filter_map(|r| {
                    s.pool
                        .iter()
                        .filter(|f| interval_iou(f.start, f.end, r.start, r.end) >= HIT_IOU)
                        .map(|f| at(k, combined(w, f, model)))
                        .reduce(f64::max)
                })
                .reduce(f64::min)
        })
        .reduce(f64::min);
    let mut cuts: Vec<f64> = lists.iter().flatten().map(|(_, s)| *s).collect();
    cuts.sort_by(|a, b| b.total_cmp(a));
    cuts.dedup();
    let mut best = (f64::INFINITY, -1.0);
    for &tau in &cuts {
        let (mut h, mut fa, mut mi) = (0, 0, 0);
        for (list, s) in lists.iter().zip(samples) {
            let det: Vec<(usize, usize)> = list
                .iter()
                .filter(|(_, sc)| *sc >= tau)
                .map(|(f, _)| (f.start, f.end))
                .collect();
            let (x, y, z) = match_detections(&det, &s.truth);
            h += x;
            fa += y;
            mi += z;
        }
        let f1 = 2.0 * h as f64 / (2 * h + fa + mi).max(1) as f64;
        if f1 > best.1 {
            best = (tau, f1);
        }
    }
    if !best.0.is_finite() {
        let tau = lowest_true.unwrap_or(0.0);
        return (
            tau,
            format!("no held-out detections; lowest held-out true occurrence {tau:.4}"),
        );
    }
    let rule = format!(
        "max F1 of extract --all on held-out training recordings{} (F1 {:.3}); Section 2.3's lowest held-out true occurrence: {}",
        if norm.is_some() { ", scores normalised per recording" } else { "" },
        best.1,
        lowest_true.map_or("none".into(), |v| format!("{v:.4}"))
    );
    (best.0, rule)
}

/// Task decoding's segment value `a * score + b` before the task offset: the score's margin
/// over the threshold in units of the spread of held-out true occurrences' scores, so the
/// actions of a task contribute on one scale.
pub fn fit_decode_value(
    samples: &[Sample],
    w: &Weights,
    model: &ActionModel,
    tau: f64,
) -> [f64; 2] {
    let trues: Vec<f64> = samples
        .iter()
        .flat_map(|s| {
            s.truth.iter().filter_map(|r| {
                s.pool
                    .iter()
                    .filter(|f| interval_iou(f.start, f.end, r.start, r.end) >= HIT_IOU)
                    .map(|f| combined(w, f, model))
                    .reduce(f64::max)
            })
        })
        .collect();
    let n = trues.len() as f64;
    let spread = if trues.len() >= 2 {
        let mean = trues.iter().sum::<f64>() / n;
        (trues.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        1.0
    };
    let spread = if spread.is_finite() && spread > 1e-6 {
        spread
    } else {
        1.0
    };
    [1.0 / spread, -tau / spread]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matching_is_one_to_one_at_half_iou() {
        let truth = [Run { start: 10, end: 19 }, Run { start: 40, end: 49 }];
        // [12, 21]: IoU 8/12 hit; [10, 19] again: truth already used -> false alarm;
        // [60, 70]: false alarm; second truth missed.
        assert_eq!(
            match_detections(&[(12, 21), (10, 19), (60, 70)], &truth),
            (1, 2, 1)
        );
        assert_eq!(match_detections(&[], &truth), (0, 0, 2));
    }
}

#[cfg(test)]
mod fit_tests {
    use super::*;

    fn f(start: usize, end: usize, mean: f64, prior: f64) -> Features {
        Features {
            start,
            end,
            psm: -5.0,
            phmm_raw: mean * (end - start + 1) as f64,
            phmm_mean: mean,
            log_prior: prior,
            channels: 0.0,
        }
    }

    fn model() -> ActionModel {
        let file: crate::model::ModelFile = serde_json::from_str(&tiny_model_json()).unwrap();
        file.check().unwrap()
    }

    fn tiny_model_json() -> String {
        serde_json::json!({
            "format": "actionspot.model.v1", "task": "t", "action": "a",
            "length": {"min": 5, "max": 40},
            "psm": {"states": 2, "epsilon": 0.01, "p_event": [0.5, 0.5]},
            "phmm": {"states": 1, "dim": 3, "param_dim": 3, "theta": "mean_xyz",
                     "initial": [1.0], "transition": [[1.0]],
                     "w": [[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]],
                     "b": [[0.0, 0.0, 0.0]],
                     "cov": [[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]]}
        })
        .to_string()
    }

    /// The interval-map overlap test equals the quadratic one it replaced: greedy by score,
    /// a window is kept when it overlaps no kept window (random pools, many exact ties).
    #[test]
    fn occurrences_equal_the_naive_greedy() {
        let m = model();
        let w = DEFAULT_WEIGHTS;
        for seed in 0..40 {
            let mut rng = crate::rng::Rng::new(seed);
            let pool: Vec<Features> = (0..300)
                .map(|_| {
                    let a = rng.below(500) as usize;
                    let len = 5 + rng.below(36) as usize;
                    f(a, a + len - 1, rng.below(4) as f64, -(rng.below(3) as f64))
                })
                .collect();
            let tau = if seed % 2 == 0 {
                f64::NEG_INFINITY
            } else {
                -3.0
            };
            let limit = if seed % 3 == 0 { 7 } else { usize::MAX };
            let mut ranked: Vec<(Features, f64)> =
                pool.iter().map(|p| (*p, combined(&w, p, &m))).collect();
            ranked.sort_by(|a, b| {
                b.1.total_cmp(&a.1)
                    .then(a.0.start.cmp(&b.0.start))
                    .then(a.0.end.cmp(&b.0.end))
            });
            let mut naive: Vec<(Features, f64)> = Vec::new();
            for (p, sc) in ranked {
                if sc < tau || naive.len() >= limit {
                    break;
                }
                if naive
                    .iter()
                    .all(|(k, _)| p.end < k.start || p.start > k.end)
                {
                    naive.push((p, sc));
                }
            }
            assert_eq!(occurrences(&pool, &w, &m, tau, limit), naive, "seed {seed}");
        }
    }

    /// The PHMM mean alone prefers a short wrong window; the duration prior points at the
    /// true one. Fitting must find weights that pick the truth.
    #[test]
    fn fitted_weights_beat_a_misleading_feature() {
        let m = model();
        let samples: Vec<Sample> = (0..6)
            .map(|k| Sample {
                pool: vec![f(100 + k, 110 + k, 3.0, -9.0), f(10, 29, 2.0, -1.0)],
                truth: vec![Run { start: 10, end: 29 }],
                t: 200,
            })
            .collect();
        let only_mean = Weights {
            phmm_mean: 1.0,
            phmm_raw: 0.0,
            psm: 0.0,
            duration: 0.0,
            channels: 0.0,
        };
        assert_eq!(best_index(&samples[0].pool, &only_mean, &m), Some(0));
        let (w, iou) = fit_weights(&samples, &m, 1);
        assert_eq!(iou, 1.0);
        assert_eq!(best_index(&samples[0].pool, &w, &m), Some(1));
        let (tau, rule) = fit_threshold(&samples, &w, &m);
        assert!(rule.contains("F1 1.000"), "{rule}");
        let occ = occurrences(&samples[0].pool, &w, &m, tau, 8);
        assert_eq!(occ.len(), 1);
        assert_eq!((occ[0].0.start, occ[0].0.end), (10, 29));
    }

    /// Only the channel score tells the true window from a decoy: a model with channels
    /// learns a positive `w_chan` and finds the truth; a model without channels keeps
    /// `w_chan` 0 (never searched), whatever the feature holds.
    #[test]
    fn channel_weight_is_fitted_only_for_models_with_channels() {
        let mut m = model();
        let chan = |mut x: Features, c: f64| {
            x.channels = c;
            x
        };
        let samples: Vec<Sample> = (0..6)
            .map(|k| Sample {
                pool: vec![
                    chan(f(100 + k, 119 + k, 2.0, -1.0), -9.0),
                    chan(f(10, 29, 2.0, -1.0), -1.0),
                ],
                truth: vec![Run { start: 10, end: 29 }],
                t: 200,
            })
            .collect();
        let (w, _) = fit_weights(&samples, &m, 3);
        assert_eq!(w.channels, 0.0);
        m.channels = Some(crate::model::channels::ChannelPsms {
            names: vec!["cup".into()],
            psms: vec![m.psm.clone()],
        });
        let (w, iou) = fit_weights(&samples, &m, 3);
        assert!(w.channels > 0.0, "{w:?}");
        assert_eq!(iou, 1.0);
        assert_eq!(best_index(&samples[0].pool, &w, &m), Some(1));
    }

    #[test]
    fn occurrences_never_overlap() {
        let m = model();
        let pool: Vec<Features> = (0..40)
            .map(|k| f(3 * k, 3 * k + 9, (k % 7) as f64, 0.0))
            .collect();
        let occ = occurrences(&pool, &DEFAULT_WEIGHTS, &m, f64::NEG_INFINITY, 100);
        for (i, a) in occ.iter().enumerate() {
            for b in &occ[i + 1..] {
                assert!(a.0.end < b.0.start || b.0.end < a.0.start);
            }
        }
        assert!(occ.windows(2).all(|w| w[0].1 >= w[1].1));
    }
}
