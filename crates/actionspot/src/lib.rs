//! actionspot: find known manipulation actions in long observations.
//!
//! Each module is a layer that uses only the layers before it (tests/layering.rs checks every
//! `use crate::` against this order, and that no sibling files use each other in a circle):
//! [`error`] -> [`names`] -> [`rng`] -> [`progress`] -> [`params`] -> [`fsutil`] (the
//! utilities every layer may use) -> [`data`] (recordings, datasets, synthetic data, importers)
//! -> [`metrics`] (IoU, hits, average precision over recordings' labels) -> [`model`] (what an
//! action model is: phase mapping, PSM, PHMM, the model file, which records the data
//! augmentation it was trained with) -> [`backend`] (where the numbers are computed: the search
//! contract, CPU oracle, GPU) -> [`testkit`] (seeded models and windows for tests and
//! benchmarks) -> [`train`] (demonstrations to models) -> [`extract`] (finding actions) ->
//! [`evaluate`], [`analysis`] (consumers of extraction, independent of each other) ->
//! [`report`]. The command line is its own crate (the `actionspot` binary at the workspace
//! root: argument parsing, progress bars, `bench`), a thin shell over this one, as is the
//! Python package (`python/`).
//!
//! Cargo features, none by default: `gpu` (the wgpu backend), `figures` (plotters: `report`),
//! `parquet` (recordings in Parquet files), `testkit` (the seeded inputs of benchmarks and
//! parity tests), `clap` (`clap::ValueEnum` on the option enums, for a command line). With
//! none the crate is the core: models, data, the CPU backend, training, extraction,
//! evaluation and analysis.
//!
//! Training on demonstrations held in memory and extracting every occurrence of each action
//! from a new observation (the CLI's `train` and `extract --all` do the same from files):
//!
//! ```
//! use actionspot::backend::cpu::Cpu;
//! use actionspot::data::{dataset::Task, synth};
//! use actionspot::extract::{Extractor, Method};
//! use actionspot::train::{train_task, TrainConfig};
//!
//! let peg: Vec<_> = synth::generate(7).into_iter().filter(|r| r.task == "peg_in_hole").collect();
//! let demos = peg[..4].iter().map(|r| (r.name.clone(), r.rec.clone())).collect();
//! let task = Task::from_recordings("peg_in_hole", demos)?;
//! let cfg = TrainConfig { phmm_states: 10, ..Default::default() };
//! let (models, _warnings) = train_task(&task, &[0, 1, 2, 3], &cfg)?;
//! let extractor = Extractor::new(&models, &Cpu, Default::default())?;
//! for d in extractor.run(&peg[4].rec, &Method::All)? {
//!     println!("{}/{} from {:.2} s to {:.2} s", d.task, d.action, d.start_s, d.end_s);
//! }
//! # Ok::<(), actionspot::Error>(())
//! ```

// `testkit` and `report` are behind features; without them their links in the layer list
// above point to this page (whose features paragraph names them).
#![cfg_attr(not(feature = "testkit"), doc = "[`testkit`]: crate")]
#![cfg_attr(not(feature = "figures"), doc = "[`report`]: crate")]
// Numeric code indexes several parallel arrays by state or bin; index loops read clearer there.
#![allow(clippy::needless_range_loop)]
// Every public item says what it is for, struct fields and enum variants included; the lint
// keeps it so (CI's clippy runs with -D warnings).
#![warn(missing_docs)]

pub mod error;
pub mod fsutil;
pub mod metrics;
pub mod names;
pub mod params;
pub mod progress;
pub mod rng;

pub mod model;

pub mod data;

pub mod backend;

pub mod train;

pub mod extract;

pub mod analysis;
pub mod evaluate;

#[cfg(feature = "figures")]
pub mod report;

#[cfg(any(test, feature = "testkit"))]
pub mod testkit;

pub use error::{Error, Result};
