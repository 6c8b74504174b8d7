//! Seeded synthetic inputs for benchmarks, parity tests and `actionspot bench`: observations,
//! PSMs, PHMMs and candidate windows. Not used on the extraction path.

use crate::backend::Window;
use crate::model::phmm::{theta_of, Phmm};
use crate::model::psm::Psm;
use crate::rng::Rng;

/// Event flags with clustered events: a background rate plus bursts, like the recordings.
pub fn events(t: usize, density: f64, seed: u64) -> Vec<bool> {
    let mut rng = Rng::new(seed);
    let mut ev = vec![false; t];
    let mut k = 0;
    while k < t {
        if rng.bernoulli(density) {
            let burst = 1 + rng.below(4) as usize;
            for j in 0..burst {
                if k + 2 * j < t {
                    ev[k + 2 * j] = true;
                }
            }
            k += 2 * burst;
        } else {
            k += 1;
        }
    }
    ev
}

/// A PSM with random, clamped probabilities.
pub fn psm(ns: usize, seed: u64) -> Psm {
    let mut rng = Rng::new(seed);
    let p = (0..ns).map(|_| rng.range(0.01, 0.99)).collect();
    Psm::new(0.01, p).expect("valid by construction")
}

/// A left-to-right PHMM (band 1) whose means trace a reach of ~30 cm, metre units.
pub fn phmm(states: usize, seed: u64) -> Phmm {
    let mut rng = Rng::new(seed);
    let stay = 0.9;
    let transition = (0..states)
        .map(|i| {
            let mut row = vec![0.0; states];
            if i + 1 < states {
                row[i] = stay;
                row[i + 1] = 1.0 - stay;
            } else {
                row[i] = 1.0;
            }
            row
        })
        .collect();
    let mut initial = vec![0.0; states];
    initial[0] = 1.0;
    let mut w = Vec::new();
    let mut b = Vec::new();
    let mut cov = Vec::new();
    for i in 0..states {
        let f = i as f64 / states.max(2) as f64 - 0.5;
        w.push([
            [1.0 + rng.gauss(0.0, 0.05), 0.0, 0.0],
            [0.0, 1.0 + rng.gauss(0.0, 0.05), 0.0],
            [0.0, 0.0, 1.0],
        ]);
        b.push([0.3 * f, 0.1 * f * f, 0.05 * (3.0 * f).sin()]);
        let s2 = (0.01 + 0.01 * rng.uniform()).powi(2);
        cov.push([
            [s2, 0.3 * s2, 0.0],
            [0.3 * s2, s2, 0.1 * s2],
            [0.0, 0.1 * s2, 1.5 * s2],
        ]);
    }
    Phmm::new(initial, transition, w, b, cov).expect("valid by construction")
}

/// A random left-to-right PHMM for parity tests: any band up to `band`, random initial and
/// transition probabilities (some exactly zero), random W, and covariances from 1 mm to 10 cm
/// with random correlations.
pub fn random_phmm(states: usize, band: usize, seed: u64) -> Phmm {
    let mut rng = Rng::new(seed);
    let row = |rng: &mut Rng, from: usize, to: usize| {
        let mut p: Vec<f64> = (from..to)
            .map(|_| {
                if rng.bernoulli(0.2) {
                    0.0
                } else {
                    rng.range(0.01, 1.0)
                }
            })
            .collect();
        if p.iter().all(|&v| v == 0.0) {
            p[0] = 1.0;
        }
        let sum: f64 = p.iter().sum();
        p.iter_mut().for_each(|v| *v /= sum);
        p
    };
    let first = states.clamp(1, 3);
    let mut initial = vec![0.0; states];
    initial[..first].copy_from_slice(&row(&mut rng, 0, first));
    let transition = (0..states)
        .map(|i| {
            let to = (i + band + 1).min(states);
            let mut r = vec![0.0; states];
            r[i..to].copy_from_slice(&row(&mut rng, i, to));
            r
        })
        .collect();
    let mut w = Vec::new();
    let mut b = Vec::new();
    let mut cov = Vec::new();
    for _ in 0..states {
        w.push([0, 1, 2].map(|_| [0, 1, 2].map(|_| rng.range(-1.5, 1.5))));
        b.push([0, 1, 2].map(|_| rng.range(-0.3, 0.3)));
        // Sigma = A A^T + ridge, A with entries of a random scale: positive definite.
        let sd = 10f64.powf(rng.range(-3.0, -1.0));
        let a = [0, 1, 2].map(|_| [0, 1, 2].map(|_| rng.gauss(0.0, sd)));
        let mut c = [[0.0; 3]; 3];
        for r in 0..3 {
            for k in 0..3 {
                c[r][k] = (0..3).map(|m| a[r][m] * a[k][m]).sum::<f64>();
            }
            c[r][r] += sd * sd * 0.1;
        }
        for r in 0..3 {
            for k in 0..r {
                c[r][k] = c[k][r];
            }
        }
        cov.push(c);
    }
    Phmm::new(initial, transition, w, b, cov).expect("valid by construction")
}

/// A smooth random trajectory around (0, 0, 0.8) m with 2 mm noise.
pub fn trajectory(t: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = Rng::new(seed);
    let mut p = [0.0, 0.0, 0.8];
    let mut v = [0.0; 3];
    (0..t)
        .map(|_| {
            for k in 0..3 {
                v[k] = 0.95 * v[k] + rng.gauss(0.0, 0.002);
                p[k] += v[k];
                p[k] += 0.01 * ([0.0, 0.0, 0.8][k] - p[k]);
            }
            [0, 1, 2].map(|k| p[k] + rng.gauss(0.0, 0.002))
        })
        .collect()
}

/// `n` windows with lengths in [min_len, max_len] spread over a trajectory, cycling models.
pub fn windows(
    xyz: &[[f64; 3]],
    n: usize,
    min_len: usize,
    max_len: usize,
    n_models: usize,
    seed: u64,
) -> Vec<Window> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|i| {
            let len = rng.int_range(min_len as i64, max_len.min(xyz.len()) as i64) as usize;
            let start = rng.below((xyz.len() - len + 1) as u64) as usize;
            Window {
                end: crate::backend::EndStates::All,
                model: i % n_models.max(1),
                start,
                len,
                theta: theta_of(&xyz[start..start + len]),
            }
        })
        .collect()
}
