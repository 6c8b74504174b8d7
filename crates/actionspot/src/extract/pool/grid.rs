//! The trajectory model's proposals: a strided grid of (start, length) over its bounds.

use super::PoolConfig;
use crate::model::ActionModel;

/// Bounds of a model clamped to the observation (None when it cannot fit at all).
pub(super) fn bounds(model: &ActionModel, t: usize) -> Option<(usize, usize)> {
    (model.min_len <= t).then(|| (model.min_len, model.max_len.min(t)))
}

/// Grid step for a model: a fraction of its shortest typical length.
pub fn grid_stride(model: &ActionModel, cfg: &PoolConfig) -> usize {
    ((2 * model.min_len) as f64 * cfg.grid_stride)
        .round()
        .max(1.0) as usize
}

/// The grid lengths of a model: `grid_lengths` geometrically spaced between its bounds.
fn grid_lens(lo: usize, hi: usize, cfg: &PoolConfig) -> Vec<usize> {
    let n = cfg.grid_lengths;
    let mut lens: Vec<usize> = (0..n)
        .map(|k| {
            let f = if n == 1 {
                0.5
            } else {
                k as f64 / (n - 1) as f64
            };
            ((lo as f64).ln() + f * ((hi as f64).ln() - (lo as f64).ln()))
                .exp()
                .round() as usize
        })
        .map(|l| l.clamp(lo, hi))
        .collect();
    lens.dedup();
    lens
}

/// The grid windows whose start lies in `starts`: starts 0, s, 2s, ... for every grid length,
/// plus the last start of each length, so windows touching the end of the observation exist.
pub(super) fn grid_in(
    model: &ActionModel,
    t: usize,
    cfg: &PoolConfig,
    starts: std::ops::Range<usize>,
) -> Vec<(usize, usize)> {
    let Some((lo, hi)) = bounds(model, t) else {
        return Vec::new();
    };
    let s = grid_stride(model, cfg);
    let mut out = Vec::new();
    for len in grid_lens(lo, hi, cfg) {
        let mut a = starts.start.div_ceil(s) * s;
        while a < starts.end && a + len <= t {
            out.push((a, a + len - 1));
            a += s;
        }
        let last = t - len;
        if !last.is_multiple_of(s) && starts.contains(&last) {
            out.push((last, t - 1));
        }
    }
    out
}

/// The longest window any model's pool holds: a block of starts is complete once the
/// observation reaches this far past its end.
pub fn longest(models: &[&ActionModel]) -> usize {
    models.iter().map(|m| m.max_len).max().unwrap_or(0)
}

#[cfg(test)]
fn grid(model: &ActionModel, t: usize, cfg: &PoolConfig) -> Vec<(usize, usize)> {
    grid_in(model, t, cfg, 0..t)
}

pub(super) fn dedup(ws: &mut Vec<(usize, usize)>) {
    ws.sort_unstable();
    ws.dedup();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::pool::tests::model;

    #[test]
    fn grid_windows_respect_bounds_and_reach_the_end() {
        let m = model();
        let cfg = PoolConfig::default();
        let t = 700;
        let g = grid(&m, t, &cfg);
        assert!(!g.is_empty());
        for &(a, b) in &g {
            let len = b - a + 1;
            assert!(
                b < t && len >= m.min_len && len <= m.max_len.min(t),
                "{a} {b}"
            );
        }
        assert!(
            g.iter().any(|&(_, b)| b == t - 1),
            "no window ends at the last sample"
        );
        assert!(grid(&m, m.min_len - 1, &cfg).is_empty());
    }
}
