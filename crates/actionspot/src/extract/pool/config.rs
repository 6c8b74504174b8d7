//! A pool's parameters, checked (`ParamGuard`).

use crate::error::{Error, Result};
use crate::params::ParamGuard;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
