//! The model loader on arbitrary text: never panics, and whatever it accepts saves and loads
//! back to the identical model.
#![no_main]

use actionspot::model::ActionModel;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(m) = ActionModel::from_json(text, Path::new("fuzz.json")) {
        let back = ActionModel::from_json(&m.to_json(), Path::new("again.json"))
            .expect("a saved model loads");
        assert_eq!(back, m);
    }
});
