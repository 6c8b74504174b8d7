//! Live extraction: detections from an observation while it is being recorded, each reported
//! once it is **final** (no later sample can change it), and after the last sample exactly
//! the detections [`Extractor::run`] finds in the whole observation (same windows, same
//! scores, bit for bit: the stream runs the same steps on the same numbers).
//!
//! Samples come in chunks of any size ([`LiveExtractor::push`]). Windows are grouped by start
//! into blocks of `block_starts` samples as offline (`pool::stream`); a block is scored
//! (`pool::score_chunk`) as soon as the observation reaches the model's maximum length past
//! its end, so every window starting in it exists, and then handed to the method:
//!
//! - `all`: a window is taken greedily by score unless it overlaps a taken one
//!   (`combine::occurrences`). It is final once every window that could overlap it has been
//!   scored (it ends before the next block's first start) and every better window
//!   overlapping it is final (`Greedy`).
//! - `open`: the same rule twice, for each model's candidates and then for the competition
//!   across models (`openworld::compete`); a model's best rejected window is known at the end.
//! - `decode` (`--task T`) and `joint`: the partial traceback of the exact dynamic programme
//!   (`decode::Decoder::settled`): the start of the chain every live hypothesis shares.
//!
//! The methods with one window per model over the whole observation (the paper's, `psm_only`,
//! `diverse`, `combined`) cannot answer before the end and are refused.
//!
//! The guess (`provisional`) also reads the grid windows of the blocks not yet complete whose
//! ends are in (for the decoders also their refinement), scored speculatively and kept apart
//! from the stream's state (`Guess`), and joint decoding's guess holds the chain in progress
//! (`Decoder::guess`), so it holds an occurrence soon after it ends while the finals stay
//! offline's.
//!
//! Two things offline extraction reads from the whole observation a stream cannot know, so a
//! stream fixes them and `Extractor` does the same when asked: the PSM proposals are each
//! block's own (`PoolConfig::psm_per_block`) and joint decoding's gap cost counts samples of a
//! given period (`Extractor::with_period`).
//!
//! [`LiveExtractor`] borrows its models and backend; [`OwnedLiveExtractor`] owns them (for a
//! caller that cannot hold a borrow, as a Python object cannot). Both hand the same private
//! state (`Live`) the extractor it was made with, so there is one implementation.
//!
//! **Memory** is the models, the samples of the current block and its lookahead, the windows
//! not yet final, the decoder's live chains and the sample times those can still read
//! (`Times`): bounded by the block where detections become final, not by the observation's
//! length.

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::extract::background::BackgroundScorer;
use crate::extract::decode::Decoder;
use crate::extract::openworld::{self, Evidence, JointDecoder, OpenWorld, Verified};
use crate::extract::pool::{self, Features, Held, PoolConfig, PoolTimes, Prefix};
use crate::extract::rivals;
use crate::extract::select::{self, threshold, weights, Pick};
use crate::extract::{Detection, Extractor, Method};
use crate::model::{ActionModel, Weights};
use crate::params::{Checked, ParamGuard};
use serde::Serialize;
use std::cmp::Ordering;
use std::sync::Arc;

mod greedy;
mod guess;
mod times;

pub use greedy::HasSpan;
use greedy::*;
use guess::Guess;
use times::Times;

/// A detection that became final, with the sample at which it did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Final {
    /// What was found (its fields flattened into the JSON object).
    #[serde(flatten)]
    pub detection: Detection,
    /// The sample whose arrival made it final (the last sample at the end of the stream).
    pub decided: usize,
    /// That sample's time, in seconds.
    pub decided_s: f64,
}

/// A live extractor over one stream: models, method, and the state of the observation so far.
/// It borrows its models and backend; [`OwnedLiveExtractor`] owns them (for a caller that
/// cannot hold a borrow, as a Python object cannot).
pub struct LiveExtractor<'a> {
    ex: Extractor<'a>,
    live: Live,
}

/// A stream's state without its models: every call takes the extractor it was made with (the
/// two wrappers above guarantee it), so the borrowing and the owning extractor run the same
/// code.
struct Live {
    method: Method,
    cfg: Checked<PoolConfig>,
    weights: Vec<Weights>,
    /// Samples a block needs past its last start (the longest window).
    lookahead: usize,
    /// The samples' times a detection not yet final can still read.
    times: Times,
    /// Samples from `prefix`'s origin on (the next block's first start).
    event: Vec<bool>,
    xyz: Vec<[f64; 3]>,
    prefix: Prefix,
    /// The first start of the next block to score.
    next: usize,
    state: State,
    pool_times: PoolTimes,
    finished: bool,
    /// Windows of the blocks not yet scored whose ends are in, scored for the guess only.
    guess: Guess,
}

enum State {
    All(Vec<Greedy<Pick>>),
    Task {
        first: usize,
        decoder: Decoder<Pick>,
        emitted: usize,
    },
    Open {
        evidence: Evidence,
        /// Per model, its candidates (`openworld::candidates`), verified.
        candidates: Vec<Greedy<Verified>>,
        /// The accepted candidates of every model in competition.
        compete: Greedy<Verified>,
        /// Per model, its best rejected candidate (with its detection, built when it became
        /// the best, so its times need not be held), and whether any of its candidates was
        /// kept.
        rejected: Vec<Option<(Verified, Detection)>>,
        kept: Vec<bool>,
    },
    Joint {
        evidence: Evidence,
        keep: usize,
        decoder: JointDecoder,
        emitted: usize,
    },
}

impl<'a> LiveExtractor<'a> {
    /// A stream extracting `method` with `ex`'s models and pool settings, except that PSM
    /// proposals are per block (`psm_per_block`, `pool::PSM_PER_BLOCK` unless set). `period`
    /// is the sample period in seconds joint decoding's gap cost counts with (the
    /// recording's mean step offline: `Extractor::with_period` gives the offline twin).
    pub fn new(ex: Extractor<'a>, method: Method, period: f64) -> Result<LiveExtractor<'a>> {
        let live = Live::new(&ex, method, period)?;
        Ok(LiveExtractor { ex, live })
    }

    /// The models, in the order [`Detection::model`] indexes.
    pub fn models(&self) -> &[&'a ActionModel] {
        self.ex.models()
    }

    /// The method the stream runs.
    pub fn method(&self) -> &Method {
        &self.live.method
    }

    /// Samples pushed so far.
    pub fn len(&self) -> usize {
        self.live.times.len()
    }

    /// Whether no sample has been pushed yet.
    pub fn is_empty(&self) -> bool {
        self.live.times.len() == 0
    }

    /// Where the scoring time went (`pool::PoolTimes`).
    pub fn times(&self) -> &PoolTimes {
        &self.live.pool_times
    }

    /// Windows held that are not final yet (the status line's open hypotheses).
    pub fn open_hypotheses(&self) -> usize {
        self.live.open_hypotheses()
    }

    /// Sample times held: those a detection not yet final, or a later one, can still read
    /// (what of the stream's memory grows with its length while nothing becomes final).
    pub fn times_held(&self) -> usize {
        self.live.times.held.len()
    }

    /// Append samples (`t`, `event`, `xyz`: one entry per sample, the recording's contract:
    /// finite, strictly increasing times after the last sample pushed) and return the
    /// detections that became final. A defect refuses the whole chunk, naming the field and
    /// the sample (counted from the stream's first), and leaves the stream as it was.
    pub fn push(&mut self, t: &[f64], event: &[bool], xyz: &[[f64; 3]]) -> Result<Vec<Final>> {
        self.live.push(&self.ex, t, event, xyz)
    }

    /// The end of the stream: every detection not yet final, then nothing more can be pushed.
    /// After it, the detections of `push` and `finish` together are [`Extractor::run`]'s on
    /// the whole observation (with `psm_per_block` and the period set alike).
    pub fn finish(&mut self) -> Result<Vec<Final>> {
        self.live.finish(&self.ex)
    }

    /// The current best guess for what is not final yet: what the method would answer if the
    /// observation ended at the latest sample, from the blocks scored and, speculatively, the
    /// grid windows of the blocks not yet complete that end by the latest sample (for task
    /// and joint decoding also their refinement windows; joint decoding adds the chain in
    /// progress, `Decoder::guess`), marked by the caller as provisional. Those windows are
    /// scored once, at the first call after their end, and kept for the guess only: no final
    /// detection changes (`Guess`).
    pub fn provisional(&mut self) -> Result<Vec<Detection>> {
        self.live.provisional(&self.ex)
    }

    /// Joint decoding's guess credits a chain in progress with the bonus of up to `credit`
    /// more chained transitions (`decode::GUESS_CREDIT` unless set; `Decoder::guess`); other
    /// methods have no chain bonus. No final detection reads it.
    pub fn set_guess_credit(&mut self, credit: f64) -> Result<()> {
        self.live.set_guess_credit(credit)
    }
}

/// A [`LiveExtractor`] that owns its models and backend, for a caller that cannot hold a
/// borrow (a Python object). It keeps the models and pool settings and lends an [`Extractor`]
/// over them to each call; `Extractor::new` orders the same models the same way every time,
/// so every call sees the extractor the stream was made with, and the detections are a
/// `LiveExtractor`'s over the same models.
pub struct OwnedLiveExtractor {
    models: Arc<[ActionModel]>,
    backend: Arc<dyn Backend>,
    pool: Checked<PoolConfig>,
    live: Live,
}

/// The extractor an owned stream lends its calls (from parts, so the stream's state can be
/// borrowed mutably beside it).
fn lend<'m>(
    models: &'m [ActionModel],
    backend: &'m dyn Backend,
    pool: &Checked<PoolConfig>,
) -> Result<Extractor<'m>> {
    Extractor::checked(models, backend, pool.clone())
}

impl OwnedLiveExtractor {
    /// As [`LiveExtractor::new`] with `Extractor::new(models, backend, pool)`.
    pub fn new(
        models: impl Into<Arc<[ActionModel]>>,
        backend: Arc<dyn Backend>,
        pool: PoolConfig,
        method: Method,
        period: f64,
    ) -> Result<OwnedLiveExtractor> {
        let models = models.into();
        let pool = pool.check()?;
        let live = Live::new(&lend(&models, &*backend, &pool)?, method, period)?;
        Ok(OwnedLiveExtractor {
            models,
            backend,
            pool,
            live,
        })
    }

    /// The models in the order [`Detection::model`] indexes (`Extractor::models`).
    pub fn models(&self) -> Result<Vec<&ActionModel>> {
        Ok(lend(&self.models, &*self.backend, &self.pool)?
            .models()
            .to_vec())
    }

    /// The method the stream runs.
    pub fn method(&self) -> &Method {
        &self.live.method
    }

    /// Samples pushed so far.
    pub fn len(&self) -> usize {
        self.live.times.len()
    }

    /// Whether no sample has been pushed yet.
    pub fn is_empty(&self) -> bool {
        self.live.times.len() == 0
    }

    /// Windows held that are not final yet.
    pub fn open_hypotheses(&self) -> usize {
        self.live.open_hypotheses()
    }

    /// [`LiveExtractor::push`].
    pub fn push(&mut self, t: &[f64], event: &[bool], xyz: &[[f64; 3]]) -> Result<Vec<Final>> {
        let ex = lend(&self.models, &*self.backend, &self.pool)?;
        self.live.push(&ex, t, event, xyz)
    }

    /// [`LiveExtractor::finish`].
    pub fn finish(&mut self) -> Result<Vec<Final>> {
        let ex = lend(&self.models, &*self.backend, &self.pool)?;
        self.live.finish(&ex)
    }

    /// [`LiveExtractor::provisional`].
    pub fn provisional(&mut self) -> Result<Vec<Detection>> {
        let ex = lend(&self.models, &*self.backend, &self.pool)?;
        self.live.provisional(&ex)
    }

    /// [`LiveExtractor::set_guess_credit`].
    pub fn set_guess_credit(&mut self, credit: f64) -> Result<()> {
        self.live.set_guess_credit(credit)
    }
}

impl Live {
    fn new(ex: &Extractor, method: Method, period: f64) -> Result<Live> {
        let mut cfg = ex.pool_config().clone().into_inner();
        cfg.psm_per_block.get_or_insert(pool::PSM_PER_BLOCK);
        let cfg = cfg.check()?;
        let tile = crate::backend::search::TILE_STARTS;
        if !cfg.block_starts.is_multiple_of(tile) {
            return Err(Error::invalid(
                "block_starts",
                format!(
                    "must be a multiple of {tile} for a stream, found {}",
                    cfg.block_starts
                ),
            ));
        }
        if !(period.is_finite() && period > 0.0) {
            return Err(Error::invalid(
                "period",
                format!("must be a positive number of seconds, found {period}"),
            ));
        }
        let models = ex.models();
        if models.iter().any(|m| m.channels.is_some()) {
            return Err(Error::usage(
                "models with event channels cannot extract from a stream (it has only `event`)",
            ));
        }
        // Normalised acceptance (`extract::norm`) reads the whole observation's candidates.
        let normed = |m: &&&ActionModel| {
            m.calibration.as_ref().is_some_and(|c| {
                c.norm_threshold.is_some() || c.open_world.as_ref().is_some_and(|o| o.score_norm)
            })
        };
        if let Some(m) = models.iter().find(normed) {
            return Err(Error::usage(format!(
                "model {}/{} normalises its scores over the whole observation (train                  --score-norm): a stream cannot; run `extract` on the recorded file",
                m.task, m.action
            )));
        }
        let n = models.len();
        let state = match &method {
            Method::All => State::All((0..n).map(|_| Greedy::default()).collect()),
            Method::Decode { task } => {
                let r = ex.task_range(task)?;
                let grammar = select::grammar(&models[r.clone()]);
                State::Task {
                    first: r.start,
                    decoder: Decoder::new(usize::MAX, r.len(), grammar),
                    emitted: 0,
                }
            }
            Method::Open => {
                // Models without open-world calibration are refused now, not at the first
                // block.
                ex.open_worlds()?;
                State::Open {
                    evidence: Evidence::streaming(BackgroundScorer::empty(), n),
                    candidates: (0..n).map(|_| Greedy::default()).collect(),
                    compete: Greedy::default(),
                    rejected: vec![None; n],
                    kept: vec![false; n],
                }
            }
            Method::Joint => {
                let open = ex.open_worlds()?;
                let grammar = openworld::joint_grammar(&open, period);
                let decoder =
                    JointDecoder::new(usize::MAX, models, &open, &ex.task_sizes(), grammar);
                State::Joint {
                    keep: openworld::joint_keep(&open),
                    evidence: Evidence::streaming(BackgroundScorer::empty(), n),
                    decoder,
                    emitted: 0,
                }
            }
            other => {
                return Err(Error::usage(format!(
                    "method {} answers one window per model for the whole observation: it \
                     cannot extract from a stream (all, decode, open, joint can)",
                    other.name()
                )))
            }
        };
        Ok(Live {
            weights: models.iter().map(|m| weights(m)).collect(),
            lookahead: pool::longest(models),
            method,
            cfg,
            times: Times::default(),
            event: Vec::new(),
            xyz: Vec::new(),
            prefix: Prefix::empty(),
            next: 0,
            state,
            pool_times: PoolTimes::default(),
            finished: false,
            guess: Guess::new(n),
        })
    }

    fn set_guess_credit(&mut self, credit: f64) -> Result<()> {
        if !(credit.is_finite() && credit >= 0.0) {
            return Err(Error::usage(format!(
                "guess credit must be a finite number of transitions >= 0, found {credit}"
            )));
        }
        if let State::Joint { decoder, .. } = &mut self.state {
            decoder.set_guess_credit(credit);
        }
        Ok(())
    }

    fn open_hypotheses(&self) -> usize {
        match &self.state {
            State::All(g) => g.iter().map(|g| g.pending.len()).sum(),
            State::Task { decoder, .. } => decoder.pending(),
            State::Open {
                candidates,
                compete,
                ..
            } => candidates.iter().map(|g| g.pending.len()).sum::<usize>() + compete.pending.len(),
            State::Joint { decoder, .. } => decoder.pending(),
        }
    }

    fn push(
        &mut self,
        ex: &Extractor,
        t: &[f64],
        event: &[bool],
        xyz: &[[f64; 3]],
    ) -> Result<Vec<Final>> {
        if self.finished {
            return Err(Error::usage("the stream has finished"));
        }
        self.check(t, event, xyz)?;
        for k in 0..t.len() {
            self.times.push(t[k]);
            self.event.push(event[k]);
            self.xyz.push(xyz[k]);
            self.prefix.push(event[k], xyz[k]);
            self.scorer_push(xyz[k]);
        }
        let mut out = Vec::new();
        let block = self.cfg.block_starts;
        while self.next + block + self.lookahead <= self.times.len() {
            let starts = self.next..self.next + block;
            // The sample that completed the block.
            let decided = starts.end + self.lookahead - 1;
            self.block(ex, starts, self.times.len(), decided, &mut out)?;
        }
        Ok(out)
    }

    fn finish(&mut self, ex: &Extractor) -> Result<Vec<Final>> {
        if self.finished {
            return Ok(Vec::new());
        }
        let t = self.times.len();
        if let Some(m) = ex.models().iter().find(|m| m.min_len > t) {
            return Err(Error::usage(format!(
                "the observation has {t} samples, fewer than the min length {} of {}/{}",
                m.min_len, m.task, m.action
            )));
        }
        self.finished = true;
        let decided = t - 1;
        let mut out = Vec::new();
        while self.next < t {
            let starts = self.next..(self.next + self.cfg.block_starts).min(t);
            self.block(ex, starts, t, decided, &mut out)?;
        }
        let times = &self.times;
        let fin = |detection: Detection| Final {
            detection,
            decided,
            decided_s: times.at(decided),
        };
        match &mut self.state {
            State::All(greedy) => {
                for (i, g) in greedy.iter_mut().enumerate() {
                    for p in g.settle(by_score, overlap, |_| false, t) {
                        out.push(fin(times.pick(&p.features, |f, t| {
                            ex.detection_at(i, f, Some(p.score), t)
                        })));
                    }
                }
            }
            State::Task {
                first,
                decoder,
                emitted,
            } => {
                decoder.set_len(t);
                let chain = decoder.best_chain().0;
                out.extend(
                    chain[*emitted..]
                        .iter()
                        .map(|(s, p)| fin(task_detection(ex, *first + s.action, p, times))),
                );
            }
            State::Open {
                candidates,
                compete,
                rejected,
                kept,
                ..
            } => {
                for (i, g) in candidates.iter_mut().enumerate() {
                    let decided = g.settle(by_score_v, overlap_v, |_| false, t);
                    sort_candidates(decided, i, compete, rejected, |d| {
                        times.verified(d, |d, t| ex.verified_at(d, t))
                    });
                }
                for d in compete.settle(by_margin, claims, |_| false, t) {
                    kept[d.model] = true;
                    out.push(fin(times.verified(&d, |d, t| ex.verified_at(d, t))));
                }
                for (i, r) in rejected.iter().enumerate() {
                    if let (Some((_, d)), false) = (r, kept[i]) {
                        out.push(fin(d.clone()));
                    }
                }
            }
            State::Joint {
                decoder, emitted, ..
            } => {
                decoder.set_len(t);
                let chain = decoder.best_chain();
                out.extend(
                    chain[*emitted..]
                        .iter()
                        .map(|d| fin(joint_detection(ex, d, times))),
                );
            }
        }
        Ok(out)
    }

    fn check(&self, t: &[f64], event: &[bool], xyz: &[[f64; 3]]) -> Result<()> {
        let base = self.times.len();
        for (field, len) in [("events", event.len()), ("xyz", xyz.len())] {
            if len != t.len() {
                return Err(Error::invalid(
                    field,
                    format!("has {len} samples, `t` has {}", t.len()),
                ));
            }
        }
        let mut prev = self.times.last;
        for (k, (&tv, p)) in t.iter().zip(xyz).enumerate() {
            let at = base + k;
            if !tv.is_finite() {
                return Err(Error::invalid(
                    "t",
                    format!("sample {at}: not finite ({tv})"),
                ));
            }
            if let Some(p) = prev.filter(|&p| tv <= p) {
                return Err(Error::invalid(
                    "t",
                    format!("sample {at}: time must be strictly increasing: {tv} after {p}"),
                ));
            }
            prev = Some(tv);
            if p.iter()
                .any(|v| !v.is_finite() || v.abs() > crate::data::recording::MAX_ABS_COORD)
            {
                return Err(Error::invalid(
                    "xyz",
                    format!("sample {at}: not finite or outside +-1e6 ({p:?})"),
                ));
            }
        }
        Ok(())
    }

    fn scorer_push(&mut self, x: [f64; 3]) {
        if let State::Open { evidence, .. } | State::Joint { evidence, .. } = &mut self.state {
            evidence.scorer_mut().push(x);
        }
    }

    /// Score the block of `starts` (the observation has `t` samples so far, every window
    /// starting there fits), hand it to the method, and drop the samples it no longer needs.
    fn block(
        &mut self,
        ex: &Extractor,
        starts: std::ops::Range<usize>,
        t: usize,
        decided: usize,
        out: &mut Vec<Final>,
    ) -> Result<()> {
        let models = ex.models();
        let backend = ex.backend();
        let held = Held {
            xyz: &self.xyz,
            event: &self.event,
            prefix: &self.prefix,
            rec: None,
        };
        let psm = pool::psm_blocks(backend, &held, models, &self.cfg, starts.clone())?;
        let chunk = pool::score_chunk(
            backend,
            &held,
            &psm,
            models,
            &self.weights,
            t,
            &self.cfg,
            starts.clone(),
            &mut self.pool_times,
        )?;
        let retain = |keep: usize| -> Result<Vec<Vec<Features>>> {
            let cfg = PoolConfig {
                keep_per_block: keep,
                ..(*self.cfg).clone()
            }
            .check()?;
            Ok(chunk
                .iter()
                .zip(models)
                .zip(&self.weights)
                .map(|((c, m), w)| pool::retain(c.clone(), w, m, &cfg))
                .collect())
        };
        // Everything not yet scored starts at `frontier` or later.
        let frontier = starts.end;
        let times = &self.times;
        let fin = |detection: Detection| Final {
            detection,
            decided,
            decided_s: times.at(decided),
        };
        let open_at = |end: usize| end >= frontier;
        let closing = self.finished;
        match &mut self.state {
            State::All(greedy) => {
                for (i, (g, c)) in greedy
                    .iter_mut()
                    .zip(retain(self.cfg.keep_per_block)?)
                    .enumerate()
                {
                    let m = models[i];
                    let (w, tau) = (self.weights[i], threshold(m));
                    g.pending.extend(
                        c.into_iter()
                            .map(|f| Pick {
                                score: pool::combined(&w, &f, m),
                                features: f,
                            })
                            .filter(|p| p.score >= tau),
                    );
                    let taken = g.settle(by_score, overlap, |p| open_at(p.features.end), frontier);
                    out.extend(taken.iter().map(|p| {
                        fin(times.pick(&p.features, |f, t| ex.detection_at(i, f, Some(p.score), t)))
                    }));
                }
            }
            State::Task {
                first,
                decoder,
                emitted,
            } => {
                let r = *first..*first + decoder.actions();
                select::feed_task(
                    decoder,
                    models,
                    &self.weights,
                    r,
                    starts.start,
                    &chunk,
                    |p| p,
                );
                decoder.advance(frontier);
                if !closing {
                    let settled = decoder.settled();
                    out.extend(
                        settled
                            .iter()
                            .skip(*emitted)
                            .map(|(s, p)| fin(task_detection(ex, *first + s.action, p, times))),
                    );
                    *emitted = (*emitted).max(settled.len());
                }
            }
            State::Open {
                evidence,
                candidates,
                compete,
                rejected,
                kept,
            } => {
                let pools = retain(self.cfg.keep_per_block)?;
                let open = ex.open_worlds()?;
                let verified = verify(backend, &held, models, &open, evidence, &pools)?;
                for (i, (g, v)) in candidates.iter_mut().zip(verified).enumerate() {
                    g.pending.extend(v);
                    let decided =
                        g.settle(by_score_v, overlap_v, |d| open_at(d.features.end), frontier);
                    sort_candidates(decided, i, compete, rejected, |d| {
                        times.verified(d, |d, t| ex.verified_at(d, t))
                    });
                }
                // A window not yet decided as a candidate may still claim an accepted one's
                // time.
                let undecided: Vec<(usize, usize)> = candidates
                    .iter()
                    .flat_map(|g| g.pending.iter().map(|d| (d.features.start, d.features.end)))
                    .collect();
                let horizon = undecided.iter().map(|w| w.0).fold(frontier, usize::min);
                let taken = compete.settle(
                    by_margin,
                    claims,
                    |d| {
                        open_at(d.features.end)
                            || undecided
                                .iter()
                                .any(|&(a, b)| a <= d.features.end && d.features.start <= b)
                    },
                    horizon,
                );
                for d in taken {
                    kept[d.model] = true;
                    out.push(fin(times.verified(&d, |d, t| ex.verified_at(d, t))));
                }
            }
            State::Joint {
                evidence,
                keep,
                decoder,
                emitted,
            } => {
                let pools = retain(*keep)?;
                let open = ex.open_worlds()?;
                let verified = verify(backend, &held, models, &open, evidence, &pools)?;
                let refs: Vec<&[Verified]> = verified.iter().map(Vec::as_slice).collect();
                decoder.push_chunk(starts.clone(), &refs);
                decoder.advance(frontier);
                if !closing {
                    let settled = decoder.settled();
                    out.extend(
                        settled
                            .iter()
                            .skip(*emitted)
                            .map(|d| fin(joint_detection(ex, d, times))),
                    );
                    *emitted = (*emitted).max(settled.len());
                }
            }
        }
        // The times a detection not yet final, or a later one, can still read.
        let horizon = match &self.state {
            State::All(greedy) => greedy
                .iter()
                .flat_map(|g| g.pending.iter().map(|p| p.features.start))
                .min(),
            State::Task {
                decoder, emitted, ..
            } => decoder.earliest_after(*emitted),
            State::Open {
                candidates,
                compete,
                ..
            } => candidates
                .iter()
                .chain(std::iter::once(compete))
                .flat_map(|g| g.pending.iter().map(|d| d.features.start))
                .min(),
            State::Joint {
                decoder, emitted, ..
            } => decoder.earliest_after(*emitted),
        };
        self.times
            .forget_before(horizon.map_or(frontier, |h| h.min(frontier)));
        // The next block needs the samples from its first start on.
        self.next = frontier;
        let cut = frontier.min(t) - self.prefix_origin();
        self.event.drain(..cut);
        self.xyz.drain(..cut);
        self.prefix.forget_before(frontier.min(t));
        if let State::Open { evidence, .. } | State::Joint { evidence, .. } = &mut self.state {
            evidence.forget_before(frontier.min(t));
        }
        Ok(())
    }

    fn prefix_origin(&self) -> usize {
        self.times.len() - self.xyz.len()
    }
}

/// Model `i`'s newly decided candidates: accepted ones go to the competition, the best
/// rejected one is remembered (`openworld::detect_with_rejected`: the first in rank order
/// among equal margins).
fn sort_candidates(
    decided: Vec<Verified>,
    i: usize,
    compete: &mut Greedy<Verified>,
    rejected: &mut [Option<(Verified, Detection)>],
    detection: impl Fn(&Verified) -> Detection,
) {
    for d in decided {
        if d.margin >= 0.0 {
            compete.pending.push(d);
        } else if rejected[i].as_ref().is_none_or(|(b, _)| {
            d.margin > b.margin || (d.margin == b.margin && by_score_v(&d, b) == Ordering::Less)
        }) {
            rejected[i] = Some((d, detection(&d)));
        }
    }
}

fn claims(a: &Verified, b: &Verified) -> bool {
    openworld::claims_same(&a.features, &b.features)
}

/// Every retained window verified, its rival values scored from the samples held.
fn verify(
    backend: &dyn crate::backend::Backend,
    held: &Held,
    models: &[&ActionModel],
    open: &[&OpenWorld],
    evidence: &mut Evidence,
    pools: &[Vec<Features>],
) -> Result<Vec<Vec<Verified>>> {
    let r = rivals::best_rival_held(backend, held, models, pools)?;
    evidence.add_rivals(pools, &r);
    Ok(openworld::verify_pools(evidence, pools, models, open))
}

fn task_detection(ex: &Extractor, model: usize, p: &Pick, t: &Times) -> Detection {
    Detection {
        // A decoded segment is part of the best explanation of the observation.
        accepted: true,
        ..t.pick(&p.features, |f, t| {
            ex.detection_at(model, f, Some(p.score), t)
        })
    }
}

fn joint_detection(ex: &Extractor, d: &Verified, t: &Times) -> Detection {
    t.verified(d, |d, t| ex.joint_at(d, t))
}

impl<'a> LiveExtractor<'a> {
    /// Feed a whole recording in chunks of `chunk` samples and finish: every final detection
    /// in the order decided (a recording replayed as a stream).
    pub fn run_chunked(
        mut self,
        rec: &crate::data::recording::Recording,
        chunk: usize,
    ) -> Result<Vec<Final>> {
        let mut out = Vec::new();
        let chunk = chunk.max(1);
        let mut a = 0;
        while a < rec.len() {
            let b = (a + chunk).min(rec.len());
            out.extend(self.push(&rec.t[a..b], &rec.event[a..b], &rec.xyz[a..b])?);
            a = b;
        }
        out.extend(self.finish()?);
        Ok(out)
    }
}
