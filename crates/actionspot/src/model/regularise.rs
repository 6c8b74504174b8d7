//! Regularisation of the PHMM's training for few examples (issue 11): covariance shrinkage
//! toward the pooled covariance, an eigenvalue floor, and states chosen from the training
//! lengths. Applied by `phmm::train`; recorded in the model file (`model::Training`).

use crate::error::{Error, Result};
use nalgebra::Matrix3;

/// Regularisation of the PHMM for few training examples (issue 11): with a handful of
/// demonstrations a 50-state model gives each state a few dozen samples, and its full
/// covariance fits one person's path too tightly for the next person's.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Regularisation {
    /// Shrinkage toward the pooled covariance of all states, in [0, 1]:
    /// `Sigma_i <- (1 - s) Sigma_i + s Sigma_pooled` (0: the paper's per-state covariance,
    /// 1: one tied covariance).
    #[serde(default)]
    pub cov_shrink: f64,
    /// Floor on every covariance eigenvalue, in squared data units (0: none): a state's
    /// spread is at least `sqrt(floor)` in every direction.
    #[serde(default)]
    pub cov_floor: f64,
    /// States chosen from the training lengths: `median length / samples_per_state`
    /// (at most the requested states, at least 2). None: the requested count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples_per_state: Option<f64>,
}

impl Regularisation {
    /// Whether anything differs from the paper's training.
    pub fn is_none(&self) -> bool {
        *self == Regularisation::default()
    }
}

/// Largest eigenvalue floor: the variance of coordinates spread over the whole range a
/// recording may hold (`recording::MAX_ABS_COORD` squared). Every floored covariance then
/// stays inside the eigenvalue range a model file may hold (`limits::MAX_COV_EIGEN`, asserted there), so a
/// model trained with any accepted floor loads.
pub const MAX_COV_FLOOR: f64 =
    crate::data::recording::MAX_ABS_COORD * crate::data::recording::MAX_ABS_COORD;

impl crate::params::ParamGuard for Regularisation {
    fn check_ref(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.cov_shrink) {
            return Err(Error::invalid(
                "cov_shrink",
                format!("must be in [0, 1], found {}", self.cov_shrink),
            ));
        }
        if !(0.0..=MAX_COV_FLOOR).contains(&self.cov_floor) {
            return Err(Error::invalid(
                "cov_floor",
                format!(
                    "must be in [0, {MAX_COV_FLOOR:e}], found {}",
                    self.cov_floor
                ),
            ));
        }
        if let Some(k) = self.samples_per_state {
            if !(k.is_finite() && k >= 1.0) {
                return Err(Error::invalid(
                    "samples_per_state",
                    format!("must be finite and >= 1, found {k}"),
                ));
            }
        }
        Ok(())
    }
}

/// States from the training lengths: the median example length over `samples_per_state`,
/// rounded, within `2..=requested`.
pub fn states_from_lengths(
    requested: usize,
    examples: &[&[[f64; 3]]],
    samples_per_state: f64,
) -> usize {
    let mut lens: Vec<usize> = examples.iter().map(|e| e.len()).collect();
    lens.sort_unstable();
    let median = lens.get(lens.len() / 2).copied().unwrap_or(2) as f64;
    ((median / samples_per_state).round() as usize).clamp(2.min(requested), requested)
}

/// Shrink the re-estimated covariances toward their weighted pool, then floor their
/// eigenvalues (`Regularisation`). The result stays symmetric positive definite: a convex
/// combination of SPD matrices is SPD, and the floor only raises eigenvalues.
pub(crate) fn regularise(cov: &mut [[[f64; 3]; 3]], fitted: &[Option<f64>], reg: &Regularisation) {
    let m = |c: &[[f64; 3]; 3]| Matrix3::from_fn(|r, k| c[r][k]);
    let total: f64 = fitted.iter().flatten().sum();
    if total <= 0.0 {
        return;
    }
    let pooled = cov
        .iter()
        .zip(fitted)
        .filter_map(|(c, w)| w.map(|w| m(c) * (w / total)))
        .fold(Matrix3::zeros(), |a, c| a + c);
    for (c, w) in cov.iter_mut().zip(fitted) {
        if w.is_none() {
            continue;
        }
        let mut x = m(c) * (1.0 - reg.cov_shrink) + pooled * reg.cov_shrink;
        if reg.cov_floor > 0.0 {
            let e = x.symmetric_eigen();
            let d = e.eigenvalues.map(|v| v.max(reg.cov_floor));
            x = e.eigenvectors * Matrix3::from_diagonal(&d) * e.eigenvectors.transpose();
        }
        let x = (x + x.transpose()) * 0.5;
        *c = [0, 1, 2].map(|r| [x[(r, 0)], x[(r, 1)], x[(r, 2)]]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::phmm::{train, TrainOptions};
    use crate::rng::Rng;

    /// Few, nearly identical examples: the paper's covariances collapse to the ridge; shrunk
    /// and floored ones stay positive definite with every eigenvalue at least the floor,
    /// shrinkage 1 ties them, and the states follow the training lengths when asked.
    #[test]
    fn regularised_covariances_are_positive_definite_floored_and_tied() {
        let mut rng = Rng::new(11);
        let ex: Vec<Vec<[f64; 3]>> = (0..3)
            .map(|n| {
                (0..40 + 4 * n)
                    .map(|t| {
                        let f = t as f64 / 40.0;
                        [f * 0.3, 0.1 * (3.0 * f).sin(), 0.8 + 1e-5 * rng.normal()]
                    })
                    .collect()
            })
            .collect();
        let refs: Vec<&[[f64; 3]]> = ex.iter().map(|v| v.as_slice()).collect();
        let eig = |c: &[[f64; 3]; 3]| Matrix3::from_fn(|r, k| c[r][k]).symmetric_eigenvalues();
        let opts = |reg| TrainOptions {
            states: 8,
            regularisation: reg,
            ..Default::default()
        };
        let (plain, _) = train(&refs, &opts(Regularisation::default())).unwrap();
        let plain_min = plain
            .cov()
            .iter()
            .map(|c| eig(c).min())
            .fold(f64::MAX, f64::min);
        let floor = 1e-4;
        let reg = Regularisation {
            cov_shrink: 0.5,
            cov_floor: floor,
            samples_per_state: None,
        };
        let (m, _) = train(&refs, &opts(reg)).unwrap();
        assert!(
            plain_min < floor,
            "the example must need the floor: {plain_min}"
        );
        for c in m.cov() {
            let e = eig(c);
            assert!(e.min() >= floor * (1.0 - 1e-9), "eigenvalues {e:?}");
            assert!(Matrix3::from_fn(|r, k| c[r][k]).cholesky().is_some());
        }
        assert!(m.log_likelihood(&ex[0]).is_finite());
        let tied = Regularisation {
            cov_shrink: 1.0,
            ..Default::default()
        };
        let (t, _) = train(&refs, &opts(tied)).unwrap();
        for c in &t.cov()[1..] {
            for (a, b) in c.as_flattened().iter().zip(t.cov()[0].as_flattened()) {
                assert!((a - b).abs() <= 1e-12 * b.abs().max(1e-12), "{a} vs {b}");
            }
        }
        let by_len = Regularisation {
            samples_per_state: Some(10.0),
            ..Default::default()
        };
        let (l, rep) = train(&refs, &opts(by_len)).unwrap();
        assert_eq!(
            (l.states(), rep.states_used),
            (4, 4),
            "median 44 samples / 10"
        );
        let bad = Regularisation {
            cov_shrink: 1.5,
            ..Default::default()
        };
        let e = train(&refs, &opts(bad)).unwrap_err().to_string();
        assert_eq!(e, "`cov_shrink` must be in [0, 1], found 1.5");
    }
}
