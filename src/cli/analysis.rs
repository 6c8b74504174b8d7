//! Handlers of the analysis subcommands (`recognize`, `tune`, `compare`, `report`): kept apart
//! from `cli.rs` so that file only routes. Same conventions: a table, or one JSON document with
//! `--json`; errors are one line and exit code 2; outputs are written atomically.

use actionspot::analysis::compare::DISTANCES;
use actionspot::analysis::recognize::{self, Matrix};
use actionspot::analysis::recognize_run::{
    distance_matrices, run_recognition, section, RecognizeArgs,
};
use actionspot::analysis::tune;
use actionspot::data::dataset::{self, Task};
use actionspot::error::{Error, Result};
use actionspot::fsutil::{write_dir_atomic, write_files_atomic};
use actionspot::model::{self};
use actionspot::params::ParamGuard;
use actionspot::train::{self, TrainConfig};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

fn warn(msg: String) {
    eprintln!("{msg}");
}

fn print_json(v: &Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

fn to_value<T: serde::Serialize>(t: &T) -> Value {
    serde_json::to_value(t).unwrap_or(Value::Null)
}

/// Load a dataset, keeping only the tasks named (all when empty).
pub fn load_tasks(root: &Path, only: &[String]) -> Result<Vec<Task>> {
    let tasks = dataset::load(root, None, &mut warn)?;
    for t in only {
        if !tasks.iter().any(|x| &x.name == t) {
            return Err(Error::input(
                root.join(t),
                "task not found or has no recordings",
            ));
        }
    }
    Ok(tasks
        .into_iter()
        .filter(|t| only.is_empty() || only.contains(&t.name))
        .collect())
}

fn print_section(name: &str, m: &Matrix, class_task: &[usize]) {
    let (c, r) = section(m, class_task);
    println!(
        "{name}: {} examples x {} models; accuracy {:.3} (argmax over all models), {:.3} (within task); \
         FRR {:.3}, FAR {:.3} (any other-task model), {:.3} (mean per model)",
        m.rows.len(),
        m.columns.len(),
        c.accuracy,
        c.within_task_accuracy,
        r.frr,
        r.system_far,
        r.mean_model_far
    );
}

fn print_confusion(m: &Matrix, class_task: &[usize]) {
    let c = recognize::classify(m, class_task);
    let r = recognize::rejection(m, class_task);
    println!("  confusion (rows true, columns predicted by index), threshold, FRR, FAR:");
    let head: Vec<String> = (0..m.columns.len()).map(|j| format!("{j:>3}")).collect();
    println!("  {:>3} {:<28} {}", "#", "action", head.join(""));
    for (i, row) in c.confusion.iter().enumerate() {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>3}")).collect();
        let pm = &r.per_model[i];
        println!(
            "  {i:>3} {:<28} {}  {:>9.3} {:>5.2} {:>5.2}",
            m.columns[i],
            cells.join(""),
            pm.threshold,
            pm.frr,
            pm.far
        );
    }
}

pub fn cmd_recognize(
    root: &Path,
    only: &[String],
    args: &RecognizeArgs,
    out: Option<&Path>,
    force: bool,
    json_out: bool,
) -> Result<()> {
    args.check()?;
    let tasks = load_tasks(root, only)?;
    let r = run_recognition(&tasks, args, &mut warn)?;
    if let Some(dir) = out {
        let mut files = vec![
            ("psm_matrix.csv".to_string(), r.psm.to_csv()),
            ("phmm_matrix.csv".to_string(), r.phmm_raw.to_csv()),
            ("phmm_mean_matrix.csv".to_string(), r.phmm_mean.to_csv()),
            (
                "recognize.json".to_string(),
                serde_json::to_vec_pretty(&r.json).unwrap_or_default(),
            ),
        ];
        if let Some(d) = &r.dtw {
            files.push(("psm_dtw_matrix.csv".to_string(), d.to_csv()));
        }
        write_dir_atomic(dir, &files, force)?;
    }
    if json_out {
        print_json(&r.json);
        return Ok(());
    }
    println!(
        "Recognition of presegmented actions (Section 3.2), seed {}, protocol {:?}, Ns {}, eps {}",
        args.seed, args.protocol, args.states, args.epsilon
    );
    print_section("psm (uniform phase)", &r.psm, &r.class_task);
    print_confusion(&r.psm, &r.class_task);
    if let Some(d) = &r.dtw {
        print_section("psm (dtw phase)", d, &r.class_task);
        if let Some(list) = r.json["dtw"]["emd_uniform_vs_warped"].as_array() {
            for e in list {
                println!(
                    "  EMD uniform vs warped {:<28} {:.4}",
                    e["model"].as_str().unwrap_or(""),
                    e["emd"].as_f64().unwrap_or(f64::NAN)
                );
            }
        }
    }
    print_section("phmm (raw log-likelihood)", &r.phmm_raw, &r.class_task);
    print_section("phmm (mean per sample)", &r.phmm_mean, &r.class_task);
    print_confusion(&r.phmm_mean, &r.class_task);
    if let Some(dir) = out {
        println!("wrote matrices and recognize.json to {}", dir.display());
    }
    Ok(())
}

pub fn cmd_compare(models_path: &Path, json_out: bool) -> Result<()> {
    let models = model::load_all_with(models_path, &mut super::warn)?;
    let doc = distance_matrices(&models)?;
    if json_out {
        print_json(&doc);
        return Ok(());
    }
    let labels: Vec<String> = models
        .iter()
        .map(|m| format!("{}/{}", m.task, m.action))
        .collect();
    for d in DISTANCES {
        println!("{} distance (Section 3.2.1):", d.name());
        let head: Vec<String> = (0..labels.len()).map(|j| format!("{j:>7}")).collect();
        println!("{:>3} {:<28} {}", "#", "model", head.join(""));
        if let Some(rows) = doc[d.name()].as_array() {
            for (i, row) in rows.iter().enumerate() {
                let cells: Vec<String> = row
                    .as_array()
                    .map(|r| {
                        r.iter()
                            .map(|v| format!("{:>7.4}", v.as_f64().unwrap_or(f64::NAN)))
                            .collect()
                    })
                    .unwrap_or_default();
                println!("{i:>3} {:<28} {}", labels[i], cells.join(""));
            }
        }
        println!();
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
pub fn cmd_tune(
    root: &Path,
    out: &Path,
    only: &[String],
    seed: u64,
    folds: usize,
    phmm_states: usize,
    json_out: bool,
) -> Result<()> {
    if folds < 2 {
        return Err(Error::usage(format!(
            "--folds must be at least 2, found {folds}"
        )));
    }
    TrainConfig {
        phmm_states,
        ..Default::default()
    }
    .check_ref()?;
    let tasks = load_tasks(root, only)?;
    let mut tunings = Vec::new();
    let mut models = Vec::new();
    for task in &tasks {
        let all: Vec<usize> = (0..task.recordings.len()).collect();
        let t = tune::tune_task(task, &all, seed, folds)?;
        for c in &t.choices {
            let cfg = TrainConfig {
                psm_states: c.states,
                epsilon: c.epsilon,
                phmm_states,
                ..Default::default()
            };
            let (m, w) = train::train_action(task, &c.action, &all, &cfg)?;
            w.into_iter().for_each(warn);
            models.push(m);
        }
        tunings.push(t);
    }
    let doc = json!({
        "seed": seed, "folds": folds,
        "criterion": "held-out within-task classification accuracy (ties: mean held-out own log-likelihood per bin)",
        "grid": {"states": tune::NS_GRID, "epsilon": tune::EPS_GRID},
        "defaults": {"states": tune::DEFAULT_NS, "epsilon": tune::DEFAULT_EPS},
        "tasks": to_value(&tunings),
    });
    // Everything tuned and trained: only now write, all files or none.
    let mut files: Vec<(PathBuf, Vec<u8>)> = models
        .iter()
        .map(|m| (m.rel_path(), m.to_json().into_bytes()))
        .collect();
    files.push((
        PathBuf::from("tune.json"),
        serde_json::to_vec_pretty(&doc).unwrap_or_default(),
    ));
    write_files_atomic(out, &files)?;
    if json_out {
        print_json(&doc);
        return Ok(());
    }
    println!(
        "Cross-validated selection of Ns and eps ({folds} folds, seed {seed}); criterion: held-out accuracy"
    );
    println!(
        "{:<16} {:<10} {:>4} {:>7} {:>10} {:>10} {:>10} {:>10}",
        "task", "action", "Ns", "eps", "acc def", "acc tuned", "ll/bin def", "ll/bin tun"
    );
    for t in &tunings {
        for c in &t.choices {
            println!(
                "{:<16} {:<10} {:>4} {:>7} {:>10.3} {:>10.3} {:>10.4} {:>10.4}",
                t.task,
                c.action,
                c.states,
                c.epsilon,
                t.default_accuracy,
                t.tuned_accuracy,
                t.default_loglik_per_bin,
                t.tuned_loglik_per_bin
            );
        }
    }
    println!("wrote {} models to {}", models.len(), out.display());
    Ok(())
}

pub fn cmd_report(
    root: &Path,
    out: &Path,
    seed: u64,
    phmm_states: usize,
    force: bool,
) -> Result<()> {
    let tasks = load_tasks(root, &[])?;
    // Per recording of each task's evaluation (most of the report's time).
    let bar = super::progress(0, "report");
    let files = actionspot::report::build(
        &tasks,
        root,
        seed,
        phmm_states,
        &mut |w| bar.suspend(|| warn(w)),
        &super::hook(&bar),
    );
    bar.finish_and_clear();
    let files = files?;
    write_dir_atomic(out, &files, force)?;
    let index: PathBuf = out.join("index.html");
    eprintln!("wrote {} ({} files)", index.display(), files.len());
    Ok(())
}
