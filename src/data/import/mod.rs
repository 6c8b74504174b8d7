//! Importers of real recorded sources into the recording format.

pub mod kit;
