//! Position features that do not depend on where a person stands (`actionspot transform`):
//! a dataset rewritten with each recording's x, y, z replaced, labels, events and times kept.
//! Measured against the paper's absolute positions on held-out subjects and sensors
//! (docs/generalise.md); each uses the recording itself only (no labels), so applying it to
//! test data leaks nothing.

use crate::data::recording::Recording;
use crate::error::Result;
use std::str::FromStr;

/// Which position feature `transform` writes in place of x, y, z.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Features {
    /// Positions minus the recording's per-axis median (translation removed).
    Centred,
    /// Velocity (m/s): central differences over `VELOCITY_HALF` samples each side.
    Velocity,
}

impl FromStr for Features {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "centred" => Ok(Features::Centred),
            "velocity" => Ok(Features::Velocity),
            _ => Err(format!("expected centred or velocity, found {s:?}")),
        }
    }
}

/// Half-width of the velocity difference (samples): smooths sensor noise (about 0.1 s at
/// 30-60 Hz).
pub const VELOCITY_HALF: usize = 3;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `rec` with its positions replaced by `features`.
pub fn apply(rec: &Recording, features: Features) -> Result<Recording> {
    let n = rec.len();
    let xyz: Vec<[f64; 3]> = match features {
        Features::Centred => {
            let m = [0, 1, 2].map(|c| median(rec.xyz.iter().map(|p| p[c]).collect()));
            rec.xyz
                .iter()
                .map(|p| [p[0] - m[0], p[1] - m[1], p[2] - m[2]])
                .collect()
        }
        Features::Velocity => (0..n)
            .map(|k| {
                let (a, b) = (
                    k.saturating_sub(VELOCITY_HALF),
                    (k + VELOCITY_HALF).min(n - 1),
                );
                let dt = rec.t[b] - rec.t[a];
                if b == a || dt <= 0.0 {
                    return [0.0; 3];
                }
                [0, 1, 2].map(|c| (rec.xyz[b][c] - rec.xyz[a][c]) / dt)
            })
            .collect(),
    };
    let labels: Vec<Option<&str>> = (0..n).map(|k| rec.label(k)).collect();
    Recording::new(rec.t.clone(), rec.event.clone(), xyz, &labels)?
        .with_channels(rec.channels().to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centred_is_translation_free_and_velocity_is_the_slope() {
        let t: Vec<f64> = (0..20).map(|k| k as f64 * 0.1).collect();
        let a: Vec<[f64; 3]> = t.iter().map(|&t| [2.0 * t, 1.0, -t]).collect();
        let b: Vec<[f64; 3]> = a
            .iter()
            .map(|p| [p[0] + 5.0, p[1] - 3.0, p[2] + 0.5])
            .collect();
        let labels = vec![None; 20];
        let ra = Recording::new(t.clone(), vec![false; 20], a, &labels).unwrap();
        let rb = Recording::new(t, vec![false; 20], b, &labels).unwrap();
        let (ca, cb) = (
            apply(&ra, Features::Centred).unwrap(),
            apply(&rb, Features::Centred).unwrap(),
        );
        for (p, q) in ca.xyz.iter().zip(&cb.xyz) {
            for c in 0..3 {
                assert!((p[c] - q[c]).abs() < 1e-9);
            }
        }
        let v = apply(&rb, Features::Velocity).unwrap();
        assert!((v.xyz[10][0] - 2.0).abs() < 1e-9 && (v.xyz[10][2] + 1.0).abs() < 1e-9);
    }
}
