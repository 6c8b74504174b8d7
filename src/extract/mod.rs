//! Finding actions in an observation: the paper's two-stage protocol (`paper`), candidate pools
//! (`pool`), the combined score and its fitting (`combine`, `calibrate`), task decoding
//! (`decode`), the extraction modes built on them (`modes`), the one entry point over all
//! of them (`method`: [`Method`], [`Extractor`], [`Detection`]), and its stream (`live`).

pub mod background;
pub mod calibrate;
pub mod combine;
pub mod decode;
pub mod live;
pub mod method;
pub mod modes;
pub mod open_calibrate;
pub mod openworld;
pub mod paper;
pub mod pool;
pub mod rivals;
pub mod sanity;

pub use method::{default_method, labels_per_frame, Detection, Extractor, Method};
pub use paper::{extract, pick, ExtractOptions, ModelResult, Ranking, Scored, DEFAULT_RANKING};
