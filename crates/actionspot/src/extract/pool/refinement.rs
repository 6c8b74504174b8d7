//! Refinement: a finer local grid around each block's best windows.

use super::grid::{bounds, dedup, grid_stride};
use super::{combined, Features, PoolConfig};
use crate::backend::search::{nms, rank_order, Candidate};
use crate::model::{ActionModel, Weights};
use crate::params::Checked;

/// Windows of the refinement: per block of starts within `starts`, a local grid of starts and
/// ends (half the grid step) around the block's `refine_top` best windows by the combined
/// score, starting in the same block, minus those already scored.
pub fn refinement_windows(
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    weights: &[Weights],
    t: usize,
    cfg: &Checked<PoolConfig>,
    starts: std::ops::Range<usize>,
) -> Vec<Vec<(usize, usize)>> {
    let block = cfg.block_starts;
    models
        .iter()
        .enumerate()
        .map(|(m, model)| {
            let Some((lo, hi)) = bounds(model, t) else {
                return Vec::new();
            };
            let step = (grid_stride(model, cfg) / 2).max(1) as i64;
            let r = cfg.refine_radius as i64;
            let mut ws = Vec::new();
            let mut b0 = starts.start / block * block;
            while b0 < starts.end {
                let in_block = b0.max(starts.start)..(b0 + block).min(starts.end);
                b0 += block;
                let mut ranked: Vec<Candidate> = pools[m]
                    .iter()
                    .filter(|f| in_block.contains(&f.start))
                    .map(|f| Candidate {
                        start: f.start,
                        end: f.end,
                        score: combined(&weights[m], f, model),
                    })
                    .collect();
                ranked.sort_by(rank_order);
                for s in nms(&ranked, 0.7, cfg.refine_top) {
                    for da in -r..=r {
                        for db in -r..=r {
                            let a = s.start as i64 + da * step;
                            let b = s.end as i64 + db * step;
                            if a < 0 || b >= t as i64 || b < a || !in_block.contains(&(a as usize))
                            {
                                continue;
                            }
                            let len = (b - a + 1) as usize;
                            if len >= lo && len <= hi {
                                ws.push((a as usize, b as usize));
                            }
                        }
                    }
                }
            }
            let have: std::collections::HashSet<(usize, usize)> =
                pools[m].iter().map(|f| (f.start, f.end)).collect();
            dedup(&mut ws);
            ws.retain(|w| !have.contains(w));
            ws
        })
        .collect()
}
