//! The one entry point over every extraction method: a [`Method`] says what to find, an
//! [`Extractor`] holds the models and the backend, and every method answers with the same
//! [`Detection`] type. The CLI's `extract` and `evaluate`, the report and the Python package all
//! call [`Extractor::run`] / [`Extractor::run_many`], so a method means the same thing
//! everywhere.
//!
//! `run_many` shares work between methods on one recording: the paper's methods share one PSM
//! search and forward pass per K, and `combined`, `all` and every `decode` share one streaming
//! pool pass (`modes::scan`).

use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::{Error, Result};
use crate::extract::modes::{self, threshold};
use crate::extract::openworld::{self, OpenWorld, Verified};
use crate::extract::paper::{extract, pick, ExtractOptions, Ranking, Scored};
use crate::extract::pool::{Features, PoolConfig};
use crate::model::ActionModel;
use crate::params::ParamGuard;
use serde::Serialize;
use std::collections::BTreeMap;
use std::ops::Range;

/// What to find in an observation.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "method")]
pub enum Method {
    /// The paper's protocol (Section 3.1): the K best PSM windows, the best by the PHMM under
    /// `ranking` wins. One detection per model.
    Paper { ranking: Ranking, k: usize },
    /// The best PSM window alone (the paper's first stage). One detection per model.
    PsmOnly,
    /// An NMS-diverse PSM pool, best by the raw PHMM log-likelihood. One per model.
    Diverse,
    /// PSM + PHMM-grid pool, refined, best by the calibrated combined score. One per model,
    /// `accepted` when it passes the model's threshold.
    Combined,
    /// Every non-overlapping occurrence above each model's calibrated threshold.
    All,
    /// Task decoding: the best ordered segmentation of the observation into `task`'s actions
    /// (`decode`), with gaps of unrelated activity.
    Decode { task: String },
    /// Open world (`openworld`): every model's candidates judged by its verifier (calibrated
    /// with negatives, background likelihood ratio); accepted ones compete across models for
    /// shared time. Needs models with open-world calibration (`train` with several tasks).
    Open,
    /// Joint decoding with every loaded model: the observation as any sequence of any task's
    /// action chains and background (`openworld::JointDecoder`). Needs open-world calibration.
    Joint,
}

impl Method {
    /// The paper's protocol with its K and the paper's ranking.
    pub fn paper() -> Method {
        Method::Paper {
            ranking: crate::extract::DEFAULT_RANKING,
            k: crate::backend::search::DEFAULT_TOP_K,
        }
    }

    /// The method's name in tables and JSON (`paper_raw`, `paper_mean`, `psm_only`, `diverse`,
    /// `combined`, `all`, `decode`).
    pub fn name(&self) -> &'static str {
        match self {
            Method::Paper {
                ranking: Ranking::Raw,
                ..
            } => "paper_raw",
            Method::Paper {
                ranking: Ranking::Mean,
                ..
            } => "paper_mean",
            Method::PsmOnly => "psm_only",
            Method::Diverse => "diverse",
            Method::Combined => "combined",
            Method::All => "all",
            Method::Decode { .. } => "decode",
            Method::Open => "open",
            Method::Joint => "joint",
        }
    }

    /// A method from its name (`paper` is `paper_raw`); `decode` needs the task.
    pub fn from_name(name: &str, k: usize, task: Option<&str>) -> Result<Method> {
        if matches!(name, "paper" | "paper_raw" | "paper_mean") {
            crate::backend::search::check_top_k(k)?;
        }
        Ok(match name {
            "paper" | "paper_raw" => Method::Paper {
                ranking: Ranking::Raw,
                k,
            },
            "paper_mean" => Method::Paper {
                ranking: Ranking::Mean,
                k,
            },
            "psm_only" => Method::PsmOnly,
            "diverse" => Method::Diverse,
            "combined" => Method::Combined,
            "all" => Method::All,
            "open" => Method::Open,
            "joint" => Method::Joint,
            "decode" => Method::Decode {
                task: task
                    .ok_or_else(|| Error::usage("method decode needs a task"))?
                    .to_string(),
            },
            other => {
                return Err(Error::usage(format!(
                    "unknown method {other:?} (paper, paper_mean, psm_only, diverse, combined, \
                     all, decode, open, joint)"
                )))
            }
        })
    }
}

/// One found occurrence of an action: the same type for every method.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Detection {
    pub task: String,
    pub action: String,
    /// Index of the model in [`Extractor::models`].
    pub model: usize,
    /// First and last sample (inclusive).
    pub start: usize,
    pub end: usize,
    /// The recording's `t` at `start` and `end`, in seconds.
    pub start_s: f64,
    pub end_s: f64,
    /// PSM score (Eq. 15) of the window.
    pub psm_score: f64,
    /// ln P(window) under the PHMM and its mean per sample.
    pub phmm_score: f64,
    pub phmm_mean: f64,
    /// Channel score (`model::channels`) for models with event channels; absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub channel_score: Option<f64>,
    /// The calibrated combined score (`combined`, `all`, `decode`).
    pub score: Option<f64>,
    /// `score` minus the model's threshold: how far the window is from being rejected (for
    /// `open` and `joint`: the verifier's log-odds over its acceptance level).
    pub margin: Option<f64>,
    /// Whether the method accepts the window as an occurrence. Methods without a threshold
    /// (the paper's, `psm_only`, `diverse`) always answer one window per model and accept it.
    pub accepted: bool,
    /// `joint` only: the calibrated probability that the detection is a true occurrence
    /// (`openworld::confidence`, fitted on the training recordings' joint decoding; absent
    /// for other methods and for model files calibrated before it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
}

/// The method `extract` runs when none is named: joint decoding (`Method::Joint`, the best
/// on a long observation of mixed work: README "Open world") when every model carries
/// open-world calibration, else the best window per model (`Method::Combined`) with the
/// reason it could not decode jointly.
pub fn default_method(models: &[&ActionModel]) -> (Method, Option<String>) {
    match models.iter().find(|m| {
        m.calibration
            .as_ref()
            .and_then(|c| c.open_world.as_ref())
            .is_none()
    }) {
        None if !models.is_empty() => (Method::Joint, None),
        None => (Method::Combined, Some("no models".into())),
        Some(m) => (
            Method::Combined,
            Some(format!(
                "model {}/{} has no open-world calibration (train the tasks together: `actionspot train DATASET`)",
                m.task, m.action
            )),
        ),
    }
}

/// One class per sample of a recording of `len` samples from its accepted detections
/// (`extract --frames`): the model index of the detection covering the sample, None for
/// background; where detections overlap, the larger margin (then score) wins. Label a class
/// with `data::mixed::label(task, action)`.
pub fn labels_per_frame(detections: &[Detection], len: usize) -> Vec<Option<usize>> {
    crate::metrics::frame_classes(
        len,
        detections.iter().filter(|d| d.accepted).map(|d| {
            (
                d.model,
                d.start,
                d.end,
                d.margin.or(d.score).unwrap_or(d.phmm_score),
            )
        }),
    )
}

impl Detection {
    /// Refuse a detection holding a non-finite number: model and recording ranges
    /// (`model::limits`, `recording::MAX_ABS_COORD`) keep every score finite, and this is the
    /// last line of defence, so no command prints `null`, `inf` or `NaN` as a score.
    fn check_finite(&self) -> Result<()> {
        let numbers = [
            ("start_s", Some(self.start_s)),
            ("end_s", Some(self.end_s)),
            ("psm_score", Some(self.psm_score)),
            ("phmm_score", Some(self.phmm_score)),
            ("phmm_mean", Some(self.phmm_mean)),
            ("channel_score", self.channel_score),
            ("score", self.score),
            ("margin", self.margin),
        ];
        match numbers
            .iter()
            .find(|(_, v)| v.is_some_and(|v| !v.is_finite()))
        {
            None => Ok(()),
            Some((what, _)) => Err(Error::usage(format!(
                "model {}/{} gives a non-finite {what} for samples {}..={}: the model or the \
                 recording lies outside the ranges that keep scores finite (docs/hostile.md)",
                self.task, self.action, self.start, self.end
            ))),
        }
    }
}

/// Models and backend, ready to extract from any number of recordings.
pub struct Extractor<'a> {
    /// Grouped by task, each task's actions in task order (so a task is a range, as task
    /// decoding needs).
    models: Vec<&'a ActionModel>,
    backend: &'a dyn Backend,
    pool: PoolConfig,
    /// Overrides of the models' length bounds for the paper's search.
    lengths: (Option<usize>, Option<usize>),
    /// Seconds per sample of joint decoding's gap cost (None: the recording's mean step).
    period: Option<f64>,
}

impl<'a> Extractor<'a> {
    /// An extractor over `models` (any tasks, in any order).
    pub fn new(
        models: impl IntoIterator<Item = &'a ActionModel>,
        backend: &'a dyn Backend,
        pool: PoolConfig,
    ) -> Result<Extractor<'a>> {
        pool.check_ref()?;
        let mut refs: Vec<&ActionModel> = models.into_iter().collect();
        if refs.is_empty() {
            return Err(Error::usage("no models to extract with"));
        }
        refs.sort_by(|a, b| {
            a.task
                .cmp(&b.task)
                .then(order(a).cmp(&order(b)))
                .then(a.action.cmp(&b.action))
        });
        Ok(Extractor {
            models: refs,
            backend,
            pool,
            lengths: (None, None),
            period: None,
        })
    }

    /// Joint decoding's gap cost per sample from this sample period instead of the
    /// recording's mean step, which a stream cannot know before its end (`live`).
    pub fn with_period(mut self, seconds: Option<f64>) -> Self {
        self.period = seconds;
        self
    }

    /// The sample period joint decoding uses on `rec`.
    pub fn period(&self, rec: &Recording) -> f64 {
        self.period
            .unwrap_or_else(|| openworld::seconds_per_sample(rec))
    }

    pub(crate) fn backend(&self) -> &'a dyn Backend {
        self.backend
    }

    pub(crate) fn pool_config(&self) -> &PoolConfig {
        &self.pool
    }

    /// Override every model's length bounds in the paper's search (`--min-len`, `--max-len`).
    pub fn with_lengths(mut self, min_len: Option<usize>, max_len: Option<usize>) -> Self {
        self.lengths = (min_len, max_len);
        self
    }

    /// The models, in the order [`Detection::model`] indexes.
    pub fn models(&self) -> &[&'a ActionModel] {
        &self.models
    }

    /// The detections of one method, in time order per model, models in [`Self::models`] order.
    pub fn run(&self, rec: &Recording, method: &Method) -> Result<Vec<Detection>> {
        Ok(self
            .run_many(rec, std::slice::from_ref(method))?
            .pop()
            .unwrap_or_default())
    }

    /// The detections of several methods on one recording, sharing the work they have in
    /// common; one list per method, in the order given.
    pub fn run_many(&self, rec: &Recording, methods: &[Method]) -> Result<Vec<Vec<Detection>>> {
        if let Some(m) = self.models.iter().find(|m| m.min_len > rec.len()) {
            return Err(Error::usage(format!(
                "the observation has {} samples, fewer than the min length {} of {}/{}",
                rec.len(),
                m.min_len,
                m.task,
                m.action
            )));
        }
        let decode_tasks: Vec<&str> = methods
            .iter()
            .filter_map(|m| match m {
                Method::Decode { task } => Some(task.as_str()),
                _ => None,
            })
            .collect();
        let ranges: Vec<Range<usize>> = decode_tasks
            .iter()
            .map(|t| self.task_range(t))
            .collect::<Result<_>>()?;
        // The paper's methods: one search and forward pass per distinct K.
        let mut paper: BTreeMap<usize, Vec<crate::extract::ModelResult>> = BTreeMap::new();
        let mut ks: Vec<usize> = methods
            .iter()
            .filter_map(|m| match m {
                Method::Paper { k, .. } => Some(*k),
                _ => None,
            })
            .collect();
        // The best PSM window is the first of any K's list.
        if ks.is_empty() && methods.contains(&Method::PsmOnly) {
            ks.push(1);
        }
        for k in ks {
            if let std::collections::btree_map::Entry::Vacant(e) = paper.entry(k) {
                let opts = ExtractOptions {
                    k,
                    ranking: Ranking::Raw,
                    min_len: self.lengths.0,
                    max_len: self.lengths.1,
                };
                e.insert(extract(self.backend, rec, &self.models, &opts)?);
            }
        }
        let needs_scan = methods.iter().any(|m| {
            matches!(
                m,
                Method::Combined
                    | Method::All
                    | Method::Decode { .. }
                    | Method::Open
                    | Method::Joint
            )
        });
        // Joint decoding retains what its calibration chose (`OpenWorld::joint_keep`).
        let joint_keep = if methods.contains(&Method::Joint) {
            Some(openworld::joint_keep(&self.open_worlds()?))
        } else {
            None
        };
        let scan = if needs_scan {
            Some(modes::scan_keeping(
                self.backend,
                rec,
                &self.models,
                &ranges,
                &self.pool,
                joint_keep,
            )?)
        } else {
            None
        };
        // The open-world methods' evidence (background, rivals), computed once for both.
        let evidence = match (
            &scan,
            methods
                .iter()
                .any(|m| matches!(m, Method::Open | Method::Joint)),
        ) {
            (Some(scan), true) => Some(openworld::Evidence::score(
                self.backend,
                rec,
                &self.models,
                scan.widest(),
            )?),
            _ => None,
        };
        let mut decoded = 0;
        let found: Vec<Vec<Detection>> = methods
            .iter()
            .map(|method| {
                Ok(match method {
                    Method::Paper { ranking, k } => {
                        self.paper_detections(rec, &paper[k], |c| pick(c, *ranking))
                    }
                    Method::PsmOnly => {
                        let any = paper.values().next().map_or(&[][..], |r| &r[..]);
                        self.paper_detections(rec, any, |c| (!c.is_empty()).then_some(0))
                    }
                    Method::Diverse => modes::diverse(self.backend, rec, &self.models, &self.pool)?
                        .into_iter()
                        .enumerate()
                        .filter_map(|(i, f)| f.map(|f| self.detection(rec, i, &f, None)))
                        .collect(),
                    Method::Combined => {
                        let scan = scan.as_ref().expect("scanned");
                        modes::best(&scan.pools, &self.models)
                            .into_iter()
                            .enumerate()
                            .filter_map(|(i, d)| {
                                d.map(|d| self.detection(rec, i, &d.features, Some(d.score)))
                            })
                            .collect()
                    }
                    Method::All => {
                        let scan = scan.as_ref().expect("scanned");
                        modes::all(&scan.pools, &self.models)
                            .into_iter()
                            .enumerate()
                            .flat_map(|(i, ds)| {
                                ds.into_iter()
                                    .map(|d| self.detection(rec, i, &d.features, Some(d.score)))
                                    .collect::<Vec<_>>()
                            })
                            .collect()
                    }
                    Method::Decode { .. } => {
                        let scan = scan.as_ref().expect("scanned");
                        let chain = &scan.chains[decoded];
                        decoded += 1;
                        let mut v: Vec<Detection> = chain
                            .iter()
                            .map(|(i, d)| {
                                let mut det = self.detection(rec, *i, &d.features, Some(d.score));
                                // A decoded segment is part of the best explanation of the
                                // observation, whatever its own margin.
                                det.accepted = true;
                                det
                            })
                            .collect();
                        v.sort_by_key(|d| (d.model, d.start));
                        v
                    }
                    Method::Open => {
                        let scan = scan.as_ref().expect("scanned");
                        let open = self.open_worlds()?;
                        let (kept, rejected) = openworld::detect_with_rejected(
                            evidence.as_ref().expect("scored"),
                            &scan.pools,
                            &self.models,
                            &open,
                        );
                        let mut v: Vec<Detection> = kept
                            .iter()
                            .chain(&rejected)
                            .map(|d| self.verified(rec, d))
                            .collect();
                        v.sort_by_key(|d| (d.model, d.start));
                        v
                    }
                    Method::Joint => {
                        let scan = scan.as_ref().expect("scanned");
                        let open = self.open_worlds()?;
                        let sizes = self.task_sizes();
                        let chunk = self.pool.block_starts.max(1) * self.pool.chunk_blocks.max(1);
                        let keep = joint_keep.expect("joint asked for");
                        let pools = scan.pools_at(keep, &self.models, &self.pool)?;
                        let chain = openworld::decode_pools(
                            rec.len(),
                            self.period(rec),
                            evidence.as_ref().expect("scored"),
                            &pools,
                            &self.models,
                            &open,
                            &sizes,
                            chunk,
                        );
                        let mut v: Vec<Detection> =
                            chain.iter().map(|d| self.joint_at(d, &rec.t)).collect();
                        v.sort_by_key(|d| (d.model, d.start));
                        v
                    }
                })
            })
            .collect::<Result<_>>()?;
        found
            .iter()
            .flatten()
            .try_for_each(Detection::check_finite)?;
        Ok(found)
    }

    /// Every model's open-world calibration, or an error naming the first model without one.
    pub(crate) fn open_worlds(&self) -> Result<Vec<&'a OpenWorld>> {
        self.models
            .iter()
            .map(|m| {
                m.calibration
                    .as_ref()
                    .and_then(|c| c.open_world.as_ref())
                    .ok_or_else(|| {
                        Error::usage(format!(
                            "model {}/{} has no open-world calibration (train models of several \
                             tasks together: `actionspot train DATASET`)",
                            m.task, m.action
                        ))
                    })
            })
            .collect()
    }

    /// Number of models of each task, in model order (tasks are contiguous).
    pub(crate) fn task_sizes(&self) -> Vec<usize> {
        let mut sizes: Vec<usize> = Vec::new();
        for (i, m) in self.models.iter().enumerate() {
            if i > 0 && self.models[i - 1].task == m.task {
                *sizes.last_mut().expect("not first") += 1;
            } else {
                sizes.push(1);
            }
        }
        sizes
    }

    /// A verified window as a detection: margin in verifier log-odds over the acceptance level.
    fn verified(&self, rec: &Recording, d: &Verified) -> Detection {
        self.verified_at(d, &rec.t)
    }

    /// `verified` with the observation's times.
    pub(crate) fn verified_at(&self, d: &Verified, t: &[f64]) -> Detection {
        Detection {
            margin: Some(d.margin),
            accepted: d.margin >= 0.0,
            ..self.detection_at(d.model, &d.features, Some(d.score), t)
        }
    }

    /// A jointly decoded window: accepted (part of the best explanation of the observation)
    /// with its calibrated confidence (`openworld::confidence`). Offline and live decoding
    /// both build their detections here.
    pub(crate) fn joint_at(&self, d: &Verified, t: &[f64]) -> Detection {
        let open = self.models[d.model]
            .calibration
            .as_ref()
            .and_then(|c| c.open_world.as_ref());
        Detection {
            accepted: true,
            confidence: open.and_then(|o| openworld::confidence(o, d.margin)),
            ..self.verified_at(d, t)
        }
    }

    /// The models of `task`, a contiguous range of [`Self::models`].
    pub(crate) fn task_range(&self, task: &str) -> Result<Range<usize>> {
        let first = self.models.iter().position(|m| m.task == task);
        let Some(first) = first else {
            let mut tasks: Vec<&str> = self.models.iter().map(|m| m.task.as_str()).collect();
            tasks.dedup();
            return Err(Error::usage(format!(
                "no models of task {task:?} were found (tasks: {})",
                tasks.join(", ")
            )));
        };
        let n = self.models[first..]
            .iter()
            .take_while(|m| m.task == task)
            .count();
        Ok(first..first + n)
    }

    fn paper_detections(
        &self,
        rec: &Recording,
        results: &[crate::extract::ModelResult],
        choose: impl Fn(&[Scored]) -> Option<usize>,
    ) -> Vec<Detection> {
        results
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                choose(&r.candidates).map(|j| {
                    let c = &r.candidates[j];
                    let m = self.models[i];
                    Detection {
                        task: m.task.clone(),
                        action: m.action.clone(),
                        model: i,
                        start: c.start,
                        end: c.end,
                        start_s: rec.t[c.start],
                        end_s: rec.t[c.end],
                        psm_score: c.psm_score,
                        phmm_score: c.phmm_score,
                        phmm_mean: c.phmm_mean,
                        channel_score: None,
                        score: None,
                        margin: None,
                        accepted: true,
                        confidence: None,
                    }
                })
            })
            .collect()
    }

    fn detection(&self, rec: &Recording, i: usize, f: &Features, score: Option<f64>) -> Detection {
        self.detection_at(i, f, score, &rec.t)
    }

    /// `detection` with the observation's times (`t[k]` for sample k).
    pub(crate) fn detection_at(
        &self,
        i: usize,
        f: &Features,
        score: Option<f64>,
        t: &[f64],
    ) -> Detection {
        let m = self.models[i];
        let margin = score
            .filter(|_| m.calibration.is_some())
            .map(|s| s - threshold(m));
        Detection {
            task: m.task.clone(),
            action: m.action.clone(),
            model: i,
            start: f.start,
            end: f.end,
            start_s: t[f.start],
            end_s: t[f.end],
            psm_score: f.psm,
            phmm_score: f.phmm_raw,
            phmm_mean: f.phmm_mean,
            channel_score: m.channels.as_ref().map(|_| f.channels),
            score,
            margin,
            accepted: margin.is_none_or(|x| x >= 0.0),
            confidence: None,
        }
    }
}

/// A model's place in its task (calibrated models record it; others sort by name).
fn order(m: &ActionModel) -> usize {
    m.calibration.as_ref().map_or(usize::MAX, |c| c.order)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::data::dataset::{NamedRecording, Task};

    /// Uncalibrated models of two tasks trained on a few synthetic recordings, and a held-out
    /// recording of the first task.
    fn setup() -> (Vec<ActionModel>, Recording) {
        let synth = crate::data::synth::generate(5);
        let cfg = crate::train::TrainConfig {
            phmm_states: 8,
            ..Default::default()
        };
        let mut models = Vec::new();
        let mut held_out = None;
        for name in ["milk_pouring", "box_opening"] {
            let mut recs: Vec<NamedRecording> = synth
                .iter()
                .filter(|r| r.task == name)
                .take(5)
                .map(|r| NamedRecording {
                    name: r.name.clone(),
                    path: "x".into(),
                    rec: r.rec.clone(),
                })
                .collect();
            let last = recs.pop().unwrap();
            held_out.get_or_insert(last.rec);
            let task = Task {
                name: name.into(),
                recordings: recs,
            };
            models.extend(
                crate::train::train_task(&task, &[0, 1, 2, 3], &cfg)
                    .unwrap()
                    .0,
            );
        }
        // Loaded in reverse, so the extractor has to group and order them itself.
        models.reverse();
        (models, held_out.unwrap())
    }

    #[test]
    fn every_method_answers_one_detection_type_and_shares_work_exactly() {
        let (models, rec) = setup();
        let ex = Extractor::new(&models, &Cpu, PoolConfig::default()).unwrap();
        // Grouped by task: each task is one contiguous range.
        let tasks: Vec<&str> = ex.models().iter().map(|m| m.task.as_str()).collect();
        let mut dedup = tasks.clone();
        dedup.dedup();
        assert_eq!(dedup, ["box_opening", "milk_pouring"]);
        let methods = [
            Method::paper(),
            Method::Paper {
                ranking: Ranking::Mean,
                k: 10,
            },
            Method::PsmOnly,
            Method::Diverse,
            Method::Combined,
            Method::All,
            Method::Decode {
                task: "milk_pouring".into(),
            },
        ];
        let many = ex.run_many(&rec, &methods).unwrap();
        assert_eq!(many.len(), methods.len());
        for (m, shared) in methods.iter().zip(&many) {
            // Sharing work between methods changes nothing.
            assert_eq!(&ex.run(&rec, m).unwrap(), shared, "{}", m.name());
            for d in shared {
                let model = ex.models()[d.model];
                assert_eq!(
                    (d.task.as_str(), d.action.as_str()),
                    (&*model.task, &*model.action)
                );
                assert!(d.start <= d.end && d.end < rec.len());
                assert_eq!((d.start_s, d.end_s), (rec.t[d.start], rec.t[d.end]));
                assert!(d.phmm_score.is_finite() || d.phmm_score == f64::NEG_INFINITY);
            }
        }
        // One window per model for the single-window methods.
        for i in [0, 1, 2, 3, 4] {
            assert_eq!(many[i].len(), models.len(), "{}", methods[i].name());
        }
        // The combined score is reported where the method uses it, and only there.
        assert!(many[0].iter().all(|d| d.score.is_none() && d.accepted));
        assert!(many[4].iter().all(|d| d.score.is_some()));
        // Decoding only uses the task's models.
        assert!(many[6].iter().all(|d| d.task == "milk_pouring"));
    }

    #[test]
    fn unknown_task_short_observation_and_no_models_are_errors() {
        let (models, rec) = setup();
        let ex = Extractor::new(&models, &Cpu, PoolConfig::default()).unwrap();
        let e = ex
            .run(
                &rec,
                &Method::Decode {
                    task: "nope".into(),
                },
            )
            .unwrap_err();
        assert!(e.to_string().contains("\"nope\""), "{e}");
        let short = Recording::new(
            rec.t[..3].to_vec(),
            rec.event[..3].to_vec(),
            rec.xyz[..3].to_vec(),
            &[],
        )
        .unwrap();
        let e = ex.run(&short, &Method::Combined).unwrap_err();
        assert!(e.to_string().contains("fewer than the min length"), "{e}");
        assert!(Extractor::new(&[], &Cpu, PoolConfig::default()).is_err());
        assert!(Method::from_name("decode", 30, None).is_err());
        assert_eq!(
            Method::from_name("paper", 30, None).unwrap(),
            Method::paper()
        );
        // Open-world methods need open-world calibration: a one-line error naming the model.
        for m in [Method::Open, Method::Joint] {
            let e = ex.run(&rec, &m).unwrap_err().to_string();
            assert!(e.contains("no open-world calibration"), "{e}");
        }
        for m in [
            "paper_mean",
            "psm_only",
            "diverse",
            "combined",
            "all",
            "open",
            "joint",
        ] {
            assert_eq!(Method::from_name(m, 30, None).unwrap().name(), m);
        }
    }
}
