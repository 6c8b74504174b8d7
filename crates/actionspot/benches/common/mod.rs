//! What the criterion benches share.

use actionspot::backend::gpu::{Gpu, GpuRequest};

/// The GPU of the criterion benches: a hardware adapter, or the software one with
/// `ACTIONSPOT_BENCH_SOFTWARE=1` (lavapipe is slow, so it is opt-in); None, saying so, if absent.
pub fn criterion_gpu() -> Option<Gpu> {
    let req = if std::env::var("ACTIONSPOT_BENCH_SOFTWARE").as_deref() == Ok("1") {
        GpuRequest::Software
    } else {
        GpuRequest::Hardware
    };
    Gpu::new(req)
        .map_err(|e| eprintln!("GPU benches skipped: {e}"))
        .ok()
}
