//! The wgpu backend: the two kernels of `shaders/` on a hardware GPU or, for tests and users
//! without one, on the software (lavapipe/llvmpipe) adapter.
//!
//! PSM search results are identical to the CPU oracle (integer work on the GPU, scores mapped
//! back from the f64 rank table); PHMM log-likelihoods are f32 and agree to about 1e-4
//! relative. Every wgpu failure becomes [`Error::Gpu`]; validation errors are caught with error
//! scopes instead of wgpu's default panic.

pub mod phmm_forward;
pub mod psm_search;

use super::{Backend, Window};
use crate::backend::search::{Candidate, SearchSpec};
use crate::backend::shared::PHMM_WORKGROUP_SIZES;
use crate::error::{Error, Result};
use crate::model::phmm::Phmm;
use serde::Serialize;
use std::time::{Duration, Instant};

/// Which adapter [`Gpu::new`] may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuRequest {
    /// A real GPU only: an adapter whose device type is not `Cpu`.
    Hardware,
    /// The software rasteriser (lavapipe on Vulkan, llvmpipe on GL): `force_fallback_adapter`.
    Software,
}

/// What the adapter says about itself, for tables and reports.
#[derive(Clone, Debug, Serialize)]
pub struct AdapterInfo {
    /// The adapter's name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// The graphics API (Vulkan, GL, ...).
    pub backend: String,
    /// Discrete, integrated, CPU, ...
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
}

/// Time spent per phase of one kernel call; `kernel` is submit-to-completion of the compute
/// passes alone, `upload` and `readback` are the buffer transfers (timed separately).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Phases {
    /// Buffer uploads.
    pub upload: Duration,
    /// The compute passes, submit to completion.
    pub kernel: Duration,
    /// Reading the results back.
    pub readback: Duration,
}

/// Device, queue and the two compute pipelines. `Send + Sync`: one instance may serve many
/// threads (each call uses its own buffers).
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: AdapterInfo,
    limits: wgpu::Limits,
    psm: wgpu::ComputePipeline,
    /// The forward kernel per workgroup size the adapter allows (`PHMM_WORKGROUP_SIZES`).
    phmm: Vec<(usize, wgpu::ComputePipeline)>,
    /// Instance + adapter + device + pipeline creation, measured once in `new`.
    setup: Duration,
}

impl Gpu {
    /// Open an adapter of the requested kind and build both pipelines. Honours `WGPU_BACKEND`.
    pub fn new(req: GpuRequest) -> Result<Gpu> {
        let t0 = Instant::now();
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: req == GpuRequest::Software,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("no {} adapter: {e}", req.word())))?;
        let ai = adapter.get_info();
        let is_cpu = ai.device_type == wgpu::DeviceType::Cpu;
        if req == GpuRequest::Hardware && is_cpu {
            return Err(Error::Gpu(format!(
                "no hardware adapter (only the software adapter `{}` is available)",
                ai.name
            )));
        }
        if req == GpuRequest::Software && !is_cpu {
            return Err(Error::Gpu(format!(
                "no software adapter (the fallback request returned `{}`)",
                ai.name
            )));
        }
        let info = AdapterInfo {
            name: ai.name.clone(),
            backend: format!("{:?}", ai.backend),
            device_type: format!("{:?}", ai.device_type),
            driver: format!("{} {}", ai.driver, ai.driver_info)
                .trim()
                .to_string(),
        };
        // Everything the adapter offers: the PSM kernel needs just over 16 KiB of workgroup
        // memory, above the WebGPU default.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("actionspot"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("cannot open `{}`: {e}", info.name)))?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let psm = pipeline(
            &device,
            "psm_search",
            include_str!("../../../shaders/psm_search.wgsl"),
            &[],
        );
        let max_wg = limits
            .max_compute_invocations_per_workgroup
            .min(limits.max_compute_workgroup_size_x) as usize;
        let phmm = PHMM_WORKGROUP_SIZES
            .iter()
            .filter(|&&wg| wg <= max_wg)
            .map(|&wg| {
                let p = pipeline(
                    &device,
                    "phmm_forward",
                    include_str!("../../../shaders/phmm_forward.wgsl"),
                    &[("WG", wg as f64)],
                );
                (wg, p)
            })
            .collect();
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("shader pipeline creation failed: {e}")));
        }
        Ok(Gpu {
            device,
            queue,
            info,
            limits,
            psm,
            phmm,
            setup: t0.elapsed(),
        })
    }

    /// What the adapter in use says about itself.
    pub fn adapter(&self) -> &AdapterInfo {
        &self.info
    }

    /// Device and pipeline creation time, measured once.
    pub fn setup_time(&self) -> Duration {
        self.setup
    }

    /// Largest storage binding, in bytes (128 MiB on the machines we know).
    fn max_binding(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// [`Backend::psm_search`] plus the time per phase.
    pub fn psm_search_timed(
        &self,
        events: &[bool],
        specs: &[SearchSpec],
    ) -> Result<(Vec<Vec<Candidate>>, Phases)> {
        psm_search::psm_search(self, events, specs)
    }

    /// [`Backend::phmm_forward`] plus the time per phase.
    pub fn phmm_forward_timed(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
    ) -> Result<(Vec<f64>, Phases)> {
        phmm_forward::phmm_forward(self, xyz, models, windows)
    }

    fn storage(&self, label: &str, bytes: &[u8]) -> Result<wgpu::Buffer> {
        self.check_size(label, bytes.len() as u64)?;
        // Zero-sized bindings are invalid: pad to one word.
        let size = (bytes.len() as u64).max(4).next_multiple_of(4);
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if !bytes.is_empty() {
            self.queue.write_buffer(&buf, 0, bytes);
        }
        Ok(buf)
    }

    fn uniform(&self, label: &str, bytes: &[u8]) -> wgpu::Buffer {
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (bytes.len() as u64).next_multiple_of(16),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buf, 0, bytes);
        buf
    }

    fn check_size(&self, label: &str, bytes: u64) -> Result<()> {
        if bytes > self.max_binding() {
            return Err(Error::Gpu(format!(
                "{label} needs {bytes} bytes, above the adapter's storage binding limit of {} bytes",
                self.max_binding()
            )));
        }
        Ok(())
    }

    /// Wait for all submitted work.
    fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| Error::Gpu(format!("device poll failed: {e}")))
    }

    /// Copy `size` bytes of `src` to a mappable buffer and read them back.
    fn read_back(&self, src: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(src, 0, &staging, 0, size);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|_| Error::Gpu("buffer map callback never ran".into()))?
            .map_err(|e| Error::Gpu(format!("buffer map failed: {e}")))?;
        let bytes = slice
            .get_mapped_range()
            .map_err(|e| Error::Gpu(format!("mapped range: {e}")))?
            .to_vec();
        staging.unmap();
        Ok(bytes)
    }

    /// Run `f` inside validation and out-of-memory error scopes; a caught error is `Error::Gpu`.
    fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let r = f();
        let ev = pollster::block_on(val.pop());
        let eo = pollster::block_on(oom.pop());
        if let Some(e) = ev.or(eo) {
            return Err(Error::Gpu(format!("{what}: {e}")));
        }
        r
    }
}

impl GpuRequest {
    fn word(self) -> &'static str {
        match self {
            GpuRequest::Hardware => "hardware",
            GpuRequest::Software => "software",
        }
    }
}

fn pipeline(
    device: &wgpu::Device,
    name: &str,
    src: &str,
    constants: &[(&str, f64)],
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(name),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(name),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants,
            ..Default::default()
        },
        cache: None,
    })
}

impl Backend for Gpu {
    fn name(&self) -> String {
        format!(
            "gpu ({}, {}, {})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    fn psm_search(&self, events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>> {
        self.psm_search_timed(events, specs).map(|r| r.0)
    }

    fn psm_search_tiled(
        &self,
        events: &[bool],
        specs: &[SearchSpec],
    ) -> Result<Vec<Vec<Candidate>>> {
        psm_search::psm_search_tiled(self, events, specs).map(|r| r.0)
    }

    fn phmm_forward(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
    ) -> Result<Vec<f64>> {
        self.phmm_forward_timed(xyz, models, windows).map(|r| r.0)
    }
}
