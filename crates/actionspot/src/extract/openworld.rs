//! Open-world extraction: say "not here". In a long observation of mixed work most windows
//! are other tasks and unrelated motion, so a window is accepted only when a verifier,
//! calibrated with negatives, says the action is more likely than not; windows claimed by
//! several models go to the best verified one (competition); or the whole observation is
//! decoded jointly as any sequence of any task's action chains and background.
//!
//! **Verifier.** A logistic model of P(the window is a true occurrence) over `NF` features
//! (`features`), among them the combined score's margin over the per-recording threshold in
//! units of the spread of true scores (`combine::fit_decode_value`), the per-sample
//! log-likelihood ratio of the PHMM against the background model (`background`) and against
//! the best model of another task on the same samples (`rivals`). It is fitted on
//! the candidates (`candidates`: disjoint occurrences at any score) of held-out training
//! recordings of the task (cross-validation folds: positives and their unlabelled spans) and of
//! the other tasks' training recordings (negatives only), so the acceptance level (maximum F1
//! on the same candidates) sees the mix an observation of mixed work has.

use crate::backend::Backend;
use crate::data::recording::{Recording, Run};
use crate::error::Result;
use crate::extract::background::BackgroundScorer;
use crate::extract::combine::{self, HIT_IOU};
use crate::extract::decode::{Decoder, Grammar, Segment, Sorted};
use crate::extract::norm::FeatureNorm;
use crate::extract::pool::{combined, Features, KEEP_PER_BLOCK};
use crate::extract::rivals;
pub use crate::model::open::{Background, OpenWorld, VERIFIER_LEN};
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

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

fn logit(p: f64) -> f64 {
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    (p / (1.0 - p)).ln()
}

/// The calibrated confidence of a jointly decoded window of verifier margin `margin`:
/// P(true occurrence) by the model's Platt scaling (`OpenWorld::confidence`), None for files
/// calibrated before it.
pub fn confidence(open: &OpenWorld, margin: f64) -> Option<f64> {
    open.confidence.map(|[a, b]| sigmoid(a * margin + b))
}

/// Platt scaling (Platt 1999) of detections `(margin, hit)`: `[a, b]` maximising the
/// likelihood of P(hit) = sigmoid(a margin + b) against Platt's smoothed targets
/// ((N+ + 1) / (N+ + 2) for hits, 1 / (N- + 2) otherwise), so the fit stays finite when every
/// detection is a hit (then a constant (N+ + 1) / (N+ + 2)). Newton's method, 1-D features.
pub fn fit_platt(dets: &[(f64, bool)]) -> [f64; 2] {
    let pos = dets.iter().filter(|d| d.1).count() as f64;
    let neg = dets.len() as f64 - pos;
    let (hi, lo) = ((pos + 1.0) / (pos + 2.0), 1.0 / (neg + 2.0));
    let x: Vec<f64> = dets.iter().map(|d| d.0.clamp(-CLAMP, CLAMP)).collect();
    let y: Vec<f64> = dets.iter().map(|d| if d.1 { hi } else { lo }).collect();
    let mut w = [0.0, logit((pos + 1.0) / (pos + neg + 2.0))];
    for _ in 0..100 {
        let (mut g, mut h) = ([0.0; 2], [[1e-9, 0.0], [0.0, 1e-9]]);
        for (xi, yi) in x.iter().zip(&y) {
            let p = sigmoid(w[0] * xi + w[1]);
            let v = [*xi, 1.0];
            for i in 0..2 {
                g[i] += (p - yi) * v[i];
                for j in 0..2 {
                    h[i][j] += p * (1.0 - p) * v[i] * v[j];
                }
            }
        }
        let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        if det.is_nan() || det.abs() <= 1e-300 {
            break;
        }
        let step = [
            (h[1][1] * g[0] - h[0][1] * g[1]) / det,
            (h[0][0] * g[1] - h[1][0] * g[0]) / det,
        ];
        w = [w[0] - step[0], w[1] - step[1]];
        if step[0].abs().max(step[1].abs()) < 1e-10 {
            break;
        }
    }
    if w.iter().all(|v| v.is_finite()) {
        w
    } else {
        [0.0, logit((pos + 1.0) / (pos + neg + 2.0))]
    }
}

/// A verified detection of model `model` (an index into the caller's models).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Verified {
    pub model: usize,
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

    pub fn verify(&self, f: &Features) -> Verified {
        let model = self.index;
        let z = log_odds(&self.open.verifier, &self.features(f));
        Verified {
            model,
            features: *f,
            score: combined(&crate::extract::select::weights(self.model), f, self.model),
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
                let rows: Vec<[f64; NF]> =
                    candidates(pool, m).iter().map(|f| v.raw_features(f)).collect();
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

/// Overlap (intersection over the shorter) above which two detections claim the same time.
pub const COMPETE_OVERLAP: f64 = 0.5;

pub fn claims_same(a: &Features, b: &Features) -> bool {
    let inter = (a.end.min(b.end) + 1).saturating_sub(a.start.max(b.start));
    inter as f64 > COMPETE_OVERLAP * a.len().min(b.len()) as f64
}

/// Competition: greedily by decreasing margin, a detection is kept unless it claims the same
/// time as one already kept (of any model). Returned in time order.
pub fn compete(mut dets: Vec<Verified>) -> Vec<Verified> {
    dets.sort_by(|a, b| {
        b.margin
            .total_cmp(&a.margin)
            .then(a.features.start.cmp(&b.features.start))
            .then(a.model.cmp(&b.model))
    });
    let mut kept: Vec<Verified> = Vec::new();
    for d in dets {
        if !kept.iter().any(|k| claims_same(&k.features, &d.features)) {
            kept.push(d);
        }
    }
    kept.sort_by_key(|d| (d.features.start, d.model));
    kept
}

/// One labelled training candidate: features, and whether it is a true occurrence.
#[derive(Clone, Copy, Debug)]
pub struct Example {
    pub x: [f64; NF],
    pub hit: bool,
}

/// Label a recording's candidates against its true occurrences (hit: IoU >= 0.5).
pub fn label(
    cands: &[Features],
    truth: &[Run],
    x: impl Fn(&Features) -> [f64; NF],
) -> Vec<Example> {
    cands
        .iter()
        .map(|f| Example {
            x: x(f),
            hit: combine::best_iou(f, truth) >= HIT_IOU,
        })
        .collect()
}

/// L2-regularised logistic regression (Newton's method on standardised features; the
/// penalty keeps it finite when the classes separate). Returns raw-feature coefficients
/// (intercept first). Without `use_bg` the likelihood-ratio feature's coefficient is 0.
pub fn fit_logistic(examples: &[Example], use_bg: bool) -> [f64; VERIFIER_LEN] {
    const D: usize = VERIFIER_LEN;
    let n = examples.len().max(1) as f64;
    let mut mu = [0.0; NF];
    let mut sd = [1.0; NF];
    for j in 0..NF {
        mu[j] = examples.iter().map(|e| e.x[j]).sum::<f64>() / n;
        let var = examples
            .iter()
            .map(|e| (e.x[j] - mu[j]).powi(2))
            .sum::<f64>()
            / n;
        sd[j] = if var > 1e-12 { var.sqrt() } else { 1.0 };
    }
    let mut active = [true; NF];
    active[1] = use_bg;
    let z = |e: &Example| -> [f64; D] {
        let mut v = [0.0; D];
        v[0] = 1.0;
        for j in 0..NF {
            if active[j] {
                v[j + 1] = (e.x[j] - mu[j]) / sd[j];
            }
        }
        v
    };
    const LAMBDA: f64 = 1.0;
    let mut beta = [0.0f64; D];
    for _ in 0..50 {
        let mut g = vec![0.0; D];
        let mut h = vec![vec![0.0; D]; D];
        for e in examples {
            let v = z(e);
            let p = sigmoid((0..D).map(|i| beta[i] * v[i]).sum());
            let y = e.hit as u8 as f64;
            for i in 0..D {
                g[i] += (p - y) * v[i];
                for j in 0..D {
                    h[i][j] += p * (1.0 - p) * v[i] * v[j];
                }
            }
        }
        for i in 1..D {
            g[i] += LAMBDA * beta[i];
            h[i][i] += LAMBDA;
        }
        h[0][0] += 1e-9;
        let Some(step) = solve(h, g) else { break };
        let mut change = 0.0f64;
        for i in 0..D {
            beta[i] -= step[i];
            change = change.max(step[i].abs());
        }
        if change < 1e-10 {
            break;
        }
    }
    // Back to raw features: beta_j (x_j - mu_j) / sd_j.
    let mut out = [0.0; D];
    out[0] = beta[0];
    for j in 0..NF {
        out[j + 1] = beta[j + 1] / sd[j];
        out[0] -= beta[j + 1] * mu[j] / sd[j];
    }
    out
}

/// Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-14 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            for k in c..n {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The acceptance probability maximising F1 on the training candidates (`n_truth` true
/// occurrences in all; those no candidate hits are misses at every level), and that F1.
pub fn fit_accept(examples: &[Example], v: &[f64; VERIFIER_LEN], n_truth: usize) -> (f64, f64) {
    let mut ranked: Vec<(f64, bool)> = examples
        .iter()
        .map(|e| (sigmoid(log_odds(v, &e.x)), e.hit))
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut best, mut h, mut fa) = ((0.5, 0.0), 0usize, 0usize);
    for (k, &(p, hit)) in ranked.iter().enumerate() {
        if hit {
            h += 1;
        } else {
            fa += 1;
        }
        // Cut between distinct probabilities only.
        if ranked.get(k + 1).is_some_and(|n| n.0 == p) {
            continue;
        }
        let f1 = 2.0 * h as f64 / (2 * h + fa + n_truth.saturating_sub(h)).max(1) as f64;
        if f1 > best.1 {
            let next = ranked.get(k + 1).map_or(0.0, |n| n.0);
            best = (0.5 * (p + next), f1);
        }
    }
    best
}

/// Fit an action's open-world calibration from labelled candidates.
pub fn fit(
    examples: &[Example],
    n_truth: usize,
    background: Option<Background>,
    use_bg: bool,
) -> OpenWorld {
    let use_bg = use_bg && background.is_some();
    let verifier = fit_logistic(examples, use_bg);
    let (accept, train_f1) = fit_accept(examples, &verifier, n_truth);
    OpenWorld {
        background: if use_bg { background } else { None },
        verifier,
        accept,
        positives: examples.iter().filter(|e| e.hit).count(),
        negatives: examples.iter().filter(|e| !e.hit).count(),
        train_f1,
        switch_cost: 0.0,
        jump_cost: None,
        chain_bonus: 0.0,
        next: Vec::new(),
        gap_cost: 0.0,
        joint_train_f1: 0.0,
        joint_keep: KEEP_PER_BLOCK,
        confidence: None,
        score_norm: false,
    }
}

/// Open-world detections over one recording from every model's pool: each model's
/// candidates, verified; accepted ones only (`margin > 0`, or all with `candidates`); then
/// competition across models when `compete_models`. `open[i]` is model i's calibration.
pub fn detect(
    evidence: &Evidence,
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    open: &[&OpenWorld],
    compete_models: bool,
) -> Vec<Verified> {
    let mut out = Vec::new();
    for (i, (pool, m)) in pools.iter().zip(models).enumerate() {
        let v = Verifier::new(i, m, open[i], evidence);
        out.extend(
            candidates(pool, m)
                .iter()
                .map(|f| v.verify(f))
                .filter(|d| d.margin >= 0.0),
        );
    }
    if compete_models {
        compete(out)
    } else {
        out.sort_by_key(|d| (d.features.start, d.model));
        out
    }
}

/// `detect` with competition, and each model's best rejected candidate (`extract
/// --candidates`) when none of its candidates was kept.
pub fn detect_with_rejected(
    evidence: &Evidence,
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    open: &[&OpenWorld],
) -> (Vec<Verified>, Vec<Verified>) {
    let mut accepted = Vec::new();
    let mut best: Vec<Option<Verified>> = vec![None; models.len()];
    for (i, (pool, m)) in pools.iter().zip(models).enumerate() {
        let v = Verifier::new(i, m, open[i], evidence);
        for f in candidates(pool, m) {
            let d = v.verify(&f);
            if d.margin >= 0.0 {
                accepted.push(d);
            } else if best[i].is_none_or(|b| d.margin > b.margin) {
                best[i] = Some(d);
            }
        }
    }
    let kept = compete(accepted);
    let rejected = best
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !kept.iter().any(|k| k.model == *i))
        .filter_map(|(_, b)| b)
        .collect();
    (kept, rejected)
}

/// Joint decoding of an observation with every model (`extract --decode` with all models): the
/// best sequence of any task's action chains and background, exact over the windows pushed
/// (`decode::Decoder::joint`), a window worth its verifier margin. Models must be grouped by
/// task, each task's actions in task order; `task_sizes` gives the group sizes.
pub struct JointDecoder {
    t: usize,
    decoder: Decoder<Verified>,
}

impl JointDecoder {
    pub fn new(
        t: usize,
        models: &[&ActionModel],
        open: &[&OpenWorld],
        task_sizes: &[usize],
        grammar: Grammar,
    ) -> Self {
        let decoder = joint_decoder(t, models, open, task_sizes, grammar);
        JointDecoder { t, decoder }
    }

    /// Decode the same observation again with another grammar's costs, reusing the memory
    /// (`decode_verified`).
    pub fn reset(&mut self, grammar: Grammar) {
        self.decoder.reset(self.t, grammar);
    }

    /// Feed one chunk of verified windows (every window starting in `starts`, per model), in
    /// increasing order of chunks.
    pub fn push_chunk(&mut self, starts: std::ops::Range<usize>, chunk: &[&[Verified]]) {
        self.decoder.advance(starts.start);
        self.decoder.forget_before(starts.start);
        for d in chunk.iter().flat_map(|c| c.iter()) {
            let seg = Segment {
                action: d.model,
                start: d.features.start,
                end: d.features.end,
                value: d.margin,
            };
            self.decoder.push(seg, *d);
        }
    }

    /// The decoded chain, in time order.
    pub fn finish(mut self) -> Vec<Verified> {
        self.best_chain()
    }

    /// Make every position before `upto` final: every window ending there has been pushed.
    pub fn advance(&mut self, upto: usize) {
        self.decoder.advance(upto);
    }

    /// The observation ends at `t` samples (a stream's decoder is made before it knows).
    pub fn set_len(&mut self, t: usize) {
        self.t = t;
        self.decoder.set_len(t);
    }

    /// The start of the decoded chain that no later window can change
    /// (`decode::Decoder::settled`).
    pub fn settled(&self) -> Vec<Verified> {
        self.decoder.settled().into_iter().map(|(_, d)| d).collect()
    }

    /// Segments the decoder holds (a stream's open hypotheses).
    pub fn pending(&self) -> usize {
        self.decoder.pending()
    }

    /// The chain as decoded so far, if the observation ended at the samples pushed.
    pub fn so_far(&self) -> Vec<Verified> {
        self.decoder.so_far().into_iter().map(|(_, d)| d).collect()
    }

    /// The best chain over everything pushed (`finish`, keeping the decoder).
    pub fn best_chain(&mut self) -> Vec<Verified> {
        let (chain, _) = self.decoder.best_chain();
        chain.into_iter().map(|(_, d)| d).collect()
    }
}

/// `JointDecoder`'s DP, its payloads of type `P`.
fn joint_decoder<P: Copy>(
    t: usize,
    models: &[&ActionModel],
    open: &[&OpenWorld],
    task_sizes: &[usize],
    grammar: Grammar,
) -> Decoder<P> {
    // Learned successors (`OpenWorld::next`) where calibration stored them.
    if open.iter().any(|o| !o.next.is_empty()) {
        let succ = models
            .iter()
            .zip(open)
            .map(|(a, o)| {
                models
                    .iter()
                    .map(|b| b.task == a.task && o.next.contains(&b.action))
                    .collect()
            })
            .collect();
        Decoder::joint_learned(t, task_sizes, grammar, succ)
    } else {
        Decoder::joint(t, task_sizes, grammar)
    }
}

/// Verified windows of one observation sorted once for joint decoding (`sort_verified`):
/// the decoder reads the segments, and each window's index into `verified`.
pub struct SortedVerified {
    sorted: Sorted<u32>,
    verified: Vec<Verified>,
}

/// Joint decoding of windows sorted once (`SortedVerified`) under grammar after grammar (the
/// calibration grid): `JointDecoder`'s chain (tested), a decoder's memory allocated once, and
/// the DP carrying window indices rather than whole windows.
pub struct GridDecoder {
    decoder: Decoder<u32>,
}

impl GridDecoder {
    /// As `JointDecoder::new`; the grammar is given to each `decode`.
    pub fn new(
        t: usize,
        models: &[&ActionModel],
        open: &[&OpenWorld],
        task_sizes: &[usize],
    ) -> Self {
        GridDecoder {
            decoder: joint_decoder(t, models, open, task_sizes, Grammar::default()),
        }
    }

    /// The chain `decode_verified` decodes with `grammar` over the windows of `sorted`.
    pub fn decode(&mut self, grammar: Grammar, sorted: &SortedVerified) -> Vec<Verified> {
        let (chain, _) = self.decoder.decode_sorted(grammar, &sorted.sorted);
        chain
            .into_iter()
            .map(|(_, i)| sorted.verified[i as usize])
            .collect()
    }
}

/// Every window of every model's pool verified (`verified[i][k]` for `pools[i][k]`): what
/// joint decoding reads, the same for every grammar.
pub fn verify_pools<P: AsRef<[Features]>>(
    evidence: &Evidence,
    pools: &[P],
    models: &[&ActionModel],
    open: &[&OpenWorld],
) -> Vec<Vec<Verified>> {
    pools
        .iter()
        .zip(models)
        .enumerate()
        .map(|(i, (p, m))| {
            let v = Verifier::new(i, m, open[i], evidence);
            p.as_ref().iter().map(|f| v.verify(f)).collect()
        })
        .collect()
}

/// The joint decoder's grammar from the models' calibration (fitted together, so equal; the
/// largest costs when models from different fits are mixed), for an observation sampled every
/// `dt` seconds (`seconds_per_sample`).
pub fn joint_grammar(open: &[&OpenWorld], dt: f64) -> Grammar {
    let most = |f: fn(&OpenWorld) -> f64| open.iter().map(|o| f(o)).fold(0.0, f64::max);
    grammar(
        most(|o| o.switch_cost),
        Some(most(|o| o.jump_cost.unwrap_or(f64::INFINITY))).filter(|c| c.is_finite()),
        open.iter()
            .map(|o| o.chain_bonus)
            .fold(f64::INFINITY, f64::min),
        most(|o| o.gap_cost),
        dt,
    )
}

/// Joint decoding's grammar from what `OpenWorld` stores: switch cost, jump cost (None: never),
/// chain bonus, gap cost per second, for an observation sampled every `dt` seconds.
pub fn grammar(switch: f64, jump: Option<f64>, bonus: f64, gap: f64, dt: f64) -> Grammar {
    Grammar {
        repeat: false,
        restart_cost: switch,
        jump_cost: jump.unwrap_or(f64::INFINITY),
        chain_bonus: bonus,
        gap_cost: gap * dt,
    }
}

/// The mean sample period of a recording in seconds (1 with fewer than two samples): what
/// turns a per-second cost into a per-sample one.
pub fn seconds_per_sample(rec: &Recording) -> f64 {
    match (rec.t.first(), rec.t.last()) {
        (Some(a), Some(b)) if rec.len() > 1 && b > a => (b - a) / (rec.len() - 1) as f64,
        _ => 1.0,
    }
}

/// Windows per block joint decoding retains (fitted together, so equal; the largest when
/// models from different fits are mixed).
pub fn joint_keep(open: &[&OpenWorld]) -> usize {
    open.iter()
        .map(|o| o.joint_keep)
        .max()
        .unwrap_or(KEEP_PER_BLOCK)
}

/// Joint decoding over already-retained pools (sorted by start) of an observation of `t`
/// samples every `dt` seconds (`seconds_per_sample`), fed chunk by chunk as the streaming
/// pass would, each chunk verified as it is fed (memory: the pools).
#[allow(clippy::too_many_arguments)]
pub fn decode_pools(
    t: usize,
    dt: f64,
    evidence: &Evidence,
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    open: &[&OpenWorld],
    task_sizes: &[usize],
    chunk: usize,
) -> Vec<Verified> {
    let grammar = joint_grammar(open, dt);
    let mut d = JointDecoder::new(t, models, open, task_sizes, grammar);
    by_chunk(
        t,
        chunk,
        pools,
        |f| f.start,
        |starts, part| {
            let verified = verify_pools(evidence, &part, models, open);
            let refs: Vec<&[Verified]> = verified.iter().map(Vec::as_slice).collect();
            d.push_chunk(starts, &refs);
        },
    );
    d.finish()
}

/// `decode_pools` over windows already verified (`verify_pools`), by a decoder made for their
/// observation (`JointDecoder::new`, or `reset` to another grammar): a grid of grammars then
/// verifies each window once and allocates the decoder's memory once.
pub fn decode_verified(
    d: &mut JointDecoder,
    verified: &[Vec<Verified>],
    chunk: usize,
) -> Vec<Verified> {
    by_chunk(
        d.t,
        chunk,
        verified,
        |v| v.features.start,
        |starts, part| d.push_chunk(starts, &part),
    );
    d.best_chain()
}

/// Windows already verified (`verify_pools`) of an observation of `t` samples, in the order
/// `decode_verified` pushes them chunk by chunk, sorted once for `GridDecoder::decode`.
pub fn sort_verified(t: usize, verified: &[Vec<Verified>], chunk: usize) -> SortedVerified {
    let mut pushed = Vec::with_capacity(verified.iter().map(Vec::len).sum());
    by_chunk(
        t,
        chunk,
        verified,
        |v| v.features.start,
        |_, part| pushed.extend(part.iter().flat_map(|c| c.iter()).copied()),
    );
    let segments = pushed.iter().zip(0u32..).map(|(d, i)| {
        let seg = Segment {
            action: d.model,
            start: d.features.start,
            end: d.features.end,
            value: d.margin,
        };
        (seg, i)
    });
    SortedVerified {
        sorted: Sorted::new(t, verified.len(), segments),
        verified: pushed,
    }
}

/// Per chunk of `chunk` starts, in order, each model's items starting in it (`pools` sorted
/// by start).
fn by_chunk<T>(
    t: usize,
    chunk: usize,
    pools: &[Vec<T>],
    start: impl Fn(&T) -> usize,
    mut visit: impl FnMut(std::ops::Range<usize>, Vec<&[T]>),
) {
    let chunk = chunk.max(1);
    for lo in (0..t).step_by(chunk) {
        let hi = (lo + chunk).min(t);
        let part = pools
            .iter()
            .map(|p| {
                let a = p.partition_point(|x| start(x) < lo);
                let b = p.partition_point(|x| start(x) < hi);
                &p[a..b]
            })
            .collect();
        visit(lo..hi, part);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(start: usize, end: usize) -> Features {
        Features {
            start,
            end,
            psm: 0.0,
            phmm_raw: 0.0,
            phmm_mean: 0.0,
            log_prior: 0.0,

            channels: 0.0,
        }
    }

    fn v(model: usize, start: usize, end: usize, margin: f64) -> Verified {
        Verified {
            model,
            features: f(start, end),
            score: 0.0,
            p: 0.5,
            margin,
        }
    }

    /// The grammar grid's path (windows sorted once, `decode_sorted`) decodes what
    /// `decode_verified` decodes chunk by chunk, on random verified pools of two tasks with
    /// learned successors, for random grammars and chunk sizes.
    #[test]
    fn sorted_decoding_equals_decoding_chunk_by_chunk() {
        let model = |task: &str, action: &str| -> ActionModel {
            let json = serde_json::json!({
                "format": "actionspot.model.v1", "task": task, "action": action,
                "length": {"min": 2, "max": 40},
                "psm": {"states": 2, "epsilon": 0.01, "p_event": [0.5, 0.5]},
                "phmm": {"states": 1, "dim": 3, "param_dim": 3, "theta": "mean_xyz",
                         "initial": [1.0], "transition": [[1.0]],
                         "w": [[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]],
                         "b": [[0.0, 0.0, 0.0]],
                         "cov": [[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]]}
            });
            let file: crate::model::ModelFile = serde_json::from_value(json).unwrap();
            file.check().unwrap()
        };
        let models = [
            model("x", "a"),
            model("x", "b"),
            model("y", "c"),
            model("y", "d"),
            model("y", "e"),
        ];
        let refs: Vec<&ActionModel> = models.iter().collect();
        let sizes = [2, 3];
        let mut rng = crate::rng::Rng::new(5);
        for case in 0..60 {
            let opens: Vec<OpenWorld> = models
                .iter()
                .map(|m| {
                    let mut o = fit(&[], 0, None, false);
                    o.next = ["a", "b", "c", "d", "e"]
                        .iter()
                        .filter(|_| rng.bernoulli(0.5))
                        .map(|a| a.to_string())
                        .filter(|a| m.task == "y" || a.as_str() < "c")
                        .collect();
                    o
                })
                .collect();
            let open: Vec<&OpenWorld> = opens.iter().collect();
            let t = 50 + rng.below(400) as usize;
            let verified: Vec<Vec<Verified>> = (0..models.len())
                .map(|i| {
                    let mut p: Vec<Verified> = (0..rng.below(300))
                        .map(|_| {
                            let a = rng.below(t as u64) as usize;
                            let b = (a + 1 + rng.below(39) as usize).min(t - 1);
                            v(i, a, b, (rng.range(-4.0, 3.0) * 8.0).round() / 8.0)
                        })
                        .collect();
                    p.sort_by_key(|d| (d.features.start, d.features.end));
                    p.dedup_by_key(|d| (d.features.start, d.features.end));
                    p
                })
                .collect();
            let chunk = 1 + rng.below(120) as usize;
            let sorted = sort_verified(t, &verified, chunk);
            let jump = rng.bernoulli(0.5).then(|| rng.range(0.0, 2.0));
            let g = grammar(
                rng.range(0.0, 3.0),
                jump,
                rng.range(0.0, 4.0),
                rng.range(0.0, 2.0),
                0.05,
            );
            let mut d = JointDecoder::new(t, &refs, &open, &sizes, g);
            let chunked = decode_verified(&mut d, &verified, chunk);
            let mut e = GridDecoder::new(t, &refs, &open, &sizes);
            e.decode(Grammar::default(), &sorted);
            assert_eq!(e.decode(g, &sorted), chunked, "case {case}");
        }
    }

    #[test]
    fn competition_gives_shared_time_to_the_best_margin() {
        let kept = compete(vec![
            v(0, 0, 19, 1.0),
            v(1, 5, 24, 2.0),  // claims most of model 0's time, better margin: wins
            v(2, 22, 40, 0.5), // overlaps model 1 by 3 samples only: kept
            v(0, 60, 70, 0.1),
        ]);
        let got: Vec<(usize, usize)> = kept.iter().map(|d| (d.model, d.features.start)).collect();
        assert_eq!(got, vec![(1, 5), (2, 22), (0, 60)]);
    }

    #[test]
    fn platt_scaling_is_calibrated_and_finite_on_all_hits() {
        // Hits more likely at larger margins: P(hit | m) = sigmoid(2 m - 1).
        let mut rng = crate::rng::Rng::new(9);
        let dets: Vec<(f64, bool)> = (0..4000)
            .map(|_| {
                let m = 3.0 * rng.normal();
                (m, rng.uniform() < sigmoid(2.0 * m - 1.0))
            })
            .collect();
        let [a, b] = fit_platt(&dets);
        assert!((a - 2.0).abs() < 0.3 && (b + 1.0).abs() < 0.3, "{a} {b}");
        // Every detection a hit: finite, constant (N + 1) / (N + 2).
        let all: Vec<(f64, bool)> = (0..98).map(|k| (k as f64 * 0.1, true)).collect();
        let [a, b] = fit_platt(&all);
        assert!(a.abs() < 1e-6, "{a}");
        assert!((sigmoid(b) - 99.0 / 100.0).abs() < 1e-6, "{b}");
        let mut o: OpenWorld = serde_json::from_str(
            r#"{"background":null,"verifier":[0,0,0,0,0,0,0,0],"accept":0.5,
                "positives":1,"negatives":1,"train_f1":1}"#,
        )
        .unwrap();
        assert_eq!(confidence(&o, 1.0), None);
        o.confidence = Some([a, b]);
        let c = confidence(&o, 1.0).unwrap();
        assert!((0.0..=1.0).contains(&c));
    }

    #[test]
    fn logistic_separates_and_accept_maximises_f1() {
        let mut rng = crate::rng::Rng::new(4);
        let examples: Vec<Example> = (0..400)
            .map(|k| {
                let hit = k % 5 == 0;
                let shift = if hit { 2.0 } else { -1.0 };
                Example {
                    x: [shift + rng.normal(), rng.normal(), 0.0, 0.0, 0.0, 0.0, 0.0],
                    hit,
                }
            })
            .collect();
        let w = fit_logistic(&examples, true);
        assert!(w[1] > 1.0, "margin is the informative feature: {w:?}");
        assert!(w[2].abs() < 0.5 * w[1], "noise feature: {w:?}");
        let (accept, f1) = fit_accept(&examples, &w, 80);
        assert!(f1 > 0.85 && accept > 0.0 && accept < 1.0, "{accept} {f1}");
        // Without the background feature its coefficient is exactly 0.
        assert_eq!(fit_logistic(&examples, false)[2], 0.0);
    }
}
