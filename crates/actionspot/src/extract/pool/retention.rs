//! Retention: per block of starts, its best and its best distinct windows.

use super::{combined, Features, PoolConfig};
use crate::backend::search::{nms_indices, rank_order, Candidate};
use crate::error::Result;
use crate::model::{ActionModel, Weights};
use crate::params::{Checked, ParamGuard};

/// Per block of starts, keep the `keep_per_block` best windows by the combined score, and the
/// `keep_per_block` best mutually distinct ones (greedy NMS at `nms_iou`), so a second
/// occurrence in the same block survives beside the near-copies of the best one. Ties by
/// `rank_order` (earlier start, then earlier end). At most 2 x `keep_per_block` windows per
/// block, sorted by (start, end). The windows of `pool` are distinct (every caller's are: a
/// pool's grid is deduplicated and its refinement leaves out what it holds), so a window is
/// kept by its position, with no set of keys: this runs at every poll of a live guess.
pub fn retain(
    pool: Vec<Features>,
    w: &Weights,
    model: &ActionModel,
    cfg: &Checked<PoolConfig>,
) -> Vec<Features> {
    debug_assert!(distinct(&pool), "retention of a pool with repeated windows");
    let block = cfg.block_starts;
    let cands: Vec<Candidate> = pool
        .iter()
        .map(|f| Candidate {
            start: f.start,
            end: f.end,
            score: combined(w, f, model),
        })
        .collect();
    let mut order: Vec<usize> = (0..pool.len()).collect();
    order.sort_by(|&x, &y| {
        let (a, b) = (&cands[x], &cands[y]);
        (a.start / block)
            .cmp(&(b.start / block))
            .then(rank_order(a, b))
    });
    let mut kept = vec![false; pool.len()];
    let mut ranked: Vec<Candidate> = Vec::new();
    for group in order.chunk_by(|&x, &y| cands[x].start / block == cands[y].start / block) {
        ranked.clear();
        ranked.extend(group.iter().map(|&i| cands[i]));
        for &i in group.iter().take(cfg.keep_per_block) {
            kept[i] = true;
        }
        for k in nms_indices(&ranked, cfg.nms_iou, cfg.keep_per_block) {
            kept[group[k]] = true;
        }
    }
    let mut out: Vec<Features> = pool
        .into_iter()
        .zip(kept)
        .filter_map(|(f, k)| k.then_some(f))
        .collect();
    out.sort_by_key(|f| (f.start, f.end));
    out
}

/// Whether no two windows of `pool` share a start and an end.
fn distinct(pool: &[Features]) -> bool {
    let mut keys: Vec<(usize, usize)> = pool.iter().map(|f| (f.start, f.end)).collect();
    keys.sort_unstable();
    keys.windows(2).all(|p| p[0] != p[1])
}

/// What retention at `keep` per block would have kept, from a pool retained at a larger keep
/// (or not at all). Exact: the best `keep` of a block's best `K >= keep` are its best `keep`,
/// and greedy NMS stopped at `keep` never reaches a window the wider NMS dropped (tested). So
/// one pass retained at the largest keep serves every smaller one.
pub fn narrow(
    pool: &[Features],
    w: &Weights,
    model: &ActionModel,
    cfg: &Checked<PoolConfig>,
    keep: usize,
) -> Result<Vec<Features>> {
    let cfg = PoolConfig {
        keep_per_block: keep,
        ..(**cfg).clone()
    }
    .check()?;
    Ok(retain(pool.to_vec(), w, model, &cfg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::backend::search::{interval_iou, nms};
    use crate::extract::combine::DEFAULT_WEIGHTS;
    use crate::extract::pool::tests::{long_recording, model, small_blocks};
    use crate::extract::pool::{pool, MAX_POOL};

    /// Narrowing a pool retained at a large keep gives the pool retained at the smaller keep,
    /// window for window; narrowing to the same keep changes nothing.
    #[test]
    fn narrowing_a_wide_pool_is_retention_at_the_smaller_keep() {
        let m = model();
        let rec = long_recording(2050);
        let w = [DEFAULT_WEIGHTS];
        let wide = pool(&Cpu, &rec, &[&m], &w, &small_blocks(40, 2)).unwrap();
        for keep in [1, 5, 12, 40] {
            let direct = pool(&Cpu, &rec, &[&m], &w, &small_blocks(keep, 2)).unwrap();
            let narrowed = narrow(&wide[0], &w[0], &m, &small_blocks(40, 2), keep).unwrap();
            assert_eq!(narrowed, direct[0], "keep {keep}");
            if keep < 40 {
                assert!(narrowed.len() < wide[0].len(), "keep {keep}: a weak test");
            }
        }
        let err = narrow(&wide[0], &w[0], &m, &small_blocks(40, 2), 0).unwrap_err();
        assert!(err.to_string().contains("keep_per_block"), "{err}");
    }

    /// Retention keeps, per block, the `keep` best windows of the unretained pool, unchanged,
    /// and its best mutually distinct ones: every dropped window overlaps (IoU >= nms_iou) a
    /// kept window that scores at least as well. So the overall best window survives, and so
    /// does a second occurrence beside the near-copies of the first.
    #[test]
    fn retention_keeps_each_blocks_best_and_distinct_windows() {
        let m = model();
        let rec = long_recording(2050);
        let w = [DEFAULT_WEIGHTS];
        let cfg = small_blocks(12, 2);
        let all = pool(&Cpu, &rec, &[&m], &w, &small_blocks(MAX_POOL, 2)).unwrap();
        let kept = pool(&Cpu, &rec, &[&m], &w, &cfg).unwrap();
        let score = |f: &Features| combined(&w[0], f, &m);
        let blocks = rec.len().div_ceil(300);
        assert!(kept[0].len() <= 24 * blocks && kept[0].len() >= blocks);
        assert!(all[0].len() > kept[0].len());
        for b in 0..blocks {
            let in_block = |f: &&Features| f.start / 300 == b;
            let mut full: Vec<f64> = all[0].iter().filter(in_block).map(score).collect();
            let mine: Vec<&Features> = kept[0].iter().filter(in_block).collect();
            full.sort_by(|x, y| y.total_cmp(x));
            assert!(mine.len() >= full.len().min(12), "block {b}");
            for s in &full[..full.len().min(12)] {
                assert!(
                    mine.iter().any(|f| score(f) == *s),
                    "block {b}: lost a top score"
                );
            }
            for f in &mine {
                assert!(all[0].contains(f), "retained window {f:?} changed");
            }
            // The block's distinct windows, computed directly: greedy NMS over its ranking.
            let mut ranked: Vec<Candidate> = all[0]
                .iter()
                .filter(in_block)
                .map(|f| Candidate {
                    start: f.start,
                    end: f.end,
                    score: score(f),
                })
                .collect();
            ranked.sort_by(rank_order);
            let distinct = nms(&ranked, cfg.nms_iou, usize::MAX);
            assert!(distinct.len() > 1, "block {b}: one site only, a weak test");
            for c in distinct.iter().take(12) {
                assert!(
                    mine.iter().any(|f| (f.start, f.end) == (c.start, c.end)),
                    "block {b}: lost distinct window {c:?}"
                );
            }
            if distinct.len() <= 12 {
                for f in all[0].iter().filter(in_block) {
                    assert!(mine.iter().any(|g| score(g) >= score(f)
                        && interval_iou(g.start, g.end, f.start, f.end) >= cfg.nms_iou));
                }
            }
        }
        let best = |p: &[Features]| p.iter().map(score).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(best(&kept[0]), best(&all[0]));
        assert!(kept[0]
            .windows(2)
            .all(|p| (p[0].start, p[0].end) < (p[1].start, p[1].end)));
    }
}
