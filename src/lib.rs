//! actionspot: find known manipulation actions in long observations.
//!
//! Data flows one way: [`recording`]/[`dataset`] (load) -> [`psm`], [`phmm`], [`model`] (model)
//! -> [`search`] (PSM candidates) -> [`extract`] (PHMM rescoring) -> [`evaluate`] (report).
//! The compute-heavy kernels sit behind [`backend::Backend`].

pub mod dataset;
pub mod error;
pub mod fsutil;
pub mod recording;
pub mod rng;
pub mod synth;

pub use error::{Error, Result};
