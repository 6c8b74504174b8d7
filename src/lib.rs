//! actionspot: find known manipulation actions in long observations.
//!
//! Data flows one way: [`recording`]/[`dataset`] (load) -> [`psm`], [`phmm`], [`model`],
//! [`train`] (model) -> [`search`] (PSM candidates) -> [`extract`] (PHMM rescoring) ->
//! [`evaluate`] (report). The compute-heavy kernels sit behind [`backend::Backend`].

// Numeric code indexes several parallel arrays by state or bin; index loops read clearer there.
#![allow(clippy::needless_range_loop)]

pub mod backend;
pub mod bench;
pub mod bench_extraction;
pub mod calibrate;
pub mod cli;
pub mod cli_analysis;
mod cli_batch;
pub mod combine;
pub mod compare;
pub mod dataset;
pub mod decode;
pub mod dtw;
pub mod error;
pub mod evaluate;
pub mod extract;
pub mod figures;
pub mod fsutil;
pub mod kit;
pub mod model;
pub mod phase;
pub mod phmm;
pub mod pool;
pub mod progress;
pub mod psm;
pub mod recognize;
pub mod recording;
pub mod report;
pub mod rng;
pub mod search;
pub mod synth;
pub mod testkit;
pub mod train;
pub mod tune;

pub use error::{Error, Result};
