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
use crate::extract::openworld::OpenWorld;
use crate::extract::pool::PoolConfig;
use crate::extract::{Extractor, Method, Ranking};
use crate::metrics::{average_precision, count_hits, Scored};
use crate::model::ActionModel;
use crate::params::Checked;
use serde::Serialize;

/// tIoU levels of the average precision.
pub const TIOU: [f64; 3] = [0.3, 0.5, 0.7];

/// Open-world methods in report order (`truth`: the true occurrences themselves, which
/// checks the scoring), with a one-line description.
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
        TRUTH,
        "the true occurrences themselves (checks the scoring)",
    ),
];

/// The row of `MIXED_METHODS` that is not a method: the truth scored as detections.
const TRUTH: &str = "truth";

/// The methods of `MIXED_METHODS` (its rows but `truth`, in its order; each row's name is its
/// methods' `Method::name`), each run by `Extractor`; `decode` is one per task of `tasks`,
/// reported together. K is the paper's.
fn mixed_methods(tasks: &[&str], k: usize) -> Vec<Vec<Method>> {
    let decode = tasks
        .iter()
        .map(|t| Method::Decode {
            task: t.to_string(),
        })
        .collect();
    vec![
        vec![Method::Paper {
            ranking: Ranking::Raw,
            k,
        }],
        vec![Method::PsmOnly],
        vec![Method::Combined],
        vec![Method::All],
        decode,
        vec![Method::AllCompete],
        vec![Method::Verified { background: false }],
        vec![Method::Verified { background: true }],
        vec![Method::Open],
        vec![Method::Joint],
    ]
}

/// Hits, false alarms, misses and the derived rates.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Counts {
    /// True occurrences matched by a detection of the same task and action (IoU >= 0.5, one to
    /// one).
    pub hits: usize,
    /// Detections matched to no true occurrence.
    pub false_alarms: usize,
    /// True occurrences matched by no detection.
    pub misses: usize,
    /// hits / (hits + false alarms); None when nothing was detected.
    pub precision: Option<f64>,
    /// hits / (hits + misses); 0 when there is nothing to find.
    pub recall: f64,
    /// 2 hits / (2 hits + false alarms + misses): the harmonic mean of precision and recall.
    pub f1: f64,
}

impl Counts {
    /// The counts with their rates derived, so the rates always agree with the counts.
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

    /// The counts of both added and the rates derived again (rates do not add).
    pub fn plus(self, o: Counts) -> Counts {
        Counts::new(
            self.hits + o.hits,
            self.false_alarms + o.false_alarms,
            self.misses + o.misses,
        )
    }
}

/// One method's figures on a mixed observation.
#[derive(Clone, Debug, Serialize)]
pub struct MethodResult {
    /// The method's name (a row of [`MIXED_METHODS`]).
    pub method: String,
    /// Per task, in the order of the models: its models' detections against their truth.
    pub tasks: Vec<(String, Counts)>,
    /// Over every task.
    pub overall: Counts,
    /// mAP (mean over actions of the average precision) at each of [`TIOU`].
    pub map: Vec<f64>,
    /// Mean of `map` over the [`TIOU`] levels.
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
    /// Joint decoding's detections that carry a confidence.
    pub detections: usize,
    /// Their mean confidence.
    pub mean_confidence: f64,
    /// Fraction of them that are hits: what the mean confidence should match.
    pub precision: f64,
    /// Expected calibration error of the confidences (0 when there are none).
    pub ece: f64,
}

/// What open-world calibration fitted for one action (training candidates only).
#[derive(Clone, Debug, Serialize)]
pub struct OpenFit {
    /// The action's truth label, `task.action`.
    pub label: String,
    /// Training candidates that were true occurrences.
    pub positives: usize,
    /// Training candidates that were not (other tasks' and unlabelled windows).
    pub negatives: usize,
    /// Verifier probability at or above which a window is accepted (maximum training F1).
    pub accept: f64,
    /// F1 of the training candidates at `accept`.
    pub train_f1: f64,
    /// Joint decoding: cost of starting a task's chain (chosen by `joint_train_f1`).
    pub switch_cost: f64,
    /// Joint decoding: extra cost of any other transition (None: not allowed).
    pub jump_cost: Option<f64>,
    /// Joint decoding: value added per in-task transition along `next`.
    pub chain_bonus: f64,
    /// Cost per second of gap inside a chain.
    pub gap_cost: f64,
    /// The actions seen following this one in training (joint decoding's free transitions).
    pub next: Vec<String>,
    /// F1 of joint decoding on the training observation with the chosen grammar.
    pub joint_train_f1: f64,
    /// Windows per block retained for joint decoding.
    pub joint_keep: usize,
}

/// The open-world benchmark on one mixed observation: its size, every method's figures, the
/// reliability of joint decoding's confidence and what calibration fitted.
#[derive(Clone, Debug, Serialize)]
pub struct MixedReport {
    /// Passes over the held-out set (1 or 3).
    pub repeats: usize,
    /// Samples of the observation.
    pub samples: usize,
    /// Its duration in seconds (last time minus first).
    pub seconds: f64,
    /// Recordings placed end to end in it.
    pub recordings: usize,
    /// True occurrences of the models' actions in it.
    pub occurrences: usize,
    /// Per method, in [`MIXED_METHODS`] order.
    pub methods: Vec<MethodResult>,
    /// Joint decoding's confidence held out (None: models calibrated without it).
    pub confidence: Option<Reliability>,
    /// Per model, what open-world calibration fitted.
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
    /// The action's truth label, `task.action`.
    pub name: String,
    /// True occurrences, (start, end) in seconds.
    pub truth: Vec<(f64, f64)>,
    /// `HEADLINE`'s detections, (start, end) in seconds.
    pub accepted: Vec<(f64, f64)>,
    /// `all`'s detections that `HEADLINE` did not keep, (start, end) in seconds.
    pub rejected: Vec<(f64, f64)>,
}

/// One detection as the benchmark scores it: its model (index into the extractor's
/// models), window, and the score its method ranks it by (`Method::rank_score`).
#[derive(Clone, Copy, Debug)]
pub struct Ranked {
    /// Index into the extractor's models.
    pub model: usize,
    /// First sample of the window.
    pub start: usize,
    /// Last sample of the window (inclusive).
    pub end: usize,
    /// What the method ranks by (higher first): the order of the average precision.
    pub score: f64,
}

impl Ranked {
    fn scored(&self) -> Scored {
        Scored {
            start: self.start,
            end: self.end,
            score: self.score,
        }
    }
}

/// Score a method's detections against the observation's `task.action` truth.
fn score(
    obs: &Recording,
    placed: &[mixed::Part],
    models: &[&ActionModel],
    truth_frames: &[Option<usize>],
    name: &str,
    dets: &[Ranked],
) -> MethodResult {
    let mut tasks: Vec<(String, Counts)> = Vec::new();
    let mut foreign: Vec<(String, usize)> = Vec::new();
    let mut aps: Vec<Vec<f64>> = vec![Vec::new(); TIOU.len()];
    for (i, m) in models.iter().enumerate() {
        let truth = crate::metrics::truth_runs(obs, &mixed::label(&m.task, &m.action));
        let mine: Vec<Scored> = dets
            .iter()
            .filter(|d| d.model == i)
            .map(Ranked::scored)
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
            &crate::metrics::frame_classes(
                obs.len(),
                dets.iter().map(|d| (d.model, d.start, d.end, d.score)),
            ),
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

/// The reliability of joint decoding's confidences (`joint`: its detections, each with its
/// confidence) against the observation's truth; None when the models carry no confidence.
fn reliability(
    obs: &Recording,
    models: &[&ActionModel],
    joint: &[crate::extract::Detection],
) -> Option<Reliability> {
    let mut conf: Vec<(f64, bool)> = Vec::new();
    for (i, m) in models.iter().enumerate() {
        let truth = crate::metrics::truth_runs(obs, &mixed::label(&m.task, &m.action));
        let mine: Vec<&crate::extract::Detection> = joint.iter().filter(|d| d.model == i).collect();
        let windows: Vec<Scored> = mine
            .iter()
            .map(|d| Scored {
                start: d.start,
                end: d.end,
                score: Method::Joint.rank_score(d),
            })
            .collect();
        let hits = crate::metrics::hit_flags(&windows, &truth, crate::extract::combine::HIT_IOU);
        for (d, h) in mine.iter().zip(hits) {
            conf.push((d.confidence?, h));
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

/// Every method's detections over one observation (`detect_all`).
pub struct Detected<'a> {
    /// The extractor's models: the order `Ranked::model` indexes.
    pub models: Vec<&'a ActionModel>,
    /// Per method of `MIXED_METHODS`, then the truth: the detections as the benchmark ranks
    /// them.
    pub methods: Vec<(String, Vec<Ranked>)>,
    /// Joint decoding's detections, with their confidence.
    pub joint: Vec<crate::extract::Detection>,
}

/// Every method's detections over one observation, each run by one [`Extractor`] over all
/// models (`open[i]`: model i's open-world calibration with and without the background
/// model), in `MIXED_METHODS` order, then the truth.
pub fn detect_all<'a>(
    backend: &'a dyn Backend,
    obs: &Recording,
    models: &[&'a ActionModel],
    open: &'a [[OpenWorld; 2]],
    k: usize,
    pool_cfg: &Checked<PoolConfig>,
    adapt: Option<crate::extract::AdaptOptions>,
) -> Result<Detected<'a>> {
    let ex = Extractor::checked(models.iter().copied(), backend, pool_cfg.clone())?
        .with_open_worlds(open)?
        .with_adapt(adapt);
    let mut tasks: Vec<&str> = ex.models().iter().map(|m| m.task.as_str()).collect();
    tasks.dedup();
    let named = mixed_methods(&tasks, k);
    let methods: Vec<Method> = named.iter().flatten().cloned().collect();
    let mut found = ex.run_many(obs, &methods)?.into_iter().zip(&methods);
    let mut out: Vec<(String, Vec<Ranked>)> = Vec::new();
    let mut joint = Vec::new();
    for ms in &named {
        let mut ranked = Vec::new();
        for (dets, method) in found.by_ref().take(ms.len()) {
            // A method answering occurrences is scored on the ones it accepts; one answering
            // a window per model, on every window.
            ranked.extend(
                dets.iter()
                    .filter(|d| d.accepted || method.one_per_model())
                    .map(|d| Ranked {
                        model: d.model,
                        start: d.start,
                        end: d.end,
                        score: method.rank_score(d),
                    }),
            );
            if *method == Method::Joint {
                joint = dets;
            }
        }
        out.push((ms[0].name().to_string(), ranked));
    }
    let truth: Vec<Ranked> = ex
        .models()
        .iter()
        .enumerate()
        .flat_map(|(i, m)| {
            obs.runs_of(&mixed::label(&m.task, &m.action))
                .into_iter()
                .map(move |r| Ranked {
                    model: i,
                    start: r.start,
                    end: r.end,
                    score: 1.0,
                })
        })
        .collect();
    out.push((TRUTH.into(), truth));
    Ok(Detected {
        models: ex.models().to_vec(),
        methods: out,
        joint,
    })
}

/// The observation [`run`] scores: the test recordings (`tests[t]` of `tasks[t]`) end to end,
/// `repeats` passes in seeded order (`data::mixed::build`); also the live benchmark's.
pub fn observation(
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
    pool_cfg: &Checked<PoolConfig>,
    adapt: Option<crate::extract::AdaptOptions>,
) -> Result<MixedReport> {
    let (obs, placed) = observation(tasks, tests, repeats, seed)?;
    let Detected {
        models: ordered,
        methods: dets,
        joint,
    } = detect_all(backend, &obs, models, open, k, pool_cfg, adapt)?;
    let frames = truth_frames(&obs, &ordered);
    let methods = dets
        .iter()
        .map(|(name, d)| score(&obs, &placed, &ordered, &frames, name, d))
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
    let timeline = ordered
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let kept: Vec<&Ranked> = of(HEADLINE).iter().filter(|d| d.model == i).collect();
            TimelineLane {
                name: mixed::label(&m.task, &m.action),
                truth: obs
                    .runs_of(&mixed::label(&m.task, &m.action))
                    .iter()
                    .map(|r| secs(r.start, r.end))
                    .collect(),
                accepted: kept.iter().map(|d| secs(d.start, d.end)).collect(),
                rejected: of("all")
                    .iter()
                    .filter(|d| {
                        d.model == i && !kept.iter().any(|k| k.start <= d.end && d.start <= k.end)
                    })
                    .map(|d| secs(d.start, d.end))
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
        confidence: reliability(&obs, &ordered, &joint),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The methods run are the table's rows, in its order, `truth` last.
    #[test]
    fn the_methods_run_are_the_tables_rows() {
        let names: Vec<&str> = mixed_methods(&["a", "b"], 30)
            .iter()
            .map(|ms| {
                assert!(ms.iter().all(|m| m.name() == ms[0].name()));
                ms[0].name()
            })
            .chain([TRUTH])
            .collect();
        let rows: Vec<&str> = MIXED_METHODS.iter().map(|r| r.0).collect();
        assert_eq!(names, rows);
    }
}
