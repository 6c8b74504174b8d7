//! Training and evaluating several tasks at once gives what training and evaluating them one
//! after the other on one thread gives: the same model files, calibration reports, held-out
//! pools, warnings and evaluation reports, to the byte.

use actionspot::backend::cpu::Cpu;
use actionspot::backend::search::DEFAULT_TOP_K;
use actionspot::data::dataset;
use actionspot::evaluate::{self, EvalConfig, Scope};
use actionspot::extract::calibrate::{self, Calibrated};
use actionspot::extract::pool::PoolConfig;
use actionspot::params::ParamGuard;
use actionspot::train::TrainConfig;

mod common;
use common::tasks;

fn train_cfg() -> TrainConfig {
    TrainConfig {
        // More states than the shortest examples allow: training warns (states reduced).
        phmm_states: actionspot::model::limits::MAX_PHMM_STATES,
        ..Default::default()
    }
}

fn pool() -> actionspot::params::Checked<PoolConfig> {
    PoolConfig::default().check().unwrap()
}

/// Everything a calibrated task holds, as text: model files, reports, held-out pools.
fn text(c: &Calibrated) -> Vec<String> {
    let (models, reports, cv) = c;
    let mut out: Vec<String> = models.iter().map(|m| m.to_json()).collect();
    out.extend(reports.iter().map(|r| serde_json::to_string(r).unwrap()));
    out.push(format!("{:?} {:?}", cv.recordings, cv.folds));
    for per_model in &cv.samples {
        for s in per_model {
            let pool = serde_json::to_string(&s.pool).unwrap();
            out.push(format!("{pool} {:?} {}", s.truth, s.t));
        }
    }
    for fold in &cv.fold_models {
        out.extend(fold.iter().map(|m| m.to_json()));
    }
    out
}

fn pool_of(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

#[test]
fn tasks_trained_at_once_equal_tasks_trained_one_by_one() {
    let (_dir, tasks) = tasks(4);
    // Task 1 on three recordings (folds of one), the others on all four.
    let idx: Vec<Vec<usize>> = tasks
        .iter()
        .enumerate()
        .map(|(k, t)| {
            (0..t.recordings.len())
                .take(if k == 1 { 3 } else { 4 })
                .collect()
        })
        .collect();
    let (cfg, pool_cfg) = (train_cfg(), pool());
    let mut one_by_one_warnings = Vec::new();
    let one_by_one: Vec<Vec<String>> = pool_of(1).install(|| {
        tasks
            .iter()
            .zip(&idx)
            .map(|(t, i)| {
                let c = calibrate::train_calibrated_cv(
                    &Cpu,
                    t,
                    i,
                    &cfg,
                    &pool_cfg,
                    3,
                    &mut |w| one_by_one_warnings.push(w),
                    &Default::default(),
                )
                .unwrap();
                text(&c)
            })
            .collect()
    });
    assert!(
        !one_by_one_warnings.is_empty(),
        "the test needs warnings to order"
    );
    let jobs: Vec<(&dataset::Task, &[usize])> = tasks
        .iter()
        .zip(&idx)
        .map(|(t, i)| (t, i.as_slice()))
        .collect();
    let mut warnings = Vec::new();
    let at_once: Vec<Vec<String>> = pool_of(3).install(|| {
        calibrate::train_calibrated_tasks(
            &Cpu,
            &jobs,
            &cfg,
            &pool_cfg,
            3,
            &mut |w| warnings.push(w),
            &Default::default(),
        )
        .unwrap()
        .iter()
        .map(text)
        .collect()
    });
    assert_eq!(warnings, one_by_one_warnings);
    assert_eq!(at_once.len(), one_by_one.len());
    for (a, b) in at_once.iter().zip(&one_by_one) {
        assert_eq!(a, b);
    }

    // A task that cannot be trained: its error, after the warnings of the tasks before it.
    let none: Vec<usize> = Vec::new();
    let jobs = [
        (&tasks[0], idx[0].as_slice()),
        (&tasks[1], none.as_slice()),
        (&tasks[2], idx[2].as_slice()),
    ];
    let mut warnings = Vec::new();
    let e = pool_of(3)
        .install(|| {
            calibrate::train_calibrated_tasks(
                &Cpu,
                &jobs,
                &cfg,
                &pool_cfg,
                3,
                &mut |w| warnings.push(w),
                &Default::default(),
            )
        })
        .unwrap_err();
    let mut first = Vec::new();
    let _ = calibrate::train_calibrated_cv(
        &Cpu,
        &tasks[0],
        &idx[0],
        &cfg,
        &pool_cfg,
        3,
        &mut |w| first.push(w),
        &Default::default(),
    );
    let alone = calibrate::train_calibrated_cv(
        &Cpu,
        &tasks[1],
        &none,
        &cfg,
        &pool_cfg,
        3,
        &mut |_| {},
        &Default::default(),
    )
    .unwrap_err();
    assert_eq!(e.to_string(), alone.to_string());
    assert_eq!(warnings, first);
}

#[test]
fn tasks_evaluated_at_once_equal_tasks_evaluated_one_by_one() {
    let (_dir, tasks) = tasks(5);
    let cfg = EvalConfig {
        seed: 7,
        train: TrainConfig {
            phmm_states: 8,
            ..Default::default()
        },
        k: DEFAULT_TOP_K,
        ranking: actionspot::extract::DEFAULT_RANKING,
        mode: Scope::Full,
        pool: pool(),
        adapt: None,
    };
    let mut one_by_one_warnings = Vec::new();
    let one_by_one: Vec<evaluate::TaskReport> = pool_of(1).install(|| {
        tasks
            .iter()
            .map(|t| {
                evaluate::evaluate_task(&Cpu, t, &cfg, &Default::default(), &mut |w| {
                    one_by_one_warnings.push(w)
                })
                .unwrap()
            })
            .collect()
    });
    let want = evaluate::summarise(one_by_one, &cfg);
    let mut warnings = Vec::new();
    let got = pool_of(3).install(|| {
        evaluate::evaluate(
            &Cpu,
            &tasks,
            &cfg,
            &Default::default(),
            &mut |w| warnings.push(w),
            &mut |_| {},
        )
        .unwrap()
    });
    assert_eq!(
        serde_json::to_string(&got).unwrap(),
        serde_json::to_string(&want).unwrap()
    );
    assert_eq!(warnings, one_by_one_warnings);
}
