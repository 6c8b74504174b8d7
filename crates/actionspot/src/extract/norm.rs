//! Acceptance normalised per observation (`train --score-norm`): a person the models never saw
//! scores lower everywhere (other body, other speed), true occurrences and the rest alike, so a
//! threshold or verifier fitted on the training person's absolute scores rejects nearly all of
//! the new person's occurrences although their best windows still overlap the truth. Speech
//! recognition meets the same shift between speakers and normalises each score against the
//! speaker's own impostor distribution (z-norm): here each quantity is expressed against its
//! own distribution over the observation's candidates.
//!
//! A model's candidates (`openworld::candidates`: its disjoint occurrences at any score) tile
//! the observation, so nearly all of them are not the action: their median and spread are the
//! observation's background level. A quantity `x` becomes `(x - median) / spread`, the spread
//! 1.4826 x the median absolute deviation (the sd of a Gaussian; robust to the few true
//! occurrences among the candidates). Both need the whole observation and no labels: a stream
//! cannot know them before it ends (`watch` refuses such models).
//!
//! Two uses, each fitted on the same normalised quantities of the training recordings:
//! - the threshold of `--all` (`Calibration::norm_threshold`): on the combined score
//!   normalised over the recording's candidates, fitted on the calibration's held-out
//!   recordings (held-out people with `--subject-folds`);
//! - the open-world verifier (`OpenWorld::score_norm`): every feature normalised over the
//!   model's candidates in the observation, fitted on the training observation.

use crate::extract::combine;
use crate::extract::pool::Features;
use crate::model::{ActionModel, Weights};

/// The consistency constant of the median absolute deviation (1 / Phi^-1(3/4)): 1.4826 MAD
/// estimates the sd of a Gaussian.
const MAD_TO_SD: f64 = 1.482_602_218_505_602;

/// Smallest spread a quantity is divided by; a constant quantity (a feature that is 0 for
/// every window, as the rival feature with one task loaded) keeps spread 1.
const MIN_SPREAD: f64 = 1e-9;

/// Location and spread of one quantity over an observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Norm {
    /// The median over the observation's candidates.
    pub location: f64,
    /// 1.4826 x the median absolute deviation (an sd for a Gaussian); 1 for a constant quantity.
    pub spread: f64,
}

impl Norm {
    /// Leaves a quantity as it is.
    pub const IDENTITY: Norm = Norm {
        location: 0.0,
        spread: 1.0,
    };

    /// Median and 1.4826 MAD of the finite values (the mean absolute deviation from the
    /// median when more than half are equal, 1 when all are): exact, independent of their
    /// order. No finite value: the identity.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Norm {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Norm::IDENTITY;
        }
        v.sort_by(f64::total_cmp);
        let location = median(&v);
        let mut dev: Vec<f64> = v.iter().map(|x| (x - location).abs()).collect();
        dev.sort_by(f64::total_cmp);
        let mad = MAD_TO_SD * median(&dev);
        let spread = if mad > MIN_SPREAD {
            mad
        } else {
            let mean = dev.iter().sum::<f64>() / dev.len() as f64;
            if mean > MIN_SPREAD {
                mean
            } else {
                1.0
            }
        };
        Norm { location, spread }
    }

    /// `x` in units of the spread from the location.
    pub fn apply(&self, x: f64) -> f64 {
        (x - self.location) / self.spread
    }
}

/// Median of sorted values (the mean of the two middle ones for an even count).
fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Margin a verifier gives a window the models cannot score (`explained` false): never
/// accepted, never worth decoding, and still a finite number.
pub const UNEXPLAINED_MARGIN: f64 = -1e6;

/// Whether every score of a window is finite. An absolute threshold on a combined score
/// that weighs the PHMM never reaches a window the PHMM cannot explain (log-likelihood -inf:
/// the score is -inf); a normalised threshold, relative to an observation where many
/// candidates may be such windows, and a verifier, whose features clamp the -inf, could, so
/// both refuse them outright.
pub fn explained(f: &Features) -> bool {
    [f.psm, f.phmm_raw, f.phmm_mean, f.log_prior, f.channels]
        .iter()
        .all(|v| v.is_finite())
}

/// The combined scores of a model's candidates in `pool` (disjoint occurrences at any score,
/// `combine::occurrences`), what the threshold's normalisation is taken over.
pub fn candidate_scores(pool: &[Features], w: &Weights, m: &ActionModel) -> Vec<f64> {
    combine::occurrences(pool, w, m, f64::NEG_INFINITY, usize::MAX)
        .into_iter()
        .map(|(_, s)| s)
        .collect()
}

/// The combined score's normalisation over a model's candidates in `pool`.
pub fn score_norm(pool: &[Features], w: &Weights, m: &ActionModel) -> Norm {
    Norm::of(candidate_scores(pool, w, m))
}

/// One normalisation per verifier feature (`openworld::features`), over a model's candidates
/// in one observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureNorm<const N: usize>(pub [Norm; N]);

impl<const N: usize> FeatureNorm<N> {
    /// Each feature's `Norm::of` over the rows (one row per candidate).
    pub fn of(rows: &[[f64; N]]) -> Self {
        FeatureNorm(std::array::from_fn(|j| Norm::of(rows.iter().map(|r| r[j]))))
    }

    /// Every feature normalised.
    pub fn apply(&self, x: &[f64; N]) -> [f64; N] {
        std::array::from_fn(|j| self.0[j].apply(x[j]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    /// The claim of z-norm: a constant shift and positive scale of every score of an
    /// observation (a person who scores lower everywhere) leaves the normalised scores as
    /// they were.
    #[test]
    fn normalised_values_ignore_a_shift_and_scale_of_the_observation() {
        let mut rng = crate::rng::Rng::new(11);
        for case in 0..50 {
            let n = 1 + rng.below(60) as usize;
            let x: Vec<f64> = (0..n).map(|_| 10.0 * rng.normal()).collect();
            let (a, b) = (rng.range(0.01, 20.0), rng.range(-500.0, 500.0));
            let y: Vec<f64> = x.iter().map(|v| a * v + b).collect();
            let (nx, ny) = (Norm::of(x.iter().copied()), Norm::of(y.iter().copied()));
            for (u, v) in x.iter().zip(&y) {
                assert!(close(nx.apply(*u), ny.apply(*v)), "case {case}");
            }
        }
    }

    #[test]
    fn a_window_with_a_non_finite_score_is_not_explained() {
        let f = Features {
            start: 0,
            end: 9,
            psm: -3.0,
            phmm_raw: -40.0,
            phmm_mean: -4.0,
            log_prior: -1.0,
            channels: 0.0,
        };
        assert!(explained(&f));
        for bad in [f64::NEG_INFINITY, f64::NAN] {
            assert!(!explained(&Features { phmm_raw: bad, ..f }));
            assert!(!explained(&Features {
                phmm_mean: bad,
                ..f
            }));
            assert!(!explained(&Features { psm: bad, ..f }));
        }
    }

    #[test]
    fn median_and_mad_are_exact_and_order_free() {
        let n = Norm::of([5.0, 1.0, 3.0, f64::NAN, 2.0, f64::NEG_INFINITY]);
        // Finite: 1 2 3 5 -> median 2.5; |dev| 0.5 0.5 1.5 2.5 -> MAD 1.
        assert_eq!(n.location, 2.5);
        assert_eq!(n.spread, MAD_TO_SD);
        assert_eq!(
            Norm::of([2.0, 5.0, 3.0, 1.0]),
            Norm::of([1.0, 2.0, 3.0, 5.0])
        );
        // More than half equal: the mean absolute deviation; all equal: spread 1.
        let m = Norm::of([4.0, 4.0, 4.0, 8.0]);
        assert_eq!((m.location, m.spread), (4.0, 1.0));
        assert_eq!(
            Norm::of([7.0; 3]),
            Norm {
                location: 7.0,
                spread: 1.0
            }
        );
        assert_eq!(Norm::of([f64::NAN]), Norm::IDENTITY);
        assert_eq!(Norm::IDENTITY.apply(-3.25), -3.25);
    }

    #[test]
    fn feature_norms_are_per_column_and_shift_invariant() {
        let mut rng = crate::rng::Rng::new(3);
        let rows: Vec<[f64; 3]> = (0..40)
            .map(|_| [rng.normal(), 5.0 * rng.normal(), 0.0])
            .collect();
        let moved: Vec<[f64; 3]> = rows
            .iter()
            .map(|r| [2.0 * r[0] - 7.0, r[1] + 100.0, 0.0])
            .collect();
        let (a, b) = (FeatureNorm::of(&rows), FeatureNorm::of(&moved));
        for (r, m) in rows.iter().zip(&moved) {
            let (x, y) = (a.apply(r), b.apply(m));
            assert!((0..3).all(|j| close(x[j], y[j])), "{x:?} {y:?}");
            assert_eq!(x[2], 0.0);
        }
    }
}
