//! What open-world calibration stores in a model file (`extract::openworld`,
//! `extract::background` fit and use it).

use serde::{Deserialize, Serialize};

/// The background ("filler") Gaussian of window-centred hand positions: precision matrix
/// (inverse of Sigma) and ln |Sigma| (`extract::background`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Background {
    pub precision: [[f64; 3]; 3],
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
    /// relative length).
    pub verifier: [f64; 7],
    /// Accept at probability >= this (maximum F1 on the training candidates).
    pub accept: f64,
    /// Training candidates: true occurrences found, negatives, F1 at `accept`.
    pub positives: usize,
    pub negatives: usize,
    pub train_f1: f64,
    /// Joint decoding: cost of starting a task's chain (the same for every model; chosen by
    /// the F1 of joint decoding on the training observation, `joint_train_f1`).
    #[serde(default)]
    pub switch_cost: f64,
    #[serde(default)]
    pub joint_train_f1: f64,
}

impl OpenWorld {
    /// Every number finite, the acceptance level a probability, the background's precision
    /// symmetric positive definite (its diagonal positive).
    pub fn check(&self) -> Result<(), String> {
        if self.verifier.iter().any(|v| !v.is_finite()) {
            return Err("verifier coefficients must be finite".into());
        }
        if !(self.switch_cost.is_finite() && self.switch_cost >= 0.0) {
            return Err(format!(
                "switch_cost must be finite and >= 0, found {}",
                self.switch_cost
            ));
        }
        if !(self.accept > 0.0 && self.accept < 1.0) {
            return Err(format!("accept must lie in (0, 1), found {}", self.accept));
        }
        if let Some(b) = &self.background {
            let p = &b.precision;
            let finite = p.iter().flatten().all(|v| v.is_finite()) && b.log_det.is_finite();
            let symmetric = (0..3).all(|i| (0..3).all(|j| p[i][j] == p[j][i]));
            if !finite || !symmetric || (0..3).any(|i| p[i][i] <= 0.0) {
                return Err("background precision must be finite, symmetric, positive".into());
            }
        }
        Ok(())
    }
}
