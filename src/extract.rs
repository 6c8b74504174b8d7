//! Two-stage extraction (Section 3.1): the PSM proposes the best K subsequences, the PHMM
//! rescores them, the best one is the action.
//!
//! The paper ranks the second stage by the raw forward log-likelihood. That favours short
//! windows (every extra sample adds a negative term), so we also offer the mean log-likelihood
//! per sample; `evaluate` measures both and the README says which one is the default and why.

use crate::backend::{Backend, Window};
use crate::error::Result;
use crate::model::ActionModel;
use crate::phmm::theta_of;
use crate::recording::Recording;
use crate::search::{Candidate, SearchSpec};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Ranking {
    /// ln P(window), the paper's criterion.
    Raw,
    /// ln P(window) / window length.
    Mean,
}

/// The default ranking of the PHMM stage (chosen by measurement, see README).
pub const DEFAULT_RANKING: Ranking = Ranking::Raw;

impl Ranking {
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
    pub k: usize,
    pub ranking: Ranking,
    /// Override the models' length bounds.
    pub min_len: Option<usize>,
    pub max_len: Option<usize>,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        ExtractOptions {
            k: crate::search::DEFAULT_TOP_K,
            ranking: DEFAULT_RANKING,
            min_len: None,
            max_len: None,
        }
    }
}

/// A PSM candidate with its PHMM score.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Scored {
    pub start: usize,
    pub end: usize,
    pub psm_score: f64,
    pub phmm_score: f64,
    pub phmm_mean: f64,
}

/// One model's result: its K candidates (PSM order) with PHMM scores, and the winner.
#[derive(Clone, Debug)]
pub struct ModelResult {
    pub candidates: Vec<Scored>,
    /// Index into `candidates` of the PHMM winner (None when there are no candidates).
    pub best: Option<usize>,
}

impl ModelResult {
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

/// Highest PHMM key; ties go to the earlier PSM candidate.
pub fn pick(candidates: &[Scored], ranking: Ranking) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, c) in candidates.iter().enumerate() {
        let key = ranking.key(c.phmm_score, c.end - c.start + 1);
        if best.is_none_or(|(_, b)| key > b) {
            best = Some((i, key));
        }
    }
    best.map(|(i, _)| i)
}

/// The extraction modes beyond the paper's (see README "Extraction that works").
pub mod modes {
    use crate::backend::Backend;
    use crate::combine::{self, DEFAULT_WEIGHTS};
    use crate::decode::{Decoder, Grammar, Segment};
    use crate::error::Result;
    use crate::model::{ActionModel, Weights};
    use crate::pool::{self, combined, Features, PoolConfig};
    use crate::recording::Recording;

    pub fn weights(m: &ActionModel) -> Weights {
        m.calibration
            .as_ref()
            .map_or(DEFAULT_WEIGHTS, |c| c.weights)
    }

    pub fn threshold(m: &ActionModel) -> f64 {
        m.calibration.as_ref().map_or(0.0, |c| c.threshold)
    }

    /// A detected occurrence with its combined score.
    #[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
    pub struct Detection {
        pub features: Features,
        pub score: f64,
    }

    /// Diverse pool: the NMS-thinned PSM windows, best by the paper's raw PHMM log-likelihood.
    pub fn diverse(
        backend: &dyn Backend,
        rec: &Recording,
        models: &[&ActionModel],
        cfg: &PoolConfig,
    ) -> Result<Vec<Option<Features>>> {
        let psm = pool::psm_proposals(backend, rec, models, cfg)?;
        let windows: Vec<Vec<(usize, usize)>> = psm
            .iter()
            .map(|l| l.iter().map(|c| (c.start, c.end)).collect())
            .collect();
        let scored = pool::score_windows(backend, rec, models, &windows)?;
        Ok(scored
            .into_iter()
            .map(|p| {
                p.into_iter()
                    .reduce(|a, b| if b.phmm_raw > a.phmm_raw { b } else { a })
            })
            .collect())
    }

    /// The full pools (PSM proposals, PHMM grid, refinement) of every model.
    pub fn pools(
        backend: &dyn Backend,
        rec: &Recording,
        models: &[&ActionModel],
        cfg: &PoolConfig,
    ) -> Result<Vec<Vec<Features>>> {
        let w: Vec<Weights> = models.iter().map(|m| weights(m)).collect();
        pool::pool(backend, rec, models, &w, cfg)
    }

    /// Best window per model by the combined score.
    pub fn best(pools: &[Vec<Features>], models: &[&ActionModel]) -> Vec<Option<Detection>> {
        pools
            .iter()
            .zip(models)
            .map(|(p, m)| {
                let w = weights(m);
                combine::best_index(p, &w, m).map(|i| Detection {
                    features: p[i],
                    score: combined(&w, &p[i], m),
                })
            })
            .collect()
    }

    /// Every non-overlapping occurrence above the model's threshold, per model (no cap: being
    /// disjoint, there are at most T / min_len of them).
    pub fn all(pools: &[Vec<Features>], models: &[&ActionModel]) -> Vec<Vec<Detection>> {
        pools
            .iter()
            .zip(models)
            .map(|(p, m)| {
                let mut v: Vec<Detection> =
                    combine::occurrences(p, &weights(m), m, threshold(m), usize::MAX)
                        .into_iter()
                        .map(|(features, score)| Detection { features, score })
                        .collect();
                v.sort_by_key(|d| d.features.start);
                v
            })
            .collect()
    }

    /// What one pass of the combined extraction over an observation yields.
    pub struct Scan {
        /// Every model's retained pool (`best`, `all`).
        pub pools: Vec<Vec<Features>>,
        /// Per requested task, the decoded chain: (model index, detection) in time order.
        pub chains: Vec<Vec<(usize, Detection)>>,
        pub times: pool::PoolTimes,
        /// Time spent in the decoders (inside the pass).
        pub decoding_s: f64,
    }

    /// One streaming pass (`pool::stream`): every model's retained pool and, for each task in
    /// `tasks` (a range of model indices holding one task's actions in task order), the best
    /// ordered segmentation of the observation over **every** scored window of those models,
    /// not only the retained ones (`decode::Decoder`, fed chunk by chunk).
    pub fn scan(
        backend: &dyn Backend,
        rec: &Recording,
        models: &[&ActionModel],
        tasks: &[std::ops::Range<usize>],
        cfg: &PoolConfig,
    ) -> Result<Scan> {
        let w: Vec<Weights> = models.iter().map(|m| weights(m)).collect();
        let t = rec.len();
        let mut decoders: Vec<Decoder<Detection>> = tasks
            .iter()
            .map(|r| Decoder::new(t, r.len(), grammar(&models[r.clone()])))
            .collect();
        let mut pools: Vec<Vec<Features>> = vec![Vec::new(); models.len()];
        let mut times = pool::PoolTimes::default();
        let mut decoding_s = 0.0;
        pool::stream(
            backend,
            rec,
            models,
            &w,
            cfg,
            &mut times,
            &mut |starts, chunk| {
                let clock = std::time::Instant::now();
                for (d, r) in decoders.iter_mut().zip(tasks) {
                    d.advance(starts.start);
                    d.forget_before(starts.start);
                    for i in r.clone() {
                        let m = models[i];
                        let [a, b] = decode_value(m);
                        for f in &chunk[i] {
                            let score = combined(&w[i], f, m);
                            let seg = Segment {
                                action: i - r.start,
                                start: f.start,
                                end: f.end,
                                value: a * score + b,
                            };
                            d.push(
                                seg,
                                Detection {
                                    features: *f,
                                    score,
                                },
                            );
                        }
                    }
                }
                decoding_s += clock.elapsed().as_secs_f64();
                for (i, c) in chunk.into_iter().enumerate() {
                    pools[i].extend(pool::retain(c, &w[i], models[i], cfg));
                }
                Ok(())
            },
        )?;
        times.windows_retained += pools.iter().map(Vec::len).sum::<usize>();
        let clock = std::time::Instant::now();
        let chains = decoders
            .into_iter()
            .zip(tasks)
            .map(|(d, r)| {
                d.finish()
                    .0
                    .into_iter()
                    .map(|(s, det)| (r.start + s.action, det))
                    .collect()
            })
            .collect();
        decoding_s += clock.elapsed().as_secs_f64();
        Ok(Scan {
            pools,
            chains,
            times,
            decoding_s,
        })
    }

    /// A segment's value: the calibrated margin over "no action"; uncalibrated models use
    /// score - threshold.
    fn decode_value(m: &ActionModel) -> [f64; 2] {
        m.calibration
            .as_ref()
            .map_or([1.0, -threshold(m)], |c| c.decode_value)
    }

    /// The task's grammar: no repeats, the largest calibrated restart cost of its actions.
    fn grammar(models: &[&ActionModel]) -> Grammar {
        Grammar {
            repeat: false,
            restart_cost: models
                .iter()
                .filter_map(|m| m.calibration.as_ref().map(|c| c.restart_cost))
                .fold(0.0, f64::max),
        }
    }
}
