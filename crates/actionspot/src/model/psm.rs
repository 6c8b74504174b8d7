//! Probabilistic semantic model (Section 2.2-2.3).
//!
//! Training (Eq. 8-10): `O_i^n = 1` iff example n has at least one event in bin i;
//! `p_i = N_i / N_ex`, clamped to [eps, 1 - eps] so no bin has probability 0 or 1.
//! Score (Eq. 15-16): `L* = sum_i log(O_i ? p_i : 1 - p_i)`, natural log.
//!
//! The score of a window depends only on its occupancy mask, and [`Psm::score_mask`] is THE
//! definition (a left-to-right f64 sum over bins). Tables, the CPU search and the GPU rank table
//! all call it, so every backend orders candidates identically.

use crate::error::{Error, Result};
use crate::model::phase::{occupancy, MAX_BINS};

/// A validated PSM: `states` in 1..=64, `0 < epsilon < 0.5`, `p_event` within
/// [epsilon, 1 - epsilon]. Construct with [`Psm::train`] or [`Psm::new`].
/// Range of the probability clamp epsilon (`--epsilon`): below about 1e-16, `1 - epsilon`
/// rounds to 1 and ln(1 - p) is -inf, so a PSM score would be infinite; at 0.5 every bin is
/// 0.5. The same range for training and for model files.
pub const MIN_EPSILON: f64 = 1e-9;
/// Largest epsilon.
pub const MAX_EPSILON: f64 = 0.5;

/// A probabilistic semantic model: per phase bin, the probability that an event occurs there
/// (clamped to [eps, 1 - eps]). `score_mask` is the one score definition.
#[derive(Clone, Debug, PartialEq)]
pub struct Psm {
    epsilon: f64,
    p_event: Vec<f64>,
    /// ln p_i and ln(1 - p_i), cached.
    ln_p: Vec<f64>,
    ln_q: Vec<f64>,
}

impl Psm {
    /// Validate stored parameters (`p_event` must already be clamped, as stored in a model file);
    /// a refusal is [`Error::Usage`] saying which one is wrong.
    pub fn new(epsilon: f64, p_event: Vec<f64>) -> Result<Psm> {
        let ns = p_event.len();
        if ns == 0 || ns > MAX_BINS {
            return Err(Error::usage(format!(
                "states must be in 1..={MAX_BINS}, found {ns}"
            )));
        }
        if !(MIN_EPSILON..MAX_EPSILON).contains(&epsilon) {
            return Err(Error::usage(format!(
                "epsilon must be in [{MIN_EPSILON:e}, {MAX_EPSILON}), found {epsilon}"
            )));
        }
        for (i, &p) in p_event.iter().enumerate() {
            if !p.is_finite() || p < epsilon || p > 1.0 - epsilon {
                return Err(Error::usage(format!(
                    "p_event[{i}] = {p} is outside [epsilon, 1 - epsilon] = [{epsilon}, {}]",
                    1.0 - epsilon
                )));
            }
        }
        let ln_p = p_event.iter().map(|p| p.ln()).collect();
        let ln_q = p_event.iter().map(|p| (1.0 - p).ln()).collect();
        Ok(Psm {
            epsilon,
            p_event,
            ln_p,
            ln_q,
        })
    }

    /// Eq. (8)-(10) plus the epsilon clamp of Section 2.3. `examples` are event sequences of the
    /// training examples, each covering exactly one occurrence of the action.
    pub fn train(examples: &[&[bool]], states: usize, epsilon: f64) -> Result<Psm> {
        if examples.is_empty() {
            return Err(Error::usage("PSM training needs at least one example"));
        }
        let masks: Vec<u64> = examples.iter().map(|e| occupancy(e, states)).collect();
        let n = masks.len() as f64;
        let p: Vec<f64> = (0..states)
            .map(|i| {
                let count = masks.iter().filter(|&&m| m >> i & 1 == 1).count() as f64;
                (count / n).clamp(epsilon, 1.0 - epsilon)
            })
            .collect();
        Psm::new(epsilon, p)
    }

    /// Number of phase bins (Ns).
    pub fn states(&self) -> usize {
        self.p_event.len()
    }

    /// The clamp eps.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// P(event in bin i), clamped.
    pub fn p_event(&self) -> &[f64] {
        &self.p_event
    }

    /// Eq. (15) for an occupancy mask. The canonical score: summed in bin order from 0.0.
    #[inline]
    pub fn score_mask(&self, mask: u64) -> f64 {
        let mut s = 0.0;
        for i in 0..self.states() {
            s += if mask >> i & 1 == 1 {
                self.ln_p[i]
            } else {
                self.ln_q[i]
            };
        }
        s
    }

    /// The lowest and highest score any occupancy mask can have (`score_mask` of the masks
    /// taking the smaller or larger of ln p_i and ln(1 - p_i) per bin, summed in the same
    /// order, so every mask's score lies in it exactly): what bounds a verifier's PSM feature.
    pub fn score_range(&self) -> (f64, f64) {
        let (mut lo, mut hi) = (0.0, 0.0);
        for (p, q) in self.ln_p.iter().zip(&self.ln_q) {
            lo += p.min(*q);
            hi += p.max(*q);
        }
        (lo, hi)
    }

    /// Eq. (14)-(15) for a whole window of event flags.
    pub fn score(&self, events: &[bool]) -> f64 {
        self.score_mask(occupancy(events, self.states()))
    }
}

/// Every mask's score precomputed, for models with few bins (2^Ns entries). The values are
/// exactly `score_mask`, so a table lookup and a direct sum are interchangeable.
pub const MAX_TABLE_BINS: usize = 16;

/// The score of every occupancy mask, where the model has at most `MAX_TABLE_BINS` bins.
pub fn score_table(psm: &Psm) -> Option<Vec<f64>> {
    (psm.states() <= MAX_TABLE_BINS).then(|| {
        (0..1u64 << psm.states())
            .map(|m| psm.score_mask(m))
            .collect()
    })
}

/// Per bin, how many occupancy masks have an event there (Eq. 8's N_i).
pub fn bin_counts(masks: &[u64], ns: usize) -> Vec<usize> {
    (0..ns)
        .map(|i| masks.iter().filter(|&&t| t >> i & 1 == 1).count())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_counts_examples_not_events() {
        // Ns = 2, windows of 5 samples: offsets 0,1 in bin 0; 2,3,4 in bin 1.
        let a = [true, true, false, false, false]; // bin 0 twice: counts once
        let b = [false, false, false, false, true]; // bin 1
        let c = [false, false, false, false, false];
        let psm = Psm::train(&[&a, &b, &c, &a], 2, 0.01).unwrap();
        assert_eq!(psm.p_event(), &[0.5, 0.25]);
    }

    #[test]
    fn clamping_keeps_probabilities_off_zero_and_one() {
        let a = [true, false, false, false];
        let psm = Psm::train(&[&a, &a], 2, 0.05).unwrap();
        assert_eq!(psm.p_event(), &[0.95, 0.05]);
        assert!(psm.score(&a).is_finite());
        assert!(psm.score(&[false, false, false, true]).is_finite());
    }

    #[test]
    fn score_is_eq_15_by_hand() {
        let psm = Psm::new(0.01, vec![0.8, 0.3, 0.5]).unwrap();
        // Events in bins 0 and 2: ln .8 + ln .7 + ln .5
        let expect = 0.8f64.ln() + 0.7f64.ln() + 0.5f64.ln();
        assert!((psm.score_mask(0b101) - expect).abs() < 1e-15);
        // 7 samples, Ns=3: offsets 0,1 bin 0; 2,3 bin 1; 4,5,6 bin 2
        let ev = [true, false, false, false, false, false, true];
        assert_eq!(psm.score(&ev), psm.score_mask(0b101));
        let t = score_table(&psm).unwrap();
        assert_eq!(t.len(), 8);
        for m in 0..8 {
            assert_eq!(t[m as usize].to_bits(), psm.score_mask(m).to_bits());
        }
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        assert!(Psm::new(0.01, vec![]).is_err());
        assert!(Psm::new(0.01, vec![0.0]).is_err());
        assert!(Psm::new(0.01, vec![f64::NAN]).is_err());
        assert!(Psm::new(0.6, vec![0.5]).is_err());
        assert!(Psm::new(0.01, vec![0.5; 65]).is_err());
    }
}
