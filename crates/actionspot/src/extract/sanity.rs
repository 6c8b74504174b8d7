//! Sanity checks of an observation against the models run on it, so a unit or sensor mismatch
//! is never silent (a metre-trained model on millimetre data finds nothing and says nothing).
//! The checks use only what a saved model holds (no format change):
//!
//! - **position scale**: the observation's typical per-sample movement against the models'
//!   emission spread (the PHMM covariances, Eq. 17, are in the training data's length unit);
//!   a ratio beyond [`SCALE_RATIO`] either way is another unit (metres vs millimetres is 1000);
//! - **theta** (where the training recordings are known, as in `evaluate`): the observation's
//!   mean position (the paper's theta of the whole observation) against the training
//!   recordings' means, per axis in their standard deviations; beyond `THETA_FAR` is another
//!   coordinate frame (another sensor or setup). A model file does not store its training
//!   range, so `extract` cannot check this (the state means follow theta through W, Eq. 17,
//!   and measured no different between same-sensor and cross-sensor data);
//! - **event density**: the observation's events per sample against the models' PSM event
//!   probabilities (Eq. 1-2 bins), beyond `EVENT_RATIO` or below `EVENT_RATIO_LOW` is an
//!   event source of another kind (the ZED sample has about 8 times the motion-capture
//!   sample's touch events).
//!
//! Thresholds are deliberately loose (docs/kit.md gives the measured ratios): a warning means
//! "this is probably not what the models were trained on", never a quality judgement.

use crate::data::recording::Recording;
use crate::error::{Error, Result};
use crate::model::ActionModel;
use std::path::Path;

/// Observation movement / model spread beyond this (or below its inverse) warns.
pub const SCALE_RATIO: f64 = 30.0;
/// Observation movement / model spread beyond this is millimetres against metre models, sure
/// enough to refuse (`check_units`): against the 15 models trained on the shipped data, its
/// 96 recordings give 0.41-0.65 in metres (230 times below it) and 411-648 in millimetres
/// (2.7 times above it; docs/extraction.md "Units", `tests/units.rs`).
pub const SCALE_REFUSE: f64 = 150.0;
/// Fewer samples than this (or a hand that never moves) is too little to judge the scale by.
pub(crate) const MIN_SCALE_SAMPLES: usize = 30;
/// Distance of the observation's mean position from the training recordings' means, in their
/// standard deviations (largest axis), that warns.
pub(crate) const THETA_FAR: f64 = 8.0;
/// Observation event rate / model event rate above this warns (as does one below
/// [`EVENT_RATIO_LOW`]):
/// measured 0.1-0.8 on same-source test data (PSM bins floor at epsilon, so rates far below
/// the models' are common on quiet data and the low bound is loose).
pub(crate) const EVENT_RATIO: f64 = 4.0;
/// Observation event rate / model event rate below this warns.
pub(crate) const EVENT_RATIO_LOW: f64 = 1.0 / 30.0;

/// The figures the checks compare (for reports and tests).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Sanity {
    /// Median per-sample movement of the observation / median emission sd of the models; NaN
    /// (not judged) below `MIN_SCALE_SAMPLES` samples or when the positions never change.
    pub scale_ratio: f64,
    /// Largest per-axis distance of the observation's mean position from the training
    /// recordings' mean, in their sd (0 without a [`ThetaRange`]).
    pub theta_distance: f64,
    /// Observation events per sample (90th percentile over windows of the models' lengths) /
    /// mean PSM event probability of the models.
    pub event_ratio: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Mean and sd over training recordings of their mean positions (theta of each recording).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ThetaRange {
    /// Mean over the recordings of their mean positions (theta, per axis).
    pub mean: [f64; 3],
    /// Sd over the recordings of their mean positions, per axis, at least `MIN_THETA_SD`.
    pub sd: [f64; 3],
}

/// Smallest sd used per axis (m in a metre dataset): one recording, or recordings that all
/// sit in one place, still leave room for a few centimetres.
pub(crate) const MIN_THETA_SD: f64 = 0.02;

impl ThetaRange {
    /// The range of the non-empty recordings of `recs`; None when there are none.
    pub fn of(recs: &[&Recording]) -> Option<ThetaRange> {
        let thetas: Vec<[f64; 3]> = recs
            .iter()
            .filter(|r| !r.is_empty())
            .map(|r| crate::model::phmm::theta_of(&r.xyz))
            .collect();
        let k = thetas.len() as f64;
        if thetas.is_empty() {
            return None;
        }
        let mean = [0, 1, 2].map(|c| thetas.iter().map(|t| t[c]).sum::<f64>() / k);
        let sd = [0, 1, 2].map(|c| {
            let v = thetas.iter().map(|t| (t[c] - mean[c]).powi(2)).sum::<f64>() / k;
            v.sqrt().max(MIN_THETA_SD)
        });
        Some(ThetaRange { mean, sd })
    }
}

/// Compute the figures of [`Sanity`] for `rec` and `models`.
pub fn measure(rec: &Recording, models: &[&ActionModel], range: Option<&ThetaRange>) -> Sanity {
    let n = rec.len();
    if n < 2 || models.is_empty() {
        return Sanity::default();
    }
    let steps: Vec<f64> = rec
        .xyz
        .windows(2)
        .map(|w| norm([w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]]))
        .collect();
    // Moving samples say more about scale than a resting hand's noise; the upper half is used.
    let mut sorted = steps;
    sorted.sort_by(f64::total_cmp);
    let movement = median(sorted[sorted.len() / 2..].to_vec());
    let sds: Vec<f64> = models
        .iter()
        .flat_map(|m| m.phmm.cov().iter())
        .map(|c| ((c[0][0] + c[1][1] + c[2][2]) / 3.0).max(0.0).sqrt())
        .collect();
    let model_sd = median(sds);
    let judged = n >= MIN_SCALE_SAMPLES && movement > 0.0;
    let theta = crate::model::phmm::theta_of(&rec.xyz);
    let theta_distance = range.map_or(0.0, |r| {
        (0..3)
            .map(|c| (theta[c] - r.mean[c]).abs() / r.sd[c])
            .fold(0.0, f64::max)
    });
    // Events per sample in the observation's busier windows of the models' lengths (the 90th
    // percentile of window rates: the models' PSM bins describe actions, not idle time).
    let mut prefix = vec![0usize; n + 1];
    for k in 0..n {
        prefix[k + 1] = prefix[k] + usize::from(rec.event[k]);
    }
    let mut rates = Vec::new();
    for m in models {
        let len = ((m.min_len + m.max_len) / 2).clamp(1, n);
        let step = (len / 4).max(1);
        let mut k = 0;
        while k + len <= n {
            rates.push((prefix[k + len] - prefix[k]) as f64 / len as f64);
            k += step;
        }
    }
    rates.sort_by(f64::total_cmp);
    let rate = rates.get(rates.len() * 9 / 10).copied().unwrap_or(0.0);
    let p: Vec<f64> = models
        .iter()
        .flat_map(|m| m.psm.p_event().iter().copied())
        .collect();
    let model_rate = p.iter().sum::<f64>() / p.len().max(1) as f64;
    Sanity {
        scale_ratio: if judged {
            movement / model_sd
        } else {
            f64::NAN
        },
        theta_distance,
        event_ratio: rate / model_rate,
    }
}

/// Positions in `units` converted to metres, the unit of the shipped and imported data and of
/// models trained on them (`extract --units`).
pub fn to_metres(rec: &mut Recording, units: crate::data::import::units::Units) {
    let f = units.to_mm() / 1000.0;
    if f != 1.0 {
        rec.xyz.iter_mut().for_each(|p| *p = p.map(|c| c * f));
    }
}

/// The refusal of an observation whose positions are surely in millimetres while the models'
/// are in metres (scale ratio above [`SCALE_REFUSE`]): extraction would only produce
/// nonsense. The error names the recording's `path` and the remedy.
pub fn check_units(path: &Path, rec: &Recording, models: &[&ActionModel]) -> Result<()> {
    let s = measure(rec, models, None);
    if s.scale_ratio > SCALE_REFUSE {
        return Err(Error::input(path, format!(
            "positions move {:.3e} times the models' emission spread (recordings in the models' unit give about 0.4-0.7): the recording is in millimetres; pass --units mm to convert it (or --units m to run it as it is)",
            s.scale_ratio
        )));
    }
    Ok(())
}

/// One-line warnings for `rec` (named `what`) against `models`, empty when all looks sane.
pub fn warnings(
    what: &str,
    rec: &Recording,
    models: &[&ActionModel],
    range: Option<&ThetaRange>,
) -> Vec<String> {
    let s = measure(rec, models, range);
    let mut out = Vec::new();
    let outside = |r: f64, lim: f64| r.is_finite() && (r > lim || r < 1.0 / lim);
    if outside(s.scale_ratio, SCALE_RATIO) {
        out.push(format!(
            "warning: {what}: positions move {:.3e} times the models' emission spread: another \
             length unit than the training data (metres vs millimetres)?",
            s.scale_ratio
        ));
    }
    if s.theta_distance.is_finite() && s.theta_distance > THETA_FAR {
        out.push(format!(
            "warning: {what}: the observation's mean position lies {:.1} sd from the training \
             recordings': another coordinate frame or sensor than training?",
            s.theta_distance
        ));
    }
    // Zero events: the ratio check would only repeat the empty observation; say that instead.
    if !rec.event.iter().any(|&e| e) {
        out.push(format!(
            "warning: {what}: the observation has no semantic events"
        ));
    } else if s.event_ratio > EVENT_RATIO || s.event_ratio < EVENT_RATIO_LOW {
        out.push(format!(
            "warning: {what}: {:.1} times the models' event rate: events from another kind of \
             sensor or event rule than training?",
            s.event_ratio
        ));
    }
    out
}

/// [`warnings`] over several observations (a task's test recordings): one line per check that
/// fails on any of them, with the count and the median figure.
pub fn summary(
    what: &str,
    recs: &[&Recording],
    models: &[&ActionModel],
    range: Option<&ThetaRange>,
) -> Vec<String> {
    let all: Vec<Sanity> = recs.iter().map(|r| measure(r, models, range)).collect();
    let n = all.len();
    let outside = |r: f64, lim: f64| r.is_finite() && (r > lim || r < 1.0 / lim);
    let mut out = Vec::new();
    let mut check = |bad: &dyn Fn(&Sanity) -> bool, fig: &dyn Fn(&Sanity) -> f64, msg: &str| {
        let hits: Vec<f64> = all.iter().filter(|s| bad(s)).map(fig).collect();
        if !hits.is_empty() {
            out.push(format!(
                "warning: {what}: {} of {n} observations: {msg} (median {:.3})",
                hits.len(),
                median(hits)
            ));
        }
    };
    check(
        &|s| outside(s.scale_ratio, SCALE_RATIO),
        &|s| s.scale_ratio,
        "positions move on another scale than the models' training data (metres vs \
         millimetres?); figure: movement / emission sd",
    );
    check(
        &|s| s.theta_distance > THETA_FAR,
        &|s| s.theta_distance,
        "mean position far from where the models expect it (another coordinate frame or \
         sensor?); figure: distance in training sd",
    );
    check(
        &|s| s.event_ratio > EVENT_RATIO || s.event_ratio < EVENT_RATIO_LOW,
        &|s| s.event_ratio,
        "event rate unlike the models' (another sensor or event rule?); figure: ratio",
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::dataset::Task;
    use crate::train::{train_task, TrainConfig};

    /// Models of a generated task, run on one of its recordings as is, in millimetres, and
    /// moved 5 m away: only the altered ones warn, each with the check that applies.
    #[test]
    fn unit_and_frame_mismatches_warn_and_matching_data_does_not() {
        let recs: Vec<_> = crate::data::synth::generate(3)
            .into_iter()
            .filter(|r| r.task == "peg_in_hole")
            .take(5)
            .collect();
        let task = Task {
            name: "peg_in_hole".into(),
            recordings: recs
                .iter()
                .map(|r| crate::data::dataset::NamedRecording {
                    name: r.name.clone(),
                    path: r.name.clone().into(),
                    rec: r.rec.clone(),
                })
                .collect(),
        };
        let cfg = TrainConfig {
            phmm_states: 8,
            ..TrainConfig::default()
        };
        let (models, _) = train_task(&task, &[0, 1, 2, 3], &cfg).unwrap();
        let refs: Vec<&ActionModel> = models.iter().collect();
        let rec = &recs[4].rec;
        let train: Vec<&Recording> = recs[..4].iter().map(|r| &r.rec).collect();
        let range = ThetaRange::of(&train);
        let range = range.as_ref();
        assert!(
            warnings("r", rec, &refs, range).is_empty(),
            "{:?}",
            measure(rec, &refs, range)
        );
        let mut mm = rec.clone();
        mm.xyz.iter_mut().for_each(|p| *p = p.map(|c| c * 1000.0));
        let w = warnings("mm", &mm, &refs, None);
        assert!(w.iter().any(|l| l.contains("length unit")), "{w:?}");
        let mut far = rec.clone();
        far.xyz.iter_mut().for_each(|p| p[0] += 5.0);
        let w = warnings("far", &far, &refs, range);
        assert!(w.iter().any(|l| l.contains("coordinate frame")), "{w:?}");
        // One event in the whole observation: far quieter than the models' event rate.
        let mut quiet = rec.clone();
        quiet
            .event
            .iter_mut()
            .enumerate()
            .for_each(|(k, e)| *e = k == 0);
        let w = warnings("quiet", &quiet, &refs, None);
        assert!(w.iter().any(|l| l.contains("event rate")), "{w:?}");
        assert_eq!(summary("t", &[rec, &mm], &refs, None).len(), 1);
        // Millimetres are refused with the remedy; converted back, they pass.
        let at = Path::new("mm.csv");
        let e = check_units(at, &mm, &refs).unwrap_err().to_string();
        assert!(e.starts_with("mm.csv: ") && e.contains("--units mm"), "{e}");
        assert!(check_units(at, rec, &refs).is_ok());
        let mut back = mm.clone();
        to_metres(&mut back, crate::data::import::units::Units::Mm);
        assert!(check_units(at, &back, &refs).is_ok());
        assert!(warnings("back", &back, &refs, range).is_empty());
        // Too short or too stationary to judge: no scale warning, no refusal.
        let still = Recording::new(
            vec![0.0, 0.1],
            vec![true, false],
            vec![[0.3, 0.1, 0.9]; 2],
            &[],
        )
        .unwrap();
        let w = warnings("still", &still, &refs, None);
        assert!(!w.iter().any(|l| l.contains("length unit")), "{w:?}");
        assert!(check_units(at, &still, &refs).is_ok());
        let mut frozen = rec.clone();
        frozen.xyz.iter_mut().for_each(|p| *p = [0.3, 0.1, 0.9]);
        assert!(measure(&frozen, &refs, None).scale_ratio.is_nan());
        assert!(!warnings("frozen", &frozen, &refs, None)
            .iter()
            .any(|l| l.contains("length unit")));
    }
}
