//! The PSM part of a pool: per-tile best windows, thinned by NMS.

use super::grid::bounds;
use super::{longest, Held, PoolConfig};
use crate::backend::search::{nms, rank_order, Candidate, SearchSpec};
use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::model::ActionModel;

/// The PSM part of the pool: per-tile best windows, NMS-thinned.
pub fn psm_proposals(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    cfg: &PoolConfig,
) -> Result<Vec<Vec<Candidate>>> {
    Ok(thin(psm_tiles(backend, rec, models, cfg)?, cfg))
}

/// The PSM pass: per model, the best windows of every tile of starts (empty for a model whose
/// minimum length exceeds the observation).
pub fn psm_tiles(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    cfg: &PoolConfig,
) -> Result<Vec<Vec<Candidate>>> {
    tiles_of(backend, &rec.event, models, cfg)
}

/// Windows each PSM tile keeps: enough for NMS to choose the pool from.
fn per_tile(cfg: &PoolConfig, t: usize) -> usize {
    let tile = crate::backend::search::TILE_STARTS;
    match cfg.psm_per_block {
        None => (cfg.psm_oversample * cfg.psm_pool * tile).div_ceil(t.max(1)),
        Some(k) => (cfg.psm_oversample * k * tile).div_ceil(cfg.block_starts),
    }
    .clamp(4, 256)
}

/// `psm_tiles` over `event` (samples of an observation from a tile boundary on; candidates
/// index `event`).
fn tiles_of(
    backend: &dyn Backend,
    event: &[bool],
    models: &[&ActionModel],
    cfg: &PoolConfig,
) -> Result<Vec<Vec<Candidate>>> {
    let t = event.len();
    let per_tile = per_tile(cfg, t);
    let specs: Vec<SearchSpec> = models
        .iter()
        .filter_map(|m| {
            bounds(m, t).map(|(lo, hi)| SearchSpec {
                psm: &m.psm,
                min_len: lo,
                max_len: hi,
                k: per_tile,
            })
        })
        .collect();
    let mut lists = backend.psm_search_tiled(event, &specs)?.into_iter();
    Ok(models
        .iter()
        .map(|m| match bounds(m, t) {
            None => Vec::new(),
            Some(_) => lists.next().unwrap_or_default(),
        })
        .collect())
}

/// Rank each model's tile lists and keep `psm_pool` mutually distinct windows (NMS), or with
/// `psm_per_block`, each block's own best distinct windows (sorted by block, then rank).
pub fn thin(lists: Vec<Vec<Candidate>>, cfg: &PoolConfig) -> Vec<Vec<Candidate>> {
    lists
        .into_iter()
        .map(|mut l| match cfg.psm_per_block {
            None => {
                l.sort_by(rank_order);
                nms(&l, cfg.nms_iou, cfg.psm_pool)
            }
            Some(k) => {
                let block = cfg.block_starts;
                l.sort_by(|a, b| {
                    (a.start / block)
                        .cmp(&(b.start / block))
                        .then(rank_order(a, b))
                });
                l.chunk_by(|a, b| a.start / block == b.start / block)
                    .flat_map(|g| nms(g, cfg.nms_iou, k))
                    .collect()
            }
        })
        .collect()
}

/// The causal PSM proposals (`psm_per_block`) of the blocks of `starts`, from the samples an
/// observation holds (`held`, which must reach every window starting in `starts` that fits
/// the observation, and begin at a tile boundary at or before `starts.start`).
pub fn psm_blocks(
    backend: &dyn Backend,
    held: &Held,
    models: &[&ActionModel],
    cfg: &PoolConfig,
    starts: std::ops::Range<usize>,
) -> Result<Vec<Vec<Candidate>>> {
    debug_assert!(cfg.psm_per_block.is_some());
    let from = starts.start - held.origin();
    let to = (from + starts.len() + longest(models)).min(held.event.len());
    let lists = tiles_of(backend, &held.event[from..to], models, cfg)?
        .into_iter()
        .map(|l| {
            l.into_iter()
                .map(|c| Candidate {
                    start: c.start + starts.start,
                    end: c.end + starts.start,
                    ..c
                })
                .filter(|c| starts.contains(&c.start))
                .collect()
        })
        .collect();
    Ok(thin(lists, cfg))
}
