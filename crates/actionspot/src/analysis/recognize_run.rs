//! Recognition of whole demonstrations as a library call (`recognize`, the report): the PSM,
//! DTW and PHMM distance matrices with their classification and rejection figures, the models'
//! histogram distances, and the DTW phase mapping applied to trained models.

use crate::analysis::compare::{self, DISTANCES};
use crate::analysis::recognize::{
    self, Classification, Corpus, Matrix, PhaseMode, Protocol, Rejection,
};
use crate::data::dataset::Task;
use crate::error::{Error, Result};
use crate::model::ActionModel;
use crate::params::ParamGuard;
use crate::train::TrainConfig;
use serde_json::{json, Value};

fn to_value<T: serde::Serialize>(t: &T) -> Value {
    serde_json::to_value(t).unwrap_or(Value::Null)
}

/// Settings of `recognize`.
#[derive(Clone, Debug)]
pub struct RecognizeArgs {
    /// Seed of the PHMM split.
    pub seed: u64,
    /// How the PSM scores average over training subsets.
    pub protocol: Protocol,
    /// Phase mapping: `Dtw` adds the DTW-mapped PSM section to the uniform one.
    pub phase: PhaseMode,
    /// PSM bins (the paper's Ns).
    pub states: usize,
    /// PSM clamp: event probabilities are kept in `[eps, 1 - eps]` so no score is `-inf`.
    pub epsilon: f64,
    /// PHMM states of the trajectory models.
    pub phmm_states: usize,
    /// Sakoe-Chiba half-width of DTW as a fraction of the reference length, in (0, 1].
    pub band: f64,
}

impl RecognizeArgs {
    /// The ranges training shares (states, epsilon, PHMM states) and the band's, refused as a
    /// usage error before any work.
    pub fn check(&self) -> Result<()> {
        TrainConfig {
            psm_states: self.states,
            epsilon: self.epsilon,
            phmm_states: self.phmm_states,
            ..Default::default()
        }
        .check_ref()?;
        if !(self.band > 0.0 && self.band <= 1.0) {
            return Err(Error::usage(format!(
                "--band must be in (0, 1], found {}",
                self.band
            )));
        }
        Ok(())
    }
}

/// Everything `recognize` computes, as one JSON document plus the matrices.
pub struct Recognition {
    /// The report: settings, model names, and per section (psm, dtw, phmm) classification,
    /// rejection and matrix.
    pub json: Value,
    /// PSM scores with uniform phase (Fig. 18).
    pub psm: Matrix,
    /// PSM scores with the DTW phase mapping (only with `PhaseMode::Dtw`).
    pub dtw: Option<Matrix>,
    /// PHMM forward log-likelihoods of the held-out examples.
    pub phmm_raw: Matrix,
    /// The same per sample, comparable across lengths.
    pub phmm_mean: Matrix,
    /// Task index of each class (column).
    pub class_task: Vec<usize>,
}

/// Classification and rejection figures of one score matrix.
pub fn section(m: &Matrix, class_task: &[usize]) -> (Classification, Rejection) {
    (
        recognize::classify(m, class_task),
        recognize::rejection(m, class_task),
    )
}

/// Recognition of every labelled segment of `tasks` by every action model (Section 3.2):
/// checks `a`, then the PSM, optional DTW and PHMM sections.
pub fn run_recognition(
    tasks: &[Task],
    a: &RecognizeArgs,
    warn: &mut dyn FnMut(String),
) -> Result<Recognition> {
    a.check()?;
    // PHMM needs 2 training examples and 1 held out.
    let corpus = Corpus::new(tasks, 3)?;
    let ct = corpus.class_task.clone();
    let psm = recognize::psm_matrix(
        &corpus,
        a.states,
        a.epsilon,
        a.protocol,
        PhaseMode::Uniform,
        a.band,
    );
    let (pc, pr) = section(&psm, &ct);
    let mut doc = json!({
        "settings": {"seed": a.seed, "protocol": a.protocol, "phase": a.phase, "states": a.states,
                     "epsilon": a.epsilon, "phmm_states": a.phmm_states, "band": a.band,
                     "rejection": "threshold = lowest held-out own-action likelihood; FRR by \
                      leave-one-out over those scores; FAR with the other tasks' examples"},
        "models": corpus.class_labels(),
        "psm": {"phase": "uniform", "protocol": a.protocol, "classification": to_value(&pc),
                "rejection": to_value(&pr), "matrix": to_value(&psm)},
    });
    let mut dtw = None;
    if a.phase == PhaseMode::Dtw {
        let lengths: Vec<usize> = (0..corpus.examples.len())
            .map(|e| corpus.xyz(e).len())
            .collect();
        crate::analysis::dtw::check_lengths(&lengths, a.band)?;
        let m = recognize::psm_matrix(
            &corpus,
            a.states,
            a.epsilon,
            a.protocol,
            PhaseMode::Dtw,
            a.band,
        );
        let (dc, dr) = section(&m, &ct);
        let uni = recognize::full_models(&corpus, a.states, a.epsilon, PhaseMode::Uniform, a.band);
        let war = recognize::full_models(&corpus, a.states, a.epsilon, PhaseMode::Dtw, a.band);
        let mut emd = Vec::new();
        for (c, label) in corpus.class_labels().iter().enumerate() {
            let d = compare::model_distance(compare::Distance::Emd, &uni[c], &war[c])?;
            emd.push(json!({"model": label, "emd": d, "uniform_p_event": uni[c],
                            "warped_p_event": war[c]}));
        }
        doc["dtw"] = json!({"phase": "dtw", "protocol": a.protocol, "classification": to_value(&dc),
                            "rejection": to_value(&dr), "emd_uniform_vs_warped": emd,
                            "matrix": to_value(&m)});
        dtw = Some(m);
    }
    let ph = recognize::phmm_recognition(&corpus, a.seed, a.phmm_states, warn)?;
    let (rc, rr) = section(&ph.raw, &ct);
    let (mc, mr) = section(&ph.mean, &ct);
    doc["phmm"] = json!({
        "split": "seeded random 3/4 of each action's examples for training, the rest scored",
        "phmm_states": ph.phmm_states, "train_examples": ph.train_examples,
        "raw": {"classification": to_value(&rc), "rejection": to_value(&rr), "matrix": to_value(&ph.raw)},
        "mean": {"classification": to_value(&mc), "rejection": to_value(&mr), "matrix": to_value(&ph.mean)},
    });
    Ok(Recognition {
        json: doc,
        psm,
        dtw,
        phmm_raw: ph.raw,
        phmm_mean: ph.mean,
        class_task: ct,
    })
}

/// Models' p_event with labels, for `compare` and the report.
pub fn distance_matrices(models: &[ActionModel]) -> Result<Value> {
    let labels: Vec<String> = models
        .iter()
        .map(|m| format!("{}/{}", m.task, m.action))
        .collect();
    let ps: Vec<&[f64]> = models.iter().map(|m| m.psm.p_event()).collect();
    let mut doc = json!({"models": labels,
        "normalisation": "h_i = p_i / sum p; EMD = sum |cumulative difference| / Ns; \
         chi_squared = 0.5 sum (h-g)^2/(h+g); quadratic_form = sqrt(d^T A d), A_ij = 1 - |i-j|/(Ns-1); \
         different Ns: both resampled to lcm(Ns) bins"});
    for d in DISTANCES {
        doc[d.name()] = to_value(&compare::matrix(d, &ps)?);
    }
    Ok(doc)
}

/// `train --phase dtw`: replace each model's PSM by one trained on DTW-warped phases.
pub fn apply_phase(
    task: &Task,
    recordings: &[usize],
    models: Vec<ActionModel>,
    phase: PhaseMode,
    cfg: &TrainConfig,
) -> Result<Vec<ActionModel>> {
    if phase == PhaseMode::Uniform {
        return Ok(models);
    }
    models
        .into_iter()
        .map(|mut m| {
            m.psm = crate::analysis::dtw::warped_psm(
                task,
                &m.action,
                recordings,
                cfg.psm_states,
                cfg.epsilon,
                crate::analysis::dtw::DEFAULT_BAND,
            )?;
            Ok(m)
        })
        .collect()
}
