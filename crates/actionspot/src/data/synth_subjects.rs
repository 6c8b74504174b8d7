//! Synthetic subjects (`synth --subjects N`): the five tasks of [`crate::data::synth`] performed
//! by N simulated people, each with a style of their own, so that generalisation to a new
//! person can be measured (`evaluate --leave-subject-out`).
//!
//! A recording is first generated exactly as in the shipped data (its own stream of the
//! seed), then the person's style is applied to it:
//! - **where they stand and how tall they are**: the whole scene is rotated about the vertical
//!   axis by up to +-`ROTATION_DEG` around the table centre and shifted by up to +-`SHIFT_M`;
//!   heights above the table are scaled by the reach factor (reach height and arc);
//! - **hand used**: left-handed people mirror the scene laterally (x -> -x about the centre);
//! - **tempo and its variance**: the recording is resampled by a per-recording tempo factor
//!   drawn around the person's mean tempo with the person's spread;
//! - **hesitations**: with the person's probability per action, a pause of 5-20 samples is
//!   inserted inside the action (the hand holds still, with sensor noise);
//! - **how noisy their events are**: each event is dropped with the person's drop probability
//!   and jittered by their jitter; spurious events are added at their rate.
//!
//! Styles are drawn from a stream of the seed per subject, recordings from a stream per
//! (subject, task, recording): everything is reproducible from the seed, and the shipped data
//! (`synth::files`) is untouched.

use crate::data::recording::Recording;
use crate::data::synth::{task_list, task_recording, SAMPLE_RATE_HZ, TABLE_CENTRE, TABLE_Z};
use crate::error::{Error, Result};
use crate::rng::Rng;
use serde::Serialize;

/// Largest rotation of a person's scene about the vertical axis (degrees).
pub const ROTATION_DEG: f64 = 30.0;
/// Largest shift of a person's scene in x and y (metres).
pub const SHIFT_M: f64 = 0.15;
/// Stream ids: far above the shipped data's (task * 1000 + recording).
const STYLE_STREAM: u64 = 1 << 40;
const RECORDING_STREAM: u64 = 1 << 41;

/// One simulated person's style (drawn by [`Style::draw`]).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Style {
    /// Mean tempo factor (> 1: faster, fewer samples).
    pub tempo: f64,
    /// Per-recording spread of the tempo (sd of the factor).
    pub tempo_sd: f64,
    /// Scale of heights above the table (reach height and arc).
    pub reach: f64,
    /// Rotation of the whole scene about the vertical axis through the table centre (radians).
    pub rotation: f64,
    /// Shift of the whole scene in x and y (metres, up to [`SHIFT_M`]).
    pub shift: [f64; 2],
    /// Mirrors the scene in x about the table centre (a left hand doing the right's work).
    pub left_handed: bool,
    /// Probability of a pause inside each action (5 to 20 samples held, with sensor noise).
    pub hesitation_p: f64,
    /// Probability that each event is dropped.
    pub event_drop: f64,
    /// Jitter of each event, sd in samples.
    pub event_jitter: f64,
    /// Spurious events per sample.
    pub event_extra: f64,
}

impl Style {
    /// The style of subject `s` for `seed`.
    pub fn draw(seed: u64, s: usize) -> Style {
        let mut rng = Rng::derive(seed, STYLE_STREAM + s as u64);
        Style {
            tempo: rng.range(0.75, 1.3),
            tempo_sd: rng.range(0.02, 0.12),
            reach: rng.range(0.8, 1.3),
            rotation: rng.range(-ROTATION_DEG, ROTATION_DEG).to_radians(),
            shift: [rng.range(-SHIFT_M, SHIFT_M), rng.range(-SHIFT_M, SHIFT_M)],
            left_handed: rng.bernoulli(0.3),
            hesitation_p: rng.range(0.0, 0.6),
            event_drop: rng.range(0.0, 0.25),
            event_jitter: rng.range(0.0, 2.0),
            event_extra: rng.range(0.0, 0.01),
        }
    }
}

/// Sensor noise of the held samples of a hesitation (m).
const PAUSE_NOISE_SD: f64 = 0.002;
const PAUSE_LEN: (i64, i64) = (5, 20);

/// Spatial part of a style: mirror, rotate, shift, scale heights.
fn place(p: [f64; 3], s: &Style) -> [f64; 3] {
    let (cx, cy) = (TABLE_CENTRE[0], TABLE_CENTRE[1]);
    let mut x = p[0] - cx;
    let y = p[1] - cy;
    if s.left_handed {
        x = -x;
    }
    let (sin, cos) = s.rotation.sin_cos();
    [
        cx + s.shift[0] + cos * x - sin * y,
        cy + s.shift[1] + sin * x + cos * y,
        TABLE_Z + s.reach * (p[2] - TABLE_Z),
    ]
}

fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// Event noise of a person or an augmentation: each event dropped with probability `drop`,
/// moved by a Gaussian jitter of sd `jitter` samples; spurious events at `extra` per sample.
#[derive(Clone, Copy, Debug)]
pub struct EventNoise {
    /// Probability that each event is dropped.
    pub drop: f64,
    /// Sd of each event's shift, in samples.
    pub jitter: f64,
    /// Spurious events per sample.
    pub extra: f64,
}

/// Resample `rec` by `tempo` (> 1: faster, fewer samples; linear interpolation of positions,
/// labels from the nearest source sample) and carry its events along with `noise`. Returns
/// positions, events and labels of the new samples (at least 2). Shared by the synthetic
/// subjects and training augmentation (`data::augment`).
pub fn retime(
    rec: &Recording,
    tempo: f64,
    noise: EventNoise,
    rng: &mut Rng,
) -> (Vec<[f64; 3]>, Vec<bool>, Vec<Option<String>>) {
    let n = rec.len();
    let m = ((n as f64 / tempo).round() as usize).max(2);
    // Resample: target sample i reads source position i * (n - 1) / (m - 1).
    let step = (n - 1) as f64 / (m - 1) as f64;
    let mut xyz = Vec::with_capacity(m);
    let mut labels: Vec<Option<String>> = Vec::with_capacity(m);
    for i in 0..m {
        let pos = i as f64 * step;
        let k = (pos.floor() as usize).min(n - 2);
        let f = pos - k as f64;
        let (a, b) = (rec.xyz[k], rec.xyz[k + 1]);
        xyz.push([0, 1, 2].map(|c| a[c] + f * (b[c] - a[c])));
        let near = (pos.round() as usize).min(n - 1);
        labels.push(rec.label(near).map(str::to_string));
    }
    let mut event = vec![false; m];
    for k in (0..n).filter(|&k| rec.event[k]) {
        if rng.bernoulli(noise.drop) {
            continue;
        }
        let at = k as f64 / step + rng.gauss(0.0, noise.jitter);
        event[(at.round().max(0.0) as usize).min(m - 1)] = true;
    }
    for e in event.iter_mut() {
        if rng.bernoulli(noise.extra) {
            *e = true;
        }
    }
    (xyz, event, labels)
}

/// Apply `style` to one recording (tempo, hesitations, events, placement).
pub fn apply(rec: &Recording, style: &Style, rng: &mut Rng) -> Recording {
    let tempo = rng.gauss(style.tempo, style.tempo_sd).clamp(0.5, 2.0);
    let noise = EventNoise {
        drop: style.event_drop,
        jitter: style.event_jitter,
        extra: style.event_extra,
    };
    let (xyz, event, labels) = retime(rec, tempo, noise, rng);
    let m = xyz.len();
    // Hesitations: for each labelled run, maybe hold still somewhere in its middle.
    let mut inserts: Vec<(usize, usize)> = Vec::new();
    let mut k = 0;
    while k < m {
        let Some(l) = labels[k].clone() else {
            k += 1;
            continue;
        };
        let start = k;
        while k < m && labels[k].as_deref() == Some(l.as_str()) {
            k += 1;
        }
        if rng.bernoulli(style.hesitation_p) {
            let at = start + ((k - start) as f64 * rng.range(0.2, 0.8)) as usize;
            inserts.push((at, rng.int_range(PAUSE_LEN.0, PAUSE_LEN.1) as usize));
        }
    }
    let mut out_xyz = Vec::with_capacity(m + inserts.len() * PAUSE_LEN.1 as usize);
    let mut out_ev = Vec::with_capacity(out_xyz.capacity());
    let mut out_lab: Vec<Option<String>> = Vec::with_capacity(out_xyz.capacity());
    let mut next = inserts.iter().peekable();
    for i in 0..m {
        out_xyz.push(xyz[i]);
        out_ev.push(event[i]);
        out_lab.push(labels[i].clone());
        if let Some(&&(at, len)) = next.peek() {
            if at == i {
                next.next();
                for _ in 0..len {
                    let p = xyz[i].map(|c| c + PAUSE_NOISE_SD * rng.normal());
                    out_xyz.push(p);
                    out_ev.push(false);
                    out_lab.push(labels[i].clone());
                }
            }
        }
    }
    let placed: Vec<[f64; 3]> = out_xyz
        .iter()
        .map(|&p| place(p, style).map(round4))
        .collect();
    let t: Vec<f64> = (0..placed.len())
        .map(|k| round4((k as f64 + 0.15 * rng.uniform()) / SAMPLE_RATE_HZ))
        .collect();
    let refs: Vec<Option<&str>> = out_lab.iter().map(|l| l.as_deref()).collect();
    Recording::new(t, out_ev, placed, &refs)
        .expect("styled synthetic recordings meet the data contract")
}

/// Name of subject `s`'s recording `r`: the subject is the name's prefix
/// ([`crate::data::dataset::subject_of`]).
pub fn recording_name(s: usize, r: usize) -> String {
    format!("subject_{s}_rec_{r:03}")
}

/// Most simulated people (`synth --subjects`).
pub const MAX_SUBJECTS: usize = 1000;
/// Most recordings per task and subject (`synth --per-subject`).
pub const MAX_PER_SUBJECT: usize = 10_000;

/// Refuse sizes outside `1..=MAX_SUBJECTS`, `1..=MAX_PER_SUBJECT`, and a total (tasks x
/// subjects x per subject) above what a dataset may hold (`dataset::MAX_RECORDINGS`): `train`
/// and `evaluate` would refuse such a dataset, so it is not written (5e7 recordings of the
/// shipped data's size, 96 in 2.8 MB, would fill about 1.5 TB).
pub fn check_size(subjects: usize, per_subject: usize) -> Result<()> {
    if !(1..=MAX_SUBJECTS).contains(&subjects) {
        return Err(Error::invalid(
            "subjects",
            format!("must be in 1..={MAX_SUBJECTS}, found {subjects}"),
        ));
    }
    if !(1..=MAX_PER_SUBJECT).contains(&per_subject) {
        return Err(Error::invalid(
            "per_subject",
            format!("must be in 1..={MAX_PER_SUBJECT}, found {per_subject}"),
        ));
    }
    let tasks = task_list().len();
    let max = crate::data::dataset::MAX_RECORDINGS;
    if tasks * subjects * per_subject > max {
        return Err(Error::invalid(
            "per_subject",
            format!(
                "must be at most {} with {subjects} subjects ({tasks} tasks x subjects x \
                 per-subject recordings may not exceed the {max} a dataset may hold), found \
                 {per_subject}",
                max / (tasks * subjects)
            ),
        ));
    }
    Ok(())
}

/// The styles of `subjects` people.
pub fn styles(seed: u64, subjects: usize) -> Vec<Style> {
    (0..subjects).map(|s| Style::draw(seed, s)).collect()
}

/// Every recording of `subjects` people, `per_subject` recordings per task each, generated one
/// at a time (so a large dataset is streamed to disk, never held): (relative path
/// `<task>/subject_<s>_rec_<r>.csv`, CSV bytes).
pub fn recordings(
    seed: u64,
    subjects: usize,
    per_subject: usize,
) -> impl Iterator<Item = (String, Vec<u8>)> {
    let styles = styles(seed, subjects);
    task_list()
        .into_iter()
        .enumerate()
        .flat_map(move |(ti, (task, _))| {
            let styles = styles.clone();
            (0..subjects).flat_map(move |s| {
                let style = styles[s].clone();
                (0..per_subject).map(move |r| {
                    let id = ((s as u64 * 16 + ti as u64) << 16) + r as u64;
                    let mut rng = Rng::derive(seed, RECORDING_STREAM + id);
                    let base = task_recording(ti, &mut rng);
                    let rec = apply(&base, &style, &mut rng);
                    (
                        format!("{task}/{}.csv", recording_name(s, r)),
                        rec.to_csv().into_bytes(),
                    )
                })
            })
        })
}

/// [`recordings`] collected, and the styles.
pub fn files(
    seed: u64,
    subjects: usize,
    per_subject: usize,
) -> (Vec<(String, Vec<u8>)>, Vec<Style>) {
    (
        recordings(seed, subjects, per_subject).collect(),
        styles(seed, subjects),
    )
}

/// Default recordings per task and subject: the shipped data's count shared out, at least 6
/// (a within-subject split then trains on 4-5).
pub fn default_per_subject(subjects: usize) -> usize {
    let total = task_list().iter().map(|t| t.1).max().unwrap_or(20);
    total.div_ceil(subjects.max(1)).max(6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn subjects_differ_are_seeded_and_keep_the_action_structure() {
        let (a, styles) = files(7, 3, 2);
        let (b, _) = files(7, 3, 2);
        assert_eq!(a, b, "same seed, same bytes");
        assert_eq!(a.len(), 5 * 3 * 2);
        assert_ne!(styles[0], styles[1]);
        assert_ne!(files(8, 3, 2).0, a);
        for (path, bytes) in &a {
            let rec = Recording::parse(bytes, Path::new(path)).unwrap();
            // Still three contiguous actions, in order, with idle around them.
            let names = rec.label_names().to_vec();
            assert_eq!(names.len(), 3, "{path}");
            for n in &names {
                assert_eq!(rec.runs_of(n).len(), 1, "{path}: {n} split by the style");
            }
            assert!(rec.label(0).is_none() && rec.label(rec.len() - 1).is_none());
            assert!(rec.t.windows(2).all(|w| w[1] > w[0]));
        }
        assert!(a[0].0.contains("/subject_0_rec_000.csv"), "{}", a[0].0);
    }

    /// Sizes are bounded before anything is generated: the 1000 x 10000 (5e7
    /// recordings) is refused, the largest total a dataset may hold is accepted.
    #[test]
    fn sizes_beyond_a_dataset_are_refused() {
        assert!(check_size(1000, 20).is_ok());
        let e = check_size(1000, 10_000).unwrap_err().to_string();
        assert!(e.contains("per_subject") && e.contains("at most 20"), "{e}");
        assert!(check_size(1000, 21).is_err());
        assert!(check_size(0, 1).is_err() && check_size(1, 0).is_err());
        assert!(check_size(MAX_SUBJECTS + 1, 1).is_err());
        assert!(check_size(1, MAX_PER_SUBJECT + 1).is_err());
        // Streamed one at a time: the iterator yields what `files` collects, lazily.
        let first: Vec<_> = recordings(7, 1000, 20).take(2).collect();
        assert_eq!(
            first[0].0,
            format!("{}/subject_0_rec_000.csv", task_list()[0].0)
        );
        assert_eq!(
            first[1].0,
            format!("{}/subject_0_rec_001.csv", task_list()[0].0)
        );
    }

    #[test]
    fn placement_is_a_rigid_motion_plus_a_height_scale() {
        let s = Style {
            tempo: 1.0,
            tempo_sd: 0.0,
            reach: 1.0,
            rotation: 0.3,
            shift: [0.1, -0.05],
            left_handed: true,
            hesitation_p: 0.0,
            event_drop: 0.0,
            event_jitter: 0.0,
            event_extra: 0.0,
        };
        let (p, q) = ([0.1, 0.4, 0.9], [-0.2, 0.7, 0.85]);
        let d = |a: [f64; 3], b: [f64; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        assert!((d(place(p, &s), place(q, &s)) - d(p, q)).abs() < 1e-12);
        let tall = Style { reach: 1.2, ..s };
        assert!((place(p, &tall)[2] - (TABLE_Z + 1.2 * (0.9 - TABLE_Z))).abs() < 1e-12);
    }
}
