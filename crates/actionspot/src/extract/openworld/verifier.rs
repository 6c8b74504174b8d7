//! The verifier: a candidate's features, the evidence beside them, its log-odds.

use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::background::BackgroundScorer;
use crate::extract::combine;
use crate::extract::norm::FeatureNorm;
use crate::extract::pool::{combined, Features};
use crate::extract::rivals;
use crate::model::open::{OpenWorld, VERIFIER_LEN};
use crate::model::ActionModel;
use serde::Serialize;
use std::collections::HashMap;

/// Features beyond this magnitude carry no more information (and keep -inf out of the fit).
pub const CLAMP: f64 = 50.0;

/// Number of verifier features.
pub const NF: usize = VERIFIER_LEN - 1;

/// A candidate's verifier features: calibrated margin, background log-likelihood ratio per
/// sample, log duration prior, PHMM mean log-likelihood, PSM score, log of the length over the
/// typical length, and the log-likelihood ratio per sample against the best rival (another
/// task's model on the same samples; 0 when no other task is loaded). (The margin's weights
/// were fitted for localisation; the verifier weighs the same evidence again for detection.)
pub fn features(
    m: &ActionModel,
    f: &Features,
    score: f64,
    bg: Option<f64>,
    rival: f64,
) -> [f64; NF] {
    let (scale, tau) = m
        .calibration
        .as_ref()
        .map_or((1.0, 0.0), |c| (c.decode_value[0], c.threshold));
    let llr = bg.map_or(0.0, |b| f.phmm_mean - b);
    let rel_len = (f.len() as f64).ln() - m.duration.log_mean;
    // -inf - -inf (neither explains the window) says nothing either way.
    let vs_rival = if rival.is_nan() || (rival == f.phmm_mean) {
        0.0
    } else {
        f.phmm_mean - rival
    };
    [
        (score - tau) * scale,
        llr,
        f.log_prior,
        f.phmm_mean,
        f.psm,
        rel_len,
        vs_rival,
    ]
    .map(|v| {
        if v.is_nan() {
            -CLAMP
        } else {
            v.clamp(-CLAMP, CLAMP)
        }
    })
}

/// The verifier's log-odds of a candidate.
pub fn log_odds(v: &[f64; VERIFIER_LEN], x: &[f64; NF]) -> f64 {
    v[0] + v[1..].iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
}

pub(super) fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

pub(super) fn logit(p: f64) -> f64 {
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    (p / (1.0 - p)).ln()
}

/// A verified detection of model `model` (an index into the caller's models).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Verified {
    /// Index of the model in the caller's models.
    pub model: usize,
    /// The window and its features.
    pub features: Features,
    /// Combined score.
    pub score: f64,
    /// Verifier probability.
    pub p: f64,
    /// Log-odds over the acceptance level: > 0 is accepted.
    pub margin: f64,
}

/// What the verifier reads about one recording besides a window's own features: the
/// background scorer, and each pool window's best rival mean log-likelihood (`rivals`).
pub struct Evidence {
    scorer: BackgroundScorer,
    rival: Vec<HashMap<(usize, usize), f64>>,
    /// Per model, the normalisation of its verifier's features over this observation
    /// (`OpenWorld::score_norm`, `set_norms`); empty when none is normalised.
    norms: Vec<Option<FeatureNorm<NF>>>,
}

impl Evidence {
    /// From per-pool-window rival values (`rivals[i][k]` for `pools[i][k]`).
    pub fn new(rec: &Recording, pools: &[Vec<Features>], rivals: &[Vec<f64>]) -> Evidence {
        Evidence {
            scorer: BackgroundScorer::new(rec),
            rival: pools
                .iter()
                .zip(rivals)
                .map(|(p, r)| {
                    p.iter()
                        .map(|f| (f.start, f.end))
                        .zip(r.iter().copied())
                        .collect()
                })
                .collect(),
            norms: Vec::new(),
        }
    }

    /// The per-model feature normalisations over this observation (`feature_norms`).
    pub fn set_norms(&mut self, norms: Vec<Option<FeatureNorm<NF>>>) {
        self.norms = norms;
    }

    /// Scores every pool window with the other tasks' models (`rivals::best_rival`).
    pub fn score(
        backend: &dyn Backend,
        rec: &Recording,
        models: &[&ActionModel],
        pools: &[Vec<Features>],
    ) -> Result<Evidence> {
        let r = rivals::best_rival(backend, rec, models, pools)?;
        Ok(Evidence::new(rec, pools, &r))
    }

    /// A stream's evidence: its background scorer, and no rival values yet (`add_rivals`).
    pub fn streaming(scorer: BackgroundScorer, models: usize) -> Evidence {
        Evidence {
            scorer,
            rival: vec![HashMap::new(); models],
            norms: Vec::new(),
        }
    }

    /// Add rival values (`rivals[i][k]` for `pools[i][k]`), as `new` holds them.
    pub fn add_rivals(&mut self, pools: &[Vec<Features>], rivals: &[Vec<f64>]) {
        for ((m, p), r) in self.rival.iter_mut().zip(pools).zip(rivals) {
            m.extend(p.iter().map(|f| (f.start, f.end)).zip(r.iter().copied()));
        }
    }

    /// Drop what no window starting before `k` needs: its rival values and the background's
    /// sums (windows starting at `k` or later still score).
    pub fn forget_before(&mut self, k: usize) {
        for m in &mut self.rival {
            m.retain(|&(a, _), _| a >= k);
        }
        self.scorer.forget_before(k);
    }

    /// The background scorer, to push a stream's new samples.
    pub fn scorer_mut(&mut self) -> &mut BackgroundScorer {
        &mut self.scorer
    }

    /// Model i's best rival on window f (NaN: none, or f is not in model i's pool).
    pub fn rival(&self, i: usize, f: &Features) -> f64 {
        self.rival
            .get(i)
            .and_then(|m| m.get(&(f.start, f.end)))
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// The background scorer (prefix sums of the recording's positions).
    pub fn scorer(&self) -> &BackgroundScorer {
        &self.scorer
    }
}

/// Model `index`'s open-world state over one recording.
pub struct Verifier<'a> {
    index: usize,
    model: &'a ActionModel,
    open: &'a OpenWorld,
    evidence: &'a Evidence,
}

impl<'a> Verifier<'a> {
    /// Model `index` of the caller's models, with its open-world calibration `open` and the
    /// recording's `evidence`.
    pub fn new(
        index: usize,
        model: &'a ActionModel,
        open: &'a OpenWorld,
        evidence: &'a Evidence,
    ) -> Self {
        Verifier {
            index,
            model,
            open,
            evidence,
        }
    }

    /// The features the verifier reads: `raw_features`, normalised over the observation when
    /// the calibration says so (`OpenWorld::score_norm`, with the evidence's `set_norms`).
    pub fn features(&self, f: &Features) -> [f64; NF] {
        let x = self.raw_features(f);
        match self.evidence.norms.get(self.index) {
            Some(Some(n)) if self.open.score_norm => n.apply(&x).map(|v| v.clamp(-CLAMP, CLAMP)),
            _ => x,
        }
    }

    /// The window's absolute features (`features`).
    pub fn raw_features(&self, f: &Features) -> [f64; NF] {
        let w = crate::extract::select::weights(self.model);
        let bg = self
            .open
            .background
            .as_ref()
            .map(|b| self.evidence.scorer.mean_log_likelihood(b, f.start, f.end));
        let rival = self.evidence.rival(self.index, f);
        features(self.model, f, combined(&w, f, self.model), bg, rival)
    }

    /// Window `f` judged: verifier probability and margin over the model's acceptance level.
    pub fn verify(&self, f: &Features) -> Verified {
        let model = self.index;
        let z = log_odds(&self.open.verifier, &self.features(f));
        let score = combined(&crate::extract::select::weights(self.model), f, self.model);
        // Normalised acceptance refuses what the models cannot score (`norm::explained`).
        if self.open.score_norm && !crate::extract::norm::explained(f) {
            return Verified {
                model,
                features: *f,
                score,
                p: 0.0,
                margin: crate::extract::norm::UNEXPLAINED_MARGIN,
            };
        }
        Verified {
            model,
            features: *f,
            score,
            p: sigmoid(z),
            margin: z - logit(self.open.accept),
        }
    }
}

/// Per model, the normalisation of its verifier's features over one observation
/// (`extract::norm`): over its candidates in `pools[i]` (the per-recording keep's pools, as
/// calibration takes them) for a model whose calibration normalises (`OpenWorld::score_norm`),
/// None for the others. What `Evidence::set_norms` takes.
pub fn feature_norms(
    evidence: &Evidence,
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    open: &[&OpenWorld],
) -> Vec<Option<FeatureNorm<NF>>> {
    pools
        .iter()
        .zip(models)
        .zip(open)
        .enumerate()
        .map(|(i, ((pool, m), o))| {
            o.score_norm.then(|| {
                let v = Verifier::new(i, m, o, evidence);
                let rows: Vec<[f64; NF]> = candidates(pool, m)
                    .iter()
                    .map(|f| v.raw_features(f))
                    .collect();
                FeatureNorm::of(&rows)
            })
        })
        .collect()
}

/// Candidates of one model: its disjoint occurrences at any score (greedy by combined score,
/// `combine::occurrences`), the windows the verifier judges.
pub fn candidates(pool: &[Features], m: &ActionModel) -> Vec<Features> {
    let w = crate::extract::select::weights(m);
    combine::occurrences(pool, &w, m, f64::NEG_INFINITY, usize::MAX)
        .into_iter()
        .map(|(f, _)| f)
        .collect()
}
