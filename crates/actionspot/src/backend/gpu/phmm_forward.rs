//! Host side of `shaders/phmm_forward.wgsl` (CPU twin: `backend/cpu/phmm_forward.rs`).
//!
//! Windows are sorted by (state count, length) and dispatched per state count: one lane per
//! state, several windows per workgroup ([`group_layout`] picks the workgroup size that leaves
//! the fewest lanes idle), so windows sharing a workgroup end at about the same step. The host
//! subtracts a reference point (the mean sample, in f64) from samples, thetas and state offsets
//! so the shader's f32 differences keep their precision, and adds the shader's compensated sum
//! of shifts to the final log-sum-exp in f64. Results go back to the caller's window order.

use super::{Gpu, Phases};
use crate::backend::cpu::phmm_forward::check_windows;
use crate::backend::EndStates;
use crate::backend::Window;
use crate::error::{Error, Result};
use crate::model::phmm::Phmm;
use bytemuck::{Pod, Zeroable};
use std::time::Instant;

pub use crate::backend::shared::MAX_GPU_STATES;
use crate::backend::shared::NEG;
/// Windows per dispatch (keeps each buffer far below the binding limit).
const WINDOWS_PER_DISPATCH: usize = 1 << 20;
const MAX_GROUPS: usize = 65_535;

/// The shader's `Cfg`: windows `base .. base + count` of the bound buffer, `lanes` states each.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Cfg {
    lanes: u32,
    per_group: u32,
    count: u32,
    base: u32,
}

/// `(workgroup size, windows per workgroup)` for models of `states` states, among the sizes
/// in `sizes` (ascending): the smallest that leaves at most 1/16 of its lanes idle (fewer
/// windows wait for the longest in their workgroup), else the one leaving the fewest idle
/// (50 states: 256 lanes, 5 windows). `None` when no size holds one window.
pub fn group_layout(states: usize, sizes: &[usize]) -> Option<(usize, usize)> {
    let fits = sizes
        .iter()
        .filter(|&&wg| states >= 1 && wg >= states)
        .map(|&wg| (wg, wg / states));
    let idle = |(wg, p): (usize, usize)| (wg - p * states) as f64 / wg as f64;
    fits.clone()
        .find(|&l| idle(l) <= 1.0 / 16.0)
        .or_else(|| fits.min_by(|a, b| idle(*a).total_cmp(&idle(*b))))
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct StateParams {
    w: [[f32; 4]; 3],
    l0: [f32; 4],
    l1: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ModelParams {
    states: u32,
    band: u32,
    state_off: u32,
    trans_off: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct WinParams {
    start: u32,
    len: u32,
    model: u32,
    first_end: u32,
    theta: [f32; 4],
}

fn f32_or_neg(v: f64) -> f32 {
    if v == f64::NEG_INFINITY {
        NEG
    } else {
        v as f32
    }
}

/// Every window's log-likelihood on the GPU, with the time of each phase.
pub fn phmm_forward(
    gpu: &Gpu,
    xyz: &[[f64; 3]],
    models: &[&Phmm],
    windows: &[Window],
) -> Result<(Vec<f64>, Phases)> {
    check_windows(xyz.len(), models.len(), windows)?;
    let mut phases = Phases::default();
    if windows.is_empty() {
        return Ok((Vec::new(), phases));
    }
    if xyz.len() > u32::MAX as usize {
        return Err(Error::usage(
            "observations longer than 2^32 - 1 samples are not supported",
        ));
    }
    let sizes: Vec<usize> = gpu.phmm.iter().map(|p| p.0).collect();
    for (i, m) in models.iter().enumerate() {
        let most = MAX_GPU_STATES.min(sizes.iter().copied().max().unwrap_or(0));
        if m.states() > most {
            return Err(Error::Gpu(format!(
                "model {i} has {} states; the GPU forward pass supports at most {most} here",
                m.states()
            )));
        }
    }
    // Dispatch order: by state count (one layout per dispatch), then length.
    let mut order: Vec<usize> = (0..windows.len()).collect();
    order.sort_by_key(|&i| {
        let w = &windows[i];
        (models[w.model].states(), w.len, w.model, w.start)
    });
    let n = xyz.len() as f64;
    let r = [0, 1, 2].map(|k| xyz.iter().map(|p| p[k]).sum::<f64>() / n);

    let t_up = Instant::now();
    let samples: Vec<[f32; 4]> = xyz
        .iter()
        .map(|p| {
            [
                (p[0] - r[0]) as f32,
                (p[1] - r[1]) as f32,
                (p[2] - r[2]) as f32,
                0.0,
            ]
        })
        .collect();
    let mut states = Vec::new();
    let mut trans = Vec::new();
    let mut params = Vec::new();
    for m in models {
        params.push(ModelParams {
            states: m.states() as u32,
            band: m.band() as u32,
            state_off: states.len() as u32,
            trans_off: trans.len() as u32,
        });
        for j in 0..m.states() {
            let w = m.w()[j];
            let b = m.b()[j];
            let l = m.chol_inv(j);
            // b'_j = W_j r + b_j - r, so mu'_j = W_j (theta - r) + b'_j = mu_j - r.
            let row = |k: usize| {
                let bk = w[k][0] * r[0] + w[k][1] * r[1] + w[k][2] * r[2] + b[k] - r[k];
                [w[k][0] as f32, w[k][1] as f32, w[k][2] as f32, bk as f32]
            };
            states.push(StateParams {
                w: [row(0), row(1), row(2)],
                l0: [l[0] as f32, l[1] as f32, l[2] as f32, l[3] as f32],
                l1: [
                    l[4] as f32,
                    l[5] as f32,
                    m.ln_norm(j) as f32,
                    f32_or_neg(m.ln_init(j)),
                ],
            });
            for d in 0..=m.band() {
                trans.push(f32_or_neg(m.ln_trans(j, d)));
            }
        }
    }
    let out = gpu.scoped("phmm forward", || {
        let xyz_buf = gpu.storage("samples", bytemuck::cast_slice(&samples))?;
        let state_buf = gpu.storage("states", bytemuck::cast_slice(&states))?;
        let trans_buf = gpu.storage("transitions", bytemuck::cast_slice(&trans))?;
        let model_buf = gpu.storage("models", bytemuck::cast_slice(&params))?;
        gpu.queue.submit([]);
        gpu.wait()?;
        phases.upload += t_up.elapsed();
        let mut out = vec![0.0; windows.len()];
        for chunk in order.chunks(WINDOWS_PER_DISPATCH) {
            let t_u = Instant::now();
            let wins: Vec<WinParams> = chunk
                .iter()
                .map(|&i| {
                    let w = &windows[i];
                    WinParams {
                        start: w.start as u32,
                        len: w.len as u32,
                        model: w.model as u32,
                        first_end: match w.end {
                            EndStates::All => 0,
                            EndStates::Tail => models[w.model].tail_start() as u32,
                        },
                        theta: [
                            (w.theta[0] - r[0]) as f32,
                            (w.theta[1] - r[1]) as f32,
                            (w.theta[2] - r[2]) as f32,
                            0.0,
                        ],
                    }
                })
                .collect();
            let win_buf = gpu.storage("windows", bytemuck::cast_slice(&wins))?;
            let out_bytes = (chunk.len() * 16) as u64;
            gpu.check_size("window results", out_bytes)?;
            let res = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("window results"),
                size: out_bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            // One dispatch per run of equal state counts, all in one submission.
            let mut enc = gpu.device.create_command_encoder(&Default::default());
            let mut base = 0;
            while base < chunk.len() {
                let s = models[windows[chunk[base]].model].states();
                let count = chunk[base..]
                    .iter()
                    .take_while(|&&i| models[windows[i].model].states() == s)
                    .count();
                let (wg, per_group) = group_layout(s, &sizes)
                    .ok_or_else(|| Error::Gpu(format!("no workgroup size fits {s} states")))?;
                let pipe = &gpu
                    .phmm
                    .iter()
                    .find(|p| p.0 == wg)
                    .expect("group_layout picks one of the pipelines' sizes")
                    .1;
                let cfg = Cfg {
                    lanes: s as u32,
                    per_group: per_group as u32,
                    count: count as u32,
                    base: base as u32,
                };
                let cfg_buf = gpu.uniform("phmm dispatch", bytemuck::bytes_of(&cfg));
                let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("phmm forward"),
                    layout: &pipe.get_bind_group_layout(0),
                    entries: &[
                        entry(0, &xyz_buf),
                        entry(1, &state_buf),
                        entry(2, &trans_buf),
                        entry(3, &model_buf),
                        entry(4, &win_buf),
                        entry(5, &res),
                        entry(6, &cfg_buf),
                    ],
                });
                let groups = count.div_ceil(per_group);
                let mut cp = enc.begin_compute_pass(&Default::default());
                cp.set_pipeline(pipe);
                cp.set_bind_group(0, &bind, &[]);
                cp.dispatch_workgroups(
                    groups.min(MAX_GROUPS) as u32,
                    groups.div_ceil(MAX_GROUPS) as u32,
                    1,
                );
                drop(cp);
                base += count;
            }
            phases.upload += t_u.elapsed();

            let t_k = Instant::now();
            gpu.queue.submit([enc.finish()]);
            gpu.wait()?;
            phases.kernel += t_k.elapsed();

            let t_r = Instant::now();
            let bytes = gpu.read_back(&res, out_bytes)?;
            let vals: &[[f32; 4]] = bytemuck::cast_slice(&bytes);
            for (&i, v) in chunk.iter().zip(vals) {
                out[i] = if v[2] <= NEG / 2.0 {
                    f64::NEG_INFINITY
                } else {
                    (v[0] as f64 + v[1] as f64) + v[2] as f64
                };
            }
            phases.readback += t_r.elapsed();
        }
        Ok(out)
    })?;
    Ok((out, phases))
}

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::shared::PHMM_WORKGROUP_SIZES;

    #[test]
    fn group_layout_leaves_few_lanes_idle() {
        let all = PHMM_WORKGROUP_SIZES;
        assert_eq!(group_layout(50, &all), Some((256, 5)));
        assert_eq!(group_layout(1, &all), Some((64, 64)));
        assert_eq!(group_layout(7, &all), Some((64, 9)));
        assert_eq!(group_layout(64, &all), Some((64, 1)));
        assert_eq!(group_layout(65, &all), Some((512, 7)));
        assert_eq!(group_layout(512, &all), Some((512, 1)));
        assert_eq!(group_layout(513, &all), None);
        assert_eq!(group_layout(0, &all), None);
        // An adapter that allows only 256 invocations per workgroup.
        assert_eq!(group_layout(300, &all[..3]), None);
        for s in 1..=512 {
            let (wg, p) = group_layout(s, &all).unwrap();
            assert!(p * s <= wg && p >= 1);
            // Never worse than one window in the smallest size that holds it.
            let naive = all.iter().find(|&&w| w >= s).unwrap();
            assert!((wg - p * s) * naive <= (naive - s) * wg, "{s} states");
        }
    }
}
