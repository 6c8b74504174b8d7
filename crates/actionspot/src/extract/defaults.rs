//! The defaults every surface shows: the CLI's flags and Python's keywords read them here, and
//! here reads them from their one definition (`TrainConfig::default`, `PoolConfig::default`,
//! `DEFAULT_TOP_K`, `DEFAULT_SEED`), so a default changed there changes everywhere.

use crate::extract::pool::PoolConfig;
use crate::train::TrainConfig;
use serde::Serialize;

/// The user-facing parameters' defaults, by their Python keyword names.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Defaults {
    /// PSM bins N_s (`--states`, `psm_states=`).
    pub psm_states: usize,
    /// PSM probability clamp (`--epsilon`).
    pub epsilon: f64,
    /// PHMM states (`--phmm-states`).
    pub phmm_states: usize,
    /// PSM windows kept after NMS (`--pool-size`).
    pub pool_size: usize,
    /// NMS overlap limit (`--nms-iou`).
    pub nms_iou: f64,
    /// Windows kept per block and model (`--pool-keep`).
    pub pool_keep: usize,
    /// K of the paper's protocol (`--top`, `k=`).
    pub k: usize,
    /// Seed of the evaluation split and the augmentation (`--seed`).
    pub seed: u64,
}

/// The defaults, from their definitions.
pub fn defaults() -> Defaults {
    let train = TrainConfig::default();
    let pool = PoolConfig::default();
    Defaults {
        psm_states: train.psm_states,
        epsilon: train.epsilon,
        phmm_states: train.phmm_states,
        pool_size: pool.psm_pool,
        nms_iou: pool.nms_iou,
        pool_keep: pool.keep_per_block,
        k: crate::backend::search::DEFAULT_TOP_K,
        seed: crate::rng::DEFAULT_SEED,
    }
}
