//! A seeded synthetic stand-in for the paper's dataset (five tasks, 96 recordings).
//!
//! The real data were Kinect-based semantic-event detection (a change of touching relation
//! between image segments, or a segment appearing/disappearing) and NDI motion-capture hand
//! trajectories. Neither is available here, so this module simulates recordings with the same
//! structure and the same kinds of defects, and writes them through the ordinary CSV contract
//! ([`Recording::to_csv`]); real recordings load through exactly the same path. The numbers
//! below are assumptions chosen to look like the paper's description and figures, not fitted to
//! any method's performance.
//!
//! # What one recording is
//! Unrelated activity (unlabelled) -> `grasp` -> main action -> `withdraw` -> unrelated activity
//! (unlabelled). The three labelled segments are contiguous and in that order. Samples are at
//! 30 Hz: `t_k = (k + j_k) / 30` with `j_k` uniform in `[0, TIME_JITTER)` (frame-timing jitter;
//! every step stays within about +-15% of 1/30 s, so no irregular-step warnings).
//!
//! # Durations and speed variation
//! Each task has nominal action durations (samples at 30 Hz, see `TASKS`). Every demonstration
//! draws one overall speed factor (`DEMO_SPEED`) and one per-action factor (`ACTION_SPEED`), so
//! durations vary by roughly +-30% between demonstrations; they are clamped to
//! `ACTION_LEN_RANGE`. Sub-phases of each motion (e.g. lift / transfer / tilt of a pour) have
//! their fractions jittered by up to `PHASE_FRACTION_JITTER`, so the temporal profile also
//! varies, not only the length. Idle periods before and after are drawn from `IDLE_BEFORE` and
//! `IDLE_AFTER`, giving recordings of about 500-1100 samples.
//!
//! # Trajectories (metres; x lateral, y away from the demonstrator, z up)
//! The object (and the bowl / lid drop-off / hole) is placed uniformly within +-`OBJECT_SPREAD`
//! of [`TABLE_CENTRE`] on a table at `TABLE_Z`, independently per recording, so any
//! position-dependent model must generalise across positions. Reaches are minimum-jerk
//! profiles with an upward arc and slight lateral curvature, from a per-recording rest pose near
//! the demonstrator's body. Main motions: pouring = lift, carry to above the bowl, tilt (a small
//! arc plus wobble), return and put down; box opening = small adjustment, lift lid, carry aside,
//! put down; bottle opening = repeated twist (arc about the cap) and release/regrasp, then lift the
//! cap off; peg-in-hole = lift, carry to above the hole, slow descent with decaying lateral
//! corrections and sometimes a small retry. Withdrawal = short release retreat, then a reach back
//! to rest. Idle periods hold the rest pose with slow drift and contain occasional unrelated
//! movements (reaching toward something else on the table, scratching, shifting the resting
//! hand). On top of everything: an Ornstein-Uhlenbeck postural drift (`DRIFT_SD_IDLE`,
//! `DRIFT_SD_ACTION`, time constant `DRIFT_TAU_S`) and white Gaussian sensor noise of 1.5-2.5 mm
//! per axis (per task). Values are rounded to 0.1 mm and t to 0.1 ms to keep files small.
//!
//! # Semantic events
//! * Real events: per action a few events at consistent phases (hand appears, hand touches
//!   object, object leaves/touches table, liquid appears in bowl, hand releases, hand disappears,
//!   ...). Each is missed with probability 10-20% and its phase is jittered (Gaussian, sd
//!   0.03-0.08 of the action length). Around a detected contact, vision flicker adds a burst of
//!   1-3 extra events within +-`FLICKER_REACH` samples with a per-event probability.
//! * Busy actions: a per-action stream rate of events across the whole action (pouring cereal
//!   and unscrewing are the busiest; pouring milk has splashing), each stream event sometimes
//!   starting a short burst.
//! * Background: isolated spurious events at a per-task rate during the whole recording, idle
//!   periods included, sometimes in short bursts; peg-in-hole has a much higher rate (clutter on
//!   the table: cables, instruments).
//! * Unrelated idle movements produce events of their own (the hand appearing, touching some
//!   other object, disappearing), so idle periods are not trivially empty.
//!
//! # Determinism
//! Only [`Rng`] is used. Each recording has its own stream `Rng::derive(seed, stream_id)` with
//! `stream_id = task_index * STREAM_STRIDE + recording_index`, so recordings do not depend on
//! the order in which they are generated.
//!
//! # Known simplifications
//! One hand position is recorded even where the demonstrator used two hands (box opening; the
//! second hand only shows up in the event stream). Orientation is not simulated (the paper did
//! not use rotation data). Event detection is simulated statistically, not from a geometric scene.

use crate::data::recording::Recording;
use crate::rng::Rng;

mod tasks;
use tasks::{ActionEvents, MainMotion, TaskProfile, TASKS};

/// One generated recording and where it belongs.
#[derive(Clone, Debug)]
pub struct SynthRecording {
    /// Task (the dataset directory) the recording belongs to.
    pub task: String,
    /// Recording name, unique within the task: `rec_000` and on.
    pub name: String,
    /// The generated samples, labelled.
    pub rec: Recording,
}

type V3 = [f64; 3];

/// Samples per second of every generated recording (times are jittered around it).
pub const SAMPLE_RATE_HZ: f64 = 30.0;
/// Frame-timing jitter as a fraction of one step (t_k = (k + U[0, TIME_JITTER)) / rate).
const TIME_JITTER: f64 = 0.15;
/// Stream ids: task index times this plus recording index.
const STREAM_STRIDE: u64 = 1000;

/// Centre of the table top in x and y (metres).
pub const TABLE_CENTRE: [f64; 2] = [0.0, 0.50];
/// Height of the table top (metres): objects rest on it.
pub const TABLE_Z: f64 = 0.80;
/// Objects are placed uniformly within +- this of the table centre in x and y.
const OBJECT_SPREAD: f64 = 0.30;
/// Rest pose of the hand (beside the body, outside the camera's view of the table) and its
/// per-recording spread.
const REST_POSE: V3 = [0.30, 0.05, 0.90];
const REST_SPREAD_SD: f64 = 0.03;
/// Distance range between the object and the second location (bowl, lid drop-off, hole).
const SECOND_SITE_DIST: (f64, f64) = (0.18, 0.40);

/// Speed variation: overall per demonstration and per action (uniform multiplicative factors).
const DEMO_SPEED: (f64, f64) = (0.80, 1.25);
const ACTION_SPEED: (f64, f64) = (0.90, 1.10);
const ACTION_LEN_RANGE: (usize, usize) = (40, 250);
/// Relative jitter of sub-phase fractions within a motion.
const PHASE_FRACTION_JITTER: f64 = 0.25;
/// Idle period lengths (samples) before the first and after the last action.
const IDLE_BEFORE: (i64, i64) = (150, 330);
const IDLE_AFTER: (i64, i64) = (120, 300);

/// Postural drift (Ornstein-Uhlenbeck) added to the whole trajectory.
const DRIFT_SD_IDLE: f64 = 0.008;
const DRIFT_SD_ACTION: f64 = 0.003;
const DRIFT_TAU_S: f64 = 1.0;

/// Unrelated idle activity: gap between movements (samples) and the kinds' probabilities.
const IDLE_GAP: (i64, i64) = (40, 220);
const P_IDLE_REACH: f64 = 0.40;
const P_IDLE_SCRATCH: f64 = 0.30; // the rest is "adjust"
/// Spread (m) of the resting hand's new position after an adjustment, around the rest pose.
const ADJUST_SD: f64 = 0.04;
/// Event probabilities of unrelated idle movements.
const P_IDLE_REACH_APPEAR: f64 = 0.5;
const P_IDLE_REACH_TOUCH: f64 = 0.35;
const P_IDLE_REACH_DISAPPEAR: f64 = 0.4;
const P_IDLE_SCRATCH_EVENT: f64 = 0.15;
const P_IDLE_ADJUST_EVENT: f64 = 0.10;

/// Vision flicker around detected real events.
const FLICKER_REACH: i64 = 5;
const FLICKER_EXTRA: (i64, i64) = (1, 3);
/// Bursts started by stream/background events: extra events within this many samples after.
const BURST_REACH: i64 = 5;
const BURST_EXTRA: (i64, i64) = (1, 3);
/// Probability that a busy-action stream event starts a burst.
const BUSY_BURST_P: f64 = 0.3;

// ---------------------------------------------------------------------------------------------
// Public entry points

/// Every recording of the dataset for `seed`, tasks in dataset order, names "rec_000"...
pub fn generate(seed: u64) -> Vec<SynthRecording> {
    let mut out = Vec::new();
    for (ti, task) in TASKS.iter().enumerate() {
        for ri in 0..task.recordings {
            let stream = ti as u64 * STREAM_STRIDE + ri as u64;
            let mut rng = Rng::derive(seed, stream);
            out.push(SynthRecording {
                task: task.name.to_string(),
                name: format!("rec_{ri:03}"),
                rec: generate_recording(task, &mut rng),
            });
        }
    }
    out
}

/// (relative path `<task>/<name>.csv`, CSV bytes) for every recording; deterministic bytes.
pub fn files(seed: u64) -> Vec<(String, Vec<u8>)> {
    generate(seed)
        .into_iter()
        .map(|r| {
            (
                format!("{}/{}.csv", r.task, r.name),
                r.rec.to_csv().into_bytes(),
            )
        })
        .collect()
}

/// Tasks of the dataset: (name, recordings in the shipped dataset).
pub fn task_list() -> Vec<(&'static str, usize)> {
    TASKS.iter().map(|t| (t.name, t.recordings)).collect()
}

/// One recording of task `ti` (dataset order) drawn from `rng` (`synth_subjects` builds on it).
pub(crate) fn task_recording(ti: usize, rng: &mut Rng) -> Recording {
    generate_recording(&TASKS[ti], rng)
}

// ---------------------------------------------------------------------------------------------
// Small vector helpers

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn horizontal_dist(a: V3, b: V3) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Unit horizontal vector from `a` towards `b` (x axis if they coincide).
fn horizontal_dir(a: V3, b: V3) -> V3 {
    let d = horizontal_dist(a, b);
    if d < 1e-9 {
        [1.0, 0.0, 0.0]
    } else {
        [(b[0] - a[0]) / d, (b[1] - a[1]) / d, 0.0]
    }
}

/// Minimum-jerk position profile: 0 -> 1 with zero velocity and acceleration at both ends.
fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

fn round4(v: f64) -> f64 {
    // `+ 0.0` turns a rounded -0.0 into 0.0 so the CSV never shows "-0".
    (v * 1e4).round() / 1e4 + 0.0
}

fn uniform_pair(rng: &mut Rng, r: (f64, f64)) -> f64 {
    rng.range(r.0, r.1)
}

/// Split `n` samples into parts with the given (jittered) fractions; every part gets >= 1
/// sample when `n >= fracs.len()`, and the parts sum to `n`.
fn split(rng: &mut Rng, n: usize, fracs: &[f64]) -> Vec<usize> {
    let jittered: Vec<f64> = fracs
        .iter()
        .map(|f| f * (1.0 + rng.range(-PHASE_FRACTION_JITTER, PHASE_FRACTION_JITTER)))
        .collect();
    let total: f64 = jittered.iter().sum();
    let mut parts = Vec::with_capacity(fracs.len());
    let mut acc = 0.0;
    let mut prev = 0usize;
    for (i, f) in jittered.iter().enumerate() {
        acc += f / total;
        let remaining_parts = fracs.len() - i - 1;
        let end = if remaining_parts == 0 {
            n
        } else {
            ((acc * n as f64).round() as usize)
                .max(prev + 1)
                .min(n.saturating_sub(remaining_parts))
        };
        parts.push(end.saturating_sub(prev));
        prev = end.max(prev);
    }
    parts
}

// ---------------------------------------------------------------------------------------------
// Trajectory building

/// The clean (noise-free) hand path, built segment by segment; every segment starts where the
/// previous one ended, so the path is continuous.
struct Path {
    pts: Vec<V3>,
}

impl Path {
    fn new(start: V3) -> Self {
        Path { pts: vec![start] }
    }

    fn last(&self) -> V3 {
        // The path is created with one point and only grows.
        self.pts[self.pts.len() - 1]
    }

    /// `n` samples of `f(s)`, s = 1/n ..= 1, as offsets added to the current end point.
    fn push_offsets(&mut self, n: usize, f: impl Fn(f64) -> V3) {
        let base = self.last();
        for i in 0..n {
            let s = (i + 1) as f64 / n as f64;
            self.pts.push(add(base, f(s)));
        }
    }

    /// Minimum-jerk move to `target` over `n` samples with an upward arc of `arc` metres and a
    /// sideways bow of `bow` metres (real reaches are slightly curved).
    fn move_to(&mut self, target: V3, n: usize, arc: f64, bow: f64) {
        let d = sub(target, self.last());
        let dir = horizontal_dir([0.0; 3], d);
        let side = [-dir[1], dir[0], 0.0];
        self.push_offsets(n, |s| {
            let m = min_jerk(s);
            let bump = (std::f64::consts::PI * m).sin();
            add(
                add(scale(d, m), [0.0, 0.0, arc * bump]),
                scale(side, bow * bump),
            )
        });
    }

    fn hold(&mut self, n: usize) {
        self.push_offsets(n, |_| [0.0; 3]);
    }
}

/// Positions of one recording's scene.
struct Scene {
    rest: V3,
    /// Grasp point on the object.
    object: V3,
    /// Bowl / lid drop-off / hole (on the table surface).
    site: V3,
}

fn table_point(rng: &mut Rng) -> V3 {
    [
        TABLE_CENTRE[0] + rng.range(-OBJECT_SPREAD, OBJECT_SPREAD),
        TABLE_CENTRE[1] + rng.range(-OBJECT_SPREAD, OBJECT_SPREAD),
        TABLE_Z,
    ]
}

fn make_scene(task: &TaskProfile, rng: &mut Rng) -> Scene {
    let rest = [
        rng.gauss(REST_POSE[0], REST_SPREAD_SD),
        rng.gauss(REST_POSE[1], REST_SPREAD_SD),
        rng.gauss(REST_POSE[2], REST_SPREAD_SD),
    ];
    let base = table_point(rng);
    let object = add(base, [0.0, 0.0, task.grasp_height]);
    // Rejection-sample the second site at a plausible distance; bounded tries, then a fixed
    // offset (still deterministic).
    let mut site = add(base, [SECOND_SITE_DIST.0, 0.0, 0.0]);
    for _ in 0..64 {
        let p = table_point(rng);
        let d = horizontal_dist(p, base);
        if (SECOND_SITE_DIST.0..=SECOND_SITE_DIST.1).contains(&d) {
            site = p;
            break;
        }
    }
    Scene { rest, object, site }
}

/// Grasp: reach from wherever the hand is to a pre-grasp point, then close in on the object.
fn grasp_motion(path: &mut Path, scene: &Scene, n: usize, rng: &mut Rng) {
    let parts = split(rng, n, &[0.82, 0.18]);
    let approach = [
        rng.gauss(0.0, 0.01),
        -rng.range(0.01, 0.03),
        rng.range(0.01, 0.03),
    ];
    let arc = rng.range(0.05, 0.12);
    let bow = rng.gauss(0.0, 0.025);
    path.move_to(add(scene.object, approach), parts[0], arc, bow);
    path.move_to(scene.object, parts[1], 0.0, 0.0);
}

/// Withdraw: let go with a short retreat, then reach back to the rest pose.
fn withdraw_motion(path: &mut Path, scene: &Scene, n: usize, rng: &mut Rng) {
    let parts = split(rng, n, &[0.2, 0.8]);
    let retreat = [
        rng.gauss(0.0, 0.01),
        -rng.range(0.01, 0.04),
        rng.range(0.02, 0.05),
    ];
    let target = add(path.last(), retreat);
    path.move_to(target, parts[0], 0.0, 0.0);
    let arc = rng.range(0.02, 0.08);
    let bow = rng.gauss(0.0, 0.025);
    path.move_to(scene.rest, parts[1], arc, bow);
}

/// Pour: lift, carry above the bowl, tilt (small arc with wobble), bring back, put down.
fn pour_motion(path: &mut Path, scene: &Scene, n: usize, rng: &mut Rng) {
    let parts = split(rng, n, &[0.12, 0.22, 0.36, 0.22, 0.08]);
    let lift = [0.0, 0.0, rng.range(0.08, 0.15)];
    let toward_object = horizontal_dir(scene.site, scene.object);
    let pour_point = add(
        add(scene.site, scale(toward_object, rng.range(0.04, 0.09))),
        [0.0, 0.0, rng.range(0.18, 0.28)],
    );
    let tilt_reach = rng.range(0.02, 0.05);
    let tilt_drop = rng.range(0.02, 0.04);
    let wobble = rng.range(0.004, 0.015);
    let cycles = rng.range(1.0, 3.5);
    let lifted = add(scene.object, lift);

    path.move_to(lifted, parts[0], 0.0, 0.0);
    path.move_to(
        pour_point,
        parts[1],
        rng.range(0.0, 0.05),
        rng.gauss(0.0, 0.02),
    );
    let toward_bowl = scale(toward_object, -1.0);
    path.push_offsets(parts[2], |s| {
        // The wrist swings along a small arc while the box tilts, and back.
        let swing = (std::f64::consts::PI * min_jerk(s)).sin();
        let w = wobble * (2.0 * std::f64::consts::PI * cycles * s).sin() * swing;
        add(
            scale(toward_bowl, tilt_reach * swing),
            [0.0, 0.0, -tilt_drop * swing + w],
        )
    });
    path.move_to(lifted, parts[3], rng.range(0.0, 0.04), rng.gauss(0.0, 0.02));
    path.move_to(scene.object, parts[4], 0.0, 0.0);
}

/// Box opening: adjust the grip, lift the lid, carry it aside, put it down on the table.
fn open_box_motion(path: &mut Path, scene: &Scene, n: usize, rng: &mut Rng) {
    let parts = split(rng, n, &[0.12, 0.25, 0.40, 0.23]);
    let adjust = add(
        scene.object,
        [
            rng.gauss(0.0, 0.01),
            rng.gauss(0.0, 0.01),
            rng.range(0.0, 0.01),
        ],
    );
    let lifted = add(scene.object, [0.0, 0.0, rng.range(0.10, 0.20)]);
    let lid_down = add(scene.site, [0.0, 0.0, 0.03]);
    let above_drop = add(lid_down, [0.0, 0.0, rng.range(0.06, 0.12)]);
    path.move_to(adjust, parts[0], 0.0, 0.0);
    path.move_to(lifted, parts[1], 0.0, rng.gauss(0.0, 0.01));
    path.move_to(
        above_drop,
        parts[2],
        rng.range(0.0, 0.05),
        rng.gauss(0.0, 0.02),
    );
    path.move_to(lid_down, parts[3], 0.0, 0.0);
}

/// Bottle opening: repeated twists about the cap with release/regrasp, then lift the cap off.
fn unscrew_motion(path: &mut Path, _scene: &Scene, n: usize, rng: &mut Rng) {
    let parts = split(rng, n, &[0.85, 0.15]);
    let twists = rng.int_range(4, 7) as usize;
    let radius = rng.range(0.02, 0.035);
    let swing = rng.range(0.4, 0.8); // radians each way
    let regrasp_lift = rng.range(0.006, 0.015);
    let pitch = rng.range(0.001, 0.003); // the cap rises per twist
    let phi = rng.range(0.0, 2.0 * std::f64::consts::PI);
    let tw = twists as f64;
    path.push_offsets(parts[0], |s| {
        let u = s * tw;
        let k = u.floor().min(tw - 1.0);
        let frac = u - k;
        // First 60% of a cycle: twist from -swing to +swing; then release, lift a little and
        // rotate back for the next grip.
        let (theta, lift) = if frac < 0.6 {
            (-swing + 2.0 * swing * min_jerk(frac / 0.6), 0.0)
        } else {
            let r = (frac - 0.6) / 0.4;
            (
                swing - 2.0 * swing * min_jerk(r),
                regrasp_lift * (std::f64::consts::PI * r).sin(),
            )
        };
        // Ramp the swing in during the first twist so the path starts where the grasp ended.
        let theta = theta * min_jerk(u.min(1.0));
        let offset_x = radius * ((phi + theta).cos() - phi.cos());
        let offset_y = radius * ((phi + theta).sin() - phi.sin());
        [offset_x, offset_y, lift + pitch * u]
    });
    let cap_off = add(
        path.last(),
        [
            rng.gauss(0.0, 0.03),
            rng.gauss(-0.02, 0.02),
            rng.range(0.04, 0.08),
        ],
    );
    path.move_to(cap_off, parts[1], 0.0, 0.0);
}

/// Peg in hole: lift, carry above the hole, slow descent with decaying corrections.
fn insert_motion(path: &mut Path, scene: &Scene, n: usize, rng: &mut Rng) {
    let parts = split(rng, n, &[0.15, 0.30, 0.55]);
    let lift = rng.range(0.06, 0.12);
    let above_hole = add(scene.site, [0.0, 0.0, lift + 0.04]);
    let inserted = add(scene.site, [0.0, 0.0, rng.range(0.02, 0.035)]);
    path.move_to(add(scene.object, [0.0, 0.0, lift]), parts[0], 0.0, 0.0);
    path.move_to(
        above_hole,
        parts[1],
        rng.range(0.0, 0.04),
        rng.gauss(0.0, 0.02),
    );

    // Lateral corrections: a few decaying sinusoids (amplitudes 2-8 mm).
    let comps: Vec<(f64, f64, f64, f64)> = (0..3)
        .map(|_| {
            (
                rng.range(0.002, 0.008),
                rng.range(1.0, 4.0),
                rng.range(0.0, 2.0 * std::f64::consts::PI),
                rng.range(0.0, 2.0 * std::f64::consts::PI),
            )
        })
        .collect();
    let retry = if rng.bernoulli(0.5) {
        rng.range(0.003, 0.01)
    } else {
        0.0
    };
    let retry_at = rng.range(0.45, 0.7);
    let drop = sub(inserted, above_hole);
    path.push_offsets(parts[2], |s| {
        let envelope = (std::f64::consts::PI * s).sin() * (1.0 - s);
        let (mut dx, mut dy) = (0.0, 0.0);
        for &(a, f, px, py) in &comps {
            let w = 2.0 * std::f64::consts::PI * f * s;
            dx += a * (w + px).sin();
            dy += a * (w + py).sin();
        }
        let bump = retry * (-((s - retry_at) / 0.06).powi(2)).exp();
        [
            drop[0] * min_jerk(s) + dx * envelope,
            drop[1] * min_jerk(s) + dy * envelope,
            drop[2] * min_jerk(s) + bump * (1.0 - s),
        ]
    });
}

fn main_motion(task: &TaskProfile, path: &mut Path, scene: &Scene, n: usize, rng: &mut Rng) {
    match task.motion {
        MainMotion::Pour => pour_motion(path, scene, n, rng),
        MainMotion::OpenBox => open_box_motion(path, scene, n, rng),
        MainMotion::Unscrew => unscrew_motion(path, scene, n, rng),
        MainMotion::Insert => insert_motion(path, scene, n, rng),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum IdleKind {
    /// Reach toward something else on the table and come back.
    Reach,
    /// Small fast oscillation near the rest pose.
    Scratch,
    /// Shift the resting hand a few centimetres and stay.
    Adjust,
}

/// An unrelated movement: where it starts in the recording, its length and kind.
#[derive(Clone, Copy, Debug)]
struct IdleMove {
    start: usize,
    len: usize,
    kind: IdleKind,
}

/// Fill `n` samples of idle time: hold with gaps, with unrelated movements in between. Every
/// movement is only started if it fits, so the period is exactly `n` samples long.
fn idle_motion(path: &mut Path, anchor: V3, n: usize, rng: &mut Rng, moves: &mut Vec<IdleMove>) {
    let end = path.pts.len() + n;
    while path.pts.len() < end {
        let left = end - path.pts.len();
        let gap = (rng.int_range(IDLE_GAP.0, IDLE_GAP.1) as usize).min(left);
        path.hold(gap);
        let left = end - path.pts.len();
        let u = rng.uniform();
        let kind = if u < P_IDLE_REACH {
            IdleKind::Reach
        } else if u < P_IDLE_REACH + P_IDLE_SCRATCH {
            IdleKind::Scratch
        } else {
            IdleKind::Adjust
        };
        let len = match kind {
            IdleKind::Reach => rng.int_range(60, 120),
            IdleKind::Scratch => rng.int_range(20, 45),
            IdleKind::Adjust => rng.int_range(15, 30),
        } as usize;
        if len > left {
            path.hold(left);
            break;
        }
        moves.push(IdleMove {
            start: path.pts.len(),
            len,
            kind,
        });
        idle_move(path, anchor, kind, len, rng);
    }
}

/// One unrelated movement; `anchor` is the recording's rest pose (adjustments stay near it).
fn idle_move(path: &mut Path, anchor: V3, kind: IdleKind, len: usize, rng: &mut Rng) {
    let here = path.last();
    match kind {
        IdleKind::Reach => {
            // Something near the demonstrator's side of the table (a cup, the phone, ...).
            let target = [
                here[0] + rng.range(-0.35, 0.10),
                here[1] + rng.range(0.10, 0.35),
                TABLE_Z + rng.range(0.05, 0.20),
            ];
            let parts = split(rng, len, &[0.4, 0.2, 0.4]);
            path.move_to(target, parts[0], rng.range(0.0, 0.06), rng.gauss(0.0, 0.02));
            path.hold(parts[1]);
            path.move_to(here, parts[2], rng.range(0.0, 0.04), rng.gauss(0.0, 0.02));
        }
        IdleKind::Scratch => {
            let amp = rng.range(0.008, 0.02);
            let hz = rng.range(3.0, 5.0);
            let dir = horizontal_dir([0.0; 3], [rng.normal(), rng.normal(), 0.0]);
            let dz = rng.range(-0.5, 0.5);
            let secs = len as f64 / SAMPLE_RATE_HZ;
            path.push_offsets(len, |s| {
                let w = (std::f64::consts::PI * s).sin().powi(2);
                let a = amp * w * (2.0 * std::f64::consts::PI * hz * secs * s).sin();
                [dir[0] * a, dir[1] * a, dz * a]
            });
        }
        IdleKind::Adjust => {
            let target = add(
                anchor,
                [
                    rng.gauss(0.0, ADJUST_SD),
                    rng.gauss(0.0, ADJUST_SD),
                    rng.gauss(0.0, 0.5 * ADJUST_SD),
                ],
            );
            path.move_to(target, len, 0.0, 0.0);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Events

fn set_event(ev: &mut [bool], k: i64) {
    if k >= 0 && (k as usize) < ev.len() {
        ev[k as usize] = true;
    }
}

/// A burst of `extra` events around/after `k`: offsets in `lo..=hi`, zero excluded.
fn burst(ev: &mut [bool], k: i64, lo: i64, hi: i64, extra: (i64, i64), rng: &mut Rng) {
    let count = rng.int_range(extra.0, extra.1);
    for _ in 0..count {
        let mut off = rng.int_range(lo, hi);
        if off == 0 {
            off = hi;
        }
        set_event(ev, k + off);
    }
}

/// Real events and the activity stream of one action occupying `start..start + len`.
fn action_events(ev: &mut [bool], start: usize, len: usize, spec: &ActionEvents, rng: &mut Rng) {
    for real in spec.real {
        if !rng.bernoulli(real.p_detect) {
            continue;
        }
        let phase = rng.gauss(real.phase, real.phase_sd).clamp(0.0, 1.0);
        let k = start as i64 + ((len - 1) as f64 * phase).round() as i64;
        set_event(ev, k);
        if rng.bernoulli(real.p_flicker) {
            burst(ev, k, -FLICKER_REACH, FLICKER_REACH, FLICKER_EXTRA, rng);
        }
    }
    for k in start..start + len {
        if rng.bernoulli(spec.busy_rate) {
            set_event(ev, k as i64);
            if rng.bernoulli(BUSY_BURST_P) {
                burst(ev, k as i64, 1, BURST_REACH, BURST_EXTRA, rng);
            }
        }
    }
}

/// Events caused by unrelated idle movements.
fn idle_events(ev: &mut [bool], m: &IdleMove, rng: &mut Rng) {
    let at = |phase: f64, rng: &mut Rng| {
        let p = rng.gauss(phase, 0.05).clamp(0.0, 1.0);
        m.start as i64 + (m.len as f64 * p).round() as i64
    };
    match m.kind {
        IdleKind::Reach => {
            for (p, phase) in [
                (P_IDLE_REACH_APPEAR, 0.3),
                (P_IDLE_REACH_TOUCH, 0.5),
                (P_IDLE_REACH_DISAPPEAR, 0.85),
            ] {
                if rng.bernoulli(p) {
                    let k = at(phase, rng);
                    set_event(ev, k);
                }
            }
        }
        IdleKind::Scratch => {
            if rng.bernoulli(P_IDLE_SCRATCH_EVENT) {
                let k = at(0.5, rng);
                set_event(ev, k);
            }
        }
        IdleKind::Adjust => {
            if rng.bernoulli(P_IDLE_ADJUST_EVENT) {
                let k = at(0.5, rng);
                set_event(ev, k);
            }
        }
    }
}

/// Isolated spurious detections (segmentation noise, clutter) over the whole recording.
fn background_events(ev: &mut [bool], task: &TaskProfile, rng: &mut Rng) {
    for k in 0..ev.len() as i64 {
        if rng.bernoulli(task.spurious_rate) {
            set_event(ev, k);
            if rng.bernoulli(task.spurious_burst_p) {
                burst(ev, k, 1, BURST_REACH, BURST_EXTRA, rng);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Noise and assembly

/// OU postural drift (sd varies between idle and action samples) plus white sensor noise.
fn add_noise(pts: &mut [V3], in_action: &[bool], sensor_sd: f64, rng: &mut Rng) {
    let a = (-1.0 / (SAMPLE_RATE_HZ * DRIFT_TAU_S)).exp();
    let innov = (1.0 - a * a).sqrt();
    let mut drift = [0.0; 3];
    for (p, &act) in pts.iter_mut().zip(in_action) {
        let sd = if act { DRIFT_SD_ACTION } else { DRIFT_SD_IDLE };
        for (d, c) in drift.iter_mut().zip(p.iter_mut()) {
            *d = a * *d + innov * sd * rng.normal();
            *c += *d + sensor_sd * rng.normal();
        }
    }
}

fn timestamps(n: usize, rng: &mut Rng) -> Vec<f64> {
    (0..n)
        .map(|k| round4((k as f64 + TIME_JITTER * rng.uniform()) / SAMPLE_RATE_HZ))
        .collect()
}

fn action_len(nominal: f64, demo_speed: f64, rng: &mut Rng) -> usize {
    let n = nominal * demo_speed * uniform_pair(rng, ACTION_SPEED);
    (n.round() as usize).clamp(ACTION_LEN_RANGE.0, ACTION_LEN_RANGE.1)
}

fn generate_recording(task: &TaskProfile, rng: &mut Rng) -> Recording {
    let scene = make_scene(task, rng);
    let demo_speed = uniform_pair(rng, DEMO_SPEED);
    let lens: Vec<usize> = task
        .durations
        .iter()
        .map(|&d| action_len(d, demo_speed, rng))
        .collect();
    let idle_before = rng.int_range(IDLE_BEFORE.0, IDLE_BEFORE.1) as usize;
    let idle_after = rng.int_range(IDLE_AFTER.0, IDLE_AFTER.1) as usize;

    // Path: the first point is sample 0 of the idle period.
    let mut path = Path::new(scene.rest);
    let mut moves = Vec::new();
    idle_motion(&mut path, scene.rest, idle_before - 1, rng, &mut moves);
    let mut spans = [(0usize, 0usize); 3];
    spans[0] = (path.pts.len(), lens[0]);
    grasp_motion(&mut path, &scene, lens[0], rng);
    spans[1] = (path.pts.len(), lens[1]);
    main_motion(task, &mut path, &scene, lens[1], rng);
    spans[2] = (path.pts.len(), lens[2]);
    withdraw_motion(&mut path, &scene, lens[2], rng);
    idle_motion(&mut path, scene.rest, idle_after, rng, &mut moves);
    let n = path.pts.len();

    let names = task.action_names();
    let mut labels: Vec<Option<&str>> = vec![None; n];
    let mut in_action = vec![false; n];
    for (&(start, len), name) in spans.iter().zip(names) {
        labels[start..start + len].fill(Some(name));
        in_action[start..start + len].fill(true);
    }

    let mut event = vec![false; n];
    for (&(start, len), spec) in spans.iter().zip(task.events.iter()) {
        action_events(&mut event, start, len, spec, rng);
    }
    for m in &moves {
        idle_events(&mut event, m, rng);
    }
    background_events(&mut event, task, rng);

    let mut pts = path.pts;
    add_noise(&mut pts, &in_action, task.sensor_sd, rng);
    let xyz: Vec<V3> = pts
        .iter()
        .map(|p| [round4(p[0]), round4(p[1]), round4(p[2])])
        .collect();
    let t = timestamps(n, rng);
    Recording::new(t, event, xyz, &labels).expect("synthetic recordings meet the data contract")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path as FsPath;

    const SEED: u64 = 2014;

    #[test]
    fn same_seed_same_bytes_different_seed_differs() {
        let a = files(SEED);
        let b = files(SEED);
        assert_eq!(a, b);
        let c = files(SEED + 1);
        assert_eq!(a.len(), c.len());
        assert!(a.iter().zip(&c).all(|(x, y)| x.0 == y.0));
        assert!(a.iter().zip(&c).any(|(x, y)| x.1 != y.1));
    }

    #[test]
    fn counts_names_and_paths() {
        let recs = generate(SEED);
        assert_eq!(recs.len(), 96);
        for task in &TASKS {
            let mine: Vec<&SynthRecording> = recs.iter().filter(|r| r.task == task.name).collect();
            assert_eq!(mine.len(), task.recordings, "{}", task.name);
            for (i, r) in mine.iter().enumerate() {
                assert_eq!(r.name, format!("rec_{i:03}"));
            }
        }
        let fs = files(SEED);
        assert_eq!(fs[0].0, "milk_pouring/rec_000.csv");
        assert_eq!(fs[95].0, "peg_in_hole/rec_011.csv");
    }

    #[test]
    fn recordings_round_trip_through_csv() {
        for r in generate(SEED) {
            let bytes = r.rec.to_csv().into_bytes();
            let back = Recording::parse(&bytes, FsPath::new("x.csv")).expect("parses");
            assert_eq!(back, r.rec, "{}/{}", r.task, r.name);
        }
    }

    #[test]
    fn three_contiguous_actions_in_order_with_idle_around() {
        for r in generate(SEED) {
            let task = TASKS.iter().find(|t| t.name == r.task).expect("known task");
            let mut prev_end = None;
            let names = task.action_names();
            for name in names {
                let runs = r.rec.runs_of(name);
                assert_eq!(runs.len(), 1, "{}/{} {}", r.task, r.name, name);
                let run = runs[0];
                assert!(
                    (40..=250).contains(&run.len()),
                    "{} len {}",
                    name,
                    run.len()
                );
                match prev_end {
                    None => assert!(run.start > 0 && r.rec.label(run.start - 1).is_none()),
                    Some(e) => assert_eq!(run.start, e + 1, "{}/{} gap", r.task, r.name),
                }
                prev_end = Some(run.end);
            }
            let last = prev_end.expect("three actions");
            assert!(last + 1 < r.rec.len());
            assert!((last + 1..r.rec.len()).all(|k| r.rec.label(k).is_none()));
            assert_eq!(r.rec.label_names().len(), 3);
            assert!((450..=1250).contains(&r.rec.len()), "len {}", r.rec.len());
        }
    }

    #[test]
    fn time_is_strictly_increasing_and_regular() {
        for r in generate(SEED) {
            let dt = 1.0 / SAMPLE_RATE_HZ;
            for w in r.rec.t.windows(2) {
                let step = w[1] - w[0];
                assert!(step > 0.0);
                assert!((step - dt).abs() <= 0.2 * dt, "step {step}");
            }
            assert_eq!(r.rec.irregular_steps().0, 0);
        }
    }

    #[test]
    fn trajectories_are_plausible() {
        for r in generate(SEED) {
            for w in r.rec.xyz.windows(2) {
                // under ~3 m/s: no jumps between samples
                let d = sub(w[1], w[0]);
                let step = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                assert!(step < 0.1, "{}/{} jump {step}", r.task, r.name);
            }
            for p in &r.rec.xyz {
                assert!(p[2] > TABLE_Z - 0.05 && p[2] < TABLE_Z + 0.6, "z {}", p[2]);
            }
        }
    }

    #[test]
    fn total_size_is_small() {
        let total: usize = files(SEED).iter().map(|(_, b)| b.len()).sum();
        assert!(total <= 5_000_000, "{total} bytes");
    }

    /// Events per sample over unlabelled samples and over each action, per task.
    fn rates(recs: &[SynthRecording], task: &str) -> (f64, [f64; 3]) {
        let t = TASKS.iter().find(|t| t.name == task).expect("known task");
        let (mut idle_ev, mut idle_n) = (0usize, 0usize);
        let mut act = [(0usize, 0usize); 3];
        for r in recs.iter().filter(|r| r.task == task) {
            for k in 0..r.rec.len() {
                match r.rec.label(k) {
                    None => {
                        idle_n += 1;
                        idle_ev += r.rec.event[k] as usize;
                    }
                    Some(l) => {
                        let i = t
                            .action_names()
                            .iter()
                            .position(|n| *n == l)
                            .expect("label");
                        act[i].1 += 1;
                        act[i].0 += r.rec.event[k] as usize;
                    }
                }
            }
        }
        let f = |(e, n): (usize, usize)| e as f64 / n as f64;
        (f((idle_ev, idle_n)), [f(act[0]), f(act[1]), f(act[2])])
    }

    #[test]
    fn event_density_sanity() {
        let recs = generate(SEED);
        let (milk_idle, milk) = rates(&recs, "milk_pouring");
        let (peg_idle, _) = rates(&recs, "peg_in_hole");
        let (_, cereal) = rates(&recs, "cereal_pouring");
        let (_, bottle) = rates(&recs, "bottle_opening");
        // clutter: far more spurious events in idle periods of peg-in-hole
        assert!(
            peg_idle > 2.0 * milk_idle,
            "peg {peg_idle} milk {milk_idle}"
        );
        // idle periods are not empty, but quieter than actions
        assert!(milk_idle > 0.0);
        assert!(milk[0] > milk_idle && milk[1] > milk_idle);
        // busy main actions
        assert!(cereal[1] > milk[1], "cereal {} milk {}", cereal[1], milk[1]);
        assert!(bottle[1] > bottle[2]);
        // every recording has some events, none is saturated
        for r in &recs {
            let e = r.rec.event.iter().filter(|&&b| b).count();
            assert!(e > 3 && e < r.rec.len() / 4, "{}/{}: {e}", r.task, r.name);
        }
    }

    #[test]
    fn split_sums_and_is_positive() {
        let mut rng = Rng::new(1);
        for n in [3usize, 5, 40, 250] {
            let parts = split(&mut rng, n, &[0.12, 0.22, 0.36]);
            assert_eq!(parts.iter().sum::<usize>(), n);
            assert!(parts.iter().all(|&p| p >= 1));
        }
    }
}
