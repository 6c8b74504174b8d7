//! The library's progress hook (`progress::Progress`) is called once per recording, with the
//! right totals, by evaluation (calibration's held-out recordings, then the test recordings)
//! and by training's calibration; the CLI draws from these counts (tests/cli.rs checks that no
//! bar reaches a stderr that is not a terminal).

use actionspot::backend::cpu::Cpu;
use actionspot::backend::search::DEFAULT_TOP_K;
use actionspot::data::{dataset, synth};
use actionspot::evaluate::{self, EvalConfig, Scope};
use actionspot::extract::pool::PoolConfig;
use actionspot::params::ParamGuard;
use actionspot::progress::Progress;
use actionspot::train::TrainConfig;
use std::sync::{Arc, Mutex};

/// Every (done, total) a hook heard.
type Heard = Arc<Mutex<Vec<(u64, u64)>>>;

fn counting() -> (Progress, Heard) {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s = seen.clone();
    (
        Progress::new(move |d, t| s.lock().unwrap().push((d, t))),
        seen,
    )
}

/// One task of the generated dataset, its first `n` recordings.
fn task(n: usize) -> (tempfile::TempDir, Vec<dataset::Task>) {
    let dir = tempfile::tempdir().unwrap();
    let mut kept = 0;
    for (rel, bytes) in synth::files(5) {
        if rel.starts_with("milk_pouring/") && kept < n {
            let p = dir.path().join(&rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, bytes).unwrap();
            kept += 1;
        }
    }
    let tasks = dataset::load(dir.path(), None, &mut |_| {}).unwrap();
    (dir, tasks)
}

fn cfg(mode: Scope) -> EvalConfig {
    EvalConfig {
        seed: 7,
        train: TrainConfig {
            phmm_states: 8,
            ..Default::default()
        },
        k: DEFAULT_TOP_K,
        ranking: actionspot::extract::DEFAULT_RANKING,
        mode,
        pool: PoolConfig::default()
            .check()
            .expect("the default pool settings are valid"),
        adapt: None,
    }
}

#[test]
fn evaluation_reports_every_recording() {
    let (_dir, tasks) = task(6);
    let n = tasks[0].recordings.len();
    let (train, test) = evaluate::split(n, 7, &tasks[0].name).unwrap();
    for mode in [Scope::Paper, Scope::Full] {
        let (p, seen) = counting();
        let mut names = Vec::new();
        evaluate::evaluate_open(&Cpu, &tasks, &cfg(mode), &p, &[], &mut |_| {}, &mut |s| {
            names.push(s.to_string())
        })
        .unwrap();
        let seen = seen.lock().unwrap().clone();
        // Full mode scores each training recording once, held out by the calibration.
        let cv = if mode == Scope::Full { train.len() } else { 0 };
        let total = (cv + test.len()) as u64;
        assert_eq!(names, [tasks[0].name.clone()], "{mode:?}");
        assert_eq!(seen[0], (0, total), "{mode:?}: announced first");
        let dones: Vec<u64> = seen[1..].iter().map(|x| x.0).collect();
        assert_eq!(dones, (1..=total).collect::<Vec<_>>(), "{mode:?}: {seen:?}");
        assert!(seen.iter().all(|x| x.1 == total), "{mode:?}: {seen:?}");
    }
}

#[test]
fn training_calibration_reports_every_recording() {
    let (_dir, tasks) = task(4);
    let idx: Vec<usize> = (0..tasks[0].recordings.len()).collect();
    let (p, seen) = counting();
    actionspot::extract::calibrate::train_calibrated_cv(
        &Cpu,
        &tasks[0],
        &idx,
        &TrainConfig {
            phmm_states: 8,
            ..Default::default()
        },
        &PoolConfig::default()
            .check()
            .expect("the default pool settings are valid"),
        3,
        &mut |_| {},
        &p,
    )
    .unwrap();
    let seen = seen.lock().unwrap().clone();
    let n = idx.len() as u64;
    assert_eq!(seen, (1..=n).map(|d| (d, n)).collect::<Vec<_>>());
}

/// The whole of an evaluation with the open-world benchmark reports one total throughout
/// (`evaluate::open_steps`, known before any work), positions that never go back or past it,
/// the open-world calibration's sub-steps (`open_calibrate::steps`), and ends at the total.
#[test]
fn open_world_evaluation_reports_one_total_to_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let mut kept = std::collections::HashMap::new();
    for (rel, bytes) in synth::files(5) {
        let task = rel.split('/').next().unwrap().to_string();
        if task != "milk_pouring" && task != "box_opening" {
            continue;
        }
        let n = kept.entry(task).or_insert(0);
        if *n < 4 {
            let p = dir.path().join(&rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, bytes).unwrap();
            *n += 1;
        }
    }
    let tasks = dataset::load(dir.path(), None, &mut |_| {}).unwrap();
    let (p, seen) = counting();
    let cfg = cfg(Scope::Full);
    let total = evaluate::open_steps(&tasks, &cfg, &[1]).unwrap();
    let sizes: Vec<usize> = tasks
        .iter()
        .map(|t| {
            evaluate::split(t.recordings.len(), 7, &t.name)
                .unwrap()
                .0
                .len()
        })
        .collect();
    let open = actionspot::extract::open_calibrate::steps(&sizes);
    evaluate::evaluate_open(&Cpu, &tasks, &cfg, &p, &[1], &mut |_| {}, &mut |_| {}).unwrap();
    let seen = seen.lock().unwrap().clone();
    assert!(seen.iter().all(|s| s.1 == total), "{seen:?}");
    assert!(seen.windows(2).all(|w| w[0].0 <= w[1].0), "{seen:?}");
    assert_eq!(seen.last(), Some(&(total, total)));
    // The open-world part moves through its steps, not in one jump at the end.
    let before_open = total - open - 1;
    let open_positions: std::collections::BTreeSet<u64> = seen
        .iter()
        .map(|s| s.0)
        .filter(|&d| d > before_open && d < total)
        .collect();
    assert!(
        open_positions.len() as u64 >= open / 2,
        "{open_positions:?} of {open}"
    );
}
