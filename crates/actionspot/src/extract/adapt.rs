//! Unsupervised adaptation to one observation, as speech recognition adapts to a new speaker:
//! a first pass, an [`Adaptation`] estimated from its confident segments, a second pass with
//! the observation's positions transformed and the models' duration priors moved
//! ([`Extractor::with_adapt`](crate::extract::Extractor::with_adapt)). No label is read: the
//! estimate sees the observation and the first pass's detections only. The first pass
//! ([`FirstPass`]): with open-world models, the windows `open` accepts (each model's
//! verifier, then one model per stretch of time); otherwise each model's best window and
//! every window `all` accepts under widened duration priors.
//!
//! **Shift** (the map of positions, `x' = A x + c`; A stays I, see below). The trained
//! PHMMs are not translation invariant: W is far from I (the height row of W is near 0: a
//! state's height is absolute), so where a person works matters. For each confident segment
//! (a window of model m) the Viterbi state s_t of each sample under m's PHMM at the mapped
//! window's theta (Eq. 17) gives the residual of the shifted sample,
//! `r_t = x_t + c - mu_{s_t}(theta + c) = (x_t - mu_{s_t}(theta)) + K_t c`, `K_t = I - W_{s_t}`
//! (theta the mean of the unmapped window): linear in c, so c minimises
//!
//! `sum_t r_t^T P_t r_t + tau c^T P c`
//!
//! (P_t the inverse covariance of state s_t, P their mean, tau = [`AdaptOptions::
//! prior_samples`]: a MAP estimate whose prior is worth tau samples at the identity):
//! `(sum K_t^T P_t K_t + tau P) c = -sum K_t^T P_t (x_t - mu_t)`. Along a direction where W
//! is I a shift changes no likelihood and the prior keeps it 0. [`ITERATIONS`] rounds of
//! align-then-solve. A general A (MLLR's full affine map, fitted as `x_t - o ~ M (mu_t - o) +
//! v`) was built and dropped: on the training person's own held-out recordings it moved
//! 0.2-0.4 away from I and drifted further each round (docs/generalise.md).
//!
//! **Tempo.** `r_k = ln(length_k) - log_mean_m` per confident segment (the windows' first
//! pass widens the duration priors to [`FIRST_PASS_LOG_SD`]: with the models' own priors its
//! windows keep the models' durations whatever the person's tempo; the verified first pass
//! keeps the models' own and reads a x0.7 tempo at about 40% of its size, docs/generalise.md);
//! the tempo is `median(r) * K / (K + tempo_prior)` for K segments (shrunk toward 0 when
//! few), and every model's duration prior moves by it: `log_mean += tempo`, its search
//! bounds scaled by `exp(tempo)` in the direction that widens them.
//!
//! Below [`AdaptOptions::min_samples`] aligned samples, or a shift beyond [`MAX_SHIFT`], the
//! map stays the identity; with no usable segment the tempo stays 0.

use crate::data::recording::Recording;
use crate::extract::detection::Detection;
use crate::model::phmm::{theta_of, Phmm};
use crate::model::ActionModel;
use nalgebra::{Matrix3, Vector3};

/// Largest shift of the map along any axis, in data units (metres): half a metre is where a
/// different person ends and a different scene begins.
pub const MAX_SHIFT: f64 = 0.5;

/// How an [`Adaptation`] is estimated. The defaults were set before any measurement, not
/// tuned (docs/generalise.md has what they gave).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptOptions {
    /// Fewer aligned samples than this: the transform stays the identity.
    pub min_samples: usize,
    /// tau: the identity prior's weight in samples.
    pub prior_samples: f64,
    /// The tempo's shrinkage, in segments.
    pub tempo_prior: f64,
    /// Estimate the transform (off: the tempo alone).
    pub transform: bool,
    /// Estimate the tempo (off: the transform alone).
    pub tempo: bool,
    /// Where the segments come from.
    pub first_pass: FirstPass,
}

/// The first pass that gives the estimate its segments (`Extractor::first_pass`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FirstPass {
    /// The windows `open` accepts (each model's verifier, then competition across models for
    /// shared time) under the models' own duration priors, when every model carries an
    /// open-world calibration: fewer, surer segments, one model per stretch of time;
    /// otherwise [`FirstPass::Windows`]. Chosen on the estimator test (docs/generalise.md).
    Verified,
    /// Each model's `combined` best window and every window `all` accepts, duration priors
    /// widened ([`first_pass_model`]).
    Windows,
}

impl Default for AdaptOptions {
    fn default() -> Self {
        AdaptOptions {
            min_samples: 60,
            prior_samples: 100.0,
            tempo_prior: 2.0,
            transform: true,
            tempo: true,
            first_pass: FirstPass::Verified,
        }
    }
}

impl AdaptOptions {
    /// The parts named: `both` (the default), `shift` or `tempo` alone (`--adapt WHAT`).
    pub fn named(what: &str) -> crate::error::Result<AdaptOptions> {
        let d = AdaptOptions::default();
        match what {
            "both" => Ok(d),
            "shift" => Ok(AdaptOptions { tempo: false, ..d }),
            "tempo" => Ok(AdaptOptions {
                transform: false,
                ..d
            }),
            _ => Err(crate::error::Error::usage(format!(
                "--adapt {what}: expected both, shift or tempo"
            ))),
        }
    }
}

/// What was estimated for one observation: the map of its positions onto the model's person
/// and the shift of its duration priors.
#[derive(Clone, Debug, PartialEq)]
pub struct Adaptation {
    /// A of the map `x' = A x + c` of the observation's positions (`M^-1`).
    pub transform: [[f64; 3]; 3],
    /// c of the map.
    pub shift: [f64; 3],
    /// ln of the observation's durations over the models': added to every `log_mean`.
    pub tempo: f64,
    /// Confident segments used.
    pub segments: usize,
    /// Aligned samples behind the transform.
    pub samples: usize,
}

impl Adaptation {
    /// Nothing changed.
    pub fn identity() -> Adaptation {
        Adaptation {
            transform: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            shift: [0.0; 3],
            tempo: 0.0,
            segments: 0,
            samples: 0,
        }
    }

    /// Whether applying this changes nothing.
    pub fn is_identity(&self) -> bool {
        self.tempo == 0.0
            && self.transform == Adaptation::identity().transform
            && self.shift == [0.0; 3]
    }

    /// Estimate from `segments` (first-pass detections of `models`, `Detection::model`
    /// indexing them) on `rec`. Segments outside the recording or of an unknown model are
    /// skipped.
    pub fn estimate(
        models: &[&ActionModel],
        rec: &Recording,
        segments: &[Detection],
        opts: &AdaptOptions,
    ) -> Adaptation {
        let mut out = Adaptation::identity();
        let used: Vec<&Detection> = segments
            .iter()
            .filter(|d| d.model < models.len() && d.start <= d.end && d.end < rec.len())
            .collect();
        out.segments = used.len();
        if used.is_empty() {
            return out;
        }
        if opts.tempo {
            let mut r: Vec<f64> = used
                .iter()
                .map(|d| ((d.end - d.start + 1) as f64).ln() - models[d.model].duration.log_mean)
                .collect();
            r.sort_by(f64::total_cmp);
            let k = r.len();
            let median = if k % 2 == 1 {
                r[k / 2]
            } else {
                0.5 * (r[k / 2 - 1] + r[k / 2])
            };
            let shrunk = median * k as f64 / (k as f64 + opts.tempo_prior.max(0.0));
            if shrunk.is_finite() {
                out.tempo = shrunk;
            }
        }
        if opts.transform {
            let mut map = Adaptation::identity();
            for _ in 0..ITERATIONS {
                let Some((next, n)) = solve(models, rec, &used, &map, opts) else {
                    break;
                };
                map = next;
                out.samples = n;
            }
            out.transform = map.transform;
            out.shift = map.shift;
        }
        out
    }

    /// The observation mapped onto the model's person (`x' = A x + c`);
    /// everything else (times, events, labels, channels) unchanged.
    pub fn apply_recording(&self, rec: &Recording) -> Recording {
        let mut out = rec.clone();
        for p in &mut out.xyz {
            *p = self.map(p);
        }
        out
    }

    /// `A x + c` of one position.
    pub fn map(&self, p: &[f64; 3]) -> [f64; 3] {
        let (a, c) = (&self.transform, &self.shift);
        [0, 1, 2].map(|r| a[r][0] * p[0] + a[r][1] * p[1] + a[r][2] * p[2] + c[r])
    }

    /// The model with its duration prior moved by the tempo; its search bounds widened by
    /// `exp(tempo)` (the shortest window shorter when faster, the longest longer when slower).
    pub fn apply_model(&self, m: &ActionModel) -> ActionModel {
        let mut out = m.clone();
        if self.tempo != 0.0 {
            out.duration.log_mean += self.tempo;
            let f = self.tempo.exp();
            if f < 1.0 {
                out.min_len = ((m.min_len as f64 * f).round() as usize).clamp(2, m.min_len);
            } else {
                out.max_len = ((m.max_len as f64 * f).round() as usize).max(m.max_len);
            }
        }
        out
    }
}

/// The first pass's duration prior spread (sd of ln length) at least: wide enough that a
/// person 35% faster is not pulled back to the model's durations.
pub const FIRST_PASS_LOG_SD: f64 = 1.0;

/// The first pass's model: `m` with its duration prior widened to [`FIRST_PASS_LOG_SD`].
pub fn first_pass_model(m: &ActionModel) -> ActionModel {
    let mut out = m.clone();
    out.duration.log_sd = out.duration.log_sd.max(FIRST_PASS_LOG_SD);
    out
}

/// Align-then-solve rounds of the transform: the alignment moves with the map.
pub const ITERATIONS: usize = 3;

/// One align-then-solve round from the current map: the next map and the samples behind it;
/// None when there are too few samples.
fn solve(
    models: &[&ActionModel],
    rec: &Recording,
    segments: &[&Detection],
    now: &Adaptation,
    opts: &AdaptOptions,
) -> Option<(Adaptation, usize)> {
    // sum K^T P K + tau P and sum K^T P (x - mu) over the aligned samples, K = I - W_s,
    // x and mu of the original positions (the map is c itself, not a step from `now`).
    let mut lhs = Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    let mut p_mean = Matrix3::<f64>::zeros();
    let mut n = 0usize;
    for d in segments {
        let x = &rec.xyz[d.start..=d.end];
        let mapped: Vec<[f64; 3]> = x.iter().map(|p| now.map(p)).collect();
        let phmm = &models[d.model].phmm;
        let mu_now = phmm.means(theta_of(&mapped));
        let mu = phmm.means(theta_of(x));
        for (xt, s) in x.iter().zip(viterbi(phmm, &mapped, &mu_now)) {
            let p = precision(phmm, s);
            let w = Matrix3::from_fn(|r, c| phmm.w()[s][r][c]);
            let k = Matrix3::identity() - w;
            let kp = k.transpose() * p;
            lhs += kp * k;
            rhs += kp * Vector3::new(xt[0] - mu[s][0], xt[1] - mu[s][1], xt[2] - mu[s][2]);
            p_mean += p;
            n += 1;
        }
    }
    if n < opts.min_samples.max(1) {
        return None;
    }
    p_mean /= n as f64;
    let c = (lhs + p_mean * opts.prior_samples.max(0.0))
        .lu()
        .solve(&(-rhs))?;
    let next = Adaptation {
        shift: [c[0], c[1], c[2]],
        ..Adaptation::identity()
    };
    next.shift
        .iter()
        .all(|v| v.is_finite() && v.abs() <= MAX_SHIFT)
        .then_some((next, n))
}

/// Sigma_s^-1 from the cached factor: L^-T L^-1.
fn precision(phmm: &Phmm, s: usize) -> Matrix3<f64> {
    let l = phmm.chol_inv(s);
    let li = Matrix3::new(l[0], 0.0, 0.0, l[1], l[2], 0.0, l[3], l[4], l[5]);
    li.transpose() * li
}

/// The most likely state of each sample of `x` under `phmm` at means `mu` (Viterbi, log
/// space, the left-to-right band). Ends in the best reachable state.
fn viterbi(phmm: &Phmm, x: &[[f64; 3]], mu: &[[f64; 3]]) -> Vec<usize> {
    let s = phmm.states();
    let bw = phmm.band();
    let t = x.len();
    if t == 0 || s == 0 {
        return Vec::new();
    }
    let mut delta: Vec<f64> = (0..s)
        .map(|j| phmm.ln_init(j) + phmm.ln_emission(j, &mu[j], &x[0]))
        .collect();
    // back[t * s + j]: the state before j at sample t.
    let mut back = vec![0usize; t * s];
    let mut next = vec![f64::NEG_INFINITY; s];
    for (ti, xt) in x.iter().enumerate().skip(1) {
        for j in 0..s {
            let (mut best, mut arg) = (f64::NEG_INFINITY, j);
            for d in 0..=bw.min(j) {
                let v = delta[j - d] + phmm.ln_trans(j - d, d);
                if v > best {
                    best = v;
                    arg = j - d;
                }
            }
            next[j] = if best == f64::NEG_INFINITY {
                best
            } else {
                best + phmm.ln_emission(j, &mu[j], xt)
            };
            back[ti * s + j] = arg;
        }
        std::mem::swap(&mut delta, &mut next);
    }
    let mut j = (0..s)
        .max_by(|&a, &b| delta[a].total_cmp(&delta[b]))
        .unwrap_or(0);
    let mut path = vec![0; t];
    for ti in (0..t).rev() {
        path[ti] = j;
        j = back[ti * s + j];
    }
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viterbi_follows_a_left_to_right_path() {
        let phmm = crate::testkit::phmm(4, 3);
        let x = crate::testkit::trajectory(40, 5);
        let mu = phmm.means(theta_of(&x));
        let p = viterbi(&phmm, &x, &mu);
        assert_eq!(p.len(), 40);
        assert!(p
            .windows(2)
            .all(|w| w[1] >= w[0] && w[1] - w[0] <= phmm.band()));
    }
}
