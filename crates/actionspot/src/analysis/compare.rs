//! Histogram distances between PSMs (Section 3.2.1, Fig. 19).
//!
//! A PSM is compared through its **normalised event-probability histogram**
//! `h_i = p_i / sum_j p_j` (the stored, clamped p_event, so no bin is zero and the sum is
//! positive). On a grid of Ns bins of width 1/Ns:
//! - Earth Mover's distance (1-D): `EMD = sum_i |H_i - G_i| / Ns` with H, G the cumulative
//!   sums; it is in phase units, between 0 and 1.
//! - chi-squared: `0.5 sum_i (h_i - g_i)^2 / (h_i + g_i)`, between 0 and 1.
//! - quadratic form: `sqrt((h - g)^T A (h - g))` with `A_ij = 1 - |i - j| / (Ns - 1)`
//!   (`A = [1]` when Ns = 1); A is not positive definite, but on differences of histograms
//!   (which sum to 0) the form equals `(1/(Ns-1)) sum_ij |i-j| d_i d_j` negated, which is never
//!   negative; rounding below 0 is clamped.
//!
//! Models with different Ns are resampled to a common grid of lcm(Ns_a, Ns_b) bins, splitting
//! each bin's mass evenly (the piecewise-uniform density is unchanged; the discrete distances
//! still depend a little on the grid, EMD least). A common grid above [`MAX_GRID`] bins is
//! refused with an error.

use crate::error::{Error, Result};
use serde::Serialize;

/// Largest common grid of two models' bins (lcm of their Ns): bounds the work and memory of
/// one comparison.
pub const MAX_GRID: usize = 4096;

/// A histogram distance between two PSMs' normalised event probabilities (the module doc has
/// the formulas).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Distance {
    /// Earth Mover's distance in phase units, in [0, 1]: how far the event mass must move.
    Emd,
    /// Chi-squared distance, in [0, 1]: bin by bin, blind to how far apart bins are.
    ChiSquared,
    /// Quadratic-form distance with the bins' proximity as weights.
    QuadraticForm,
}

/// Every distance, in report order.
pub const DISTANCES: [Distance; 3] = [Distance::Emd, Distance::ChiSquared, Distance::QuadraticForm];

impl Distance {
    /// The name reports and JSON use (snake case, as serialised).
    pub fn name(self) -> &'static str {
        match self {
            Distance::Emd => "emd",
            Distance::ChiSquared => "chi_squared",
            Distance::QuadraticForm => "quadratic_form",
        }
    }
}

/// `p / sum p`; an all-zero input stays zero.
pub fn normalise(p: &[f64]) -> Vec<f64> {
    let s: f64 = p.iter().sum();
    if s > 0.0 {
        p.iter().map(|x| x / s).collect()
    } else {
        p.to_vec()
    }
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// Split every bin into `k` equal parts.
fn refine(h: &[f64], k: usize) -> Vec<f64> {
    h.iter()
        .flat_map(|&x| std::iter::repeat_n(x / k as f64, k))
        .collect()
}

/// Both histograms on their common grid.
pub fn common_grid(h: &[f64], g: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    if h.is_empty() || g.is_empty() {
        return Err(Error::usage("cannot compare an empty histogram"));
    }
    let l = h.len() / gcd(h.len(), g.len()) * g.len();
    if l > MAX_GRID {
        return Err(Error::usage(format!(
            "models with {} and {} bins need a common grid of {l} bins (more than {MAX_GRID})",
            h.len(),
            g.len()
        )));
    }
    Ok((refine(h, l / h.len()), refine(g, l / g.len())))
}

/// Distance between two normalised histograms on the same grid.
pub fn distance(d: Distance, h: &[f64], g: &[f64]) -> f64 {
    assert_eq!(h.len(), g.len());
    let ns = h.len();
    match d {
        Distance::Emd => {
            let (mut ch, mut cg, mut s) = (0.0, 0.0, 0.0);
            for i in 0..ns {
                ch += h[i];
                cg += g[i];
                s += (ch - cg).abs();
            }
            s / ns as f64
        }
        Distance::ChiSquared => {
            0.5 * h
                .iter()
                .zip(g)
                .filter(|(a, b)| *a + *b > 0.0)
                .map(|(a, b)| (a - b).powi(2) / (a + b))
                .sum::<f64>()
        }
        Distance::QuadraticForm => {
            let diff: Vec<f64> = h.iter().zip(g).map(|(a, b)| a - b).collect();
            let mut s = 0.0;
            for i in 0..ns {
                for j in 0..ns {
                    let a = if ns == 1 {
                        1.0
                    } else {
                        1.0 - (i as f64 - j as f64).abs() / (ns - 1) as f64
                    };
                    s += diff[i] * a * diff[j];
                }
            }
            s.max(0.0).sqrt()
        }
    }
}

/// Distance between two PSMs' event probabilities (normalised here, resampled if needed).
pub fn model_distance(d: Distance, p: &[f64], q: &[f64]) -> Result<f64> {
    let (h, g) = common_grid(&normalise(p), &normalise(q))?;
    Ok(distance(d, &h, &g))
}

/// The symmetric matrix of one distance over a list of models' p_event.
pub fn matrix(d: Distance, models: &[&[f64]]) -> Result<Vec<Vec<f64>>> {
    let n = models.len();
    let mut m = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in i + 1..n {
            let v = model_distance(d, models[i], models[j])?;
            m[i][j] = v;
            m[j][i] = v;
        }
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_distances() {
        let h = [1.0, 0.0, 0.0];
        let g = [0.0, 0.0, 1.0];
        // Cumulative: (1,1,1) vs (0,0,1): |1|+|1|+0 = 2, times 1/3.
        assert!((distance(Distance::Emd, &h, &g) - 2.0 / 3.0).abs() < 1e-15);
        // Disjoint support: 0.5 (1 + 1) = 1.
        assert!((distance(Distance::ChiSquared, &h, &g) - 1.0).abs() < 1e-15);
        // d = (1, 0, -1): A00 = A22 = 1, A02 = 0: 1 + 1 = 2 -> sqrt 2.
        assert!((distance(Distance::QuadraticForm, &h, &g) - 2f64.sqrt()).abs() < 1e-15);
        let a = [0.5, 0.5, 0.0];
        let b = [0.0, 0.5, 0.5];
        // Cumulative (0.5, 1, 1) vs (0, 0.5, 1): 0.5 + 0.5 = 1 -> 1/3.
        assert!((distance(Distance::Emd, &a, &b) - 1.0 / 3.0).abs() < 1e-15);
        // 0.5 (0.25/0.5 + 0 + 0.25/0.5) = 0.5.
        assert!((distance(Distance::ChiSquared, &a, &b) - 0.5).abs() < 1e-15);
        // d = (0.5, 0, -0.5): 0.25 + 0.25 + 2 * 0 * ... = 0.5, cross term A02 = 0 -> sqrt 0.5.
        assert!((distance(Distance::QuadraticForm, &a, &b) - 0.5f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn symmetric_and_zero_on_the_diagonal() {
        let ps: Vec<Vec<f64>> = vec![
            vec![0.01, 0.5, 0.9, 0.2],
            vec![0.3, 0.3, 0.3, 0.3],
            vec![0.99, 0.01, 0.01, 0.5],
        ];
        let refs: Vec<&[f64]> = ps.iter().map(|p| &p[..]).collect();
        for d in DISTANCES {
            let m = matrix(d, &refs).unwrap();
            for i in 0..3 {
                assert_eq!(model_distance(d, &ps[i], &ps[i]).unwrap(), 0.0);
                for j in 0..3 {
                    assert_eq!(m[i][j], m[j][i]);
                    if i != j {
                        assert!(m[i][j] > 0.0, "{d:?} {i} {j}");
                    }
                }
            }
        }
    }

    #[test]
    fn normalisation_and_resampling() {
        // Scaling p does not change the distance: only the shape is compared.
        let p = [0.2, 0.4, 0.1];
        let q = [0.1, 0.2, 0.05];
        assert_eq!(model_distance(Distance::Emd, &p, &q).unwrap(), 0.0);
        // 2 bins vs 4 bins: (0.5,0.5) resampled is uniform on 4 bins = the same as (1,1,1,1).
        let e = model_distance(Distance::Emd, &[0.3, 0.3], &[0.2, 0.2, 0.2, 0.2]).unwrap();
        assert!(e.abs() < 1e-15);
        // Refining both grids changes EMD little.
        let a = normalise(&[0.7, 0.1, 0.2]);
        let b = normalise(&[0.1, 0.1, 0.8]);
        let coarse = distance(Distance::Emd, &a, &b);
        let fine = distance(Distance::Emd, &refine(&a, 4), &refine(&b, 4));
        assert!((coarse - fine).abs() < 0.05, "{coarse} {fine}");
        assert!(common_grid(&[1.0; 100], &[1.0; 101]).is_err());
        assert!(common_grid(&[1.0; 63], &[1.0; 64]).is_ok());
    }
}
