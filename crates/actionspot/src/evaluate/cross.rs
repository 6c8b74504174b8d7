//! Evaluation across people and sensors: train on one dataset and test on another
//! (`evaluate --train A --test B`), and leave-one-subject-out within one dataset
//! (`evaluate --leave-subject-out`), beside the within-subject split of each subject, so the
//! gap between "same people" and "new people" is measured on the same recordings.

use super::mixed::MixedReport;
use super::{
    evaluate_on_trained, evaluate_task, open_world, summarise, EvalConfig, Report, TaskReport,
};
use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::error::{Error, Result};
use crate::extract::calibrate::CvPools;
use crate::extract::open_calibrate::TaskTraining;
use crate::model::ActionModel;
use crate::progress::Progress;
use serde::Serialize;

/// Train on every recording of each task of `train`, test on every recording of the task of
/// the same name in `test`. Tasks found on one side only are skipped with a warning. In full
/// mode the open-world benchmark follows (`repeats` passes): every task's models calibrated
/// with negatives on `train`, all loaded at once on `test`'s recordings end to end.
#[allow(clippy::too_many_arguments)]
pub fn cross_dataset(
    backend: &dyn Backend,
    train: &[Task],
    test: &[Task],
    cfg: &EvalConfig,
    steps: &Progress,
    repeats: &[usize],
    warn: &mut dyn FnMut(String),
    progress: &mut dyn FnMut(&str),
) -> Result<(Report, Vec<MixedReport>)> {
    let names: Vec<&str> = train
        .iter()
        .filter(|t| test.iter().any(|b| b.name == t.name))
        .map(|t| t.name.as_str())
        .collect();
    progress(&names.join(", "));
    // Every task trained and tested at once, as if one after the other (`concurrently`).
    let total = train
        .iter()
        .filter_map(|t| {
            let b = test.iter().find(|b| b.name == t.name)?;
            Some(super::task_steps(
                t.recordings.len(),
                b.recordings.len(),
                cfg.mode,
            ))
        })
        .sum();
    let done = crate::progress::concurrently(train.len(), steps, total, warn, |k, warn, hook| {
        let t = &train[k];
        let Some(b) = test.iter().find(|b| b.name == t.name) else {
            warn(format!(
                "warning: task {} is only in the training dataset; skipped",
                t.name
            ));
            return Ok(None);
        };
        let tr: Vec<usize> = (0..t.recordings.len()).collect();
        let te: Vec<usize> = (0..b.recordings.len()).collect();
        check_labelled(t, b, &te)?;
        let (report, models, cv) = evaluate_on_trained(backend, t, &tr, b, &te, cfg, hook, warn)?;
        Ok(Some((report, (t, tr, models, cv), b.clone())))
    })?;
    let mut reports = Vec::new();
    // Per task found on both sides: (training task, its recordings, models, held-out pools).
    let mut fitted = Vec::new();
    let mut test_tasks = Vec::new();
    for (report, f, b) in done.into_iter().flatten() {
        reports.push(report);
        fitted.push(f);
        test_tasks.push(b);
    }
    for b in test {
        if !train.iter().any(|t| t.name == b.name) {
            warn(format!(
                "warning: task {} is only in the test dataset; skipped",
                b.name
            ));
        }
    }
    if reports.is_empty() {
        return Err(Error::usage(
            "the training and test datasets have no task name in common",
        ));
    }
    let training = trainings(&fitted);
    let tests: Vec<Vec<usize>> = test_tasks
        .iter()
        .map(|t| (0..t.recordings.len()).collect())
        .collect();
    let mixed = open_world(
        backend,
        &training,
        &test_tasks,
        &tests,
        cfg,
        steps,
        repeats,
        progress,
    )?;
    Ok((summarise(reports, cfg), mixed))
}

pub use crate::data::dataset::subject_of;

/// One task's training as open-world calibration reads it: the task, its training
/// recordings, the models trained on them and the calibration's held-out pools.
type Fitted<'a> = (&'a Task, Vec<usize>, Vec<ActionModel>, CvPools);

fn trainings<'a>(fitted: &'a [Fitted<'a>]) -> Vec<TaskTraining<'a>> {
    fitted
        .iter()
        .map(|(task, train, models, cv)| TaskTraining {
            task,
            train,
            models,
            cv,
        })
        .collect()
}

/// Refuse a test task whose recordings hold no labelled occurrence of the training task's
/// actions: every score would be vacuous (no miss possible, mean IoU 1 by convention).
fn check_labelled(train: &Task, test: &Task, te: &[usize]) -> Result<()> {
    let actions = train.actions();
    if actions.iter().any(|a| !test.examples(a, te).is_empty()) {
        return Ok(());
    }
    let dir = test
        .recordings
        .first()
        .and_then(|r| r.path.parent())
        .map_or_else(|| std::path::PathBuf::from(&test.name), |p| p.to_path_buf());
    Err(Error::input(
        dir,
        format!(
            "test task {:?} has no labelled occurrence of its trained actions ({}): nothing to score",
            test.name,
            crate::error::excerpt(&actions.join(", "))
        ),
    ))
}

/// Per subject: the figures on that subject's recordings when the models were trained on the
/// other subjects only (`held_out`), and with the usual seeded split of that subject's own
/// recordings (`within`). In both reports the rows ("tasks") are subjects.
#[derive(Clone, Debug, Serialize)]
pub struct SubjectReport {
    /// Every subject found, in name order: the rows of both reports.
    pub subjects: Vec<String>,
    /// Per subject: trained on every other subject, tested on this one's recordings.
    pub held_out: Report,
    /// Per subject: the usual seeded split of this subject's own recordings, to compare with.
    pub within: Report,
    /// In full mode, per held-out subject: the open-world benchmark (every task's models
    /// trained and calibrated on the other subjects, all loaded at once on the subject's
    /// recordings end to end), one report per entry of `repeats`.
    pub open_world: Vec<SubjectOpenWorld>,
}

/// The open-world benchmark of one held-out subject.
#[derive(Clone, Debug, Serialize)]
pub struct SubjectOpenWorld {
    /// The held-out subject.
    pub subject: String,
    /// One report per entry of `repeats`.
    pub mixed: Vec<MixedReport>,
}

/// Leave-one-subject-out over every subject of `tasks` (subjects from [`subject_of`]).
pub fn leave_subject_out(
    backend: &dyn Backend,
    tasks: &[Task],
    cfg: &EvalConfig,
    steps: &Progress,
    repeats: &[usize],
    warn: &mut dyn FnMut(String),
    progress: &mut dyn FnMut(&str),
) -> Result<SubjectReport> {
    let mut subjects: Vec<String> = Vec::new();
    for t in tasks {
        for r in &t.recordings {
            let s = subject_of(&r.name).ok_or_else(|| {
                Error::input(
                    &r.path,
                    "recording name has no subject<N>_ or subject_<N>_ prefix (needed by \
                     --leave-subject-out)",
                )
            })?;
            if !subjects.iter().any(|x| x == s) {
                subjects.push(s.to_string());
            }
        }
    }
    subjects.sort();
    if subjects.len() < 2 {
        return Err(Error::usage(format!(
            "--leave-subject-out needs at least 2 subjects, found {}",
            subjects.len()
        )));
    }
    let mut held = Vec::new();
    let mut within = Vec::new();
    let mut open_world_reports = Vec::new();
    for s in &subjects {
        // Per task: its test recordings (this subject's) and training recordings (the others').
        let sides: Vec<(Vec<usize>, Vec<usize>)> = tasks
            .iter()
            .map(|t| {
                let of = |i: &usize| subject_of(&t.recordings[*i].name) == Some(s.as_str());
                (0..t.recordings.len()).partition(of)
            })
            .collect();
        let names: Vec<String> = tasks
            .iter()
            .zip(&sides)
            .filter(|(_, (te, tr))| !te.is_empty() && !tr.is_empty())
            .map(|(t, _)| format!("{s} {}", t.name))
            .collect();
        progress(&names.join(", "));
        // Steps of each task: held out, then within the subject (a split of two or more).
        let total = sides
            .iter()
            .filter(|(te, tr)| !te.is_empty() && !tr.is_empty())
            .map(|(te, tr)| {
                let own = super::split(te.len(), cfg.seed, "")
                    .map_or(0, |(a, b)| super::task_steps(a.len(), b.len(), cfg.mode));
                super::task_steps(tr.len(), te.len(), cfg.mode) + own
            })
            .sum();
        // Every task's two evaluations at once, as if one after the other (`concurrently`).
        let done =
            crate::progress::concurrently(tasks.len(), steps, total, warn, |k, warn, hook| {
                let t = &tasks[k];
                let (te, tr) = &sides[k];
                if te.is_empty() || tr.is_empty() {
                    warn(format!(
                        "warning: task {}: subject {s} has {} of its {} recordings; skipped",
                        t.name,
                        te.len(),
                        t.recordings.len()
                    ));
                    return Ok(None);
                }
                let (report, models, cv) =
                    evaluate_on_trained(backend, t, tr, t, te, cfg, hook, warn)?;
                let held_steps = super::task_steps(tr.len(), te.len(), cfg.mode);
                let own = Task {
                    name: t.name.clone(),
                    recordings: te.iter().map(|&i| t.recordings[i].clone()).collect(),
                };
                let within = if own.recordings.len() >= 2 {
                    Some(evaluate_task(
                        backend,
                        &own,
                        cfg,
                        &hook.part(held_steps, 0),
                        warn,
                    )?)
                } else {
                    None
                };
                Ok(Some((
                    report,
                    within,
                    (t, tr.clone(), models, cv),
                    te.clone(),
                )))
            })?;
        let mut held_tasks: Vec<TaskReport> = Vec::new();
        let mut within_tasks: Vec<TaskReport> = Vec::new();
        // Per task with recordings on both sides: (task, train, models, cv pools), and its
        // test recordings.
        let mut fitted = Vec::new();
        let mut tests: Vec<Vec<usize>> = Vec::new();
        for (report, within, f, te) in done.into_iter().flatten() {
            held_tasks.push(report);
            within_tasks.extend(within);
            fitted.push(f);
            tests.push(te);
        }
        held.push(as_row(s, summarise(held_tasks, cfg)));
        within.push(as_row(s, summarise(within_tasks, cfg)));
        let training = trainings(&fitted);
        let test_tasks: Vec<Task> = fitted.iter().map(|f| f.0.clone()).collect();
        if !training.is_empty() {
            progress(&format!("{s} open world"));
            let mixed = open_world(
                backend,
                &training,
                &test_tasks,
                &tests,
                cfg,
                steps,
                repeats,
                progress,
            )?;
            if !mixed.is_empty() {
                open_world_reports.push(SubjectOpenWorld {
                    subject: s.clone(),
                    mixed,
                });
            }
        }
    }
    Ok(SubjectReport {
        subjects,
        held_out: summarise(held, cfg),
        within: summarise(within, cfg),
        open_world: open_world_reports,
    })
}

/// A subject's report as one row of the per-subject table.
fn as_row(subject: &str, r: Report) -> TaskReport {
    let (train, test) = r.tasks.iter().fold((0, 0), |(a, b), t| {
        (a + t.train_recordings, b + t.test_recordings)
    });
    TaskReport {
        task: subject.to_string(),
        train_recordings: train,
        test_recordings: test,
        accuracy: r.mean_accuracy,
        mean_iou: r.mean_iou,
        paper_accuracy: None,
        methods: r.methods,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subjects_come_from_the_name_prefix() {
        assert_eq!(subject_of("subject_2_take_0"), Some("subject_2"));
        assert_eq!(subject_of("subject0_take_3"), Some("subject0"));
        assert_eq!(subject_of("subject_12_rec_004"), Some("subject_12"));
        assert_eq!(subject_of("rec_004"), None);
        assert_eq!(subject_of("subject_x"), None);
    }
}
