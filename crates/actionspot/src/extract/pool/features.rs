//! One scored window of a pool, and the combined score over its features.

use crate::model::{ActionModel, Weights};
use serde::Serialize;

/// One scored window of a pool.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Features {
    pub start: usize,
    pub end: usize,
    pub psm: f64,
    pub phmm_raw: f64,
    pub phmm_mean: f64,
    pub log_prior: f64,
    /// Channel score (`model::channels`): 0 for models or recordings without channels, and
    /// then not written, so detections of data without channels are as before.
    #[serde(skip_serializing_if = "is_zero")]
    pub channels: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Features {
    pub fn len(&self) -> usize {
        self.end - self.start + 1
    }
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// The combined score (see `combine`): a weighted sum of the features, the raw log-likelihood
/// scaled by the action's typical length so all terms are per-action comparable.
///
/// A window the PHMM cannot produce has log-likelihood -inf; a feature with weight 0 then
/// contributes 0, not NaN (0 * -inf), and the score is never NaN: a NaN would rank above every
/// number under `total_cmp` and pass every threshold.
pub fn combined(w: &Weights, f: &Features, model: &ActionModel) -> f64 {
    weighted_sum(w, &feature_vector(f, model))
}

/// Number of features of the combined score.
pub const NUM_FEATURES: usize = 5;

/// The features in the order of `weighted_sum`: mean and scaled raw PHMM log-likelihood, PSM
/// score, log duration prior, channel score.
pub fn feature_vector(f: &Features, model: &ActionModel) -> [f64; NUM_FEATURES] {
    let typical = model.duration.log_mean.exp();
    [
        f.phmm_mean,
        f.phmm_raw / typical,
        f.psm,
        f.log_prior,
        f.channels,
    ]
}

/// `w . x`, where a zero weight ignores its feature (even -inf) and NaN becomes -inf.
pub fn weighted_sum(w: &Weights, x: &[f64; NUM_FEATURES]) -> f64 {
    let v = [w.phmm_mean, w.phmm_raw, w.psm, w.duration, w.channels];
    let s: f64 = v
        .iter()
        .zip(x)
        .map(|(&w, &x)| if w == 0.0 { 0.0 } else { w * x })
        .sum();
    if s.is_nan() {
        f64::NEG_INFINITY
    } else {
        s
    }
}
