//! Candidate pools for extraction that works on realistic observations.
//!
//! The paper's 30 best PSM windows are near-copies of one window, so the PHMM chooses among
//! almost identical candidates. A pool here is the union of
//! 1. PSM windows spread over the observation: each tile of `search::TILE_STARTS` starts
//!    contributes its best windows (`Backend::psm_search_tiled`), then greedy non-maximum
//!    suppression keeps up to `psm_pool` windows whose pairwise IoU stays below `nms_iou`;
//! 2. windows proposed by the trajectory model: a strided grid of (start, length) over the
//!    model's length bounds, all scored by the batched PHMM forward pass;
//! 3. a refinement: around the best windows by the combined score, a finer local grid of
//!    starts and ends.
//!
//! Every window gets the features of the combined score (`combine`): PSM score, raw and mean
//! PHMM log-likelihood, log duration prior.
//!
//! **Memory.** Windows are grouped by start into blocks of `block_starts` samples. Refinement
//! and retention work per block: each block refines around its own best windows and keeps its
//! `keep_per_block` best windows by the combined score and as many mutually distinct ones
//! (`retain`). The observation is processed `chunk_blocks` blocks at a time (`stream`), so the
//! grid of the whole observation (about 2 windows per sample and model) never exists at once:
//! memory is the observation, one chunk's windows, and the retained pools. Task decoding is fed
//! each chunk's windows before retention (`extract::select::scan`). A block depends only on its
//! own windows, so the result does not depend on `chunk_blocks` (tested).

mod config;
mod features;
mod grid;
mod proposals;
mod refinement;
mod retention;
mod score;
mod stream;

pub use config::{PoolConfig, KEEP_PER_BLOCK, MAX_POOL, PSM_PER_BLOCK};
pub use features::Features;
pub(crate) use features::{combined, feature_vector, weighted_sum, NUM_FEATURES};
pub use grid::grid_stride;
pub(crate) use grid::longest;
pub(crate) use proposals::{psm_blocks, psm_proposals, psm_tiles, thin};
pub(crate) use refinement::refinement_windows;
pub(crate) use retention::{narrow, retain};
pub(crate) use score::{score_held, score_windows, Held, Prefix};
#[cfg(test)]
pub(crate) use stream::pool;
pub use stream::PoolTimes;
pub(crate) use stream::{
    coarse_pool, grid_ended, pool_except, pool_of_coarse, score_chunk, stream,
};

/// Fixtures the pool's tests share with `extract::select`'s.
#[cfg(test)]
pub(crate) mod tests {
    use super::PoolConfig;
    use crate::data::recording::Recording;
    use crate::model::ActionModel;
    use crate::params::{Checked, ParamGuard};

    pub(crate) fn model() -> ActionModel {
        model_of("grasp")
    }

    /// A model of `action` of the synthetic milk pouring.
    pub(crate) fn model_of(action: &str) -> ActionModel {
        let synth = crate::data::synth::generate(5);
        let recs: Vec<crate::data::dataset::NamedRecording> = synth
            .into_iter()
            .filter(|r| r.task == "milk_pouring")
            .take(6)
            .map(|r| crate::data::dataset::NamedRecording {
                name: r.name,
                path: "x".into(),
                rec: r.rec,
            })
            .collect();
        let task = crate::data::dataset::Task {
            name: "milk_pouring".into(),
            recordings: recs,
        };
        let cfg = crate::train::TrainConfig {
            phmm_states: 8,
            ..Default::default()
        };
        crate::train::train_action(&task, action, &[0, 1, 2, 3, 4, 5], &cfg)
            .unwrap()
            .0
    }

    /// Recordings of the synthetic set laid end to end: several blocks, several chunks.
    pub(crate) fn long_recording(t: usize) -> Recording {
        let (mut ts, mut ev, mut xyz) = (Vec::new(), Vec::new(), Vec::new());
        for r in crate::data::synth::generate(7) {
            for k in 0..r.rec.len() {
                if ts.len() == t {
                    break;
                }
                ts.push(ts.len() as f64 / 30.0);
                ev.push(r.rec.event[k]);
                xyz.push(r.rec.xyz[k]);
            }
        }
        let labels = vec![None; ts.len()];
        Recording::new(ts, ev, xyz, &labels).unwrap()
    }

    pub(crate) fn small_blocks(keep: usize, chunk_blocks: usize) -> Checked<PoolConfig> {
        PoolConfig {
            block_starts: 300,
            keep_per_block: keep,
            chunk_blocks,
            ..Default::default()
        }
        .check()
        .unwrap()
    }
}
