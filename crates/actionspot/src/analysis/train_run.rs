//! One `train` run as a library call: the CLI's `actionspot train` and Python's `asp.train`
//! both call [`train_dataset`], so a dataset trains to the same model files whichever surface
//! asked. It sits in `analysis` because the `--phase dtw` mapping ([`apply_phase`]) does.

use crate::analysis::recognize::PhaseMode;
use crate::analysis::recognize_run::apply_phase;
use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::error::{Error, Result};
use crate::extract::calibrate::{train_calibrated_tasks, ActionCalibration};
use crate::extract::open_calibrate::{self, TaskTraining};
use crate::extract::pool::PoolConfig;
use crate::model::ActionModel;
use crate::params::Checked;
use crate::progress::Progress;
use crate::train::TrainConfig;

/// The steps [`train_dataset`] reports for `selected` (training recordings per task):
/// `[calibration, open_world]`, each task's calibration (a step per training recording of a
/// task that has any), then the open-world calibration's ([`open_calibrate::steps`], only with
/// two or more tasks trained). Known before training, so a caller can size one bar for all.
pub fn train_steps(selected: &[Vec<usize>]) -> [u64; 2] {
    let sizes: Vec<usize> = selected.iter().map(Vec::len).filter(|&n| n > 0).collect();
    let open = if sizes.len() >= 2 {
        open_calibrate::steps(&sizes)
    } else {
        0
    };
    [sizes.iter().sum::<usize>() as u64, open]
}

/// Train and calibrate the models of every task with training recordings (`selected[t]`:
/// indices into `tasks[t].recordings`; a task with none is skipped), map their PSMs by `phase`,
/// and with two or more tasks trained fit the open-world calibration (each task the others'
/// negatives) into every model's `calibration.open_world`: joint decoding needs all loaded
/// models calibrated together. Returns the models (task by task, in `tasks` order) and, per
/// model, what its per-task calibration measured. `progress` counts [`train_steps`] (their
/// sum is its total); warnings go to `warn` in task order. Nothing is written: the caller
/// writes the models (`ActionModel::to_json` at `rel_path`).
#[allow(clippy::too_many_arguments)]
pub fn train_dataset(
    backend: &dyn Backend,
    tasks: &[Task],
    selected: &[Vec<usize>],
    cfg: &TrainConfig,
    pool_cfg: &Checked<PoolConfig>,
    phase: PhaseMode,
    seed: u64,
    warn: &mut dyn FnMut(String),
    progress: &Progress,
) -> Result<(Vec<ActionModel>, Vec<ActionCalibration>)> {
    if selected.len() != tasks.len() {
        return Err(Error::invalid(
            "selected",
            format!(
                "{} selections for {} tasks: one per task",
                selected.len(),
                tasks.len()
            ),
        ));
    }
    let [base, open] = train_steps(selected);
    let total = base + open;
    let jobs: Vec<(&Task, &[usize])> = tasks
        .iter()
        .zip(selected)
        .filter(|(_, idx)| !idx.is_empty())
        .map(|(t, idx)| (t, idx.as_slice()))
        .collect();
    let calibrated = train_calibrated_tasks(
        backend,
        &jobs,
        cfg,
        pool_cfg,
        seed,
        warn,
        &progress.part(0, total),
    )?;
    let mut models: Vec<ActionModel> = Vec::new();
    let mut calibrations = Vec::new();
    // Per trained task: its models' range and its cross-validation's held-out pools.
    let mut trained = Vec::new();
    for (&(task, idx), (ms, reports, cv)) in jobs.iter().zip(calibrated) {
        let ms = apply_phase(task, idx, ms, phase, cfg)?;
        trained.push((models.len()..models.len() + ms.len(), cv));
        models.extend(ms);
        calibrations.extend(reports);
    }
    if models.is_empty() {
        return Err(Error::usage("no recordings selected for training"));
    }
    if trained.len() >= 2 {
        let fitted = {
            let training: Vec<TaskTraining> = jobs
                .iter()
                .zip(&trained)
                .map(|(&(task, train), (range, cv))| TaskTraining {
                    task,
                    train,
                    models: &models[range.clone()],
                    cv,
                })
                .collect();
            open_calibrate::calibrate(
                backend,
                &training,
                pool_cfg,
                cfg.grammar_search,
                seed,
                &progress.part(base, total),
            )?
        };
        for ((range, _), per_model) in trained.iter().zip(fitted) {
            for (m, [open, _]) in models[range.clone()].iter_mut().zip(per_model) {
                if let Some(c) = m.calibration.as_mut() {
                    c.open_world = Some(open);
                }
            }
        }
    }
    Ok((models, calibrations))
}
