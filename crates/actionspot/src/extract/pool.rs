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
//!
//! **Memory.** Windows are grouped by start into blocks of `block_starts` samples. Refinement
//! and retention work per block: each block refines around its own best windows and keeps its
//! `keep_per_block` best windows by the combined score and as many mutually distinct ones
//! (`retain`). The observation is processed `chunk_blocks` blocks at a time (`stream`), so the
//! grid of the whole observation (about 2 windows per sample and model) never exists at once:
//! memory is the observation, one chunk's windows, and the retained pools. Task decoding is fed
//! each chunk's windows before retention (`extract::select::scan`). A block depends only on its
//! own windows, so the result does not depend on `chunk_blocks` (tested).

use crate::backend::search::{nms, rank_order, Candidate, SearchSpec};
use crate::backend::{Backend, EndStates, Window};
use crate::data::recording::Recording;
use crate::error::{Error, Result};
use crate::model::phase::{bin_offsets, mask_from_prefix, prefix_counts};
use crate::model::{ActionModel, Weights};
use crate::params::{Checked, ParamGuard};
use serde::Serialize;
use std::time::Instant;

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
    /// Refinement: windows refined per block, and the local grid's half-width in steps.
    pub refine_top: usize,
    pub refine_radius: usize,
    /// Starts per block: the unit of refinement and retention.
    pub block_starts: usize,
    /// Windows retained per block and model (best by the combined score).
    pub keep_per_block: usize,
    /// Blocks scored together: one batched forward pass per chunk (memory against batching).
    pub chunk_blocks: usize,
    /// PSM proposals per block of starts instead of over the whole observation: None (the
    /// default) keeps the observation's `psm_pool` best distinct windows, which depends on
    /// every sample; `Some(k)` keeps each block's own `k` best distinct windows, which depends
    /// only on the block's samples, so a stream can compute it (`extract::live`). The tiles
    /// then keep `psm_oversample * k * TILE_STARTS / block_starts` windows each (4..=256).
    pub psm_per_block: Option<usize>,
    /// Called after every chunk with (samples of starts done, samples): `stream`'s progress.
    pub progress: crate::progress::Progress,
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
            block_starts: 1024,
            keep_per_block: KEEP_PER_BLOCK,
            chunk_blocks: 8,
            psm_per_block: None,
            progress: Default::default(),
        }
    }
}

impl ParamGuard for PoolConfig {
    fn check_ref(&self) -> Result<()> {
        let at_least_1 = [
            ("psm_oversample", self.psm_oversample),
            ("psm_pool", self.psm_pool),
            ("grid_lengths", self.grid_lengths),
            ("block_starts", self.block_starts),
            ("keep_per_block", self.keep_per_block),
            ("chunk_blocks", self.chunk_blocks),
            ("psm_per_block", self.psm_per_block.unwrap_or(1)),
        ];
        if let Some((field, _)) = at_least_1.iter().find(|(_, v)| *v == 0) {
            return Err(Error::invalid(field, "must be at least 1, found 0"));
        }
        for (field, v) in [
            ("psm_pool", self.psm_pool),
            ("keep_per_block", self.keep_per_block),
        ] {
            if v > MAX_POOL {
                return Err(Error::invalid(
                    field,
                    format!("must be in 1..={MAX_POOL}, found {v}"),
                ));
            }
        }
        if !(self.nms_iou > 0.0 && self.nms_iou <= 1.0) {
            return Err(Error::invalid(
                "nms_iou",
                format!("must be in (0, 1], found {}", self.nms_iou),
            ));
        }
        if !(self.grid_stride > 0.0 && self.grid_stride <= 1.0) {
            return Err(Error::invalid(
                "grid_stride",
                format!("must be in (0, 1], found {}", self.grid_stride),
            ));
        }
        Ok(())
    }
}

/// Most windows a pool keeps (`psm_pool`, and `keep_per_block` per block): the CLI's
/// `--pool-size`/`--pool-keep` and Python's `pool_size`/`pool_keep` share this range.
pub const MAX_POOL: usize = 100_000;

/// Default of `PoolConfig::keep_per_block`, defined beside the model file's `joint_keep`
/// (which defaults to it) so the model layer need not look up to extraction.
pub use crate::model::open::KEEP_PER_BLOCK;

/// `PoolConfig::psm_per_block` of a stream (`extract::live`, `watch`): the share of the
/// default `psm_pool` (200) a block of 1,024 starts gets in an observation of 25,600 samples,
/// the size of the shipped mixed observation.
pub const PSM_PER_BLOCK: usize = 8;

/// One scored window of a pool.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Features {
    pub start: usize,
    pub end: usize,
    pub psm: f64,
    pub phmm_raw: f64,
    pub phmm_mean: f64,
    pub log_prior: f64,
    /// Channel score (`model::channels`): 0 for models or recordings without channels, and
    /// then not written, so detections of data without channels are as before.
    #[serde(skip_serializing_if = "is_zero")]
    pub channels: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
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
///
/// A window the PHMM cannot produce has log-likelihood -inf; a feature with weight 0 then
/// contributes 0, not NaN (0 * -inf), and the score is never NaN: a NaN would rank above every
/// number under `total_cmp` and pass every threshold.
pub fn combined(w: &Weights, f: &Features, model: &ActionModel) -> f64 {
    weighted_sum(w, &feature_vector(f, model))
}

/// Number of features of the combined score.
pub const NUM_FEATURES: usize = 5;

/// The features in the order of `weighted_sum`: mean and scaled raw PHMM log-likelihood, PSM
/// score, log duration prior, channel score.
pub fn feature_vector(f: &Features, model: &ActionModel) -> [f64; NUM_FEATURES] {
    let typical = model.duration.log_mean.exp();
    [
        f.phmm_mean,
        f.phmm_raw / typical,
        f.psm,
        f.log_prior,
        f.channels,
    ]
}

/// `w . x`, where a zero weight ignores its feature (even -inf) and NaN becomes -inf.
pub fn weighted_sum(w: &Weights, x: &[f64; NUM_FEATURES]) -> f64 {
    let v = [w.phmm_mean, w.phmm_raw, w.psm, w.duration, w.channels];
    let s: f64 = v
        .iter()
        .zip(x)
        .map(|(&w, &x)| if w == 0.0 { 0.0 } else { w * x })
        .sum();
    if s.is_nan() {
        f64::NEG_INFINITY
    } else {
        s
    }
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
fn grid_in(
    model: &ActionModel,
    t: usize,
    cfg: &PoolConfig,
    starts: std::ops::Range<usize>,
) -> Vec<(usize, usize)> {
    let Some((lo, hi)) = bounds(model, t) else {
        return Vec::new();
    };
    let s = stride(model, cfg);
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

#[cfg(test)]
fn grid(model: &ActionModel, t: usize, cfg: &PoolConfig) -> Vec<(usize, usize)> {
    grid_in(model, t, cfg, 0..t)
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

/// Prefix sums of an observation, counted from its first sample: every window's PSM mask (of
/// `event` and of each channel) and theta in O(1). Held from sample `origin` on (entry
/// `k - origin` is the sum before sample k): a stream appends samples and drops the ones no
/// window can reach any more, and every window still gets the same numbers as offline.
pub struct Prefix {
    origin: usize,
    counts: Vec<u32>,
    channels: Vec<Vec<u32>>,
    pos: Vec<[f64; 3]>,
}

impl Prefix {
    pub fn new(rec: &Recording) -> Prefix {
        let mut p = Prefix::empty();
        p.pos.reserve(rec.len());
        p.counts = prefix_counts(&rec.event);
        for x in &rec.xyz {
            p.push_pos(*x);
        }
        p.channels = rec
            .channels()
            .iter()
            .map(|c| prefix_counts(&c.bits))
            .collect();
        p
    }

    /// Before the first sample (no channels).
    pub fn empty() -> Prefix {
        Prefix {
            origin: 0,
            counts: vec![0],
            channels: Vec::new(),
            pos: vec![[0.0; 3]],
        }
    }

    fn push_pos(&mut self, p: [f64; 3]) {
        let q = *self.pos.last().expect("never empty");
        self.pos.push([q[0] + p[0], q[1] + p[1], q[2] + p[2]]);
    }

    /// Append the next sample.
    pub fn push(&mut self, event: bool, p: [f64; 3]) {
        let c = *self.counts.last().expect("never empty");
        self.counts.push(c + event as u32);
        self.push_pos(p);
    }

    /// Drop the sums before sample `origin` (windows starting there still score).
    pub fn forget_before(&mut self, origin: usize) {
        if origin > self.origin {
            let cut = origin - self.origin;
            self.counts.drain(..cut);
            self.pos.drain(..cut);
            self.origin = origin;
        }
    }

    /// Theta of Eq. (17): the mean position over window [a, b].
    fn theta(&self, a: usize, b: usize) -> [f64; 3] {
        let n = (b - a + 1) as f64;
        let (a, b) = (a - self.origin, b - self.origin);
        [0, 1, 2].map(|k| (self.pos[b + 1][k] - self.pos[a][k]) / n)
    }
}

/// Samples `prefix.origin..` of an observation as held in memory (all of a recording, or a
/// stream's recent samples), with their prefix sums.
pub struct Held<'a> {
    pub xyz: &'a [[f64; 3]],
    pub event: &'a [bool],
    pub prefix: &'a Prefix,
    /// The recording, for its event channels (a stream has none).
    pub rec: Option<&'a Recording>,
}

impl<'a> Held<'a> {
    /// All of `rec`.
    pub fn all(rec: &'a Recording, prefix: &'a Prefix) -> Held<'a> {
        Held {
            xyz: &rec.xyz,
            event: &rec.event,
            prefix,
            rec: Some(rec),
        }
    }

    /// The first sample held.
    pub fn origin(&self) -> usize {
        self.prefix.origin
    }
}

/// Score windows `(start, end)` of each model: one batched forward pass for all of them.
pub fn score_windows(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    windows: &[Vec<(usize, usize)>],
) -> Result<Vec<Vec<Features>>> {
    score_held(backend, &Held::all(rec, &Prefix::new(rec)), models, windows)
}

/// `score_windows` over the samples held (windows index the observation).
pub fn score_held(
    backend: &dyn Backend,
    held: &Held,
    models: &[&ActionModel],
    windows: &[Vec<(usize, usize)>],
) -> Result<Vec<Vec<Features>>> {
    let (prefix, origin) = (held.prefix, held.origin());
    let mut batch = Vec::with_capacity(windows.iter().map(Vec::len).sum());
    for (m, ws) in windows.iter().enumerate() {
        for &(a, b) in ws {
            batch.push(Window {
                end: EndStates::Tail,
                model: m,
                start: a - origin,
                len: b - a + 1,
                theta: prefix.theta(a, b),
            });
        }
    }
    let phmms: Vec<_> = models.iter().map(|m| &m.phmm).collect();
    let ll = backend.phmm_forward(held.xyz, &phmms, &batch)?;
    drop(batch);
    let mut at = 0;
    Ok(windows
        .iter()
        .enumerate()
        .map(|(m, ws)| {
            let model = models[m];
            let ns = model.psm.states();
            let lookup = model
                .channels
                .as_ref()
                .zip(held.rec)
                .map(|(c, rec)| (c, c.lookup(rec)));
            ws.iter()
                .map(|&(a, b)| {
                    let len = b - a + 1;
                    let offsets = bin_offsets(len, ns);
                    let psm = model.psm.score_mask(mask_from_prefix(
                        &prefix.counts,
                        a - origin,
                        &offsets,
                    ));
                    let channels = lookup.as_ref().map_or(0.0, |(c, at)| {
                        c.score_with(at, |i| {
                            mask_from_prefix(&prefix.channels[i], a - origin, &offsets)
                        })
                    });
                    let raw = ll[at];
                    at += 1;
                    Features {
                        start: a,
                        end: b,
                        psm,
                        phmm_raw: raw,
                        phmm_mean: raw / len as f64,
                        log_prior: model.duration.log_prior(len),
                        channels,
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

/// PSM proposals and the PHMM grid, scored (no refinement, no retention): what calibration
/// fits the weights on.
pub fn coarse_pool(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    cfg: &Checked<PoolConfig>,
) -> Result<Vec<Vec<Features>>> {
    let psm = psm_proposals(backend, rec, models, cfg)?;
    let t = rec.len();
    let windows = coarse_windows(&psm, models, t, cfg, 0..t);
    score_windows(backend, rec, models, &windows)
}

/// The PSM proposals merged with each model's PHMM grid, for the windows starting in `starts`,
/// deduplicated and sorted by (start, end).
pub fn coarse_windows(
    psm: &[Vec<Candidate>],
    models: &[&ActionModel],
    t: usize,
    cfg: &Checked<PoolConfig>,
    starts: std::ops::Range<usize>,
) -> Vec<Vec<(usize, usize)>> {
    models
        .iter()
        .zip(psm)
        .map(|(m, p)| {
            let mut ws: Vec<(usize, usize)> = p
                .iter()
                .filter(|c| starts.contains(&c.start))
                .map(|c| (c.start, c.end))
                .collect();
            ws.extend(grid_in(m, t, cfg, starts.clone()));
            dedup(&mut ws);
            ws
        })
        .collect()
}

/// Where the time and work of building a pool went (`bench --extraction`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct PoolTimes {
    pub psm_pass_s: f64,
    pub pool_building_s: f64,
    pub phmm_rescoring_s: f64,
    pub refinement_s: f64,
    pub windows_scored: usize,
    pub state_sample_updates: u64,
    pub windows_retained: usize,
}

impl PoolTimes {
    fn count(&mut self, models: &[&ActionModel], windows: &[Vec<(usize, usize)>]) {
        for (m, ws) in models.iter().zip(windows) {
            self.windows_scored += ws.len();
            self.state_sample_updates += ws
                .iter()
                .map(|(a, b)| ((b - a + 1) * m.phmm.states()) as u64)
                .sum::<u64>();
        }
    }
}

/// The full pool: per block, the coarse pool and a finer grid around its best windows by
/// `weights[m]`, then the block's retained windows (`retain`). Sorted by (start, end).
/// (`extract::select::scan` does the same pass and also feeds task decoding.)
pub fn pool(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    weights: &[Weights],
    cfg: &Checked<PoolConfig>,
) -> Result<Vec<Vec<Features>>> {
    let mut out: Vec<Vec<Features>> = vec![Vec::new(); models.len()];
    let mut keep = |_, chunk: Vec<Vec<Features>>| {
        for (m, c) in chunk.into_iter().enumerate() {
            out[m].extend(retain(c, &weights[m], models[m], cfg));
        }
        Ok(())
    };
    let mut times = PoolTimes::default();
    stream(backend, rec, models, weights, cfg, &mut times, &mut keep)?;
    Ok(out)
}

/// Score the observation chunk by chunk (`chunk_blocks` blocks of starts at a time) and hand
/// every chunk's windows (coarse and refined, per model, before retention) to `visit`, in
/// increasing order of starts: every window starting in `starts` comes with that chunk.
pub fn stream(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    weights: &[Weights],
    cfg: &Checked<PoolConfig>,
    times: &mut PoolTimes,
    visit: &mut dyn FnMut(std::ops::Range<usize>, Vec<Vec<Features>>) -> Result<()>,
) -> Result<()> {
    let t = rec.len();
    let clock = Instant::now();
    let tiles = psm_tiles(backend, rec, models, cfg)?;
    times.psm_pass_s += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let psm = thin(tiles, cfg);
    let prefix = Prefix::new(rec);
    let held = Held::all(rec, &prefix);
    times.pool_building_s += clock.elapsed().as_secs_f64();

    let chunk = cfg.block_starts * cfg.chunk_blocks;
    for lo in (0..t).step_by(chunk) {
        let starts = lo..(lo + chunk).min(t);
        let all = score_chunk(
            backend,
            &held,
            &psm,
            models,
            weights,
            t,
            cfg,
            starts.clone(),
            times,
        )?;
        let done = starts.end as u64;
        visit(starts, all)?;
        cfg.progress.report(done, t as u64);
    }
    Ok(())
}

/// Every window starting in `starts` (coarse, then refined; per model, before retention) of
/// an observation of `t` samples so far (`t` is final for every window that fits in it when
/// all of them end before `t`), from the PSM proposals `psm` and the samples `held`: the
/// step `stream` repeats and a live stream takes block by block (`extract::live`).
#[allow(clippy::too_many_arguments)]
pub fn score_chunk(
    backend: &dyn Backend,
    held: &Held,
    psm: &[Vec<Candidate>],
    models: &[&ActionModel],
    weights: &[Weights],
    t: usize,
    cfg: &Checked<PoolConfig>,
    starts: std::ops::Range<usize>,
    times: &mut PoolTimes,
) -> Result<Vec<Vec<Features>>> {
    let clock = Instant::now();
    let windows = coarse_windows(psm, models, t, cfg, starts.clone());
    times.pool_building_s += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let coarse = score_held(backend, held, models, &windows)?;
    times.count(models, &windows);
    drop(windows);
    times.phmm_rescoring_s += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let extra = refinement_windows(&coarse, models, weights, t, cfg, starts);
    let refined = score_held(backend, held, models, &extra)?;
    times.count(models, &extra);
    times.refinement_s += clock.elapsed().as_secs_f64();

    Ok(coarse
        .into_iter()
        .zip(refined)
        .map(|(mut c, r)| {
            c.extend(r);
            c
        })
        .collect())
}

/// The longest window any model's pool holds: a block of starts is complete once the
/// observation reaches this far past its end.
pub fn longest(models: &[&ActionModel]) -> usize {
    models.iter().map(|m| m.max_len).max().unwrap_or(0)
}

/// Per block of starts, keep the `keep_per_block` best windows by the combined score, and the
/// `keep_per_block` best mutually distinct ones (greedy NMS at `nms_iou`), so a second
/// occurrence in the same block survives beside the near-copies of the best one. Ties by
/// `rank_order` (earlier start, then earlier end). At most 2 x `keep_per_block` windows per
/// block, sorted by (start, end).
pub fn retain(
    pool: Vec<Features>,
    w: &Weights,
    model: &ActionModel,
    cfg: &Checked<PoolConfig>,
) -> Vec<Features> {
    let block = cfg.block_starts;
    let mut ranked: Vec<(usize, Candidate)> = pool
        .iter()
        .map(|f| {
            let c = Candidate {
                start: f.start,
                end: f.end,
                score: combined(w, f, model),
            };
            (f.start / block, c)
        })
        .collect();
    ranked.sort_by(|x, y| x.0.cmp(&y.0).then(rank_order(&x.1, &y.1)));
    let mut keep: std::collections::HashSet<(usize, usize)> = Default::default();
    for group in ranked.chunk_by(|x, y| x.0 == y.0) {
        let cands: Vec<Candidate> = group.iter().map(|(_, c)| *c).collect();
        let top = cands.iter().take(cfg.keep_per_block);
        let distinct = nms(&cands, cfg.nms_iou, cfg.keep_per_block);
        keep.extend(top.chain(&distinct).map(|c| (c.start, c.end)));
    }
    let mut kept: Vec<Features> = pool
        .into_iter()
        .filter(|f| keep.remove(&(f.start, f.end)))
        .collect();
    kept.sort_by_key(|f| (f.start, f.end));
    kept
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
            let step = (stride(model, cfg) / 2).max(1) as i64;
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::backend::search::interval_iou;
    use crate::extract::combine::DEFAULT_WEIGHTS;

    pub(crate) fn model() -> ActionModel {
        let synth = crate::data::synth::generate(5);
        let recs: Vec<crate::data::dataset::NamedRecording> = synth
            .into_iter()
            .filter(|r| r.task == "milk_pouring")
            .take(6)
            .map(|r| crate::data::dataset::NamedRecording {
                name: r.name,
                path: "x".into(),
                rec: r.rec,
            })
            .collect();
        let task = crate::data::dataset::Task {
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
        let rec = &crate::data::synth::generate(6)[3].rec;
        let cfg = PoolConfig::default().check().unwrap();
        let psm = psm_proposals(&Cpu, rec, &[&m], &cfg).unwrap();
        for (i, a) in psm[0].iter().enumerate() {
            for b in &psm[0][i + 1..] {
                assert!(interval_iou(a.start, a.end, b.start, b.end) < cfg.nms_iou);
            }
        }
        let coarse = coarse_pool(&Cpu, rec, &[&m], &cfg).unwrap();
        let everything = PoolConfig {
            // Every window of a block (fewer than the range's top).
            keep_per_block: MAX_POOL,
            ..cfg.clone().into_inner()
        }
        .check()
        .unwrap();
        let full = pool(&Cpu, rec, &[&m], &[DEFAULT_WEIGHTS], &everything).unwrap();
        assert!(
            full[0].len() > coarse[0].len(),
            "refinement added no window"
        );
        for f in &full[0] {
            let direct = m.phmm.forward_to(
                &rec.xyz[f.start..=f.end],
                crate::model::phmm::theta_of(&rec.xyz[f.start..=f.end]),
                EndStates::Tail,
            );
            // The CPU backend's mixed-precision tolerance (tests/phmm_fast.rs MIXED_TOL).
            let tol = 1e-4 * (f.len() as f64 + direct.abs());
            assert!((f.phmm_raw - direct).abs() <= tol || f.phmm_raw == direct);
            assert_eq!(f.psm, m.psm.score(&rec.event[f.start..=f.end]));
        }
    }

    /// Recordings of the synthetic set laid end to end: several blocks, several chunks.
    pub(crate) fn long_recording(t: usize) -> Recording {
        let (mut ts, mut ev, mut xyz) = (Vec::new(), Vec::new(), Vec::new());
        for r in crate::data::synth::generate(7) {
            for k in 0..r.rec.len() {
                if ts.len() == t {
                    break;
                }
                ts.push(ts.len() as f64 / 30.0);
                ev.push(r.rec.event[k]);
                xyz.push(r.rec.xyz[k]);
            }
        }
        let labels = vec![None; ts.len()];
        Recording::new(ts, ev, xyz, &labels).unwrap()
    }

    pub(crate) fn small_blocks(keep: usize, chunk_blocks: usize) -> Checked<PoolConfig> {
        PoolConfig {
            block_starts: 300,
            keep_per_block: keep,
            chunk_blocks,
            ..Default::default()
        }
        .check()
        .unwrap()
    }

    /// The library refuses what it used to patch (`block_starts.max(1)`), naming the field.
    #[test]
    fn invalid_pool_values_are_refused_by_name() {
        let refused = |cfg: PoolConfig| cfg.check().unwrap_err().to_string();
        let d = PoolConfig::default;
        assert_eq!(
            refused(PoolConfig {
                block_starts: 0,
                ..d()
            }),
            "`block_starts` must be at least 1, found 0"
        );
        assert_eq!(
            refused(PoolConfig {
                chunk_blocks: 0,
                ..d()
            }),
            "`chunk_blocks` must be at least 1, found 0"
        );
        assert_eq!(
            refused(PoolConfig {
                grid_lengths: 0,
                ..d()
            }),
            "`grid_lengths` must be at least 1, found 0"
        );
        assert_eq!(
            refused(PoolConfig {
                nms_iou: f64::NAN,
                ..d()
            }),
            "`nms_iou` must be in (0, 1], found NaN"
        );
        assert_eq!(
            refused(PoolConfig {
                grid_stride: 0.0,
                ..d()
            }),
            "`grid_stride` must be in (0, 1], found 0"
        );
        assert!(d().check().is_ok());
    }

    /// A block depends only on its own windows: processing the observation one block at a
    /// time, a few at a time or all at once gives the same pool, byte for byte. T = 2,050 is
    /// not a multiple of the block (300) nor of any chunk.
    #[test]
    fn pools_do_not_depend_on_chunking() {
        let m = model();
        let rec = long_recording(2050);
        let w = [DEFAULT_WEIGHTS];
        let one = pool(&Cpu, &rec, &[&m], &w, &small_blocks(20, 1)).unwrap();
        for chunk_blocks in [2, 3, 100] {
            let other = pool(&Cpu, &rec, &[&m], &w, &small_blocks(20, chunk_blocks)).unwrap();
            assert_eq!(one, other, "chunk_blocks {chunk_blocks}");
        }
    }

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
