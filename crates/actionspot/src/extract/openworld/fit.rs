//! Fitting the verifier: logistic regression, the acceptance level, Platt scaling.

use super::verifier::{logit, sigmoid, CLAMP};
use super::{log_odds, NF};
use crate::data::recording::Run;
use crate::extract::combine::{self, HIT_IOU};
use crate::extract::pool::{Features, KEEP_PER_BLOCK};
use crate::model::open::{Background, OpenWorld, VERIFIER_LEN};

/// The calibrated confidence of a jointly decoded window of verifier margin `margin`:
/// P(true occurrence) by the model's Platt scaling (`OpenWorld::confidence`), None for files
/// calibrated before it.
pub fn confidence(open: &OpenWorld, margin: f64) -> Option<f64> {
    open.confidence.map(|[a, b]| sigmoid(a * margin + b))
}

/// Platt scaling (Platt 1999) of detections `(margin, hit)`: `[a, b]` maximising the
/// likelihood of P(hit) = sigmoid(a margin + b) against Platt's smoothed targets
/// ((N+ + 1) / (N+ + 2) for hits, 1 / (N- + 2) otherwise), so the fit stays finite when every
/// detection is a hit (then a constant (N+ + 1) / (N+ + 2)). Newton's method, 1-D features.
pub fn fit_platt(dets: &[(f64, bool)]) -> [f64; 2] {
    let pos = dets.iter().filter(|d| d.1).count() as f64;
    let neg = dets.len() as f64 - pos;
    let (hi, lo) = ((pos + 1.0) / (pos + 2.0), 1.0 / (neg + 2.0));
    let x: Vec<f64> = dets.iter().map(|d| d.0.clamp(-CLAMP, CLAMP)).collect();
    let y: Vec<f64> = dets.iter().map(|d| if d.1 { hi } else { lo }).collect();
    let mut w = [0.0, logit((pos + 1.0) / (pos + neg + 2.0))];
    for _ in 0..100 {
        let (mut g, mut h) = ([0.0; 2], [[1e-9, 0.0], [0.0, 1e-9]]);
        for (xi, yi) in x.iter().zip(&y) {
            let p = sigmoid(w[0] * xi + w[1]);
            let v = [*xi, 1.0];
            for i in 0..2 {
                g[i] += (p - yi) * v[i];
                for j in 0..2 {
                    h[i][j] += p * (1.0 - p) * v[i] * v[j];
                }
            }
        }
        let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        if det.is_nan() || det.abs() <= 1e-300 {
            break;
        }
        let step = [
            (h[1][1] * g[0] - h[0][1] * g[1]) / det,
            (h[0][0] * g[1] - h[1][0] * g[0]) / det,
        ];
        w = [w[0] - step[0], w[1] - step[1]];
        if step[0].abs().max(step[1].abs()) < 1e-10 {
            break;
        }
    }
    if w.iter().all(|v| v.is_finite()) {
        w
    } else {
        [0.0, logit((pos + 1.0) / (pos + neg + 2.0))]
    }
}

/// One labelled training candidate: features, and whether it is a true occurrence.
#[derive(Clone, Copy, Debug)]
pub struct Example {
    /// The candidate's verifier features.
    pub x: [f64; NF],
    /// Whether it matches a true occurrence (IoU >= 0.5).
    pub hit: bool,
}

/// Label a recording's candidates against its true occurrences (hit: IoU >= 0.5).
pub fn label(
    cands: &[Features],
    truth: &[Run],
    x: impl Fn(&Features) -> [f64; NF],
) -> Vec<Example> {
    cands
        .iter()
        .map(|f| Example {
            x: x(f),
            hit: combine::best_iou(f, truth) >= HIT_IOU,
        })
        .collect()
}

/// L2-regularised logistic regression (Newton's method on standardised features; the
/// penalty keeps it finite when the classes separate). Returns raw-feature coefficients
/// (intercept first). Without `use_bg` the likelihood-ratio feature's coefficient is 0.
pub fn fit_logistic(examples: &[Example], use_bg: bool) -> [f64; VERIFIER_LEN] {
    const D: usize = VERIFIER_LEN;
    let n = examples.len().max(1) as f64;
    let mut mu = [0.0; NF];
    let mut sd = [1.0; NF];
    for j in 0..NF {
        mu[j] = examples.iter().map(|e| e.x[j]).sum::<f64>() / n;
        let var = examples
            .iter()
            .map(|e| (e.x[j] - mu[j]).powi(2))
            .sum::<f64>()
            / n;
        sd[j] = if var > 1e-12 { var.sqrt() } else { 1.0 };
    }
    let mut active = [true; NF];
    active[1] = use_bg;
    let z = |e: &Example| -> [f64; D] {
        let mut v = [0.0; D];
        v[0] = 1.0;
        for j in 0..NF {
            if active[j] {
                v[j + 1] = (e.x[j] - mu[j]) / sd[j];
            }
        }
        v
    };
    const LAMBDA: f64 = 1.0;
    let mut beta = [0.0f64; D];
    for _ in 0..50 {
        let mut g = vec![0.0; D];
        let mut h = vec![vec![0.0; D]; D];
        for e in examples {
            let v = z(e);
            let p = sigmoid((0..D).map(|i| beta[i] * v[i]).sum());
            let y = e.hit as u8 as f64;
            for i in 0..D {
                g[i] += (p - y) * v[i];
                for j in 0..D {
                    h[i][j] += p * (1.0 - p) * v[i] * v[j];
                }
            }
        }
        for i in 1..D {
            g[i] += LAMBDA * beta[i];
            h[i][i] += LAMBDA;
        }
        h[0][0] += 1e-9;
        let Some(step) = solve(h, g) else { break };
        let mut change = 0.0f64;
        for i in 0..D {
            beta[i] -= step[i];
            change = change.max(step[i].abs());
        }
        if change < 1e-10 {
            break;
        }
    }
    // Back to raw features: beta_j (x_j - mu_j) / sd_j.
    let mut out = [0.0; D];
    out[0] = beta[0];
    for j in 0..NF {
        out[j + 1] = beta[j + 1] / sd[j];
        out[0] -= beta[j + 1] * mu[j] / sd[j];
    }
    out
}

/// Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-14 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            for k in c..n {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The acceptance probability maximising F1 on the training candidates (`n_truth` true
/// occurrences in all; those no candidate hits are misses at every level), and that F1.
pub fn fit_accept(examples: &[Example], v: &[f64; VERIFIER_LEN], n_truth: usize) -> (f64, f64) {
    let mut ranked: Vec<(f64, bool)> = examples
        .iter()
        .map(|e| (sigmoid(log_odds(v, &e.x)), e.hit))
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut best, mut h, mut fa) = ((0.5, 0.0), 0usize, 0usize);
    for (k, &(p, hit)) in ranked.iter().enumerate() {
        if hit {
            h += 1;
        } else {
            fa += 1;
        }
        // Cut between distinct probabilities only.
        if ranked.get(k + 1).is_some_and(|n| n.0 == p) {
            continue;
        }
        let f1 = 2.0 * h as f64 / (2 * h + fa + n_truth.saturating_sub(h)).max(1) as f64;
        if f1 > best.1 {
            let next = ranked.get(k + 1).map_or(0.0, |n| n.0);
            best = (0.5 * (p + next), f1);
        }
    }
    best
}

/// Fit an action's open-world calibration from labelled candidates.
pub fn fit(
    examples: &[Example],
    n_truth: usize,
    background: Option<Background>,
    use_bg: bool,
) -> OpenWorld {
    let use_bg = use_bg && background.is_some();
    let verifier = fit_logistic(examples, use_bg);
    let (accept, train_f1) = fit_accept(examples, &verifier, n_truth);
    OpenWorld {
        background: if use_bg { background } else { None },
        verifier,
        accept,
        positives: examples.iter().filter(|e| e.hit).count(),
        negatives: examples.iter().filter(|e| !e.hit).count(),
        train_f1,
        switch_cost: 0.0,
        jump_cost: None,
        chain_bonus: 0.0,
        next: Vec::new(),
        gap_cost: 0.0,
        joint_train_f1: 0.0,
        joint_keep: KEEP_PER_BLOCK,
        confidence: None,
        score_norm: false,
    }
}

#[cfg(test)]
mod tests {
    use super::super::verifier::sigmoid;
    use super::*;

    #[test]
    fn platt_scaling_is_calibrated_and_finite_on_all_hits() {
        // Hits more likely at larger margins: P(hit | m) = sigmoid(2 m - 1).
        let mut rng = crate::rng::Rng::new(9);
        let dets: Vec<(f64, bool)> = (0..4000)
            .map(|_| {
                let m = 3.0 * rng.normal();
                (m, rng.uniform() < sigmoid(2.0 * m - 1.0))
            })
            .collect();
        let [a, b] = fit_platt(&dets);
        assert!((a - 2.0).abs() < 0.3 && (b + 1.0).abs() < 0.3, "{a} {b}");
        // Every detection a hit: finite, constant (N + 1) / (N + 2).
        let all: Vec<(f64, bool)> = (0..98).map(|k| (k as f64 * 0.1, true)).collect();
        let [a, b] = fit_platt(&all);
        assert!(a.abs() < 1e-6, "{a}");
        assert!((sigmoid(b) - 99.0 / 100.0).abs() < 1e-6, "{b}");
        let mut o: OpenWorld = serde_json::from_str(
            r#"{"background":null,"verifier":[0,0,0,0,0,0,0,0],"accept":0.5,
                "positives":1,"negatives":1,"train_f1":1}"#,
        )
        .unwrap();
        assert_eq!(confidence(&o, 1.0), None);
        o.confidence = Some([a, b]);
        let c = confidence(&o, 1.0).unwrap();
        assert!((0.0..=1.0).contains(&c));
    }

    #[test]
    fn logistic_separates_and_accept_maximises_f1() {
        let mut rng = crate::rng::Rng::new(4);
        let examples: Vec<Example> = (0..400)
            .map(|k| {
                let hit = k % 5 == 0;
                let shift = if hit { 2.0 } else { -1.0 };
                Example {
                    x: [shift + rng.normal(), rng.normal(), 0.0, 0.0, 0.0, 0.0, 0.0],
                    hit,
                }
            })
            .collect();
        let w = fit_logistic(&examples, true);
        assert!(w[1] > 1.0, "margin is the informative feature: {w:?}");
        assert!(w[2].abs() < 0.5 * w[1], "noise feature: {w:?}");
        let (accept, f1) = fit_accept(&examples, &w, 80);
        assert!(f1 > 0.85 && accept > 0.0 && accept < 1.0, "{accept} {f1}");
        // Without the background feature its coefficient is exactly 0.
        assert_eq!(fit_logistic(&examples, false)[2], 0.0);
    }
}
