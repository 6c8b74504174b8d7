//! CPU twin of `shaders/phmm_forward.wgsl`: log-likelihoods of many windows, in parallel over
//! windows. The backend runs the fast path (`phmm_fast`: log space, emission split, vectorised;
//! band 1 in f32 relative to a per-sample maximum, `phmm_f32`); `phmm_forward_oracle` runs
//! `Phmm::forward_to` (f64, log space, banded), the reference every fast path is tested against.

use super::phmm_fast::{self, Precision, Prepared, Scratch};
use crate::backend::Window;
use crate::error::{Error, Result};
use crate::model::phmm::Phmm;
use rayon::prelude::*;

/// Every window's log-likelihood with the default precision (`Precision::Mixed`).
pub fn phmm_forward(xyz: &[[f64; 3]], models: &[&Phmm], windows: &[Window]) -> Result<Vec<f64>> {
    phmm_forward_with(Precision::Mixed, xyz, models, windows)
}

/// `phmm_forward` with the fast kernel's precision chosen (`Precision::F64` is the f64 fast
/// path, measured beside the default in benches/phmm.rs).
pub fn phmm_forward_with(
    precision: Precision,
    xyz: &[[f64; 3]],
    models: &[&Phmm],
    windows: &[Window],
) -> Result<Vec<f64>> {
    forward_batch(precision, xyz, models, windows, |_| f64::NEG_INFINITY)
}

/// Every window through the fast kernel, in parallel, window `i` with floor `floor(i)`.
fn forward_batch(
    precision: Precision,
    xyz: &[[f64; 3]],
    models: &[&Phmm],
    windows: &[Window],
    floor: impl Fn(usize) -> f64 + Sync,
) -> Result<Vec<f64>> {
    check_windows(xyz.len(), models.len(), windows)?;
    let prepared: Vec<Prepared> = models.iter().map(|m| Prepared::new(m)).collect();
    Ok(windows
        .par_iter()
        .enumerate()
        .with_min_len(4)
        .map_init(Scratch::default, |sc, (i, w)| {
            phmm_fast::score_above(precision, &prepared, xyz, w, floor(i), sc)
        })
        .collect())
}

/// `phmm_forward`, except that a window may come out -inf once the kernel has proved its
/// log-likelihood below `floors[i]` (`Backend::phmm_forward_above`).
pub fn phmm_forward_above(
    xyz: &[[f64; 3]],
    models: &[&Phmm],
    windows: &[Window],
    floors: &[f64],
) -> Result<Vec<f64>> {
    if floors.len() != windows.len() {
        return Err(Error::usage(format!(
            "{} floors for {} windows",
            floors.len(),
            windows.len()
        )));
    }
    forward_batch(Precision::Mixed, xyz, models, windows, |i| floors[i])
}

/// The oracle: every window by `Phmm::forward_to`.
pub fn phmm_forward_oracle(
    xyz: &[[f64; 3]],
    models: &[&Phmm],
    windows: &[Window],
) -> Result<Vec<f64>> {
    check_windows(xyz.len(), models.len(), windows)?;
    Ok(windows
        .par_iter()
        .with_min_len(4)
        .map(|w| models[w.model].forward_to(&xyz[w.start..w.start + w.len], w.theta, w.end))
        .collect())
}

/// Shared by every backend: windows must lie inside the observation and name a model.
pub fn check_windows(t: usize, n_models: usize, windows: &[Window]) -> Result<()> {
    for (i, w) in windows.iter().enumerate() {
        if w.model >= n_models {
            return Err(Error::usage(format!(
                "window {i} names model {} of {n_models}",
                w.model
            )));
        }
        if w.len == 0 || w.start.checked_add(w.len).is_none_or(|e| e > t) {
            return Err(Error::usage(format!(
                "window {i} [{}, +{}) is empty or outside the observation of {t} samples",
                w.start, w.len
            )));
        }
    }
    Ok(())
}
