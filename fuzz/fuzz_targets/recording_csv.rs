//! The recording CSV reader on arbitrary bytes: never panics, and whatever it accepts writes
//! back (`to_csv`) to a CSV that parses to the identical recording.
#![no_main]

use actionspot::data::recording::Recording;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(rec) = Recording::parse(data, Path::new("fuzz.csv")) {
        let again = Recording::parse(rec.to_csv().as_bytes(), Path::new("again.csv"))
            .expect("a written recording parses");
        assert_eq!(again, rec);
    }
});
