//! The KIT format's `spatial_relations/frame_N.json` (present in the ZED sample, absent from
//! the motion-capture one) as an additional semantic-event source: a hand's event is a change
//! of the set of objects it is in a chosen relation with (default `moving together`).
//!
//! The source's relations flicker frame to frame (the right hand's `moving together` set
//! changes about 100 times per ZED take, against 2-8 touch changes), so a new set only counts
//! once it has held for [`MIN_FRAMES`] frames; the event is placed where it began.

use crate::error::{Error, Result};
use serde::Deserialize;
use std::path::Path;

/// Frames a relation set must hold before it counts (0.25 s at 60 Hz): chosen from the event
/// counts of the unlabelled ZED takes (docs/kit.md), not from extraction results.
pub const MIN_FRAMES: usize = 15;

/// Relations in one frame file.
pub const MAX_RELATIONS: usize = 1_000_000;

/// Relation names used by default.
pub const DEFAULT_RELATIONS: [&str; 1] = ["moving together"];

#[derive(Deserialize)]
struct Raw {
    subject_index: usize,
    relation_name: String,
    object_index: usize,
}

/// Parse one relations file against its frame's object names (the indices are positions in
/// the frame file's list): returns the (subject, object) instance-name pairs whose relation is
/// one of `wanted`.
pub fn parse(
    bytes: &[u8],
    path: &Path,
    names: &[String],
    wanted: &[String],
) -> Result<Vec<(String, String)>> {
    let raw: Vec<Raw> = serde_json::from_slice(bytes).map_err(|e| {
        let line = (e.line() > 0).then_some(e.line() as u64);
        Error::at(path, line, None, e.to_string())
    })?;
    if raw.len() > MAX_RELATIONS {
        return Err(Error::input(
            path,
            format!(
                "{} relations, above the limit of {MAX_RELATIONS}",
                raw.len()
            ),
        ));
    }
    let mut out = Vec::new();
    for (i, r) in raw.iter().enumerate() {
        let name = |idx: usize, field: &str| {
            names.get(idx).cloned().ok_or_else(|| {
                Error::at(
                    path,
                    None,
                    Some(&format!("[{i}].{field}")),
                    format!("index {idx} beyond the frame's {} objects", names.len()),
                )
            })
        };
        let (s, o) = (
            name(r.subject_index, "subject_index")?,
            name(r.object_index, "object_index")?,
        );
        if wanted.contains(&r.relation_name) {
            out.push((s, o));
        }
    }
    Ok(out)
}

/// The sorted, deduplicated partners of `hand` among `pairs` (either side of a pair).
pub fn partners(pairs: &[(String, String)], hand: &str) -> Vec<String> {
    let mut out: Vec<String> = pairs
        .iter()
        .filter_map(|(s, o)| {
            if s == hand {
                Some(o.clone())
            } else if o == hand {
                Some(s.clone())
            } else {
                None
            }
        })
        .filter(|p| p != hand)
        .collect();
    out.sort();
    out.dedup();
    out
}

/// Debounced change events of a per-frame set (`None` = unknown, the state is held): a new
/// set becomes the state once it has held for `min_frames` known frames in a row, and the
/// event is the frame where it began. The first known set is the initial state (no event).
pub fn events(states: &[Option<Vec<String>>], min_frames: usize) -> Vec<bool> {
    let mut event = vec![false; states.len()];
    let mut current: Option<&Vec<String>> = None;
    let mut candidate: Option<(&Vec<String>, usize, usize)> = None;
    for (k, s) in states.iter().enumerate() {
        let Some(s) = s else { continue };
        let Some(cur) = current else {
            current = Some(s);
            continue;
        };
        if s == cur {
            candidate = None;
            continue;
        }
        let (start, count) = match candidate {
            Some((c, start, count)) if c == s => (start, count + 1),
            _ => (k, 1),
        };
        if count >= min_frames.max(1) {
            current = Some(s);
            event[start] = true;
            candidate = None;
        } else {
            candidate = Some((s, start, count));
        }
    }
    event
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(s: &[&str]) -> Option<Vec<String>> {
        Some(s.iter().map(|x| x.to_string()).collect())
    }

    #[test]
    fn flicker_is_debounced_and_events_mark_the_start() {
        let a = v(&[]);
        let b = v(&["whisk_1"]);
        // b for 1 frame (flicker), then b for 3 frames (an event at its first frame), unknown
        // frames hold the state.
        let states = vec![
            a.clone(),
            b.clone(),
            a.clone(),
            b.clone(),
            None,
            b.clone(),
            b,
            a,
        ];
        let ev = events(&states, 3);
        assert_eq!(
            ev,
            vec![false, false, false, true, false, false, false, false]
        );
        assert_eq!(events(&states, 1).iter().filter(|&&e| e).count(), 4);
    }

    #[test]
    fn indices_resolve_against_the_frame_and_are_checked() {
        let names: Vec<String> = ["bowl_1", "left hand_1"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let wanted = vec!["moving together".to_string()];
        let body =
            br#"[{"subject_index": 0, "relation_name": "moving together", "object_index": 1},
                        {"subject_index": 1, "relation_name": "above", "object_index": 0}]"#;
        let p = parse(body, Path::new("r.json"), &names, &wanted).unwrap();
        assert_eq!(p, vec![("bowl_1".to_string(), "left hand_1".to_string())]);
        assert_eq!(partners(&p, "left hand_1"), vec!["bowl_1".to_string()]);
        let bad = br#"[{"subject_index": 5, "relation_name": "above", "object_index": 0}]"#;
        let m = parse(bad, Path::new("r.json"), &names, &wanted)
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("r.json") && m.contains("[0].subject_index"),
            "{m}"
        );
    }
}
