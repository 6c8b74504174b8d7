//! What an observation is: a recording (time, semantic events, hand position, optional labels),
//! a dataset of recordings per task, the seeded synthetic stand-in for the paper's data, and
//! importers of real sources.

pub mod augment;
pub mod channels;
pub mod dataset;
pub mod import;
mod load;
pub mod mixed;
#[cfg(feature = "parquet")]
pub mod parquet;
pub mod recording;
pub mod synth;
pub mod synth_subjects;
pub mod transform;
