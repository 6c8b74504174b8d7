//! What a model file may hold. A model is untrusted input: shapes and finiteness (checked in
//! `ModelFile::check`, `Phmm::new`, `Psm::new`) are not enough, because a valid but huge model
//! (1,000 states with a full transition matrix) makes one `score` take seconds and `extract`
//! minutes, and finite but extreme parameters (a duration spread of 1e-300, a covariance of
//! 1e-300) overflow to inf and NaN in scoring. Every bound below is far outside what the
//! trainer writes, so a trained model always loads.

use super::phmm::Phmm;

/// Most PHMM states: the trainer's own limit (`--phmm-states` 1..=1000).
pub const MAX_PHMM_STATES: usize = 1000;
/// Most transitions visited per sample, `states * (band + 1)`: the cost of the largest model
/// the trainer writes (1,000 states, band 1). The forward pass costs this per sample.
pub const MAX_PHMM_WORK: usize = 2 * MAX_PHMM_STATES;
/// Longest action, in samples (55 minutes at 30 Hz); search costs grow with it.
pub const MAX_ACTION_LEN: usize = 100_000;
/// Largest |W| entry (state mean per unit of theta) and |b| entry (a position).
pub const MAX_ABS_W: f64 = 1e6;
/// Largest |b| entry.
pub const MAX_ABS_B: f64 = 1e7;
/// Range of covariance eigenvalues (squared position units): with coordinates bounded by
/// `recording::MAX_ABS_COORD` every Mahalanobis term stays finite.
pub const MIN_COV_EIGEN: f64 = 1e-12;
/// Largest covariance eigenvalue.
pub const MAX_COV_EIGEN: f64 = 1e14;
// A model trained with the largest eigenvalue floor training accepts still loads
// (`regularise::MAX_COV_FLOOR`); asserted here, beside the bound, so the training side needs
// nothing from this module.
const _: () = assert!(super::regularise::MAX_COV_FLOOR * 10.0 <= MAX_COV_EIGEN);
/// Duration prior: log-normal spread and centre (ln samples).
pub const MIN_LOG_SD: f64 = 1e-3;
/// Largest log-normal spread of the duration prior.
pub const MAX_LOG_SD: f64 = 10.0;
/// Largest |centre| of the duration prior.
pub const MAX_ABS_LOG_MEAN: f64 = 50.0;
/// Largest |calibration weight, threshold or decode value|.
pub const MAX_ABS_CALIBRATION: f64 = 1e12;

/// A refused field and why, as `ModelFile::check` returns it.
pub(super) type Fail = (String, String);

pub(super) fn fail(field: &str, msg: String) -> Fail {
    (field.to_string(), msg)
}

/// Checks of the built PHMM: its cost per sample and its covariances' eigenvalues.
pub fn check_phmm(p: &Phmm) -> Result<(), Fail> {
    let work = p.states() * (p.band() + 1);
    if work > MAX_PHMM_WORK {
        return Err(fail(
            "phmm.transition",
            format!(
                "{} states with a transition band of {} cost {work} steps per sample, above the {MAX_PHMM_WORK} allowed",
                p.states(),
                p.band()
            ),
        ));
    }
    for (i, c) in p.cov().iter().enumerate() {
        let m = nalgebra::Matrix3::from_fn(|r, k| c[r][k]);
        let ev = m.symmetric_eigenvalues();
        if ev
            .iter()
            .any(|&e| !(MIN_COV_EIGEN..=MAX_COV_EIGEN).contains(&e))
        {
            return Err(fail(
                "phmm.cov",
                format!(
                    "cov[{i}] has an eigenvalue outside [{MIN_COV_EIGEN:e}, {MAX_COV_EIGEN:e}]"
                ),
            ));
        }
    }
    Ok(())
}
