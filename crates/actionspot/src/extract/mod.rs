//! Finding actions in an observation: the paper's two-stage protocol (`paper`), candidate pools
//! (`pool`), the combined score and its fitting (`combine`, `calibrate`), task decoding
//! (`decode`), choosing windows from the pools (`select`), the open world (`openworld`), and
//! the one entry point over all of them: a [`Method`] (`method`) run by an [`Extractor`]
//! (`extractor`) answers [`Detection`]s (`detection`), offline or from a stream (`live`).

pub mod adapt;
pub(crate) mod background;
pub mod calibrate;
pub(crate) mod combine;
pub(crate) mod decode;
pub mod defaults;
pub mod detection;
pub mod extractor;
pub mod live;
pub mod method;
pub(crate) mod norm;
pub mod open_calibrate;
pub mod openworld;
pub mod paper;
pub mod pool;
pub(crate) mod rivals;
pub mod sanity;
pub(crate) mod select;

pub use adapt::{AdaptOptions, Adaptation, FirstPass};
pub use detection::{labels_per_frame, Detection};
pub use extractor::{Extractor, PassTimes};
pub use method::{default_method, Method};
pub use paper::{extract, pick, ExtractOptions, ModelResult, Ranking, Scored, DEFAULT_RANKING};
