//! The verifier: a candidate's features, the evidence beside them, its log-odds.

use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::background::BackgroundScorer;
use crate::extract::combine;
use crate::extract::norm::FeatureNorm;
use crate::extract::pool::{combined, Features};
use crate::extract::rivals;
pub use crate::model::open::CLAMP;
use crate::model::open::{OpenWorld, VERIFIER_LEN};
use crate::model::ActionModel;
use serde::Serialize;
use std::collections::HashMap;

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

/// A closed interval of reals, for `margin_bound`'s feature ranges.
#[derive(Clone, Copy)]
struct Range(f64, f64);

impl Range {
    fn point(v: f64) -> Range {
        Range(v, v)
    }
    /// `c * x` over the range (a zero coefficient ignores the feature, even -inf, as
    /// `pool::weighted_sum` does).
    fn times(self, c: f64) -> Range {
        if c == 0.0 {
            Range::point(0.0)
        } else if c > 0.0 {
            Range(c * self.0, c * self.1)
        } else {
            Range(c * self.1, c * self.0)
        }
    }
    fn plus(self, o: Range) -> Range {
        Range(self.0 + o.0, self.1 + o.1)
    }
    /// `features`' clamp (NaN becomes -CLAMP, which every clamped range holds).
    fn clamped(self) -> Range {
        let c = |v: f64| {
            if v.is_nan() {
                -CLAMP
            } else {
                v.clamp(-CLAMP, CLAMP)
            }
        };
        Range(c(self.0).min(c(self.1)), c(self.1).max(c(self.0)))
    }
    const ANY: Range = Range(-CLAMP, CLAMP);
}

/// Slack on the PHMM's per-sample log-likelihood bound: transition rows and the initial
/// distribution may sum to 1 + 1e-6 (`Phmm::new`'s check), and an f32 backend rounds.
const PHMM_MEAN_SLACK: f64 = 1e-3;

/// An upper bound on the verifier margin (`Verifier::verify`) of any window model `m` can be
/// scored on, with its open-world calibration `open`: what joint decoding's finality needs to
/// know of a segment not yet seen (docs/live.md "When a detection is final").
///
/// The log-odds are linear in the features (`log_odds`), so the bound is the intercept plus,
/// per feature, its weight times the end of the feature's range that weight favours, minus
/// the acceptance level's logit. The ranges, per window length n in [min_len, max_len] (every
/// pool window's length): the duration log-prior and the log relative length are functions of
/// n alone; the PHMM mean log-likelihood is at most the largest state's Gaussian normaliser
/// (each emission is at most it, and the forward sum over paths of initial and transition
/// probabilities is at most 1); the PSM score (Eq. 15) lies in `Psm::score_range`; the
/// calibrated margin is the combined score, linear in those, over the threshold; the
/// background and rival likelihood ratios have only the clamp. Every feature is clamped to
/// [-CLAMP, CLAMP]. A model normalising its features over the observation has the clamp on
/// every feature. Unexplained windows get `norm::UNEXPLAINED_MARGIN`, below either bound.
pub fn margin_bound(m: &ActionModel, open: &OpenWorld) -> f64 {
    let v = &open.verifier;
    let offset = v[0] - logit(open.accept);
    let favoured = |x: &[Range; NF]| -> f64 {
        offset
            + v[1..]
                .iter()
                .zip(x)
                .map(|(&a, r)| (a * r.0).max(a * r.1))
                .sum::<f64>()
    };
    if open.score_norm {
        return favoured(&[Range::ANY; NF]).max(crate::extract::norm::UNEXPLAINED_MARGIN);
    }
    let phmm = &m.phmm;
    let top = (0..phmm.states())
        .map(|i| phmm.ln_norm(i))
        .fold(f64::NEG_INFINITY, f64::max);
    let mean = Range(f64::NEG_INFINITY, top + PHMM_MEAN_SLACK);
    let (lo, hi) = m.psm.score_range();
    let psm = Range(lo, hi);
    let w = crate::extract::select::weights(m);
    let (scale, tau) = m
        .calibration
        .as_ref()
        .map_or((1.0, 0.0), |c| (c.decode_value[0], c.threshold));
    let typical = m.duration.log_mean.exp();
    let llr = if open.background.is_some() {
        Range::ANY
    } else {
        Range::point(0.0)
    };
    let mut bound = f64::NEG_INFINITY;
    for n in m.min_len.max(1)..=m.max_len {
        let prior = m.duration.log_prior(n);
        let rel_len = Range::point((n as f64).ln() - m.duration.log_mean);
        // The combined score (`pool::feature_vector`): the raw log-likelihood is the mean
        // times n.
        let margin = if m.channels.is_some() {
            Range::ANY
        } else {
            let score = mean
                .times(w.phmm_mean)
                .plus(mean.times(n as f64 / typical).times(w.phmm_raw))
                .plus(psm.times(w.psm))
                .plus(Range::point(prior).times(w.duration));
            // A NaN sum (inf - inf) is -inf (`weighted_sum`).
            let score = Range(
                if score.0.is_nan() {
                    f64::NEG_INFINITY
                } else {
                    score.0
                },
                if score.1.is_nan() {
                    f64::INFINITY
                } else {
                    score.1
                },
            );
            Range(score.0 - tau, score.1 - tau).times(scale)
        };
        let x = [
            margin.clamped(),
            llr,
            Range::point(prior).clamped(),
            mean.clamped(),
            psm.clamped(),
            rel_len.clamped(),
            Range::ANY,
        ];
        bound = bound.max(favoured(&x));
    }
    // The margin is summed in another order than the bound: a relative slack covers the
    // rounding.
    bound + 1e-9 * (1.0 + bound.abs())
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

    /// Drop the rival values of windows starting at `k` or later: a stream's guess adds those
    /// of windows its blocks have not scored yet, and takes them back (`extract::live`).
    pub fn forget_from(&mut self, k: usize) {
        for m in &mut self.rival {
            m.retain(|&(a, _), _| a < k);
        }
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
        // A window the models cannot score (`norm::explained`) is refused: every such feature
        // sits at the clamp, where a verifier fitted on another person's windows may still
        // accept it (a negative coefficient on the PHMM's mean does), and its detection would
        // carry a non-finite score.
        if !crate::extract::norm::explained(f) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::openworld::fit;
    use crate::model::open::Background;
    use crate::model::{Calibration, ModelFile, Weights};
    use crate::rng::Rng;

    /// A model with random PSM, PHMM (1 to 3 states, narrow or wide covariances, means
    /// independent of theta or not), length bounds, duration prior and calibration.
    fn random_model(rng: &mut Rng) -> ActionModel {
        let s = 1 + rng.below(3) as usize;
        let norm = |v: Vec<f64>| {
            let t: f64 = v.iter().sum();
            v.into_iter().map(|x| x / t).collect::<Vec<f64>>()
        };
        let transition: Vec<Vec<f64>> = (0..s)
            .map(|i| {
                norm(
                    (0..s)
                        .map(|j| if j >= i { rng.range(0.1, 1.0) } else { 0.0 })
                        .collect(),
                )
            })
            .collect();
        let w_zero = rng.bernoulli(0.5);
        let w: Vec<[[f64; 3]; 3]> = (0..s)
            .map(|_| {
                [[0; 3]; 3].map(|r| r.map(|_| if w_zero { 0.0 } else { rng.range(-1.0, 1.0) }))
            })
            .collect();
        let b: Vec<[f64; 3]> = (0..s)
            .map(|_| [0; 3].map(|_| rng.range(-1.0, 1.0)))
            .collect();
        let cov: Vec<[[f64; 3]; 3]> = (0..s)
            .map(|_| {
                let v = if rng.bernoulli(0.5) { 1e-4 } else { 1.0 };
                let d = [0; 3].map(|_| v * rng.range(0.5, 2.0));
                [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]]
            })
            .collect();
        let ns = 2 + rng.below(6) as usize;
        let min = 2 + rng.below(20) as usize;
        let max = min + rng.below(80) as usize;
        let json = serde_json::json!({
            "format": "actionspot.model.v1", "task": "x", "action": "a",
            "length": {"min": min, "max": max},
            "psm": {"states": ns, "epsilon": 0.01,
                    "p_event": (0..ns).map(|_| rng.range(0.02, 0.98)).collect::<Vec<_>>()},
            "phmm": {"states": s, "dim": 3, "param_dim": 3, "theta": "mean_xyz",
                     "initial": norm((0..s).map(|_| rng.range(0.1, 1.0)).collect()),
                     "transition": transition, "w": w, "b": b, "cov": cov},
            "duration": {"log_mean": ((min + max) as f64 / 2.0).ln(),
                         "log_sd": rng.range(0.1, 1.0)}
        });
        let file: ModelFile = serde_json::from_value(json).unwrap();
        let mut m = file.check().unwrap();
        let mut r = || rng.range(-3.0, 3.0);
        m.calibration = Some(Calibration {
            order: 0,
            weights: Weights {
                phmm_mean: r(),
                phmm_raw: r(),
                psm: r(),
                duration: r(),
                channels: 0.0,
            },
            threshold: r(),
            threshold_rule: String::new(),
            decode_value: [r(), r()],
            restart_cost: 0.0,
            open_world: None,
            norm_threshold: None,
        });
        m
    }

    /// A window the PHMM cannot produce (log-likelihood -inf) is never accepted, even by a
    /// verifier that its clamped features please: a negative coefficient on the PHMM's mean
    /// (as a verifier fitted on another person can have) turns the clamp at -CLAMP into a
    /// large positive log-odds. The same window with a finite likelihood is accepted.
    #[test]
    fn a_window_the_phmm_cannot_produce_is_never_accepted() {
        let mut rng = Rng::new(77);
        let m = random_model(&mut rng);
        let n = m.min_len;
        let t: Vec<f64> = (0..n).map(|i| i as f64 / 30.0).collect();
        let rec = crate::data::recording::Recording::new(
            t,
            vec![false; n],
            vec![[0.1, 0.2, 0.3]; n],
            &vec![None; n],
        )
        .unwrap();
        let explained = Features {
            start: 0,
            end: n - 1,
            psm: m.psm.score_mask(0),
            phmm_raw: -10.0 * n as f64,
            phmm_mean: -10.0,
            log_prior: m.duration.log_prior(n),
            channels: 0.0,
        };
        let unexplained = Features {
            phmm_raw: f64::NEG_INFINITY,
            phmm_mean: f64::NEG_INFINITY,
            ..explained
        };
        let pools = vec![vec![explained]];
        let evidence = Evidence::new(&rec, &pools, &[vec![f64::NAN]]);
        let mut open = fit(&[], 0, None, true);
        // Intercept 10, -1 on the PHMM's mean (feature 4), nothing else.
        open.verifier = [0.0; VERIFIER_LEN];
        open.verifier[0] = 10.0;
        open.verifier[4] = -1.0;
        open.accept = 0.5;
        let v = Verifier::new(0, &m, &open, &evidence);
        let x = v.features(&unexplained);
        assert_eq!(x[3], -CLAMP, "the PHMM mean sits at the clamp");
        assert!(
            log_odds(&open.verifier, &x) > 50.0,
            "the features alone would accept"
        );
        let refused = v.verify(&unexplained);
        assert_eq!(refused.margin, crate::extract::norm::UNEXPLAINED_MARGIN);
        assert_eq!(refused.p, 0.0);
        assert!(refused.margin <= margin_bound(&m, &open));
        let accepted = v.verify(&explained);
        assert!(accepted.margin > 0.0 && accepted.p > 0.5, "{accepted:?}");
    }

    /// No window's verifier margin exceeds `margin_bound`: random models and calibrations,
    /// random windows and adversarial ones (samples at a state's mean, the best and worst
    /// PSM masks, background and rival values pushing their ratios to either clamp, NaN).
    #[test]
    fn no_margin_exceeds_the_bound() {
        let mut rng = Rng::new(2323);
        let mut closest = f64::INFINITY;
        for case in 0..400 {
            let m = random_model(&mut rng);
            let background = rng.bernoulli(0.5).then_some(Background {
                precision: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                log_det: 0.0,
                windows: 1,
            });
            let has_bg = background.is_some();
            let mut open = fit(&[], 0, background, true);
            let spread = if rng.bernoulli(0.5) { 0.1 } else { 3.0 };
            open.verifier = [0; VERIFIER_LEN].map(|_| rng.range(-spread, spread));
            open.accept = rng.range(0.05, 0.95);
            let bound = margin_bound(&m, &open);
            assert!(bound.is_finite(), "case {case}: bound {bound}");
            let ns = m.psm.states();
            let best_mask = (0..ns)
                .filter(|&i| m.psm.score_mask(1 << i) > m.psm.score_mask(0))
                .fold(0u64, |a, i| a | 1 << i);
            let w = crate::extract::select::weights(&m);
            for _ in 0..60 {
                let n = m.min_len + rng.below((m.max_len - m.min_len + 1) as u64) as usize;
                let at_mean = rng.bernoulli(0.5);
                let state = rng.below(m.phmm.states() as u64) as usize;
                let x: Vec<[f64; 3]> = (0..n)
                    .map(|_| {
                        let c = m.phmm.b()[state];
                        if at_mean {
                            c
                        } else {
                            c.map(|v| v + rng.gauss(0.0, 0.5))
                        }
                    })
                    .collect();
                let raw = m.phmm.forward(&x, crate::model::phmm::theta_of(&x));
                let mask = match rng.below(3) {
                    0 => best_mask,
                    1 => !best_mask & ((1 << ns) - 1),
                    _ => rng.below(1 << ns),
                };
                let f = Features {
                    start: 0,
                    end: n - 1,
                    psm: m.psm.score_mask(mask),
                    phmm_raw: raw,
                    phmm_mean: raw / n as f64,
                    log_prior: m.duration.log_prior(n),
                    channels: 0.0,
                };
                let pm = f.phmm_mean;
                let noise = rng.gauss(0.0, 5.0);
                let (i, j) = (rng.below(4) as usize, rng.below(4) as usize);
                let bg = has_bg.then_some([pm - 1e3, pm + 1e3, f64::NAN, noise][i]);
                let rival = [pm - 1e3, pm + 1e3, f64::NAN, pm][j];
                let x = features(&m, &f, combined(&w, &f, &m), bg, rival);
                let margin = log_odds(&open.verifier, &x) - logit(open.accept);
                assert!(
                    margin <= bound,
                    "case {case}: margin {margin} over the bound {bound} ({x:?})"
                );
                closest = closest.min(bound - margin);
            }
        }
        // The adversarial windows come near the bound: it is not vacuous.
        assert!(closest < 1.0, "closest approach {closest}");
    }
}
