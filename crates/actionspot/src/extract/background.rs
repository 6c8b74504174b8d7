//! The background ("filler") model of keyword spotting: a model of everything that is not the
//! action, so a window is scored by a likelihood ratio against it rather than by an absolute
//! likelihood (an absolute PHMM likelihood is high for any slow, smooth motion).
//!
//! The PHMM explains a window's hand positions around the window's mean position theta
//! (Eq. 17: state means `W theta + b`). The background explains the same positions by one
//! Gaussian around theta, `x_k ~ N(theta, Sigma)`, with Sigma the spread of positions inside
//! windows of the action's typical length that are *not* the action: unlabelled spans, other
//! actions, other tasks' recordings. Both are densities of the same samples given the same
//! theta, so `phmm_mean - background_mean` is a per-sample log-likelihood ratio.
//!
//! A window's background log-likelihood takes O(1) from prefix sums of x and x x^T.

use crate::data::recording::Recording;
pub use crate::model::open::Background;

/// Smallest variance per axis (1 mm^2): a still hand must not make the background singular.
const MIN_VAR: f64 = 1e-6;

/// Fit on windows of `len` samples (stride len / 2) of `recordings`, each with the label of
/// the action to leave out (the action's own task) or None (other tasks: all of it is
/// background, even a label of the same name). None when there is no such window.
pub fn fit(recordings: &[(&Recording, Option<&str>)], len: usize) -> Option<Background> {
    let len = len.max(2);
    let mut s = [[0.0f64; 3]; 3];
    let (mut n, mut windows) = (0usize, 0usize);
    for &(rec, action) in recordings {
        let mask = action.map_or_else(|| vec![false; rec.len()], |a| rec.mask_of(a));
        let mut a = 0;
        while a + len <= rec.len() {
            if !mask[a..a + len].iter().any(|&m| m) {
                let w = &rec.xyz[a..a + len];
                let mut mu = [0.0; 3];
                for x in w {
                    (0..3).for_each(|i| mu[i] += x[i] / len as f64);
                }
                for x in w {
                    for i in 0..3 {
                        for j in 0..3 {
                            s[i][j] += (x[i] - mu[i]) * (x[j] - mu[j]);
                        }
                    }
                }
                n += len;
                windows += 1;
            }
            a += len / 2;
        }
    }
    if windows == 0 {
        return None;
    }
    let mut cov = s.map(|r| r.map(|v| v / n as f64));
    (0..3).for_each(|i| cov[i][i] = cov[i][i].max(MIN_VAR));
    let (precision, det) = invert3(&cov)?;
    Some(Background {
        precision,
        log_det: det.ln(),
        windows,
    })
}

/// Inverse and determinant of a symmetric positive definite 3x3 matrix.
fn invert3(m: &[[f64; 3]; 3]) -> Option<([[f64; 3]; 3], f64)> {
    let c = |i: usize, j: usize| {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
        m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = c(j, i) / det;
        }
    }
    Some((inv, det))
}

/// Prefix sums of one recording's positions, for O(1) window scores under any background.
/// Held from sample `origin` on, counted from the first sample, like `pool::Prefix`: a stream
/// appends samples and drops old ones, and windows score as offline.
pub struct BackgroundScorer {
    origin: usize,
    /// `sx[k - origin]` = sum of x over samples `< k`; `sxx` = sum of x x^T (upper triangle).
    sx: Vec<[f64; 3]>,
    sxx: Vec<[f64; 6]>,
}

const UPPER: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

impl BackgroundScorer {
    /// Prefix sums over every sample of `rec` (origin 0): the offline scorer.
    pub fn new(rec: &Recording) -> Self {
        let mut s = Self::empty();
        s.sx.reserve(rec.len());
        s.sxx.reserve(rec.len());
        for x in &rec.xyz {
            s.push(*x);
        }
        s
    }

    /// Before the first sample.
    pub fn empty() -> Self {
        BackgroundScorer {
            origin: 0,
            sx: vec![[0.0; 3]],
            sxx: vec![[0.0; 6]],
        }
    }

    /// Append the next sample.
    pub fn push(&mut self, x: [f64; 3]) {
        let (a, b) = (
            *self.sx.last().expect("never empty"),
            *self.sxx.last().expect("never empty"),
        );
        self.sx.push([0, 1, 2].map(|i| a[i] + x[i]));
        let mut q = [0.0; 6];
        for (u, &(i, j)) in UPPER.iter().enumerate() {
            q[u] = b[u] + x[i] * x[j];
        }
        self.sxx.push(q);
    }

    /// Drop the sums before sample `origin`.
    pub fn forget_before(&mut self, origin: usize) {
        if origin > self.origin {
            let cut = origin - self.origin;
            self.sx.drain(..cut);
            self.sxx.drain(..cut);
            self.origin = origin;
        }
    }

    /// Mean log-likelihood per sample of samples `start..=end` under `bg`, theta = their mean.
    pub fn mean_log_likelihood(&self, bg: &Background, start: usize, end: usize) -> f64 {
        let n = (end + 1 - start) as f64;
        let (start, end) = (start - self.origin, end - self.origin);
        let sum: Vec<f64> = (0..3)
            .map(|i| self.sx[end + 1][i] - self.sx[start][i])
            .collect();
        // Scatter about the mean: S = sum x x^T - n theta theta^T = sum x x^T - s s^T / n.
        let mut quad = 0.0;
        for (u, &(i, j)) in UPPER.iter().enumerate() {
            let s = self.sxx[end + 1][u] - self.sxx[start][u] - sum[i] * sum[j] / n;
            let weight = if i == j { 1.0 } else { 2.0 };
            quad += weight * bg.precision[i][j] * s;
        }
        -0.5 * (3.0 * (2.0 * std::f64::consts::PI).ln() + bg.log_det) - 0.5 * quad.max(0.0) / n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(xyz: Vec<[f64; 3]>, labels: &[Option<&str>]) -> Recording {
        let t = (0..xyz.len()).map(|k| k as f64 / 30.0).collect();
        Recording::new(t, vec![false; xyz.len()], xyz, labels).unwrap()
    }

    /// The O(1) window score equals the direct sum of Gaussian log-densities around the mean.
    #[test]
    fn prefix_score_equals_direct_density() {
        let mut rng = crate::rng::Rng::new(3);
        let xyz: Vec<[f64; 3]> = (0..200)
            .map(|k| {
                let s = k as f64 / 50.0;
                [
                    s.sin() + 0.01 * rng.normal(),
                    0.3 * s + 0.02 * rng.normal(),
                    0.5,
                ]
            })
            .collect();
        let r = rec(xyz.clone(), &[None; 200]);
        let bg = fit(&[(&r, Some("a"))], 40).unwrap();
        let scorer = BackgroundScorer::new(&r);
        for &(a, b) in &[(0, 39), (17, 120), (150, 199)] {
            let w = &xyz[a..=b];
            let n = w.len() as f64;
            let mu: Vec<f64> = (0..3)
                .map(|i| w.iter().map(|x| x[i]).sum::<f64>() / n)
                .collect();
            let direct: f64 = w
                .iter()
                .map(|x| {
                    let d: Vec<f64> = (0..3).map(|i| x[i] - mu[i]).collect();
                    let mut q = 0.0;
                    for i in 0..3 {
                        for j in 0..3 {
                            q += d[i] * bg.precision[i][j] * d[j];
                        }
                    }
                    -0.5 * (3.0 * (2.0 * std::f64::consts::PI).ln() + bg.log_det + q)
                })
                .sum::<f64>()
                / n;
            let fast = scorer.mean_log_likelihood(&bg, a, b);
            assert!((fast - direct).abs() < 1e-9, "{fast} vs {direct}");
        }
    }

    /// Windows holding the action are left out of the fit; nothing left gives None.
    #[test]
    fn fit_skips_the_action() {
        let xyz: Vec<[f64; 3]> = (0..100).map(|k| [k as f64 * 0.01, 0.0, 0.0]).collect();
        let all_a = rec(xyz.clone(), &[Some("a"); 100]);
        assert!(fit(&[(&all_a, Some("a"))], 20).is_none());
        let bg = fit(&[(&all_a, None)], 20).unwrap();
        assert_eq!(bg.windows, 9);
        assert!(bg.log_det.is_finite());
    }
}
