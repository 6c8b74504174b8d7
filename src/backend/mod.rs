//! Compute backends. The two kernels of the engine, the PSM search and the batched PHMM
//! forward pass, sit behind one small trait; the CPU implementation is the oracle every other
//! backend is tested against (one test body runs on every backend, see `tests/backends.rs`).
//!
//! Each GPU kernel `shaders/<name>.wgsl` has a CPU twin `backend/cpu/<name>.rs`.

pub mod cpu;

use crate::error::Result;
use crate::phmm::Phmm;
use crate::search::{Candidate, SearchSpec};

/// One window for the batched forward pass: samples `start .. start + len` of the observation,
/// scored by `models[model]` with parameter `theta`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// Which end states the log-likelihood sums over.
    pub end: EndStates,
    pub model: usize,
    pub start: usize,
    pub len: usize,
    pub theta: [f64; 3],
}

/// End states of a forward pass. The paper sums over all of them; the combined extraction
/// requires the window to reach the model's last fifth, so a window cannot score well by
/// matching only the first states (a hand at rest matches the start of every reach).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EndStates {
    #[default]
    All,
    /// States `>= Phmm::tail_start()`.
    Tail,
}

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
}
