//! Open-world extraction: say "not here". In a long observation of mixed work most windows
//! are other tasks and unrelated motion, so a window is accepted only when a verifier,
//! calibrated with negatives, says the action is more likely than not; windows claimed by
//! several models go to the best verified one (competition); or the whole observation is
//! decoded jointly as any sequence of any task's action chains and background.
//!
//! **Verifier.** A logistic model of P(the window is a true occurrence) over `NF` features
//! (`features`), among them the combined score's margin over the per-recording threshold in
//! units of the spread of true scores (`combine::fit_decode_value`), the per-sample
//! log-likelihood ratio of the PHMM against the background model (`background`) and against
//! the best model of another task on the same samples (`rivals`). It is fitted on
//! the candidates (`candidates`: disjoint occurrences at any score) of held-out training
//! recordings of the task (cross-validation folds: positives and their unlabelled spans) and of
//! the other tasks' training recordings (negatives only), so the acceptance level (maximum F1
//! on the same candidates) sees the mix an observation of mixed work has.

mod detect;
mod fit;
mod joint;
mod verifier;

pub use crate::model::open::{Background, OpenWorld, VERIFIER_LEN};
pub(crate) use detect::{claims_same, compete, detect, detect_with_rejected};
pub(crate) use fit::{confidence, fit, fit_platt, label, Example};
pub use joint::seconds_per_sample;
pub(crate) use joint::{
    decode_pools, decode_stream, decode_verified, grammar, joint_grammar, joint_keep,
    sort_verified, verify_pools, GridDecoder, JointDecoder, SortedVerified,
};
pub use verifier::margin_bound;
pub(crate) use verifier::{
    candidates, feature_norms, features, log_odds, Evidence, Verified, Verifier, CLAMP, NF,
};

/// Fixtures the open world's tests share.
#[cfg(test)]
mod tests {
    use super::Verified;
    use crate::extract::pool::Features;

    fn f(start: usize, end: usize) -> Features {
        Features {
            start,
            end,
            psm: 0.0,
            phmm_raw: 0.0,
            phmm_mean: 0.0,
            log_prior: 0.0,

            channels: 0.0,
        }
    }

    pub(super) fn v(model: usize, start: usize, end: usize, margin: f64) -> Verified {
        Verified {
            model,
            features: f(start, end),
            score: 0.0,
            p: 0.5,
            margin,
        }
    }
}
