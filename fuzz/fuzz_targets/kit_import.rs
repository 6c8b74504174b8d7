//! The KIT importer's parsers on arbitrary bytes: the first byte picks a frame file
//! (`3d_objects/frame_N.json`) or a ground-truth file (`take_K.json`); accepted input is pushed
//! through the rest of the import (labels per frame, hand tracks and events, CSV).
#![no_main]

use actionspot::data::import::kit::{self, Hand, HandTruth};
use actionspot::data::recording::Recording;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    if which % 2 == 0 {
        if let Ok(objs) = kit::parse_frame(rest, Path::new("frame_0.json")) {
            let frames = vec![Some(objs.clone()), None, Some(objs)];
            let truth = HandTruth {
                segments: vec![(0, Some("approach"))],
                last: 3,
                sorted: false,
            };
            for hand in [Hand::Left, Hand::Right] {
                let (rec, stats) =
                    kit::take_recording(&frames, &truth, hand, 60.0, kit::DEFAULT_TOUCH.into())
                        .expect("an imported take meets the data contract");
                assert_eq!(rec.len(), 3);
                assert!(stats.events <= 3);
                // Whatever the importer writes must load (finite positions, increasing t).
                Recording::parse(rec.to_csv().as_bytes(), Path::new("r.csv"))
                    .expect("an imported recording parses");
            }
        }
    } else if let Ok(gt) = kit::parse_ground_truth(rest, Path::new("take_0.json")) {
        for truth in gt.values() {
            assert!(truth.segments.windows(2).all(|w| w[0].0 <= w[1].0));
            let n = (truth.last as usize + 1).min(100_000);
            assert_eq!(truth.labels(n).len(), n);
        }
    }
});
