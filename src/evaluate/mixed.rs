//! The open-world benchmark (`evaluate --mixed`): the held-out test recordings of **every**
//! task end to end in one long observation (`data::mixed`: seeded order, `task.action` truth),
//! and a longer one repeating them 3 times in other orders; all models of all tasks loaded at
//! once; every detection method over the whole observation. Per task and overall: hits
//! (same task and action, one to one, IoU >= 0.5), false alarms, misses, precision, recall,
//! F1; and per action the average precision over the ranked detections at tIoU 0.3, 0.5, 0.7
//! (THUMOS / ActivityNet), with its mean over actions (mAP).

use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::data::mixed;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::modes;
use crate::extract::openworld::{self, OpenWorld, Verified};
use crate::extract::pool::PoolConfig;
use crate::extract::{extract, pick, ExtractOptions, Ranking};
use crate::metrics::{average_precision, count_hits, Scored};
use crate::model::ActionModel;
use serde::Serialize;

/// tIoU levels of the average precision.
pub const TIOU: [f64; 3] = [0.3, 0.5, 0.7];

/// Open-world methods in report order, with a one-line description.
pub const MIXED_METHODS: [(&str, &str); 11] = [
    ("paper_raw", "the paper's protocol, one window per model"),
    ("psm_only", "the best PSM window per model"),
    ("combined", "best combined-score window per model"),
    ("all", "every occurrence above the per-recording threshold"),
    ("decode", "task decoding (--task T) of every task, together"),
    (
        "all_compete",
        "`all`, then competition: shared time to the best calibrated margin",
    ),
    (
        "verified_nobg",
        "verifier calibrated with negatives, no background model",
    ),
    (
        "verified",
        "verifier calibrated with negatives, with the background likelihood ratio",
    ),
    ("open", "`verified`, then competition across models"),
    (
        "joint",
        "joint decoding: any task's chains and background, verifier margins",
    ),
    (
        "truth",
        "the true occurrences themselves (checks the scoring)",
    ),
];

/// Hits, false alarms, misses and the derived rates.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Counts {
    pub hits: usize,
    pub false_alarms: usize,
    pub misses: usize,
    pub precision: Option<f64>,
    pub recall: f64,
    pub f1: f64,
}

impl Counts {
    pub fn new(hits: usize, false_alarms: usize, misses: usize) -> Counts {
        Counts {
            hits,
            false_alarms,
            misses,
            precision: (hits + false_alarms > 0)
                .then(|| hits as f64 / (hits + false_alarms) as f64),
            recall: hits as f64 / (hits + misses).max(1) as f64,
            f1: 2.0 * hits as f64 / (2 * hits + false_alarms + misses).max(1) as f64,
        }
    }

    pub fn plus(self, o: Counts) -> Counts {
        Counts::new(
            self.hits + o.hits,
            self.false_alarms + o.false_alarms,
            self.misses + o.misses,
        )
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct MethodResult {
    pub method: String,
    pub tasks: Vec<(String, Counts)>,
    pub overall: Counts,
    /// mAP at each of `TIOU`, and their mean.
    pub map: Vec<f64>,
    pub map_mean: f64,
    /// Per task: false alarms of its models lying mostly inside other tasks' recordings.
    pub foreign_false_alarms: Vec<(String, usize)>,
    /// The detections as one label per sample against the observation's: frame accuracy,
    /// edit score, F1@{10,25,50} (`metrics::segmentation`; overlaps: the higher-ranked wins).
    pub segmentation: crate::metrics::Segmentation,
}

/// The reliability of joint decoding's confidence (`openworld::confidence`) on the held-out
/// observation: its detections, their mean confidence against their precision, and the
/// expected calibration error (`metrics::expected_calibration_error`).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Reliability {
    pub detections: usize,
    pub mean_confidence: f64,
    pub precision: f64,
    pub ece: f64,
}

/// What open-world calibration fitted for one action (training candidates only).
#[derive(Clone, Debug, Serialize)]
pub struct OpenFit {
    pub label: String,
    pub positives: usize,
    pub negatives: usize,
    pub accept: f64,
    pub train_f1: f64,
    /// Joint decoding's grammar (switch cost, extra cost of any other transition, repeats)
    /// and its F1 on the training observation.
    pub switch_cost: f64,
    pub jump_cost: Option<f64>,
    pub chain_bonus: f64,
    /// Cost per second of gap inside a chain.
    pub gap_cost: f64,
    /// The actions seen following this one in training (joint decoding's free transitions).
    pub next: Vec<String>,
    pub joint_train_f1: f64,
    /// Windows per block retained for joint decoding.
    pub joint_keep: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct MixedReport {
    /// Passes over the held-out set (1 or 3).
    pub repeats: usize,
    pub samples: usize,
    pub seconds: f64,
    pub recordings: usize,
    pub occurrences: usize,
    pub methods: Vec<MethodResult>,
    /// Joint decoding's confidence held out (None: models calibrated without it).
    pub confidence: Option<Reliability>,
    pub calibration: Vec<OpenFit>,
    /// The timeline of `HEADLINE` (`report`): per action, in seconds.
    #[serde(skip)]
    pub timeline: Vec<TimelineLane>,
}

/// The open-world method the report's timeline shows (the best on the shipped data).
pub const HEADLINE: &str = "joint";

/// One action's lane of the timeline: true occurrences, `HEADLINE`'s detections, and the
/// `all` detections it did not keep (light: what a per-recording threshold would also report).
#[derive(Clone, Debug, Default)]
pub struct TimelineLane {
    pub name: String,
    pub truth: Vec<(f64, f64)>,
    pub accepted: Vec<(f64, f64)>,
    pub rejected: Vec<(f64, f64)>,
}

/// One detection of a method: model index (into the loaded models), bounds, ranking score.
type Det = (usize, usize, usize, f64);

/// Score a method's detections against the observation's `task.action` truth.
fn score(
    obs: &Recording,
    placed: &[mixed::Part],
    models: &[&ActionModel],
    truth_frames: &[Option<usize>],
    name: &str,
    dets: &[Det],
) -> MethodResult {
    let mut tasks: Vec<(String, Counts)> = Vec::new();
    let mut foreign: Vec<(String, usize)> = Vec::new();
    let mut aps: Vec<Vec<f64>> = vec![Vec::new(); TIOU.len()];
    for (i, m) in models.iter().enumerate() {
        let truth = crate::metrics::truth_runs(obs, &mixed::label(&m.task, &m.action));
        let mine: Vec<Scored> = dets
            .iter()
            .filter(|d| d.0 == i)
            .map(|d| Scored {
                start: d.1,
                end: d.2,
                score: d.3,
            })
            .collect();
        let (h, fa, mi) = count_hits(&mine, &truth, crate::extract::combine::HIT_IOU);
        let c = Counts::new(h, fa, mi);
        // A detection lies in the recording holding its middle sample; none there is a hit.
        let elsewhere = mine
            .iter()
            .filter(|d| {
                let mid = (d.start + d.end) / 2;
                placed
                    .iter()
                    .find(|p| p.start <= mid && mid <= p.end)
                    .is_some_and(|p| p.task != m.task)
            })
            .count();
        match tasks.iter_mut().find(|(t, _)| t == &m.task) {
            Some((_, acc)) => *acc = acc.plus(c),
            None => tasks.push((m.task.clone(), c)),
        }
        match foreign.iter_mut().find(|(t, _)| t == &m.task) {
            Some((_, n)) => *n += elsewhere,
            None => foreign.push((m.task.clone(), elsewhere)),
        }
        for (k, &tiou) in TIOU.iter().enumerate() {
            if let Some(ap) = average_precision(&mine, &truth, tiou) {
                aps[k].push(ap);
            }
        }
    }
    let overall = tasks
        .iter()
        .fold(Counts::new(0, 0, 0), |a, (_, c)| a.plus(*c));
    let map: Vec<f64> = aps
        .iter()
        .map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64)
        .collect();
    MethodResult {
        method: name.to_string(),
        tasks,
        overall,
        map_mean: map.iter().sum::<f64>() / map.len() as f64,
        map,
        foreign_false_alarms: foreign,
        segmentation: crate::metrics::segmentation(
            &crate::metrics::frame_classes(obs.len(), dets.iter().copied()),
            truth_frames,
        ),
    }
}

/// Model index per sample of the observation's `task.action` truth (None: background).
fn truth_frames(obs: &Recording, models: &[&ActionModel]) -> Vec<Option<usize>> {
    let mut out = vec![None; obs.len()];
    for (i, m) in models.iter().enumerate() {
        for r in obs.runs_of(&mixed::label(&m.task, &m.action)) {
            out[r.start..=r.end].iter_mut().for_each(|v| *v = Some(i));
        }
    }
    out
}

/// The reliability of joint decoding's confidences (`dets`: its detections, margin as the
/// score) against the observation's truth.
fn reliability(
    obs: &Recording,
    models: &[&ActionModel],
    open: &[[OpenWorld; 2]],
    dets: &[Det],
) -> Option<Reliability> {
    let mut conf: Vec<(f64, bool)> = Vec::new();
    for (i, m) in models.iter().enumerate() {
        let truth = crate::metrics::truth_runs(obs, &mixed::label(&m.task, &m.action));
        let mine: Vec<Scored> = dets
            .iter()
            .filter(|d| d.0 == i)
            .map(|d| Scored {
                start: d.1,
                end: d.2,
                score: d.3,
            })
            .collect();
        let hits = crate::metrics::hit_flags(&mine, &truth, crate::extract::combine::HIT_IOU);
        for (d, h) in mine.iter().zip(hits) {
            conf.push((openworld::confidence(&open[i][0], d.score)?, h));
        }
    }
    let n = conf.len();
    Some(Reliability {
        detections: n,
        mean_confidence: conf.iter().map(|c| c.0).sum::<f64>() / n.max(1) as f64,
        precision: conf.iter().filter(|c| c.1).count() as f64 / n.max(1) as f64,
        ece: crate::metrics::expected_calibration_error(&conf).unwrap_or(0.0),
    })
}

fn verified(v: &[Verified]) -> Vec<Det> {
    v.iter()
        .map(|d| (d.model, d.features.start, d.features.end, d.margin))
        .collect()
}

/// Every method's detections over one observation. `models` are grouped by task (each in
/// task order); `open[i]` holds model i's open-world calibration with and without the
/// background model.
pub fn detect_all(
    backend: &dyn Backend,
    obs: &Recording,
    models: &[&ActionModel],
    open: &[[OpenWorld; 2]],
    k: usize,
    pool_cfg: &PoolConfig,
) -> Result<Vec<(String, Vec<Det>)>> {
    let mut out: Vec<(String, Vec<Det>)> = Vec::new();
    let opts = ExtractOptions {
        k,
        ..Default::default()
    };
    let paper = extract(backend, obs, models, &opts)?;
    let (mut raw, mut psm) = (Vec::new(), Vec::new());
    for (i, r) in paper.iter().enumerate() {
        if let Some(w) = pick(&r.candidates, Ranking::Raw) {
            let c = &r.candidates[w];
            raw.push((i, c.start, c.end, c.phmm_score));
        }
        if let Some(c) = r.candidates.first() {
            psm.push((i, c.start, c.end, c.psm_score));
        }
    }
    out.push(("paper_raw".into(), raw));
    out.push(("psm_only".into(), psm));
    // Task ranges for task decoding: consecutive models of one task.
    let mut ranges: Vec<std::ops::Range<usize>> = Vec::new();
    for (i, m) in models.iter().enumerate() {
        match ranges.last_mut() {
            Some(r) if models[r.start].task == m.task => r.end = i + 1,
            _ => ranges.push(i..i + 1),
        }
    }
    let withbg: Vec<&OpenWorld> = open.iter().map(|o| &o[0]).collect();
    let joint_keep = openworld::joint_keep(&withbg);
    let scan = modes::scan_keeping(backend, obs, models, &ranges, pool_cfg, Some(joint_keep))?;
    let pools = &scan.pools;
    let best: Vec<Det> = modes::best(pools, models)
        .iter()
        .enumerate()
        .filter_map(|(i, d)| d.map(|d| (i, d.features.start, d.features.end, d.score)))
        .collect();
    out.push(("combined".into(), best));
    let all = modes::all(pools, models);
    let all_dets: Vec<Det> = all
        .iter()
        .enumerate()
        .flat_map(|(i, ds)| {
            ds.iter()
                .map(move |d| (i, d.features.start, d.features.end, d.score))
        })
        .collect();
    out.push(("all".into(), all_dets));
    let decode: Vec<Det> = scan
        .chains
        .iter()
        .flatten()
        .map(|(i, d)| (*i, d.features.start, d.features.end, d.score))
        .collect();
    out.push(("decode".into(), decode));
    // `all` with competition on the calibrated margin (score - threshold) / spread.
    let as_verified: Vec<Verified> = all
        .iter()
        .enumerate()
        .flat_map(|(i, ds)| {
            let m = models[i];
            let scale = m.calibration.as_ref().map_or(1.0, |c| c.decode_value[0]);
            ds.iter().map(move |d| Verified {
                model: i,
                features: d.features,
                score: d.score,
                p: 0.5,
                margin: (d.score - modes::threshold(m)) * scale,
            })
        })
        .collect();
    out.push((
        "all_compete".into(),
        verified(&openworld::compete(as_verified)),
    ));
    let evidence = openworld::Evidence::score(backend, obs, models, scan.widest())?;
    let nobg: Vec<&OpenWorld> = open.iter().map(|o| &o[1]).collect();
    out.push((
        "verified_nobg".into(),
        verified(&openworld::detect(&evidence, pools, models, &nobg, false)),
    ));
    out.push((
        "verified".into(),
        verified(&openworld::detect(&evidence, pools, models, &withbg, false)),
    ));
    out.push((
        "open".into(),
        verified(&openworld::detect(&evidence, pools, models, &withbg, true)),
    ));
    let sizes: Vec<usize> = ranges.iter().map(|r| r.len()).collect();
    let chunk = pool_cfg.block_starts.max(1) * pool_cfg.chunk_blocks.max(1);
    out.push((
        "joint".into(),
        verified(&openworld::decode_pools(
            obs.len(),
            openworld::seconds_per_sample(obs),
            &evidence,
            &scan.pools_at(joint_keep, models, pool_cfg)?,
            models,
            &withbg,
            &sizes,
            chunk,
        )),
    ));
    let truth: Vec<Det> = models
        .iter()
        .enumerate()
        .flat_map(|(i, m)| {
            obs.runs_of(&mixed::label(&m.task, &m.action))
                .into_iter()
                .map(move |r| (i, r.start, r.end, 1.0))
        })
        .collect();
    out.push(("truth".into(), truth));
    Ok(out)
}

/// The observation [`run`] scores: the test recordings (`tests[t]` of `tasks[t]`) end to end,
/// `repeats` passes in seeded order (`data::mixed::build`); also the live benchmark's.
pub(crate) fn observation(
    tasks: &[Task],
    tests: &[Vec<usize>],
    repeats: usize,
    seed: u64,
) -> Result<(Recording, Vec<mixed::Part>)> {
    let parts: Vec<(&str, usize, &Recording)> = tasks
        .iter()
        .zip(tests)
        .flat_map(|(t, test)| {
            test.iter()
                .map(move |&r| (t.name.as_str(), r, &t.recordings[r].rec))
        })
        .collect();
    mixed::build(&parts, repeats, seed)
}

/// Build the mixed observation of the test recordings (`tests[t]` for task t), `repeats`
/// passes, and score every method on it.
#[allow(clippy::too_many_arguments)]
pub fn run(
    backend: &dyn Backend,
    tasks: &[Task],
    tests: &[Vec<usize>],
    models: &[&ActionModel],
    open: &[[OpenWorld; 2]],
    repeats: usize,
    seed: u64,
    k: usize,
    pool_cfg: &PoolConfig,
) -> Result<MixedReport> {
    let (obs, placed) = observation(tasks, tests, repeats, seed)?;
    let dets = detect_all(backend, &obs, models, open, k, pool_cfg)?;
    let frames = truth_frames(&obs, models);
    let methods = dets
        .iter()
        .map(|(name, d)| score(&obs, &placed, models, &frames, name, d))
        .collect();
    let occurrences = models
        .iter()
        .map(|m| obs.runs_of(&mixed::label(&m.task, &m.action)).len())
        .sum();
    let of = |name: &str| {
        dets.iter()
            .find(|d| d.0 == name)
            .map_or(&[][..], |d| &d.1[..])
    };
    let secs = |a: usize, b: usize| (obs.t[a], obs.t[b]);
    let timeline = models
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let kept: Vec<&Det> = of(HEADLINE).iter().filter(|d| d.0 == i).collect();
            TimelineLane {
                name: mixed::label(&m.task, &m.action),
                truth: obs
                    .runs_of(&mixed::label(&m.task, &m.action))
                    .iter()
                    .map(|r| secs(r.start, r.end))
                    .collect(),
                accepted: kept.iter().map(|d| secs(d.1, d.2)).collect(),
                rejected: of("all")
                    .iter()
                    .filter(|d| d.0 == i && !kept.iter().any(|k| k.1 <= d.2 && d.1 <= k.2))
                    .map(|d| secs(d.1, d.2))
                    .collect(),
            }
        })
        .collect();
    Ok(MixedReport {
        repeats,
        samples: obs.len(),
        seconds: obs.t.last().copied().unwrap_or(0.0) - obs.t.first().copied().unwrap_or(0.0),
        recordings: placed.len(),
        occurrences,
        methods,
        confidence: reliability(&obs, models, open, of("joint")),
        calibration: models
            .iter()
            .zip(open)
            .map(|(m, o)| OpenFit {
                label: mixed::label(&m.task, &m.action),
                positives: o[0].positives,
                negatives: o[0].negatives,
                accept: o[0].accept,
                train_f1: o[0].train_f1,
                switch_cost: o[0].switch_cost,
                jump_cost: o[0].jump_cost,
                chain_bonus: o[0].chain_bonus,
                gap_cost: o[0].gap_cost,
                next: o[0].next.clone(),
                joint_train_f1: o[0].joint_train_f1,
                joint_keep: o[0].joint_keep,
            })
            .collect(),
        timeline,
    })
}
