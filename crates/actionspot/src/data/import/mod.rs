//! Importers of real recorded sources into the recording format.

pub mod kit;
pub mod kit_source;
pub mod relations;
pub mod units;
