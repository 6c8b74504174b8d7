//! Importer for the KIT Bimanual Actions Dataset's derived-data format (see docs/kit.md).
//!
//! Source layout (as published, and as in `../shared/kit-bimacs/`):
//! `<src>/*derived_data/<subject>/<task>/take_K/3d_objects/frame_N.json` (one JSON list of
//! tracked objects per frame, bounding boxes in millimetres) and
//! `<src>/*ground_truth/<subject>/<task>/take_K.json` (per hand a flat list
//! `[f0, [action_id, object_id, object_name], f1, ..., f_last]`; action i covers frames
//! `[f_i, f_{i+1})`). The subject folder is spelled `subject0` on one side and `subject_0` on
//! the other, so subjects are matched with underscores removed.
//!
//! Output: one recording CSV per take and hand, `<out>/kit_<task>_<hand>/<subject>_take_K.csv`,
//! with `t = frame / fps`, the hand's box centre in metres, semantic events and KIT labels.
//!
//! Semantic events (the paper's Section 1.1): a change of the touching relation between the
//! hand and any other tracked object (the other hand included), or a track appearing or
//! disappearing. The touching rule is [`TouchRule`]; its thresholds were chosen from the
//! geometry of all frames without labels (docs/kit.md).

use crate::data::recording::Recording;
use crate::error::{Error, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One frame file lists a handful of objects (a few kB); anything this big is not a frame.
pub const MAX_FRAME_BYTES: u64 = 4 << 20;
/// A ground-truth file is a few hundred bytes per hand.
pub const MAX_GROUND_TRUTH_BYTES: u64 = 16 << 20;
/// Frames per take (about 4.6 hours at 60 Hz): bounds memory and the output size.
pub const MAX_FRAMES: usize = 1_000_000;
/// Objects in one frame.
pub const MAX_OBJECTS: usize = 10_000;
/// Takes over the whole source tree.
pub const MAX_TAKES: usize = 10_000;
/// Segments in one hand's ground-truth list.
pub const MAX_SEGMENTS: usize = 100_000;
/// A track whose `certainty` is below this is absent (the tracker's "invalid"). In the shipped
/// recordings every certainty is above 0.99, so no track ever disappears there.
pub const MIN_CERTAINTY: f64 = 0.5;

/// Box coordinates beyond 1,000 km are not a tabletop recording.
pub const MAX_COORDINATE_MM: f64 = 1e9;

/// KIT action ids 1..=13 (0 is idle, which is no label).
pub const ACTIONS: [&str; 13] = [
    "approach", "retreat", "lift", "place", "hold", "pour", "cut", "hammer", "saw", "stir",
    "screw", "drink", "wipe",
];

/// Label name of a KIT action id: `None` for idle, an error for an unknown id.
pub fn action_name(id: u64) -> Option<Option<&'static str>> {
    match id {
        0 => Some(None),
        1..=13 => Some(Some(ACTIONS[id as usize - 1])),
        _ => None,
    }
}

/// Touching with hysteresis on the distance between box centres (mm): a pair starts touching
/// when the distance drops below `on` and stops when it rises above `off`.
///
/// Why centres and not overlap: the boxes have nominal sizes centred on the tracked poses, so
/// a grasped object sits at a fixed centre distance (the rigid-grasp mode of the histograms:
/// hand-whisk 110-139 mm, hand-bottle 100-129 mm) while its box may not overlap the hand's box
/// at all (hand-whisk boxes are 60-70 mm apart during whisking), and a hand resting beside an
/// object overlaps it without touching (hand-bottle boxes overlap in 69% of all frames).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TouchRule {
    /// Centre distance (mm) below which a pair starts touching.
    pub on: f64,
    /// Centre distance (mm) above which a touching pair stops touching; above `on`, so a pair
    /// hovering near one distance does not flicker between the two states.
    pub off: f64,
}

/// The rule of docs/kit.md: the upper edge of the rigid-grasp modes (140 mm), 10 mm hysteresis.
pub const DEFAULT_TOUCH: TouchRule = TouchRule {
    on: 140.0,
    off: 150.0,
};

/// How a hand-object pair's touch thresholds are set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TouchThresholds {
    /// The same centre distances for every take and pair.
    Fixed(TouchRule),
    /// Per take and hand-object pair, from that pair's own distances ([`adaptive_rule`]): a
    /// grasp distance differs between sensors and people (motion capture 100-130 mm, the ZED
    /// boxes 30-200 mm), so one absolute level fires for one person and not the next.
    Adaptive,
}

/// The touching rule: thresholds, and how long a new state must hold before it counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Touch {
    /// Where the thresholds come from.
    pub thresholds: TouchThresholds,
    /// A change of a pair's touching state counts once the new state has held this many
    /// consecutive frames (the event is placed where it began); 1 takes every crossing.
    /// Why: a pair hovering at a threshold (a ZED grasp distance near 140 mm) flickers on and
    /// off every few frames, which is the hand's jitter, not a touch.
    pub min_frames: usize,
}

/// Frames a new touching state must hold under `--touch adaptive`: the debounce of relation
/// events ([`super::relations::MIN_FRAMES`]), so both event sources ignore changes that
/// undo themselves within a quarter second.
pub const ADAPTIVE_MIN_FRAMES: usize = super::relations::MIN_FRAMES;

/// `--touch adaptive`: per-pair thresholds, debounced.
pub const ADAPTIVE_TOUCH: Touch = Touch {
    thresholds: TouchThresholds::Adaptive,
    min_frames: ADAPTIVE_MIN_FRAMES,
};

impl From<TouchRule> for Touch {
    /// A fixed rule taking every crossing (what `--touch ON,OFF` means).
    fn from(rule: TouchRule) -> Touch {
        Touch {
            thresholds: TouchThresholds::Fixed(rule),
            min_frames: 1,
        }
    }
}

/// The adaptive rule's constants, fixed on motion-capture subject 0's geometry (docs/kit.md,
/// "The touching rule"), where its grasp modes (hand-whisk 110-139 mm, hand-bottle 100-129) and
/// its absolute rule (140 / 150 mm) give `on` about 1.25 times the mode.
pub mod adaptive {
    /// `on` is this many times the pair's grasp distance (the lower class's median).
    pub const ON_OVER_GRASP: f64 = 1.25;
    /// `off` over `on`: the absolute rule's 10 mm of hysteresis at 140 mm.
    pub const OFF_OVER_ON: f64 = 150.0 / 140.0;
    /// The pair is never near enough to be a grasp unless the far class's median is this many
    /// times the near one's (a hand beside a bowl it stirs in: 1.1-1.3).
    pub const MIN_FAR_OVER_NEAR: f64 = 1.5;
    /// A grasp is rigid: the near class's interquartile range over its median is at most this
    /// (motion capture's grasps: under 0.1; a hand passing an object: a spread of distances).
    pub const MAX_NEAR_SPREAD: f64 = 0.2;
    /// The near class holds at least this share of the pair's frames (a grasp lasts).
    pub const MIN_NEAR_SHARE: f64 = 0.05;
    /// Pairs seen in fewer frames get no touch (no distribution to read).
    pub const MIN_FRAMES_SEEN: usize = 30;
}

/// Thresholds for one hand-object pair of one take from its own centre distances (mm, any
/// order; non-finite ones ignored), or `None` when the distances show no grasp (the pair then
/// never touches). No labels are read.
///
/// The distances are split in two classes at the threshold that maximises the between-class
/// variance of ln distance (Otsu's method; exact, a sort and prefix sums). The near class is a
/// grasp only if it is rigid (narrow), lasts, and is well apart from the far class; then
/// `on = ON_OVER_GRASP x` its median and `off = OFF_OVER_ON x on`. Relative, so a person
/// whose grasp reads 60 mm and one whose grasp reads 150 mm both touch at their own grasps.
pub fn adaptive_rule(distances: &[f64]) -> Option<TouchRule> {
    use adaptive::*;
    let mut ln: Vec<f64> = distances
        .iter()
        .filter(|d| d.is_finite() && **d > 0.0)
        .map(|d| d.ln())
        .collect();
    let n = ln.len();
    if n < MIN_FRAMES_SEEN {
        return None;
    }
    ln.sort_by(f64::total_cmp);
    let total: f64 = ln.iter().sum();
    let (mut best, mut split, mut below) = (f64::NEG_INFINITY, 0, 0.0);
    for k in 1..n {
        below += ln[k - 1];
        if ln[k] == ln[k - 1] {
            continue;
        }
        let (a, b) = (k as f64, (n - k) as f64);
        let gap = below / a - (total - below) / b;
        let between = a * b * gap * gap;
        if between > best {
            best = between;
            split = k;
        }
    }
    if split == 0 {
        return None;
    }
    let quantile = |s: &[f64], p: f64| s[((p * s.len() as f64) as usize).min(s.len() - 1)].exp();
    let (near, far) = ln.split_at(split);
    let grasp = quantile(near, 0.5);
    let spread = (quantile(near, 0.75) - quantile(near, 0.25)) / grasp;
    let rigid = spread <= MAX_NEAR_SPREAD;
    let lasts = split as f64 >= MIN_NEAR_SHARE * n as f64;
    let apart = quantile(far, 0.5) >= MIN_FAR_OVER_NEAR * grasp;
    (rigid && lasts && apart).then(|| {
        let on = ON_OVER_GRASP * grasp;
        TouchRule {
            on,
            off: OFF_OVER_ON * on,
        }
    })
}

/// An object's axis-aligned box as the KIT files give it, in the source's length unit
/// (millimetres or metres, `units`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
pub struct BoundingBox {
    /// Low x edge.
    pub x0: f64,
    /// High x edge.
    pub x1: f64,
    /// Low y edge.
    pub y0: f64,
    /// High y edge.
    pub y1: f64,
    /// Low z edge.
    pub z0: f64,
    /// High z edge.
    pub z1: f64,
}

impl BoundingBox {
    /// Centre in millimetres.
    pub fn centre(&self) -> [f64; 3] {
        [
            0.5 * (self.x0 + self.x1),
            0.5 * (self.y0 + self.y1),
            0.5 * (self.z0 + self.z1),
        ]
    }
}

/// One tracked object of a frame (other fields of the format are ignored).
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct Object {
    /// The object's box; its centre is the position the touch rule measures.
    pub bounding_box: BoundingBox,
    /// Tracker confidence in `[0, 1]`; below [`MIN_CERTAINTY`] the track counts as absent.
    pub certainty: f64,
    /// Object class (`cup`, `LeftHand`); may be empty, then the instance name stands in.
    #[serde(default)]
    pub class_name: String,
    /// Unique name of the tracked instance within the take (`cup_1`): how a track is followed
    /// from frame to frame.
    pub instance_name: String,
}

/// Parse one `frame_N.json`. Objects with non-finite coordinates or certainty are errors (they
/// would poison the CSV). The same instance may appear twice in one frame (two tracker messages
/// merged; 878 of 7,597 shipped frames): the entry with the highest certainty is kept.
pub fn parse_frame(bytes: &[u8], path: &Path) -> Result<Vec<Object>> {
    Ok(parse_frame_raw(bytes, path)?.0)
}

/// [`parse_frame`], also returning every entry's instance name in file order (the indices of
/// `spatial_relations` files point into that list).
pub fn parse_frame_raw(bytes: &[u8], path: &Path) -> Result<(Vec<Object>, Vec<String>)> {
    let objs: Vec<Object> = serde_json::from_slice(bytes).map_err(|e| json_error(path, &e))?;
    if objs.len() > MAX_OBJECTS {
        return Err(Error::input(
            path,
            format!("{} objects, above the limit of {MAX_OBJECTS}", objs.len()),
        ));
    }
    let names: Vec<String> = objs.iter().map(|o| o.instance_name.clone()).collect();
    let mut out: Vec<Object> = Vec::with_capacity(objs.len());
    for (i, o) in objs.into_iter().enumerate() {
        let b = &o.bounding_box;
        // Bounded, not just finite: centres and distances of huge finite coordinates would
        // overflow to infinity and end up in the CSV (found by fuzz/kit_import).
        let sane = [b.x0, b.x1, b.y0, b.y1, b.z0, b.z1]
            .iter()
            .all(|v| v.abs() <= MAX_COORDINATE_MM);
        if !sane || !o.certainty.is_finite() {
            return Err(Error::at(
                path,
                None,
                Some(&format!("[{i}].bounding_box")),
                format!(
                    "coordinates must lie within +-{MAX_COORDINATE_MM:e} mm and certainty must \
                     be finite"
                ),
            ));
        }
        match out.iter_mut().find(|x| x.instance_name == o.instance_name) {
            Some(prev) if prev.certainty < o.certainty => *prev = o,
            Some(_) => {}
            None => out.push(o),
        }
    }
    Ok((out, names))
}

fn json_error(path: &Path, e: &serde_json::Error) -> Error {
    let line = (e.line() > 0).then_some(e.line() as u64);
    Error::at(path, line, None, e.to_string())
}

/// Which hand(s) to import.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum HandChoice {
    /// The left hand only.
    Left,
    /// The right hand only.
    Right,
    /// Each hand as its own task (`kit_<task>_left`, `kit_<task>_right`).
    Both,
}

/// One hand: whose track gives a recording's position and whose ground truth its labels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hand {
    /// The left hand.
    Left,
    /// The right hand.
    Right,
}

impl Hand {
    /// Name in output task directories (`kit_<task>_left`).
    pub fn name(self) -> &'static str {
        match self {
            Hand::Left => "left",
            Hand::Right => "right",
        }
    }
    /// Key of the hand's list in a ground-truth file.
    pub fn key(self) -> &'static str {
        match self {
            Hand::Left => "left_hand",
            Hand::Right => "right_hand",
        }
    }
    /// The hand's name with case, spaces and underscores removed.
    fn folded(self) -> &'static str {
        match self {
            Hand::Left => "lefthand",
            Hand::Right => "righthand",
        }
    }
    /// Whether `o` is this hand's track, by class or instance name in any case and spacing:
    /// `RightHand` / `RightHand_4` (motion capture), `right hand` / `right hand_1` (ZED).
    pub fn is(self, o: &Object) -> bool {
        fold(&o.class_name) == self.folded() || {
            let inst = fold(&o.instance_name);
            inst.trim_end_matches(|c: char| c.is_ascii_digit()) == self.folded()
        }
    }
}

/// Lower case, letters and digits only: `right hand_1` and `RightHand_1` both fold to
/// `righthand1`. Lower-cased before filtering, since lower case can add marks that are not
/// letters (`İ` is `i` and a combining dot), and cut to the 64 bytes a channel name may hold
/// (`data::channels::name_problem`), so any class name folds to a valid channel name.
fn fold(name: &str) -> String {
    let mut out = String::new();
    for c in name
        .chars()
        .flat_map(char::to_lowercase)
        .filter(|c| c.is_alphanumeric())
    {
        if out.len() + c.len_utf8() > crate::data::channels::MAX_NAME_BYTES {
            break;
        }
        out.push(c);
    }
    out
}

impl HandChoice {
    /// The hands to import, in output order (left before right).
    pub fn hands(self) -> Vec<Hand> {
        match self {
            HandChoice::Left => vec![Hand::Left],
            HandChoice::Right => vec![Hand::Right],
            HandChoice::Both => vec![Hand::Left, Hand::Right],
        }
    }
}

/// One hand's ground truth: (first frame, label) segments sorted by frame, and the last frame.
#[derive(Clone, Debug, PartialEq)]
pub struct HandTruth {
    /// Each segment's first frame and its label (`None`: idle), sorted by frame.
    pub segments: Vec<(u64, Option<&'static str>)>,
    /// The list's final frame: the last segment ends there.
    pub last: u64,
    /// The list's frames were not in order and were sorted.
    pub sorted: bool,
}

impl HandTruth {
    /// Label of every frame `0..n`: segment i covers `[f_i, f_{i+1})` (the last one up to
    /// `last`); frames outside every segment are unlabelled.
    pub fn labels(&self, n: usize) -> Vec<Option<&'static str>> {
        self.labels_from(0, n)
    }

    /// Labels of frames `first..first + n`.
    pub fn labels_from(&self, first: u64, n: usize) -> Vec<Option<&'static str>> {
        let mut out = vec![None; n];
        let local = |f: u64| (f.saturating_sub(first) as usize).min(n);
        for (i, &(f, label)) in self.segments.iter().enumerate() {
            let end = self.segments.get(i + 1).map_or(self.last, |s| s.0);
            let (a, b) = (local(f), local(end));
            for v in &mut out[a..b.max(a)] {
                *v = label;
            }
        }
        out
    }
}

/// Parse `take_K.json`: `{"left_hand": [...], "right_hand": [...]}`. A hand missing from the
/// file has no truth (an error only when that hand is imported).
pub fn parse_ground_truth(bytes: &[u8], path: &Path) -> Result<BTreeMap<String, HandTruth>> {
    let v: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| json_error(path, &e))?;
    let obj = v
        .as_object()
        .ok_or_else(|| Error::input(path, "expected a JSON object with left_hand/right_hand"))?;
    let mut out = BTreeMap::new();
    for key in ["left_hand", "right_hand"] {
        let Some(list) = obj.get(key) else { continue };
        out.insert(key.to_string(), parse_hand(list, path, key)?);
    }
    if out.is_empty() {
        return Err(Error::input(
            path,
            "neither `left_hand` nor `right_hand` is present",
        ));
    }
    Ok(out)
}

fn parse_hand(list: &serde_json::Value, path: &Path, key: &str) -> Result<HandTruth> {
    let bad = |i: Option<usize>, msg: &str| {
        let field = match i {
            Some(i) => format!("{key}[{i}]"),
            None => key.to_string(),
        };
        Error::at(path, None, Some(&field), msg)
    };
    let items = list
        .as_array()
        .ok_or_else(|| bad(None, "expected a list [frame, [action, object, name], ...]"))?;
    if items.len() < 3 || items.len() % 2 == 0 {
        return Err(bad(
            None,
            "expected an odd-length list: frame, [action, ...], ..., last frame",
        ));
    }
    if items.len() / 2 > MAX_SEGMENTS {
        return Err(bad(None, &format!("more than {MAX_SEGMENTS} segments")));
    }
    let frame = |i: usize| -> Result<u64> {
        items[i]
            .as_u64()
            .filter(|&f| f < MAX_FRAMES as u64)
            .ok_or_else(|| {
                bad(
                    Some(i),
                    &format!("expected a frame index in 0..{MAX_FRAMES}"),
                )
            })
    };
    let mut segments = Vec::with_capacity(items.len() / 2);
    for i in (0..items.len() - 1).step_by(2) {
        let f = frame(i)?;
        let id = items[i + 1]
            .as_array()
            .and_then(|a| a.first())
            .and_then(|x| x.as_u64())
            .ok_or_else(|| bad(Some(i + 1), "expected [action_id, object_id, object_name]"))?;
        let label = action_name(id)
            .ok_or_else(|| bad(Some(i + 1), &format!("unknown KIT action id {id} (0..=13)")))?;
        segments.push((f, label));
    }
    let last = frame(items.len() - 1)?;
    let sorted = segments.windows(2).any(|w| w[1].0 < w[0].0);
    // Stable: segments that share a frame keep their order (the later one wins that frame).
    segments.sort_by_key(|s| s.0);
    let last = last.max(segments.last().map_or(0, |s| s.0));
    Ok(HandTruth {
        segments,
        last,
        sorted,
    })
}

/// Per-frame input of the event derivation: the frame's objects (`None` = the frame file is
/// missing, a dropped message).
pub type Frames = Vec<Option<Vec<Object>>>;

/// What [`hand_track`] counted, for the import summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TrackStats {
    /// Frames with a semantic event: a touch or a track change (a frame with both counts once).
    pub events: usize,
    /// Frames where the hand's touching relation ([`TouchRule`]) with another object changed.
    pub touch_events: usize,
    /// Frames where the set of valid tracks changed (one appeared or vanished).
    pub track_events: usize,
    /// Frames where the hand's own track was absent (position held).
    pub hand_missing: usize,
}

/// What [`hand_track`] derives for one hand: positions (metres), the any-object events, the
/// same events per object class (`event` is their OR) and statistics.
pub struct HandTrack {
    /// Hand position per frame, metres (held over frames where the hand's track is absent).
    pub xyz: Vec<[f64; 3]>,
    /// The any-object semantic events per frame.
    pub event: Vec<bool>,
    /// Per object class, in name order: a touch change with an object of the class, or an
    /// object of the class appearing or vanishing (the hands are classes too).
    pub channels: Vec<crate::data::channels::Channel>,
    /// What the derivation counted.
    pub stats: TrackStats,
}

/// An object's channel name: its class (`bowl`, `LeftHand`, `left hand`; the instance name
/// without its `_<n>` when the class is empty), folded like the hand names, so instances
/// `cup_1` and `cup_2` and both sources' spellings share one channel.
pub fn channel_of(o: &Object) -> String {
    let class = fold(&o.class_name);
    if !class.is_empty() {
        return class;
    }
    let inst = o
        .instance_name
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .trim_end_matches('_');
    match fold(inst) {
        s if s.is_empty() => "object".to_string(),
        s => s,
    }
}

/// Positions (metres), events and statistics of one hand over all frames.
///
/// Missing frames and frames without a valid hand track hold the last known position (before
/// the first sighting: the first known one), so the trajectory has no jumps to the origin;
/// they produce no touch changes (the state is held too). An object whose track disappears
/// stops touching without a second event (its disappearance is the event).
pub fn hand_track(frames: &Frames, hand: Hand, touch: Touch) -> HandTrack {
    let n = frames.len();
    let rules = pair_rules(frames, hand, touch.thresholds);
    let min_frames = touch.min_frames.max(1);
    // Frames with a touch change (dated where the new state began, so possibly earlier than
    // the frame that confirmed it).
    let mut touch_at = vec![false; n];
    // Per instance: a change seen but not yet held `min_frames` frames (where it began, and
    // for how many frames it has held).
    let mut pending: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut xyz: Vec<Option<[f64; 3]>> = vec![None; n];
    let mut event = vec![false; n];
    let mut stats = TrackStats::default();
    // Channel bits per class, and each instance's class (for one that has vanished).
    let mut chans: BTreeMap<String, Vec<bool>> = BTreeMap::new();
    let mut class: BTreeMap<String, String> = BTreeMap::new();
    // Present valid tracks of the previous data frame, and the touching state per instance.
    let mut present: Option<Vec<String>> = None;
    let mut touching: BTreeMap<String, bool> = BTreeMap::new();
    for (k, frame) in frames.iter().enumerate() {
        let Some(objs) = frame else { continue };
        let valid: Vec<&Object> = objs
            .iter()
            .filter(|o| o.certainty >= MIN_CERTAINTY)
            .collect();
        let mut names: Vec<String> = valid.iter().map(|o| o.instance_name.clone()).collect();
        names.sort();
        for o in &valid {
            let c = channel_of(o);
            chans.entry(c.clone()).or_insert_with(|| vec![false; n]);
            class.insert(o.instance_name.clone(), c);
        }
        if let Some(prev) = &present {
            if *prev != names {
                event[k] = true;
                stats.track_events += 1;
                let changed = prev
                    .iter()
                    .filter(|p| names.binary_search(p).is_err())
                    .chain(names.iter().filter(|m| prev.binary_search(m).is_err()));
                for inst in changed {
                    if let Some(bits) = class.get(inst).and_then(|c| chans.get_mut(c)) {
                        bits[k] = true;
                    }
                }
            }
        }
        touching.retain(|name, _| names.binary_search(name).is_ok());
        pending.retain(|name, _| names.binary_search(name).is_ok());
        let me = valid.iter().find(|o| hand.is(o));
        if let Some(me) = me {
            let c = me.bounding_box.centre();
            xyz[k] = Some([c[0] / 1000.0, c[1] / 1000.0, c[2] / 1000.0]);
            for o in valid.iter().filter(|o| o.instance_name != me.instance_name) {
                let d = dist(c, o.bounding_box.centre());
                let was = touching.get(&o.instance_name).copied();
                let now = match rules.get(&o.instance_name).copied().flatten() {
                    None => false,
                    Some(rule) => match was {
                        Some(true) => d <= rule.off,
                        _ => d < rule.on,
                    },
                };
                // The first sighting sets the state without an event (nothing changed yet),
                // unless the object has just appeared (counted as a track event above).
                let Some(w) = was else {
                    touching.insert(o.instance_name.clone(), now);
                    continue;
                };
                if w == now {
                    pending.remove(&o.instance_name);
                    continue;
                }
                let p = pending.entry(o.instance_name.clone()).or_insert((k, 0));
                p.1 += 1;
                if p.1 >= min_frames {
                    let began = p.0;
                    pending.remove(&o.instance_name);
                    touching.insert(o.instance_name.clone(), now);
                    touch_at[began] = true;
                    if let Some(bits) = chans.get_mut(&channel_of(o)) {
                        bits[began] = true;
                    }
                }
            }
        } else {
            stats.hand_missing += 1;
            // Without the hand no relation is known: forget them, so the hand's reappearance
            // (a track event) restarts them.
            touching.clear();
            pending.clear();
        }
        present = Some(names);
    }
    stats.touch_events = touch_at.iter().filter(|&&e| e).count();
    for (e, t) in event.iter_mut().zip(&touch_at) {
        *e |= *t;
    }
    stats.events = event.iter().filter(|&&e| e).count();
    stats.hand_missing += frames.iter().filter(|f| f.is_none()).count();
    // Hold the last position (the first known one before the first sighting).
    let first = xyz.iter().flatten().next().copied().unwrap_or([0.0; 3]);
    let mut last = first;
    let held = xyz
        .into_iter()
        .map(|p| {
            if let Some(p) = p {
                last = p;
            }
            last
        })
        .collect();
    let channels = chans
        .into_iter()
        .map(|(name, bits)| crate::data::channels::Channel { name, bits })
        .collect();
    HandTrack {
        xyz: held,
        event,
        channels,
        stats,
    }
}

/// Each instance's thresholds for `hand` over the take: the fixed rule for every instance, or
/// [`adaptive_rule`] of the instance's centre distances in the frames where both are valid
/// (`None`: it never touches).
fn pair_rules(
    frames: &Frames,
    hand: Hand,
    thresholds: TouchThresholds,
) -> BTreeMap<String, Option<TouchRule>> {
    let mut seen: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for objs in frames.iter().flatten() {
        let valid = || objs.iter().filter(|o| o.certainty >= MIN_CERTAINTY);
        let Some(me) = valid().find(|o| hand.is(o)) else {
            continue;
        };
        let c = me.bounding_box.centre();
        for o in valid().filter(|o| o.instance_name != me.instance_name) {
            let d = seen.entry(o.instance_name.clone()).or_default();
            if let TouchThresholds::Adaptive = thresholds {
                d.push(dist(c, o.bounding_box.centre()));
            }
        }
    }
    seen.into_iter()
        .map(|(name, d)| {
            let rule = match thresholds {
                TouchThresholds::Fixed(r) => Some(r),
                TouchThresholds::Adaptive => adaptive_rule(&d),
            };
            (name, rule)
        })
        .collect()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// What a recording's x, y, z are (`import --position`): the hand's box centre itself, or
/// relative to a reference that moves with the scene, so a person who works further left or
/// nearer the camera gives the same numbers for the same movement (docs/generalise.md,
/// "Positions relative to the object or the other hand").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Position {
    /// The hand's box centre in the source's frame (the paper's x, y, z).
    #[default]
    Absolute,
    /// Hand centre minus the centre of the nearest object that is not a hand; a new nearest
    /// object takes over once it has been the nearest for 15 frames.
    Object,
    /// Hand centre minus the other hand's centre.
    OtherHand,
}

impl Position {
    /// The name `--position` takes.
    pub fn name(self) -> &'static str {
        match self {
            Position::Absolute => "absolute",
            Position::Object => "object",
            Position::OtherHand => "other-hand",
        }
    }
}

/// A new nearest object becomes the reference of `--position object` once it has been the
/// nearest for this many consecutive frames with the hand: the debounce of relation events
/// ([`super::relations::MIN_FRAMES`]), so a hand passing between two objects at similar
/// distances does not switch its reference (and jump its position) every few frames.
pub const REFERENCE_MIN_FRAMES: usize = super::relations::MIN_FRAMES;

impl Hand {
    /// The other hand.
    pub fn other(self) -> Hand {
        match self {
            Hand::Left => Hand::Right,
            Hand::Right => Hand::Left,
        }
    }
}

/// The hand's position relative to `position`'s reference, metres, per frame (`Absolute`:
/// the hand's centre, as [`hand_track`] gives it); `None` when no frame has both the hand and
/// a reference (the caller refuses the take).
///
/// Frames without the hand (a missing frame file, an absent track) or without any reference
/// (no object but the hands; the other hand absent) hold the last relative position, and the
/// frames before the first known one take the first, as [`hand_track`] holds absolute ones.
/// For `Object`, the reference is the nearest valid object that is neither hand (centre
/// distance; ties by instance name); another object takes over once it has been the nearest
/// in [`REFERENCE_MIN_FRAMES`] consecutive frames with the hand (causal: the switch is where
/// it is confirmed), and at once when the reference's track vanishes.
pub fn relative_positions(
    frames: &Frames,
    hand: Hand,
    position: Position,
) -> Option<Vec<[f64; 3]>> {
    let mut reference: Option<String> = None;
    // The nearest object other than the reference, and for how many frames it has been.
    let mut challenger: Option<(String, usize)> = None;
    let mut raw: Vec<Option<[f64; 3]>> = Vec::with_capacity(frames.len());
    for frame in frames {
        let rel = frame.as_ref().and_then(|objs| {
            let valid = || objs.iter().filter(|o| o.certainty >= MIN_CERTAINTY);
            let c = valid().find(|o| hand.is(o))?.bounding_box.centre();
            let r = match position {
                Position::Absolute => [0.0; 3],
                Position::OtherHand => valid().find(|o| hand.other().is(o))?.bounding_box.centre(),
                Position::Object => {
                    let objects = || valid().filter(|o| !Hand::Left.is(o) && !Hand::Right.is(o));
                    let d = |o: &Object| dist(c, o.bounding_box.centre());
                    let Some(nearest) = objects().min_by(|a, b| {
                        d(a).total_cmp(&d(b))
                            .then_with(|| a.instance_name.cmp(&b.instance_name))
                    }) else {
                        reference = None;
                        challenger = None;
                        return None;
                    };
                    let current = reference
                        .as_ref()
                        .and_then(|r| objects().find(|o| &o.instance_name == r));
                    let chosen = match current {
                        Some(cur) if cur.instance_name == nearest.instance_name => {
                            challenger = None;
                            cur
                        }
                        Some(cur) => {
                            let held = match challenger.take() {
                                Some((name, n)) if name == nearest.instance_name => n + 1,
                                _ => 1,
                            };
                            if held >= REFERENCE_MIN_FRAMES {
                                reference = Some(nearest.instance_name.clone());
                                nearest
                            } else {
                                challenger = Some((nearest.instance_name.clone(), held));
                                cur
                            }
                        }
                        None => {
                            reference = Some(nearest.instance_name.clone());
                            challenger = None;
                            nearest
                        }
                    };
                    chosen.bounding_box.centre()
                }
            };
            Some([
                (c[0] - r[0]) / 1000.0,
                (c[1] - r[1]) / 1000.0,
                (c[2] - r[2]) / 1000.0,
            ])
        });
        raw.push(rel);
    }
    let mut last = raw.iter().flatten().next().copied()?;
    Some(
        raw.into_iter()
            .map(|p| {
                if let Some(p) = p {
                    last = p;
                }
                last
            })
            .collect(),
    )
}

/// Read a file after checking its size against `limit`.
pub(crate) fn read_capped(path: &Path, limit: u64) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(Error::input(path, "expected a file"));
    }
    if meta.len() > limit {
        return Err(Error::input(
            path,
            format!("file is {} bytes, above the {limit} byte limit", meta.len()),
        ));
    }
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

pub(crate) fn sorted_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let p = entry.map_err(|e| Error::io(dir, e))?.path();
        if p.is_dir() {
            out.push(p);
        }
        if out.len() > MAX_TAKES {
            return Err(Error::input(dir, format!("more than {MAX_TAKES} entries")));
        }
    }
    out.sort();
    Ok(out)
}

pub(crate) fn name_of(p: &Path) -> String {
    p.file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string()
}

/// Build one hand's recording from a take's frames (frame 0 first) and ground truth.
pub fn take_recording(
    frames: &Frames,
    truth: &HandTruth,
    hand: Hand,
    fps: f64,
    touch: Touch,
) -> Result<(Recording, TrackStats)> {
    take_recording_from(0, frames, truth, hand, fps, touch, false)
}

/// [`take_recording`] for frames that start at frame number `first` (`t = frame / fps`), with
/// one event channel per object class when `channels` is set.
pub fn take_recording_from(
    first: u64,
    frames: &Frames,
    truth: &HandTruth,
    hand: Hand,
    fps: f64,
    touch: Touch,
    channels: bool,
) -> Result<(Recording, TrackStats)> {
    let n = frames.len();
    let track = hand_track(frames, hand, touch);
    let t: Vec<f64> = (0..n).map(|k| (first + k as u64) as f64 / fps).collect();
    let labels: Vec<Option<&str>> = truth.labels_from(first, n);
    let mut rec = Recording::new(t, track.event, track.xyz, &labels)?;
    if channels {
        rec = rec.with_channels(track.channels)?;
    }
    Ok((rec, track.stats))
}

#[cfg(test)]
mod tests {
    use super::super::kit_source::{import_files, ImportOptions};
    use super::*;

    fn import(
        src: &Path,
        opts: &ImportOptions,
        warn: &mut dyn FnMut(String),
    ) -> Result<(
        super::super::kit_source::DatasetFiles,
        Vec<super::super::kit_source::Imported>,
    )> {
        import_files(src, opts, warn).map(|(f, s)| (f, s.recordings))
    }

    fn obj(name: &str, class: &str, c: [f64; 3], certainty: f64) -> String {
        format!(
            r#"{{"bounding_box": {{"x0": {}, "x1": {}, "y0": {}, "y1": {}, "z0": {}, "z1": {}}},
                "certainty": {certainty}, "class_index": 0, "class_name": "{class}",
                "colour": [0, 0, 0], "instance_name": "{name}"}}"#,
            c[0] - 50.0,
            c[0] + 50.0,
            c[1] - 100.0,
            c[1] + 100.0,
            c[2] - 25.0,
            c[2] + 25.0
        )
    }

    /// A take where the right hand reaches the whisk (frame 2), holds it, and lets go (frame 5).
    fn write_take(dir: &Path, gt: &str, skip: &[usize]) {
        let frames = dir.join("derived_data/subject0/task_x/take_0/3d_objects");
        std::fs::create_dir_all(&frames).unwrap();
        let gt_dir = dir.join("ground_truth/subject_0/task_x");
        std::fs::create_dir_all(&gt_dir).unwrap();
        std::fs::write(gt_dir.join("take_0.json"), gt).unwrap();
        let hand_x = [400.0, 250.0, 100.0, 100.0, 100.0, 300.0, 400.0];
        for (k, &x) in hand_x.iter().enumerate() {
            if skip.contains(&k) {
                continue;
            }
            let body = format!(
                "[{}, {}, {}]",
                obj("RightHand_4", "RightHand", [x, 0.0, 0.0], 0.99),
                obj(
                    "LeftHand_5",
                    "LeftHand",
                    [-900.0 - k as f64, 0.0, 0.0],
                    0.99
                ),
                obj("whisk_2", "whisk", [0.0, 0.0, 0.0], 0.99)
            );
            std::fs::write(frames.join(format!("frame_{k}.json")), body).unwrap();
        }
    }

    const GT: &str = r#"{"right_hand": [0, [0, null, null], 1, [1, 4, "whisk_2"], 2, [5, 4, "whisk_2"], 5, [2, 4, "whisk_2"], 6],
                          "left_hand": [0, [0, null, null], 6]}"#;

    fn opts() -> ImportOptions {
        ImportOptions::default()
    }

    /// The progress hook hears of each take, of all the source's takes.
    #[test]
    fn import_reports_each_take() {
        let dir = tempfile::tempdir().unwrap();
        write_take(dir.path(), GT, &[]);
        let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let s = seen.clone();
        let progress = crate::progress::Progress::new(move |d, t| s.lock().unwrap().push((d, t)));
        super::super::kit_source::import(
            dir.path(),
            &opts(),
            &progress,
            &mut |_, _| Ok(()),
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(*seen.lock().unwrap(), [(1, 1)]);
    }

    /// `--channels objects`: one column per object class, `event` their OR, the names in the
    /// summary; without it the recordings are as before (no channel column).
    #[test]
    fn import_writes_one_channel_per_object_class() {
        let dir = tempfile::tempdir().unwrap();
        write_take(dir.path(), GT, &[]);
        let with = ImportOptions {
            channels: true,
            ..opts()
        };
        let (files, rows) = import(dir.path(), &with, &mut |_| {}).unwrap();
        let (plain, _) = import(dir.path(), &opts(), &mut |_| {}).unwrap();
        assert_eq!(rows[1].channels, ["lefthand", "righthand", "whisk"]);
        for ((_, bytes), (_, plain)) in files.iter().zip(&plain) {
            let rec = Recording::parse(bytes, Path::new("r.csv")).unwrap();
            let base = Recording::parse(plain, Path::new("r.csv")).unwrap();
            assert!(base.channels().is_empty());
            assert_eq!(rec.event, base.event);
            let or: Vec<bool> = (0..rec.len())
                .map(|k| rec.channels().iter().any(|c| c.bits[k]))
                .collect();
            assert_eq!(or, rec.event);
        }
        let right = Recording::parse(&files[1].1, Path::new("r.csv")).unwrap();
        assert!(
            right.event.iter().any(|&e| e),
            "the test needs touch events"
        );
        let whisk = &right.channels()[2];
        assert_eq!(
            whisk.bits, right.event,
            "every right-hand change is the whisk's"
        );
        let e = import(
            dir.path(),
            &ImportOptions {
                events: super::super::kit_source::EventSource::Both,
                ..with
            },
            &mut |_| {},
        )
        .unwrap_err();
        assert!(e
            .to_string()
            .contains("--channels objects needs --events touch"));
    }

    #[test]
    fn import_derives_events_labels_and_positions() {
        let dir = tempfile::tempdir().unwrap();
        write_take(dir.path(), GT, &[]);
        let mut warnings = Vec::new();
        let (files, rows) = import(dir.path(), &opts(), &mut |w| warnings.push(w)).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(files.len(), 2);
        assert_eq!(files[1].0, "kit_task_x_right/subject0_take_0.csv");
        let rec = Recording::parse(&files[1].1, Path::new("r.csv")).unwrap();
        assert_eq!(rec.len(), 7);
        // Touch at frame 2 (100 mm < 140), release at frame 5 (300 mm > 150).
        assert_eq!(
            rec.event,
            vec![false, false, true, false, false, true, false]
        );
        assert_eq!(rec.xyz[0], [0.4, 0.0, 0.0]);
        assert_eq!(rows[1].units.name(), "mm");
        assert!((rec.t[3] - 3.0 / 60.0).abs() < 1e-15);
        let labels: Vec<Option<&str>> = (0..7).map(|k| rec.label(k)).collect();
        assert_eq!(
            labels,
            vec![
                None,
                Some("approach"),
                Some("hold"),
                Some("hold"),
                Some("hold"),
                Some("retreat"),
                None
            ]
        );
        assert_eq!(rows[1].touch_events, 2);
        // The left hand never comes near anything.
        let left = Recording::parse(&files[0].1, Path::new("l.csv")).unwrap();
        assert!(left.event.iter().all(|e| !e));
        assert!(!left.has_labels());
    }

    #[test]
    fn hysteresis_keeps_contact_between_on_and_off() {
        // 200 (far), 139 (touch), 145 (still touching), 139, 151 (release), 145 (still apart).
        let frames = at_distances(&[200.0, 139.0, 145.0, 139.0, 151.0, 145.0]);
        let tr = hand_track(&frames, Hand::Right, DEFAULT_TOUCH.into());
        assert_eq!(tr.event, vec![false, true, false, false, true, false]);
        assert_eq!(tr.stats.touch_events, 2);
        // One channel per class: the cup's touch changes; the hand never changed.
        let names: Vec<&str> = tr.channels.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["cup", "righthand"]);
        assert_eq!(tr.channels[0].bits, tr.event);
        assert!(tr.channels[1].bits.iter().all(|&b| !b));
    }

    /// Frames of the right hand at `d[k]` mm (along x) from a cup at the origin.
    fn at_distances(d: &[f64]) -> Frames {
        let b = |x: f64| BoundingBox {
            x0: x - 1.0,
            x1: x + 1.0,
            y0: -1.0,
            y1: 1.0,
            z0: -1.0,
            z1: 1.0,
        };
        d.iter()
            .map(|&x| {
                Some(vec![
                    Object {
                        bounding_box: b(x),
                        certainty: 1.0,
                        class_name: "RightHand".into(),
                        instance_name: "RightHand_1".into(),
                    },
                    Object {
                        bounding_box: b(0.0),
                        certainty: 1.0,
                        class_name: "cup".into(),
                        instance_name: "cup_1".into(),
                    },
                ])
            })
            .collect()
    }

    fn event_frames(tr: &HandTrack) -> Vec<usize> {
        (0..tr.event.len()).filter(|&k| tr.event[k]).collect()
    }

    #[test]
    fn adaptive_touch_takes_the_grasps_and_not_a_resting_hand() {
        // A hand resting against the cup at 80 mm (jitter +-2 mm), two grasps at 40 mm.
        let mut d = Vec::new();
        for (len, level) in [
            (100, 80.0),
            (40, 40.0),
            (100, 80.0),
            (40, 40.0),
            (100, 80.0),
        ] {
            d.extend((0..len).map(|k| level + if k % 2 == 0 { 2.0 } else { -2.0 }));
        }
        let frames = at_distances(&d);
        let tr = hand_track(&frames, Hand::Right, ADAPTIVE_TOUCH);
        // The grasps start at 100 and 240 and end at 140 and 280.
        assert_eq!(event_frames(&tr), [100, 140, 240, 280]);
        assert_eq!(tr.stats.touch_events, 4);
        // The absolute rule reads the rest as one long touch: no event at all.
        let fixed = hand_track(&frames, Hand::Right, DEFAULT_TOUCH.into());
        assert!(event_frames(&fixed).is_empty());
        // The thresholds sit just above the grasp, well below the rest.
        let rule = adaptive_rule(&d).unwrap();
        assert!(
            rule.on > 42.0 && rule.off < 78.0 && rule.on < rule.off,
            "{rule:?}"
        );
    }

    #[test]
    fn adaptive_thresholds_scale_with_the_distances_and_need_a_grasp() {
        let mut d: Vec<f64> = (0..60).map(|k| 110.0 + (k % 5) as f64).collect();
        d.extend((0..200).map(|k| 250.0 + (k % 40) as f64));
        let r = adaptive_rule(&d).unwrap();
        // Relative: every distance twice as far gives thresholds twice as far.
        let twice: Vec<f64> = d.iter().map(|x| 2.0 * x).collect();
        let r2 = adaptive_rule(&twice).unwrap();
        assert!((r2.on - 2.0 * r.on).abs() < 1e-9 && (r2.off - 2.0 * r.off).abs() < 1e-9);
        // A hand sweeping past (no rigid near class) never touches.
        let sweep: Vec<f64> = (0..300)
            .map(|k| 150.0 + 350.0 * (k as f64 / 300.0 * std::f64::consts::PI).sin())
            .collect();
        assert_eq!(adaptive_rule(&sweep), None);
        // A hand always near one distance (stirring beside a bowl: far / near under 1.5).
        let near: Vec<f64> = (0..300).map(|k| 180.0 + (k % 60) as f64).collect();
        assert_eq!(adaptive_rule(&near), None);
        // Too few frames, or only non-finite ones: no distribution to read.
        assert_eq!(adaptive_rule(&d[..20]), None);
        assert_eq!(adaptive_rule(&[f64::NAN; 100]), None);
        let frames = at_distances(&sweep);
        assert!(event_frames(&hand_track(&frames, Hand::Right, ADAPTIVE_TOUCH)).is_empty());
    }

    #[test]
    fn a_touch_counts_once_it_has_held_min_frames_and_is_dated_where_it_began() {
        // 200 far; a 2-frame dip (frames 3-4); a 5-frame touch (frames 8-12); far again.
        let d = [
            200.0, 200.0, 200.0, 100.0, 100.0, 200.0, 200.0, 200.0, 100.0, 100.0, 100.0, 100.0,
            100.0, 200.0, 200.0, 200.0, 200.0,
        ];
        let frames = at_distances(&d);
        let every = hand_track(&frames, Hand::Right, DEFAULT_TOUCH.into());
        assert_eq!(event_frames(&every), [3, 5, 8, 13]);
        let held = Touch {
            thresholds: TouchThresholds::Fixed(DEFAULT_TOUCH),
            min_frames: 3,
        };
        let tr = hand_track(&frames, Hand::Right, held);
        assert_eq!(event_frames(&tr), [8, 13]);
        assert_eq!(tr.stats.touch_events, 2);
        // The channel is dated the same way.
        let cup = tr.channels.iter().find(|c| c.name == "cup").unwrap();
        assert_eq!(cup.bits, tr.event);
    }

    #[test]
    fn missing_frames_hold_the_last_position_and_tracks_can_vanish() {
        let dir = tempfile::tempdir().unwrap();
        write_take(dir.path(), GT, &[3, 4]);
        let mut warnings = Vec::new();
        let (files, rows) = import(dir.path(), &opts(), &mut |w| warnings.push(w)).unwrap();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("2 frame files missing"));
        let rec = Recording::parse(&files[1].1, Path::new("r.csv")).unwrap();
        assert_eq!(rec.len(), 7);
        assert_eq!(rec.xyz[3], rec.xyz[2]);
        assert_eq!(rows[1].missing_frames, 2);

        // A low-certainty whisk is absent: its disappearance and reappearance are events.
        let mk = |c: f64| {
            let body = format!(
                "[{}, {}]",
                obj("RightHand_4", "RightHand", [900.0, 0.0, 0.0], 1.0),
                obj("whisk_2", "whisk", [0.0, 0.0, 0.0], c)
            );
            Some(parse_frame(body.as_bytes(), Path::new("f.json")).unwrap())
        };
        let frames: Frames = vec![mk(1.0), mk(0.1), mk(0.1), mk(1.0)];
        let tr = hand_track(&frames, Hand::Right, DEFAULT_TOUCH.into());
        assert_eq!(tr.event, vec![false, true, false, true]);
        assert_eq!(tr.stats.track_events, 2);
        // The whisk's disappearance and return are the whisk channel's events.
        let whisk = tr.channels.iter().find(|c| c.name == "whisk").unwrap();
        assert_eq!(whisk.bits, tr.event);
    }

    /// One frame: the right hand at `hand` (mm), the left hand at `left` and each
    /// `(instance, centre, certainty)` object.
    fn scene(hand: Option<f64>, left: Option<f64>, objects: &[(&str, f64, f64)]) -> Vec<Object> {
        let b = |x: f64| BoundingBox {
            x0: x - 10.0,
            x1: x + 10.0,
            y0: 40.0,
            y1: 60.0,
            z0: -5.0,
            z1: 5.0,
        };
        let mut out = Vec::new();
        for (name, class, x) in [
            ("RightHand_1", "RightHand", hand),
            ("LeftHand_1", "LeftHand", left),
        ] {
            if let Some(x) = x {
                out.push(Object {
                    bounding_box: b(x),
                    certainty: 1.0,
                    class_name: class.into(),
                    instance_name: name.into(),
                });
            }
        }
        for &(name, x, certainty) in objects {
            let mut bb = b(x);
            // Objects sit 30 mm lower than the hands: the relative z is 30 mm.
            bb.z0 -= 30.0;
            bb.z1 -= 30.0;
            out.push(Object {
                bounding_box: bb,
                certainty,
                class_name: name.trim_end_matches("_1").into(),
                instance_name: name.into(),
            });
        }
        out
    }

    fn xs(p: &[[f64; 3]]) -> Vec<f64> {
        p.iter().map(|v| (v[0] * 1000.0).round()).collect()
    }

    /// `--position object`: the nearest object (not a hand) is the reference, a new nearest
    /// one takes over after REFERENCE_MIN_FRAMES frames, a vanished reference at once; frames
    /// without the hand or any object hold the last relative position.
    #[test]
    fn object_positions_hold_the_reference_with_hysteresis() {
        let n = REFERENCE_MIN_FRAMES;
        // Cup at 0, bowl at 300 mm. The hand starts at 100 (cup nearest), the left hand at
        // 110 is nearer still but is a hand, so it is never the reference.
        let objs = [("cup_1", 0.0, 1.0), ("bowl_1", 300.0, 1.0)];
        let mut hand = vec![100.0; 3];
        hand.extend(vec![200.0; n - 1]); // the bowl nearest, one frame short of a switch
        hand.extend(vec![100.0; 2]); // back to the cup: the count restarts
        hand.extend(vec![220.0; n + 2]); // the bowl nearest long enough
        let mut frames: Frames = hand
            .iter()
            .map(|&x| Some(scene(Some(x), Some(110.0), &objs)))
            .collect();
        let tr = relative_positions(&frames, Hand::Right, Position::Object).unwrap();
        let mut want: Vec<f64> = hand[..3 + n - 1 + 2].to_vec();
        let k = want.len();
        // The switch is confirmed on the n-th frame at 220 mm.
        want.extend(hand[k..k + n - 1].iter().copied());
        want.extend(hand[k + n - 1..].iter().map(|x| x - 300.0));
        assert_eq!(xs(&tr), want);
        for p in &tr {
            assert!(
                (p[1]).abs() < 1e-12 && (p[2] - 0.030).abs() < 1e-12,
                "{p:?}"
            );
        }

        // Hostile frames: a missing frame file, a frame without the hand, a frame with only
        // the hands; each holds the previous relative position. Then the bowl (the
        // reference) vanishes: the cup takes over at once.
        let last = frames.len();
        frames.push(None);
        frames.push(Some(scene(None, Some(110.0), &objs)));
        frames.push(Some(scene(Some(230.0), Some(110.0), &[])));
        frames.push(Some(scene(
            Some(240.0),
            Some(110.0),
            &[("cup_1", 0.0, 1.0), ("bowl_1", 300.0, 0.1)],
        )));
        let tr = relative_positions(&frames, Hand::Right, Position::Object).unwrap();
        assert_eq!(xs(&tr[last..]), [-80.0, -80.0, -80.0, 240.0]);

        // Frames before the first with a reference take the first relative position.
        let mut early: Frames = vec![Some(scene(Some(500.0), None, &[])), None];
        early.extend(frames.iter().cloned());
        let tr = relative_positions(&early, Hand::Right, Position::Object).unwrap();
        assert_eq!(xs(&tr[..3]), [100.0, 100.0, 100.0]);

        // No frame with the hand and an object: no relative position at all.
        let bare: Frames = (0..5)
            .map(|_| Some(scene(Some(100.0), Some(110.0), &[])))
            .collect();
        assert_eq!(
            relative_positions(&bare, Hand::Right, Position::Object),
            None
        );
    }

    /// `--position other-hand` is the hand minus the other hand, held where either is absent;
    /// `absolute` is exactly the recording's default position.
    #[test]
    fn other_hand_and_absolute_positions() {
        let objs = [("cup_1", 0.0, 1.0)];
        let frames: Frames = vec![
            Some(scene(Some(100.0), None, &objs)),
            Some(scene(Some(100.0), Some(-50.0), &objs)),
            Some(scene(Some(120.0), Some(-40.0), &objs)),
            Some(scene(Some(130.0), None, &objs)),
            None,
            Some(scene(Some(150.0), Some(0.0), &objs)),
        ];
        let right = relative_positions(&frames, Hand::Right, Position::OtherHand).unwrap();
        assert_eq!(xs(&right), [150.0, 150.0, 160.0, 160.0, 160.0, 150.0]);
        assert!(right.iter().all(|p| p[1] == 0.0 && p[2] == 0.0));
        let left = relative_positions(&frames, Hand::Left, Position::OtherHand).unwrap();
        assert_eq!(xs(&left), [-150.0, -150.0, -160.0, -160.0, -160.0, -150.0]);
        let abs = relative_positions(&frames, Hand::Right, Position::Absolute).unwrap();
        assert_eq!(
            abs,
            hand_track(&frames, Hand::Right, DEFAULT_TOUCH.into()).xyz
        );
        let alone: Frames = vec![Some(scene(Some(100.0), None, &objs)); 3];
        assert_eq!(
            relative_positions(&alone, Hand::Right, Position::OtherHand),
            None
        );
    }

    #[test]
    fn backwards_ground_truth_is_sorted_with_a_warning() {
        let dir = tempfile::tempdir().unwrap();
        let gt = r#"{"right_hand": [0, [0, null, null], 3, [1, 4, "w"], 2, [3, 4, "w"], 5, [0, null, null], 6],
                     "left_hand": [0, [0, null, null], 6]}"#;
        write_take(dir.path(), gt, &[]);
        let mut warnings = Vec::new();
        let (files, _) = import(dir.path(), &opts(), &mut |w| warnings.push(w)).unwrap();
        assert_eq!(warnings.len(), 1);
        assert!(
            warnings[0].contains("subject0/task_x/take_0") && warnings[0].contains("right_hand"),
            "{}",
            warnings[0]
        );
        let rec = Recording::parse(&files[1].1, Path::new("r.csv")).unwrap();
        assert_eq!(rec.label(2), Some("lift"));
        assert_eq!(rec.label(3), Some("approach"));
        assert_eq!(rec.label(5), None);
    }

    /// The whole import with `--channels objects` takes a class whose lower case is not all
    /// letters (`İstanbul Çay`): it becomes the channel `istanbulçay`, not an error.
    #[test]
    fn import_takes_class_names_of_any_script() {
        let dir = tempfile::tempdir().unwrap();
        write_take(dir.path(), GT, &[]);
        let frames = dir
            .path()
            .join("derived_data/subject0/task_x/take_0/3d_objects");
        for e in std::fs::read_dir(&frames).unwrap() {
            let p = e.unwrap().path();
            let text = std::fs::read_to_string(&p).unwrap();
            let renamed = text.replace(
                r#""class_name": "whisk""#,
                r#""class_name": "İstanbul Çay""#,
            );
            assert_ne!(renamed, text);
            std::fs::write(&p, renamed).unwrap();
        }
        let with = ImportOptions {
            channels: true,
            ..opts()
        };
        let (files, rows) = import(dir.path(), &with, &mut |_| {}).unwrap();
        assert_eq!(rows[1].channels, ["istanbulçay", "lefthand", "righthand"]);
        let right = Recording::parse(&files[1].1, Path::new("r.csv")).unwrap();
        assert_eq!(right.channels()[0].name, "istanbulçay");
    }

    /// Class names of any script fold to valid channel names: `İstanbul Çay` lower-cases to a
    /// combining dot, which is dropped; a 300-byte class is cut to the longest channel name.
    #[test]
    fn any_class_name_folds_to_a_channel_name() {
        let obj = |class: &str, inst: &str| Object {
            bounding_box: serde_json::from_str(r#"{"x0":0,"x1":1,"y0":0,"y1":1,"z0":0,"z1":1}"#)
                .unwrap(),
            certainty: 1.0,
            class_name: class.into(),
            instance_name: inst.into(),
        };
        let long = "Ä".repeat(150);
        for (class, inst, want) in [
            ("İstanbul Çay", "i_1", "istanbulçay"),
            ("", "Çay_Bardağı_2", "çaybardağı"),
            ("..//::", "__1", "object"),
            ("RightHand", "RightHand_4", "righthand"),
            (long.as_str(), "x", &"ä".repeat(32)),
        ] {
            let c = channel_of(&obj(class, inst));
            assert_eq!(c, want, "{class:?}");
            assert_eq!(crate::data::channels::name_problem(&c), None, "{c:?}");
        }
        assert!(Hand::Right.is(&obj("RIGHT HAND", "")));
    }

    #[test]
    fn malformed_inputs_name_file_and_field() {
        let p = Path::new("take_1.json");
        let e = |s: &str| parse_ground_truth(s.as_bytes(), p).unwrap_err().to_string();
        assert!(e("{").starts_with("take_1.json: line 1"), "{}", e("{"));
        assert!(e("[]").contains("expected a JSON object"));
        assert!(e(r#"{"left_hand": [0, [0], 5, 6]}"#).contains("odd-length"));
        let m = e(r#"{"left_hand": [0, [14, 1, "x"], 5]}"#);
        assert!(
            m.contains("field `left_hand[1]`") && m.contains("unknown KIT action id 14"),
            "{m}"
        );
        let m = e(r#"{"left_hand": [0, [1, 1, "x"], -5]}"#);
        assert!(m.contains("field `left_hand[2]`"), "{m}");
        let m = e(r#"{"left_hand": ["a", [1, 1, "x"], 5]}"#);
        assert!(m.contains("field `left_hand[0]`"), "{m}");
        assert!(e(r#"{"other": 1}"#).contains("neither"));

        let f = Path::new("frame_3.json");
        let m = parse_frame(br#"[{"certainty": 1.0, "instance_name": "a"}]"#, f)
            .unwrap_err()
            .to_string();
        assert!(
            m.starts_with("frame_3.json") && m.contains("bounding_box"),
            "{m}"
        );
        assert!(parse_frame(b"{}", f).is_err());

        // Missing source pieces.
        let dir = tempfile::tempdir().unwrap();
        let m = import(dir.path(), &opts(), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(m.contains("derived_data"), "{m}");
        write_take(dir.path(), GT, &[]);
        std::fs::remove_file(dir.path().join("ground_truth/subject_0/task_x/take_0.json")).unwrap();
        let m = import(dir.path(), &opts(), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(m.contains("take_0.json"), "{m}");
        let bad = ImportOptions { fps: 0.0, ..opts() };
        assert!(import(dir.path(), &bad, &mut |_| {}).is_err());
    }

    #[test]
    fn oversized_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        write_take(dir.path(), GT, &[]);
        let f = dir
            .path()
            .join("derived_data/subject0/task_x/take_0/3d_objects/frame_1.json");
        std::fs::write(&f, vec![b' '; MAX_FRAME_BYTES as usize + 1]).unwrap();
        let m = import(dir.path(), &opts(), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("frame_1.json") && m.contains("byte limit"),
            "{m}"
        );
        let f = dir
            .path()
            .join("derived_data/subject0/task_x/take_0/3d_objects/frame_99999999.json");
        std::fs::write(&f, "[]").unwrap();
        let m = import(dir.path(), &opts(), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(m.contains("frame number"), "{m}");
    }

    /// The shipped real recordings: every take imports, take 5's right hand is sorted.
    #[test]
    fn real_kit_data_imports() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/kit-bimacs");
        let src = if src.is_dir() {
            src
        } else {
            PathBuf::from("/work/shared/kit-bimacs")
        };
        if !src.join("optitrack_derived_data").is_dir() {
            // Straight to stderr, past the test harness's capture, so the skip is seen.
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED real_kit_data_imports: {} is absent",
                src.display()
            );
            return;
        }
        let mut warnings = Vec::new();
        let (files, rows) = import(&src, &opts(), &mut |w| warnings.push(w)).unwrap();
        assert_eq!(files.len(), 20);
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("take_5") && warnings[0].contains("right_hand"));
        for r in &rows {
            assert!(r.samples > 600 && r.events >= 2, "{r:?}");
        }
    }
}
