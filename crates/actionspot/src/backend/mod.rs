//! Compute backends. The two kernels of the engine, the PSM search and the batched PHMM
//! forward pass, sit behind one small trait; the CPU implementation is the oracle every other
//! backend is tested against (one test body runs on every backend, see `tests/backends.rs`).
//!
//! Each GPU kernel `shaders/<name>.wgsl` has a CPU twin `backend/cpu/<name>.rs`.

pub mod search;
pub mod shared;

pub mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;

use crate::backend::search::{Candidate, SearchSpec};
#[cfg(feature = "gpu")]
use crate::error::ErrorKind;
use crate::error::Result;
pub use crate::model::phmm::EndStates;
use crate::model::phmm::Phmm;

/// One window for the batched forward pass: samples `start .. start + len` of the observation,
/// scored by `models[model]` with parameter `theta`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// Which end states the log-likelihood sums over.
    pub end: EndStates,
    /// Index into the batch's models.
    pub model: usize,
    /// First sample of the window.
    pub start: usize,
    /// Samples in the window (at least 1).
    pub len: usize,
    /// Eq. (17)'s parameter: the mean x, y, z of the window's samples.
    pub theta: [f64; 3],
}

/// Where the numbers are computed: the search contract's two kernels (PSM search, batched PHMM
/// forward), run on the CPU or a GPU with the same results within the stated tolerances.
pub trait Backend: Send + Sync {
    /// Human-readable name, e.g. `cpu (rayon, 2 threads)` or the GPU adapter.
    fn name(&self) -> String;

    /// Best K per spec over one observation's event flags, in contract order.
    fn psm_search(&self, events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>>;

    /// Per tile of `search::TILE_STARTS` starts, each spec's best `k` windows starting in the
    /// tile, tiles in start order (the raw material of diverse candidate pools). The default
    /// runs the CPU twin; a backend whose kernel already works per tile overrides it.
    fn psm_search_tiled(
        &self,
        events: &[bool],
        specs: &[SearchSpec],
    ) -> Result<Vec<Vec<Candidate>>> {
        cpu::psm_search::psm_search_tiled(events, specs)
    }

    /// ln P(window | model, theta) for every window (forward algorithm, all end states).
    fn phmm_forward(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
    ) -> Result<Vec<f64>>;

    /// `phmm_forward`, except that a window whose log-likelihood is below `floors[i]` may
    /// come out -inf instead: the CPU kernel stops a pass once a bound on the rest of the
    /// window proves it cannot reach its floor. What a maximum over models needs
    /// (`extract::rivals`). The default runs every pass to its end.
    fn phmm_forward_above(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
        floors: &[f64],
    ) -> Result<Vec<f64>> {
        let _ = floors;
        self.phmm_forward(xyz, models, windows)
    }
}

/// Which backend [`select`] builds (the CLI's `--backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The rayon CPU engine (PSM exact; PHMM f32 for band-1 models within a stated tolerance of the f64 oracle).
    Cpu,
    /// A hardware GPU adapter, or an error if there is none.
    Gpu,
    /// A hardware GPU if one exists, else the CPU; silent, `name()` tells which.
    Auto,
    /// The software Vulkan/GL adapter (lavapipe/llvmpipe): for tests and machines without a GPU.
    Software,
}

impl std::str::FromStr for BackendKind {
    type Err = crate::error::Error;

    /// The names the CLI's `--backend` and Python's `backend=` take.
    fn from_str(s: &str) -> crate::error::Result<Self> {
        Ok(match s {
            "cpu" => BackendKind::Cpu,
            "gpu" => BackendKind::Gpu,
            "auto" => BackendKind::Auto,
            "software" => BackendKind::Software,
            other => {
                return Err(crate::error::Error::usage(format!(
                    "unknown backend {other:?} (cpu, gpu, auto, software)"
                )))
            }
        })
    }
}

/// Build the backend of `kind`. GPU failures are `Error::Gpu`.
///
/// Mesa's software Vulkan driver prints `XDG_RUNTIME_DIR is invalid or not set` whenever an
/// instance enumerates it, which would break `auto`'s silence on machines without a GPU; so
/// for the GPU kinds an unset `XDG_RUNTIME_DIR` is pointed at the temp directory first. Call
/// this before starting threads that read the environment (the CLI does so at start-up).
pub fn select(kind: BackendKind) -> Result<Box<dyn Backend>> {
    if kind != BackendKind::Cpu {
        quiet_mesa();
    }
    #[cfg(feature = "gpu")]
    return Ok(match kind {
        BackendKind::Cpu => Box::new(cpu::Cpu),
        BackendKind::Gpu => Box::new(gpu::Gpu::new(gpu::GpuRequest::Hardware)?),
        BackendKind::Software => Box::new(gpu::Gpu::new(gpu::GpuRequest::Software)?),
        BackendKind::Auto => match gpu::Gpu::new(gpu::GpuRequest::Hardware) {
            Ok(g) => Box::new(CpuFallback(g)),
            Err(_) => Box::new(cpu::Cpu),
        },
    });
    // Without the `gpu` feature `auto` is the CPU, as on a machine without a GPU.
    #[cfg(not(feature = "gpu"))]
    match kind {
        BackendKind::Cpu | BackendKind::Auto => Ok(Box::new(cpu::Cpu)),
        BackendKind::Gpu | BackendKind::Software => Err(crate::Error::Gpu(
            "this build has no GPU backend (built without the `gpu` feature)".into(),
        )),
    }
}

/// Point an unset `XDG_RUNTIME_DIR` at the temp directory (see [`select`]).
pub fn quiet_mesa() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
}

/// `auto` with a GPU: requests the GPU cannot serve (`Error::Gpu`, e.g. Ns > 16 or more PHMM
/// states than fit in workgroup memory) run on the CPU instead; results are the same.
#[cfg(feature = "gpu")]
struct CpuFallback(gpu::Gpu);

#[cfg(feature = "gpu")]
impl Backend for CpuFallback {
    fn name(&self) -> String {
        format!("{} (cpu fallback)", self.0.name())
    }

    fn psm_search(&self, events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>> {
        match self.0.psm_search(events, specs) {
            Err(e) if e.kind() == ErrorKind::Gpu => cpu::Cpu.psm_search(events, specs),
            r => r,
        }
    }

    fn psm_search_tiled(
        &self,
        events: &[bool],
        specs: &[SearchSpec],
    ) -> Result<Vec<Vec<Candidate>>> {
        match self.0.psm_search_tiled(events, specs) {
            Err(e) if e.kind() == ErrorKind::Gpu => cpu::Cpu.psm_search_tiled(events, specs),
            r => r,
        }
    }

    fn phmm_forward(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
    ) -> Result<Vec<f64>> {
        match self.0.phmm_forward(xyz, models, windows) {
            Err(e) if e.kind() == ErrorKind::Gpu => cpu::Cpu.phmm_forward(xyz, models, windows),
            r => r,
        }
    }

    fn phmm_forward_above(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
        floors: &[f64],
    ) -> Result<Vec<f64>> {
        match self.0.phmm_forward_above(xyz, models, windows, floors) {
            Err(e) if e.kind() == ErrorKind::Gpu => {
                cpu::Cpu.phmm_forward_above(xyz, models, windows, floors)
            }
            r => r,
        }
    }
}

/// So a `Box<dyn Backend>` from [`select`] goes wherever a backend is expected.
impl<B: Backend + ?Sized> Backend for Box<B> {
    fn name(&self) -> String {
        (**self).name()
    }

    fn psm_search(&self, events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>> {
        (**self).psm_search(events, specs)
    }

    fn psm_search_tiled(
        &self,
        events: &[bool],
        specs: &[SearchSpec],
    ) -> Result<Vec<Vec<Candidate>>> {
        (**self).psm_search_tiled(events, specs)
    }

    fn phmm_forward(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
    ) -> Result<Vec<f64>> {
        (**self).phmm_forward(xyz, models, windows)
    }

    fn phmm_forward_above(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
        floors: &[f64],
    ) -> Result<Vec<f64>> {
        (**self).phmm_forward_above(xyz, models, windows, floors)
    }
}
