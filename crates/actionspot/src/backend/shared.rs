//! Constants the CPU code and the WGSL kernels must agree on, in one place. The shaders repeat
//! them as WGSL `const`s (WGSL cannot import Rust); `tests/shaders.rs` parses each shader with
//! naga and checks every repeated value against these, so a change on one side fails CI.
//! Defined without the `gpu` feature too: the CPU's tiled search uses the same tiles.

/// Starts per tile of the tiled PSM search (`Backend::psm_search_tiled`): a multiple of 64,
/// and the GPU kernel's workgroup width (`psm_search.wgsl`: `WG`, `@workgroup_size`).
pub const TILE_STARTS: usize = 256;

/// Largest PHMM state count on the GPU: alpha (twice) and the means live in workgroup memory
/// (`phmm_forward.wgsl`: `MAX_STATES`, `alpha` has `2 * MAX_STATES` entries).
pub const MAX_GPU_STATES: usize = 512;

/// The forward kernel's stand-in for -inf in f32 (`phmm_forward.wgsl`: `NEG`, and `HALF_NEG`
/// = `NEG / 2`, below which a result reads back as -inf).
pub const NEG: f32 = -1.0e30;

/// Workgroup sizes of the PHMM forward kernel (`phmm_forward.wgsl`: the override `WG`, whose
/// default is the first): one pipeline each; per state count the host picks the size that
/// leaves the fewest lanes idle. The largest equals `MAX_GPU_STATES` (one state per lane).
pub const PHMM_WORKGROUP_SIZES: [usize; 4] = [64, 128, 256, 512];
