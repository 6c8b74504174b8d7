//! Recognition of presegmented actions (Section 3.2, Figs. 18 and 20) and unknown-action
//! rejection (Section 2.3).
//!
//! Every labelled segment (example) of every recording is scored by every action model of every
//! task.
//!
//! **PSM, exact subset average.** The paper averages each likelihood over all models trained
//! on subsets of about 3/4 of the *other* examples of the model's action (C(20, 15) = 15,504
//! models for box opening). The PSM score is a sum over bins and bin i's parameter depends only
//! on how many subset examples have an event there, which is hypergeometric: with N other
//! examples, K_i of them with an event in bin i and subsets of m, X_i ~ Hyp(N, K_i, m) and
//! `p_i = clamp(X_i / m, eps, 1 - eps)`. So the average over all C(N, m) models is exactly
//! `sum_i E[O_i ? ln p_i : ln(1 - p_i)]`, a short sum per bin ([`expected_score`]). For an
//! example of another action the "other examples" are all n examples of the model's action.
//! m = round(3/4 N) (at least 1). Leave-one-out is the same formula with m = N (one model).
//!
//! **PHMM (Section 3.2.2).** A seeded random 3/4 split per action; PHMMs trained on the train
//! part score every held-out example of every action (forward log-likelihood, raw and per
//! sample).
//!
//! **Rejection (Section 2.3).** A model's threshold is the lowest held-out likelihood among
//! examples of its own action. The false-reject rate is measured by leave-one-out over those
//! held-out scores (each own example against the threshold of the others); the false-accept
//! rate presents the examples of the *other tasks* as unknown actions.

use crate::analysis::dtw;
use crate::data::dataset::Task;
use crate::data::recording::Run;
use crate::error::{Error, Result};
use crate::model::phase::occupancy;
use crate::model::phmm::{self, theta_of, TrainOptions};
use crate::model::psm::bin_counts;
use crate::rng::{fnv1a, Rng};
use serde::Serialize;
use std::collections::HashMap;

/// One action of one task: a model column and a class of rows.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Class {
    /// Task name.
    pub task: String,
    /// Action name (a label value of the task).
    pub action: String,
}

impl Class {
    /// `task/action`: the class's row and column name in matrices and reports.
    pub fn label(&self) -> String {
        format!("{}/{}", self.task, self.action)
    }
}

/// One labelled segment.
#[derive(Clone, Debug)]
pub struct ExampleRef {
    /// Index into the corpus's `classes`.
    pub class: usize,
    /// Index into the corpus's `tasks`.
    pub task: usize,
    /// Index into that task's recordings.
    pub recording: usize,
    /// Samples of that recording the example covers.
    pub run: Run,
    /// `task/action/recording/start-end`.
    pub label: String,
}

/// Every example of every action of every task, grouped by class.
pub struct Corpus<'a> {
    /// The dataset the examples point into.
    pub tasks: &'a [Task],
    /// Every action of every task, in task then action order: the models' columns.
    pub classes: Vec<Class>,
    /// Task index of each class.
    pub class_task: Vec<usize>,
    /// Every example, grouped by class in class order: the matrices' rows.
    pub examples: Vec<ExampleRef>,
    /// Per class, the indices of its examples in `examples`.
    pub by_class: Vec<Vec<usize>>,
}

impl<'a> Corpus<'a> {
    /// Classes need at least `min_examples` examples each.
    pub fn new(tasks: &'a [Task], min_examples: usize) -> Result<Corpus<'a>> {
        let mut classes = Vec::new();
        let mut class_task = Vec::new();
        let mut examples = Vec::new();
        let mut by_class = Vec::new();
        for (ti, task) in tasks.iter().enumerate() {
            let all: Vec<usize> = (0..task.recordings.len()).collect();
            for action in task.actions() {
                let c = classes.len();
                let exs = task.examples(&action, &all);
                if exs.len() < min_examples {
                    return Err(Error::usage(format!(
                        "task {:?}, action {:?}: {} example(s), recognition needs at least {}",
                        task.name,
                        action,
                        exs.len(),
                        min_examples
                    )));
                }
                let mut ids = Vec::new();
                for e in exs {
                    ids.push(examples.len());
                    examples.push(ExampleRef {
                        class: c,
                        task: ti,
                        recording: e.recording,
                        run: e.run,
                        label: format!(
                            "{}/{}/{}/{}-{}",
                            task.name,
                            action,
                            task.recordings[e.recording].name,
                            e.run.start,
                            e.run.end
                        ),
                    });
                }
                by_class.push(ids);
                classes.push(Class {
                    task: task.name.clone(),
                    action,
                });
                class_task.push(ti);
            }
        }
        if classes.is_empty() {
            return Err(Error::usage("the dataset has no labelled actions"));
        }
        Ok(Corpus {
            tasks,
            classes,
            class_task,
            examples,
            by_class,
        })
    }

    /// Semantic events of example `e`.
    pub fn events(&self, e: usize) -> &[bool] {
        let x = &self.examples[e];
        &self.tasks[x.task].recordings[x.recording].rec.event[x.run.start..=x.run.end]
    }

    /// Hand positions of example `e`.
    pub fn xyz(&self, e: usize) -> &[[f64; 3]] {
        let x = &self.examples[e];
        &self.tasks[x.task].recordings[x.recording].rec.xyz[x.run.start..=x.run.end]
    }

    /// `Class::label` of every class, in column order.
    pub fn class_labels(&self) -> Vec<String> {
        self.classes.iter().map(Class::label).collect()
    }
}

/// How many of the N other examples a training subset holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// The paper's: every subset of round(3/4 N) of the other examples, averaged exactly.
    Subsets,
    /// Leave-one-out: one model on all other examples.
    Loo,
}

impl Protocol {
    /// Examples per training subset drawn from `n_others` other examples: round(3/4 N) clamped to
    /// `1..=N` for the paper's subsets, all N for leave-one-out.
    pub fn subset_size(self, n_others: usize) -> usize {
        match self {
            Protocol::Subsets => ((0.75 * n_others as f64).round() as usize).clamp(1, n_others),
            Protocol::Loo => n_others,
        }
    }
}

/// Phase mapping used for the PSM masks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum PhaseMode {
    /// Eq. (2): uniform scaling of time. The default: the search maps windows uniformly.
    #[default]
    Uniform,
    /// Section 3.3: DTW onto the action's medoid trajectory (see `dtw.rs`).
    Dtw,
}

impl std::str::FromStr for PhaseMode {
    type Err = crate::error::Error;

    /// The names the CLI's `--phase` and Python's `phase=` take.
    fn from_str(s: &str) -> crate::error::Result<Self> {
        match s {
            "uniform" => Ok(PhaseMode::Uniform),
            "dtw" => Ok(PhaseMode::Dtw),
            o => Err(crate::error::Error::usage(format!(
                "unknown phase mapping {o:?} (uniform, dtw)"
            ))),
        }
    }
}

/// ln n! for n = 0..=max.
fn ln_factorials(max: usize) -> Vec<f64> {
    let mut v = vec![0.0; max + 1];
    for k in 1..=max {
        v[k] = v[k - 1] + (k as f64).ln();
    }
    v
}

/// Per bin, (E[ln p_i], E[ln(1 - p_i)]) over the subsets of size m of N examples of which
/// `counts[i]` have an event in bin i: X ~ Hypergeometric(N, K_i, m), p_i = clamp(X/m).
pub fn expected_logs(counts: &[usize], n: usize, m: usize, eps: f64) -> Vec<(f64, f64)> {
    assert!(m >= 1 && m <= n, "subset size {m} of {n}");
    let lf = ln_factorials(n);
    let ln_c = |a: usize, b: usize| lf[a] - lf[b] - lf[a - b];
    let total = ln_c(n, m);
    counts
        .iter()
        .map(|&k_i| {
            let lo = m.saturating_sub(n - k_i);
            let hi = k_i.min(m);
            let (mut ep, mut eq) = (0.0, 0.0);
            for x in lo..=hi {
                let w = (ln_c(k_i, x) + ln_c(n - k_i, m - x) - total).exp();
                let p = (x as f64 / m as f64).clamp(eps, 1.0 - eps);
                ep += w * p.ln();
                eq += w * (1.0 - p).ln();
            }
            (ep, eq)
        })
        .collect()
}

/// The exact average of Eq. (15) over every PSM trained on a subset of m of the training
/// masks, for an observation with occupancy `mask`.
pub fn expected_score(train_masks: &[u64], ns: usize, m: usize, eps: f64, mask: u64) -> f64 {
    let counts: Vec<usize> = (0..ns)
        .map(|i| train_masks.iter().filter(|&&t| t >> i & 1 == 1).count())
        .collect();
    score_with(&expected_logs(&counts, train_masks.len(), m, eps), mask)
}

fn score_with(logs: &[(f64, f64)], mask: u64) -> f64 {
    let mut s = 0.0;
    for (i, &(ep, eq)) in logs.iter().enumerate() {
        s += if mask >> i & 1 == 1 { ep } else { eq };
    }
    s
}

/// A score matrix: rows = examples, columns = models.
#[derive(Clone, Debug, Serialize)]
pub struct Matrix {
    /// Row names: each example's `task/action/recording/start-end`.
    pub rows: Vec<String>,
    /// Class index of each row (into `columns`).
    pub row_class: Vec<usize>,
    /// Column names: each model's `task/action`.
    pub columns: Vec<String>,
    /// `values[row][column]`: the model's log-likelihood of the example (higher: more alike).
    pub values: Vec<Vec<f64>>,
}

impl Matrix {
    /// CSV: header `example,<model>...`, one row per example.
    pub fn to_csv(&self) -> Vec<u8> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let mut head = vec!["example".to_string()];
        head.extend(self.columns.iter().cloned());
        // Writing to a Vec cannot fail.
        let _ = w.write_record(&head);
        for (r, row) in self.rows.iter().zip(&self.values) {
            let mut rec = vec![r.clone()];
            rec.extend(row.iter().map(|v| format!("{v}")));
            let _ = w.write_record(&rec);
        }
        w.into_inner().unwrap_or_default()
    }
}

/// Argmax classification of a matrix.
#[derive(Clone, Debug, Serialize)]
pub struct Classification {
    /// Fraction of rows whose best model (over all tasks) is their own action's.
    pub accuracy: f64,
    /// The same, choosing only among the models of the row's own task.
    pub within_task_accuracy: f64,
    /// `confusion[true][predicted]` counts (all-task argmax), in column order.
    pub confusion: Vec<Vec<usize>>,
}

/// Argmax, first on ties; NaN never wins.
fn argmax(v: impl Iterator<Item = (usize, f64)>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, x) in v {
        if x.is_nan() {
            continue;
        }
        if best.is_none_or(|(_, b)| x > b) {
            best = Some((i, x));
        }
    }
    best.map(|b| b.0)
}

/// Classification figures of a score matrix: argmax over all models and within the row's
/// task (`class_task`: task index of each class); NaN scores never win.
pub fn classify(m: &Matrix, class_task: &[usize]) -> Classification {
    let k = m.columns.len();
    let mut confusion = vec![vec![0usize; k]; k];
    let (mut ok, mut ok_task) = (0usize, 0usize);
    for (row, &c) in m.values.iter().zip(&m.row_class) {
        if let Some(p) = argmax(row.iter().copied().enumerate()) {
            confusion[c][p] += 1;
            ok += (p == c) as usize;
        }
        let own = argmax(
            row.iter()
                .copied()
                .enumerate()
                .filter(|(j, _)| class_task[*j] == class_task[c]),
        );
        ok_task += (own == Some(c)) as usize;
    }
    let n = m.rows.len().max(1) as f64;
    Classification {
        accuracy: ok as f64 / n,
        within_task_accuracy: ok_task as f64 / n,
        confusion,
    }
}

/// Rejection statistics of one model.
#[derive(Clone, Debug, Serialize)]
pub struct ModelRejection {
    /// The model's `task/action`.
    pub model: String,
    /// The lowest held-out likelihood of the model's own examples.
    pub threshold: f64,
    /// Examples of the model's own action scored.
    pub own_examples: usize,
    /// Own examples below the leave-one-out threshold of the others.
    pub false_rejects: usize,
    /// `false_rejects / own_examples`.
    pub frr: f64,
    /// Examples of other tasks presented as unknown actions.
    pub unknown_examples: usize,
    /// Examples of other tasks that reached the threshold.
    pub false_accepts: usize,
    /// `false_accepts / unknown_examples`.
    pub far: f64,
}

/// Unknown-action rejection (Section 2.3) of a score matrix, per model and for the system.
#[derive(Clone, Debug, Serialize)]
pub struct Rejection {
    /// Per model, in column order.
    pub per_model: Vec<ModelRejection>,
    /// All own-example decisions pooled.
    pub frr: f64,
    /// Per example: accepted by at least one model of another task (the system's view: the
    /// example's own task is unknown to it).
    pub system_far: f64,
    /// Mean of the per-model FARs.
    pub mean_model_far: f64,
}

/// Rejection figures of a score matrix (the module doc's protocol); `class_task` is the task
/// index of each class.
pub fn rejection(m: &Matrix, class_task: &[usize]) -> Rejection {
    let k = m.columns.len();
    let mut per_model = Vec::new();
    let (mut rej_total, mut own_total) = (0usize, 0usize);
    let mut thresholds = vec![f64::INFINITY; k];
    for c in 0..k {
        let own: Vec<f64> = m
            .values
            .iter()
            .zip(&m.row_class)
            .filter(|(_, &rc)| rc == c)
            .map(|(row, _)| row[c])
            .collect();
        let threshold = own.iter().copied().fold(f64::INFINITY, f64::min);
        thresholds[c] = threshold;
        let mut false_rejects = 0;
        for (i, &s) in own.iter().enumerate() {
            let others = own
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, &v)| v)
                .fold(f64::INFINITY, f64::min);
            // With no other own example there is no threshold to fail.
            if others.is_finite() && s < others {
                false_rejects += 1;
            }
        }
        let unknown: Vec<f64> = m
            .values
            .iter()
            .zip(&m.row_class)
            .filter(|(_, &rc)| class_task[rc] != class_task[c])
            .map(|(row, _)| row[c])
            .collect();
        let false_accepts = unknown.iter().filter(|&&s| s >= threshold).count();
        rej_total += false_rejects;
        own_total += own.len();
        per_model.push(ModelRejection {
            model: m.columns[c].clone(),
            threshold,
            own_examples: own.len(),
            false_rejects,
            frr: false_rejects as f64 / own.len().max(1) as f64,
            unknown_examples: unknown.len(),
            false_accepts,
            far: false_accepts as f64 / unknown.len().max(1) as f64,
        });
    }
    let mut accepted = 0usize;
    let mut presented = 0usize;
    for (row, &rc) in m.values.iter().zip(&m.row_class) {
        let foreign: Vec<usize> = (0..k)
            .filter(|&c| class_task[c] != class_task[rc])
            .collect();
        if foreign.is_empty() {
            continue;
        }
        presented += 1;
        accepted += foreign.iter().any(|&c| row[c] >= thresholds[c]) as usize;
    }
    let mean_model_far =
        per_model.iter().map(|r| r.far).sum::<f64>() / per_model.len().max(1) as f64;
    Rejection {
        per_model,
        frr: rej_total as f64 / own_total.max(1) as f64,
        system_far: accepted as f64 / presented.max(1) as f64,
        mean_model_far,
    }
}

/// Occupancy masks under a phase mapping, with the DTW alignments cached.
pub struct Phases<'c, 'a> {
    corpus: &'c Corpus<'a>,
    ns: usize,
    mode: PhaseMode,
    band: f64,
    /// Within-class normalised DTW costs (DTW mode only).
    class_cost: Vec<Vec<Vec<f64>>>,
    cache: HashMap<(usize, usize), u64>,
}

impl<'c, 'a> Phases<'c, 'a> {
    /// Masks of the corpus's examples over `ns` bins under `mode`; in DTW mode the within-class
    /// DTW costs (band `band`) are computed here, once.
    pub fn new(corpus: &'c Corpus<'a>, ns: usize, mode: PhaseMode, band: f64) -> Self {
        let class_cost = match mode {
            PhaseMode::Uniform => Vec::new(),
            PhaseMode::Dtw => {
                use rayon::prelude::*;
                corpus
                    .by_class
                    .par_iter()
                    .map(|ids| {
                        let cen: Vec<Vec<[f64; 3]>> =
                            ids.iter().map(|&e| dtw::centred(corpus.xyz(e))).collect();
                        let n = ids.len();
                        let mut c = vec![vec![0.0; n]; n];
                        for a in 0..n {
                            for b in a + 1..n {
                                let d = dtw::align(&cen[a], &cen[b], band).normalised_cost;
                                c[a][b] = d;
                                c[b][a] = d;
                            }
                        }
                        c
                    })
                    .collect()
            }
        };
        Phases {
            corpus,
            ns,
            mode,
            band,
            class_cost,
            cache: HashMap::new(),
        }
    }

    /// The reference example of class c when example `exclude` is held out (DTW only).
    pub fn reference(&self, c: usize, exclude: Option<usize>) -> Option<usize> {
        if self.mode == PhaseMode::Uniform {
            return None;
        }
        let ids = &self.corpus.by_class[c];
        let cands: Vec<usize> = (0..ids.len())
            .filter(|&i| Some(ids[i]) != exclude)
            .collect();
        Some(ids[dtw::medoid(&self.class_cost[c], &cands)])
    }

    /// Mask of example e on the phase of `reference` (uniform phase when None).
    pub fn mask(&mut self, e: usize, reference: Option<usize>) -> u64 {
        let Some(r) = reference else {
            return occupancy(self.corpus.events(e), self.ns);
        };
        if let Some(&m) = self.cache.get(&(e, r)) {
            return m;
        }
        let x = dtw::centred(self.corpus.xyz(e));
        let rr = dtw::centred(self.corpus.xyz(r));
        let a = dtw::align(&x, &rr, self.band);
        let m = dtw::warped_mask(self.corpus.events(e), &a.path, rr.len(), self.ns);
        self.cache.insert((e, r), m);
        m
    }

    /// Masks of many examples on one reference, aligning the uncached ones in parallel.
    pub fn masks(&mut self, es: &[usize], reference: Option<usize>) -> Vec<u64> {
        if let Some(r) = reference {
            use rayon::prelude::*;
            let todo: Vec<usize> = es
                .iter()
                .copied()
                .filter(|e| !self.cache.contains_key(&(*e, r)))
                .collect();
            let corpus = self.corpus;
            let (band, ns) = (self.band, self.ns);
            let rr = dtw::centred(corpus.xyz(r));
            let done: Vec<(usize, u64)> = todo
                .par_iter()
                .map(|&e| {
                    let a = dtw::align(&dtw::centred(corpus.xyz(e)), &rr, band);
                    (e, dtw::warped_mask(corpus.events(e), &a.path, rr.len(), ns))
                })
                .collect();
            for (e, m) in done {
                self.cache.insert((e, r), m);
            }
        }
        es.iter().map(|&e| self.mask(e, reference)).collect()
    }
}

/// The PSM recognition matrix (Fig. 18): every example by every action model.
pub fn psm_matrix(
    corpus: &Corpus,
    ns: usize,
    eps: f64,
    protocol: Protocol,
    mode: PhaseMode,
    band: f64,
) -> Matrix {
    let mut ph = Phases::new(corpus, ns, mode, band);
    let n_rows = corpus.examples.len();
    let k = corpus.classes.len();
    let mut values = vec![vec![0.0; k]; n_rows];
    let all: Vec<usize> = (0..n_rows).collect();
    for c in 0..k {
        let ids = corpus.by_class[c].clone();
        // Rows of other actions: the model's "other examples" are all of its examples.
        let r = ph.reference(c, None);
        let train = ph.masks(&ids, r);
        let m = protocol.subset_size(train.len());
        let counts = bin_counts(&train, ns);
        let logs = expected_logs(&counts, train.len(), m, eps);
        let rows = ph.masks(&all, r);
        for e in 0..n_rows {
            if corpus.examples[e].class != c {
                values[e][c] = score_with(&logs, rows[e]);
            }
        }
        // Own rows: the other examples of the action, the reference chosen without the row.
        for &e in &ids {
            let r = ph.reference(c, Some(e));
            let others: Vec<usize> = ids.iter().copied().filter(|&x| x != e).collect();
            let train = ph.masks(&others, r);
            let m = protocol.subset_size(train.len());
            let mask = ph.mask(e, r);
            values[e][c] = expected_score(&train, ns, m, eps, mask);
        }
    }
    Matrix {
        rows: corpus.examples.iter().map(|e| e.label.clone()).collect(),
        row_class: corpus.examples.iter().map(|e| e.class).collect(),
        columns: corpus.class_labels(),
        values,
    }
}

/// Clamped event probabilities of a PSM trained on all examples of each class under a phase
/// mapping (the reference is the medoid of all examples in DTW mode).
pub fn full_models(
    corpus: &Corpus,
    ns: usize,
    eps: f64,
    mode: PhaseMode,
    band: f64,
) -> Vec<Vec<f64>> {
    let mut ph = Phases::new(corpus, ns, mode, band);
    (0..corpus.classes.len())
        .map(|c| {
            let ids = corpus.by_class[c].clone();
            let r = ph.reference(c, None);
            let masks = ph.masks(&ids, r);
            let n = masks.len() as f64;
            bin_counts(&masks, ns)
                .iter()
                .map(|&k| (k as f64 / n).clamp(eps, 1.0 - eps))
                .collect()
        })
        .collect()
}

/// Seeded split of one class's examples into (train, held-out), round(3/4 n) training (at
/// least 2, at least 1 held out).
pub fn split_examples(ids: &[usize], seed: u64, label: &str) -> (Vec<usize>, Vec<usize>) {
    let mut idx = ids.to_vec();
    Rng::derive(seed, fnv1a(label)).shuffle(&mut idx);
    let n = idx.len();
    let n_train = ((0.75 * n as f64).round() as usize).clamp(2, n - 1);
    let mut train = idx[..n_train].to_vec();
    let mut test = idx[n_train..].to_vec();
    train.sort_unstable();
    test.sort_unstable();
    (train, test)
}

/// Trajectory-only recognition (Section 3.2.2, Fig. 20).
#[derive(Clone, Debug, Serialize)]
pub struct PhmmRecognition {
    /// Seed of the per-action train/held-out split.
    pub seed: u64,
    /// PHMM states of every model.
    pub phmm_states: usize,
    /// Training examples per class.
    pub train_examples: Vec<usize>,
    /// Forward log-likelihood.
    pub raw: Matrix,
    /// The same divided by the segment's sample count.
    pub mean: Matrix,
}

/// Trajectory-only recognition: per action, PHMMs trained on a seeded 3/4 of its examples
/// score every held-out example of every action (raw and per sample).
pub fn phmm_recognition(
    corpus: &Corpus,
    seed: u64,
    phmm_states: usize,
    warn: &mut dyn FnMut(String),
) -> Result<PhmmRecognition> {
    use rayon::prelude::*;
    let k = corpus.classes.len();
    let splits: Vec<(Vec<usize>, Vec<usize>)> = (0..k)
        .map(|c| split_examples(&corpus.by_class[c], seed, &corpus.classes[c].label()))
        .collect();
    let opts = TrainOptions {
        states: phmm_states,
        ..Default::default()
    };
    let trained: Vec<Result<(phmm::Phmm, phmm::TrainReport)>> = (0..k)
        .into_par_iter()
        .map(|c| {
            let xs: Vec<&[[f64; 3]]> = splits[c].0.iter().map(|&e| corpus.xyz(e)).collect();
            phmm::train(&xs, &opts).map_err(|e| e.context(corpus.classes[c].label()))
        })
        .collect();
    let mut models = Vec::new();
    for (c, t) in trained.into_iter().enumerate() {
        let (m, rep) = t?;
        for w in rep.warnings {
            warn(format!("warning: {}: {w}", corpus.classes[c].label()));
        }
        models.push(m);
    }
    let mut rows: Vec<usize> = splits.iter().flat_map(|s| s.1.iter().copied()).collect();
    rows.sort_unstable();
    let raw: Vec<Vec<f64>> = rows
        .par_iter()
        .map(|&e| {
            let x = corpus.xyz(e);
            let theta = theta_of(x);
            models.iter().map(|m| m.forward(x, theta)).collect()
        })
        .collect();
    let mean: Vec<Vec<f64>> = rows
        .iter()
        .zip(&raw)
        .map(|(&e, r)| {
            let n = corpus.xyz(e).len() as f64;
            r.iter().map(|v| v / n).collect()
        })
        .collect();
    let mk = |values: Vec<Vec<f64>>| Matrix {
        rows: rows
            .iter()
            .map(|&e| corpus.examples[e].label.clone())
            .collect(),
        row_class: rows.iter().map(|&e| corpus.examples[e].class).collect(),
        columns: corpus.class_labels(),
        values,
    };
    Ok(PhmmRecognition {
        seed,
        phmm_states: models.iter().map(|m| m.states()).max().unwrap_or(0),
        train_examples: splits.iter().map(|s| s.0.len()).collect(),
        raw: mk(raw),
        mean: mk(mean),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::psm::Psm;

    /// All m-subsets of 0..n, in lexicographic order.
    fn subsets(n: usize, m: usize) -> Vec<Vec<usize>> {
        fn rec(start: usize, n: usize, m: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
            if cur.len() == m {
                out.push(cur.clone());
                return;
            }
            for i in start..n {
                cur.push(i);
                rec(i + 1, n, m, cur, out);
                cur.pop();
            }
        }
        let mut out = Vec::new();
        rec(0, n, m, &mut Vec::new(), &mut out);
        out
    }

    /// An event sequence of `len` samples whose occupancy (Ns bins) is exactly `mask`.
    fn events_for(mask: u64, ns: usize, len: usize) -> Vec<bool> {
        let off = crate::model::phase::bin_offsets(len, ns);
        let mut ev = vec![false; len];
        for i in 0..ns {
            if mask >> i & 1 == 1 {
                ev[off[i]] = true;
            }
        }
        assert_eq!(occupancy(&ev, ns), mask);
        ev
    }

    #[test]
    fn exact_average_equals_brute_force_enumeration() {
        let ns = 5;
        let mut rng = Rng::new(7);
        for n in 2..=9usize {
            for eps in [0.01, 0.1] {
                let masks: Vec<u64> = (0..n).map(|_| rng.below(1 << ns)).collect();
                let events: Vec<Vec<bool>> = masks.iter().map(|&m| events_for(m, ns, 23)).collect();
                for m in 1..=n {
                    let obs = rng.below(1 << ns);
                    let subs = subsets(n, m);
                    let brute: f64 = subs
                        .iter()
                        .map(|s| {
                            let ex: Vec<&[bool]> = s.iter().map(|&i| &events[i][..]).collect();
                            Psm::train(&ex, ns, eps).unwrap().score_mask(obs)
                        })
                        .sum::<f64>()
                        / subs.len() as f64;
                    let exact = expected_score(&masks, ns, m, eps, obs);
                    assert!(
                        (brute - exact).abs() < 1e-10 * brute.abs().max(1.0),
                        "n {n} m {m} eps {eps}: brute {brute} exact {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn loo_is_the_single_model_on_all_others() {
        let ns = 4;
        let masks = [0b0011u64, 0b0110, 0b0010, 0b1111];
        let ev: Vec<Vec<bool>> = masks.iter().map(|&m| events_for(m, ns, 9)).collect();
        let ex: Vec<&[bool]> = ev.iter().map(|e| &e[..]).collect();
        let psm = Psm::train(&ex, ns, 0.01).unwrap();
        let m = Protocol::Loo.subset_size(4);
        assert_eq!(m, 4);
        assert_eq!(Protocol::Subsets.subset_size(20), 15);
        assert_eq!(Protocol::Subsets.subset_size(1), 1);
        for obs in 0..16 {
            let a = expected_score(&masks, ns, m, 0.01, obs);
            assert!((a - psm.score_mask(obs)).abs() < 1e-12);
        }
    }

    fn matrix(values: Vec<Vec<f64>>, row_class: Vec<usize>) -> Matrix {
        Matrix {
            rows: (0..values.len()).map(|i| format!("r{i}")).collect(),
            columns: vec!["t0/a".into(), "t0/b".into(), "t1/c".into()],
            row_class,
            values,
        }
    }

    #[test]
    fn classification_and_rejection_by_hand() {
        let class_task = [0, 0, 1];
        let m = matrix(
            vec![
                vec![-1.0, -3.0, -2.0], // a, right
                vec![-2.0, -4.0, -1.0], // a, predicted c (wrong), within task a (right)
                vec![-5.0, -1.0, -9.0], // b, right
                vec![-3.0, -2.0, -0.5], // b, predicted c, within task b
                vec![-4.0, -4.5, -1.0], // c, right
                vec![-1.0, -6.0, -3.0], // c, predicted a
            ],
            vec![0, 0, 1, 1, 2, 2],
        );
        let c = classify(&m, &class_task);
        assert!((c.accuracy - 3.0 / 6.0).abs() < 1e-12);
        // Within task: rows 0,1,2,3 right; rows 4,5 are the only model of task 1 -> right.
        assert!((c.within_task_accuracy - 1.0).abs() < 1e-12);
        assert_eq!(c.confusion[0], vec![1, 0, 1]);
        assert_eq!(c.confusion[2], vec![1, 0, 1]);
        let r = rejection(&m, &class_task);
        // Model a: own scores -1, -2 -> threshold -2; LOO: -2 < -1 rejected, -1 >= -2 kept.
        let a = &r.per_model[0];
        assert_eq!((a.threshold, a.false_rejects, a.own_examples), (-2.0, 1, 2));
        // Unknowns for a are rows 4, 5 (task 1): -4 < -2, -1 >= -2 -> one false accept.
        assert_eq!((a.unknown_examples, a.false_accepts), (2, 1));
        // Model c: own -1, -3 -> threshold -3; unknown rows 0..4: -2, -1, -9, -0.5 -> 3 accepted.
        let cm = &r.per_model[2];
        assert_eq!(
            (cm.threshold, cm.false_accepts, cm.unknown_examples),
            (-3.0, 3, 4)
        );
        // FRR pooled: a 1, b (-1,-2: -2 rejected) 1, c (-1,-3) 1 of 6.
        assert!((r.frr - 0.5).abs() < 1e-12);
        // System FAR: row 0 by c? -2 >= -3 yes ... every row accepted except row 2 (c: -9) and
        // row 4 (a: -4 < -2, b: -4.5 < b's threshold -2) -> 4 of 6.
        assert!((r.system_far - 4.0 / 6.0).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn csv_has_a_header_and_one_line_per_row() {
        let m = matrix(vec![vec![-1.0, -2.5, 0.0]], vec![0]);
        let text = String::from_utf8(m.to_csv()).unwrap();
        assert_eq!(text, "example,t0/a,t0/b,t1/c\nr0,-1,-2.5,0\n");
    }

    #[test]
    fn example_split_is_seeded_and_three_quarters() {
        let ids: Vec<usize> = (10..30).collect();
        let (tr, te) = split_examples(&ids, 3, "x/a");
        assert_eq!((tr.len(), te.len()), (15, 5));
        assert_eq!(split_examples(&ids, 3, "x/a").0, tr);
        let (tr, te) = split_examples(&[1, 2, 3], 3, "x/a");
        assert_eq!((tr.len(), te.len()), (2, 1));
    }
}
