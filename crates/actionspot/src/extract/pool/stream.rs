//! Building pools chunk by chunk of starts: coarse windows, scoring, refinement.

use super::grid::{dedup, grid_in, longest};
use super::{
    psm_proposals, psm_tiles, refinement_windows, retain, score_held, score_windows, thin,
    Features, Held, PoolConfig, Prefix,
};
use crate::backend::search::Candidate;
use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::model::{ActionModel, Weights};
use crate::params::Checked;
use serde::Serialize;
use std::time::Instant;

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

/// The grid windows starting in `starts` and ending in `ends` that a stream's blocks will
/// hold once complete (`grid_in` of an observation reaching every window of `starts`): the
/// windows a stream's guess can score before their block is (`extract::live`).
pub fn grid_ended(
    models: &[&ActionModel],
    cfg: &PoolConfig,
    starts: std::ops::Range<usize>,
    ends: std::ops::Range<usize>,
) -> Vec<Vec<(usize, usize)>> {
    // Long enough for every window of `starts`, so no window touches its end.
    let t = starts.end.saturating_add(longest(models)).saturating_add(1);
    models
        .iter()
        .map(|m| {
            let mut ws = grid_in(m, t, cfg, starts.clone());
            ws.retain(|w| ends.contains(&w.1));
            dedup(&mut ws);
            ws
        })
        .collect()
}

/// Where the time and work of building a pool went (`bench --extraction`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct PoolTimes {
    /// Seconds in the PSM pass over the observation (the tiles of best windows).
    pub psm_pass_s: f64,
    /// Seconds thinning the PSM windows and building each chunk's grid of windows.
    pub pool_building_s: f64,
    /// Seconds scoring the coarse windows with the PHMM.
    pub phmm_rescoring_s: f64,
    /// Seconds building and scoring the refinement windows.
    pub refinement_s: f64,
    /// Windows scored by the PHMM (coarse and refined).
    pub windows_scored: usize,
    /// PHMM forward updates: window length times states, summed over the windows scored (the
    /// work measure, independent of the machine).
    pub state_sample_updates: u64,
    /// Windows left in the retained pools.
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
/// (`extract::select::scan` does the same pass and also feeds task decoding; the library
/// calls `pool_except` and `pool_of_coarse`, the tests this.)
#[cfg(test)]
pub fn pool(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    weights: &[Weights],
    cfg: &Checked<PoolConfig>,
) -> Result<Vec<Vec<Features>>> {
    pool_except(backend, rec, models, weights, cfg, &|_, _| false)
}

/// `pool` without the blocks of starts a caller will not read: `skip(m, b)` leaves block `b`
/// (starts `b * block_starts..`) of model `m` unscored and empty. Every other block's windows
/// are `pool`'s, byte for byte (a block depends only on its own windows; tested), so a caller
/// that replaces some blocks with windows of its own does not pay for them.
pub fn pool_except(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    weights: &[Weights],
    cfg: &Checked<PoolConfig>,
    skip: &(dyn Fn(usize, usize) -> bool + Sync),
) -> Result<Vec<Vec<Features>>> {
    let mut out: Vec<Vec<Features>> = vec![Vec::new(); models.len()];
    let mut keep = |_, chunk: Vec<Vec<Features>>| {
        for (m, c) in chunk.into_iter().enumerate() {
            out[m].extend(retain(c, &weights[m], models[m], cfg));
        }
        Ok(())
    };
    let mut times = PoolTimes::default();
    stream_except(
        backend, rec, models, weights, cfg, skip, &mut times, &mut keep,
    )?;
    Ok(out)
}

/// `pool` from its coarse windows already scored: `coarse[m]` is `coarse_pool` of the same
/// observation, models and pool parameters (sorted by (start, end)), so only the refinement
/// is scored, chunk by chunk as `pool` does. Equal to `pool` window for window (tested):
/// calibration's held-out recordings are pooled coarse for the per-action fit and in full
/// for the open-world fit.
pub fn pool_of_coarse(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    weights: &[Weights],
    cfg: &Checked<PoolConfig>,
    coarse: &[Vec<Features>],
) -> Result<Vec<Vec<Features>>> {
    let t = rec.len();
    let prefix = Prefix::new(rec);
    let held = Held::all(rec, &prefix);
    let mut out: Vec<Vec<Features>> = vec![Vec::new(); models.len()];
    let mut times = PoolTimes::default();
    let chunk = cfg.block_starts * cfg.chunk_blocks;
    for lo in (0..t).step_by(chunk) {
        let starts = lo..(lo + chunk).min(t);
        let part: Vec<Vec<Features>> = coarse
            .iter()
            .map(|c| {
                let a = c.partition_point(|f| f.start < starts.start);
                let b = c.partition_point(|f| f.start < starts.end);
                c[a..b].to_vec()
            })
            .collect();
        let all = refine(
            backend, &held, part, models, weights, t, cfg, starts, &mut times,
        )?;
        for (m, c) in all.into_iter().enumerate() {
            out[m].extend(retain(c, &weights[m], models[m], cfg));
        }
    }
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
    stream_except(
        backend,
        rec,
        models,
        weights,
        cfg,
        &|_, _| false,
        times,
        visit,
    )
}

/// `stream` without the blocks `skip` names (`pool_except`).
#[allow(clippy::too_many_arguments)]
fn stream_except(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    weights: &[Weights],
    cfg: &Checked<PoolConfig>,
    skip: &(dyn Fn(usize, usize) -> bool + Sync),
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
        let all = score_chunk_except(
            backend,
            &held,
            &psm,
            models,
            weights,
            t,
            cfg,
            starts.clone(),
            skip,
            times,
        )?;
        visit(starts, all)?;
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
    let none = |_, _| false;
    score_chunk_except(
        backend, held, psm, models, weights, t, cfg, starts, &none, times,
    )
}

/// `score_chunk` without the blocks `skip` names (`pool_except`): their coarse windows are
/// not scored, so neither are refined (refinement stays in its block).
#[allow(clippy::too_many_arguments)]
fn score_chunk_except(
    backend: &dyn Backend,
    held: &Held,
    psm: &[Vec<Candidate>],
    models: &[&ActionModel],
    weights: &[Weights],
    t: usize,
    cfg: &Checked<PoolConfig>,
    starts: std::ops::Range<usize>,
    skip: &(dyn Fn(usize, usize) -> bool + Sync),
    times: &mut PoolTimes,
) -> Result<Vec<Vec<Features>>> {
    let clock = Instant::now();
    let mut windows = coarse_windows(psm, models, t, cfg, starts.clone());
    for (m, ws) in windows.iter_mut().enumerate() {
        ws.retain(|w| !skip(m, w.0 / cfg.block_starts));
    }
    times.pool_building_s += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let coarse = score_held(backend, held, models, &windows)?;
    times.count(models, &windows);
    drop(windows);
    times.phmm_rescoring_s += clock.elapsed().as_secs_f64();

    refine(
        backend, held, coarse, models, weights, t, cfg, starts, times,
    )
}

/// The chunk's coarse windows (`coarse[m]`, starting in `starts`) and, after them, the
/// refinement's windows around each block's best, scored.
#[allow(clippy::too_many_arguments)]
fn refine(
    backend: &dyn Backend,
    held: &Held,
    coarse: Vec<Vec<Features>>,
    models: &[&ActionModel],
    weights: &[Weights],
    t: usize,
    cfg: &Checked<PoolConfig>,
    starts: std::ops::Range<usize>,
    times: &mut PoolTimes,
) -> Result<Vec<Vec<Features>>> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::backend::search::interval_iou;
    use crate::backend::EndStates;
    use crate::extract::combine::DEFAULT_WEIGHTS;
    use crate::extract::pool::tests::{long_recording, model, model_of, small_blocks};
    use crate::extract::pool::MAX_POOL;
    use crate::params::ParamGuard;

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

    /// Skipping blocks leaves every other block's windows as they were, byte for byte, and
    /// the skipped ones empty, for random sets of skipped (model, block) pairs.
    #[test]
    fn pools_skipping_blocks_equal_pools_without_them() {
        let (m, n) = (model(), model_of("withdraw"));
        let rec = long_recording(2050);
        let models = [&m, &n];
        let w = [DEFAULT_WEIGHTS, DEFAULT_WEIGHTS];
        let cfg = small_blocks(20, 2);
        let full = pool(&Cpu, &rec, &models, &w, &cfg).unwrap();
        let mut rng = crate::rng::Rng::new(3);
        for case in 0..4 {
            let mask: Vec<Vec<bool>> = (0..2)
                .map(|_| (0..7).map(|_| rng.bernoulli(0.5)).collect())
                .collect();
            let skip = |i: usize, b: usize| mask[i][b];
            let part = pool_except(&Cpu, &rec, &models, &w, &cfg, &skip).unwrap();
            for (i, (p, f)) in part.iter().zip(&full).enumerate() {
                let want: Vec<Features> = f
                    .iter()
                    .filter(|x| !skip(i, x.start / cfg.block_starts))
                    .cloned()
                    .collect();
                assert_eq!(*p, want, "case {case}, model {i}");
            }
            assert!(
                part.iter().map(Vec::len).sum::<usize>() < full.iter().map(Vec::len).sum::<usize>()
            );
        }
    }

    /// Pooling from the coarse pool (`pool_of_coarse`) is `pool`, byte for byte: several
    /// blocks and chunks (T = 2,050 is a multiple of neither), two models, keeps from 1 to
    /// every window, and the default parameters on a recording of the shipped kind.
    #[test]
    fn pools_from_their_coarse_windows_equal_pools() {
        let (m, n) = (model(), model_of("withdraw"));
        let rec = long_recording(2050);
        let models = [&m, &n];
        let w = [DEFAULT_WEIGHTS, DEFAULT_WEIGHTS];
        for (keep, chunk_blocks) in [(1, 1), (20, 2), (20, 3), (MAX_POOL, 100)] {
            let cfg = small_blocks(keep, chunk_blocks);
            let coarse = coarse_pool(&Cpu, &rec, &models, &cfg).unwrap();
            let want = pool(&Cpu, &rec, &models, &w, &cfg).unwrap();
            let got = pool_of_coarse(&Cpu, &rec, &models, &w, &cfg, &coarse).unwrap();
            assert_eq!(got, want, "keep {keep}, chunks of {chunk_blocks} blocks");
            assert!(want.iter().all(|p| !p.is_empty()));
        }
        let rec = &crate::data::synth::generate(6)[3].rec;
        let cfg = PoolConfig::default().check().unwrap();
        let coarse = coarse_pool(&Cpu, rec, &models, &cfg).unwrap();
        let want = pool(&Cpu, rec, &models, &w, &cfg).unwrap();
        assert_eq!(
            pool_of_coarse(&Cpu, rec, &models, &w, &cfg, &coarse).unwrap(),
            want
        );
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
}
