//! Walking a KIT derived-data source tree (either sample's layout: `optitrack_derived_data/
//! subject0/...` + `optitrack_data_ground_truth/subject_0/...`, or `zed_derived_data/subject_2/
//! ...` + `zed_data_ground_truth/subject_2/...`) and writing one recording per take and hand.
//!
//! One take is in memory at a time: each take's CSVs go to the sink (a [`DirWriter`]) before
//! the next take is read, so a source of many takes imports in bounded memory. Every name
//! read from the tree that becomes part of an output file name is checked
//! ([`crate::fsutil::check_name`]).

use super::kit::{
    name_of, parse_frame_raw, parse_ground_truth, read_capped, relative_positions, sorted_dirs,
    take_recording_from, Frames, Hand, HandChoice, Position, Touch, MAX_FRAMES, MAX_FRAME_BYTES,
    MAX_GROUND_TRUTH_BYTES, MAX_TAKES,
};
use super::relations;
use super::units::{self, Units, UnitsChoice};
use crate::error::{Error, Result};
use crate::fsutil::{check_name, DirWriter};
use crate::progress::Progress;
use std::path::{Path, PathBuf};

/// Which semantic events the recordings get.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EventSource {
    /// Touch changes from box-centre distances ([`Touch`]) and track changes.
    Touch,
    /// Changes of the `spatial_relations` sets (debounced, [`relations::MIN_FRAMES`]).
    Relations,
    /// Either.
    Both,
}

impl std::str::FromStr for EventSource {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "touch" => Ok(EventSource::Touch),
            "relations" => Ok(EventSource::Relations),
            "both" => Ok(EventSource::Both),
            _ => Err(format!("expected touch, relations or both, found {s:?}")),
        }
    }
}

/// Options of [`import`].
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// Which hands become recordings.
    pub hands: HandChoice,
    /// Frames per second of the source: `t = frame / fps` (60 for the shipped samples).
    pub fps: f64,
    /// The touching rule; thresholds in millimetres (whatever the source's unit).
    pub rule: Touch,
    /// The source's length unit, or `Auto` to decide it from the box sizes.
    pub units: UnitsChoice,
    /// Which changes count as semantic events.
    pub events: EventSource,
    /// Relation names that count for [`EventSource::Relations`].
    pub relations: Vec<String>,
    /// Write one event channel per object class (`event:<class>`, [`super::kit::channel_of`]);
    /// `event` stays their OR. Only with touch events.
    pub channels: bool,
    /// What x, y, z are: the hand's centre, or relative to the object or the other hand
    /// ([`relative_positions`]). Events and labels do not depend on it.
    pub position: Position,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            hands: HandChoice::Both,
            fps: 60.0,
            rule: Touch::from(super::kit::DEFAULT_TOUCH),
            units: UnitsChoice::Auto,
            events: EventSource::Touch,
            relations: relations::DEFAULT_RELATIONS
                .iter()
                .map(|s| s.to_string())
                .collect(),
            channels: false,
            position: Position::default(),
        }
    }
}

/// One imported recording, for the summary.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Imported {
    /// Output task directory, `kit_<task>_<hand>`.
    pub task: String,
    /// Output recording name, `<subject>_take_K`.
    pub recording: String,
    /// Samples written (frames from the take's first to its last).
    pub samples: usize,
    /// Samples with a semantic event written (whichever [`EventSource`] was chosen).
    pub events: usize,
    /// Frames with a touch change ([`super::kit::TrackStats`]), whether or not written.
    pub touch_events: usize,
    /// Frames where a track appeared or vanished, whether or not written.
    pub track_events: usize,
    /// Frames where the hand's `spatial_relations` set changed (0 without relation files).
    pub relation_events: usize,
    /// The recording's event channels (empty without `--channels objects`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub channels: Vec<String>,
    /// Frames between the take's first and last without a frame file (positions held).
    pub missing_frames: usize,
    /// Samples with a KIT action label (the rest are idle).
    pub labelled_samples: usize,
    /// The source's length unit.
    pub units: Units,
    /// `"data"` when the unit was decided from the box sizes, `"--units"` when it was forced.
    pub units_from: &'static str,
    /// Median largest box side, in the source's unit (what the unit was decided from).
    pub median_box: f64,
}

/// What an import did: the recordings written, and the units the source was read in.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ImportSummary {
    /// Every recording written, in the order written (source order, left hand first).
    pub recordings: Vec<Imported>,
    /// Units of the takes, e.g. `["m"]`; more than one only for a mixed source (warned).
    pub units: Vec<Units>,
}

/// Semantic events per second of one person's takes of one task and hand: the models time
/// events, so a person whose rate differs several-fold from the training person's will not
/// match them (docs/generalise.md measures this across the ZED people).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EventRate {
    /// Task of the row (`kit_<task>_<hand>`).
    pub task: String,
    /// The subject (`subject_of` of the recording name; `-` when it has none).
    pub subject: String,
    /// Takes counted.
    pub takes: usize,
    /// Samples over those takes.
    pub samples: usize,
    /// Semantic events over those takes.
    pub events: usize,
    /// `events` per second at the import's frame rate.
    pub per_second: f64,
}

impl ImportSummary {
    /// Events per second per (task, subject), in task then subject order, at `fps` samples
    /// per second.
    pub fn event_rates(&self, fps: f64) -> Vec<EventRate> {
        let mut out: Vec<EventRate> = Vec::new();
        for r in &self.recordings {
            let subject = crate::data::dataset::subject_of(&r.recording).unwrap_or("-");
            let row = match out
                .iter_mut()
                .find(|e| e.task == r.task && e.subject == subject)
            {
                Some(e) => e,
                None => {
                    out.push(EventRate {
                        task: r.task.clone(),
                        subject: subject.to_string(),
                        takes: 0,
                        samples: 0,
                        events: 0,
                        per_second: 0.0,
                    });
                    out.last_mut().expect("just pushed")
                }
            };
            row.takes += 1;
            row.samples += r.samples;
            row.events += r.events;
        }
        for e in &mut out {
            e.per_second = e.events as f64 * fps / e.samples.max(1) as f64;
        }
        out.sort_by(|a, b| (&a.task, &a.subject).cmp(&(&b.task, &b.subject)));
        out
    }
}

/// A dataset's files: (path relative to the dataset root, bytes).
pub type DatasetFiles = Vec<(String, Vec<u8>)>;

fn child_ending(src: &Path, suffix: &str) -> Result<PathBuf> {
    let hits: Vec<PathBuf> = sorted_dirs(src)?
        .into_iter()
        .filter(|p| name_of(p).ends_with(suffix))
        .collect();
    match hits.len() {
        1 => Ok(hits[0].clone()),
        0 => Err(Error::input(
            src,
            format!("no *{suffix} directory (expected the KIT derived-data layout)"),
        )),
        _ => Err(Error::input(src, format!("several *{suffix} directories"))),
    }
}

/// Per frame: the (subject, object) instance-name pairs of the wanted relations (`None`: no
/// relations file for that frame).
pub type FrameRelations = Vec<Option<Vec<(String, String)>>>;

/// One take's frames, numbered from `first`, and (when relations are wanted and present) its
/// relation pairs.
pub struct Take {
    /// Number of the take's first frame file (frame files need not start at 0).
    pub first: u64,
    /// Each frame from `first` on; `None` where the frame file is missing.
    pub frames: Frames,
    /// The relation pairs per frame, when relation events were asked for and the take has them.
    pub relations: Option<FrameRelations>,
}

/// A take whose frame numbers span more than this many frames and are more than half
/// missing is refused: it is not a recording with dropped messages (the samples have none),
/// and holding positions over the gap would write a huge CSV from a few files.
pub const MIN_SPAN_CHECKED: usize = 64;

fn frame_files(dir: &Path, prefix: &str) -> Result<Vec<(usize, PathBuf)>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let p = entry.map_err(|e| Error::io(dir, e))?.path();
        let name = name_of(&p);
        let Some(n) = name
            .strip_prefix(prefix)
            .and_then(|s| s.strip_suffix(".json"))
        else {
            continue;
        };
        let n: usize = n.parse().ok().filter(|&n| n < MAX_FRAMES).ok_or_else(|| {
            Error::input(
                &p,
                format!("frame number is not an integer in 0..{MAX_FRAMES}"),
            )
        })?;
        files.push((n, p));
        if files.len() > MAX_FRAMES {
            return Err(Error::input(dir, format!("more than {MAX_FRAMES} frames")));
        }
    }
    files.sort();
    Ok(files)
}

/// Read a take directory (`3d_objects/`, and `spatial_relations/` when `wanted` is given and
/// the folder exists).
pub fn load_take(take: &Path, wanted: Option<&[String]>) -> Result<Take> {
    let dir = take.join("3d_objects");
    let files = frame_files(&dir, "frame_")?;
    let (Some(first), Some(last)) = (files.first(), files.last()) else {
        return Err(Error::input(&dir, "no frame_N.json files"));
    };
    let (first, span) = (first.0, last.0 - first.0 + 1);
    if span > MIN_SPAN_CHECKED && (span - files.len()) * 2 > span {
        return Err(Error::input(
            &dir,
            format!(
                "frames {first}..={} but only {} frame files: more than half of the span is \
                 missing",
                last.0,
                files.len()
            ),
        ));
    }
    let mut frames: Frames = vec![None; span];
    let mut names: Vec<Option<Vec<String>>> = vec![None; span];
    for (n, p) in files {
        let bytes = read_capped(&p, MAX_FRAME_BYTES)?;
        let (objs, raw) = parse_frame_raw(&bytes, &p)?;
        frames[n - first] = Some(objs);
        if wanted.is_some() {
            names[n - first] = Some(raw);
        }
    }
    let rel_dir = take.join("spatial_relations");
    let relations = match wanted {
        Some(wanted) if rel_dir.is_dir() => {
            let mut rel: FrameRelations = vec![None; span];
            for (n, p) in frame_files(&rel_dir, "frame_")? {
                let Some(Some(names)) = n.checked_sub(first).and_then(|k| names.get(k)) else {
                    continue; // no objects for this frame: nothing to resolve against
                };
                let bytes = read_capped(&p, MAX_FRAME_BYTES)?;
                rel[n - first] = Some(relations::parse(&bytes, &p, names, wanted)?);
            }
            Some(rel)
        }
        _ => None,
    };
    Ok(Take {
        first: first as u64,
        frames,
        relations,
    })
}

/// Scale every box of `frames` by `f` (to millimetres).
fn scale(frames: &mut Frames, f: f64) {
    if f == 1.0 {
        return;
    }
    for o in frames.iter_mut().flatten().flatten() {
        let b = &mut o.bounding_box;
        for v in [
            &mut b.x0, &mut b.x1, &mut b.y0, &mut b.y1, &mut b.z0, &mut b.z1,
        ] {
            *v *= f;
        }
    }
}

/// A hand whose box centre moves less than this (mm, over the whole take, on every axis) is
/// not tracked: a constant track is a placeholder, not a recording.
pub const MIN_MOVEMENT_MM: f64 = 1.0;

/// Import a KIT source tree, handing each recording (relative path, CSV bytes) to `sink` as
/// soon as its take is read. `progress` hears the takes imported, of all the source's takes,
/// after each take; `warn` receives non-fatal warnings.
pub fn import(
    src: &Path,
    opts: &ImportOptions,
    progress: &Progress,
    sink: &mut dyn FnMut(&str, &[u8]) -> Result<()>,
    warn: &mut dyn FnMut(String),
) -> Result<ImportSummary> {
    // Camera and motion-capture rates lie far inside this range; outside it `t = frame / fps`
    // over- or underflows (1e-310 gave t = inf).
    if !(MIN_FPS..=MAX_FPS).contains(&opts.fps) {
        return Err(Error::usage(format!(
            "--fps must be in [{MIN_FPS}, {MAX_FPS}], found {}",
            opts.fps
        )));
    }
    if opts.channels && opts.events != EventSource::Touch {
        return Err(Error::usage(
            "--channels objects needs --events touch: the channels split the touch events by object",
        ));
    }
    if !src.is_dir() {
        return Err(Error::input(src, "KIT source directory not found"));
    }
    let derived = child_ending(src, "derived_data")?;
    let gt_root = child_ending(src, "ground_truth")?;
    let gt_subjects = sorted_dirs(&gt_root)?;
    let mut rows = Vec::new();
    let mut takes = 0usize;
    let total = count_takes(&derived)? as u64;
    let wanted = (opts.events != EventSource::Touch).then_some(opts.relations.as_slice());
    for subject in sorted_dirs(&derived)? {
        let sname = name_of(&subject);
        check_name(&sname, "subject", &subject)?;
        let key = sname.replace('_', "");
        let gt_subject = gt_subjects
            .iter()
            .find(|p| name_of(p).replace('_', "") == key)
            .ok_or_else(|| {
                Error::input(
                    &gt_root,
                    format!("no ground truth folder for subject {sname}"),
                )
            })?;
        for task in sorted_dirs(&subject)? {
            let tname = name_of(&task);
            check_name(&tname, "task", &task)?;
            for take in sorted_dirs(&task)? {
                let take_name = name_of(&take);
                if !take_name.starts_with("take_") {
                    continue;
                }
                check_name(&take_name, "take", &take)?;
                takes += 1;
                if takes > MAX_TAKES {
                    return Err(Error::input(src, format!("more than {MAX_TAKES} takes")));
                }
                let gt_path = gt_subject.join(&tname).join(format!("{take_name}.json"));
                let truth =
                    parse_ground_truth(&read_capped(&gt_path, MAX_GROUND_TRUTH_BYTES)?, &gt_path)?;
                let mut t = load_take(&take, wanted)?;
                let objs_dir = take.join("3d_objects");
                let median =
                    units::median_extent(t.frames.iter().flatten().flatten()).unwrap_or(f64::NAN);
                let detected = median.is_finite().then(|| units::decide(median));
                let (unit, from) = match opts.units {
                    UnitsChoice::Fixed(u) => {
                        if detected.is_some_and(|d| d != u) {
                            warn(format!(
                                "warning: {}: boxes look like {} (median side {median:.3}) but \
                                 --units {} was given",
                                objs_dir.display(),
                                detected.map_or("?", |d| d.name()),
                                u.name()
                            ));
                        }
                        (u, "--units")
                    }
                    UnitsChoice::Auto => (detected.unwrap_or(Units::Mm), "data"),
                };
                scale(&mut t.frames, unit.to_mm());
                if opts.events != EventSource::Touch && t.relations.is_none() {
                    warn(format!(
                        "warning: {}: no spatial_relations folder; relation events are empty",
                        take.display()
                    ));
                }
                let missing = t.frames.iter().filter(|f| f.is_none()).count();
                if missing > 0 {
                    warn(format!(
                        "warning: {}: {missing} frame files missing; the last position is held",
                        take.display()
                    ));
                }
                for hand in opts.hands.hands() {
                    let truth = truth
                        .get(hand.key())
                        .ok_or_else(|| Error::at(&gt_path, None, Some(hand.key()), "missing"))?;
                    if truth.sorted {
                        warn(format!(
                            "warning: {sname}/{tname}/{take_name}: {} ground-truth frames go \
                             backwards; segments sorted by frame",
                            hand.key()
                        ));
                    }
                    let (mut rec, mut stats) = take_recording_from(
                        t.first,
                        &t.frames,
                        truth,
                        hand,
                        opts.fps,
                        opts.rule,
                        opts.channels,
                    )
                    .map_err(|e| e.context(format!("{sname}/{tname}/{take_name}")))?;
                    check_hand(&t.frames, hand, &stats, &rec.xyz, unit, &objs_dir)?;
                    if opts.position != Position::Absolute {
                        rec.xyz = relative_positions(&t.frames, hand, opts.position)
                            .ok_or_else(|| no_reference(hand, opts.position, &objs_dir))?;
                    }
                    let mut relation_events = 0;
                    if let Some(rel) = &t.relations {
                        let ev = hand_relation_events(&t.frames, rel, hand);
                        relation_events = ev.iter().filter(|&&e| e).count();
                        match opts.events {
                            EventSource::Relations => rec.event = ev,
                            EventSource::Both => {
                                for (a, b) in rec.event.iter_mut().zip(ev) {
                                    *a |= b;
                                }
                            }
                            EventSource::Touch => {}
                        }
                    } else if opts.events == EventSource::Relations {
                        rec.event.iter_mut().for_each(|e| *e = false);
                    }
                    stats.events = rec.event.iter().filter(|&&e| e).count();
                    let task_dir = format!("kit_{tname}_{}", hand.name());
                    let rname = format!("{sname}_{take_name}");
                    sink(&format!("{task_dir}/{rname}.csv"), rec.to_csv().as_bytes())?;
                    rows.push(Imported {
                        task: task_dir,
                        recording: rname,
                        samples: rec.len(),
                        events: stats.events,
                        touch_events: stats.touch_events,
                        track_events: stats.track_events,
                        relation_events,
                        channels: rec.channels().iter().map(|c| c.name.clone()).collect(),
                        missing_frames: missing,
                        labelled_samples: (0..rec.len())
                            .filter(|&k| rec.label(k).is_some())
                            .count(),
                        units: unit,
                        units_from: from,
                        median_box: median,
                    });
                }
                progress.report(takes as u64, total);
            }
        }
    }
    if rows.is_empty() {
        return Err(Error::input(
            &derived,
            "no takes found (expected <subject>/<task>/take_K/3d_objects/frame_N.json)",
        ));
    }
    let mut seen: Vec<Units> = Vec::new();
    for r in &rows {
        if !seen.contains(&r.units) {
            seen.push(r.units);
        }
    }
    if seen.len() > 1 {
        warn(format!(
            "warning: {}: takes were read in different units (decided per take from box sizes)",
            src.display()
        ));
    }
    Ok(ImportSummary {
        recordings: rows,
        units: seen,
    })
}

/// Refuse a hand that is never tracked or never moves: writing its held (or zero) position
/// would give a recording that looks valid and holds nothing.
fn check_hand(
    frames: &Frames,
    hand: Hand,
    stats: &super::kit::TrackStats,
    xyz: &[[f64; 3]],
    unit: Units,
    dir: &Path,
) -> Result<()> {
    if stats.hand_missing >= frames.len() {
        let mut names: Vec<&str> = frames
            .iter()
            .flatten()
            .flatten()
            .map(|o| o.instance_name.as_str())
            .collect();
        names.sort_unstable();
        names.dedup();
        names.truncate(12);
        return Err(Error::input(
            dir,
            format!(
                "no {} hand track in any frame (instances seen: {})",
                hand.name(),
                names.join(", ")
            ),
        ));
    }
    let range = (0..3)
        .map(|a| {
            let (lo, hi) = xyz.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
                (lo.min(p[a]), hi.max(p[a]))
            });
            (hi - lo) * 1000.0
        })
        .fold(0.0, f64::max);
    if range < MIN_MOVEMENT_MM {
        return Err(Error::input(
            dir,
            format!(
                "the {} hand never moves (range {range:.3} mm read as {}): not a tracked hand",
                hand.name(),
                unit.name()
            ),
        ));
    }
    Ok(())
}

/// `--position object|other-hand` on a take where no frame holds the hand and its reference.
fn no_reference(hand: Hand, position: Position, dir: &Path) -> Error {
    let what = match position {
        Position::OtherHand => format!("the {} hand", hand.other().name()),
        _ => "an object that is not a hand".to_string(),
    };
    Error::input(
        dir,
        format!(
            "--position {}: no frame holds both the {} hand and {what}",
            position.name(),
            hand.name()
        ),
    )
}

/// Relation events of one hand: its partner set per frame, debounced.
fn hand_relation_events(
    frames: &Frames,
    rel: &[Option<Vec<(String, String)>>],
    hand: Hand,
) -> Vec<bool> {
    let states: Vec<Option<Vec<String>>> = frames
        .iter()
        .zip(rel)
        .map(|(f, r)| {
            let me = f.as_ref()?.iter().find(|o| hand.is(o))?;
            Some(relations::partners(r.as_ref()?, &me.instance_name))
        })
        .collect();
    relations::events(&states, relations::MIN_FRAMES)
}

/// Smallest accepted `--fps` (frames per second): a zero or negative rate would make
/// `t = frame / fps` infinite or decreasing.
pub const MIN_FPS: f64 = 1e-3;
/// Largest accepted `--fps` (frames per second).
pub const MAX_FPS: f64 = 1e6;

/// [`import`] into memory (tests, small sources): the files it would write, with the summary.
pub fn import_files(
    src: &Path,
    opts: &ImportOptions,
    warn: &mut dyn FnMut(String),
) -> Result<(DatasetFiles, ImportSummary)> {
    let mut files = Vec::new();
    let summary = import(
        src,
        opts,
        &Progress::default(),
        &mut |rel, bytes| {
            files.push((rel.to_string(), bytes.to_vec()));
            Ok(())
        },
        warn,
    )?;
    Ok((files, summary))
}

/// `<subject>/<task>/take_*` folders under `derived` (for progress; at most MAX_TAKES + 1).
fn count_takes(derived: &Path) -> Result<usize> {
    let mut n = 0;
    for subject in sorted_dirs(derived)? {
        for task in sorted_dirs(&subject)? {
            n += sorted_dirs(&task)?
                .iter()
                .filter(|t| name_of(t).starts_with("take_"))
                .count();
            if n > MAX_TAKES {
                return Ok(n);
            }
        }
    }
    Ok(n)
}

/// [`import`] streamed into the dataset directory `out`, which appears only when every take
/// imported (atomic: a failure leaves nothing).
pub fn import_to_dir(
    src: &Path,
    out: &Path,
    opts: &ImportOptions,
    force: bool,
    progress: &Progress,
    warn: &mut dyn FnMut(String),
) -> Result<ImportSummary> {
    let mut dir = DirWriter::new(out, force)?;
    let summary = import(
        src,
        opts,
        progress,
        &mut |rel, bytes| dir.add(rel, bytes),
        warn,
    )?;
    dir.commit()?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(task: &str, recording: &str, samples: usize, events: usize) -> Imported {
        Imported {
            task: task.into(),
            recording: recording.into(),
            samples,
            events,
            touch_events: events,
            track_events: 0,
            relation_events: 0,
            channels: Vec::new(),
            missing_frames: 0,
            labelled_samples: 0,
            units: Units::M,
            units_from: "data",
            median_box: 0.1,
        }
    }

    #[test]
    fn event_rates_are_per_person_and_hand() {
        let s = ImportSummary {
            recordings: vec![
                row("kit_t_right", "subject_3_take_0", 600, 6),
                row("kit_t_left", "subject_2_take_0", 600, 24),
                row("kit_t_left", "subject_2_take_1", 600, 12),
                row("kit_t_left", "subject_3_take_0", 300, 1),
                row("kit_t_left", "take_9", 60, 1),
            ],
            units: vec![Units::M],
        };
        let r = s.event_rates(60.0);
        let got: Vec<(&str, &str, usize, f64)> = r
            .iter()
            .map(|e| (e.task.as_str(), e.subject.as_str(), e.takes, e.per_second))
            .collect();
        assert_eq!(
            got,
            [
                ("kit_t_left", "-", 1, 1.0),
                ("kit_t_left", "subject_2", 2, 36.0 * 60.0 / 1200.0),
                ("kit_t_left", "subject_3", 1, 0.2),
                ("kit_t_right", "subject_3", 1, 0.6),
            ]
        );
    }
}
