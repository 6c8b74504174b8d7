//! `train_run::train_dataset`, the one training of a dataset that the CLI's `train` and
//! Python's `asp.train` call: with two or more tasks every model carries the open-world
//! calibration (so joint decoding runs on them), and the result is what its pieces give
//! (`train_calibrated_tasks`, `apply_phase`, `open_calibrate::calibrate`) to the byte.

use actionspot::analysis::recognize::PhaseMode;
use actionspot::analysis::recognize_run::apply_phase;
use actionspot::analysis::train_run::{train_dataset, train_steps};
use actionspot::backend::cpu::Cpu;
use actionspot::data::dataset;
use actionspot::error::ErrorKind;
use actionspot::extract::calibrate::{self, ActionCalibration};
use actionspot::extract::open_calibrate::{self, TaskTraining};
use actionspot::extract::pool::PoolConfig;
use actionspot::extract::{Extractor, Method};
use actionspot::model::ActionModel;
use actionspot::params::{Checked, ParamGuard};
use actionspot::progress::Progress;
use actionspot::train::TrainConfig;
use std::sync::{Arc, Mutex};

mod common;
use common::tasks;

const SEED: u64 = 11;

fn cfg() -> TrainConfig {
    TrainConfig {
        phmm_states: 6,
        ..Default::default()
    }
}

fn pool() -> Checked<PoolConfig> {
    PoolConfig::default().check().unwrap()
}

/// Models and reports as text, for comparisons to the byte.
fn text(models: &[ActionModel], reports: &[ActionCalibration]) -> Vec<String> {
    let mut out: Vec<String> = models.iter().map(|m| m.to_json()).collect();
    out.extend(reports.iter().map(|r| serde_json::to_string(r).unwrap()));
    out
}

/// What `train_dataset` is made of, assembled by hand: per-task training and calibration,
/// the phase mapping, and with two or more tasks trained the open-world calibration.
fn by_pieces(
    tasks: &[dataset::Task],
    selected: &[Vec<usize>],
    phase: PhaseMode,
    open_world: bool,
) -> (Vec<ActionModel>, Vec<ActionCalibration>) {
    let (cfg, pool_cfg) = (cfg(), pool());
    let jobs: Vec<(&dataset::Task, &[usize])> = tasks
        .iter()
        .zip(selected)
        .filter(|(_, i)| !i.is_empty())
        .map(|(t, i)| (t, i.as_slice()))
        .collect();
    let calibrated = calibrate::train_calibrated_tasks(
        &Cpu,
        &jobs,
        &cfg,
        &pool_cfg,
        SEED,
        &mut |_| {},
        &Default::default(),
    )
    .unwrap();
    let (mut models, mut reports, mut parts) = (Vec::new(), Vec::new(), Vec::new());
    for (&(task, idx), (ms, rs, cv)) in jobs.iter().zip(calibrated) {
        let ms = apply_phase(task, idx, ms, phase, &cfg).unwrap();
        parts.push((models.len()..models.len() + ms.len(), cv));
        models.extend(ms);
        reports.extend(rs);
    }
    if open_world {
        let training: Vec<TaskTraining> = jobs
            .iter()
            .zip(&parts)
            .map(|(&(task, train), (range, cv))| TaskTraining {
                task,
                train,
                models: &models[range.clone()],
                cv,
            })
            .collect();
        let fitted = open_calibrate::calibrate(
            &Cpu,
            &training,
            &pool_cfg,
            cfg.grammar_search,
            SEED,
            &Default::default(),
        )
        .unwrap();
        for ((range, _), per_model) in parts.iter().zip(fitted) {
            for (m, [open, _]) in models[range.clone()].iter_mut().zip(per_model) {
                m.calibration.as_mut().unwrap().open_world = Some(open);
            }
        }
    }
    (models, reports)
}

/// What a progress hook heard: (done, total) per report.
type Heard = Arc<Mutex<Vec<(u64, u64)>>>;

/// A progress hook that records what it hears.
fn recorder() -> (Progress, Heard) {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s = seen.clone();
    (
        Progress::new(move |d, t| s.lock().unwrap().push((d, t))),
        seen,
    )
}

#[test]
fn several_tasks_get_open_world_calibration_as_the_pieces_give_it() {
    let (_dir, tasks) = tasks(4);
    // Two tasks trained (one on three recordings), the third not selected: skipped.
    let selected: Vec<Vec<usize>> = vec![(0..4).collect(), (0..3).collect(), Vec::new()];
    let (progress, seen) = recorder();
    let mut warnings = Vec::new();
    let (models, reports) = train_dataset(
        &Cpu,
        &tasks,
        &selected,
        &cfg(),
        &pool(),
        PhaseMode::Uniform,
        SEED,
        &mut |w| warnings.push(w),
        &progress,
    )
    .unwrap();
    let trained: Vec<&str> = {
        let mut v: Vec<&str> = models.iter().map(|m| m.task.as_str()).collect();
        v.dedup();
        v
    };
    assert_eq!(trained, [tasks[0].name.as_str(), tasks[1].name.as_str()]);
    assert_eq!(reports.len(), models.len());
    assert!(
        models.iter().all(|m| m
            .calibration
            .as_ref()
            .is_some_and(|c| c.open_world.is_some())),
        "every model of a several-task training carries open-world calibration"
    );
    let (want_models, want_reports) = by_pieces(&tasks, &selected, PhaseMode::Uniform, true);
    assert_eq!(text(&models, &reports), text(&want_models, &want_reports));
    // Without the open-world step the models would differ: the comparison above saw it.
    let (plain, _) = by_pieces(&tasks, &selected, PhaseMode::Uniform, false);
    assert_ne!(
        plain.iter().map(|m| m.to_json()).collect::<Vec<_>>(),
        models.iter().map(|m| m.to_json()).collect::<Vec<_>>()
    );

    // The progress hook counts `train_steps`, never goes past the total and ends on it.
    let [base, open] = train_steps(&selected);
    assert_eq!(base, 7);
    assert!(open > 0);
    let seen = seen.lock().unwrap();
    assert!(seen.iter().all(|&(d, t)| t == base + open && d <= t));
    assert_eq!(seen.last(), Some(&(base + open, base + open)));
    assert!(
        seen.iter().any(|&(d, _)| d > base),
        "the open-world steps are counted"
    );

    // Joint decoding runs on the trained models; on the same models without open-world
    // calibration it refuses.
    let rec = &tasks[2].recordings[0].rec;
    Extractor::new(&models, &Cpu, PoolConfig::default())
        .unwrap()
        .run(rec, &Method::Joint)
        .unwrap();
    let refused = Extractor::new(&plain, &Cpu, PoolConfig::default())
        .and_then(|ex| ex.run(rec, &Method::Joint))
        .unwrap_err()
        .to_string();
    assert!(refused.contains("no open-world calibration"), "{refused}");
}

#[test]
fn one_task_has_no_open_world_step_and_maps_its_phases() {
    let (_dir, tasks) = tasks(3);
    let selected: Vec<Vec<usize>> = vec![Vec::new(), (0..3).collect(), Vec::new()];
    assert_eq!(train_steps(&selected), [3, 0]);
    for phase in [PhaseMode::Uniform, PhaseMode::Dtw] {
        let (models, reports) = train_dataset(
            &Cpu,
            &tasks,
            &selected,
            &cfg(),
            &pool(),
            phase,
            SEED,
            &mut |_| {},
            &Default::default(),
        )
        .unwrap();
        assert!(!models.is_empty());
        assert!(models.iter().all(|m| m.task == tasks[1].name
            && m.calibration
                .as_ref()
                .is_some_and(|c| c.open_world.is_none())));
        let (want_models, want_reports) = by_pieces(&tasks, &selected, phase, false);
        assert_eq!(
            text(&models, &reports),
            text(&want_models, &want_reports),
            "{phase:?}"
        );
    }
    // The phase mapping reaches the models: dtw PSMs are not the uniform ones.
    let psms = |phase| {
        let (ms, _) = by_pieces(&tasks, &selected, phase, false);
        ms.iter().map(|m| m.psm.clone()).collect::<Vec<_>>()
    };
    assert_ne!(psms(PhaseMode::Uniform), psms(PhaseMode::Dtw));
}

#[test]
fn nothing_selected_or_a_selection_per_task_missing_is_refused() {
    let (_dir, tasks) = tasks(2);
    let run = |selected: &[Vec<usize>]| {
        train_dataset(
            &Cpu,
            &tasks,
            selected,
            &cfg(),
            &pool(),
            PhaseMode::Uniform,
            SEED,
            &mut |_| {},
            &Default::default(),
        )
        .unwrap_err()
    };
    let e = run(&[Vec::new(), Vec::new(), Vec::new()]);
    assert_eq!(e.kind(), ErrorKind::Usage);
    assert!(e.to_string().contains("no recordings selected"), "{e}");
    let e = run(&[vec![0, 1]]);
    assert_eq!(e.kind(), ErrorKind::Invalid);
    assert!(e.to_string().contains("one per task"), "{e}");
}
