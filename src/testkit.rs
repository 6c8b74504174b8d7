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
