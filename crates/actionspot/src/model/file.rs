//! The model file: one JSON document per action, `<models>/<task>/<action>.json`.
//!
//! [`ModelFile`] is the unchecked, serde-shaped document; [`ActionModel`] is the validated
//! model (linfa's params/checked split): `ModelFile::check` is the only way from one to the
//! other, so an invalid model cannot reach the search.

use crate::error::{Error, Result};
use crate::model::limits::{
    fail, Fail, MAX_ABS_B, MAX_ABS_CALIBRATION, MAX_ABS_LOG_MEAN, MAX_ABS_W, MAX_ACTION_LEN,
    MAX_LOG_SD, MAX_PHMM_STATES, MIN_LOG_SD,
};
use crate::model::phmm::Phmm;
use crate::model::psm::Psm;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The format string a model file must carry.
pub const FORMAT: &str = "actionspot.model.v1";
/// Model files are small (a 50-state PHMM is ~40 kB); refuse anything absurd before parsing.
pub const MAX_MODEL_BYTES: u64 = 64 << 20;

/// Length bounds of the search, in samples.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LengthBounds {
    /// Shortest window.
    pub min: usize,
    /// Longest window.
    pub max: usize,
}

/// The PSM as stored.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PsmFile {
    /// Phase bins (Ns).
    pub states: usize,
    /// The clamp eps.
    pub epsilon: f64,
    /// P(event in bin i), stored clamped.
    pub p_event: Vec<f64>,
}

/// The PHMM as stored.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PhmmFile {
    /// Number of states.
    pub states: usize,
    /// Observation dimension (3).
    pub dim: usize,
    /// Parameter dimension (3).
    pub param_dim: usize,
    /// What theta is (`mean_xyz`).
    pub theta: String,
    /// Initial state distribution.
    pub initial: Vec<f64>,
    /// Transition matrix rows.
    pub transition: Vec<Vec<f64>>,
    /// `W` per state (dim x param_dim).
    pub w: Vec<Vec<Vec<f64>>>,
    /// `b` per state.
    pub b: Vec<Vec<f64>>,
    /// Covariance per state (dim x dim).
    pub cov: Vec<Vec<Vec<f64>>>,
}

/// Log-normal duration prior of the action (samples), from the training examples. Optional in
/// the file: models without it get one derived from `length`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Duration {
    /// Mean of ln(length in samples).
    pub log_mean: f64,
    /// Standard deviation of ln(length).
    pub log_sd: f64,
}

impl Duration {
    /// ln of the log-normal density of a length `n` (samples).
    pub fn log_prior(&self, n: usize) -> f64 {
        let x = (n as f64).ln();
        let z = (x - self.log_mean) / self.log_sd;
        -0.5 * z * z - self.log_sd.ln() - x - 0.918_938_533_204_672_8
    }

    /// Fallback for models without a stored prior: the trainer's bounds are
    /// [0.5 * shortest, 1.5 * longest], so shortest..longest spans about +-2 sd.
    pub fn from_bounds(min_len: usize, max_len: usize) -> Duration {
        let lo = (2.0 * min_len as f64).ln();
        let hi = (max_len as f64 / 1.5).max(2.0 * min_len as f64 + 1.0).ln();
        Duration {
            log_mean: 0.5 * (lo + hi),
            log_sd: ((hi - lo) / 4.0).max(0.05),
        }
    }
}

/// Weights of the combined candidate score (see `combine`).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// On the PHMM mean log-likelihood per sample.
    pub phmm_mean: f64,
    /// On the raw PHMM log-likelihood divided by the median training length.
    pub phmm_raw: f64,
    /// On the PSM score (Eq. 15).
    pub psm: f64,
    /// On the log duration prior.
    pub duration: f64,
    /// On the channel score (`model::channels`); absent in the file (0) for models without
    /// channels, so their files and scores are as before.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub channels: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// What the calibration on the training recordings chose for this action. Optional in the
/// file: models without it use the defaults of `combine`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Position of the action in its task's sequence (the order seen in training).
    pub order: usize,
    /// Weights of the combined score's features.
    pub weights: Weights,
    /// Combined score an occurrence must reach (`extract --all`, task decoding).
    pub threshold: f64,
    /// How the threshold was set, for the user.
    pub threshold_rule: String,
    /// Task decoding's segment value `a * score + b`: the margin over the threshold in units
    /// of the spread of held-out true occurrences' scores, minus the task's "no action" offset
    /// (tuned on held-out recordings), so a segment is worth adding when positive.
    pub decode_value: [f64; 2],
    /// Task decoding's cost of starting the task again after its last action (tuned with the
    /// offset on held-out recordings; the same for every action of a task).
    pub restart_cost: f64,
    /// Open-world calibration (verifier fitted with negatives, background model); absent in
    /// models calibrated on their own task only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub open_world: Option<crate::model::open::OpenWorld>,
    /// `train --score-norm`: the threshold of `extract --all` on the combined score normalised
    /// over the observation's candidates (`extract::norm`), in place of `threshold`; absent
    /// otherwise (files from before, default training).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub norm_threshold: Option<f64>,
}

impl Calibration {
    /// Every number the per-recording calibration holds (weights, threshold, decode value,
    /// restart cost, normalised threshold): what loading and the limits check for finiteness and range.
    pub fn numbers(&self) -> [f64; 10] {
        let w = self.weights;
        [
            w.phmm_mean,
            w.phmm_raw,
            w.psm,
            w.duration,
            w.channels,
            self.threshold,
            self.decode_value[0],
            self.decode_value[1],
            self.restart_cost,
            self.norm_threshold.unwrap_or(0.0),
        ]
    }
}

/// How the model was trained beyond the paper (issue 11): PHMM regularisation and training
/// augmentation. Optional in the file: absent means the paper's training (every model file
/// written before these options existed).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Training {
    #[serde(
        default,
        skip_serializing_if = "crate::model::regularise::Regularisation::is_none"
    )]
    /// PHMM regularisation used (absent: none).
    pub regularisation: crate::model::regularise::Regularisation,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// Augmentation of the training recordings (absent: none).
    pub augment: Option<crate::data::augment::Augment>,
}

/// One channel PSM (`model::channels`): the action PSM's bins and epsilon, its own p_event.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChannelPsmFile {
    /// The channel's name.
    pub name: String,
    /// P(event of this channel in bin i).
    pub p_event: Vec<f64>,
}

/// One model file as written on disk (`<models>/<task>/<action>.json`); [`ModelFile::check`]
/// turns it into an [`ActionModel`].
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// Must be [`FORMAT`].
    pub format: String,
    /// The task's name.
    pub task: String,
    /// The action's name (a label value).
    pub action: String,
    /// Default search length bounds.
    pub length: LengthBounds,
    /// The PSM.
    pub psm: PsmFile,
    /// The PHMM.
    pub phmm: PhmmFile,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// Log-normal duration prior (absent: derived from `length`).
    pub duration: Option<Duration>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// What calibration chose (absent: defaults).
    pub calibration: Option<Calibration>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// How it was trained, where that differs from the paper.
    pub training: Option<Training>,
    /// Per-channel PSMs, for data with event channels (absent otherwise: older files load).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Vec<ChannelPsmFile>>,
}

/// A validated action model: PSM, PHMM and the default search length bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionModel {
    /// The task's name.
    pub task: String,
    /// The action's name.
    pub action: String,
    /// Shortest search window.
    pub min_len: usize,
    /// Longest search window.
    pub max_len: usize,
    /// The PSM.
    pub psm: Psm,
    /// The PHMM.
    pub phmm: Phmm,
    /// Duration prior.
    pub duration: Duration,
    /// Calibrated values (absent: defaults).
    pub calibration: Option<Calibration>,
    /// How it was trained, where that differs from the paper (recorded, not used in search).
    pub training: Option<Training>,
    /// Per-channel PSMs (rescoring only, never the search), where training had channels.
    pub channels: Option<crate::model::channels::ChannelPsms>,
}

fn shape3<const N: usize>(v: &[f64], what: &str) -> std::result::Result<[f64; N], String> {
    v.try_into()
        .map_err(|_| format!("{what} has {} entries, expected {N}", v.len()))
}

fn matrix3(v: &[Vec<f64>], what: &str) -> std::result::Result<[[f64; 3]; 3], String> {
    if v.len() != 3 {
        return Err(format!("{what} has {} rows, expected 3", v.len()));
    }
    Ok([
        shape3(&v[0], &format!("{what}[0]"))?,
        shape3(&v[1], &format!("{what}[1]"))?,
        shape3(&v[2], &format!("{what}[2]"))?,
    ])
}

impl ModelFile {
    /// Validate everything; the error names the field.
    pub fn check(self) -> std::result::Result<ActionModel, (String, String)> {
        let fail = |field: &str, msg: String| (field.to_string(), msg);
        if self.format != FORMAT {
            return Err(fail(
                "format",
                format!(
                    "unsupported model format {}, expected {FORMAT:?}",
                    crate::error::excerpt(&self.format)
                ),
            ));
        }
        if self.task.is_empty() || self.action.is_empty() {
            return Err(fail("action", "task and action must be non-empty".into()));
        }
        check_limits(&self)?;
        let LengthBounds { min, max } = self.length;
        if min < 2 || max < min {
            return Err(fail(
                "length",
                format!("need 2 <= min <= max, found min {min}, max {max}"),
            ));
        }
        if self.psm.states != self.psm.p_event.len() {
            return Err(fail(
                "psm.p_event",
                format!(
                    "has {} entries, psm.states is {}",
                    self.psm.p_event.len(),
                    self.psm.states
                ),
            ));
        }
        let psm =
            Psm::new(self.psm.epsilon, self.psm.p_event).map_err(|e| fail("psm", e.to_string()))?;
        let p = self.phmm;
        if p.dim != 3 || p.param_dim != 3 {
            return Err(fail(
                "phmm.dim",
                format!(
                    "dim and param_dim must be 3, found {} and {}",
                    p.dim, p.param_dim
                ),
            ));
        }
        if p.theta != "mean_xyz" {
            return Err(fail(
                "phmm.theta",
                format!(
                    "unsupported theta {}, expected \"mean_xyz\"",
                    crate::error::excerpt(&p.theta)
                ),
            ));
        }
        if p.initial.len() != p.states {
            return Err(fail(
                "phmm.initial",
                format!(
                    "has {} entries, phmm.states is {}",
                    p.initial.len(),
                    p.states
                ),
            ));
        }
        let w =
            p.w.iter()
                .enumerate()
                .map(|(i, m)| matrix3(m, &format!("w[{i}]")))
                .collect::<std::result::Result<Vec<_>, _>>()
                .map_err(|m| fail("phmm.w", m))?;
        let b =
            p.b.iter()
                .enumerate()
                .map(|(i, v)| shape3::<3>(v, &format!("b[{i}]")))
                .collect::<std::result::Result<Vec<_>, _>>()
                .map_err(|m| fail("phmm.b", m))?;
        let cov = p
            .cov
            .iter()
            .enumerate()
            .map(|(i, m)| matrix3(m, &format!("cov[{i}]")))
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|m| fail("phmm.cov", m))?;
        let phmm = Phmm::new(p.initial, p.transition, w, b, cov)
            .map_err(|e| fail("phmm", e.to_string()))?;
        super::limits::check_phmm(&phmm)?;
        let duration = match self.duration {
            Some(d) if d.log_mean.is_finite() && d.log_sd.is_finite() && d.log_sd > 0.0 => d,
            Some(d) => {
                return Err(fail(
                    "duration",
                    format!("log_mean must be finite and log_sd > 0, found {d:?}"),
                ))
            }
            None => Duration::from_bounds(min, max),
        };
        if let Some(c) = &self.calibration {
            if c.numbers().iter().any(|v| !v.is_finite()) {
                return Err(fail(
                    "calibration",
                    "weights and threshold must be finite".into(),
                ));
            }
            if let Some(o) = &c.open_world {
                o.check()
                    .map_err(|e| fail("calibration.open_world", e.to_string()))?;
            }
        }
        if let Some(t) = &self.training {
            use crate::params::ParamGuard;
            t.regularisation
                .check_ref()
                .map_err(|e| fail("training.regularisation", e.to_string()))?;
            if let Some(a) = &t.augment {
                a.check_ref()
                    .map_err(|e| fail("training.augment", e.to_string()))?;
            }
        }
        let channels = match self.channels {
            None => None,
            Some(list) => Some(check_channels(list, &psm).map_err(|m| fail("channels", m))?),
        };
        Ok(ActionModel {
            task: self.task,
            action: self.action,
            min_len: min,
            max_len: max,
            psm,
            phmm,
            duration,
            calibration: self.calibration,
            training: self.training,
            channels,
        })
    }
}

/// The checks against `model::limits` that need no model built: names, sizes and ranges. Run
/// before anything is built from the file, so an oversized model costs nothing. They live here,
/// beside the file they read, so `limits` (the bounds) needs nothing from this module.
fn check_limits(f: &ModelFile) -> std::result::Result<(), Fail> {
    for (field, name) in [("task", &f.task), ("action", &f.action)] {
        if let Some(p) = crate::names::problem(name) {
            return Err(fail(field, p));
        }
    }
    if f.length.max > MAX_ACTION_LEN {
        return Err(fail(
            "length",
            format!(
                "max {} is above the {MAX_ACTION_LEN} samples an action may last",
                f.length.max
            ),
        ));
    }
    let p = &f.phmm;
    let s = p.states.max(p.initial.len()).max(p.transition.len());
    if s > MAX_PHMM_STATES {
        return Err(fail(
            "phmm.states",
            format!("{s} states, above the {MAX_PHMM_STATES} a model may hold"),
        ));
    }
    for (i, w) in p.w.iter().enumerate() {
        if w.iter().flatten().any(|v| v.abs() > MAX_ABS_W) {
            return Err(fail(
                "phmm.w",
                format!("w[{i}] has an entry beyond +-{MAX_ABS_W:e}"),
            ));
        }
    }
    for (i, b) in p.b.iter().enumerate() {
        if b.iter().any(|v| v.abs() > MAX_ABS_B) {
            return Err(fail(
                "phmm.b",
                format!("b[{i}] has an entry beyond +-{MAX_ABS_B:e}"),
            ));
        }
    }
    if let Some(d) = &f.duration {
        if !(MIN_LOG_SD..=MAX_LOG_SD).contains(&d.log_sd)
            || !(-MAX_ABS_LOG_MEAN..=MAX_ABS_LOG_MEAN).contains(&d.log_mean)
        {
            return Err(fail(
                "duration",
                format!(
                    "need log_sd in [{MIN_LOG_SD}, {MAX_LOG_SD}] and |log_mean| <= {MAX_ABS_LOG_MEAN}, found log_sd {:e}, log_mean {:e}",
                    d.log_sd, d.log_mean
                ),
            ));
        }
    }
    if let Some(c) = &f.calibration {
        if !c.numbers().iter().all(|v| v.abs() <= MAX_ABS_CALIBRATION) {
            return Err(fail(
                "calibration",
                format!(
                    "weights, threshold and decode values must be finite and within +-{MAX_ABS_CALIBRATION:e}"
                ),
            ));
        }
    }
    Ok(())
}

/// The stored channel PSMs, validated: 1..=`MAX_CHANNELS` distinct valid names, each PSM with
/// the action PSM's bins and epsilon.
fn check_channels(
    list: Vec<ChannelPsmFile>,
    psm: &Psm,
) -> std::result::Result<crate::model::channels::ChannelPsms, String> {
    use crate::data::channels::{name_problem, MAX_CHANNELS};
    if list.is_empty() || list.len() > MAX_CHANNELS {
        return Err(format!(
            "must hold 1..={MAX_CHANNELS} channels, found {}",
            list.len()
        ));
    }
    let mut out = crate::model::channels::ChannelPsms {
        names: Vec::new(),
        psms: Vec::new(),
    };
    for c in list {
        if let Some(p) = name_problem(&c.name) {
            return Err(p);
        }
        if out.names.contains(&c.name) {
            return Err(format!("channel {:?} appears more than once", c.name));
        }
        if c.p_event.len() != psm.states() {
            return Err(format!(
                "channel {:?}: p_event has {} entries, psm.states is {}",
                c.name,
                c.p_event.len(),
                psm.states()
            ));
        }
        let p =
            Psm::new(psm.epsilon(), c.p_event).map_err(|m| format!("channel {:?}: {m}", c.name))?;
        out.names.push(c.name);
        out.psms.push(p);
    }
    Ok(out)
}

impl ActionModel {
    /// The file form, for writing (every f64 round-trips).
    pub fn to_file(&self) -> ModelFile {
        let p = &self.phmm;
        ModelFile {
            format: FORMAT.to_string(),
            task: self.task.clone(),
            action: self.action.clone(),
            length: LengthBounds {
                min: self.min_len,
                max: self.max_len,
            },
            psm: PsmFile {
                states: self.psm.states(),
                epsilon: self.psm.epsilon(),
                p_event: self.psm.p_event().to_vec(),
            },
            phmm: PhmmFile {
                states: p.states(),
                dim: 3,
                param_dim: 3,
                theta: "mean_xyz".to_string(),
                initial: p.initial().to_vec(),
                transition: p.transition().to_vec(),
                w: p.w()
                    .iter()
                    .map(|m| m.iter().map(|r| r.to_vec()).collect())
                    .collect(),
                b: p.b().iter().map(|v| v.to_vec()).collect(),
                cov: p
                    .cov()
                    .iter()
                    .map(|m| m.iter().map(|r| r.to_vec()).collect())
                    .collect(),
            },
            duration: Some(self.duration),
            calibration: self.calibration.clone(),
            training: self.training,
            channels: self.channels.as_ref().map(|c| {
                c.names
                    .iter()
                    .zip(&c.psms)
                    .map(|(name, p)| ChannelPsmFile {
                        name: name.clone(),
                        p_event: p.p_event().to_vec(),
                    })
                    .collect()
            }),
        }
    }

    /// Pretty JSON; serde_json writes the shortest round-trip form of every f64, so saving
    /// and loading gives back the identical model.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(&self.to_file()).expect("model serialises");
        s.push('\n');
        s
    }

    /// Parse and validate a model from JSON; `path` names it in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<ActionModel> {
        let file: ModelFile = serde_json::from_str(text).map_err(|e| {
            Error::at(
                path,
                Some(e.line() as u64),
                None,
                format!("invalid model JSON: {e}"),
            )
        })?;
        file.check()
            .map_err(|(field, msg)| Error::at(path, None, Some(&field), msg))
    }

    /// Load and validate a model file.
    pub fn load(path: &Path) -> Result<ActionModel> {
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.len() > MAX_MODEL_BYTES {
            return Err(Error::input(path, "model file is too large"));
        }
        if meta.is_dir() {
            return Err(Error::input(path, "is a directory, expected a model file"));
        }
        let bytes = crate::fsutil::read_capped(path, MAX_MODEL_BYTES)?;
        let text = String::from_utf8(bytes).map_err(|_| Error::input(path, "not valid UTF-8"))?;
        Self::from_json(&text, path)
    }

    /// Relative path inside a models directory.
    pub fn rel_path(&self) -> PathBuf {
        Path::new(&self.task).join(format!("{}.json", self.action))
    }
}

/// Load every `<models>/<task>/<action>.json` (sorted), the `*.json` of one task directory, or
/// a single file. Warnings (a link to a directory, a FIFO named `x.json`: skipped, see
/// `fsutil::list_dir`) are dropped; [`load_all_with`] hands them over.
pub fn load_all(path: &Path) -> Result<Vec<ActionModel>> {
    load_all_with(path, &mut |_| {})
}

/// [`load_all`], with `warn` receiving the warnings of the directory walk.
pub fn load_all_with(path: &Path, warn: &mut dyn FnMut(String)) -> Result<Vec<ActionModel>> {
    use crate::fsutil::{list_dir, Entry};
    if path.is_file() {
        return Ok(vec![ActionModel::load(path)?]);
    }
    if !path.is_dir() {
        return Err(Error::input(path, "models directory not found"));
    }
    let top = list_dir(path, "json", warn)?;
    let mut files = Vec::new();
    for e in &top {
        if let Entry::Dir(d) = e {
            files.extend(
                list_dir(d, "json", warn)?
                    .into_iter()
                    .filter_map(|e| match e {
                        Entry::File(f) => Some(f),
                        Entry::Dir(_) => None,
                    }),
            );
        }
    }
    // No task directories: a task directory of model files itself.
    if files.is_empty() {
        files = top
            .into_iter()
            .filter_map(|e| match e {
                Entry::File(f) => Some(f),
                Entry::Dir(_) => None,
            })
            .collect();
    }
    if files.is_empty() {
        return Err(Error::input(
            path,
            "no models found (expected <models>/<task>/<action>.json)",
        ));
    }
    files.iter().map(|f| ActionModel::load(f)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model file as written before `training` existed (the fuzz corpus keeps one).
    const OLD: &str = include_str!("../../../../fuzz/corpus/model_json/kit_retreat.json");

    #[test]
    fn old_model_files_load_and_the_training_record_round_trips() {
        let old = ActionModel::from_json(OLD, Path::new("old.json")).unwrap();
        assert_eq!(old.training, None);
        // Untouched models are written as before: no `training` key.
        assert!(!old.to_json().contains("\"training\""));
        let mut m = old.clone();
        m.training = Some(Training {
            regularisation: crate::model::regularise::Regularisation {
                cov_shrink: 0.3,
                cov_floor: 1e-5,
                samples_per_state: Some(4.0),
            },
            augment: Some(crate::data::augment::Augment {
                copies: 2,
                ..Default::default()
            }),
        });
        let text = m.to_json();
        assert_eq!(
            ActionModel::from_json(&text, Path::new("m.json")).unwrap(),
            m
        );
        let bad = text.replace("\"cov_shrink\": 0.3", "\"cov_shrink\": 3.0");
        assert_ne!(bad, text);
        let e = ActionModel::from_json(&bad, Path::new("m.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("m.json") && e.contains("training.regularisation") && !e.contains('\n'),
            "{e}"
        );
    }

    /// Files written before `--score-norm` load without a normalised threshold and are written
    /// back without the key; one with it round-trips; an out-of-range one is refused by field.
    #[test]
    fn old_model_files_load_without_a_norm_threshold_and_it_round_trips() {
        let old = ActionModel::from_json(OLD, Path::new("old.json")).unwrap();
        let cal = old.calibration.as_ref().unwrap();
        assert_eq!(cal.norm_threshold, None);
        assert!(!old.to_json().contains("norm_threshold"));
        let mut m = old.clone();
        m.calibration.as_mut().unwrap().norm_threshold = Some(1.25);
        let text = m.to_json();
        assert!(text.contains("\"norm_threshold\": 1.25"), "{text}");
        assert_eq!(
            ActionModel::from_json(&text, Path::new("m.json")).unwrap(),
            m
        );
        let bad = text.replace("\"norm_threshold\": 1.25", "\"norm_threshold\": 1e300");
        let e = ActionModel::from_json(&bad, Path::new("m.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.json") && e.contains("calibration"), "{e}");
    }

    /// Files written before channels existed load without them and are written back without
    /// the key; a model with channels round-trips; a bad channel is refused by field.
    #[test]
    fn old_model_files_load_without_channels_and_channels_round_trip() {
        let old = ActionModel::from_json(OLD, Path::new("old.json")).unwrap();
        assert_eq!(old.channels, None);
        assert!(!old.to_json().contains("\"channels\""));
        let ns = old.psm.states();
        let mut m = old.clone();
        m.channels = Some(crate::model::channels::ChannelPsms {
            names: vec!["cup".into(), "bowl".into()],
            psms: vec![
                Psm::new(old.psm.epsilon(), vec![0.5; ns]).unwrap(),
                Psm::new(old.psm.epsilon(), vec![0.25; ns]).unwrap(),
            ],
        });
        if let Some(c) = &mut m.calibration {
            c.weights.channels = 0.125;
        }
        let text = m.to_json();
        let back = ActionModel::from_json(&text, Path::new("m.json")).unwrap();
        assert_eq!(back, m);
        let refused = |edit: &dyn Fn(&mut Vec<ChannelPsmFile>)| {
            let mut f = m.to_file();
            edit(f.channels.as_mut().unwrap());
            let text = serde_json::to_string(&f).unwrap();
            ActionModel::from_json(&text, Path::new("m.json"))
                .unwrap_err()
                .to_string()
        };
        let e = refused(&|c| {
            c[1].p_event.pop();
        });
        assert!(
            e.contains("m.json") && e.contains("`channels`") && e.contains("bowl"),
            "{e}"
        );
        let e = refused(&|c| c[1].name = "cup".into());
        assert!(e.contains("appears more than once"), "{e}");
        let e = refused(&|c| c[0].p_event[0] = 0.0);
        assert!(e.contains("outside [epsilon"), "{e}");
    }
}
