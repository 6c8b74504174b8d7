//! Host side of `shaders/phmm_forward.wgsl` (CPU twin: `backend/cpu/phmm_forward.rs`).
//!
//! One dispatch scores every window of every model: one workgroup per window. The host
//! subtracts a reference point (the mean sample, in f64) from samples, thetas and state offsets
//! so the shader's f32 differences `x - mu` keep their precision, and adds the shader's
//! compensated sum of shifts to the final log-sum-exp in f64.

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
    for (i, m) in models.iter().enumerate() {
        if m.states() > MAX_GPU_STATES {
            return Err(Error::Gpu(format!(
                "model {i} has {} states; the GPU forward pass supports at most {MAX_GPU_STATES}",
                m.states()
            )));
        }
    }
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
        let layout = gpu.phmm.get_bind_group_layout(0);
        let mut out = Vec::with_capacity(windows.len());
        for chunk in windows.chunks(WINDOWS_PER_DISPATCH) {
            let t_u = Instant::now();
            let wins: Vec<WinParams> = chunk
                .iter()
                .map(|w| WinParams {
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
            let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("phmm forward"),
                layout: &layout,
                entries: &[
                    entry(0, &xyz_buf),
                    entry(1, &state_buf),
                    entry(2, &trans_buf),
                    entry(3, &model_buf),
                    entry(4, &win_buf),
                    entry(5, &res),
                ],
            });
            phases.upload += t_u.elapsed();

            let t_k = Instant::now();
            let gx = chunk.len().min(MAX_GROUPS);
            let gy = chunk.len().div_ceil(MAX_GROUPS);
            let mut enc = gpu.device.create_command_encoder(&Default::default());
            {
                let mut cp = enc.begin_compute_pass(&Default::default());
                cp.set_pipeline(&gpu.phmm);
                cp.set_bind_group(0, &bind, &[]);
                cp.dispatch_workgroups(gx as u32, gy as u32, 1);
            }
            gpu.queue.submit([enc.finish()]);
            gpu.wait()?;
            phases.kernel += t_k.elapsed();

            let t_r = Instant::now();
            let bytes = gpu.read_back(&res, out_bytes)?;
            let vals: &[[f32; 4]] = bytemuck::cast_slice(&bytes);
            out.extend(vals.iter().map(|v| {
                if v[2] <= NEG / 2.0 {
                    f64::NEG_INFINITY
                } else {
                    (v[0] as f64 + v[1] as f64) + v[2] as f64
                }
            }));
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
