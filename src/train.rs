//! Training an action model from the labelled runs of a task's recordings: PSM (Eq. 8-13),
//! PHMM (parametric Baum-Welch) and the default search bounds
//! `[floor(0.5 * shortest), ceil(1.5 * longest)]`.

use crate::data::dataset::Task;
use crate::error::{Error, Result};
use crate::model::phmm::{self, TrainOptions};
use crate::model::psm::Psm;
use crate::model::ActionModel;

#[derive(Clone, Debug)]
pub struct TrainConfig {
    /// N_s of the PSM (the paper uses 10).
    pub psm_states: usize,
    pub epsilon: f64,
    /// PHMM states (the paper uses 50; reduced automatically for short examples).
    pub phmm_states: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            psm_states: 10,
            epsilon: 0.01,
            phmm_states: 50,
        }
    }
}

impl TrainConfig {
    pub fn check(&self) -> Result<()> {
        if !(1..=crate::model::phase::MAX_BINS).contains(&self.psm_states) {
            return Err(Error::usage(format!(
                "--states must be in 1..={}, found {}",
                crate::model::phase::MAX_BINS,
                self.psm_states
            )));
        }
        if !(self.epsilon > 0.0 && self.epsilon < 0.5) {
            return Err(Error::usage(format!(
                "--epsilon must be in (0, 0.5), found {}",
                self.epsilon
            )));
        }
        if self.phmm_states == 0 || self.phmm_states > 1000 {
            return Err(Error::usage(format!(
                "--phmm-states must be in 1..=1000, found {}",
                self.phmm_states
            )));
        }
        Ok(())
    }
}

/// Train one action from the recordings listed (indices into `task.recordings`).
/// Returns the model and human-readable warnings.
pub fn train_action(
    task: &Task,
    action: &str,
    recordings: &[usize],
    cfg: &TrainConfig,
) -> Result<(ActionModel, Vec<String>)> {
    cfg.check()?;
    let examples = task.examples(action, recordings);
    let where_ = || format!("task {:?}, action {:?}", task.name, action);
    if examples.len() < 2 {
        return Err(Error::usage(format!(
            "{}: {} training example(s), at least 2 are needed",
            where_(),
            examples.len()
        )));
    }
    let events: Vec<&[bool]> = examples
        .iter()
        .map(|e| &task.recordings[e.recording].rec.event[e.run.start..=e.run.end])
        .collect();
    let xyz: Vec<&[[f64; 3]]> = examples
        .iter()
        .map(|e| &task.recordings[e.recording].rec.xyz[e.run.start..=e.run.end])
        .collect();
    let psm = Psm::train(&events, cfg.psm_states, cfg.epsilon)?;
    let opts = TrainOptions {
        states: cfg.phmm_states,
        ..Default::default()
    };
    let (phmm, report) =
        phmm::train(&xyz, &opts).map_err(|e| Error::usage(format!("{}: {e}", where_())))?;
    let shortest = examples.iter().map(|e| e.run.len()).min().unwrap_or(2);
    let longest = examples.iter().map(|e| e.run.len()).max().unwrap_or(2);
    let min_len = (shortest / 2).max(2);
    let max_len = (3 * longest).div_ceil(2).max(min_len);
    let logs: Vec<f64> = examples.iter().map(|e| (e.run.len() as f64).ln()).collect();
    let log_mean = logs.iter().sum::<f64>() / logs.len() as f64;
    let var = logs.iter().map(|l| (l - log_mean).powi(2)).sum::<f64>() / (logs.len() - 1) as f64;
    // A floor on the spread: a handful of examples understates how durations vary.
    let duration = crate::model::Duration {
        log_mean,
        log_sd: var.sqrt().max(0.05),
    };
    let warnings = report
        .warnings
        .into_iter()
        .map(|w| format!("warning: {}: {w}", where_()))
        .collect();
    Ok((
        ActionModel {
            task: task.name.clone(),
            action: action.to_string(),
            min_len,
            max_len,
            psm,
            phmm,
            duration,
            calibration: None,
        },
        warnings,
    ))
}

/// Every action of the task, in performance order.
pub fn train_task(
    task: &Task,
    recordings: &[usize],
    cfg: &TrainConfig,
) -> Result<(Vec<ActionModel>, Vec<String>)> {
    let mut actions = Vec::new();
    for r in recordings {
        for a in task.actions() {
            if !task.recordings[*r].rec.runs_of(&a).is_empty() && !actions.contains(&a) {
                actions.push(a);
            }
        }
    }
    if actions.is_empty() {
        return Err(Error::usage(format!(
            "task {:?}: the training recordings have no labelled samples",
            task.name
        )));
    }
    let results: Vec<Result<(ActionModel, Vec<String>)>> = {
        use rayon::prelude::*;
        actions
            .par_iter()
            .map(|a| train_action(task, a, recordings, cfg))
            .collect()
    };
    let mut models = Vec::new();
    let mut warnings = Vec::new();
    for r in results {
        let (m, w) = r?;
        models.push(m);
        warnings.extend(w);
    }
    Ok((models, warnings))
}
