//! Two-stage extraction (Section 3.1): the PSM proposes the best K subsequences, the PHMM
//! rescores them, the best one is the action.
//!
//! The paper ranks the second stage by the raw forward log-likelihood. That favours short
//! windows (every extra sample adds a negative term), so we also offer the mean log-likelihood
//! per sample; `evaluate` measures both, and docs/extraction.md ("Reading the results table")
//! says which one is the default and why.

use crate::backend::search::{Candidate, SearchSpec};
use crate::backend::{Backend, Window};
use crate::data::recording::Recording;
use crate::error::Result;
use crate::model::phmm::theta_of;
use crate::model::ActionModel;
use serde::Serialize;

/// How the second stage ranks the K PSM windows by the PHMM.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Ranking {
    /// ln P(window), the paper's criterion.
    Raw,
    /// ln P(window) / window length.
    Mean,
}

impl std::str::FromStr for Ranking {
    type Err = crate::error::Error;

    /// The names the CLI's `--ranking` and Python's `ranking=` take.
    fn from_str(s: &str) -> crate::error::Result<Self> {
        match s {
            "raw" => Ok(Ranking::Raw),
            "mean" => Ok(Ranking::Mean),
            o => Err(crate::error::Error::usage(format!(
                "unknown ranking {o:?} (raw, mean)"
            ))),
        }
    }
}

/// The default ranking of the PHMM stage (chosen by measurement: docs/extraction.md, "Reading the results table").
pub const DEFAULT_RANKING: Ranking = Ranking::Raw;

impl Ranking {
    /// The value the ranking sorts by (higher wins): `log_likelihood` of a window of `len`
    /// samples, raw or per sample.
    pub fn key(self, log_likelihood: f64, len: usize) -> f64 {
        match self {
            Ranking::Raw => log_likelihood,
            Ranking::Mean => log_likelihood / len as f64,
        }
    }
}

/// Search options shared by every model of one extraction.
#[derive(Clone, Copy, Debug)]
pub struct ExtractOptions {
    /// PSM windows per model passed to the PHMM (the paper's K).
    pub k: usize,
    /// How the PHMM ranks them.
    pub ranking: Ranking,
    /// Override the models' shortest window.
    pub min_len: Option<usize>,
    /// Override the models' longest window.
    pub max_len: Option<usize>,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        ExtractOptions {
            k: crate::backend::search::DEFAULT_TOP_K,
            ranking: DEFAULT_RANKING,
            min_len: None,
            max_len: None,
        }
    }
}

/// A PSM candidate with its PHMM score.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Scored {
    /// First sample of the window.
    pub start: usize,
    /// Last sample of the window (inclusive).
    pub end: usize,
    /// PSM score (Eq. 15), the first stage's ranking.
    pub psm_score: f64,
    /// ln P(window) under the PHMM: the paper's second-stage criterion.
    pub phmm_score: f64,
    /// `phmm_score` per sample: the `Mean` ranking.
    pub phmm_mean: f64,
}

/// One model's result: its K candidates (PSM order) with PHMM scores, and the winner.
#[derive(Clone, Debug)]
pub struct ModelResult {
    /// The K PSM candidates with PHMM scores, in PSM order (best PSM score first).
    pub candidates: Vec<Scored>,
    /// Index into `candidates` of the PHMM winner (None when there are no candidates).
    pub best: Option<usize>,
}

impl ModelResult {
    /// The candidate that won the PHMM ranking (None when there are no candidates).
    pub fn winner(&self) -> Option<&Scored> {
        self.best.map(|i| &self.candidates[i])
    }
    /// The PSM-only baseline: the first PSM candidate.
    pub fn psm_only(&self) -> Option<&Scored> {
        self.candidates.first()
    }
}

/// Theta of every window, from the observation's samples.
fn window_of(rec: &Recording, model: usize, c: &Candidate) -> Window {
    let xs = &rec.xyz[c.start..=c.end];
    Window {
        end: crate::backend::EndStates::All,
        model,
        start: c.start,
        len: c.len(),
        theta: theta_of(xs),
    }
}

/// Run both stages for every model on one recording: one batched PSM search, one batched
/// forward pass.
pub fn extract(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    opts: &ExtractOptions,
) -> Result<Vec<ModelResult>> {
    let specs: Vec<SearchSpec> = models
        .iter()
        .map(|m| SearchSpec {
            psm: &m.psm,
            min_len: opts.min_len.unwrap_or(m.min_len),
            max_len: opts.max_len.unwrap_or(m.max_len),
            k: opts.k,
        })
        .collect();
    let lists = backend.psm_search(&rec.event, &specs)?;
    let windows: Vec<Window> = lists
        .iter()
        .enumerate()
        .flat_map(|(m, list)| list.iter().map(move |c| window_of(rec, m, c)))
        .collect();
    let phmms: Vec<_> = models.iter().map(|m| &m.phmm).collect();
    let ll = backend.phmm_forward(&rec.xyz, &phmms, &windows)?;
    let mut at = 0;
    Ok(lists
        .iter()
        .map(|list| {
            let candidates: Vec<Scored> = list
                .iter()
                .map(|c| {
                    let l = ll[at];
                    at += 1;
                    Scored {
                        start: c.start,
                        end: c.end,
                        psm_score: c.score,
                        phmm_score: l,
                        phmm_mean: l / c.len() as f64,
                    }
                })
                .collect();
            let best = pick(&candidates, opts.ranking);
            ModelResult { candidates, best }
        })
        .collect())
}

/// Highest PHMM key; ties go to the earlier PSM candidate. A NaN key ranks below every
/// number (it is never picked while any candidate has a number).
pub fn pick(candidates: &[Scored], ranking: Ranking) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, c) in candidates.iter().enumerate() {
        let key = ranking.key(c.phmm_score, c.end - c.start + 1);
        if best.is_none_or(|(_, b)| key > b || (b.is_nan() && !key.is_nan())) {
            best = Some((i, key));
        }
    }
    best.map(|(i, _)| i)
}
