//! What open-world calibration stores in a model file (`extract::openworld`,
//! `extract::background` fit and use it).

use serde::{Deserialize, Deserializer, Serialize};

/// Coefficients of the verifier: intercept, then one per feature
/// (`extract::openworld::features`).
pub const VERIFIER_LEN: usize = 8;

/// Verifier features beyond this magnitude carry no more information (and keep -inf out of
/// the fit): `extract::openworld::features` clamps every feature to it.
pub const CLAMP: f64 = 50.0;

/// Model files written before the rival feature hold 7 coefficients: the missing rival
/// coefficient is 0, so such a file scores exactly as it did.
fn verifier_compat<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; VERIFIER_LEN], D::Error> {
    let v: Vec<f64> = Vec::deserialize(d)?;
    if v.len() != VERIFIER_LEN && v.len() != VERIFIER_LEN - 1 {
        return Err(serde::de::Error::invalid_length(
            v.len(),
            &"7 or 8 verifier coefficients",
        ));
    }
    let mut out = [0.0; VERIFIER_LEN];
    out[..v.len()].copy_from_slice(&v);
    Ok(out)
}

/// The background ("filler") Gaussian of window-centred hand positions: precision matrix
/// (inverse of Sigma) and ln |Sigma| (`extract::background`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Background {
    /// Inverse covariance of the non-action samples.
    pub precision: [[f64; 3]; 3],
    /// ln |Sigma| of that covariance.
    pub log_det: f64,
    /// Windows of non-action samples it was fitted on.
    pub windows: usize,
}

/// What open-world calibration stored for an action.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OpenWorld {
    /// The filler model (None: the likelihood-ratio feature is 0).
    pub background: Option<Background>,
    /// Log-odds of a true occurrence: `v[0] + v[1..] . features` (`extract::openworld::features`:
    /// margin, background log-likelihood ratio, log duration prior, PHMM mean, PSM score, log
    /// relative length, log-likelihood ratio against the best rival).
    #[serde(deserialize_with = "verifier_compat")]
    pub verifier: [f64; VERIFIER_LEN],
    /// Accept at probability >= this (maximum F1 on the training candidates).
    pub accept: f64,
    /// Training candidates: true occurrences found, negatives, F1 at `accept`.
    pub positives: usize,
    /// Negatives (other tasks' and unlabelled windows) among the training candidates.
    pub negatives: usize,
    /// F1 of the training candidates at `accept`.
    pub train_f1: f64,
    /// Joint decoding: cost of starting a task's chain (the same for every model; chosen by
    /// the F1 of joint decoding on the training observation, `joint_train_f1`).
    #[serde(default)]
    pub switch_cost: f64,
    /// Joint decoding: extra cost of any other transition (a chain entered after its first
    /// action, an action skipped); None: not allowed (`decode::Grammar::jump_cost`).
    #[serde(default)]
    pub jump_cost: Option<f64>,
    /// Joint decoding: value added per in-task transition along `next`
    /// (`decode::Grammar::chain_bonus`).
    #[serde(default)]
    pub chain_bonus: f64,
    /// Joint decoding: the actions of its task seen following this one in the training
    /// recordings (itself when performed twice in a row), which may follow it at no cost;
    /// empty (files from before): the fixed task order.
    #[serde(default)]
    pub next: Vec<String>,
    /// Joint decoding: cost per second of gap between an action and the next one of its
    /// chain (`decode::Grammar::gap_cost`, per sample there); files from before: 0, gaps free.
    #[serde(default)]
    pub gap_cost: f64,
    #[serde(default)]
    /// F1 of joint decoding on the training observation with the chosen values.
    pub joint_train_f1: f64,
    /// Joint decoding: windows retained per block and model for it (chosen with the grammar on
    /// the training observation); the per-recording methods keep `PoolConfig::keep_per_block`.
    /// Files from before: the keep they were decoded with.
    #[serde(default = "keep_before")]
    pub joint_keep: usize,
    /// Joint decoding's confidence: `[a, b]` of P(true occurrence) = sigmoid(a margin + b) of
    /// a decoded window's verifier margin (Platt scaling, fitted on the joint decoding of the
    /// training observation, `extract::open_calibrate`). Files from before: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<[f64; 2]>,
    /// `train --score-norm`: the verifier reads every feature normalised over the model's
    /// candidates in the observation (`extract::norm`); files from before and default
    /// training: absolute features (the field is then not written).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub score_norm: bool,
}

/// Largest `joint_keep` a file may hold: 16 x the calibration grid's top (each retained
/// window costs a rival scoring, so a hostile value must not make extraction unbounded).
pub const MAX_JOINT_KEEP: usize = 4096;

/// Windows a pool keeps per block by default (`extract::pool::PoolConfig::keep_per_block`,
/// chosen by measurement: docs/extraction.md "Pools stream through long observations"), and the `joint_keep` of a file
/// written before joint decoding was calibrated.
pub const KEEP_PER_BLOCK: usize = 64;

fn keep_before() -> usize {
    KEEP_PER_BLOCK
}

impl OpenWorld {
    /// Every number finite and within the calibration range, the acceptance level a
    /// probability, the background's precision symmetric with a positive diagonal; a refusal
    /// is [`Error::Usage`](crate::Error::Usage) naming the number.
    pub fn check(&self) -> crate::Result<()> {
        self.refusal().map_err(crate::Error::usage)
    }

    /// `check`, its refusal as the message alone.
    fn refusal(&self) -> Result<(), String> {
        // The range of every calibrated number (`limits::MAX_ABS_CALIBRATION`): finite is not
        // enough, a coefficient of 1e308 times a feature overflows to inf in the margin.
        let max = crate::model::limits::MAX_ABS_CALIBRATION;
        if self.verifier.iter().any(|v| !(-max..=max).contains(v)) {
            return Err(format!(
                "verifier coefficients must be finite and within +-{max:e}"
            ));
        }
        let costs = [
            ("switch_cost", Some(self.switch_cost)),
            ("jump_cost", self.jump_cost),
            ("chain_bonus", Some(self.chain_bonus)),
            ("gap_cost", Some(self.gap_cost)),
        ];
        for (what, v) in costs {
            if let Some(v) = v.filter(|v| !(0.0..=max).contains(v)) {
                return Err(format!("{what} must be in [0, {max:e}], found {v}"));
            }
        }
        if self
            .confidence
            .is_some_and(|c| c.iter().any(|v| !v.is_finite()))
        {
            return Err("confidence coefficients must be finite".into());
        }
        if !(1..=MAX_JOINT_KEEP).contains(&self.joint_keep) {
            return Err(format!(
                "joint_keep must lie in 1..={MAX_JOINT_KEEP}, found {}",
                self.joint_keep
            ));
        }
        if !(self.accept > 0.0 && self.accept < 1.0) {
            return Err(format!("accept must lie in (0, 1), found {}", self.accept));
        }
        if let Some(b) = &self.background {
            let p = &b.precision;
            let within = |v: &f64| (-max..=max).contains(v);
            let finite = p.iter().flatten().all(within) && within(&b.log_det);
            let symmetric = (0..3).all(|i| (0..3).all(|j| p[i][j] == p[j][i]));
            if !finite || !symmetric || (0..3).any(|i| p[i][i] <= 0.0) {
                return Err(format!(
                    "background precision and log_det must be within +-{max:e}, the precision \
                     symmetric with a positive diagonal"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn json(coefficients: &str) -> String {
        format!(
            r#"{{"background":null,"verifier":[{coefficients}],"accept":0.5,
                "positives":3,"negatives":9,"train_f1":0.8}}"#
        )
    }

    #[test]
    fn files_from_before_the_rival_feature_load_with_its_coefficient_zero() {
        let old: OpenWorld = serde_json::from_str(&json("1,2,3,4,5,6,7")).unwrap();
        assert_eq!(old.verifier, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 0.0]);
        // Older files also lack the joint grammar: the grammar they were decoded with.
        assert_eq!((old.switch_cost, old.jump_cost), (0.0, None));
        assert!(old.next.is_empty());
        assert_eq!(old.gap_cost, 0.0);
        // ... and the joint retention: the per-recording keep they were decoded with.
        assert_eq!(old.joint_keep, KEEP_PER_BLOCK);
        // ... and the confidence: none.
        assert_eq!(old.confidence, None);
        // ... and `--score-norm`: absolute features, and nothing written back for it.
        assert!(!old.score_norm);
        assert!(!serde_json::to_string(&old).unwrap().contains("score_norm"));
        let normed = OpenWorld {
            score_norm: true,
            ..old.clone()
        };
        let text = serde_json::to_string(&normed).unwrap();
        assert!(text.contains("\"score_norm\":true"), "{text}");
        assert_eq!(serde_json::from_str::<OpenWorld>(&text).unwrap(), normed);
        assert!(old.check().is_ok());
        let bad = OpenWorld {
            confidence: Some([f64::NAN, 0.0]),
            ..old.clone()
        };
        assert!(bad.check().unwrap_err().to_string().contains("confidence"));
        let new: OpenWorld = serde_json::from_str(&json("1,2,3,4,5,6,7,8")).unwrap();
        assert_eq!(new.verifier[7], 8.0);
        let err = serde_json::from_str::<OpenWorld>(&json("1,2,3")).unwrap_err();
        assert!(err.to_string().contains("7 or 8"), "{err}");
        let bad = OpenWorld {
            jump_cost: Some(f64::NAN),
            ..new.clone()
        };
        assert!(bad.check().is_err());
        for gap in [-1.0, f64::INFINITY] {
            let bad = OpenWorld {
                gap_cost: gap,
                ..new.clone()
            };
            assert!(
                bad.check().unwrap_err().to_string().contains("gap_cost"),
                "{gap}"
            );
        }
        for keep in [0, MAX_JOINT_KEEP + 1] {
            let bad = OpenWorld {
                joint_keep: keep,
                ..new.clone()
            };
            assert!(
                bad.check().unwrap_err().to_string().contains("joint_keep"),
                "{keep}"
            );
        }
    }
}
