//! Unsupervised adaptation to one observation, as speech recognition adapts to a new speaker:
//! a first pass, an [`Adaptation`] estimated from its confident segments, a second pass with
//! the observation's positions transformed and the models' duration priors moved
//! ([`Extractor::with_adapt`](crate::extract::Extractor::with_adapt)). No label is read: the
//! estimate sees the observation and the first pass's detections only.
//!
//! **Transform** (MLLR of the means, applied inversely to the features). Trained PHMMs are
//! not translation invariant (W is far from I; the height row of W is near 0: a state's
//! height is absolute), so the map is affine. For each confident segment k (a window of
//! model m) and the current map, `x' = o + M^-1 (x - o - v)` (o the observation's mean
//! position; start M = I, v = 0), theta_k = the mean of the mapped window (Eq. 17's theta),
//! `mu_t = mu_{s_t}(theta_k)` with s_t the Viterbi state of mapped sample t. The new person's
//! positions are taken to be the model's means moved by one affine map,
//! `x_t - o ~ M (mu_t - o) + v = G u_t` with `G = [M v]` and `u_t = [mu_t - o; 1]`, and G
//! minimises
//!
//! `sum_t (d_t - G u_t)^T P_t (d_t - G u_t) + (tau / n) sum_t ((G - G0) u_t)^T P_t ((G - G0) u_t)`
//!
//! (`d_t = x_t - o`, P_t the inverse covariance of state s_t, n the aligned samples,
//! `G0 = [I 0]`, tau = [`AdaptOptions::prior_samples`]: a MAP estimate whose prior is worth
//! tau samples that fit the identity). With `g = vec(G)` row-major and `U_t = I (x) u_t^T`:
//! `H = sum U_t^T P_t U_t`, `b = sum U_t^T P_t d_t`, and `(1 + tau/n) H g = b + (tau/n) H
//! vec(G0)`. [`ITERATIONS`] rounds of align-then-solve; the observation is then mapped back
//! onto the model's person by `x' = o + M^-1 (x - o - v)`.
//!
//! **Tempo.** `r_k = ln(length_k) - log_mean_m` per confident segment; the tempo is
//! `median(r) * K / (K + tempo_prior)` for K segments (shrunk toward 0 when few), and every
//! model's duration prior moves by it: `log_mean += tempo`, its search bounds scaled by
//! `exp(tempo)` in the direction that widens them.
//!
//! Below [`AdaptOptions::min_samples`] aligned samples, or when M is not a plausible person
//! (a reflection, or a singular value outside [`MAX_SCALE`]^-1..[`MAX_SCALE`]), the transform
//! stays the identity; with no confident segment the tempo stays 0.

use crate::data::recording::Recording;
use crate::extract::detection::Detection;
use crate::model::phmm::{theta_of, Phmm};
use crate::model::ActionModel;
use nalgebra::{Matrix3, SMatrix, SVector};

/// Largest scale a transform may have along any direction (and 1 / it the smallest): a
/// person is not more than twice or half another's size; beyond it the estimate is noise.
pub const MAX_SCALE: f64 = 2.0;

/// How an [`Adaptation`] is estimated. The defaults were chosen on the synthetic tuning
/// people (`synth --subjects 3 --per-subject 4 --seed 100`, docs/generalise.md).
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
}

impl Default for AdaptOptions {
    fn default() -> Self {
        AdaptOptions {
            min_samples: 60,
            prior_samples: 100.0,
            tempo_prior: 2.0,
            transform: true,
            tempo: true,
        }
    }
}

/// What was estimated for one observation: the map of its positions onto the model's person
/// and the shift of its duration priors.
#[derive(Clone, Debug, PartialEq)]
pub struct Adaptation {
    /// M^-1: applied to positions about `origin` (the identity: unchanged).
    pub transform: [[f64; 3]; 3],
    /// o: the observation's mean position.
    pub origin: [f64; 3],
    /// v: subtracted before the transform.
    pub offset: [f64; 3],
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
            origin: [0.0; 3],
            offset: [0.0; 3],
            tempo: 0.0,
            segments: 0,
            samples: 0,
        }
    }

    /// Whether applying this changes nothing.
    pub fn is_identity(&self) -> bool {
        self.tempo == 0.0
            && self.transform == Adaptation::identity().transform
            && self.offset == [0.0; 3]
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
                .map(|d| {
                    ((d.end - d.start + 1) as f64).ln() - models[d.model].duration.log_mean
                })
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
            let o = theta_of(&rec.xyz);
            let mut g = G0;
            for _ in 0..ITERATIONS {
                let Some((next, n)) = solve(models, rec, &used, o, &g, opts) else {
                    break;
                };
                out.samples = n;
                g = next;
            }
            if g != G0 {
                let (m, v) = split(&g);
                if let Some(inv) = m.try_inverse() {
                    out.transform = [0, 1, 2].map(|r| [0, 1, 2].map(|c| inv[(r, c)]));
                    out.origin = o;
                    out.offset = [v[0], v[1], v[2]];
                }
            }
        }
        out
    }

    /// The observation mapped onto the model's person (`x' = o + M^-1 (x - o - v)`);
    /// everything else (times, events, labels, channels) unchanged.
    pub fn apply_recording(&self, rec: &Recording) -> Recording {
        let mut out = rec.clone();
        for p in &mut out.xyz {
            *p = self.map(p);
        }
        out
    }

    /// `o + M^-1 (x - o - v)` of one position.
    pub fn map(&self, p: &[f64; 3]) -> [f64; 3] {
        let (a, o, v) = (&self.transform, &self.origin, &self.offset);
        let d = [0, 1, 2].map(|k| p[k] - o[k] - v[k]);
        [0, 1, 2].map(|r| o[r] + a[r][0] * d[0] + a[r][1] * d[1] + a[r][2] * d[2])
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

/// Align-then-solve rounds of the transform: the alignment moves with the map.
pub const ITERATIONS: usize = 3;

/// `[I 0]`, row-major 3x4.
const G0: [f64; 12] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// M and v of a row-major `[M v]`.
fn split(g: &[f64; 12]) -> (Matrix3<f64>, [f64; 3]) {
    let m = Matrix3::new(g[0], g[1], g[2], g[4], g[5], g[6], g[8], g[9], g[10]);
    (m, [g[3], g[7], g[11]])
}

/// One align-then-solve round from the map `g`: the new `[M v]` and the samples behind it;
/// None when there are too few samples or the solution is no person's map.
fn solve(
    models: &[&ActionModel],
    rec: &Recording,
    segments: &[&Detection],
    o: [f64; 3],
    g: &[f64; 12],
    opts: &AdaptOptions,
) -> Option<([f64; 12], usize)> {
    let (m, v) = split(g);
    let inv = m.try_inverse()?;
    let now = Adaptation {
        transform: [0, 1, 2].map(|r| [0, 1, 2].map(|c| inv[(r, c)])),
        origin: o,
        offset: v,
        ..Adaptation::identity()
    };
    let mut h = SMatrix::<f64, 12, 12>::zeros();
    let mut b = SVector::<f64, 12>::zeros();
    let mut n = 0usize;
    for d in segments {
        let x = &rec.xyz[d.start..=d.end];
        let mapped: Vec<[f64; 3]> = x.iter().map(|p| now.map(p)).collect();
        let phmm = &models[d.model].phmm;
        let mu = phmm.means(theta_of(&mapped));
        for (xt, s) in x.iter().zip(viterbi(phmm, &mapped, &mu)) {
            let p = precision(phmm, s);
            let u = [mu[s][0] - o[0], mu[s][1] - o[1], mu[s][2] - o[2], 1.0];
            let dx = [0, 1, 2].map(|k| xt[k] - o[k]);
            // U^T P U and U^T P d, U = I (x) u^T (row r of G times u).
            for r in 0..3 {
                for c in 0..3 {
                    for a in 0..4 {
                        for e in 0..4 {
                            h[(4 * r + a, 4 * c + e)] += p[(r, c)] * u[a] * u[e];
                        }
                        b[4 * r + a] += p[(r, c)] * u[a] * dx[c];
                    }
                }
            }
            n += 1;
        }
    }
    if n < opts.min_samples.max(1) {
        return None;
    }
    let lambda = opts.prior_samples.max(0.0) / n as f64;
    let g0 = SVector::<f64, 12>::from_column_slice(&G0);
    let sol = (h * (1.0 + lambda)).lu().solve(&(b + h * g0 * lambda))?;
    let next: [f64; 12] = sol.as_slice().try_into().ok()?;
    plausible(&split(&next).0).then_some((next, n))
}

/// A reflection, a collapse or a blow-up is no person's movement.
fn plausible(m: &Matrix3<f64>) -> bool {
    if !m.iter().all(|v| v.is_finite()) || m.determinant() <= 0.0 {
        return false;
    }
    let sv = m.singular_values();
    sv.iter()
        .all(|&s| s <= MAX_SCALE && s >= 1.0 / MAX_SCALE && s.is_finite())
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
        assert!(p.windows(2).all(|w| w[1] >= w[0] && w[1] - w[0] <= phmm.band()));
    }

    #[test]
    fn implausible_maps_are_refused() {
        assert!(plausible(&Matrix3::identity()));
        assert!(!plausible(&(Matrix3::identity() * 3.0)));
        assert!(!plausible(&Matrix3::new(
            -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
        )));
        assert!(!plausible(&(Matrix3::identity() * f64::NAN)));
    }
}
