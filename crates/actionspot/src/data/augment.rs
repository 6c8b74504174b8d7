//! Training augmentation (issue 11): seeded copies of the training recordings with a time
//! warp, a spatial scale, a rotation about the vertical axis and event jitter and drops, so a
//! model trained on a few people's demonstrations has seen some of the variation of the next
//! person. Only training sees the copies; calibration still holds out real recordings.
//!
//! Each copy draws one transform for the whole recording from a stream of the seed named by
//! the recording and the copy number: the same seed gives the same bytes, whatever the order
//! in which recordings or folds are trained.

use crate::data::dataset::{NamedRecording, Task};
use crate::data::recording::Recording;
use crate::data::synth_subjects::{retime, EventNoise};
use crate::error::{Error, Result};
use crate::params::ParamGuard;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Most copies per training recording (each copy costs one more recording of training).
pub const MAX_COPIES: usize = 20;

/// What augmentation does; strengths are the largest change drawn (uniformly, both ways).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Augment {
    /// Augmented copies per training recording (0: no augmentation).
    pub copies: usize,
    /// Seed of the copies' transforms; each copy draws from the stream named by its recording and
    /// copy number, so the same seed gives the same copies in any order.
    pub seed: u64,
    /// Tempo factor in `[1 - tempo, 1 + tempo]` (the recording resampled).
    pub tempo: f64,
    /// Spatial scale in `[1 - scale, 1 + scale]` about the recording's median position.
    pub scale: f64,
    /// Rotation about the vertical (z) axis through the median position, in degrees.
    pub rotation_deg: f64,
    /// Event jitter: sd of each event's shift, in samples.
    pub event_jitter: f64,
    /// Probability that an event of a copy is dropped (the detector missing a contact).
    pub event_drop: f64,
}

impl Default for Augment {
    fn default() -> Self {
        Augment {
            copies: 0,
            seed: crate::rng::DEFAULT_SEED,
            tempo: 0.15,
            scale: 0.1,
            rotation_deg: 15.0,
            event_jitter: 1.0,
            event_drop: 0.1,
        }
    }
}

impl ParamGuard for Augment {
    fn check_ref(&self) -> Result<()> {
        if self.copies > MAX_COPIES {
            return Err(Error::invalid(
                "copies",
                format!("must be in 0..={MAX_COPIES}, found {}", self.copies),
            ));
        }
        let within = |field: &'static str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v < hi {
                Ok(())
            } else {
                Err(Error::invalid(
                    field,
                    format!("must be in [{lo}, {hi}), found {v}"),
                ))
            }
        };
        within("augment_tempo", self.tempo, 0.0, 0.5)?;
        within("augment_scale", self.scale, 0.0, 0.5)?;
        within("augment_rotation_deg", self.rotation_deg, 0.0, 180.0)?;
        within("augment_event_jitter", self.event_jitter, 0.0, 10.0)?;
        within("augment_event_drop", self.event_drop, 0.0, 1.0)
    }
}

/// Calibration on a synthetic new person (docs/generalise.md "Calibrating for a new
/// person"): the held-out recordings that calibration scores are each moved to another
/// person's style before scoring, so the weights, thresholds, verifier and grammar are
/// chosen on recordings unlike the training person's. The strengths are the spread of the
/// synthetic people (`synth_subjects`: tempo 0.75-1.3, reach scale, event drops), fixed
/// before any cross-person measurement.
pub const CALIBRATION_SHIFT: Augment = Augment {
    copies: 1,
    seed: crate::rng::DEFAULT_SEED ^ 0x9e75,
    tempo: 0.3,
    scale: 0.15,
    rotation_deg: 15.0,
    event_jitter: 1.0,
    event_drop: 0.5,
};

impl Augment {
    /// The recordings `train` of `task` each moved to a synthetic person (one draw per
    /// recording, a stream no training copy uses), indexed like `task.recordings` (None for
    /// the others).
    pub fn shifted(&self, task: &Task, train: &[usize]) -> Result<Vec<Option<Recording>>> {
        let mut out = vec![None; task.recordings.len()];
        for &i in train {
            let r = &task.recordings[i];
            out[i] = Some(self.copy_of(&r.name, &r.rec, MAX_COPIES)?);
        }
        Ok(out)
    }

    /// Copy `copy` of the recording named `name`.
    pub fn copy_of(&self, name: &str, rec: &Recording, copy: usize) -> Result<Recording> {
        if rec.len() < 2 {
            return Ok(rec.clone());
        }
        let stream = crate::rng::fnv1a(name) ^ ((copy as u64 + 1) << 48);
        let mut rng = Rng::derive(self.seed, stream);
        let tempo = 1.0 + rng.range(-self.tempo, self.tempo);
        let scale = 1.0 + rng.range(-self.scale, self.scale);
        let (sin, cos) = rng
            .range(-self.rotation_deg, self.rotation_deg)
            .to_radians()
            .sin_cos();
        let noise = EventNoise {
            drop: self.event_drop,
            jitter: self.event_jitter,
            extra: 0.0,
        };
        let (xyz, event, labels) = retime(rec, tempo, noise, &mut rng);
        let c = median_position(&rec.xyz);
        let xyz: Vec<[f64; 3]> = xyz
            .iter()
            .map(|p| {
                let (x, y, z) = (p[0] - c[0], p[1] - c[1], p[2] - c[2]);
                [
                    c[0] + scale * (cos * x - sin * y),
                    c[1] + scale * (sin * x + cos * y),
                    c[2] + scale * z,
                ]
            })
            .collect();
        // Same sampling rate as the source: its mean step.
        let n = rec.len();
        let dt = (rec.t[n - 1] - rec.t[0]) / (n - 1) as f64;
        let t = (0..xyz.len()).map(|k| rec.t[0] + k as f64 * dt).collect();
        let refs: Vec<Option<&str>> = labels.iter().map(|l| l.as_deref()).collect();
        Recording::new(t, event, xyz, &refs).map_err(|e| e.context(format!("augmenting {name}")))
    }

    /// The training recordings `train` of `task` followed by `copies` copies of each, as a
    /// task of their own (every index of it is a training recording). Copies are named
    /// `<recording>~aug<k>`.
    pub fn task(&self, task: &Task, train: &[usize]) -> Result<Task> {
        let mut recordings: Vec<NamedRecording> =
            train.iter().map(|&i| task.recordings[i].clone()).collect();
        for &i in train {
            let r = &task.recordings[i];
            for k in 0..self.copies {
                let name = format!("{}~aug{k}", r.name);
                recordings.push(NamedRecording {
                    path: r.path.with_file_name(&name),
                    rec: self.copy_of(&r.name, &r.rec, k)?,
                    name,
                });
            }
        }
        Ok(Task {
            name: task.name.clone(),
            recordings,
        })
    }
}

/// Per-axis median position.
fn median_position(xyz: &[[f64; 3]]) -> [f64; 3] {
    [0, 1, 2].map(|k| {
        let mut v: Vec<f64> = xyz.iter().map(|p| p[k]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task() -> Task {
        let recs: Vec<(String, Recording)> = crate::data::synth::generate(3)
            .into_iter()
            .filter(|r| r.task == "peg_in_hole")
            .take(3)
            .map(|r| (r.name, r.rec))
            .collect();
        Task::from_recordings("peg_in_hole", recs).unwrap()
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_bytes() {
        let t = task();
        let aug = Augment {
            copies: 2,
            ..Default::default()
        };
        let a = aug.task(&t, &[0, 2]).unwrap();
        let b = aug.task(&t, &[0, 2]).unwrap();
        assert_eq!(a.recordings.len(), 2 + 4);
        for (x, y) in a.recordings.iter().zip(&b.recordings) {
            assert_eq!(x.name, y.name);
            assert_eq!(x.rec.to_csv(), y.rec.to_csv());
        }
        // A copy depends on its recording and number, not on what else is augmented.
        let only = aug.task(&t, &[2]).unwrap();
        assert_eq!(only.recordings[1].rec, a.recordings[4].rec);
        assert_eq!(a.recordings[0].rec, t.recordings[0].rec, "originals kept");
        assert_ne!(a.recordings[2].rec, a.recordings[3].rec);
        let other = Augment { seed: 9, ..aug }.task(&t, &[0, 2]).unwrap();
        assert_ne!(other.recordings[2].rec, a.recordings[2].rec);
    }

    #[test]
    fn copies_keep_the_actions_and_change_within_the_stated_bounds() {
        let t = task();
        let aug = Augment {
            copies: 5,
            event_drop: 0.0,
            ..Default::default()
        };
        let src = &t.recordings[1].rec;
        let c = median_position(&src.xyz);
        let spread = |xyz: &[[f64; 3]]| {
            xyz.iter()
                .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt())
                .fold(0.0, f64::max)
        };
        for k in 0..aug.copies {
            let r = aug.copy_of("x", src, k).unwrap();
            let ratio = r.len() as f64 / src.len() as f64;
            assert!(
                (1.0 / 1.16..=1.0 / 0.84).contains(&ratio),
                "length ratio {ratio}"
            );
            assert_eq!(r.label_names(), src.label_names());
            for a in src.label_names() {
                assert_eq!(r.runs_of(a).len(), src.runs_of(a).len());
            }
            let s = spread(&r.xyz) / spread(&src.xyz);
            assert!((0.85..=1.15).contains(&s), "scale {s}");
            // Vertical extent scales, never rotates into the horizontal plane.
            let h = |x: &[[f64; 3]]| x.iter().map(|p| (p[2] - c[2]).abs()).fold(0.0, f64::max);
            let hs = h(&r.xyz) / h(&src.xyz);
            assert!((0.85..=1.15).contains(&hs), "height scale {hs}");
            let ev = |x: &Recording| x.event.iter().filter(|&&e| e).count();
            assert!(ev(&r) <= ev(src) && ev(&r) + ev(src) / 2 >= ev(src));
        }
    }

    #[test]
    fn invalid_strengths_are_refused_naming_the_field() {
        let bad = Augment {
            event_drop: 1.0,
            ..Default::default()
        };
        assert_eq!(
            bad.check().unwrap_err().to_string(),
            "`augment_event_drop` must be in [0, 1), found 1"
        );
        let many = Augment {
            copies: 21,
            ..Default::default()
        };
        assert!(many.check_ref().unwrap_err().to_string().contains("copies"));
        assert!(Augment::default().check().is_ok());
    }

    #[test]
    fn calibration_shift_moves_only_the_training_recordings_and_is_seeded() {
        let t = task();
        let a = CALIBRATION_SHIFT.shifted(&t, &[0, 2]).unwrap();
        assert_eq!(a.len(), t.recordings.len());
        assert!(a[1].is_none(), "a recording outside train is not moved");
        let b = CALIBRATION_SHIFT.shifted(&t, &[2]).unwrap();
        assert_eq!(
            a[2], b[2],
            "a recording's shift does not depend on the others"
        );
        let moved = a[0].as_ref().unwrap();
        assert_ne!(moved.xyz, t.recordings[0].rec.xyz);
        assert_eq!(moved.label_names(), t.recordings[0].rec.label_names());
        // Not the stream of any training copy.
        let aug = Augment {
            copies: MAX_COPIES,
            ..CALIBRATION_SHIFT
        };
        for k in 0..MAX_COPIES {
            assert_ne!(
                &aug.copy_of(&t.recordings[0].name, &t.recordings[0].rec, k)
                    .unwrap(),
                moved
            );
        }
        assert!(CALIBRATION_SHIFT.check().is_ok());
    }
}
