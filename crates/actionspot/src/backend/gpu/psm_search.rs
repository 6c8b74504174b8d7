//! Host side of `shaders/psm_search.wgsl` (CPU twin: `backend/cpu/psm_search.rs`).
//!
//! The GPU only sees integers: prefix counts and, per model, a rank table over all 2^Ns masks
//! built here from `Psm::score_mask`. Each workgroup returns its tile's best K as
//! (rank, start, length); the tiles are merged with `search::TopK` after mapping each rank back
//! to its f64 score, so candidates and score bits equal the CPU's.
//!
//! Limits: Ns <= [`MAX_GPU_BINS`] (larger is `Error::Gpu`; `Auto` then uses the CPU), and
//! K <= [`MAX_GPU_K`] (a larger K runs on the CPU twin inside this backend: the per-tile list
//! lives in 32 KiB of workgroup memory).

use super::{Gpu, Phases};
use crate::backend::cpu;
use crate::backend::search::{resolve_bounds, Candidate, SearchSpec, TopK};
use crate::error::{Error, Result};
use crate::model::phase::prefix_counts;
use crate::model::psm::Psm;
use bytemuck::{Pod, Zeroable};
use std::time::Instant;

/// Largest Ns on the GPU: the rank table has 2^Ns entries.
pub const MAX_GPU_BINS: usize = 16;
/// Largest K kept per tile in workgroup memory.
pub const MAX_GPU_K: usize = 256;
/// Starts per workgroup (= invocations per workgroup in the shader).
use crate::backend::shared::TILE_STARTS;
/// Bytes of per-tile results read back per dispatch.
const OUT_BUDGET: u64 = 32 << 20;
const MAX_GROUPS: usize = 65_535;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ModelParams {
    ns: u32,
    min_len: u32,
    max_len: u32,
    k: u32,
    table_off: u32,
    _pad: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct PassParams {
    t: u32,
    len_base: u32,
    lchunk: u32,
    k_stride: u32,
    x0: u32,
    y0: u32,
    z0: u32,
    nx: u32,
    ny: u32,
    _pad: [u32; 3],
}

/// Rank of every mask (`ranks[mask]`, higher = better, equal scores share a rank) and the
/// distinct scores in ascending order (`scores[rank]`), all from `Psm::score_mask`.
pub fn rank_table(psm: &Psm) -> (Vec<u32>, Vec<f64>) {
    let all: Vec<f64> = (0..1u64 << psm.states())
        .map(|m| psm.score_mask(m))
        .collect();
    let mut distinct = all.clone();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup_by(|a, b| a.total_cmp(b).is_eq());
    let ranks = all
        .iter()
        .map(|s| distinct.partition_point(|d| d.total_cmp(s).is_lt()) as u32)
        .collect();
    (ranks, distinct)
}

/// One model resolved for the GPU.
struct Job {
    spec_index: usize,
    min_len: usize,
    max_len: usize,
    k: usize,
    scores: Vec<f64>,
}

/// Each spec's best K windows on the GPU (the CPU's candidates, bit-identical), with the
/// time of each phase.
pub fn psm_search(
    gpu: &Gpu,
    events: &[bool],
    specs: &[SearchSpec],
) -> Result<(Vec<Vec<Candidate>>, Phases)> {
    search(gpu, events, specs, OUT_BUDGET, false)
}

/// `Backend::psm_search_tiled` on the GPU: the kernel's tiles are already 256 starts wide
/// (`search::TILE_STARTS`), so each start tile's lists (over length chunks) are merged on
/// their own instead of into one list.
pub fn psm_search_tiled(
    gpu: &Gpu,
    events: &[bool],
    specs: &[SearchSpec],
) -> Result<(Vec<Vec<Candidate>>, Phases)> {
    search(gpu, events, specs, OUT_BUDGET, true)
}

/// [`psm_search`] with `out_budget` bytes of tile results per dispatch; tests pass a small
/// budget to exercise the multi-dispatch path on small inputs.
#[doc(hidden)]
pub fn psm_search_with_budget(
    gpu: &Gpu,
    events: &[bool],
    specs: &[SearchSpec],
    out_budget: u64,
) -> Result<(Vec<Vec<Candidate>>, Phases)> {
    search(gpu, events, specs, out_budget, false)
}

fn search(
    gpu: &Gpu,
    events: &[bool],
    specs: &[SearchSpec],
    out_budget: u64,
    tiled: bool,
) -> Result<(Vec<Vec<Candidate>>, Phases)> {
    if events.len() > u32::MAX as usize - 1 {
        return Err(Error::usage(
            "observations longer than 2^32 - 2 samples are not supported",
        ));
    }
    let t = events.len();
    let mut results: Vec<Option<Vec<Candidate>>> = vec![None; specs.len()];
    let mut jobs = Vec::new();
    let mut ranks: Vec<u32> = Vec::new();
    let mut params = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let (min_len, max_len) = resolve_bounds(spec.min_len, spec.max_len, t)?;
        let ns = spec.psm.states();
        if ns > MAX_GPU_BINS {
            return Err(Error::Gpu(format!(
                "the GPU search supports PSMs of at most {MAX_GPU_BINS} bins, found {ns}"
            )));
        }
        if spec.k == 0 {
            results[i] = Some(Vec::new());
            continue;
        }
        if spec.k > MAX_GPU_K {
            // Documented fallback: the tile lists would not fit in workgroup memory.
            let one = std::slice::from_ref(spec);
            let mut r = if tiled {
                cpu::psm_search::psm_search_tiled(events, one)?
            } else {
                cpu::psm_search::psm_search(events, one)?
            };
            results[i] = r.pop();
            continue;
        }
        // i * (len - 1) for i <= ns must fit in u32 in the shader.
        if (t as u64) * (ns as u64) >= 1 << 32 {
            return Err(Error::Gpu(format!(
                "the GPU search supports T * Ns < 2^32, found T = {t}, Ns = {ns}"
            )));
        }
        let (r, scores) = rank_table(spec.psm);
        params.push(ModelParams {
            ns: ns as u32,
            min_len: min_len as u32,
            max_len: max_len as u32,
            k: spec.k as u32,
            table_off: ranks.len() as u32,
            _pad: [0; 3],
        });
        ranks.extend_from_slice(&r);
        jobs.push(Job {
            spec_index: i,
            min_len,
            max_len,
            k: spec.k,
            scores,
        });
    }
    let mut phases = Phases::default();
    if !jobs.is_empty() {
        let sinks = run(
            gpu,
            events,
            &jobs,
            &ranks,
            &params,
            out_budget,
            tiled,
            &mut phases,
        )?;
        for (job, tops) in jobs.iter().zip(sinks) {
            results[job.spec_index] = Some(tops.into_iter().flat_map(TopK::into_sorted).collect());
        }
    }
    Ok((
        results.into_iter().map(Option::unwrap_or_default).collect(),
        phases,
    ))
}

/// Per job, one merged top list, or (`tiled`) one per tile of 256 starts.
#[allow(clippy::too_many_arguments)]
fn run(
    gpu: &Gpu,
    events: &[bool],
    jobs: &[Job],
    ranks: &[u32],
    params: &[ModelParams],
    out_budget: u64,
    tiled: bool,
    phases: &mut Phases,
) -> Result<Vec<Vec<TopK>>> {
    let t = events.len();
    let len_base = jobs.iter().map(|j| j.min_len).min().unwrap_or(2);
    let len_top = jobs.iter().map(|j| j.max_len).max().unwrap_or(2);
    let n_lens = len_top - len_base + 1;
    // Few, long tiles keep the read-back small; at least 128 lengths amortise the final sort.
    let lchunk = n_lens.div_ceil(4).clamp(128, 1024);
    let k_stride = jobs.iter().map(|j| j.k).max().unwrap_or(1);
    let grid = [
        (t + 1 - len_base).div_ceil(TILE_STARTS),
        n_lens.div_ceil(lchunk),
        jobs.len(),
    ];
    let slot_bytes = (k_stride * 8) as u64;
    let budget = (out_budget.min(gpu.max_binding()) / slot_bytes).max(1) as usize;
    let passes = split_grid(grid, budget);
    let out_tiles = passes
        .iter()
        .map(|p| p.1.iter().product::<usize>())
        .max()
        .unwrap_or(1);

    gpu.scoped("psm search", || {
        let t_up = Instant::now();
        let c = prefix_counts(events);
        let prefix = gpu.storage("prefix counts", bytemuck::cast_slice(&c))?;
        let rank_buf = gpu.storage("rank tables", bytemuck::cast_slice(ranks))?;
        let model_buf = gpu.storage("models", bytemuck::cast_slice(params))?;
        let out_bytes = out_tiles as u64 * slot_bytes;
        gpu.check_size("tile results", out_bytes)?;
        let out = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tile results"),
            size: out_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let uniform = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pass"),
            size: std::mem::size_of::<PassParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = gpu.psm.get_bind_group_layout(0);
        let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("psm search"),
            layout: &layout,
            entries: &[
                entry(0, &prefix),
                entry(1, &rank_buf),
                entry(2, &model_buf),
                entry(3, &uniform),
                entry(4, &out),
            ],
        });
        gpu.queue.submit([]);
        gpu.wait()?;
        phases.upload += t_up.elapsed();

        let n_sinks = if tiled { grid[0] } else { 1 };
        let mut tops: Vec<Vec<TopK>> = jobs
            .iter()
            .map(|j| (0..n_sinks).map(|_| TopK::new(j.k)).collect())
            .collect();
        for (origin, dims) in &passes {
            let pp = PassParams {
                t: t as u32,
                len_base: len_base as u32,
                lchunk: lchunk as u32,
                k_stride: k_stride as u32,
                x0: origin[0] as u32,
                y0: origin[1] as u32,
                z0: origin[2] as u32,
                nx: dims[0] as u32,
                ny: dims[1] as u32,
                _pad: [0; 3],
            };
            let t_k = Instant::now();
            gpu.queue.write_buffer(&uniform, 0, bytemuck::bytes_of(&pp));
            let mut enc = gpu.device.create_command_encoder(&Default::default());
            {
                let mut cp = enc.begin_compute_pass(&Default::default());
                cp.set_pipeline(&gpu.psm);
                cp.set_bind_group(0, &bind, &[]);
                cp.dispatch_workgroups(dims[0] as u32, dims[1] as u32, dims[2] as u32);
            }
            gpu.queue.submit([enc.finish()]);
            gpu.wait()?;
            phases.kernel += t_k.elapsed();

            let t_r = Instant::now();
            let n_tiles = dims.iter().product::<usize>();
            let bytes = gpu.read_back(&out, n_tiles as u64 * slot_bytes)?;
            let slots: &[[u32; 2]] = bytemuck::cast_slice(&bytes);
            for (tile, list) in slots.chunks_exact(k_stride).enumerate() {
                let gx = tile % dims[0];
                let gy = tile / dims[0] % dims[1];
                let gz = tile / (dims[0] * dims[1]);
                let z = origin[2] + gz;
                let tile_start = (origin[0] + gx) * TILE_STARTS;
                let chunk_len0 = len_base + (origin[1] + gy) * lchunk;
                let top = &mut tops[z][if tiled { origin[0] + gx } else { 0 }];
                let scores = &jobs[z].scores;
                for &[rank1, code] in list {
                    if rank1 == 0 {
                        break; // empty slots come last
                    }
                    let score = *scores.get(rank1 as usize - 1).ok_or_else(|| {
                        Error::Gpu(format!(
                            "the PSM kernel returned rank {} out of range",
                            rank1 - 1
                        ))
                    })?;
                    let start = tile_start + (code >> 16) as usize;
                    let len = chunk_len0 + (code & 0xffff) as usize;
                    top.offer(start, start + len - 1, score);
                }
            }
            phases.readback += t_r.elapsed();
        }
        Ok(tops)
    })
}

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
}

/// Split a grid of workgroups into dispatches of at most `budget` workgroups and 65,535 per
/// dimension: (origin, size) per dispatch, x fastest.
fn split_grid(grid: [usize; 3], budget: usize) -> Vec<([usize; 3], [usize; 3])> {
    let nx = grid[0].min(MAX_GROUPS).min(budget).max(1);
    let ny = if nx < grid[0] {
        1
    } else {
        grid[1].min(MAX_GROUPS).min(budget / nx).max(1)
    };
    let nz = if ny < grid[1] || nx < grid[0] {
        1
    } else {
        grid[2].min(MAX_GROUPS).min(budget / (nx * ny)).max(1)
    };
    let mut out = Vec::new();
    for z0 in (0..grid[2]).step_by(nz) {
        for y0 in (0..grid[1]).step_by(ny) {
            for x0 in (0..grid[0]).step_by(nx) {
                out.push((
                    [x0, y0, z0],
                    [
                        nx.min(grid[0] - x0),
                        ny.min(grid[1] - y0),
                        nz.min(grid[2] - z0),
                    ],
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_split_covers_every_workgroup_once() {
        for (grid, budget) in [
            ([10, 3, 2], 1000),
            ([10, 3, 2], 25),
            ([10, 3, 2], 7),
            ([70_000, 2, 1], 1 << 20),
            ([5, 70_000, 1], 1 << 30),
        ] {
            let passes = split_grid(grid, budget);
            let mut seen = std::collections::HashSet::new();
            for (o, d) in &passes {
                assert!(d.iter().all(|&n| (1..=MAX_GROUPS).contains(&n)));
                assert!(d.iter().product::<usize>() <= budget.max(1));
                for z in 0..d[2] {
                    for y in 0..d[1] {
                        for x in 0..d[0] {
                            assert!(seen.insert((o[0] + x, o[1] + y, o[2] + z)));
                        }
                    }
                }
            }
            assert_eq!(seen.len(), grid.iter().product::<usize>());
        }
    }

    #[test]
    fn ranks_follow_scores() {
        let psm = crate::testkit::psm(6, 3);
        let (ranks, scores) = rank_table(&psm);
        for m in 0..64u64 {
            assert_eq!(
                scores[ranks[m as usize] as usize].to_bits(),
                psm.score_mask(m).to_bits()
            );
        }
        // Equal p in every bin: scores depend on the event count only.
        let flat = Psm::new(0.01, vec![0.3; 4]).unwrap_or_else(|e| panic!("{e}"));
        let (r, s) = rank_table(&flat);
        assert_eq!(s.len(), 5);
        assert_eq!(r[0b0011], r[0b1100]);
    }
}
