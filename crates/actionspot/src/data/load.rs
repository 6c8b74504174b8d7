//! Reading one recording from a file, the format chosen by the extension: CSV
//! ([`Recording::parse`]) or, with the `parquet` feature, Parquet (`data::parquet`). It sits
//! beside both readers, so `recording` (the format and its checks) needs nothing from
//! `parquet`, which builds on it.

use crate::data::recording::{
    has_parquet_extension, Recording, MAX_LINE_BYTES, MAX_RECORDING_BYTES,
};
use crate::error::{Error, Result};
use std::path::Path;

impl Recording {
    /// Load and validate a recording: a CSV file, or a `.parquet` file of one recording with
    /// the same columns (`data::parquet`; without the `parquet` feature, refused naming it).
    pub fn load(path: &Path) -> Result<Recording> {
        if has_parquet_extension(path) {
            #[cfg(feature = "parquet")]
            return crate::data::parquet::load_one(path);
            #[cfg(not(feature = "parquet"))]
            return Err(Error::input(
                path,
                "a Parquet file: this build has no Parquet support (cargo feature `parquet`)",
            ));
        }
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(Error::input(
                path,
                "is a directory, expected a recording CSV file",
            ));
        }
        if meta.len() > MAX_RECORDING_BYTES {
            return Err(Error::input(
                path,
                format!(
                    "file is {} bytes, above the {} byte limit for one recording",
                    meta.len(),
                    MAX_RECORDING_BYTES
                ),
            ));
        }
        // The size above is what the file system reports (0 for a pipe or a device): cap the
        // bytes actually read as well.
        let bytes = crate::fsutil::read_capped_lines(path, MAX_RECORDING_BYTES, MAX_LINE_BYTES)?;
        Self::parse(&bytes, path)
    }
}
