//! Candidate pools for extraction that works on realistic observations.
//!
//! The paper's 30 best PSM windows are near-copies of one window, so the PHMM chooses among
//! almost identical candidates. A pool here is the union of
//! 1. PSM windows spread over the observation: each tile of `search::TILE_STARTS` starts
//!    contributes its best windows (`Backend::psm_search_tiled`), then greedy non-maximum
//!    suppression keeps up to `psm_pool` windows whose pairwise IoU stays below `nms_iou`;
//! 2. windows proposed by the trajectory model: a strided grid of (start, length) over the
//!    model's length bounds, all scored by the batched PHMM forward pass;
//! 3. a refinement: around the best windows by the combined score, a finer local grid of
//!    starts and ends.
//!
//! Every window gets the features of the combined score (`combine`): PSM score, raw and mean
//! PHMM log-likelihood, log duration prior.

use crate::backend::{Backend, EndStates, Window};
use crate::error::Result;
use crate::model::{ActionModel, Weights};
use crate::phase::{bin_offsets, mask_from_prefix, prefix_counts};
use crate::recording::Recording;
use crate::search::{nms, rank_order, Candidate, SearchSpec};
use serde::Serialize;

#[derive(Clone, Debug)]
pub struct PoolConfig {
    /// Oversampling of the PSM pass: each tile of starts keeps its best
    /// `psm_oversample * psm_pool * TILE_STARTS / T` windows (4..=256), so NMS has enough
    /// distinct windows to choose `psm_pool` from.
    pub psm_oversample: usize,
    /// PSM windows kept after non-maximum suppression.
    pub psm_pool: usize,
    /// NMS overlap limit (IoU) for the PSM windows.
    pub nms_iou: f64,
    /// Grid: start stride as a fraction of the shortest training length (>= 1 sample).
    pub grid_stride: f64,
    /// Grid: number of lengths between the model's bounds (geometric spacing).
    pub grid_lengths: usize,
    /// Refinement: windows refined, and the local grid's half-width in steps.
    pub refine_top: usize,
    pub refine_radius: usize,
}

impl Default for PoolConfig {
    fn default() -> Self {
        PoolConfig {
            psm_oversample: 4,
            psm_pool: 200,
            nms_iou: 0.5,
            grid_stride: 0.1,
            grid_lengths: 12,
            refine_top: 8,
            refine_radius: 3,
        }
    }
}

/// One scored window of a pool.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Features {
    pub start: usize,
    pub end: usize,
    pub psm: f64,
    pub phmm_raw: f64,
    pub phmm_mean: f64,
    pub log_prior: f64,
}

impl Features {
    pub fn len(&self) -> usize {
        self.end - self.start + 1
    }
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// The combined score (see `combine`): a weighted sum of the features, the raw log-likelihood
/// scaled by the action's typical length so all terms are per-action comparable.
pub fn combined(w: &Weights, f: &Features, model: &ActionModel) -> f64 {
    let typical = model.duration.log_mean.exp();
    w.phmm_mean * f.phmm_mean
        + w.phmm_raw * f.phmm_raw / typical
        + w.psm * f.psm
        + w.duration * f.log_prior
}

/// Bounds of a model clamped to the observation (None when it cannot fit at all).
fn bounds(model: &ActionModel, t: usize) -> Option<(usize, usize)> {
    (model.min_len <= t).then(|| (model.min_len, model.max_len.min(t)))
}

/// Grid step for a model: a fraction of its shortest typical length.
fn stride(model: &ActionModel, cfg: &PoolConfig) -> usize {
    ((2 * model.min_len) as f64 * cfg.grid_stride)
        .round()
        .max(1.0) as usize
}

fn grid(model: &ActionModel, t: usize, cfg: &PoolConfig) -> Vec<(usize, usize)> {
    let Some((lo, hi)) = bounds(model, t) else {
        return Vec::new();
    };
    let n = cfg.grid_lengths.max(1);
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
    let s = stride(model, cfg);
    let mut out = Vec::new();
    for &len in &lens {
        let mut a = 0;
        while a + len <= t {
            out.push((a, a + len - 1));
            a += s;
        }
        // The last start, so windows touching the end of the observation exist.
        if !(t - len).is_multiple_of(s) {
            out.push((t - len, t - 1));
        }
    }
    out
}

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
    let t = rec.len();
    let per_tile = (cfg.psm_oversample * cfg.psm_pool * crate::search::TILE_STARTS)
        .div_ceil(t.max(1))
        .clamp(4, 256);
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
    let mut lists = backend.psm_search_tiled(&rec.event, &specs)?.into_iter();
    Ok(models
        .iter()
        .map(|m| match bounds(m, t) {
            None => Vec::new(),
            Some(_) => lists.next().unwrap_or_default(),
        })
        .collect())
}

/// Rank each model's tile lists and keep `psm_pool` mutually distinct windows (NMS).
pub fn thin(lists: Vec<Vec<Candidate>>, cfg: &PoolConfig) -> Vec<Vec<Candidate>> {
    lists
        .into_iter()
        .map(|mut l| {
            l.sort_by(rank_order);
            nms(&l, cfg.nms_iou, cfg.psm_pool)
        })
        .collect()
}

/// Score windows `(start, end)` of each model: one batched forward pass for all of them.
pub fn score_windows(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    windows: &[Vec<(usize, usize)>],
) -> Result<Vec<Vec<Features>>> {
    let c = prefix_counts(&rec.event);
    // Prefix sums of positions give every window's theta in O(1).
    let mut ps = vec![[0.0f64; 3]; rec.len() + 1];
    for (k, p) in rec.xyz.iter().enumerate() {
        ps[k + 1] = [ps[k][0] + p[0], ps[k][1] + p[1], ps[k][2] + p[2]];
    }
    let mut batch = Vec::new();
    for (m, ws) in windows.iter().enumerate() {
        for &(a, b) in ws {
            let n = (b - a + 1) as f64;
            let theta = [0, 1, 2].map(|k| (ps[b + 1][k] - ps[a][k]) / n);
            batch.push(Window {
                end: EndStates::Tail,
                model: m,
                start: a,
                len: b - a + 1,
                theta,
            });
        }
    }
    let phmms: Vec<_> = models.iter().map(|m| &m.phmm).collect();
    let ll = backend.phmm_forward(&rec.xyz, &phmms, &batch)?;
    let mut at = 0;
    Ok(windows
        .iter()
        .enumerate()
        .map(|(m, ws)| {
            let model = models[m];
            let ns = model.psm.states();
            ws.iter()
                .map(|&(a, b)| {
                    let len = b - a + 1;
                    let psm = model
                        .psm
                        .score_mask(mask_from_prefix(&c, a, &bin_offsets(len, ns)));
                    let raw = ll[at];
                    at += 1;
                    Features {
                        start: a,
                        end: b,
                        psm,
                        phmm_raw: raw,
                        phmm_mean: raw / len as f64,
                        log_prior: model.duration.log_prior(len),
                    }
                })
                .collect()
        })
        .collect())
}

fn dedup(ws: &mut Vec<(usize, usize)>) {
    ws.sort_unstable();
    ws.dedup();
}

/// PSM proposals and the PHMM grid, scored (no refinement): what calibration fits on.
pub fn coarse_pool(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    cfg: &PoolConfig,
) -> Result<Vec<Vec<Features>>> {
    let psm = psm_proposals(backend, rec, models, cfg)?;
    let windows = coarse_windows(&psm, models, rec.len(), cfg);
    score_windows(backend, rec, models, &windows)
}

/// The PSM proposals merged with each model's PHMM grid, deduplicated.
pub fn coarse_windows(
    psm: &[Vec<Candidate>],
    models: &[&ActionModel],
    t: usize,
    cfg: &PoolConfig,
) -> Vec<Vec<(usize, usize)>> {
    models
        .iter()
        .zip(psm)
        .map(|(m, p)| {
            let mut ws: Vec<(usize, usize)> = p.iter().map(|c| (c.start, c.end)).collect();
            ws.extend(grid(m, t, cfg));
            dedup(&mut ws);
            ws
        })
        .collect()
}

/// The full pool: coarse pool, then a finer grid around the best windows by `weights[m]`.
pub fn pool(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    weights: &[Weights],
    cfg: &PoolConfig,
) -> Result<Vec<Vec<Features>>> {
    let mut pools = coarse_pool(backend, rec, models, cfg)?;
    let extra = refinement_windows(&pools, models, weights, rec.len(), cfg);
    let refined = score_windows(backend, rec, models, &extra)?;
    for (p, r) in pools.iter_mut().zip(refined) {
        p.extend(r);
    }
    Ok(pools)
}

/// Windows of the refinement: a local grid of starts and ends (half the grid step) around the
/// `refine_top` best windows of each pool by the combined score, minus those already scored.
pub fn refinement_windows(
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    weights: &[Weights],
    t: usize,
    cfg: &PoolConfig,
) -> Vec<Vec<(usize, usize)>> {
    models
        .iter()
        .enumerate()
        .map(|(m, model)| {
            let Some((lo, hi)) = bounds(model, t) else {
                return Vec::new();
            };
            let mut ranked: Vec<Candidate> = pools[m]
                .iter()
                .map(|f| Candidate {
                    start: f.start,
                    end: f.end,
                    score: combined(&weights[m], f, model),
                })
                .collect();
            ranked.sort_by(rank_order);
            let seeds = nms(&ranked, 0.7, cfg.refine_top);
            let step = (stride(model, cfg) / 2).max(1) as i64;
            let r = cfg.refine_radius as i64;
            let mut ws = Vec::new();
            for s in seeds {
                for da in -r..=r {
                    for db in -r..=r {
                        let a = s.start as i64 + da * step;
                        let b = s.end as i64 + db * step;
                        if a < 0 || b >= t as i64 || b < a {
                            continue;
                        }
                        let len = (b - a + 1) as usize;
                        if len >= lo && len <= hi {
                            ws.push((a as usize, b as usize));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::search::interval_iou;

    fn model() -> ActionModel {
        let synth = crate::synth::generate(5);
        let recs: Vec<crate::dataset::NamedRecording> = synth
            .into_iter()
            .filter(|r| r.task == "milk_pouring")
            .take(6)
            .map(|r| crate::dataset::NamedRecording {
                name: r.name,
                path: "x".into(),
                rec: r.rec,
            })
            .collect();
        let task = crate::dataset::Task {
            name: "milk_pouring".into(),
            recordings: recs,
        };
        let cfg = crate::train::TrainConfig {
            phmm_states: 8,
            ..Default::default()
        };
        crate::train::train_action(&task, "grasp", &[0, 1, 2, 3, 4, 5], &cfg)
            .unwrap()
            .0
    }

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

    #[test]
    fn pools_are_diverse_scored_and_refined() {
        let m = model();
        let rec = &crate::synth::generate(6)[3].rec;
        let cfg = PoolConfig::default();
        let psm = psm_proposals(&Cpu, rec, &[&m], &cfg).unwrap();
        for (i, a) in psm[0].iter().enumerate() {
            for b in &psm[0][i + 1..] {
                assert!(interval_iou(a.start, a.end, b.start, b.end) < cfg.nms_iou);
            }
        }
        let coarse = coarse_pool(&Cpu, rec, &[&m], &cfg).unwrap();
        let full = pool(&Cpu, rec, &[&m], &[crate::combine::DEFAULT_WEIGHTS], &cfg).unwrap();
        assert!(
            full[0].len() > coarse[0].len(),
            "refinement added no window"
        );
        for f in &full[0] {
            let direct = m.phmm.forward_to(
                &rec.xyz[f.start..=f.end],
                crate::phmm::theta_of(&rec.xyz[f.start..=f.end]),
                EndStates::Tail,
            );
            assert!(
                (f.phmm_raw - direct).abs() <= 1e-9 * direct.abs().max(1.0) || f.phmm_raw == direct
            );
            assert_eq!(f.psm, m.psm.score(&rec.event[f.start..=f.end]));
        }
    }
}
