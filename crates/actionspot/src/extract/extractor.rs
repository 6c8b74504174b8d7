//! [`Extractor`]: models and a backend, ready to run any [`Method`] on any recording. The one
//! entry point over every extraction method: the CLI's `extract` and `evaluate` (its
//! ablations included), the report, live extraction and the Python package all call
//! [`Extractor::run`] / [`Extractor::run_many`], so a method means the same thing everywhere.
//!
//! `run_many` first plans the work methods share on one recording (`Shared`: one PSM search
//! and forward pass per K for the paper's methods, one streaming pool pass for `combined`,
//! `all`, every `decode` and the open-world methods, one scoring of the open-world evidence),
//! then answers each method with one small function over it.

use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::{Error, Result};
use crate::extract::adapt::{AdaptOptions, Adaptation, FirstPass};
use crate::extract::detection::Detection;
use crate::extract::method::Method;
use crate::extract::openworld::{self, Evidence, OpenWorld, Verified};
use crate::extract::paper::{extract, pick, ExtractOptions, ModelResult, Ranking, Scored};
use crate::extract::pool::{Features, PoolConfig, PoolTimes};
use crate::extract::select::{self, threshold, Scan};
use crate::model::ActionModel;
use crate::params::{Checked, ParamGuard};
use crate::progress::Progress;
use std::collections::BTreeMap;
use std::ops::Range;

/// Models and backend, ready to extract from any number of recordings.
pub struct Extractor<'a> {
    /// Grouped by task, each task's actions in task order (so a task is a range, as task
    /// decoding needs).
    models: Vec<&'a ActionModel>,
    /// For each of `models`, its place in the order they were given (`with_open_worlds`).
    given: Vec<usize>,
    backend: &'a dyn Backend,
    pool: Checked<PoolConfig>,
    /// Overrides of the models' length bounds for the paper's search.
    lengths: (Option<usize>, Option<usize>),
    /// Seconds per sample of joint decoding's gap cost (None: the recording's mean step).
    period: Option<f64>,
    /// Open-world calibrations given beside the models (`evaluate`, which fits them after
    /// the models), with and without the background model; None: the models' own.
    open: Option<Vec<[&'a OpenWorld; 2]>>,
    /// Hears the streaming pool pass (`with_progress`).
    progress: Progress,
    /// Adapt to each observation before extracting (`extract::adapt`); None: one pass.
    adapt: Option<AdaptOptions>,
}

/// Where [`Extractor::time_pass`] spent its time.
#[derive(Clone, Debug, Default)]
pub struct PassTimes {
    /// The streaming pool pass, stage by stage.
    pub pool: PoolTimes,
    /// Task decoding (inside the pass), each model's best window and every occurrence.
    pub decoding_s: f64,
}

/// The work several methods share on one recording, done once (`Extractor::plan`).
struct Shared<'a> {
    /// The paper's search and forward pass, per K.
    paper: BTreeMap<usize, Vec<ModelResult>>,
    /// The streaming pool pass (`select::scan_keeping`), with task decoding's chains.
    scan: Option<Scan>,
    /// The open-world evidence (background, rivals) over the scan's widest pools.
    evidence: Option<Evidence>,
    /// Joint decoding's retained windows per block (`OpenWorld::joint_keep`).
    joint_keep: Option<usize>,
    /// The verifiers of the open-world methods, with the background model.
    open: Vec<&'a OpenWorld>,
}

impl Shared<'_> {
    fn scan(&self) -> &Scan {
        self.scan
            .as_ref()
            .expect("planned: every pool method scans")
    }

    fn evidence(&self) -> &Evidence {
        self.evidence
            .as_ref()
            .expect("planned: every open-world method scores evidence")
    }
}

impl<'a> Extractor<'a> {
    /// An extractor over `models` (any tasks, in any order).
    pub fn new(
        models: impl IntoIterator<Item = &'a ActionModel>,
        backend: &'a dyn Backend,
        pool: PoolConfig,
    ) -> Result<Extractor<'a>> {
        Extractor::checked(models, backend, pool.check()?)
    }

    /// [`Extractor::new`] with pool settings already checked.
    pub(crate) fn checked(
        models: impl IntoIterator<Item = &'a ActionModel>,
        backend: &'a dyn Backend,
        pool: Checked<PoolConfig>,
    ) -> Result<Extractor<'a>> {
        let mut refs: Vec<(usize, &ActionModel)> = models.into_iter().enumerate().collect();
        if refs.is_empty() {
            return Err(Error::usage("no models to extract with"));
        }
        refs.sort_by(|(_, a), (_, b)| {
            a.task
                .cmp(&b.task)
                .then(order(a).cmp(&order(b)))
                .then(a.action.cmp(&b.action))
        });
        Ok(Extractor {
            given: refs.iter().map(|r| r.0).collect(),
            models: refs.into_iter().map(|r| r.1).collect(),
            backend,
            pool,
            lengths: (None, None),
            period: None,
            open: None,
            progress: Progress::default(),
            adapt: None,
        })
    }

    /// Adapt to each observation (`extract::adapt`): a first pass, an [`Adaptation`] from its
    /// segments, then every method on the mapped observation with the moved duration priors.
    pub fn with_adapt(mut self, adapt: Option<AdaptOptions>) -> Self {
        self.adapt = adapt;
        self
    }

    /// The adaptation `with_adapt` would apply to `rec` (the identity without it), estimated
    /// from [`Extractor::first_pass`]'s segments.
    pub fn adaptation(&self, rec: &Recording) -> Result<Adaptation> {
        let Some(opts) = &self.adapt else {
            return Ok(Adaptation::identity());
        };
        let segments = self.first_pass(rec, opts)?;
        Ok(Adaptation::estimate(&self.models, rec, &segments, opts))
    }

    /// The segments an adaptation under `opts` is estimated from (`adapt::FirstPass`): with
    /// [`FirstPass::Verified`] and every model's open-world calibration, the windows `open`
    /// accepts; otherwise every window `all` accepts and each model's best window
    /// (`combined`), once each, under duration priors widened (`adapt::first_pass_model`).
    pub fn first_pass(&self, rec: &Recording, opts: &AdaptOptions) -> Result<Vec<Detection>> {
        self.check_lengths(rec)?;
        let calibrated = (0..self.models.len()).all(|i| self.open_world(i).is_some());
        if calibrated && opts.first_pass == FirstPass::Verified {
            let open = self.run_once(rec, &[Method::Open])?.remove(0);
            return Ok(open.into_iter().filter(|d| d.accepted).collect());
        }
        let wide: Vec<ActionModel> = self
            .models
            .iter()
            .map(|m| crate::extract::adapt::first_pass_model(m))
            .collect();
        let mut segments: Vec<Detection> = self
            .over(wide.iter().collect())
            .run_once(rec, &[Method::Combined, Method::All])?
            .into_iter()
            .flatten()
            .collect();
        segments.sort_by_key(|d| (d.model, d.start, d.end));
        segments.dedup_by_key(|d| (d.model, d.start, d.end));
        Ok(segments)
    }

    /// This extractor over other models in the same order (the adapted ones), one pass.
    fn over<'b>(&self, models: Vec<&'b ActionModel>) -> Extractor<'b>
    where
        'a: 'b,
    {
        Extractor {
            models,
            given: self.given.clone(),
            backend: self.backend,
            pool: self.pool.clone(),
            lengths: self.lengths,
            period: self.period,
            open: self.open.clone(),
            progress: self.progress.clone(),
            adapt: None,
        }
    }

    /// Open-world calibrations fitted beside the models instead of the models' own:
    /// `open[i]` for the i-th model given to [`Extractor::new`], with the background model
    /// and without it (`Method::Verified { background: false }`). `evaluate` fits them after
    /// training, on the training recordings only.
    pub fn with_open_worlds(mut self, open: &'a [[OpenWorld; 2]]) -> Result<Self> {
        if open.len() != self.models.len() {
            return Err(Error::usage(format!(
                "{} open-world calibrations for {} models",
                open.len(),
                self.models.len()
            )));
        }
        self.open = Some(
            self.given
                .iter()
                .map(|&g| [&open[g][0], &open[g][1]])
                .collect(),
        );
        Ok(self)
    }

    /// Joint decoding's gap cost per sample from this sample period instead of the
    /// recording's mean step, which a stream cannot know before its end (`live`).
    pub fn with_period(mut self, seconds: Option<f64>) -> Self {
        self.period = seconds;
        self
    }

    /// Report the streaming pool pass of each recording to `progress`: (samples of starts done,
    /// samples) after every chunk.
    pub fn with_progress(mut self, progress: Progress) -> Self {
        self.progress = progress;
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

    pub(crate) fn pool_config(&self) -> &Checked<PoolConfig> {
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

    /// One pass of the work the pool methods (`combined`, `all`, `decode`) share on `rec`, timed
    /// by stage (`bench --extraction`): the streaming pool pass with every task decoded, then
    /// each model's best window and every occurrence. It makes no detections.
    pub fn time_pass(&self, rec: &Recording) -> Result<PassTimes> {
        let mut tasks: Vec<Range<usize>> = Vec::new();
        for (i, m) in self.models.iter().enumerate() {
            match tasks.last_mut() {
                Some(r) if self.models[r.start].task == m.task => r.end = i + 1,
                _ => tasks.push(i..i + 1),
            }
        }
        let scan = select::scan(self.backend, rec, &self.models, &tasks, &self.pool)?;
        let clock = std::time::Instant::now();
        let _best = select::best(&scan.pools, &self.models);
        let _all = select::all(&scan.pools, &self.models);
        Ok(PassTimes {
            decoding_s: scan.decoding_s + clock.elapsed().as_secs_f64(),
            pool: scan.times,
        })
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
        self.check_lengths(rec)?;
        if self.adapt.is_none() {
            return self.run_once(rec, methods);
        }
        let a = self.adaptation(rec)?;
        if a.is_identity() {
            return self.run_once(rec, methods);
        }
        let models: Vec<ActionModel> = self.models.iter().map(|m| a.apply_model(m)).collect();
        self.over(models.iter().collect())
            .run_once(&a.apply_recording(rec), methods)
    }

    /// Every model's shortest window fits in `rec`.
    fn check_lengths(&self, rec: &Recording) -> Result<()> {
        if let Some(m) = self.models.iter().find(|m| m.min_len > rec.len()) {
            return Err(Error::usage(format!(
                "the observation has {} samples, fewer than the min length {} of {}/{}",
                rec.len(),
                m.min_len,
                m.task,
                m.action
            )));
        }
        Ok(())
    }

    /// One pass of every method on `rec`, sharing the work they have in common.
    fn run_once(&self, rec: &Recording, methods: &[Method]) -> Result<Vec<Vec<Detection>>> {
        if let [Method::Joint] = methods {
            if let Some(found) = self.joint_streamed(rec)? {
                found.iter().try_for_each(Detection::check_finite)?;
                return Ok(vec![found]);
            }
        }
        let shared = self.plan(rec, methods)?;
        let mut decoded = 0;
        let found: Vec<Vec<Detection>> = methods
            .iter()
            .map(|method| {
                Ok(match method {
                    Method::Paper { ranking, k } => {
                        self.paper_detections(rec, &shared.paper[k], |c| pick(c, *ranking))
                    }
                    Method::PsmOnly => {
                        let any = shared.paper.values().next().map_or(&[][..], |r| &r[..]);
                        self.paper_detections(rec, any, |c| (!c.is_empty()).then_some(0))
                    }
                    Method::Diverse => self.diverse(rec)?,
                    Method::Combined => self.combined(rec, &shared),
                    Method::All => self.all(rec, &shared),
                    Method::Decode { .. } => {
                        decoded += 1;
                        self.decode(rec, &shared, decoded - 1)
                    }
                    Method::AllCompete => self.all_compete(rec, &shared),
                    Method::Verified { background } => {
                        self.verified_only(rec, &shared, *background)?
                    }
                    Method::Open => self.open(rec, &shared),
                    Method::Joint => self.joint(rec, &shared)?,
                })
            })
            .collect::<Result<_>>()?;
        found
            .iter()
            .flatten()
            .try_for_each(Detection::check_finite)?;
        Ok(found)
    }

    /// The work `methods` share on `rec`, each piece done once and only when one needs it.
    fn plan(&self, rec: &Recording, methods: &[Method]) -> Result<Shared<'a>> {
        let ranges: Vec<Range<usize>> = methods
            .iter()
            .filter_map(|m| match m {
                Method::Decode { task } => Some(self.task_range(task)),
                _ => None,
            })
            .collect::<Result<_>>()?;
        // The paper's methods: one search and forward pass per distinct K; the best PSM
        // window is the first of any K's list.
        let mut ks: Vec<usize> = methods
            .iter()
            .filter_map(|m| match m {
                Method::Paper { k, .. } => Some(*k),
                _ => None,
            })
            .collect();
        if ks.is_empty() && methods.contains(&Method::PsmOnly) {
            ks.push(1);
        }
        let mut paper = BTreeMap::new();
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
        let open_world = methods
            .iter()
            .any(|m| matches!(m, Method::Open | Method::Joint | Method::Verified { .. }));
        let open = if open_world {
            self.open_worlds()?
        } else {
            Vec::new()
        };
        // Joint decoding retains what its calibration chose.
        let joint_keep = methods
            .contains(&Method::Joint)
            .then(|| openworld::joint_keep(&open));
        let scan = if methods
            .iter()
            .any(|m| !m.one_per_model() || *m == Method::Combined)
        {
            Some(select::scan_keeping(
                self.backend,
                rec,
                &self.models,
                &ranges,
                &self.pool,
                joint_keep,
                &self.progress,
            )?)
        } else {
            None
        };
        let verifies = methods
            .iter()
            .any(|m| matches!(m, Method::Open | Method::Joint | Method::Verified { .. }));
        let evidence = match &scan {
            Some(scan) if verifies => {
                let mut e = Evidence::score(self.backend, rec, &self.models, scan.widest())?;
                // `score_norm`: the verifier's features over this observation's candidates.
                if open.iter().any(|o| o.score_norm) {
                    let norms = openworld::feature_norms(&e, &scan.pools, &self.models, &open);
                    e.set_norms(norms);
                }
                Some(e)
            }
            _ => None,
        };
        Ok(Shared {
            paper,
            scan,
            evidence,
            joint_keep,
            open,
        })
    }

    /// `diverse`: its own NMS-diverse pool, best by the raw log-likelihood.
    fn diverse(&self, rec: &Recording) -> Result<Vec<Detection>> {
        Ok(
            select::diverse(self.backend, rec, &self.models, &self.pool)?
                .into_iter()
                .enumerate()
                .filter_map(|(i, f)| f.map(|f| self.detection_at(i, &f, None, &rec.t)))
                .collect(),
        )
    }

    /// `combined`: each model's best window by the calibrated score, accepted or not.
    fn combined(&self, rec: &Recording, shared: &Shared) -> Vec<Detection> {
        select::best(&shared.scan().pools, &self.models)
            .into_iter()
            .enumerate()
            .filter_map(|(i, d)| {
                d.map(|d| self.detection_at(i, &d.features, Some(d.score), &rec.t))
            })
            .collect()
    }

    /// `all`: every non-overlapping window above its model's threshold.
    fn all(&self, rec: &Recording, shared: &Shared) -> Vec<Detection> {
        select::all_margins(&shared.scan().pools, &self.models)
            .into_iter()
            .enumerate()
            .flat_map(|(i, ds)| {
                // A normalised threshold's margin is in its own units (`all_margins`).
                let normed = self.models[i]
                    .calibration
                    .as_ref()
                    .is_some_and(|c| c.norm_threshold.is_some());
                ds.into_iter()
                    .map(|(d, margin)| {
                        let det = self.detection_at(i, &d.features, Some(d.score), &rec.t);
                        if normed {
                            Detection {
                                margin: Some(margin),
                                accepted: true,
                                ..det
                            }
                        } else {
                            det
                        }
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    /// `decode`: the `nth` task decoding's chain; a decoded segment is part of the best
    /// explanation of the observation, so accepted whatever its own margin.
    fn decode(&self, rec: &Recording, shared: &Shared, nth: usize) -> Vec<Detection> {
        let mut v: Vec<Detection> = shared.scan().chains[nth]
            .iter()
            .map(|(i, d)| Detection {
                accepted: true,
                ..self.detection_at(*i, &d.features, Some(d.score), &rec.t)
            })
            .collect();
        v.sort_by_key(|d| (d.model, d.start));
        v
    }

    /// `all_compete`: `all`'s windows competing across models for shared time on the margin
    /// (score - threshold) scaled by the model's calibrated spread (`decode_value`).
    fn all_compete(&self, rec: &Recording, shared: &Shared) -> Vec<Detection> {
        let models = &self.models;
        let margins: Vec<Verified> = select::all(&shared.scan().pools, models)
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
                    margin: (d.score - threshold(m)) * scale,
                })
            })
            .collect();
        let mut v: Vec<Detection> = openworld::compete(margins)
            .iter()
            .map(|d| Detection {
                accepted: true,
                ..self.verified_at(d, &rec.t)
            })
            .collect();
        v.sort_by_key(|d| (d.model, d.start));
        v
    }

    /// `verified` / `verified_nobg`: the verifier's accepted candidates of every model,
    /// without competition across models.
    fn verified_only(
        &self,
        rec: &Recording,
        shared: &Shared,
        background: bool,
    ) -> Result<Vec<Detection>> {
        let open: Vec<&OpenWorld> = if background {
            shared.open.clone()
        } else {
            self.open
                .as_ref()
                .ok_or_else(|| {
                    Error::usage(
                        "method verified_nobg needs the verifiers fitted without the background \
                         model, which only `evaluate` fits",
                    )
                })?
                .iter()
                .map(|o| o[1])
                .collect()
        };
        let kept = openworld::detect(
            shared.evidence(),
            &shared.scan().pools,
            &self.models,
            &open,
            false,
        );
        let mut v: Vec<Detection> = kept.iter().map(|d| self.verified_at(d, &rec.t)).collect();
        v.sort_by_key(|d| (d.model, d.start));
        Ok(v)
    }

    /// `open`: the verifier's accepted candidates competing across models, and each model's
    /// best rejected candidate when none of its own was kept (`accepted: false`).
    fn open(&self, rec: &Recording, shared: &Shared) -> Vec<Detection> {
        let (kept, rejected) = openworld::detect_with_rejected(
            shared.evidence(),
            &shared.scan().pools,
            &self.models,
            &shared.open,
        );
        let mut v: Vec<Detection> = kept
            .iter()
            .chain(&rejected)
            .map(|d| self.verified_at(d, &rec.t))
            .collect();
        v.sort_by_key(|d| (d.model, d.start));
        v
    }

    /// `joint`: the exact joint decoding of the observation over the retained windows.
    fn joint(&self, rec: &Recording, shared: &Shared) -> Result<Vec<Detection>> {
        let keep = shared.joint_keep.expect("planned for joint");
        let pools = shared.scan().pools_at(keep, &self.models, &self.pool)?;
        let chunk = self.pool.block_starts.max(1) * self.pool.chunk_blocks.max(1);
        let chain = openworld::decode_pools(
            rec.len(),
            self.period(rec),
            shared.evidence(),
            &pools,
            &self.models,
            &shared.open,
            &self.task_sizes(),
            chunk,
        );
        let mut v: Vec<Detection> = chain.iter().map(|d| self.joint_at(d, &rec.t)).collect();
        v.sort_by_key(|d| (d.model, d.start));
        Ok(v)
    }

    /// `joint` when it is the only method: decoded in the pool pass itself
    /// (`openworld::decode_stream`), so memory follows a chunk, not the observation; the same
    /// detections as the planned path. None for normalised verifiers, which read the whole
    /// observation's candidates first.
    fn joint_streamed(&self, rec: &Recording) -> Result<Option<Vec<Detection>>> {
        let open = self.open_worlds()?;
        if open.iter().any(|o| o.score_norm) {
            return Ok(None);
        }
        let chain = openworld::decode_stream(
            self.backend,
            rec,
            self.period(rec),
            &self.models,
            &open,
            &self.task_sizes(),
            &self.pool,
            openworld::joint_keep(&open),
            &self.progress,
        )?;
        let mut v: Vec<Detection> = chain.iter().map(|d| self.joint_at(d, &rec.t)).collect();
        v.sort_by_key(|d| (d.model, d.start));
        Ok(Some(v))
    }

    /// Every model's open-world calibration (given beside the models, else the model's own),
    /// or an error naming the first model without one.
    pub(crate) fn open_worlds(&self) -> Result<Vec<&'a OpenWorld>> {
        (0..self.models.len())
            .map(|i| {
                self.open_world(i).ok_or_else(|| {
                    let m = self.models[i];
                    Error::usage(format!(
                        "model {}/{} has no open-world calibration (train models of several \
                         tasks together: `actionspot train DATASET`)",
                        m.task, m.action
                    ))
                })
            })
            .collect()
    }

    /// Model i's open-world calibration with the background model, if it has one.
    fn open_world(&self, i: usize) -> Option<&'a OpenWorld> {
        match &self.open {
            Some(open) => Some(open[i][0]),
            None => self.models[i]
                .calibration
                .as_ref()
                .and_then(|c| c.open_world.as_ref()),
        }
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

    /// A verified window as a detection (`t`: the observation's times): margin in verifier
    /// log-odds over the acceptance level.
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
        let open = self.open_world(d.model);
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

    /// The paper's methods' detections: `choose` picks each model's window among its K.
    fn paper_detections(
        &self,
        rec: &Recording,
        results: &[ModelResult],
        choose: impl Fn(&[Scored]) -> Option<usize>,
    ) -> Vec<Detection> {
        results
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                choose(&r.candidates).map(|j| {
                    let c = &r.candidates[j];
                    let f = Features {
                        start: c.start,
                        end: c.end,
                        psm: c.psm_score,
                        phmm_raw: c.phmm_score,
                        phmm_mean: c.phmm_mean,
                        log_prior: 0.0,
                        channels: 0.0,
                    };
                    // The paper's search scores no event channels.
                    Detection {
                        channel_score: None,
                        ..self.detection_at(i, &f, None, &rec.t)
                    }
                })
            })
            .collect()
    }

    /// The one constructor of a detection: window `f` of model i with its calibrated
    /// `score` (None for the methods without one), `t` the observation's times. Every
    /// method's detection starts here and sets what is its own (margin, acceptance).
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
    use crate::extract::paper::Ranking;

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
            "paper_raw",
            "paper_mean",
            "psm_only",
            "diverse",
            "combined",
            "all",
            "open",
            "joint",
            "all_compete",
            "verified",
            "verified_nobg",
        ] {
            assert_eq!(Method::from_name(m, 30, None).unwrap().name(), m);
        }
        assert!(Method::from_name("nope", 30, None).is_err());
        // The ablation without the background model needs evaluate's second verifier.
        let e = ex
            .run(&rec, &Method::Verified { background: false })
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no open-world calibration") || e.contains("only `evaluate`"),
            "{e}"
        );
        // Calibrations given beside the models must be one per model.
        let ex2 = Extractor::new(&models, &Cpu, PoolConfig::default()).unwrap();
        assert!(ex2.with_open_worlds(&[]).is_err());
    }
}
