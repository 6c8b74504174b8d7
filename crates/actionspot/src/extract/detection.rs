//! [`Detection`]: one found occurrence of an action, the one answer type of every method
//! (`Method`), offline and live, in the CLI's tables and JSON and in Python.

use crate::error::{Error, Result};
use serde::Serialize;

/// One found occurrence of an action: the same type for every method.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Detection {
    /// The model's task.
    pub task: String,
    /// The model's action.
    pub action: String,
    /// Index of the model in [`Extractor::models`](crate::extract::Extractor::models).
    pub model: usize,
    /// First sample.
    pub start: usize,
    /// Last sample (inclusive).
    pub end: usize,
    /// The recording's `t` at `start`, in seconds.
    pub start_s: f64,
    /// The recording's `t` at `end`, in seconds.
    pub end_s: f64,
    /// PSM score (Eq. 15) of the window.
    pub psm_score: f64,
    /// ln P(window) under the PHMM.
    pub phmm_score: f64,
    /// `phmm_score` divided by the window's length: comparable across lengths.
    pub phmm_mean: f64,
    /// Channel score (`model::channels`) for models with event channels; absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub channel_score: Option<f64>,
    /// The calibrated combined score (`combined`, `all`, `decode`).
    pub score: Option<f64>,
    /// `score` minus the model's threshold: how far the window is from being rejected (for
    /// `open` and `joint`: the verifier's log-odds over its acceptance level).
    pub margin: Option<f64>,
    /// Whether the method accepts the window as an occurrence. Methods without a threshold
    /// (the paper's, `psm_only`, `diverse`) always answer one window per model and accept it.
    pub accepted: bool,
    /// `joint` only: the calibrated probability that the detection is a true occurrence
    /// (`openworld::confidence`, fitted on the training recordings' joint decoding; absent
    /// for other methods and for model files calibrated before it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
}

/// One class per sample of a recording of `len` samples from its accepted detections
/// (`extract --frames`): the model index of the detection covering the sample, None for
/// background; where detections overlap, the larger margin (then score) wins. Label a class
/// with `data::mixed::label(task, action)`.
pub fn labels_per_frame(detections: &[Detection], len: usize) -> Vec<Option<usize>> {
    crate::metrics::frame_classes(
        len,
        detections.iter().filter(|d| d.accepted).map(|d| {
            (
                d.model,
                d.start,
                d.end,
                d.margin.or(d.score).unwrap_or(d.phmm_score),
            )
        }),
    )
}

impl Detection {
    /// Refuse a detection holding a non-finite number: model and recording ranges
    /// (`model::limits`, `recording::MAX_ABS_COORD`) keep every score finite, and this is the
    /// last line of defence, so no command prints `null`, `inf` or `NaN` as a score.
    pub(crate) fn check_finite(&self) -> Result<()> {
        let numbers = [
            ("start_s", Some(self.start_s)),
            ("end_s", Some(self.end_s)),
            ("psm_score", Some(self.psm_score)),
            ("phmm_score", Some(self.phmm_score)),
            ("phmm_mean", Some(self.phmm_mean)),
            ("channel_score", self.channel_score),
            ("score", self.score),
            ("margin", self.margin),
        ];
        match numbers
            .iter()
            .find(|(_, v)| v.is_some_and(|v| !v.is_finite()))
        {
            None => Ok(()),
            Some((what, _)) => Err(Error::usage(format!(
                "model {}/{} gives a non-finite {what} for samples {}..={}: the model or the \
                 recording lies outside the ranges that keep scores finite (docs/hostile.md)",
                self.task, self.action, self.start, self.end
            ))),
        }
    }
}
